//! The main job end to end: load a capture, fit each segment, write the reports.
//! (Stages stay independent; this module is the only one that calls them all in order.)

use std::path::PathBuf;

use serde::Serialize;

use crate::body::model::BodyModel;
use crate::capture::cycles::{self, SegmentPlan};
use crate::capture::{Capture, CaptureOptions, Segment};
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fill::donor::trial_donor;
use crate::fill::filled_c3d::filled_c3d;
use crate::fit::{FitOptions, SegmentFit, fit_segment};
use crate::io::atomic::write_bytes_atomic;
use crate::report::fit::write_segment;
use crate::report::markers_fitted::fitted_markers;
use crate::warnings::Warnings;

/// What `complete4d fit` does.
#[derive(Debug, Clone)]
pub struct FitJob {
    /// Capture folder.
    pub capture: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Segments given on the command line (else segments.toml).
    pub segments: Vec<Segment>,
    /// Fit settings (data selection included).
    pub options: FitOptions,
    /// Decoder folder (else the shipped decoder).
    pub decoder: Option<PathBuf>,
    /// Output rate of the stitched trial (Hz; else the scanner's, or the mocap's without scans).
    pub rate_hz: Option<f64>,
}

/// The outcome of one segment.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentOutcome {
    /// Name.
    pub name: String,
    /// Output folder, when it succeeded.
    #[serde(skip)]
    pub dir: Option<PathBuf>,
    /// The output folder's name under the job's output, when it succeeded.
    pub folder: Option<String>,
    /// Error, when it failed.
    pub error: Option<String>,
    /// Mean marker residual (mm).
    pub marker_residual_mm: Option<f64>,
    /// Mean scan-to-mesh distance over the slots (mm).
    pub scan_residual_mm: Option<f64>,
    /// Wall time (s).
    pub seconds: f64,
}

/// What a fit job did.
#[derive(Debug, Clone)]
pub struct FitRun {
    /// Each segment's outcome.
    pub segments: Vec<SegmentOutcome>,
    /// Everything skipped or suspicious.
    pub warnings: Warnings,
    /// The stitched trial, when the segments were planned from the whole trial.
    pub trial: Option<crate::trial::TrialReport>,
}

/// Runs the job; `progress(i, n, name)` before each segment.
///
/// # Errors
/// An unreadable capture, a capture without segments, write failures. Segment failures are
/// reported in the outcomes instead.
pub fn run_fit(job: &FitJob, progress: &dyn Fn(usize, usize, &str)) -> Result<FitRun, Error> {
    let (cap, segments, plan) = load_capture(job)?;
    let device = crate::backend::autodiff_device();
    let decoder: Cvae = crate::decoder::load::load_or_shipped(job.decoder.as_deref(), &device)?;
    let model = BodyModel::shipped()?;
    run_fit_loaded(job, &cap, segments, plan, &decoder, &model, progress)
}

/// The capture of a job and the segments to fit: the job's, else segments.toml, else planned
/// from the gait events of the whole trial (then with the plan).
fn load_capture(job: &FitJob) -> Result<(Capture, Vec<Segment>, Option<SegmentPlan>), Error> {
    job.options.validate()?;
    let sel = &job.options.selection;
    let mut cap = Capture::load(
        &job.capture,
        &CaptureOptions {
            skip_scans: !sel.scans,
            skip_markers: !sel.markers,
            ..Default::default()
        },
    )?;
    if !job.segments.is_empty() {
        return Ok((cap, job.segments.clone(), None));
    }
    if !cap.segments.is_empty() {
        let s = cap.segments.clone();
        return Ok((cap, s, None));
    }
    let plan = cycles::plan(&cap).map_err(|e| {
        CaptureError::format(
            &job.capture,
            "",
            format!("cutting the trial into segments: {e}"),
        )
    })?;
    for n in &plan.notes {
        tracing::info!("{}: {n}", job.capture.display());
    }
    for l in &plan.left_out {
        cap.warnings.push(
            job.capture.display().to_string(),
            format!("{:.3}-{:.3} s: {}", l.range_s[0], l.range_s[1], l.reason),
        );
    }
    let segments = plan.segments.iter().map(|p| p.segment.clone()).collect();
    Ok((cap, segments, Some(plan)))
}

/// As [`run_fit`] with the decoder and the body model given (`job.decoder` is not read).
///
/// # Errors
/// As [`run_fit`].
pub fn run_fit_with(
    job: &FitJob,
    decoder: &Cvae,
    model: &BodyModel,
    progress: &dyn Fn(usize, usize, &str),
) -> Result<FitRun, Error> {
    let (cap, segments, plan) = load_capture(job)?;
    run_fit_loaded(job, &cap, segments, plan, decoder, model, progress)
}

