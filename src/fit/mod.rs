//! Completion (`complete4d fit`): for each segment, the data on the 100 slots, an initial
//! alignment, then L-BFGS over the latent code z, the shape β and a small rigid correction under
//! the Chamfer, marker, time and prior terms, then an optional per-slot refinement.
//!
//! Files, in the order a fit uses them:
//!
//! - [`options`]: the settings, checked;
//! - [`data`]: the labels matched to body points (set, dictionary), marker tensors, scans per
//!   stage budget; [`attach`]: unknown labels attached after a first fit;
//! - [`stages`]: the stage plan (markers, init, coarse, fine) as data;
//! - [`layout`]: the typed parameter vector (latent size from the decoder);
//! - [`builder`], [`objective`] and the terms `loss_dense`, `loss_markers`, `loss_time`,
//!   `loss_priors`; [`weights`] balances them; [`problem`] adapts the objective to argmin;
//! - [`driver`]: one stage run (rounds of pair refresh + L-BFGS), its log; [`lbfgs`]: the
//!   solver (argmin's line search), [`stall`]: its stop rule over a window;
//! - [`starts`]: the starts of the first stage; [`placement`]; [`refine`];
//! - [`result`]: the fitted segment and its rendering;
//! - [`chamfer`]: nearest neighbours and the robust Chamfer.

pub mod attach;
pub mod builder;
pub mod chamfer;
pub mod data;
pub mod driver;
pub mod layout;
pub mod lbfgs;
mod loss_dense;
mod loss_markers;
mod loss_priors;
mod loss_time;
pub mod objective;
mod objective_body;
pub mod options;
pub mod placement;
pub mod problem;
pub mod real_starts;
pub mod refine;
mod residual;
pub mod result;
pub mod stages;
pub mod stall;
pub mod start_library;
pub mod starts;
pub mod weights;

use std::sync::Arc;
use std::time::Instant;

use burn::tensor::{Tensor, TensorData};

use crate::body::marker_points::MarkerPoints;
use crate::body::model::{BodyModel, NUM_BETAS};
use crate::body::skin_grad::ShapeBasis;
use crate::capture::align::{initial_alignments, up_rotation};
use crate::capture::resample::SlotData;
use crate::capture::resample::resample_segment;
use crate::capture::{Capture, Segment};
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fit::builder::ObjectiveBuilder;
use crate::fit::data::{MarkerObs, MatchedMarkers, match_markers};
use crate::fit::driver::{StageLog, Stop, run_stage};
use crate::fit::objective::values;
use crate::fit::real_starts::REAL_STARTS_SLOTS;
use crate::fit::stages::StageKind;
use crate::fit::starts::{SPARSE_SLOTS, rank_starts, run_starts, start_codes, starts_to_run};
use crate::fit::weights::{Weights, balanced};
use crate::motion::chi::NUM_SLOTS;
use crate::warnings::Warnings;

pub use crate::error::FitError;
pub use driver::Stop as StageStop;
pub use loss_priors::FreeChi;
pub use options::{FIT_PLACEMENT, FitOptions, RELAXED_PLACEMENT};
pub use result::{Rendered, SegmentFit};

