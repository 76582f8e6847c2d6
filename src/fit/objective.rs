//! The completion objective of one L-BFGS run, over a parameter vector of [`Layout`]:
//!
//! ```text
//! L = ω_dense L_dense + ω_mocap L_mocap + ω_time L_time + λ_z ‖z‖² + λ_β ‖β‖²
//!     (+ the refinement's smoothness and anchor, + the placement prior)
//! ```
//!
//! The motion (decoded from z, or χ itself in the refinement) drives the body model; meshes and
//! marker points move into the capture frame by the segment's alignment and the small rigid
//! correction (δyaw about the vertical, δt). Each term lives in its own file (`loss_*.rs`) behind
//! [`LossTerm`]; gradients come from burn autodiff through the decoder and the body model. Cost and
//! gradient are computed together (argmin asks for them separately: [`crate::fit::problem`]
//! caches them).

use std::sync::Arc;

use burn::tensor::{Device, Tensor, TensorData};

use crate::body::lbs::{BodyTensors, MarkerTensors, PosedSkeleton, Shaped};
use crate::decoder::model::Cvae;
use crate::decoder::train::chi_to_pose;
use crate::fit::FitError;
use crate::fit::chamfer::{Pairs, ScanSlot};
use crate::fit::data::MarkerObs;
use crate::fit::layout::{Layout, Motion};
use crate::fit::loss_dense::Dense;
use crate::fit::loss_markers::Markers;
use crate::fit::loss_priors::{FreeChi, Priors};
use crate::fit::loss_time::Time;
use crate::fit::weights::Weights;
use crate::math::Mat3;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};

/// Values of the terms at a point (unweighted, except `total`).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Terms {
    /// Chamfer (m², robust), mean over scan slots.
    pub dense: f64,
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
    pub body: BodyTensors,
    /// Marker model, when markers are observed.
    pub markers: Option<MarkerTensors>,
    /// Scans per slot (possibly subsampled), `None` for empty slots.
    pub scans: Arc<Vec<Option<ScanSlot>>>,
    /// Observed markers (capture frame).
    pub marker_obs: Option<MarkerObs>,
    /// Slot times (s).
    pub times_s: Vec<f32>,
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
    /// Seconds spent in nearest neighbours and Chamfer.
    pub chamfer_s: f64,
    /// Seconds spent in the decoder, body model and backward passes.
    pub model_s: f64,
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

/// The forward pass shared by the terms.
pub(crate) struct Forward {
    /// The motion block (z or χ), tracked.
    pub motion: Tensor<1>,
    /// β, tracked.
    pub beta: Tensor<1>,
    /// Placement displacements, tracked, when estimated.
    pub delta: Option<Tensor<1>>,
    /// χ `[1, 100, 124]`.
    pub chi: Tensor<3>,
    /// The shaped body.
    pub shaped: Shaped,
    /// The posed skeleton.
    pub skel: PosedSkeleton,
    rot: Tensor<2>,
    trans: Tensor<1>,
}

impl Forward {
    /// Canonical-frame points `[F, N, 3]` moved into the capture frame.
    pub fn to_capture(&self, x: Tensor<3>) -> Tensor<3> {
        let [f, n, _] = x.dims();
        x.reshape([f * n, 3])
            .matmul(self.rot.clone().transpose())
            .reshape([f, n, 3])
            + self.trans.clone().reshape([1, 1, 3])
    }
}

/// One term of the objective.
pub(crate) trait LossTerm {
    /// Writes the term's unweighted value into `terms` and returns its weighted loss, or `None`
    /// when the term is off.
    ///
    /// # Errors
    /// A failed evaluation (a worker that stopped, unreadable tensor data).
    fn add(
        &self,
        obj: &Objective,
        f: &Forward,
        st: &mut EvalState,
        terms: &mut Terms,
    ) -> Result<Option<Tensor<1>>, FitError>;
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

    /// Rotation and translation of capture_from_canonical as tensors, from the correction.
    fn rigid(&self, dyaw: Tensor<1>, dt: Tensor<1>) -> (Tensor<2>, Tensor<1>) {
        let d = &self.device;
        let yaw = dyaw.add_scalar(self.yaw0);
        let (c, s) = (yaw.clone().cos(), yaw.sin());
        let zero = Tensor::<1>::zeros([1], d);
        let one = Tensor::<1>::ones([1], d);
        let rz = Tensor::cat(
            vec![
                c.clone(),
                s.clone().neg(),
                zero.clone(),
                s,
                c,
                zero.clone(),
                zero.clone(),
                zero,
                one,
            ],
            0,
        )
        .reshape([3, 3]);
        let up = Tensor::<2>::from_data(
            TensorData::new(self.up.transpose().as_slice().to_vec(), [3, 3]),
            d,
        ); // row-major of `up`
        let r = up.clone().matmul(rz);
        let t = (t1(&self.t0.map(|x| x as f64), d) + dt).reshape([3, 1]);
        (r, up.matmul(t).reshape([3]))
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
        let motion = t1(v.motion(), d).require_grad();
        let beta = t1(v.beta(), d).require_grad();
        let dyaw = t1(&[v.dyaw()], d).require_grad();
        let dt = t1(&v.dt(), d).require_grad();
        let delta = (!v.placement().is_empty()).then(|| t1(v.placement(), d).require_grad());
        let chi = match self.layout.motion {
            Motion::FreeChi => motion.clone().reshape([1, NUM_SLOTS, CHI_DIM]),
            Motion::Latent(n) => self.decoder.decode(
                motion.clone().reshape([1, n]),
                beta.clone().reshape([1, v.beta().len()]),
            ),
        };
        let (rot, tr) = chi_to_pose(chi.clone());
        let shaped = self.body.shape(beta.clone());
        let skel = BodyTensors::skeleton(shaped.joints.clone(), rot, tr);
        let (r, t) = self.rigid(dyaw.clone(), dt.clone());
        let f = Forward {
            motion: motion.clone(),
            beta: beta.clone(),
            delta: delta.clone(),
            chi,
            shaped,
            skel,
            rot: r,
            trans: t,
        };
        let mut terms = Terms::default();
        let mut total: Tensor<1> = Tensor::zeros([1], d);
        let loss_terms: [&dyn LossTerm; 4] = [&Dense, &Markers, &Time, &Priors];
        for term in loss_terms {
            if let Some(l) = term.add(self, &f, st, &mut terms)? {
                total = total + l;
            }
        }
        let grads = total.backward();
        let mut g = Vec::with_capacity(p.len());
        for (tensor, len) in [
            (motion.grad(&grads), v.motion().len()),
            (beta.grad(&grads), v.beta().len()),
            (dyaw.grad(&grads), 1),
            (dt.grad(&grads), 3),
            (
                delta.as_ref().and_then(|x| x.grad(&grads)),
                v.placement().len(),
            ),
        ] {
            match tensor {
                Some(x) => g.extend(values(x)?.into_iter().map(|v| v as f64)),
                None => g.extend(std::iter::repeat_n(0.0, len)),
            }
        }
        terms.total = self.weights.dense * terms.dense
            + self.weights.mocap * terms.mocap
            + self.weights.time * terms.time
            + self.weights.prior_z * terms.z2
            + self.weights.prior_beta * terms.beta2
            + terms.smooth
            + self.placement.unwrap_or(0.0) * terms.placement;
        st.evals += 1;
        st.model_s += t_model.elapsed().as_secs_f64();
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
