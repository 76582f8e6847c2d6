//! A subject's calibration (`complete4d subject`): β and each marker's place on the body,
//! estimated from one or more segments of the subject (the placement stage, unknown labels
//! attached), and written as a marker set in the shipped format with the subject's shape
//! (`beta`) and a `[calibration]` record (segments, placement prior, passes, residual per
//! label, and how far each marker moved from where the set's rule or the attachment put it).
//! Later fits of the subject reuse it with `--marker-set` / `--subject`: its markers as placed,
//! its β as the start and the mean of the shape prior.
//!
//! Several segments are combined by averaging: β over the segments, each label's calibrated rest
//! position over the segments that used it, put back on the mean shape's surface. The whole is
//! repeated in passes ([`CALIBRATION_PASSES`]), each fitting the segments with the set the pass
//! before combined as the placement prior's centre and its β held. Markers the first pass moved far
//! more than the others ([`OUTLIER_FACTOR`]) are relaxed: the first pass runs again from its own
//! markers with their placement prior weaker, and so do the later passes.

mod markers;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use crate::body::markers::{Marker, MarkerSet};
use crate::body::model::BodyModel;
use crate::capture::marker_cycles::cycles_from_markers;
use crate::capture::{Capture, CaptureOptions, Segment};
use crate::decoder::model::Cvae;
use crate::error::Error;
use crate::fit::{FitOptions, RELAXED_PLACEMENT, SegmentFit, fit_segment};
use crate::warnings::Warnings;

pub use markers::calibrated_set;
use markers::{check_usable, combine, moved_mm, outliers};

/// Placement prior of a calibration: weaker than a fit's ([`crate::fit::FIT_PLACEMENT`]), since
/// placing the markers is what a calibration is for (chosen on `eval real`; docs/method.md).
pub const CALIBRATION_PLACEMENT: f64 = 0.05;
/// Calibration passes: each fits the segments again with the placement prior centred on the set
/// the pass before calibrated (and its shape held), so the prior's pull toward the set's rule
/// weakens pass by pass (chosen on `eval real`; docs/method.md).
pub const CALIBRATION_PASSES: usize = 2;
/// A marker that a calibration's first pass moved more than this many times the median move of
/// the set's markers is an outlier (a wand, a misplaced marker): the first pass is run again with
/// its placement prior relaxed ([`FitOptions::relaxed_markers`]), and so are the later passes;
/// the quadratic prior would otherwise spread its move over the pose, the shape and its neighbours.
pub const OUTLIER_FACTOR: f32 = 3.0;
/// Least move (m) of an outlier, whatever the median: with the placement off, or every marker
/// where the set puts it, nothing is an outlier.
pub const OUTLIER_FLOOR_M: f32 = 0.005;

/// Fewest markers a calibration accepts per segment.
pub const MIN_MARKERS: usize = 4;

/// One segment's calibration ([`calibrate_segment`]).
#[derive(Debug, Clone)]
pub struct SegmentCalibration {
    /// The last pass's fit.
    pub fit: SegmentFit,
    /// Its markers at their calibrated places (`None` without markers).
    pub set: Option<MarkerSet>,
    /// The set the first pass fitted: the rule's markers and the attached ones.
    pub matched: Option<MarkerSet>,
    /// Where each of `matched`'s markers comes from (set, dictionary, attached).
    pub sources: Vec<String>,
}

/// Calibrates on one segment of `cap` as [`calibrate`] does, `passes` times.
///
/// # Errors
/// A fit that fails.
pub fn calibrate_segment(
    cap: &Capture,
    seg: &Segment,
    opts: &FitOptions,
    passes: usize,
    decoder: &Cvae,
    model: &BodyModel,
    warnings: &mut Warnings,
) -> Result<SegmentCalibration, Error> {
    let mut opts = opts.clone();
    // The set the first pass fitted (the rule's markers and the attached ones), and their sources.
    let mut first: Option<(Option<MarkerSet>, Vec<String>)> = None;
    let (last, _) = run_passes(&mut opts, passes, &seg.name, model, |opts| {
        let fit = fit_segment(cap, seg, opts, decoder, model, warnings)?;
        first.get_or_insert_with(|| (fit.marker_set.clone(), fit.marker_sources.clone()));
        Ok(Pass {
            set: calibrated_set(&fit, model, "calibrated"),
            placed: fit
                .marker_set
                .iter()
                .flat_map(|s| s.markers.clone())
                .collect(),
            again: fit.marker_set.clone(),
            out: fit,
        })
    })?;
    let (matched, sources) = first.unwrap_or_default();
    Ok(SegmentCalibration {
        fit: last.out,
        set: last.set,
        matched,
        sources,
    })
}

/// What to calibrate on.
#[derive(Debug, Clone)]
pub struct SubjectJob {
    /// Captures of the subject (folders or bare C3D files).
    pub captures: Vec<PathBuf>,
    /// Segments to use in every capture; empty: the capture's segments, else its first gait
    /// cycles from the markers.
    pub segments: Vec<Segment>,
    /// Gait cycles per capture when segments are found from the markers.
    pub cycles: usize,
    /// Fit options (markers only is forced; their placement is replaced by `placement`).
    pub options: FitOptions,
    /// The placement prior weight ([`CALIBRATION_PLACEMENT`] by default; 0: the set as placed).
    pub placement: f64,
    /// Name of the subject (the set's name).
    pub name: String,
    /// Calibration passes ([`CALIBRATION_PASSES`] by default).
    pub passes: usize,
}

