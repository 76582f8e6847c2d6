//! Completion (`complete4d fit`): for each segment, the data on the 100 slots, an initial
//! alignment, then L-BFGS (More–Thuente line search) over the latent code z, the shape β and a small
//! rigid correction, under the Chamfer, marker, time and prior terms of [`problem`].
//!
//! Stages, coarse before fine: with markers, a markers-only stage first (they carry
//! correspondences, so it lands in the right basin quickly); with scans, a coarse dense stage (every
//! 4th mesh vertex, at most 1000 points per scan) and a fine one (all vertices, at most 4000 points
//! per scan), each a few rounds of (recompute the nearest-neighbour pairs, L-BFGS with the pairs
//! fixed). Robustness: every alignment hypothesis is tried with z = 0 and a few prior samples, and
//! the two best starts are optimised in the first stage (one when the pelvis markers fix the
//! heading). Term weights balance the gradient norms with respect to (z, β) at the start of each
//! stage (seed ref. [42]); ω_mocap = 0 without markers, ω_dense = 0 without scans.

pub mod chamfer;
pub mod problem;

use std::sync::{Arc, Mutex};
use std::time::Instant;

use argmin::core::{Executor, State, TerminationReason, TerminationStatus};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::body::lbs::{BodyTensors, MarkerTensors};
use crate::body::markers::{Marker, MarkerSet};
use crate::body::model::BodyModel;
use crate::capture::align::{Alignment, initial_alignments, up_rotation};
use crate::capture::resample::{DataSelection, SlotData, resample_segment};
use crate::capture::{Capture, Segment};
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fit::chamfer::ScanSlot;
use crate::fit::problem::{EvalState, FitProblem, FreeChi, NUM_PARAMS, Objective, Terms, Weights};
use crate::math::{Mat3, Vec3};
use crate::motion::chi::{CHI_DIM, NUM_SLOTS, decode};
use crate::warnings::Warnings;

/// Fit settings.
#[derive(Debug, Clone, Serialize)]
pub struct FitOptions {
    /// Data selection (scans, markers, frames, points, observe-first).
    #[serde(skip)]
    pub selection: DataSelection,
    /// Marker set name or path (else the calibration's, else `qualisys16`).
    pub marker_set: Option<String>,
    /// Marker labels to leave out of the fit (for held-out evaluation).
    pub exclude_markers: Vec<String>,
    /// Markers-stage L-BFGS iterations.
    pub iters_markers: u64,
    /// Dense-only initial stage (no markers to start from): rounds, iterations per round and
    /// scan points per slot.
    pub outer_init: usize,
    /// Iterations per initial round.
    pub iters_init: u64,
    /// Scan points per slot in the initial stage.
    pub init_points: usize,
    /// Coarse stage: rounds of (pair refresh, L-BFGS).
    pub outer_coarse: usize,
    /// L-BFGS iterations per coarse round.
    pub iters_coarse: u64,
    /// Fine stage rounds.
    pub outer_fine: usize,
    /// L-BFGS iterations per fine round.
    pub iters_fine: u64,
    /// Scan points per slot in the coarse stage.
    pub coarse_points: usize,
    /// Scan points per slot in the fine stage.
    pub fine_points: usize,
    /// Prior samples of z tried besides z = 0.
    pub z_samples: usize,
    /// Robust Chamfer scale (m).
    pub robust_m: f32,
    /// Latent prior weight.
    pub prior_z: f64,
    /// Shape prior weight.
    pub prior_beta: f64,
    /// Estimate the subject's marker placement (a displacement per marker, rest frame) after the
    /// first markers stage: weight of its Gaussian prior relative to the marker term, per m² of
    /// mean squared displacement (`None`: use the marker set as placed).
    pub placement: Option<f64>,
    /// Per-slot refinement after the prior fit: L-BFGS iterations (0: off).
    pub refine_iters: u64,
    /// Refinement: weight of the mean squared second difference of χ.
    pub refine_smooth: f64,
    /// Refinement: weight of the mean squared distance to the prior fit's χ.
    pub refine_anchor: f64,
    /// Start from the codes of typical gaits (walks forward and backward, runs, side steps) too.
    pub library_starts: bool,
    /// Refinement runs only when at least this many slots carry data: with fewer, the free χ
    /// follows a handful of observations and the empty slots in between drift.
    pub refine_min_slots: usize,
    /// Seed.
    pub seed: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            selection: DataSelection {
                scans: true,
                markers: true,
                ..Default::default()
            },
            marker_set: None,
            exclude_markers: Vec::new(),
            iters_markers: 200,
            outer_init: 16,
            iters_init: 15,
            init_points: 300,
            outer_coarse: 5,
            iters_coarse: 8,
            outer_fine: 2,
            iters_fine: 6,
            coarse_points: 1000,
            fine_points: 4000,
            z_samples: 3,
            robust_m: 0.05,
            prior_z: 2e-4,
            prior_beta: 2e-4,
            placement: None,
            refine_iters: 150,
            refine_smooth: 10.0,
            refine_anchor: 0.1,
            refine_min_slots: 10,
            library_starts: true,
            seed: 1,
        }
    }
}

