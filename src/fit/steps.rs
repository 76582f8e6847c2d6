//! One segment's fit with a given marker set, as named steps over a small context: [`prepare`]
//! (alignments, stage plan, objective builder), [`best_start`] (rank and run the first stage's
//! starts), [`place`] (marker placement), [`run_stages`] (the later stages of the prior),
//! [`decode`] and [`refine_slots`] (the per-slot refinement), then [`result`].

use std::borrow::Cow;
use std::sync::Arc;
use std::time::Instant;

use burn::tensor::{Tensor, TensorData};

use super::between::between_slots;
use super::builder::ObjectiveBuilder;
use super::data::{MarkerObs, MatchedMarkers};
use super::driver::{StageLog, run_stage};
use super::floor::Floor;
use super::layout::Layout;
use super::objective::values;
use super::real_starts::REAL_STARTS_SLOTS;
use super::stages::{Stage, StageKind};
use super::starts::{SPARSE_SLOTS, rank_starts, run_starts, start_codes, starts_to_run};
use super::weights::{Weights, balanced};
use super::{
    FitError, FitOptions, SUBJECT_BETA_FACTOR, SegmentFit, placement, refine, report_stops, stages,
};
use crate::body::marker_points::MarkerPoints;
use crate::body::model::{BodyModel, NUM_BETAS};
use crate::body::skin_grad::ShapeBasis;
use crate::capture::align::{Alignment, initial_alignments, up_rotation};
use crate::capture::resample::SlotData;
use crate::capture::{Capture, Segment};
use crate::decoder::model::Cvae;
use crate::error::Error;
use crate::math::Mat3;
use crate::motion::chi::NUM_SLOTS;
use crate::warnings::Warnings;

/// What every step of one segment's fit reads.
struct FitContext<'a> {
    seg: &'a Segment,
    opts: &'a FitOptions,
    decoder: &'a Cvae,
    builder: ObjectiveBuilder,
    stages: Vec<Stage>,
    aligns: Vec<Alignment>,
    up: Mat3,
    /// Slots that carry scans or markers.
    filled_slots: usize,
}

/// The parameters the prior's stages and the refinement leave.
struct Fitted {
    z: Vec<f32>,
    beta: [f32; NUM_BETAS],
    chi: Vec<f32>,
    dyaw: f64,
    dt: [f64; 3],
    marker_offsets: Vec<[f32; 3]>,
}

/// Fits one segment's data with these markers; `seconds_before` (time spent on the segment so
/// far) counts into the preparation time.
#[allow(clippy::too_many_arguments)]
pub(super) fn fit_matched(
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
    let opts = subject_options(opts, matched.as_ref());
    let cx = prepare(cap, seg, &opts, decoder, model, &data, matched.as_ref());
    let seconds_prepare = seconds_before + t_prep.elapsed().as_secs_f64();
    let t_opt = Instant::now();
    let first = cx
        .stages
        .first()
        .ok_or_else(|| FitError::NoStart(seg.name.clone()))?;
    let mut logs: Vec<StageLog> = Vec::new();
    let (a, p) = best_start(&cx, first, &mut logs)?;
    let (layout, p) = place(&cx, first, &a, p, &mut logs)?;
    let refining = refining(&cx);
    let p = run_stages(&cx, first, &a, layout, p, refining, &mut logs)?;
    let mut fitted = decode(&cx, layout, &p)?;
    let prior = refining.then(|| fitted.chi.clone());
    if refining {
        refine_slots(&cx, first, &a, layout, p, &mut fitted, &mut logs)?;
    }
    report_stops(&logs, &seg.name, warnings);
    let seconds = (seconds_prepare, t_opt.elapsed().as_secs_f64());
    let up = cx.up;
    drop(cx);
    let mut fit = result(seg, up, a, fitted, logs, seconds, matched, data);
    let rigid = fit.rigid();
    let limbs = super::limbs::search_limbs(
        &mut fit.chi,
        &fit.beta,
        rigid,
        &fit.data.scans,
        &fit.times_s,
        model,
    );
    tracing::debug!("{}: {limbs} limb poses searched out of the scans", seg.name);
    if let Some(prior) = prior {
        fit.between_prior_weight = between_slots(&mut fit, &prior, model);
    }
    Ok(fit)
}

/// A subject's known shape: the start and the mean of a shape prior [`SUBJECT_BETA_FACTOR`]
/// times stronger.
fn subject_options<'a>(
    opts: &'a FitOptions,
    matched: Option<&MatchedMarkers>,
) -> Cow<'a, FitOptions> {
    match matched.and_then(|m| m.set.beta) {
        Some(_) => {
            let mut o = opts.clone();
            o.priors.beta *= SUBJECT_BETA_FACTOR;
            Cow::Owned(o)
        }
        None => Cow::Borrowed(opts),
    }
}