/// Calibrates the subject: fits every segment with placement and attachment and combines them,
/// [`SubjectJob::passes`] times, each pass's placement prior centred on the set the pass before
/// combined (its shape held, as a subject file's is).
///
/// # Errors
/// Unreadable captures, no segment, a fit that fails, a segment with fewer than [`MIN_MARKERS`]
/// usable markers.
pub fn calibrate(
    job: &SubjectJob,
    decoder: &Cvae,
    model: &BodyModel,
    warnings: &mut Warnings,
) -> Result<MarkerSet, Error> {
    let mut opts = job.options.clone();
    opts.selection.scans = false;
    opts.selection.markers = true;
    opts.placement.weight = Some(job.placement).filter(|w| *w > 0.0);
    opts.markers.given = None;
    let work = load_work(job)?;
    if work.iter().all(|(_, _, s)| s.is_empty()) {
        return Err(Error::Usage("no segment to calibrate on".into()));
    }
    let (last, placed) = run_passes(&mut opts, job.passes, &job.name, model, |opts| {
        let mut fits: Vec<(String, SegmentFit)> = Vec::new();
        for (path, cap, segments) in &work {
            for seg in segments {
                let fit = fit_segment(cap, seg, opts, decoder, model, warnings)?;
                check_usable(&fit, path, seg)?;
                fits.push((path.display().to_string(), fit));
            }
        }
        let placed: Vec<Marker> = fits
            .iter()
            .flat_map(|(_, f)| f.marker_set.iter().flat_map(|s| s.markers.clone()))
            .collect();
        let combined = combine(job, opts, &fits, model);
        let again = first_pass_set(&job.name, &combined, &placed);
        Ok(Pass {
            set: Some(combined),
            placed,
            again: Some(again),
            out: (),
        })
    })?;
    let mut set = last
        .set
        .ok_or_else(|| Error::Usage("no segment to calibrate on".into()))?;
    let moved = moved_mm(&set, &placed, model);
    if let Some(c) = set.calibration.as_mut() {
        c.moved_mm = moved;
    }
    Ok(set)
}

/// The markers of `combined` as `placed` (the first one of a label) put them, in its order.
fn first_pass_set(name: &str, combined: &MarkerSet, placed: &[Marker]) -> MarkerSet {
    let mut by_label: BTreeMap<&str, &Marker> = BTreeMap::new();
    for m in placed {
        by_label.entry(m.label.as_str()).or_insert(m);
    }
    MarkerSet::new(
        name.to_string(),
        "the first calibration pass's markers".to_string(),
        combined
            .markers
            .iter()
            .filter_map(|m| by_label.get(m.label.as_str()).map(|m| (*m).clone()))
            .collect(),
    )
}

/// Each capture of `job`, loaded markers only, with the segments to calibrate on: the job's, else
/// the capture's, else its first gait cycles from the markers.
fn load_work(job: &SubjectJob) -> Result<Vec<(PathBuf, Capture, Vec<Segment>)>, Error> {
    let mut work = Vec::new();
    for path in &job.captures {
        let cap = Capture::load(
            path,
            &CaptureOptions {
                skip_scans: true,
                ..Default::default()
            },
        )?;
        let segments = if !job.segments.is_empty() {
            job.segments.clone()
        } else if !cap.segments.is_empty() {
            cap.segments.clone()
        } else {
            let mut c = cycles_from_markers(&cap)?;
            c.truncate(job.cycles.max(1));
            c
        };
        work.push((path.clone(), cap, segments));
    }
    Ok(work)
}

/// One calibration pass: the set it calibrated, the markers it fitted as they were placed (set
/// rule, dictionary or attachment), the set to run it again from with outliers relaxed, and what
/// else the caller keeps of it.
struct Pass<T> {
    set: Option<MarkerSet>,
    placed: Vec<Marker>,
    again: Option<MarkerSet>,
    out: T,
}

/// The calibration's pass loop: `passes` passes of `pass`, each after the first from the set the
/// one before calibrated. Markers the first pass moved far more than the others ([`outliers`]) are
/// relaxed and the first pass is run again from its own markers ([`Pass::again`]). Returns the last pass
/// and each label's marker as the first pass placed it.
fn run_passes<T>(
    opts: &mut FitOptions,
    passes: usize,
    name: &str,
    model: &BodyModel,
    mut pass: impl FnMut(&FitOptions) -> Result<Pass<T>, Error>,
) -> Result<(Pass<T>, BTreeMap<String, Marker>), Error> {
    let mut placed: BTreeMap<String, Marker> = BTreeMap::new();
    let mut first = true;
    let mut done = 0;
    loop {
        let mut out = pass(opts)?;
        if first {
            for m in &out.placed {
                placed.entry(m.label.clone()).or_insert_with(|| m.clone());
            }
        }
        if let (true, true, Some(set)) = (first, opts.placement.relaxed.is_empty(), &out.set) {
            let (relaxed, median) = outliers(set, |l| placed.get(l), model);
            if !relaxed.is_empty() {
                say_relaxed(name, &relaxed, median);
                opts.placement.relaxed = relaxed;
                // Again from the markers as the first pass placed them (its attachment kept).
                opts.markers.given = out.again.take().map(Arc::new);
                continue;
            }
        }
        first = false;
        done += 1;
        match &out.set {
            Some(set) if done < passes.max(1) => opts.markers.given = Some(Arc::new(set.clone())),
            _ => return Ok((out, placed)),
        }
    }
}

/// Logs the outliers a calibration relaxes.
fn say_relaxed(name: &str, relaxed: &[String], median_m: f32) {
    tracing::info!(
        "{name}: {} moved more than {OUTLIER_FACTOR}× the median marker ({:.1} mm) in the first \
         calibration pass: it is run again with their placement prior at {RELAXED_PLACEMENT}",
        relaxed.join(", "),
        median_m * 1000.0
    );
}
