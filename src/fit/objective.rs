//! The completion objective of one L-BFGS run, over a parameter vector of [`Layout`]:
//!
//! ```text
//! L = ω_dense L_dense + ω_mocap L_mocap + ω_time L_time + λ_z ‖z‖² + λ_β ‖β‖²
//!     (+ the refinement's smoothness and anchor, + the placement prior)
//! ```
//!
//! The motion (decoded from z, or χ itself in the refinement) drives the body model; meshes and
//! marker points move into the capture frame by the segment's alignment and the small rigid
//! correction (δyaw about the vertical, δt). Each term lives in its own file (`loss_*.rs`).
//!
//! Two halves, one backward pass each: the decoder side (z, β → χ, the time term and the priors)
//! runs in burn with autodiff; the body side (χ to rotations, shape, forward kinematics, skinning,
//! the capture transform, the dense and marker terms) runs in plain Rust with analytic gradients
//! ([`crate::motion::chi_pose`], [`crate::body::skin_grad`], [`crate::body::fk_grad`]), over only
//! the points each term needs: the dense term skins the stage's vertices at the slots with a
//! scan, the marker term the marker points at the slots with a marker. The body side's gradient
//! with respect to χ enters the burn graph as `Σ χ ⊙ ∂L/∂χ`, so that one burn backward pass
//! carries it through the decoder. Cost and gradient are computed together
//! (argmin asks for them separately: [`crate::fit::problem`] caches them).

use std::sync::Arc;

use burn::tensor::{Device, Tensor, TensorData};

use crate::body::marker_points::MarkerPoints;
use crate::body::model::NUM_BETAS;
use crate::body::skin_grad::{Affine, BodyPoints, ShapeBasis};
use crate::decoder::model::Cvae;
use crate::fit::FitError;
use crate::fit::chamfer::{Pairs, ScanSlot};
use crate::fit::data::MarkerObs;
use crate::fit::floor::Floor;
use crate::fit::layout::{Layout, Motion};
use crate::fit::loss_priors::{FreeChi, Priors, placement_prior};
use crate::fit::loss_time::Time;
use crate::fit::weights::Weights;
use crate::math::Mat3;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};

/// Values of the terms at a point (unweighted, except `total`).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Terms {
    /// Chamfer (m², robust), mean over scan slots.
    pub dense: f64,
    /// The floor term (m², weighted as in [`crate::fit::floor`]), mean over scan slots; it
    /// weighs with the dense term.
    pub floor: f64,
    /// Marker mean squared distance (m²).
    pub mocap: f64,
    /// Timestamp mean squared error (s²).
    pub time: f64,
    /// ‖z‖².
    pub z2: f64,
    /// ‖β‖².
    pub beta2: f64,
    /// Refinement only: weighted mean squared second difference of χ plus weighted distance to χ₀.
    pub smooth: f64,
    /// Mean squared length of the marker placement displacements (m²).
    pub placement: f64,
    /// Weighted total.
    pub total: f64,
}