/// One L-BFGS stage's record.
#[derive(Debug, Clone, Serialize)]
pub struct StageLog {
    /// Name.
    pub name: String,
    /// Iterations.
    pub iterations: u64,
    /// Cost evaluations.
    pub evaluations: usize,
    /// Why it stopped.
    pub stop: String,
    /// Term weights used.
    pub weights: Weights,
    /// Terms at the start and at the end.
    pub start: Terms,
    /// Terms at the end.
    pub end: Terms,
    /// Wall time (s).
    pub seconds: f64,
    /// Of which nearest neighbours and Chamfer (s).
    pub chamfer_s: f64,
    /// Of which decoder, body model and backward (s).
    pub model_s: f64,
    /// Total cost per evaluation.
    pub history: Vec<f64>,
}

/// A fitted segment.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentFit {
    /// Segment.
    pub segment: Segment,
    /// Latent code.
    pub z: Vec<f32>,
    /// Shape.
    pub beta: [f32; 8],
    /// capture_from_canonical: `p_c = up (R_z(yaw) p + t)`.
    pub yaw: f32,
    /// Translation (m).
    pub translation: [f32; 3],
    /// Up rotation (row-major).
    pub up: [[f32; 3]; 3],
    /// The initial alignment chosen.
    pub initial: Alignment,
    /// Decoded χ.
    #[serde(skip)]
    pub chi: Vec<f32>,
    /// Slot times (s from the segment start).
    pub times_s: Vec<f32>,
    /// Stages.
    pub stages: Vec<StageLog>,
    /// Seconds: resampling and alignment, optimisation.
    pub seconds_prepare: f64,
    /// Seconds of optimisation (all stages and starts).
    pub seconds_optimise: f64,
    /// Markers used (labels).
    pub markers_used: Vec<String>,
    /// Observed slots (with scans, with markers).
    pub slots_with_scans: usize,
    /// Slots with markers.
    pub slots_with_markers: usize,
    /// The slot data, for reports.
    #[serde(skip)]
    pub data: SlotData,
    /// The marker set used (matched to the observed labels).
    #[serde(skip)]
    pub marker_set: Option<MarkerSet>,
    /// Estimated placement displacement per marker of `marker_set` (m, rest frame); empty when
    /// the placement was not estimated.
    pub marker_offsets: Vec<[f32; 3]>,
}

impl SegmentFit {
    /// The capture_from_canonical rotation and translation.
    pub fn rigid(&self) -> (Mat3, Vec3) {
        let up = Mat3::from_fn(|i, j| self.up[i][j]);
        let rz = crate::motion::clip::rot_z(self.yaw);
        (up * rz, up * Vec3::from(self.translation))
    }