/// The alignments to start from, the stage plan and the objective builder.
fn prepare<'a>(
    cap: &Capture,
    seg: &'a Segment,
    opts: &'a FitOptions,
    decoder: &'a Cvae,
    model: &BodyModel,
    data: &'a SlotData,
    matched: Option<&MatchedMarkers>,
) -> FitContext<'a> {
    let subject_beta = matched.and_then(|m| m.set.beta);
    let have_dense = data.point_count() > 0;
    let up = up_rotation(cap.calib.up);
    let builder = ObjectiveBuilder {
        device: decoder.basis().device(),
        decoder: decoder.clone(),
        markers: matched.map(|m| MarkerPoints::new(&m.set, model)),
        joints: ShapeBasis::joints(model),
        marker_obs: matched.map(|m| MarkerObs::new(data, m)),
        times_s: data.times_s.clone(),
        scan_blend: data.scan_blend(),
        up,
        floor: Floor::from_scans(&data.scans, &up).map(Arc::new),
        robust_m: opts.stages.robust_m,
        placement_ratio: opts.placement.weight.filter(|r| *r > 0.0),
        placement_scale_m: opts.placement.scale_m,
        placement_weights: matched
            .map(|m| placement::marker_weights(&m.set, &opts.placement.relaxed))
            .unwrap_or_default(),
        beta_mean: subject_beta.map_or([0.0; NUM_BETAS], |b| b.map(f64::from)),
    };
    FitContext {
        seg,
        opts,
        decoder,
        stages: stages::plan(model, data, opts, have_dense, matched.is_some()),
        aligns: initial_alignments(data, cap.calib.up),
        builder,
        up,
        filled_slots: (0..NUM_SLOTS)
            .filter(|&k| data.scans[k].is_some() || data.markers[k].is_some())
            .count(),
    }
}

/// Ranks the first stage's starts (codes × alignments) and runs the best; returns the winner's
/// alignment and parameters.
fn best_start(
    cx: &FitContext,
    first: &Stage,
    logs: &mut Vec<StageLog>,
) -> Result<(Alignment, Vec<f64>), Error> {
    let (opts, builder, aligns) = (cx.opts, &cx.builder, &cx.aligns);
    let plain = builder.layout(false);
    let from_markers = first.kind == StageKind::Markers;
    let sparse_markers = from_markers && cx.filled_slots < SPARSE_SLOTS;
    let codes = start_codes(
        cx.decoder,
        opts,
        !from_markers,
        from_markers && cx.filled_slots < REAL_STARTS_SLOTS,
    )?;
    let p_zero = plain.start(&vec![0.0; plain.motion_len()]);
    let mut probe = builder.objective(first, &aligns[0], Weights::ZERO, plain);
    let weights = balanced(
        &mut probe,
        &p_zero,
        first.kind.dense(),
        first.kind == StageKind::Markers,
        opts.priors.z,
        opts.priors.beta,
    )?;
    let t_rank = Instant::now();
    let starts = rank_starts(builder, first, aligns, &codes, weights, plain)?;
    tracing::debug!(
        "{}: {} starts ranked in {:.2} s",
        cx.seg.name,
        starts.len(),
        t_rank.elapsed().as_secs_f64(),
    );
    let best = run_starts(
        builder,
        first,
        aligns,
        starts,
        starts_to_run(aligns.len(), sparse_markers),
        weights,
        plain,
        logs,
    )?;
    let (_, ai, p) = best.ok_or_else(|| FitError::NoStart(cx.seg.name.clone()))?;
    Ok((aligns[ai], p))
}

/// Estimates where the markers sit on the body when the placement prior is on and there are
/// markers; returns the layout the later stages use (with placement or without) and `p` in it.
fn place(
    cx: &FitContext,
    first: &Stage,
    a: &Alignment,
    p: Vec<f64>,
    logs: &mut Vec<StageLog>,
) -> Result<(Layout, Vec<f64>), Error> {
    let builder = &cx.builder;
    let placing = builder.placement_ratio.is_some()
        && builder.markers.as_ref().is_some_and(|m| !m.is_empty());
    let layout = builder.layout(placing);
    if !placing {
        return Ok((layout, p));
    }
    let (q, log) = placement::estimate_placement(
        builder,
        first,
        a,
        &p,
        cx.opts.priors.z,
        cx.opts.priors.beta,
    )?;
    logs.push(log);
    Ok((layout, q))
}

/// The stage the refinement runs at: the coarse one (scans at its resolution), else the last.
fn refine_stage<'a>(cx: &'a FitContext) -> Option<&'a Stage> {
    cx.stages
        .iter()
        .find(|s| s.kind == StageKind::Coarse)
        .or(cx.stages.last())
}

/// Whether the per-slot refinement runs (iterations set, enough slots carry data); a skipped one
/// is logged.
fn refining(cx: &FitContext) -> bool {
    let opts = cx.opts;
    if opts.refine.iters > 0 && cx.filled_slots < opts.refine.min_slots {
        tracing::info!(
            "{}: refinement skipped: {} slots carry data (fewer than {})",
            cx.seg.name,
            cx.filled_slots,
            opts.refine.min_slots
        );
    }
    let Some(stage) = refine_stage(cx) else {
        return false;
    };
    let cap = if stage.kind.dense() {
        opts.refine.iters_scans
    } else {
        opts.refine.iters
    };
    opts.refine.iters > 0 && cap > 0 && cx.filled_slots >= opts.refine.min_slots
}

