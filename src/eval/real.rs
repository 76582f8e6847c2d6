//! `eval real`: markers-only completion of real gait trials (a C3D file, with or without its
//! marker set: without one, the shipped set that knows the most labels, the landmark dictionary
//! and attachment map the labels). Gait cycles are cut from the left foot's stance onsets (the
//! first left heel, ankle or metatarsal marker whose horizontal speed falls under 0.3 m/s). Per
//! trial:
//!
//! - (a) calibration: the first cycle with every marker, unknown labels attached and the
//!   placement estimated in the subject calibration's passes
//!   ([`crate::subject::CALIBRATION_PASSES`]); residual of all markers used at every
//!   recorded frame, of the last pass's fit (mm);
//! - (c) marker hold-out: the next cycle with every fourth label of the calibrated set left out
//!   of the fit, once with the markers as the set, dictionary and attachment place them (rule)
//!   and once as calibrated on the first cycle (its placement and β); error of the held-out
//!   markers (mm);
//! - (b) temporal hold-out: the next cycle with the calibrated markers observed at 20 and at 5 of
//!   the 100 slots; error of every marker (mm).
//!
//! Errors are those of the fit's `markers_fitted.c3d` against the input at every recorded frame
//! of the cycle.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::body::model::BodyModel;
pub use crate::capture::marker_cycles::{cycle_from_markers, cycles_from_markers};
use crate::capture::{Capture, CaptureOptions};
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fit::{FitOptions, SegmentFit, fit_segment};
use crate::io::atomic::write_bytes_atomic;
use crate::report::markers_fitted::fitted_markers;
use crate::subject::{
    CALIBRATION_PASSES, CALIBRATION_PLACEMENT, SegmentCalibration, calibrate_segment,
};
use crate::warnings::Warnings;

use super::real_fills::{held_out_fills, temporal_fills};
pub use super::real_table::table;

/// Observed slots of the temporal hold-out (b).
pub const TEMPORAL_SLOTS: [usize; 2] = [20, 5];

/// One trial's result.
#[derive(Debug, Clone, Serialize)]
pub struct RealResult {
    /// C3D file.
    pub file: String,
    /// Marker set whose labels were used as they are (given, or the best shipped one), or
    /// `dictionary`.
    pub marker_set: String,
    /// Labelled markers in the file.
    pub labels: usize,
    /// Calibration cycle (capture clock, s).
    pub calibration_cycle: [f64; 2],
    /// Test cycle (capture clock, s); the calibration cycle when the trial has one only.
    pub test_cycle: [f64; 2],
    /// Whether the test cycle is another cycle than the calibration one.
    pub test_is_other_cycle: bool,
    /// Markers used on the calibration cycle (known and attached).
    pub used: usize,
    /// Of them, attached automatically.
    pub attached: usize,
    /// (a) Mean residual of the markers used, calibration cycle (mm).
    pub calibration_residual_mm: f64,
    /// Markers held out of the test cycle's fits.
    pub held_out: usize,
    /// (c) Mean error of the held-out markers, markers as placed by set, dictionary and
    /// attachment (mm).
    pub held_out_rule_mm: f64,
    /// (c) The same with the markers calibrated on the first cycle (mm).
    pub held_out_calibrated_mm: f64,
    /// Mean residual of the used markers on the test cycle, calibrated (mm).
    pub test_residual_mm: f64,
    /// (b) Temporal hold-out on the test cycle, calibrated markers observed at 20 of the 100
    /// slots: mean error of all the markers at every recorded frame (mm).
    pub temporal_20_mm: f64,
    /// (b) The same from 5 slots (mm).
    pub temporal_5_mm: f64,
    /// (b) 20 slots, complete4d's completion with the observed slots kept: the body plus the
    /// observed residual splined across (mm).
    pub temporal_20_fill_mm: f64,
    /// (b) 20 slots, the cubic spline through the observed slots (mm).
    pub temporal_20_spline_mm: f64,
    /// (b) 5 slots, complete4d's completion (mm).
    pub temporal_5_fill_mm: f64,
    /// (b) 5 slots, the cubic spline (mm).
    pub temporal_5_spline_mm: f64,
    /// (c) calibrated, complete4d's fill: the virtual markers moved by their parts' recorded
    /// markers (mm); NaN when the trial has one cycle.
    pub held_out_fill_mm: f64,
    /// (c) the rigid-body fill from the calibration cycle's samples (mm).
    pub held_out_rigid_mm: f64,
    /// (c) the Gløersen–Federolf fill over the calibration and test cycles (mm).
    pub held_out_gf_mm: f64,
    /// Wall time of the fits (s).
    pub seconds: f64,
}

