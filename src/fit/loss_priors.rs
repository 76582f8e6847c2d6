//! The priors: `λ_β ‖β‖²` always (far steeper beyond ±[`BETA_BOUND`]); `λ_z ‖z‖²` on a latent
//! code; on the free χ of the refinement instead, the mean squared second difference over the slots (smoothness) and the mean squared
//! distance to the prior fit's χ₀ (anchor); and the placement prior, the mean squared length of
//! the marker displacements (m²) or, with a scale, their mean Geman–McClure penalty, when the
//! placement is estimated (`placement_prior`, plain values: both objective paths add it and its
//! gradient outside the burn graph).

use burn::tensor::{Device, Tensor, TensorData};

use crate::fit::FitError;
use crate::fit::layout::Motion;
use crate::fit::objective::{EvalState, Forward, LossTerm, Objective, Terms, scalar};
use crate::fit::residual::ResidualBasis;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};

/// Largest |β_k| of a plausible body (standard deviations of the body model's shape prior): the
/// shape prior rises [`BETA_WALL`] times more steeply beyond it. Real trials pushed β to ±16
/// (c3dorg_s28_bts_type1, whose RKNE/RANK fit 22–32 mm off where the set puts them).
pub const BETA_BOUND: f64 = 3.0;
/// How much steeper the shape prior is beyond [`BETA_BOUND`].
pub const BETA_WALL: f64 = 1e4;

/// The shape prior `Σ (β_k − μ_k)² + W Σ max(0, |β_k| − B)²` and its gradient with respect to β.
pub(crate) fn shape_prior(beta: &[f64], mean: &[f64]) -> (f64, Vec<f64>) {
    let mut value = 0.0;
    let grad = beta
        .iter()
        .zip(mean)
        .map(|(b, m)| {
            let over = (b.abs() - BETA_BOUND).max(0.0);
            value += (b - m) * (b - m) + BETA_WALL * over * over;
            2.0 * (b - m) + 2.0 * BETA_WALL * over * b.signum()
        })
        .collect();
    (value, grad)
}

/// Refinement: χ itself (or a residual added to χ₀ in a cosine basis) is the unknown (no
/// decoder), held near the prior fit's χ₀ and smooth in time.
#[derive(Debug, Clone)]
pub struct FreeChi {
    /// χ₀ `[100 × 124]`: the prior fit's motion.
    pub anchor: Tensor<2>,
    /// χ₀ and the basis as plain values, with a residual layout (evaluated without burn).
    pub plain: Option<ResidualBasis>,
    /// Weight of the mean squared second difference of χ over the slots.
    pub smooth: f64,
    /// Weight of the mean squared distance to χ₀.
    pub anchor_w: f64,
}

impl FreeChi {
    /// The regularisers around χ₀ (`NUM_SLOTS × CHI_DIM` values), with a basis of `k` cosines
    /// when `k > 0`.
    pub fn new(anchor: &[f32], k: usize, smooth: f64, anchor_w: f64, device: &Device) -> Self {
        Self {
            anchor: Tensor::<2>::from_data(
                TensorData::new(anchor.to_vec(), [NUM_SLOTS, CHI_DIM]),
                device,
            ),
            plain: (k > 0).then(|| ResidualBasis {
                anchor: anchor.to_vec(),
                basis: crate::decoder::model::dct_basis(k),
                k,
            }),
            smooth,
            anchor_w,
        }
    }
}

/// The prior terms.
pub(crate) struct Priors;