    /// The completed meshes (100 slots) in the capture frame.
    pub fn meshes(&self, model: &BodyModel) -> Vec<Vec<[f32; 3]>> {
        let slots = decode(&self.chi);
        let m = slots.to_motion(self.beta);
        let (r, t) = self.rigid();
        (0..NUM_SLOTS)
            .map(|k| {
                let (v, _) = model.posed(&self.beta, &m.pose(k));
                v.iter()
                    .map(|p| {
                        let q = r * Vec3::from(*p) + t;
                        [q.x, q.y, q.z]
                    })
                    .collect()
            })
            .collect()
    }

    /// The model's marker positions per slot in the capture frame.
    pub fn marker_positions(&self, model: &BodyModel) -> Vec<Vec<[f32; 3]>> {
        let Some(set) = &self.marker_set else {
            return Vec::new();
        };
        let slots = decode(&self.chi);
        let m = slots.to_motion(self.beta);
        let (rest, j) = model.rest(&self.beta);
        let (r, t) = self.rigid();
        let mut at_rest = set.rest_positions(&rest);
        for (p, d) in at_rest.iter_mut().zip(&self.marker_offsets) {
            for a in 0..3 {
                p[a] += d[a];
            }
        }
        let w = set.skin_weights(&model.weights, rest.len());
        (0..NUM_SLOTS)
            .map(|k| {
                let skel = crate::body::model::forward_kinematics(&j, &m.pose(k));
                crate::body::model::skin(&at_rest, &w, &skel)
                    .iter()
                    .map(|p| {
                        let q = r * Vec3::from(*p) + t;
                        [q.x, q.y, q.z]
                    })
                    .collect()
            })
            .collect()
    }
}

fn marker_set_for(
    data: &SlotData,
    cap: &Capture,
    opts: &FitOptions,
    model: &BodyModel,
    warnings: &mut Warnings,
) -> Result<Option<(MarkerSet, Vec<usize>)>, Error> {
    if data.marker_count() == 0 {
        return Ok(None);
    }
    let name = opts
        .marker_set
        .clone()
        .or_else(|| cap.calib.marker_set().map(str::to_string))
        .unwrap_or_else(|| "qualisys16".into());
    let base = cap.calib.path.parent().unwrap_or(std::path::Path::new("."));
    let set = MarkerSet::resolve(&name, base, model.num_vertices())?;
    // Keep the observed labels the set knows, in observation order.
    let mut markers: Vec<Marker> = Vec::new();
    let mut obs_index = Vec::new();
    let mut unknown = Vec::new();
    for (j, l) in data.marker_labels.iter().enumerate() {
        if opts.exclude_markers.contains(l) {
            continue;
        }
        match set.markers.iter().find(|m| &m.label == l) {
            Some(m) => {
                markers.push(m.clone());
                obs_index.push(j);
            }
            None => unknown.push(l.clone()),
        }
    }
    if !unknown.is_empty() {
        warnings.push(
            format!("segment {}", data.segment.name),
            format!(
                "{} labels are not in marker set {}: {} (ignored)",
                unknown.len(),
                set.name,
                unknown.join(", ")
            ),
        );
    }
    if markers.is_empty() {
        warnings.push(
            format!("segment {}", data.segment.name),
            format!(
                "no observed label is in marker set {}: markers are not used",
                set.name
            ),
        );
        return Ok(None);
    }
    Ok(Some((
        MarkerSet {
            name: set.name,
            description: set.description,
            markers,
        },
        obs_index,
    )))
}

fn marker_tensors(
    data: &SlotData,
    obs_index: &[usize],
    device: &Device,
) -> (Tensor<3>, Tensor<3>, f32) {
    let m = obs_index.len();
    let mut obs = vec![0.0f32; NUM_SLOTS * m * 3];
    let mut mask = vec![0.0f32; NUM_SLOTS * m];
    let mut count = 0.0f32;
    for k in 0..NUM_SLOTS {
        if let Some(row) = &data.markers[k] {
            for (i, &j) in obs_index.iter().enumerate() {
                if let Some(p) = row[j] {
                    obs[(k * m + i) * 3..(k * m + i) * 3 + 3].copy_from_slice(&p);
                    mask[k * m + i] = 1.0;
                    count += 1.0;
                }
            }
        }
    }
    (
        Tensor::from_data(TensorData::new(obs, [NUM_SLOTS, m, 3]), device),
        Tensor::from_data(TensorData::new(mask, [NUM_SLOTS, m, 1]), device),
        count,
    )
}