/// Everything one run of the fit evaluates against.
pub struct Objective {
    /// Device (autodiff).
    pub device: Device,
    /// Decoder on `device`.
    pub decoder: Cvae,
    /// The parameter layout.
    pub layout: Layout,
    /// Body vertices used by the dense term (a subset of the mesh in coarse stages).
    pub body: BodyPoints,
    /// The rest joints' shape basis.
    pub joints: ShapeBasis,
    /// Marker model, when markers are observed.
    pub markers: Option<MarkerPoints>,
    /// Scans per slot (possibly subsampled), `None` for empty slots.
    pub scans: Arc<Vec<Option<ScanSlot>>>,
    /// The floor the scans show, for the floor term (`None`: off).
    pub floor: Option<Arc<Floor>>,
    /// Observed markers (capture frame).
    pub marker_obs: Option<MarkerObs>,
    /// Slot times (s).
    pub times_s: Vec<f32>,
    /// Where each slot's scan lies between slots: the model is compared with it at
    /// `(1 − α)·slot + α·j` (transforms blended linearly); `None` at the slot's own time.
    pub scan_blend: Vec<Option<(usize, f32)>>,
    /// Fixed part of capture_from_canonical: up rotation, base yaw and translation.
    pub up: Mat3,
    /// Base heading (radians).
    pub yaw0: f32,
    /// Base translation (m).
    pub t0: [f32; 3],
    /// Term weights.
    pub weights: Weights,
    /// Robust kernel scale (m) of the Chamfer; `None` for the plain one.
    pub robust_m: Option<f32>,
    /// Refresh the nearest-neighbour pairs at every evaluation (else only when the state asks).
    pub refresh_always: bool,
    /// The refinement's regularisers (with [`Motion::FreeChi`]).
    pub free: Option<FreeChi>,
    /// Weight of the placement prior (the mean squared displacement, m²), when the layout has a
    /// placement block.
    pub placement: Option<f64>,
    /// Scale (m) of the placement prior's robust form (`None`: quadratic; see
    /// [`FitOptions::placement_scale_m`](crate::fit::FitOptions::placement_scale_m)).
    pub placement_scale_m: Option<f64>,
    /// The placement prior's weight per marker (empty: all 1; see
    /// [`FitOptions::relaxed_markers`](crate::fit::FitOptions::relaxed_markers)).
    pub placement_weights: Vec<f64>,
    /// Mean of the shape prior ‖β − β̄‖² (a subject's shape, else zero).
    pub beta_mean: [f64; NUM_BETAS],
}

/// Mutable evaluation state of one run.
#[derive(Default)]
pub struct EvalState {
    /// Nearest-neighbour pairs per slot (fixed within an L-BFGS run).
    pub(crate) pairs: Vec<Option<Pairs>>,
    evals: usize,
    /// Recompute the nearest-neighbour pairs at the next evaluation.
    pub refresh_next: bool,
    /// Robust kernel scale for this round (graduated: large first), replacing the objective's.
    pub robust_override: Option<f32>,
    /// The last evaluated point: parameters, cost, gradient, terms.
    pub cache: Option<(Vec<f64>, f64, Vec<f64>, Terms)>,
    /// The best evaluated point so far.
    pub best: Option<(Vec<f64>, f64)>,
    /// Cost of every evaluation.
    pub history: Vec<Terms>,
    /// Seconds in the dense term: skinning at the scan slots, nearest neighbours, Chamfer and
    /// the skinning's backward.
    pub dense_s: f64,
    /// Seconds spent in the decoder, body model and backward passes.
    pub model_s: f64,
    /// Of `model_s`, seconds in the burn half (decoder, time term, priors, and their backward).
    pub decoder_s: f64,
    /// Evaluations whose cost was not finite (treated as infinite).
    pub non_finite: usize,
}

impl EvalState {
    /// A fresh state that computes the pairs at its first evaluation.
    pub fn refreshing() -> Self {
        Self {
            refresh_next: true,
            ..Default::default()
        }
    }

    /// Evaluations so far.
    pub fn evaluations(&self) -> usize {
        self.evals
    }
}

/// The decoder side of the forward pass (burn tensors, tracked), for the time term and priors.
pub(crate) struct Forward {
    /// The motion block (z or χ), tracked.
    pub motion: Tensor<1>,
    /// β, tracked.
    pub beta: Tensor<1>,
    /// χ `[1, 100, 124]`.
    pub chi: Tensor<3>,
}

/// A term on the decoder side.
pub(crate) trait LossTerm {
    /// Writes the term's unweighted value into `terms` and returns its weighted loss, or `None`
    /// when the term is off.
    ///
    /// # Errors
    /// Unreadable tensor data.
    fn add(
        &self,
        obj: &Objective,
        f: &Forward,
        st: &mut EvalState,
        terms: &mut Terms,
    ) -> Result<Option<Tensor<1>>, FitError>;
}

/// The body side of the forward pass: the shape and every slot's skinning transforms (capture
/// frame).
pub(crate) struct Posed {
    /// β.
    pub beta: [f32; NUM_BETAS],
    /// Placement displacements per marker, when estimated.
    pub delta: Option<Vec<[f32; 3]>>,
    /// `[100, 22]` skinning transforms into the capture frame.
    pub transforms: Vec<Affine>,
}