impl LossTerm for Priors {
    fn add(
        &self,
        obj: &Objective,
        f: &Forward,
        _st: &mut EvalState,
        terms: &mut Terms,
    ) -> Result<Option<Tensor<1>>, FitError> {
        let mean: Vec<f32> = obj.beta_mean.iter().map(|b| *b as f32).collect();
        let n = mean.len();
        let db = f.beta.clone()
            - Tensor::<1>::from_data(TensorData::new(mean, [n]), &obj.device)
                .reshape(f.beta.dims());
        let over = (f.beta.clone().abs() - BETA_BOUND as f32).clamp_min(0.0);
        let b2 = (db.clone() * db).sum() + (over.clone() * over).sum().mul_scalar(BETA_WALL as f32);
        terms.beta2 = scalar(b2.clone())?;
        let mut total = b2.mul_scalar(obj.weights.prior_beta as f32);
        match (obj.layout.motion, &obj.free) {
            (Motion::Latent(_), _) => {
                let z2 = (f.motion.clone() * f.motion.clone()).sum();
                terms.z2 = scalar(z2.clone())?;
                total = total + z2.mul_scalar(obj.weights.prior_z as f32);
            }
            (Motion::FreeChi | Motion::Residual(_), Some(free)) => {
                let c = f.chi.clone().reshape([NUM_SLOTS, CHI_DIM]);
                let acc = c.clone().narrow(0, 2, NUM_SLOTS - 2)
                    - c.clone().narrow(0, 1, NUM_SLOTS - 2).mul_scalar(2.0)
                    + c.clone().narrow(0, 0, NUM_SLOTS - 2);
                let dev = c - free.anchor.clone();
                let l = (acc.clone() * acc).mean().mul_scalar(free.smooth as f32)
                    + (dev.clone() * dev).mean().mul_scalar(free.anchor_w as f32);
                terms.smooth = scalar(l.clone())?;
                total = total + l;
            }
            (Motion::FreeChi | Motion::Residual(_), None) => return Err(FitError::MissingAnchor),
        }
        Ok(Some(total))
    }
}

/// The placement prior of displacements `delta` (3 per marker, m) over `m` markers: its value and
/// the gradient of `w ×` it. Without a scale the value is the mean squared displacement length;
/// with a finite scale c (m) each marker's squared length s counts as the Geman–McClure c²s / (c² + s):
/// the same near zero, bounded by c² far from it, so that a few markers far from the centre move
/// there without the shape and the other markers taking a share of their move. `weights` (one per
/// marker; empty: all 1) scales each marker's part, as for the outliers a calibration relaxes.
pub(crate) fn placement_prior(
    delta: &[f64],
    m: usize,
    w: f64,
    scale_m: Option<f64>,
    weights: &[f64],
) -> (f64, Vec<f64>) {
    let m = m.max(1) as f64;
    let weight = |i: usize| weights.get(i).copied().unwrap_or(1.0);
    let Some(c2) = scale_m.filter(|c| c.is_finite() && *c > 0.0).map(|c| c * c) else {
        if weights.is_empty() {
            let value = delta.iter().map(|x| x * x).sum::<f64>() / m;
            return (value, delta.iter().map(|x| w * 2.0 * x / m).collect());
        }
        let value = delta
            .chunks(3)
            .enumerate()
            .map(|(i, d)| weight(i) * d.iter().map(|x| x * x).sum::<f64>())
            .sum::<f64>()
            / m;
        let grad = delta
            .iter()
            .enumerate()
            .map(|(j, x)| w * weight(j / 3) * 2.0 * x / m)
            .collect();
        return (value, grad);
    };
    let mut value = 0.0;
    let mut grad = vec![0.0; delta.len()];
    for (i, (d, g)) in delta.chunks(3).zip(grad.chunks_mut(3)).enumerate() {
        let k = weight(i);
        let s: f64 = k * d.iter().map(|x| x * x).sum::<f64>();
        value += c2 * s / (c2 + s);
        // d/ds of c²s / (c² + s) = c⁴ / (c² + s)²; ds/dx = 2kx.
        let ds = (c2 / (c2 + s)).powi(2);
        for (x, gx) in d.iter().zip(g.iter_mut()) {
            *gx = w * 2.0 * k * x * ds / m;
        }
    }
    (value / m, grad)
}

#[cfg(test)]
mod tests {
    use super::{BETA_BOUND, BETA_WALL, placement_prior, shape_prior};