fn scans_for(data: &SlotData, cap_points: Option<usize>, seed: u64) -> Vec<Option<ScanSlot>> {
    data.scans
        .iter()
        .enumerate()
        .map(|(k, s)| {
            s.as_ref().filter(|p| !p.is_empty()).map(|pts| {
                let pts = match cap_points.filter(|&c| pts.len() > c) {
                    Some(c) => {
                        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                            seed ^ ((k as u64 + 1) * 0x9E37),
                        );
                        let mut keep = sample(&mut rng, pts.len(), c).into_vec();
                        keep.sort_unstable();
                        keep.iter().map(|&i| pts[i]).collect()
                    }
                    None => pts.clone(),
                };
                ScanSlot::new(pts)
            })
        })
        .collect()
}

struct Stage<'a> {
    name: &'a str,
    body: BodyTensors,
    scans: Arc<Vec<Option<ScanSlot>>>,
    outer: usize,
    iters: u64,
    dense: bool,
    /// Robust scale (m) of the first and last rounds (geometric in between).
    robust: (f32, f32),
}

fn balanced(
    obj: &mut Objective,
    p: &[f64],
    dense: bool,
    markers: bool,
    opts: &FitOptions,
) -> Weights {
    // Gradient norm of each data term alone with respect to (z, β).
    let norm_of = |obj: &mut Objective, w: Weights| {
        obj.weights = w;
        let mut st = EvalState::refreshing();
        let (_, g, _) = obj.evaluate(p, &mut st);
        g[..72].iter().map(|x| x * x).sum::<f64>().sqrt()
    };
    let zero = Weights {
        dense: 0.0,
        mocap: 0.0,
        time: 0.0,
        prior_z: 0.0,
        prior_beta: 0.0,
    };
    let inv = |n: f64| {
        if n.is_finite() && n > 1e-12 {
            1.0 / n
        } else {
            0.0
        }
    };
    let dense_w = if dense {
        inv(norm_of(obj, Weights { dense: 1.0, ..zero }))
    } else {
        0.0
    };
    let mocap_w = if markers {
        inv(norm_of(obj, Weights { mocap: 1.0, ..zero }))
    } else {
        0.0
    };
    // Time is secondary: a quarter of a data term's pull.
    let time_w = 0.25 * inv(norm_of(obj, Weights { time: 1.0, ..zero }));
    Weights {
        dense: dense_w,
        mocap: mocap_w,
        time: time_w,
        prior_z: opts.prior_z,
        prior_beta: opts.prior_beta,
    }
}