/// The body side's gradient, accumulated by the terms.
pub(crate) struct BodyGrad {
    /// With respect to the skinning transforms, `[100, 22]`.
    pub transforms: Vec<Affine>,
    /// With respect to β (through the rest shape).
    pub beta: [f64; NUM_BETAS],
    /// With respect to the placement displacements, `[M]`.
    pub delta: Vec<[f32; 3]>,
}

/// A term on the body side.
pub(crate) trait BodyTerm {
    /// Writes the term's unweighted value into `terms`, adds the weighted term's gradient to
    /// `grad` and returns the weighted value (0 when the term is off).
    ///
    /// # Errors
    /// A nearest-neighbour worker that stopped.
    fn add(
        &self,
        obj: &Objective,
        posed: &Posed,
        st: &mut EvalState,
        terms: &mut Terms,
        grad: &mut BodyGrad,
    ) -> Result<f64, FitError>;
}

/// A vector as a tensor.
pub(crate) fn t1(v: &[f64], device: &Device) -> Tensor<1> {
    Tensor::from_data(
        TensorData::new(v.iter().map(|x| *x as f32).collect::<Vec<f32>>(), [v.len()]),
        device,
    )
}

/// A tensor's values.
///
/// # Errors
/// [`FitError::Tensor`] when the data cannot be read as `f32`.
pub(crate) fn values<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>, FitError> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| FitError::Tensor(format!("{e:?}")))
}

/// A one-element tensor's value.
pub(crate) fn scalar(t: Tensor<1>) -> Result<f64, FitError> {
    values(t.detach())?
        .first()
        .map(|v| *v as f64)
        .ok_or_else(|| FitError::Tensor("empty scalar".into()))
}

impl Objective {
    /// Length of the parameter vector.
    pub fn num_params(&self) -> usize {
        self.layout.len()
    }

    /// Where slot `k`'s scan lies between slots ([`Objective::scan_blend`]).
    pub fn blend_of(&self, k: usize) -> Option<(usize, f32)> {
        self.scan_blend.get(k).copied().flatten()
    }