/// The prior's stages after the first. With markers and a refinement they end after the markers
/// stage, and without markers before the fine stage: the refinement supersedes them
/// (docs/method.md, Stages).
fn run_stages(
    cx: &FitContext,
    first: &Stage,
    a: &Alignment,
    layout: Layout,
    mut p: Vec<f64>,
    refining: bool,
    logs: &mut Vec<StageLog>,
) -> Result<Vec<f64>, Error> {
    let have_markers = cx.builder.marker_obs.is_some();
    for stage in cx.stages.iter().skip(1) {
        if refining && (first.kind == StageKind::Markers || stage.kind == StageKind::Fine) {
            break;
        }
        let mut probe = cx.builder.objective(stage, a, Weights::ZERO, layout);
        let w = balanced(
            &mut probe,
            &p,
            stage.kind.dense(),
            have_markers,
            cx.opts.priors.z,
            cx.opts.priors.beta,
        )?;
        let obj = Arc::new(cx.builder.objective(stage, a, w, layout));
        let (q, log) = run_stage(obj, p, stage.plan, stage.kind.name())?;
        p = q;
        logs.push(log);
    }
    Ok(p)
}

/// The prior's result: z, β and the rigid correction of `p`, and the decoded motion χ.
fn decode(cx: &FitContext, layout: Layout, p: &[f64]) -> Result<Fitted, Error> {
    let v = layout.view(p);
    let z: Vec<f32> = v.motion().iter().map(|x| *x as f32).collect();
    let beta = v.beta_f32();
    let device = &cx.builder.device;
    let zt = Tensor::<2>::from_data(TensorData::new(z.clone(), [1, z.len()]), device);
    let bt = Tensor::<2>::from_data(TensorData::new(beta.to_vec(), [1, beta.len()]), device);
    let chi = values(cx.decoder.decode(zt, bt))?;
    Ok(Fitted {
        z,
        beta,
        chi,
        dyaw: v.dyaw(),
        dt: v.dt(),
        marker_offsets: v.placement_f32(),
    })
}

/// The per-slot refinement of χ from the prior's result: with scans and markers, the markers
/// first (an iteration costs a tenth), then the scans from there, anchored at the markers' motion.
fn refine_slots(
    cx: &FitContext,
    first: &Stage,
    a: &Alignment,
    layout: Layout,
    mut p: Vec<f64>,
    fitted: &mut Fitted,
    logs: &mut Vec<StageLog>,
) -> Result<(), Error> {
    let Some(stage) = refine_stage(cx) else {
        return Ok(());
    };
    let mut ropts = cx.opts.clone();
    ropts.refine.basis = refine::basis_for(cx.opts.refine.basis, cx.filled_slots);
    if stage.kind.dense() && first.kind == StageKind::Markers {
        let (q, refined, free_layout, mut log) =
            refine::refine(&cx.builder, first, a, layout, &p, &fitted.chi, &ropts)?;
        p = layout.assemble(layout.view(&p).motion(), &free_layout.view(&q));
        fitted.chi = refined;
        log.name = "refine (markers)".into();
        logs.push(log);
    }
    let (q, refined, free_layout, log) =
        refine::refine(&cx.builder, stage, a, layout, &p, &fitted.chi, &ropts)?;
    let r = free_layout.view(&q);
    fitted.chi = refined;
    fitted.beta = r.beta_f32();
    (fitted.dyaw, fitted.dt) = (r.dyaw(), r.dt());
    fitted.marker_offsets = r.placement_f32();
    logs.push(log);
    Ok(())
}

/// The fitted segment; `seconds` are the preparation and optimisation times.
#[allow(clippy::too_many_arguments)]
fn result(
    seg: &Segment,
    up: Mat3,
    a: Alignment,
    fitted: Fitted,
    logs: Vec<StageLog>,
    seconds: (f64, f64),
    matched: Option<MatchedMarkers>,
    data: SlotData,
) -> SegmentFit {
    let yaw = a.yaw + fitted.dyaw as f32;
    let translation = std::array::from_fn(|k| a.translation[k] + fitted.dt[k] as f32);
    let up: [[f32; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| up[(i, j)]));
    SegmentFit {
        segment: seg.clone(),
        z: fitted.z,
        beta: fitted.beta,
        yaw,
        translation,
        up,
        initial: a,
        chi: fitted.chi,
        between_prior_weight: None,
        times_s: data.times_s.clone(),
        stages: logs,
        seconds_prepare: seconds.0,
        seconds_optimise: seconds.1,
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
        marker_offsets: fitted.marker_offsets,
        data,
    }
}
