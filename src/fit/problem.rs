//! The completion objective as an argmin problem over `[z (64), β (8), δyaw, δt (3)]`:
//!
//! ```text
//! L = ω_dense L_dense + ω_mocap L_mocap + ω_time L_time + λ_z ‖z‖² + λ_β ‖β‖²
//! ```
//!
//! with the decoded meshes moved into the capture frame by the segment's alignment and the small
//! rigid correction (δyaw about the vertical, δt). `L_dense` is the robust Chamfer of
//! [`crate::fit::chamfer`] averaged over the slots with a scan; `L_mocap` the mean squared distance
//! (m²) between observed markers and the model's marker points at the slots where they exist;
//! `L_time` the mean squared difference (s²) between decoded timestamps and slot times. Gradients
//! come from burn autodiff through the decoder and the body model; the Chamfer part enters as
//! `Σ v · ∂L_dense/∂v` with the per-vertex gradient formed from the nearest-neighbour pairs, which
//! stay fixed during an L-BFGS run (a smooth objective for the line search) and are recomputed
//! between runs (an ICP-style outer loop).
//! Cost and gradient are computed together and cached per parameter vector (argmin asks for
//! them separately).

use std::sync::{Arc, Mutex};

use argmin::core::{CostFunction, Error as ArgminError, Gradient};
use burn::tensor::{Device, Tensor, TensorData};

use crate::body::lbs::{BodyTensors, MarkerTensors};
use crate::body::model::NUM_BETAS;
use crate::decoder::model::Cvae;
use crate::decoder::train::chi_to_pose;
use crate::fit::chamfer::{Pairs, ScanSlot, chamfer_with_pairs, pairs};
use crate::math::Mat3;
use crate::motion::chi::{CHI_DIM, MAX_DURATION_S, NUM_SLOTS};

/// Parameter count of the prior fit: `[z (64), β (8), δyaw, δt (3)]`.
pub const NUM_PARAMS: usize = 64 + NUM_BETAS + 4;
/// Parameter count of the per-slot refinement: `[χ (100 × 124), β (8), δyaw, δt (3)]`.
pub const NUM_FREE_PARAMS: usize = NUM_SLOTS * CHI_DIM + NUM_BETAS + 4;

/// Per-slot refinement: χ itself is the unknown (no decoder), held near the prior fit's χ₀ and
/// smooth in time.
#[derive(Debug, Clone)]
pub struct FreeChi {
    /// χ₀ `[100 × 124]`: the prior fit's motion.
    pub anchor: Vec<f32>,
    /// Weight of the mean squared second difference of χ over the slots.
    pub smooth: f64,
    /// Weight of the mean squared distance to χ₀.
    pub anchor_w: f64,
}

/// One slot's Chamfer: slot, value, per-vertex gradient, refreshed pairs.
type SlotChamfer = (usize, f64, Vec<[f32; 3]>, Option<Pairs>);

/// Weights of the terms.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Weights {
    /// Dense (Chamfer).
    pub dense: f64,
    /// Markers.
    pub mocap: f64,
    /// Timestamps.
    pub time: f64,
    /// Latent prior.
    pub prior_z: f64,
    /// Shape prior.
    pub prior_beta: f64,
}

/// Values of the terms at a point.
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
    /// Refinement only: mean squared second difference of χ plus weighted distance to χ₀.
    pub smooth: f64,
    /// Mean squared length of the marker placement displacements (m²).
    pub placement: f64,
    /// Weighted total.
    pub total: f64,
}

/// Everything one stage of the fit evaluates against.
pub struct Objective {
    /// Device (autodiff).
    pub device: Device,
    /// Decoder on `device`.
    pub decoder: Cvae,
    /// Body vertices used by the dense term (a subset of the mesh in coarse stages).
    pub body: BodyTensors,
    /// Marker model, when markers are observed.
    pub markers: Option<MarkerTensors>,
    /// Scans per slot (possibly subsampled), `None` for empty slots.
    pub scans: Arc<Vec<Option<ScanSlot>>>,
    /// Observed markers `[100, M, 3]` and validity `[100, M, 1]` (capture frame).
    pub marker_obs: Option<(Tensor<3>, Tensor<3>, f32)>,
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
    /// Per-slot refinement instead of the decoder (parameters `[χ, β, δyaw, δt]`).
    pub free: Option<FreeChi>,
    /// Estimate per-marker placement displacements (rest frame, 3 per marker, appended to the
    /// parameters) under a Gaussian prior with this weight on their mean squared length (m²);
    /// `None`: the marker set's placement is used as is.
    pub placement: Option<f64>,
}

impl Objective {
    /// Length of the parameter vector.
    pub fn num_params(&self) -> usize {
        let core = if self.free.is_some() {
            NUM_SLOTS * CHI_DIM
        } else {
            64
        };
        let m = match (&self.placement, &self.markers) {
            (Some(_), Some(mt)) => 3 * mt.len(),
            _ => 0,
        };
        core + NUM_BETAS + 4 + m
    }
}

/// Mutable evaluation state.
#[derive(Default)]
pub struct EvalState {
    pairs: Vec<Option<Pairs>>,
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
}