    /// Cost, gradient and terms at `p` (of [`Objective::layout`]).
    ///
    /// # Errors
    /// A vector of the wrong length, a non-finite gradient at a finite cost
    /// ([`FitError::NonFinite`]), a nearest-neighbour worker that stopped. A non-finite cost is
    /// returned as `f64::MAX` (so that a line search steps back) and counted in the state.
    pub fn evaluate(
        &self,
        p: &[f64],
        st: &mut EvalState,
    ) -> Result<(f64, Vec<f64>, Terms), FitError> {
        if p.len() != self.layout.len() {
            return Err(FitError::Layout {
                expected: self.layout.len(),
                got: p.len(),
            });
        }
        let t_model = std::time::Instant::now();
        let d = &self.device;
        let v = self.layout.view(p);
        let mut terms = Terms::default();
        let plain = match (self.layout.motion, &self.free) {
            (Motion::Residual(_), Some(free)) => free.plain.as_ref().map(|b| (free, b)),
            (Motion::Residual(_), None) => return Err(FitError::MissingAnchor),
            _ => None,
        };
        if let Some((free, basis)) = plain {
            // The refinement's residual: no burn graph.
            let chi_v = basis.chi(v.motion());
            let mut decoder_s = t_model.elapsed().as_secs_f64();
            let body = self.body_side(&v, &chi_v, st, &mut terms)?;
            let t_dec = std::time::Instant::now();
            let ms = crate::fit::residual::motion_side(
                self,
                free,
                &chi_v,
                &body.pull,
                v.beta(),
                v.placement(),
                &mut terms,
            );
            let mut g = basis.backward(&ms.chi);
            g.extend((0..NUM_BETAS).map(|k| ms.beta[k] + body.beta[k]));
            g.push(body.yaw);
            g.extend(body.dt);
            g.extend(
                ms.delta
                    .iter()
                    .zip(body.delta.iter().flatten())
                    .map(|(a, b)| a + *b as f64),
            );
            decoder_s += t_dec.elapsed().as_secs_f64();
            return self.finish(g, terms, st, t_model, decoder_s);
        }
        // Decoder side, forward.
        let motion = t1(v.motion(), d).require_grad();
        let beta_t = t1(v.beta(), d).require_grad();
        let chi = match self.layout.motion {
            Motion::FreeChi => motion.clone().reshape([1, NUM_SLOTS, CHI_DIM]),
            // Evaluated without burn above.
            Motion::Residual(_) => return Err(FitError::MissingAnchor),
            Motion::Latent(n) => self.decoder.decode(
                motion.clone().reshape([1, n]),
                beta_t.clone().reshape([1, v.beta().len()]),
            ),
        };
        let chi_v = values(chi.clone())?;
        let mut decoder_s = t_model.elapsed().as_secs_f64();
        let body = self.body_side(&v, &chi_v, st, &mut terms)?;
        // Decoder side: its own terms plus the body's pull on the pose, backward.
        let t_dec = std::time::Instant::now();
        let pull = Tensor::<3>::from_data(TensorData::new(body.pull.clone(), chi.dims()), d);
        let mut total = (chi.clone() * pull).sum();
        let f = Forward {
            motion: motion.clone(),
            beta: beta_t.clone(),
            chi,
        };
        let decoder_terms: [&dyn LossTerm; 2] = [&Time, &Priors];
        for term in decoder_terms {
            if let Some(l) = term.add(self, &f, st, &mut terms)? {
                total = total + l;
            }
        }
        let grads = total.backward();
        let mut g = Vec::with_capacity(p.len());
        let block = |g: &mut Vec<f64>, t: Option<Tensor<1>>, len: usize| -> Result<(), FitError> {
            match t {
                Some(x) => g.extend(values(x)?.into_iter().map(|v| v as f64)),
                None => g.extend(std::iter::repeat_n(0.0, len)),
            }
            Ok(())
        };
        block(&mut g, motion.grad(&grads), v.motion().len())?;
        block(&mut g, beta_t.grad(&grads), v.beta().len())?;
        let nb = v.motion().len();
        for k in 0..NUM_BETAS {
            g[nb + k] += body.beta[k];
        }
        g.push(body.yaw);
        g.extend(body.dt);
        let n_delta = v.placement().len();
        let prior = match self.placement {
            Some(w) if n_delta > 0 => {
                let (value, g) = placement_prior(
                    v.placement(),
                    self.layout.placed_markers,
                    w,
                    self.placement_scale_m,
                    &self.placement_weights,
                );
                terms.placement = value;
                g
            }
            _ => vec![0.0; n_delta],
        };
        g.extend(prior);
        let off = g.len() - n_delta;
        for (i, dl) in body.delta.iter().enumerate() {
            for a in 0..3 {
                g[off + 3 * i + a] += dl[a] as f64;
            }
        }
        decoder_s += t_dec.elapsed().as_secs_f64();
        self.finish(g, terms, st, t_model, decoder_s)
    }

    /// The weighted total, the state's counters and the checks of one evaluation.
    fn finish(
        &self,
        mut g: Vec<f64>,
        mut terms: Terms,
        st: &mut EvalState,
        t_model: std::time::Instant,
        decoder_s: f64,
    ) -> Result<(f64, Vec<f64>, Terms), FitError> {
        terms.total = self.weights.dense * (terms.dense + terms.floor)
            + self.weights.mocap * terms.mocap
            + self.weights.time * terms.time
            + self.weights.prior_z * terms.z2
            + self.weights.prior_beta * terms.beta2
            + terms.smooth
            + self.placement.unwrap_or(0.0) * terms.placement;
        st.evals += 1;
        st.model_s += t_model.elapsed().as_secs_f64();
        st.decoder_s += decoder_s;
        if !terms.total.is_finite() {
            // A trial step of the line search that left the valid range: an infinite cost makes
            // it step back. Counted, and reported by the stage driver.
            st.non_finite += 1;
            g.iter_mut().for_each(|x| *x = 0.0);
            return Ok((f64::MAX, g, terms));
        }
        if g.iter().any(|x| !x.is_finite()) {
            return Err(FitError::NonFinite {
                what: "gradient",
                evaluation: st.evals,
            });
        }
        Ok((terms.total, g, terms))
    }
}