/// Where a trial's C3D comes from.
#[derive(Debug, Clone)]
pub enum TrialSource {
    /// A file on disk.
    File(PathBuf),
    /// A file embedded in the binary: its name and bytes.
    Embedded(&'static str, &'static [u8]),
}

/// A real trial and the marker set its labels follow, if given.
#[derive(Debug, Clone)]
pub struct RealTrial {
    /// The C3D file.
    pub source: TrialSource,
    /// Marker set name or TOML path (`None`: from the labels).
    pub marker_set: Option<String>,
}

impl RealTrial {
    /// The trial's name (file stem).
    pub fn name(&self) -> String {
        let p = match &self.source {
            TrialSource::File(p) => p.as_path(),
            TrialSource::Embedded(n, _) => Path::new(n),
        };
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Parses `C3D` or `C3D=SET` (a file and its marker set).
    ///
    /// # Errors
    /// An empty file or set.
    pub fn parse(spec: &str) -> Result<Self, Error> {
        match spec.split_once('=') {
            Some((f, s)) if !f.is_empty() && !s.is_empty() => Ok(Self {
                source: TrialSource::File(PathBuf::from(f)),
                marker_set: Some(s.to_string()),
            }),
            None if !spec.is_empty() => Ok(Self {
                source: TrialSource::File(PathBuf::from(spec)),
                marker_set: None,
            }),
            _ => Err(Error::Usage(format!(
                "trial {spec:?}: expected FILE.c3d or FILE.c3d=MARKER_SET"
            ))),
        }
    }
}

/// The real gait trials shipped with complete4d (embedded from `fixtures/c3d/`; terms in
/// fixtures/README.md): Walk1 (Motion Analysis, Helen Hayes), vicon_zerowire (Vicon Nexus,
/// Plug-in Gait), admarche2 (Biogesta, 17 markers).
pub fn shipped_trials() -> Vec<RealTrial> {
    let t = |name: &'static str, bytes: &'static [u8], set: &str| RealTrial {
        source: TrialSource::Embedded(name, bytes),
        marker_set: Some(set.to_string()),
    };
    vec![
        t(
            "Walk1.c3d",
            include_bytes!("../../fixtures/c3d/Walk1.c3d"),
            "helen_hayes",
        ),
        t(
            "vicon_zerowire.c3d",
            include_bytes!("../../fixtures/c3d/vicon_zerowire.c3d"),
            "plugin_gait",
        ),
        t(
            "admarche2.c3d",
            include_bytes!("../../fixtures/c3d/admarche2.c3d"),
            "biogesta17",
        ),
    ]
}

/// Mean distances (mm) of the fit's `markers_fitted.c3d` markers (the set's, placed as fitted)
/// to the input's observations at every recorded frame of the segment: over the labels `split`
/// accepts, and over the others.
fn fitted_errors(
    fit: &SegmentFit,
    cap: &Capture,
    model: &BodyModel,
    split: impl Fn(&str) -> bool,
) -> (f64, f64) {
    let (Some(fm), Some(mk)) = (fitted_markers(fit, cap, model), cap.markers.as_ref()) else {
        return (f64::NAN, f64::NAN);
    };
    let data = &mk.data;
    let first = (fm.first_frame - data.first_frame) as usize;
    let n = fm.labels.len();
    let cols: Vec<(Option<usize>, bool)> = fm
        .labels
        .iter()
        .map(|l| (data.index_of(l), split(l)))
        .collect();
    let mut sums = [(0.0f64, 0usize); 2];
    for k in 0..fm.frames {
        for (j, (c, side)) in cols.iter().enumerate() {
            if let Some(o) = c.and_then(|i| data.position(first + k, i)) {
                let p = fm.positions_m[k * n + j];
                let d2 = (o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2) + (o[2] - p[2]).powi(2);
                let e = &mut sums[usize::from(!*side)];
                e.0 += (d2 as f64).sqrt() * 1000.0;
                e.1 += 1;
            }
        }
    }
    let mean = |(s, c): (f64, usize)| if c > 0 { s / c as f64 } else { f64::NAN };
    (mean(sums[0]), mean(sums[1]))
}

/// Lays `trial` out as a capture folder in `work` (its C3D as `markers.c3d`, a calibration
/// naming its marker set) and loads it; returns the folder (absolute), the C3D's name and the
/// capture.
///
/// # Errors
/// Unreadable C3D, write failures.
pub(crate) fn lay_out_trial(
    trial: &RealTrial,
    work: &Path,
) -> Result<(PathBuf, String, Capture), Error> {
    std::fs::create_dir_all(work).map_err(|source| crate::error::WriteError {
        path: work.to_path_buf(),
        source,
    })?;
    // The test fits name their marker sets by path: absolute, since a relative one is read
    // against the capture's folder (this one).
    let work = std::path::absolute(work).map_err(|source| crate::error::WriteError {
        path: work.to_path_buf(),
        source,
    })?;
    let (c3d_name, bytes) = match &trial.source {
        TrialSource::File(p) => (
            p.display().to_string(),
            std::fs::read(p).map_err(|e| crate::error::C3dError::io(p, e))?,
        ),
        TrialSource::Embedded(n, b) => (format!("{n} (embedded)"), b.to_vec()),
    };
    write_bytes_atomic(&work.join("markers.c3d"), &bytes)?;
    let calib = match &trial.marker_set {
        Some(s) => format!("[mocap]\nmarker_set = \"{s}\"\n"),
        None => "[mocap]\n".to_string(),
    };
    write_bytes_atomic(&work.join("calib.toml"), calib.as_bytes())?;
    let cap = Capture::load(&work, &CaptureOptions::default())?;
    Ok((work, c3d_name, cap))
}

/// Runs the evaluation on one trial in the folder `work` (a capture folder is laid out there,
/// with the marker sets of the test cycle's fits: `rule.toml`, `calibrated.toml`), fitting with
/// `base` (markers only).
///
/// # Errors
/// Unreadable C3D, no cycle found, fit failures.
pub fn run_trial(
    trial: &RealTrial,
    decoder: &Cvae,
    work: &Path,
    base: &FitOptions,
) -> Result<RealResult, Error> {
    let model = BodyModel::shipped()?;
    let (work, c3d_name, cap) = lay_out_trial(trial, work)?;
    let cycles = cycles_from_markers(&cap)?;
    let cal_seg = cycles[0].clone();
    let test_seg = cycles
        .iter()
        .find(|c| c.start_s >= cal_seg.end_s - 1e-6)
        .or(cycles.get(1))
        .unwrap_or(&cal_seg)
        .clone();
    let mut opts = base.clone();
    opts.selection.scans = false;
    opts.markers.set = trial.marker_set.clone();
    // The calibration's own prior; the options' placement is that of the test cycle's fits.
    opts.placement.weight = Some(CALIBRATION_PLACEMENT);
    let mut w = Warnings::new();
    let t0 = std::time::Instant::now();
    // (a) Calibration cycle: all markers, attachment, placement, in the calibration's passes.
    let SegmentCalibration {
        fit: cal,
        set: calibrated,
        matched,
        sources,
    } = calibrate_segment(
        &cap,
        &cal_seg,
        &opts,
        CALIBRATION_PASSES,
        decoder,
        &model,
        &mut w,
    )?;
    let no_markers = || CaptureError::format(&cap.root, "", "no marker could be used");
    let rule = matched.ok_or_else(no_markers)?;
    let calibrated = calibrated.ok_or_else(no_markers)?;
    let cal_residual = fitted_errors(&cal, &cap, &model, |_| true).0;
    let attached = sources.iter().filter(|s| s.starts_with("attached")).count();
    // (c) Test cycle: every fourth label held out, rule and calibrated placement.
    let held: Vec<String> = rule
        .labels()
        .into_iter()
        .enumerate()
        .filter(|(i, _)| i % 4 == 3)
        .map(|(_, l)| l)
        .collect();
    // The test cycle's fits: markers as in the set file at `path`, none attached.
    let test_opts = |path: &Path| {
        let mut o = base.clone();
        o.selection.scans = false;
        o.markers.set = Some(path.display().to_string());
        o.markers.attach = false;
        o
    };
    let mut results = Vec::new();
    let mut held_fills = None;
    for (file, set) in [("rule.toml", &rule), ("calibrated.toml", &calibrated)] {
        let path = work.join(file);
        let header = format!(
            "{} of {c3d_name}, from the fit of {}",
            set.name, cal_seg.name
        );
        write_bytes_atomic(&path, set.to_toml(&header)?.as_bytes())?;
        let mut o = test_opts(&path);
        o.markers.exclude = held.clone();
        let fit = fit_segment(&cap, &test_seg, &o, decoder, &model, &mut w)?;
        results.push(fitted_errors(&fit, &cap, &model, |l| {
            held.iter().any(|h| h == l)
        }));
        if file == "calibrated.toml" && test_seg.start_s != cal_seg.start_s {
            held_fills = held_out_fills(&fit, &cap, &model, &held, cal_seg.start_s);
        }
    }
    // (b) Test cycle from K slots, calibrated markers: error of every marker at every frame.
    let (temporal, temporal_fills_mm) = temporal_holdout(
        &cap,
        &test_seg,
        &test_opts(&work.join("calibrated.toml")),
        decoder,
        &model,
        &mut w,
    )?;
    let [held_fill, held_rigid, held_gf] = held_fills.unwrap_or([f64::NAN; 3]);
    let seconds = t0.elapsed().as_secs_f64();
    Ok(RealResult {
        file: c3d_name,
        marker_set: rule.name.clone(),
        labels: cap
            .markers
            .as_ref()
            .map_or(0, |m| m.used.iter().filter(|u| **u).count()),
        calibration_cycle: [cal_seg.start_s, cal_seg.end_s],
        test_cycle: [test_seg.start_s, test_seg.end_s],
        test_is_other_cycle: test_seg.start_s != cal_seg.start_s,
        used: rule.markers.len(),
        attached,
        calibration_residual_mm: cal_residual,
        held_out: held.len(),
        held_out_rule_mm: results[0].0,
        held_out_calibrated_mm: results[1].0,
        test_residual_mm: results[1].1,
        temporal_20_mm: temporal[0],
        temporal_5_mm: temporal[1],
        temporal_20_fill_mm: temporal_fills_mm[0].0,
        temporal_20_spline_mm: temporal_fills_mm[0].1,
        temporal_5_fill_mm: temporal_fills_mm[1].0,
        temporal_5_spline_mm: temporal_fills_mm[1].1,
        held_out_fill_mm: held_fill,
        held_out_rigid_mm: held_rigid,
        held_out_gf_mm: held_gf,
        seconds,
    })
}

/// (b) per slot count: the fitted errors, and the completions' (ours, spline).
type Temporal = (Vec<f64>, Vec<(f64, f64)>);

/// (b) per count of [`TEMPORAL_SLOTS`]: the fit's error at every marker and frame, and the
/// data-consistent and spline completions' errors ([`temporal_fills`]).
///
/// # Errors
/// A fit that fails.
fn temporal_holdout(
    cap: &Capture,
    seg: &crate::capture::Segment,
    base: &FitOptions,
    decoder: &Cvae,
    model: &BodyModel,
    w: &mut Warnings,
) -> Result<Temporal, Error> {
    let (mut fitted, mut fills) = (Vec::new(), Vec::new());
    for k in TEMPORAL_SLOTS {
        let mut o = base.clone();
        o.selection.frames = Some(k);
        let fit = fit_segment(cap, seg, &o, decoder, model, w)?;
        fitted.push(fitted_errors(&fit, cap, model, |_| true).0);
        fills.push(temporal_fills(&fit, cap, model, k)?.unwrap_or((f64::NAN, f64::NAN)));
    }
    Ok((fitted, fills))
}

/// Runs every trial in `work/<name>/`; a trial that fails is reported in its row.
pub fn run_all(
    trials: &[RealTrial],
    decoder: &Cvae,
    work: &Path,
    base: &FitOptions,
    progress: &dyn Fn(usize, usize, &str),
) -> Vec<(RealTrial, Result<RealResult, String>)> {
    trials
        .iter()
        .enumerate()
        .map(|(i, t)| {
            progress(i, trials.len(), &t.name());
            let r = run_trial(t, decoder, &work.join(t.name()), base).map_err(|e| {
                tracing::error!("{}: {e:#}", t.name());
                e.to_string()
            });
            (t.clone(), r)
        })
        .collect()
}