/// One stage: `outer` rounds of (refresh the pairs, then L-BFGS for `iters` iterations), the
/// robust scale going geometrically from `robust.0` to `robust.1` over the rounds.
fn run_stage(
    obj: Arc<Objective>,
    p0: Vec<f64>,
    outer: usize,
    iters: u64,
    robust: (f32, f32),
    name: &str,
) -> Result<(Vec<f64>, StageLog), Error> {
    let t0 = Instant::now();
    let state = Arc::new(Mutex::new(EvalState::default()));
    let mut p = p0;
    let mut total_iters = 0;
    let mut stop = String::new();
    let rounds = outer.max(1);
    for round in 0..rounds {
        {
            let mut st = state.lock().unwrap_or_else(|e| e.into_inner());
            let f = if rounds > 1 {
                round as f32 / (rounds - 1) as f32
            } else {
                1.0
            };
            st.robust_override = Some(robust.0 * (robust.1 / robust.0).powf(f));
            st.refresh_next = true;
            st.cache = None;
            st.best = None;
        }
        let problem = FitProblem {
            obj: obj.clone(),
            state: state.clone(),
        };
        let solver = LBFGS::new(MoreThuenteLineSearch::new(), 7)
            .with_tolerance_grad(1e-7)
            .map_err(|e| Error::Processing(e.to_string()))?
            .with_tolerance_cost(1e-10)
            .map_err(|e| Error::Processing(e.to_string()))?;
        match Executor::new(problem, solver)
            .configure(|s| s.param(p.clone()).max_iters(iters))
            .run()
        {
            Ok(r) => {
                let st = &r.state;
                stop = match st.get_termination_status() {
                    TerminationStatus::Terminated(TerminationReason::MaxItersReached) => {
                        "max iterations".to_string()
                    }
                    TerminationStatus::Terminated(TerminationReason::SolverConverged) => {
                        "converged".to_string()
                    }
                    TerminationStatus::Terminated(other) => format!("{other:?}"),
                    TerminationStatus::NotTerminated => "not terminated".to_string(),
                };
                total_iters += st.get_iter();
            }
            Err(e) => stop = format!("line search stopped: {e}"),
        }
        // The best point evaluated with these pairs.
        let st = state.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((q, _)) = &st.best {
            p = q.clone();
        }
    }
    let st = state.lock().unwrap_or_else(|e| e.into_inner());
    let log = StageLog {
        name: name.into(),
        iterations: total_iters,
        evaluations: st.history.len(),
        stop,
        weights: obj.weights,
        start: st.history.first().copied().unwrap_or_default(),
        end: st
            .history
            .iter()
            .copied()
            .min_by(|a, b| a.total.total_cmp(&b.total))
            .unwrap_or_default(),
        seconds: t0.elapsed().as_secs_f64(),
        chamfer_s: st.chamfer_s,
        model_s: st.model_s,
        history: st.history.iter().map(|t| t.total).collect(),
    };
    Ok((p, log))
}