/// The argmin problem (shares its state so the caller can read it after the run).
pub struct FitProblem {
    /// The objective.
    pub obj: Arc<Objective>,
    /// State.
    pub state: Arc<Mutex<EvalState>>,
}

fn t1(v: &[f64], device: &Device) -> Tensor<1> {
    Tensor::from_data(
        TensorData::new(v.iter().map(|x| *x as f32).collect::<Vec<f32>>(), [v.len()]),
        device,
    )
}

fn values(t: Tensor<1>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

impl Objective {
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

    /// Cost, gradient and terms at `p`.
    pub fn evaluate(&self, p: &[f64], st: &mut EvalState) -> (f64, Vec<f64>, Terms) {
        let t_model = std::time::Instant::now();
        let d = &self.device;
        let zn = if self.free.is_some() {
            NUM_SLOTS * CHI_DIM
        } else {
            64
        };
        let z = t1(&p[..zn], d).require_grad();
        let beta = t1(&p[zn..zn + 8], d).require_grad();
        let dyaw = t1(&p[zn + 8..zn + 9], d).require_grad();
        let dt = t1(&p[zn + 9..zn + 12], d).require_grad();
        let nd = p.len().saturating_sub(zn + 12);
        let delta = (nd > 0).then(|| t1(&p[zn + 12..], d).require_grad());
        let chi = match &self.free {
            Some(_) => z.clone().reshape([1, NUM_SLOTS, CHI_DIM]),
            None => self.decoder.decode(
                z.clone().reshape([1, 64]),
                beta.clone().reshape([1, NUM_BETAS]),
            ),
        };
        let (rot, tr) = chi_to_pose(chi.clone());
        let shaped = self.body.shape(beta.clone());
        let skel = BodyTensors::skeleton(shaped.joints.clone(), rot, tr);
        let (r, t) = self.rigid(dyaw.clone(), dt.clone());
        let to_capture = |x: Tensor<3>| {
            let [f, n, _] = x.dims();
            x.reshape([f * n, 3])
                .matmul(r.clone().transpose())
                .reshape([f, n, 3])
                + t.clone().reshape([1, 1, 3])
        };
        let mut terms = Terms::default();
        let mut total: Tensor<1> = Tensor::zeros([1], d);
        let scan_slots: Vec<usize> = (0..NUM_SLOTS)
            .filter(|&k| self.scans[k].is_some())
            .collect();
        if self.weights.dense > 0.0 && !scan_slots.is_empty() {
            let v = to_capture(BodyTensors::skin(
                shaped.vertices.clone(),
                self.body.weights(),
                &skel,
            ));
            let n = self.body.num_vertices();
            let vals = v
                .clone()
                .into_data()
                .try_to_vec::<f32>()
                .unwrap_or_default();
            let t_ch = std::time::Instant::now();
            if st.pairs.len() != NUM_SLOTS {
                st.pairs = vec![None; NUM_SLOTS];
            }
            let refresh = self.refresh_always || st.refresh_next;
            let robust = self.robust_m.map(|c| st.robust_override.unwrap_or(c));
            st.refresh_next = false;
            let verts_of = |k: usize| -> Vec<[f32; 3]> {
                (0..n)
                    .map(|i| {
                        [
                            vals[(k * n + i) * 3],
                            vals[(k * n + i) * 3 + 1],
                            vals[(k * n + i) * 3 + 2],
                        ]
                    })
                    .collect()
            };
            // Two threads over the slots.
            let results: Vec<SlotChamfer> = std::thread::scope(|s| {
                let chunks: Vec<Vec<usize>> = (0..2)
                    .map(|w| scan_slots.iter().copied().skip(w).step_by(2).collect())
                    .collect();
                let handles: Vec<_> = chunks
                    .into_iter()
                    .map(|slots| {
                        let old = &st.pairs;
                        let verts_of = &verts_of;
                        s.spawn(move || {
                            slots
                                .into_iter()
                                .filter_map(|k| {
                                    let scan = self.scans[k].as_ref()?;
                                    let verts = verts_of(k);
                                    let fresh = if refresh || old[k].is_none() {
                                        Some(pairs(scan, &verts))
                                    } else {
                                        None
                                    };
                                    let pr = fresh.as_ref().or(old[k].as_ref())?;
                                    let (val, g) = chamfer_with_pairs(scan, &verts, pr, robust);
                                    Some((k, val, g, fresh))
                                })
                                .collect::<Vec<_>>()
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .flat_map(|h| h.join().unwrap_or_default())
                    .collect()
            });
            let ns = scan_slots.len() as f32;
            let mut grad = vec![0.0f32; NUM_SLOTS * n * 3];
            let mut dense = 0.0f64;
            for (k, val, g, fresh) in results {
                dense += val / ns as f64;
                for (i, gi) in g.iter().enumerate() {
                    for a in 0..3 {
                        grad[(k * n + i) * 3 + a] = gi[a] / ns;
                    }
                }
                if let Some(f) = fresh {
                    st.pairs[k] = Some(f);
                }
            }
            st.chamfer_s += t_ch.elapsed().as_secs_f64();
            terms.dense = dense;
            let g = Tensor::<3>::from_data(TensorData::new(grad, [NUM_SLOTS, n, 3]), d);
            total = total + (v * g).sum().mul_scalar(self.weights.dense as f32);
        }
        if let (Some(mt), Some((obs, mask, count))) = (&self.markers, &self.marker_obs)
            && self.weights.mocap > 0.0
        {
            let m = to_capture(match &delta {
                Some(dl) => {
                    mt.posed_displaced(beta.clone(), dl.clone().reshape([mt.len(), 3]), &skel)
                }
                None => mt.posed(beta.clone(), &skel),
            });
            let r = (m - obs.clone()) * mask.clone();
            let l = (r.clone() * r).sum().div_scalar(count.max(1.0));
            terms.mocap = values(l.clone().detach())[0] as f64;
            total = total + l.mul_scalar(self.weights.mocap as f32);
        }
        if self.weights.time > 0.0 {
            let phi = chi
                .clone()
                .narrow(2, CHI_DIM - 1, 1)
                .reshape([NUM_SLOTS])
                .mul_scalar(MAX_DURATION_S);
            let target = t1(
                &self.times_s.iter().map(|x| *x as f64).collect::<Vec<_>>(),
                d,
            );
            let e = phi - target;
            let l = (e.clone() * e).mean();
            terms.time = values(l.clone().detach())[0] as f64;
            total = total + l.mul_scalar(self.weights.time as f32);
        }
        let b2 = (beta.clone() * beta.clone()).sum();
        terms.beta2 = values(b2.clone().detach())[0] as f64;
        total = total + b2.mul_scalar(self.weights.prior_beta as f32);
        match &self.free {
            None => {
                let z2 = (z.clone() * z.clone()).sum();
                terms.z2 = values(z2.clone().detach())[0] as f64;
                total = total + z2.mul_scalar(self.weights.prior_z as f32);
            }
            Some(f) => {
                let c = chi.reshape([NUM_SLOTS, CHI_DIM]);
                let acc = c.clone().narrow(0, 2, NUM_SLOTS - 2)
                    - c.clone().narrow(0, 1, NUM_SLOTS - 2).mul_scalar(2.0)
                    + c.clone().narrow(0, 0, NUM_SLOTS - 2);
                let anchor = Tensor::<2>::from_data(
                    TensorData::new(f.anchor.clone(), [NUM_SLOTS, CHI_DIM]),
                    d,
                );
                let dev = c - anchor;
                let l = (acc.clone() * acc).mean().mul_scalar(f.smooth as f32)
                    + (dev.clone() * dev).mean().mul_scalar(f.anchor_w as f32);
                terms.smooth = values(l.clone().detach())[0] as f64;
                total = total + l;
            }
        }
        if let (Some(dl), Some(w)) = (&delta, self.placement) {
            let l = (dl.clone() * dl.clone())
                .sum()
                .div_scalar((nd / 3).max(1) as f32);
            terms.placement = values(l.clone().detach())[0] as f64;
            total = total + l.mul_scalar(w as f32);
        }
        let grads = total.backward();
        let mut g = Vec::with_capacity(p.len());
        for (tensor, len) in [
            (z.grad(&grads), zn),
            (beta.grad(&grads), 8),
            (dyaw.grad(&grads), 1),
            (dt.grad(&grads), 3),
            (delta.as_ref().and_then(|x| x.grad(&grads)), nd),
        ] {
            match tensor {
                Some(x) => g.extend(values(x).into_iter().map(|v| v as f64)),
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
        let cost = if terms.total.is_finite() {
            terms.total
        } else {
            f64::MAX
        };
        if g.iter().any(|x| !x.is_finite()) {
            g.iter_mut().for_each(|x| *x = 0.0);
        }
        (cost, g, terms)
    }
}

impl EvalState {
    /// A fresh state that computes the pairs at its first evaluation.
    pub fn refreshing() -> Self {
        Self {
            refresh_next: true,
            ..Default::default()
        }
    }
}

impl FitProblem {
    fn eval_cached(&self, p: &[f64]) -> (f64, Vec<f64>) {
        let mut st = match self.state.lock() {
            Ok(s) => s,
            Err(poisoned) => poisoned.into_inner(),
        };
        if let Some((q, c, g, _)) = &st.cache
            && q.as_slice() == p
        {
            return (*c, g.clone());
        }
        let (c, g, terms) = self.obj.evaluate(p, &mut st);
        st.history.push(terms);
        if st.best.as_ref().is_none_or(|b| c < b.1) {
            st.best = Some((p.to_vec(), c));
        }
        st.cache = Some((p.to_vec(), c, g.clone(), terms));
        (c, g)
    }
}

impl CostFunction for FitProblem {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Self::Param) -> Result<f64, ArgminError> {
        Ok(self.eval_cached(p).0)
    }
}

impl Gradient for FitProblem {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, p: &Self::Param) -> Result<Vec<f64>, ArgminError> {
        Ok(self.eval_cached(p).1)
    }
}