    #[test]
    fn the_shape_prior_is_quadratic_inside_the_bound_and_steep_beyond() {
        let mean = [0.5, 0.0, -1.0];
        // Inside ±BETA_BOUND: the plain squared distance to the mean.
        let inside = [2.9, -1.0, 0.0];
        let (v, g) = shape_prior(&inside, &mean);
        assert!((v - (2.4f64.powi(2) + 1.0 + 1.0)).abs() < 1e-12, "{v}");
        assert!(
            (g[0] - 4.8).abs() < 1e-12 && (g[2] - 2.0).abs() < 1e-12,
            "{g:?}"
        );
        // 0.5 beyond the bound on either side costs BETA_WALL × 0.25 more.
        let (v_out, _) = shape_prior(&[BETA_BOUND + 0.5, -1.0, 0.0], &mean);
        let quad = (BETA_BOUND + 0.5 - 0.5f64).powi(2) + 2.0;
        assert!((v_out - quad - BETA_WALL * 0.25).abs() < 1e-6, "{v_out}");
        let (v_neg, _) = shape_prior(&[0.0, -BETA_BOUND - 0.5, 0.0], &[0.0; 3]);
        assert!((v_neg - (BETA_BOUND + 0.5).powi(2) - BETA_WALL * 0.25).abs() < 1e-6);
        // The gradient against central differences, inside and beyond.
        let beta = [3.4, -3.2, 1.0];
        let (_, g) = shape_prior(&beta, &mean);
        for i in 0..3 {
            let h = 1e-6;
            let (mut a, mut b) = (beta, beta);
            a[i] += h;
            b[i] -= h;
            let fd = (shape_prior(&a, &mean).0 - shape_prior(&b, &mean).0) / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-4 * (1.0 + fd.abs()),
                "{i}: {fd} vs {}",
                g[i]
            );
        }
    }

    #[test]
    fn a_relaxed_marker_costs_its_weight_and_the_gradient_follows() {
        let delta = [0.01, -0.02, 0.005, 0.06, 0.0, 0.08];
        let (plain, g_plain) = placement_prior(&delta, 2, 1.0, None, &[]);
        let (ones, g_ones) = placement_prior(&delta, 2, 1.0, None, &[1.0, 1.0]);
        assert!((plain - ones).abs() < 1e-15);
        assert_eq!(g_plain, g_ones);
        let (relaxed, _) = placement_prior(&delta, 2, 1.0, None, &[1.0, 0.1]);
        let first: f64 = delta[..3].iter().map(|x| x * x).sum();
        let second: f64 = delta[3..].iter().map(|x| x * x).sum();
        assert!(
            (relaxed - (first + 0.1 * second) / 2.0).abs() < 1e-12,
            "{relaxed}"
        );
        for scale in [None, Some(0.02)] {
            check_placement_gradient(&delta, 2.0, scale, &[0.1, 1.0]);
        }
    }

    /// The placement prior's gradient (of w × the value) at `delta` (two markers) against
    /// central differences.
    fn check_placement_gradient(delta: &[f64; 6], w: f64, scale: Option<f64>, weights: &[f64]) {
        let (_, g) = placement_prior(delta, 2, w, scale, weights);
        for i in 0..delta.len() {
            let h = 1e-7;
            let (mut a, mut b) = (*delta, *delta);
            a[i] += h;
            b[i] -= h;
            let fd = w
                * (placement_prior(&a, 2, 1.0, scale, weights).0
                    - placement_prior(&b, 2, 1.0, scale, weights).0)
                / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-6 * (1.0 + fd.abs()),
                "{i}: {fd} vs {}",
                g[i]
            );
        }
    }

    #[test]
    fn the_robust_placement_prior_is_the_gaussian_near_zero_and_bounded_far() {
        let c = 0.02;
        // Two markers: one 1 mm off, one 10 cm off.
        let delta = [0.001, 0.0, 0.0, 0.0, 0.06, 0.08];
        let (gauss, _) = placement_prior(&delta[..3], 1, 1.0, None, &[]);
        let (robust, _) = placement_prior(&delta[..3], 1, 1.0, Some(c), &[]);
        assert!((robust - gauss).abs() < 0.01 * gauss, "{robust} vs {gauss}");
        let (far, _) = placement_prior(&delta[3..], 1, 1.0, Some(c), &[]);
        assert!(far < c * c && far > 0.9 * c * c, "{far}");
        assert_eq!(
            placement_prior(&delta, 2, 1.0, Some(f64::INFINITY), &[]),
            placement_prior(&delta, 2, 1.0, None, &[])
        );
        check_placement_gradient(&delta, 3.0, Some(c), &[]);
    }
}