/// Fits one segment.
///
/// # Errors
/// A segment outside the data or without data; a marker set that does not load.
pub fn fit_segment(
    cap: &Capture,
    seg: &Segment,
    opts: &FitOptions,
    decoder: &Cvae,
    model: &BodyModel,
    warnings: &mut Warnings,
) -> Result<SegmentFit, Error> {
    let t_prep = Instant::now();
    let device = decoder.basis().device();
    let data = resample_segment(cap, seg, &opts.selection)?;
    let have_dense = data.point_count() > 0;
    let markers = marker_set_for(&data, cap, opts, model, warnings)?;
    let have_markers = markers.is_some();
    if !have_dense && !have_markers {
        return Err(CaptureError::format(
            &cap.root,
            format!("segment {}", seg.name),
            "no usable data: no scan points and no marker of the marker set",
        )
        .into());
    }
    let up = up_rotation(cap.calib.up);
    let aligns = initial_alignments(&data, cap.calib.up);
    let all: Vec<usize> = (0..model.num_vertices()).collect();
    let coarse_idx: Vec<usize> = (0..model.num_vertices()).step_by(4).collect();
    let marker_t = markers
        .as_ref()
        .map(|(set, _)| MarkerTensors::new(set, model, &device));
    let marker_obs = markers
        .as_ref()
        .map(|(_, idx)| marker_tensors(&data, idx, &device));
    let mut stages: Vec<Stage> = Vec::new();
    if have_markers {
        stages.push(Stage {
            name: "markers",
            body: BodyTensors::with_vertices(model, Some(&coarse_idx[..8]), &device),
            scans: Arc::new((0..NUM_SLOTS).map(|_| None).collect()),
            outer: 1,
            iters: opts.iters_markers,
            dense: false,
            robust: (opts.robust_m, opts.robust_m),
        });
    }
    if have_dense && !have_markers {
        // Without markers the start is far: a cheap, long, wide-kernel stage first.
        let init_idx: Vec<usize> = (0..model.num_vertices()).step_by(8).collect();
        stages.push(Stage {
            name: "init",
            body: BodyTensors::with_vertices(model, Some(&init_idx), &device),
            scans: Arc::new(scans_for(&data, Some(opts.init_points), opts.seed)),
            outer: opts.outer_init,
            iters: opts.iters_init,
            dense: true,
            robust: (6.0 * opts.robust_m, 2.0 * opts.robust_m),
        });
    }
    if have_dense {
        stages.push(Stage {
            name: "coarse",
            body: BodyTensors::with_vertices(model, Some(&coarse_idx), &device),
            scans: Arc::new(scans_for(&data, Some(opts.coarse_points), opts.seed)),
            outer: opts.outer_coarse,
            iters: opts.iters_coarse,
            dense: true,
            robust: (2.0 * opts.robust_m, opts.robust_m),
        });
        stages.push(Stage {
            name: "fine",
            body: BodyTensors::with_vertices(model, Some(&all), &device),
            scans: Arc::new(scans_for(&data, Some(opts.fine_points), opts.seed)),
            outer: opts.outer_fine,
            iters: opts.iters_fine,
            dense: true,
            robust: (opts.robust_m, opts.robust_m),
        });
    }
    let seconds_prepare = t_prep.elapsed().as_secs_f64();
    let t_opt = Instant::now();
    let make = |stage: &Stage, a: &Alignment, weights: Weights| Objective {
        device: device.clone(),
        decoder: decoder.clone(),
        body: stage.body.clone(),
        markers: marker_t.clone(),
        scans: stage.scans.clone(),
        marker_obs: marker_obs.clone(),
        times_s: data.times_s.clone(),
        up,
        yaw0: a.yaw,
        t0: a.translation,
        weights,
        robust_m: Some(opts.robust_m),
        refresh_always: false,
        free: None,
        placement: None,
    };
    // Starts: every alignment with z = 0, the codes of a small library of typical gaits and
    // prior samples.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed ^ 0x2A);
    let normal = Normal::new(0.0f64, 0.7).map_err(|e| Error::Processing(e.to_string()))?;
    let mut zs: Vec<Vec<f64>> = vec![vec![0.0; 64]];
    if opts.library_starts {
        for chi in start_library(model)? {
            let z = crate::decoder::latent::encode_mean(decoder, chi);
            zs.push(z.iter().map(|x| *x as f64).collect());
        }
    }
    for _ in 0..opts.z_samples {
        zs.push((0..64).map(|_| normal.sample(&mut rng)).collect());
    }
    let first = &stages[0];
    let zero_w = Weights {
        dense: 0.0,
        mocap: 0.0,
        time: 0.0,
        prior_z: 0.0,
        prior_beta: 0.0,
    };
    let p_zero: Vec<f64> = vec![0.0; NUM_PARAMS];
    let mut probe = make(first, &aligns[0], zero_w);
    let weights = balanced(
        &mut probe,
        &p_zero,
        first.dense,
        first.name == "markers",
        opts,
    );
    let mut starts: Vec<(f64, usize, Vec<f64>)> = Vec::new();
    for (ai, a) in aligns.iter().enumerate() {
        let obj = make(first, a, weights);
        for z in &zs {
            let mut p = z.clone();
            p.extend([0.0; 12]);
            let mut st = EvalState::refreshing();
            let (c, _, _) = obj.evaluate(&p, &mut st);
            starts.push((c, ai, p));
        }
    }
    starts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut logs = Vec::new();
    let mut best: Option<(f64, usize, Vec<f64>)> = None;
    // Several headings: the six best starts by initial cost. Measured on 8 dense-only test
    // captures (10,000 points, 100 frames), mean per-vertex error: 69.4 mm with 2 starts and no
    // gait library; 43.7 mm with 4 starts and 8 swinging-arm gaits (53.2 mm keeping one best
    // start per heading instead); 29.7 mm with the arm styles added; 20.2 mm with 6 starts
    // (34 s per fit against 24 s).
    let n_starts = if aligns.len() > 1 { 6 } else { 1 };
    for (_, ai, p0) in starts.into_iter().take(n_starts) {
        let obj = Arc::new(make(first, &aligns[ai], weights));
        let (p, log) = run_stage(
            obj,
            p0,
            first.outer,
            first.iters,
            first.robust,
            &format!("{} (start {})", first.name, logs.len() + 1),
        )?;
        let c = log.end.total;
        logs.push(log);
        if best.as_ref().is_none_or(|b| c < b.0) {
            best = Some((c, ai, p));
        }
    }
    let (_, ai, mut p) =
        best.ok_or_else(|| Error::Processing("no start could be evaluated".into()))?;
    // Placement: the prior weight relative to the balanced marker weight.
    let placement = match (opts.placement, &marker_t) {
        (Some(r), Some(mt)) if r > 0.0 && !mt.is_empty() => Some(r),
        _ => None,
    };
    if let (Some(r), Some(mt)) = (placement, &marker_t) {
        let mut probe = make(first, &aligns[ai], zero_w);
        let w = balanced(&mut probe, &p, first.dense, have_markers, opts);
        let mut obj = make(first, &aligns[ai], w);
        obj.placement = Some(r * w.mocap);
        p.extend(std::iter::repeat_n(0.0, 3 * mt.len()));
        let (q, log) = run_stage(
            Arc::new(obj),
            p,
            first.outer,
            first.iters,
            first.robust,
            "placement",
        )?;
        p = q;
        logs.push(log);
    }
    let with_placement = |obj: &mut Objective| {
        if let Some(r) = placement {
            obj.placement = Some(r * obj.weights.mocap);
        }
    };
    for stage in stages.iter().skip(1) {
        let mut probe = make(stage, &aligns[ai], zero_w);
        with_placement(&mut probe);
        let w = balanced(&mut probe, &p, stage.dense, have_markers, opts);
        let mut obj = make(stage, &aligns[ai], w);
        with_placement(&mut obj);
        let obj = Arc::new(obj);
        let (q, log) = run_stage(
            obj,
            p.clone(),
            stage.outer,
            stage.iters,
            stage.robust,
            stage.name,
        )?;
        p = q;
        logs.push(log);
    }
    let z: Vec<f32> = p[..64].iter().map(|x| *x as f32).collect();
    let beta: [f32; 8] = std::array::from_fn(|k| p[64 + k] as f32);
    let zt = Tensor::<2>::from_data(TensorData::new(z.clone(), [1, 64]), &device);
    let bt = Tensor::<2>::from_data(TensorData::new(beta.to_vec(), [1, 8]), &device);
    let mut chi = decoder
        .decode(zt, bt)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap_or_default();
    let mut beta = beta;
    let mut rigid: [f64; 4] = std::array::from_fn(|k| p[72 + k]);
    let filled_slots = (0..NUM_SLOTS)
        .filter(|&k| data.scans[k].is_some() || data.markers[k].is_some())
        .count();
    if opts.refine_iters > 0 && filled_slots < opts.refine_min_slots {
        tracing::info!(
            "{}: refinement skipped: {filled_slots} slots carry data (fewer than {})",
            seg.name,
            opts.refine_min_slots
        );
    }
    if opts.refine_iters > 0 && filled_slots >= opts.refine_min_slots {
        // Per-slot refinement: χ itself, starting from and held near the prior fit's; with scans
        // at the coarse stage's resolution (12,400 unknowns make each evaluation heavier).
        let last = stages
            .iter()
            .find(|s| s.name == "coarse")
            .or(stages.last())
            .unwrap_or(first);
        let mut probe = make(last, &aligns[ai], zero_w);
        with_placement(&mut probe);
        let mut w = balanced(&mut probe, &p, last.dense, have_markers, opts);
        w.prior_z = 0.0;
        let mut obj = make(last, &aligns[ai], w);
        with_placement(&mut obj);
        obj.free = Some(FreeChi {
            anchor: chi.clone(),
            smooth: opts.refine_smooth,
            anchor_w: opts.refine_anchor,
        });
        let mut q: Vec<f64> = chi.iter().map(|x| *x as f64).collect();
        q.extend_from_slice(&p[64..]);
        debug_assert_eq!(q.len(), obj.num_params());
        let outer = if last.dense { 3 } else { 1 };
        let (q, log) = run_stage(
            Arc::new(obj),
            q,
            outer,
            opts.refine_iters.div_ceil(outer as u64),
            (opts.robust_m, opts.robust_m),
            "refine",
        )?;
        let n = NUM_SLOTS * CHI_DIM;
        chi = q[..n].iter().map(|x| *x as f32).collect();
        beta = std::array::from_fn(|k| q[n + k] as f32);
        rigid = std::array::from_fn(|k| q[n + 8 + k]);
        p.truncate(76);
        p.extend_from_slice(&q[n + 12..]);
        logs.push(log);
    }
    let marker_offsets: Vec<[f32; 3]> = p[76..]
        .chunks_exact(3)
        .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
        .collect();
    let seconds_optimise = t_opt.elapsed().as_secs_f64();
    let a = aligns[ai];
    let yaw = a.yaw + rigid[0] as f32;
    let translation = [
        a.translation[0] + rigid[1] as f32,
        a.translation[1] + rigid[2] as f32,
        a.translation[2] + rigid[3] as f32,
    ];
    let upr: [[f32; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| up[(i, j)]));
    Ok(SegmentFit {
        segment: seg.clone(),
        z,
        beta,
        yaw,
        translation,
        up: upr,
        initial: a,
        chi,
        times_s: data.times_s.clone(),
        stages: logs,
        seconds_prepare,
        seconds_optimise,
        markers_used: markers
            .as_ref()
            .map(|(s, _)| s.labels())
            .unwrap_or_default(),
        slots_with_scans: data.scans.iter().filter(|s| s.is_some()).count(),
        slots_with_markers: data.markers.iter().filter(|m| m.is_some()).count(),
        marker_set: markers.map(|(s, _)| s),
        marker_offsets,
        data,
    })
}