/// Fits one segment. Labels that neither the marker set nor the landmark dictionary knows are
/// attached to the body after a first fit on the known ones (`FitOptions::attach`), and the
/// segment is fitted again with all of them.
///
/// # Errors
/// Invalid options; a segment outside the data or without data; a marker set that does not load;
/// a failed evaluation. Optimiser stops are not errors: they are in the stage logs and `warnings`.
pub fn fit_segment(
    cap: &Capture,
    seg: &Segment,
    opts: &FitOptions,
    decoder: &Cvae,
    model: &BodyModel,
    warnings: &mut Warnings,
) -> Result<SegmentFit, Error> {
    opts.validate()?;
    let t_prep = Instant::now();
    let data = resample_segment(cap, seg, &opts.selection)?;
    let matched = match_markers(&data, cap, opts, model, warnings)?;
    if data.point_count() == 0 && matched.is_none() {
        let what = if data.marker_count() > 0 {
            format!(
                "no scan points, and none of the marker labels is in a marker set or the landmark dictionary (markers are attached only after a fit on known ones): {}",
                data.marker_labels.join(", ")
            )
        } else {
            "no usable data: no scan points and no marker of the marker set".to_string()
        };
        return Err(CaptureError::format(&cap.root, format!("segment {}", seg.name), what).into());
    }
    let seconds = t_prep.elapsed().as_secs_f64();
    let base = match matched {
        Some(m) if !m.unknown.is_empty() => m,
        matched => {
            return fit_matched(
                cap, seg, opts, decoder, model, data, matched, seconds, warnings,
            );
        }
    };
    // A first fit on the known labels (with the cluster markers on their segments' provisional
    // points when too few are known), then rounds of (attach, fit): each round attaches every
    // unknown label afresh from the latest fit (a better fit lets more be attached); the last
    // round's attachment is reported, and the warnings of the latest fit only.
    let mut fit_warnings = Warnings::new();
    let mut fit = fit_matched(
        cap,
        seg,
        opts,
        decoder,
        model,
        data,
        Some(base.first_fit()),
        seconds,
        &mut fit_warnings,
    )?;
    let source = format!("segment {}", seg.name);
    for round in 0..ATTACH_ROUNDS {
        let att = attach::attach(&fit, &base.unknown, model);
        let last = att.markers.is_empty() || round + 1 == ATTACH_ROUNDS;
        if last {
            report_attachment(&source, &att, warnings);
        }
        if att.markers.is_empty() && round == 0 {
            break;
        }
        let spent = fit.seconds_prepare + fit.seconds_optimise;
        fit_warnings = Warnings::new();
        fit = fit_matched(
            cap,
            seg,
            opts,
            decoder,
            model,
            fit.data,
            Some(base.with(&att.markers)),
            spent,
            &mut fit_warnings,
        )?;
        if last {
            break;
        }
    }
    warnings.extend(fit_warnings);
    Ok(fit)
}

/// Logs what was attached and warns about what could not be.
fn report_attachment(source: &str, att: &attach::Attached, warnings: &mut Warnings) {
    if !att.rejected.is_empty() {
        let list: Vec<String> = att
            .rejected
            .iter()
            .map(|(l, why)| format!("{l} ({why})"))
            .collect();
        warnings.push(
            source,
            format!(
                "{} unknown labels could not be attached to the body and are ignored: {}",
                list.len(),
                list.join("; ")
            ),
        );
    }
    if !att.markers.is_empty() {
        let list: Vec<String> = att
            .markers
            .iter()
            .map(|(_, k, s)| format!("{} ({s})", k.label))
            .collect();
        tracing::info!("{source}: attached {}", list.join("; "));
    }
}

/// How much stronger the shape prior is when the marker set carries the subject's β (its mean):
/// the calibrated shape is all but held (MoSh keeps it fixed after calibration).
pub const SUBJECT_BETA_FACTOR: f64 = 10_000.0;

/// Rounds of attaching unknown labels (each followed by a fit).
const ATTACH_ROUNDS: usize = 2;