/// Fits one segment and writes its folder; returns the fit, the folder and its marker and scan
/// residuals (mm).
#[allow(clippy::type_complexity)]
fn fit_and_write(
    job: &FitJob,
    cap: &Capture,
    seg: &Segment,
    decoder: &Cvae,
    model: &BodyModel,
    w: &mut Warnings,
) -> Result<(SegmentFit, PathBuf, Option<f64>, Option<f64>), Error> {
    let fit = fit_segment(cap, seg, &job.options, decoder, model, w)?;
    let rendered = fit.render(model);
    let fitted = fitted_markers(&fit, cap, model);
    let filled = match trial_donor(cap, &[(&fit, 1.0)], model) {
        Some(d) => filled_c3d(cap, &d)?,
        None => None,
    };
    let (dir, r) = write_segment(
        &job.out,
        &fit,
        &rendered,
        model,
        fitted.as_ref(),
        filled.as_ref(),
        w.as_slice(),
    )?;
    Ok((fit, dir, r.marker_mean_mm, r.scan_mean_mm))
}

/// Markers only: the trial still follows the scanner's frames when the capture has scans. A
/// scans folder that does not load is reported, and the trial follows the mocap frames.
fn scan_clock(
    job: &FitJob,
    cap: &Capture,
    warnings: &mut Warnings,
) -> Option<crate::io::scans::ScanSequence> {
    if cap.scans.is_some() || !job.capture.join("scans").is_dir() {
        return None;
    }
    let opts = CaptureOptions {
        skip_markers: true,
        max_points: Some(1),
        ..Default::default()
    };
    match Capture::load(&job.capture, &opts) {
        Ok(c) => c.scans,
        Err(e) => {
            warnings.push(
                job.capture.join("scans").display().to_string(),
                format!("the scans do not load ({e}): the trial follows the mocap frames"),
            );
            None
        }
    }
}

fn run_fit_loaded(
    job: &FitJob,
    cap: &Capture,
    segments: Vec<Segment>,
    plan: Option<SegmentPlan>,
    decoder: &Cvae,
    model: &BodyModel,
    progress: &dyn Fn(usize, usize, &str),
) -> Result<FitRun, Error> {
    std::fs::create_dir_all(&job.out).map_err(|source| crate::error::WriteError {
        path: job.out.clone(),
        source,
    })?;
    let mut warnings = cap.warnings.clone();
    let mut outcomes = Vec::new();
    let mut fits = Vec::new();
    for (i, seg) in segments.iter().enumerate() {
        progress(i, segments.len(), &seg.name);
        let t0 = std::time::Instant::now();
        let mut w = Warnings::new();
        let fitted = fit_and_write(job, cap, seg, decoder, model, &mut w);
        outcomes.push(match fitted {
            Ok((fit, dir, mres, sres)) => {
                if plan.is_some() {
                    fits.push(fit);
                }
                SegmentOutcome {
                    name: seg.name.clone(),
                    folder: Some(seg.name.clone()),
                    dir: Some(dir),
                    error: None,
                    marker_residual_mm: mres,
                    scan_residual_mm: sres,
                    seconds: t0.elapsed().as_secs_f64(),
                }
            }
            Err(e) => {
                tracing::error!("segment {}: {e:#}", seg.name);
                SegmentOutcome {
                    name: seg.name.clone(),
                    folder: None,
                    dir: None,
                    error: Some(e.to_string()),
                    marker_residual_mm: None,
                    scan_residual_mm: None,
                    seconds: t0.elapsed().as_secs_f64(),
                }
            }
        });
        warnings.extend(w);
    }
    let trial = match plan {
        Some(_) if fits.is_empty() => {
            warnings.push(
                job.capture.display().to_string(),
                "no segment of the trial was fitted: no trial/ output",
            );
            None
        }
        Some(plan) => {
            let failed: Vec<String> = outcomes
                .iter()
                .filter_map(|o| o.error.as_ref().map(|e| format!("{}: {e}", o.name)))
                .collect();
            let refs: Vec<&SegmentFit> = fits.iter().collect();
            let clock = scan_clock(job, cap, &mut warnings);
            let r = crate::trial::write_trial(
                &job.out,
                cap,
                plan,
                &refs,
                failed,
                model,
                clock.as_ref(),
                job.rate_hz,
                &mut warnings,
            )?;
            tracing::info!(
                "trial: {} frames over {:.2}-{:.2} s from {} segments; largest joint jump {:.1} mm",
                r.frames,
                r.time_range_s[0],
                r.time_range_s[1],
                r.segments.len(),
                r.largest_joint_jump_mm
            );
            Some(r)
        }
        None => None,
    };
    let summary = serde_json::json!({ "capture": job.capture, "options": job.options, "segments": outcomes, "trial": trial, "warnings": warnings });
    let text = crate::error::to_json_pretty(&summary, "report.json")?;
    write_bytes_atomic(&job.out.join("report.json"), text.as_bytes())?;
    Ok(FitRun {
        segments: outcomes,
        warnings,
        trial,
    })
}