/// χ of the typical gaits whose codes seed the fit (built once per process).
fn start_library(model: &BodyModel) -> Result<&'static [Vec<f32>], Error> {
    use crate::motion::gait::{ArmStyle, Direction, GaitKind, GaitParams};
    static LIBRARY: std::sync::OnceLock<Vec<Vec<f32>>> = std::sync::OnceLock::new();
    if let Some(l) = LIBRARY.get() {
        return Ok(l);
    }
    let template = crate::motion::gait::shipped_template()?;
    let gait = |kind, direction, speed_m_s, arms| GaitParams {
        kind,
        direction,
        speed_m_s,
        arms,
        ..Default::default()
    };
    let swing = ArmStyle::Swing(1.0);
    let library = [
        gait(GaitKind::Walk, Direction::Forward, 0.8, swing),
        gait(GaitKind::Walk, Direction::Forward, 1.4, swing),
        gait(GaitKind::Walk, Direction::Forward, 2.0, swing),
        gait(GaitKind::Walk, Direction::Backward, 0.9, swing),
        gait(GaitKind::Walk, Direction::SideLeft, 0.6, swing),
        gait(GaitKind::Walk, Direction::SideRight, 0.6, swing),
        gait(GaitKind::Run, Direction::Forward, 2.6, swing),
        gait(GaitKind::Run, Direction::Forward, 3.6, swing),
        gait(
            GaitKind::Walk,
            Direction::Forward,
            0.8,
            ArmStyle::HandrailLeft,
        ),
        gait(
            GaitKind::Walk,
            Direction::Forward,
            0.8,
            ArmStyle::HandrailRight,
        ),
        gait(GaitKind::Walk, Direction::Forward, 1.2, ArmStyle::CarryHead),
        gait(
            GaitKind::Walk,
            Direction::Forward,
            1.2,
            ArmStyle::CarryFront,
        ),
        gait(
            GaitKind::Walk,
            Direction::Backward,
            0.8,
            ArmStyle::CarryHead,
        ),
        gait(
            GaitKind::Walk,
            Direction::Backward,
            0.8,
            ArmStyle::CarryFront,
        ),
    ]
    .iter()
    .map(|p| crate::motion::dataset::generated_chi(&template, model, p))
    .collect();
    Ok(LIBRARY.get_or_init(|| library))
}