/// Fits one segment's data with these markers; `seconds_before` (time spent on the segment so
/// far) counts into the preparation time.
#[allow(clippy::too_many_arguments)]
fn fit_matched(
    cap: &Capture,
    seg: &Segment,
    opts: &FitOptions,
    decoder: &Cvae,
    model: &BodyModel,
    data: SlotData,
    matched: Option<MatchedMarkers>,
    seconds_before: f64,
    warnings: &mut Warnings,
) -> Result<SegmentFit, Error> {
    let t_prep = Instant::now();
    // A subject's known shape: the start and the mean of a prior SUBJECT_BETA_FACTOR times stronger.
    let subject_beta = matched.as_ref().and_then(|m| m.set.beta);
    let subject_opts;
    let opts = match subject_beta {
        Some(_) => {
            subject_opts = FitOptions {
                prior_beta: opts.prior_beta * SUBJECT_BETA_FACTOR,
                ..opts.clone()
            };
            &subject_opts
        }
        None => opts,
    };
    let device = decoder.basis().device();
    let have_dense = data.point_count() > 0;
    let have_markers = matched.is_some();
    let up = up_rotation(cap.calib.up);
    let aligns = initial_alignments(&data, cap.calib.up);
    let stages = stages::plan(model, &data, opts, have_dense, have_markers);
    let builder = ObjectiveBuilder {
        device: device.clone(),
        decoder: decoder.clone(),
        markers: matched.as_ref().map(|m| MarkerPoints::new(&m.set, model)),
        joints: ShapeBasis::joints(model),
        marker_obs: matched.as_ref().map(|m| MarkerObs::new(&data, m)),
        times_s: data.times_s.clone(),
        scan_blend: data.scan_blend(),
        up,
        robust_m: opts.robust_m,
        placement_ratio: opts.placement.filter(|r| *r > 0.0),
        placement_scale_m: opts.placement_scale_m,
        placement_weights: matched
            .as_ref()
            .map(|m| placement::marker_weights(&m.set, &opts.relaxed_markers))
            .unwrap_or_default(),
        beta_mean: subject_beta.map_or([0.0; NUM_BETAS], |b| b.map(f64::from)),
    };
    let seconds_prepare = seconds_before + t_prep.elapsed().as_secs_f64();
    let t_opt = Instant::now();
    let no_start = || FitError::NoStart(seg.name.clone());
    let first = stages.first().ok_or_else(no_start)?;
    let plain = builder.layout(false);
    let filled_slots = (0..NUM_SLOTS)
        .filter(|&k| data.scans[k].is_some() || data.markers[k].is_some())
        .count();
    let from_markers = first.kind == StageKind::Markers;
    let sparse_markers = from_markers && filled_slots < SPARSE_SLOTS;
    let codes = start_codes(
        decoder,
        opts,
        !from_markers,
        from_markers && filled_slots < REAL_STARTS_SLOTS,
    )?;
    let p_zero = plain.start(&vec![0.0; plain.motion_len()]);
    let mut probe = builder.objective(first, &aligns[0], Weights::ZERO, plain);
    let weights = balanced(
        &mut probe,
        &p_zero,
        first.kind.dense(),
        first.kind == StageKind::Markers,
        opts.prior_z,
        opts.prior_beta,
    )?;
    let t_rank = Instant::now();
    let starts = rank_starts(&builder, first, &aligns, &codes, weights, plain)?;
    tracing::debug!(
        "{}: {} starts ranked in {:.2} s ({:.2} s since the fit began)",
        seg.name,
        starts.len(),
        t_rank.elapsed().as_secs_f64(),
        t_opt.elapsed().as_secs_f64()
    );
    let mut logs: Vec<StageLog> = Vec::new();
    let best = run_starts(
        &builder,
        first,
        &aligns,
        starts,
        starts_to_run(aligns.len(), sparse_markers),
        weights,
        plain,
        &mut logs,
    )?;
    let (_, ai, mut p) = best.ok_or_else(no_start)?;
    let a = aligns[ai];
    let placing = builder.placement_ratio.is_some()
        && builder.markers.as_ref().is_some_and(|m| !m.is_empty());
    let layout = builder.layout(placing);
    if placing {
        let (q, log) =
            placement::estimate_placement(&builder, first, &a, &p, opts.prior_z, opts.prior_beta)?;
        p = q;
        logs.push(log);
    }
    if opts.refine_iters > 0 && filled_slots < opts.refine_min_slots {
        tracing::info!(
            "{}: refinement skipped: {filled_slots} slots carry data (fewer than {})",
            seg.name,
            opts.refine_min_slots
        );
    }
    // With scans at the coarse stage's resolution.
    let refine_stage = stages
        .iter()
        .find(|s| s.kind == StageKind::Coarse)
        .or(stages.last())
        .unwrap_or(first);
    let refine_cap = if refine_stage.kind.dense() {
        opts.refine_iters_scans
    } else {
        opts.refine_iters
    };
    let refining = opts.refine_iters > 0 && refine_cap > 0 && filled_slots >= opts.refine_min_slots;
    // With markers and a refinement, the prior fit ends after the markers stage: the refinement
    // (markers first, then the scans) supersedes the dense stages of the latent code, which move
    // the fit little at 1.5 s per segment. Without markers it supersedes the fine stage (16 real
    // held-out cycles, dense only, 400 refinement iterations: 19.8 / 17.4 mm mean / median with
    // it and without; 8 generated test captures 16.5 / 9.5 and 16.7 / 9.5; 0.9 s per fit).
    for stage in stages.iter().skip(1) {
        if refining && (first.kind == StageKind::Markers || stage.kind == StageKind::Fine) {
            break;
        }
        let mut probe = builder.objective(stage, &a, Weights::ZERO, layout);
        let w = balanced(
            &mut probe,
            &p,
            stage.kind.dense(),
            have_markers,
            opts.prior_z,
            opts.prior_beta,
        )?;
        let obj = Arc::new(builder.objective(stage, &a, w, layout));
        let (q, log) = run_stage(obj, p, stage.plan, stage.kind.name())?;
        p = q;
        logs.push(log);
    }
    let v = layout.view(&p);
    let z: Vec<f32> = v.motion().iter().map(|x| *x as f32).collect();
    let mut beta = v.beta_f32();
    let zt = Tensor::<2>::from_data(TensorData::new(z.clone(), [1, z.len()]), &device);
    let bt = Tensor::<2>::from_data(TensorData::new(beta.to_vec(), [1, beta.len()]), &device);
    let mut chi = values(decoder.decode(zt, bt))?;
    let (mut dyaw, mut dt) = (v.dyaw(), v.dt());
    let mut marker_offsets = v.placement_f32();
    if refining {
        let stage = refine_stage;
        let ropts = FitOptions {
            refine_basis: refine::basis_for(opts.refine_basis, filled_slots),
            ..opts.clone()
        };
        // With scans and markers, the markers first (an iteration costs a tenth), then the
        // scans from there, anchored at the markers' motion.
        if stage.kind.dense() && first.kind == StageKind::Markers {
            let (q, refined, free_layout, mut log) =
                refine::refine(&builder, first, &a, layout, &p, &chi, &ropts)?;
            p = layout.assemble(layout.view(&p).motion(), &free_layout.view(&q));
            chi = refined;
            log.name = "refine (markers)".into();
            logs.push(log);
        }
        let (q, refined, free_layout, log) =
            refine::refine(&builder, stage, &a, layout, &p, &chi, &ropts)?;
        let r = free_layout.view(&q);
        chi = refined;
        beta = r.beta_f32();
        (dyaw, dt) = (r.dyaw(), r.dt());
        marker_offsets = r.placement_f32();
        logs.push(log);
    }
    report_stops(&logs, &seg.name, warnings);
    let seconds_optimise = t_opt.elapsed().as_secs_f64();
    let yaw = a.yaw + dyaw as f32;
    let translation = std::array::from_fn(|k| a.translation[k] + dt[k] as f32);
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
        markers_used: matched.as_ref().map(|m| m.set.labels()).unwrap_or_default(),
        slots_with_scans: data.scans.iter().filter(|s| s.is_some()).count(),
        slots_with_markers: data.markers.iter().filter(|m| m.is_some()).count(),
        absent_markers: matched
            .as_ref()
            .map(|m| m.absent.clone())
            .unwrap_or_default(),
        marker_sources: matched
            .as_ref()
            .map(|m| m.sources.iter().map(ToString::to_string).collect())
            .unwrap_or_default(),
        marker_set: matched.map(|m| m.set),
        marker_offsets,
        data,
    })
}

/// Optimiser errors and non-finite evaluations of the runs, as warnings.
fn report_stops(logs: &[StageLog], segment: &str, warnings: &mut Warnings) {
    for log in logs {
        for f in &log.failures {
            warnings.push(
                format!("segment {segment}: {}", log.name),
                format!("optimiser {f}; the run went on from its best point"),
            );
        }
        if log.non_finite_evaluations > 0 {
            warnings.push(
                format!("segment {segment}: {}", log.name),
                format!(
                    "{} of {} evaluations had a non-finite cost (the line search stepped back)",
                    log.non_finite_evaluations, log.evaluations
                ),
            );
        }
        debug_assert!(!matches!(log.stop, Stop::Failed(_)) || !log.failures.is_empty());
    }
}
