//! The refinement's residual layout in plain Rust (no burn graph): χ = χ₀ + B C from the cosine
//! coefficients C, and the motion-side terms — the time term, the smoothness and anchor of χ, the
//! shape and placement priors — with their gradients; the body's pull on χ (∂L/∂χ) comes in and
//! the gradient leaves as ∂L/∂C = Bᵀ ∂L/∂χ. The same terms as `loss_time` and `loss_priors`, which
//! the FD gradient test checks through the objective.

use crate::fit::loss_priors::{FreeChi, placement_prior, shape_prior};
use crate::fit::objective::{Objective, Terms};
use crate::motion::chi::{CHI_DIM, MAX_DURATION_S, NUM_SLOTS};

/// χ₀ and the basis, as plain values.
#[derive(Debug, Clone)]
pub struct ResidualBasis {
    /// χ₀ `[100 × 124]`.
    pub anchor: Vec<f32>,
    /// The first K DCT cosines `[K × 100]`.
    pub basis: Vec<f32>,
    /// K.
    pub k: usize,
}

impl ResidualBasis {
    /// χ = χ₀ + B C for coefficients `c` (`K × 124`), in f32 (χ's precision), slot by slot.
    pub fn chi(&self, c: &[f64]) -> Vec<f32> {
        let c: Vec<f32> = c.iter().map(|x| *x as f32).collect();
        let mut out = self.anchor.clone();
        for (t, row) in out.chunks_exact_mut(CHI_DIM).enumerate() {
            for (i, ci) in c.chunks_exact(CHI_DIM).take(self.k).enumerate() {
                let b = self.basis[i * NUM_SLOTS + t];
                for (o, x) in row.iter_mut().zip(ci) {
                    *o += b * x;
                }
            }
        }
        out
    }

    /// ∂L/∂C = Bᵀ ∂L/∂χ (slot by slot: each row of ∂L/∂χ is read once).
    pub fn backward(&self, g_chi: &[f64]) -> Vec<f64> {
        let mut g = vec![0.0; self.k * CHI_DIM];
        for (t, row) in g_chi.chunks_exact(CHI_DIM).enumerate().take(NUM_SLOTS) {
            for (i, gi) in g.chunks_exact_mut(CHI_DIM).enumerate() {
                let b = self.basis[i * NUM_SLOTS + t] as f64;
                for (o, x) in gi.iter_mut().zip(row) {
                    *o += b * x;
                }
            }
        }
        g
    }
}

/// Gradients of the motion-side terms.
pub struct MotionSideGrad {
    /// ∂L/∂χ (the body's pull included).
    pub chi: Vec<f64>,
    /// ∂L/∂β of the shape prior.
    pub beta: Vec<f64>,
    /// ∂L/∂δ of the placement prior.
    pub delta: Vec<f64>,
}

/// The motion-side terms at χ (weighted into `terms` as the burn terms are) and their gradients,
/// starting from the body's pull `pull` (∂L/∂χ of the data terms).
pub fn motion_side(
    obj: &Objective,
    free: &FreeChi,
    chi: &[f32],
    pull: &[f32],
    beta: &[f64],
    delta: &[f64],
    terms: &mut Terms,
) -> MotionSideGrad {
    let (smooth, anchor_w) = (free.smooth, free.anchor_w);
    let anchor: &[f32] = free.plain.as_ref().map_or(&[], |p| &p.anchor);
    let mut g: Vec<f64> = pull.iter().map(|x| *x as f64).collect();
    // Time: mean over the slots of (χ_t,time · T_max − τ_t)².
    if obj.weights.time > 0.0 {
        let m = MAX_DURATION_S as f64;
        let mut l = 0.0;
        for t in 0..NUM_SLOTS {
            let e = chi[t * CHI_DIM + CHI_DIM - 1] as f64 * m - obj.times_s[t] as f64;
            l += e * e;
            g[t * CHI_DIM + CHI_DIM - 1] += obj.weights.time * 2.0 * e * m / NUM_SLOTS as f64;
        }
        terms.time = l / NUM_SLOTS as f64;
    }
    // Smoothness (mean squared second difference) and anchor (mean squared distance to χ₀).
    let n_acc = ((NUM_SLOTS - 2) * CHI_DIM) as f64;
    let n = (NUM_SLOTS * CHI_DIM) as f64;
    let mut ls = 0.0;
    for t in 0..NUM_SLOTS - 2 {
        for d in 0..CHI_DIM {
            let at = |k: usize| chi[(t + k) * CHI_DIM + d] as f64;
            let acc = at(2) - 2.0 * at(1) + at(0);
            ls += acc * acc;
            let ga = smooth * 2.0 * acc / n_acc;
            g[t * CHI_DIM + d] += ga;
            g[(t + 1) * CHI_DIM + d] -= 2.0 * ga;
            g[(t + 2) * CHI_DIM + d] += ga;
        }
    }
    let mut la = 0.0;
    for (i, (x, a)) in chi.iter().zip(anchor).enumerate() {
        let dev = (*x - *a) as f64;
        la += dev * dev;
        g[i] += anchor_w * 2.0 * dev / n;
    }
    terms.smooth = smooth * ls / n_acc + anchor_w * la / n;
    // Shape prior.
    let (b2, g_b2) = shape_prior(beta, &obj.beta_mean);
    terms.beta2 = b2;
    let g_beta = g_b2.iter().map(|g| obj.weights.prior_beta * g).collect();
    // Placement prior.
    let g_delta = match obj.placement {
        Some(w) if !delta.is_empty() => {
            let (v, g) = placement_prior(
                delta,
                obj.layout.placed_markers,
                w,
                obj.placement_scale_m,
                &obj.placement_weights,
            );
            terms.placement = v;
            g
        }
        _ => vec![0.0; delta.len()],
    };
    MotionSideGrad {
        chi: g,
        beta: g_beta,
        delta: g_delta,
    }
}
