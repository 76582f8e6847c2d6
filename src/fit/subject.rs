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

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::body::markers::{CalibrationRecord, Marker, MarkerSet};
use crate::body::model::{BodyModel, NUM_BETAS, NUM_JOINTS};
use crate::body::surface::closest_point;
use crate::capture::marker_cycles::cycles_from_markers;
use crate::capture::{Capture, CaptureOptions, Segment};
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fit::{FitOptions, RELAXED_PLACEMENT, Rendered, SegmentFit, fit_segment};
use crate::math::Vec3;
use crate::warnings::Warnings;

/// Placement prior of a calibration: weaker than a fit's ([`crate::fit::FIT_PLACEMENT`]), since
/// placing the markers is what a calibration is for. On the 10 tuned-on real trials of `eval real`
/// the calibrated markers of a later cycle were 11.1 mm from the held-out data at 0.05 and 12.5 at
/// 0.1 (the test fits at the same weight), 14.5 at 0.2; weaker than 0.05 overfits (docs/method.md).
pub const CALIBRATION_PLACEMENT: f64 = 0.05;
/// Calibration passes: each fits the segments again with the placement prior centred on the set
/// the pass before calibrated (and its shape held), so the prior's pull toward the set's rule
/// weakens pass by pass. On the 10 tuned-on real trials of `eval real` the calibrated markers of a
/// later cycle were 9.6 mm from the held-out data after one pass, 8.0 after two (better on all 10)
/// and 8.0 after three (mixed); markers moved 25–45 mm on a simulated Plug-in Gait subject were
/// recovered to 8.1 mm (median) after one pass and 4.6 after two (docs/method.md).
pub const CALIBRATION_PASSES: usize = 2;
/// A marker that a calibration's first pass moved more than this many times the median move of
/// the set's markers is an outlier (a wand, a misplaced marker): the first pass is run again with
/// its placement prior relaxed ([`FitOptions::relaxed_markers`]), and so are the later passes.
/// The quadratic prior otherwise spreads an outlier's move over the pose, the shape and the
/// markers near it (a simulated Plug-in Gait subject: the marker on an 80 mm wand 10.1 mm from
/// its truth, its thigh neighbour 8.2; docs/method.md, Marker labels).
pub const OUTLIER_FACTOR: f32 = 3.0;
/// Least move (m) of an outlier, whatever the median: with the placement off, or every marker
/// where the set puts it, nothing is an outlier. It binds only where the median move is under
/// 1.7 mm: the simulated subject's first pass has 3.4 mm, the first 8 real trials of `eval real`
/// 8.6–34 mm.
pub const OUTLIER_FLOOR_M: f32 = 0.005;

/// Fewest markers a calibration accepts per segment.
pub const MIN_MARKERS: usize = 4;

/// Least summed weight of a marker's joint over the three corners of the face nearest its rest
/// point for that face to carry it; a face less skinned by the joint (a wand's marker nearer the
/// other leg, a hand marker nearer the hip) gives way to the nearest face the joint mostly skins.
/// The stricter rule alone (1.5) had moved an acromion marker, whose nearest faces blend the
/// clavicle and the upper arm, 8.3 mm sideways on a simulated subject with the rule's placement.
const PART_OF_JOINT: f32 = 0.5;

/// A rest point put on the surface the `joint` skins (else anywhere): the marker geometry.
fn on_surface(
    r: Vec3,
    joint: usize,
    rest: &[[f32; 3]],
    model: &BodyModel,
    dense: &[f32],
    m: &Marker,
) -> Marker {
    let share = |f: usize| -> f32 {
        model.faces[f]
            .iter()
            .map(|v| dense[*v as usize * NUM_JOINTS + joint])
            .sum::<f32>()
    };
    let nearest = closest_point(rest, &model.faces, &r, |_| true);
    let part_of_joint = nearest
        .as_ref()
        .is_some_and(|s| share(s.face) >= PART_OF_JOINT);
    let on = if part_of_joint {
        nearest
    } else {
        closest_point(rest, &model.faces, &r, |f| share(f) >= 1.5).or(nearest)
    };
    match on {
        Some(s) => Marker {
            label: m.label.clone(),
            landmark: m.landmark.clone(),
            vertices: s.vertices,
            weights: s.weights,
            offset_m: (r - s.point).dot(&s.normal).clamp(-0.05, 0.3),
        },
        None => m.clone(),
    }
}

/// The joint of largest weight in one marker's row of skin weights.
fn dominant_joint(w: &[f32]) -> usize {
    (0..w.len().min(NUM_JOINTS))
        .max_by(|a, b| w[*a].total_cmp(&w[*b]))
        .unwrap_or(0)
}

/// Each marker's calibrated rest position under the fit's shape (its set's place moved by the
/// estimated displacement) and its dominant joint.
fn calibrated_rest(fit: &SegmentFit, set: &MarkerSet, model: &BodyModel) -> Vec<(Vec3, usize)> {
    let (at_rest, weights, _) = fit.marker_rig(model, set, &fit.marker_offsets);
    let w = weights.to_dense(set.markers.len());
    at_rest
        .into_iter()
        .zip(w.chunks_exact(NUM_JOINTS))
        .map(|(p, w)| (Vec3::from(p), dominant_joint(w)))
        .collect()
}

/// The fit's markers at their calibrated places, with the fit's β (`None` without markers).
/// Offsets are kept inside the marker-set bounds (−50 to 300 mm).
pub fn calibrated_set(fit: &SegmentFit, model: &BodyModel, name: &str) -> Option<MarkerSet> {
    let set = fit.marker_set.as_ref()?;
    let (rest, _) = model.rest(&fit.beta);
    let dense = model.weights.to_dense(rest.len());
    let markers = calibrated_rest(fit, set, model)
        .into_iter()
        .zip(&set.markers)
        .map(|((r, j), m)| on_surface(r, j, &rest, model, &dense, m))
        .collect();
    let mut out = MarkerSet::new(
        name,
        format!(
            "{} markers calibrated on segment {} ({:.2}-{:.2} s)",
            set.markers.len(),
            fit.segment.name,
            fit.segment.start_s,
            fit.segment.end_s
        ),
        markers,
    );
    out.beta = Some(fit.beta);
    Some(out)
}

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
    let mut fit = fit_segment(cap, seg, &opts, decoder, model, warnings)?;
    let (matched, sources) = (fit.marker_set.clone(), fit.marker_sources.clone());
    let mut set = calibrated_set(&fit, model, "calibrated");
    if let (Some(s), Some(m), true) = (&set, &matched, opts.relaxed_markers.is_empty()) {
        let (relaxed, median) = outliers(s, |l| m.markers.iter().find(|x| x.label == l), model);
        if !relaxed.is_empty() {
            say_relaxed(&seg.name, &relaxed, median);
            opts.relaxed_markers = relaxed;
            // Again from the markers as the first pass placed them (its attachment kept).
            let again = FitOptions {
                marker_set_given: Some(Arc::new(m.clone())),
                ..opts.clone()
            };
            fit = fit_segment(cap, seg, &again, decoder, model, warnings)?;
            set = calibrated_set(&fit, model, "calibrated");
        }
    }
    let mut out = SegmentCalibration {
        set,
        matched,
        sources,
        fit,
    };
    for _ in 1..passes {
        let Some(set) = out.set.take() else {
            break;
        };
        opts.marker_set_given = Some(Arc::new(set));
        out.fit = fit_segment(cap, seg, &opts, decoder, model, warnings)?;
        out.set = calibrated_set(&out.fit, model, "calibrated");
    }
    Ok(out)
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
    opts.placement = Some(job.placement).filter(|w| *w > 0.0);
    let mut work: Vec<(PathBuf, Capture, Vec<Segment>)> = Vec::new();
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
    if work.iter().all(|(_, _, s)| s.is_empty()) {
        return Err(Error::Usage("no segment to calibrate on".into()));
    }
    let mut set: Option<MarkerSet> = None;
    // Each label's marker as the first pass placed it (set rule, dictionary or attachment).
    let mut placed: BTreeMap<String, Marker> = BTreeMap::new();
    let mut pass = 0;
    // The first pass run again with its outliers relaxed: from its markers, as a first pass.
    let mut first_again = false;
    while pass < job.passes.max(1) {
        let first = set.is_none() || std::mem::take(&mut first_again);
        opts.marker_set_given = set.take().map(Arc::new);
        let mut fits: Vec<(String, SegmentFit)> = Vec::new();
        for (path, cap, segments) in &work {
            for seg in segments {
                let fit = fit_segment(cap, seg, &opts, decoder, model, warnings)?;
                check_usable(&fit, path, seg)?;
                if first {
                    for m in fit.marker_set.iter().flat_map(|s| &s.markers) {
                        placed.entry(m.label.clone()).or_insert_with(|| m.clone());
                    }
                }
                fits.push((path.display().to_string(), fit));
            }
        }
        let combined = combine(job, &opts, &fits, model);
        if first && opts.relaxed_markers.is_empty() {
            let (relaxed, median) = outliers(&combined, |l| placed.get(l), model);
            if !relaxed.is_empty() {
                say_relaxed(&job.name, &relaxed, median);
                opts.relaxed_markers = relaxed;
                // Again from the markers as the first pass placed them (its attachment kept).
                let first_set = MarkerSet::new(
                    job.name.clone(),
                    "the first calibration pass's markers".to_string(),
                    combined
                        .markers
                        .iter()
                        .filter_map(|m| placed.get(&m.label).cloned())
                        .collect(),
                );
                set = Some(first_set);
                first_again = true;
                continue;
            }
        }
        set = Some(combined);
        pass += 1;
    }
    let mut set = set.ok_or_else(|| Error::Usage("no segment to calibrate on".into()))?;
    let moved = moved_mm(&set, &placed, model);
    if let Some(c) = set.calibration.as_mut() {
        c.moved_mm = moved;
    }
    Ok(set)
}

/// The labels of `calibrated` placed more than [`OUTLIER_FACTOR`] × the median distance (and
/// more than [`OUTLIER_FLOOR_M`]) from where `placed` (by label) put them, both on the rest mesh of `calibrated`'s shape, and that
/// median (m).
fn outliers<'a>(
    calibrated: &MarkerSet,
    placed: impl Fn(&str) -> Option<&'a Marker>,
    model: &BodyModel,
) -> (Vec<String>, f32) {
    let (rest, _) = model.rest(&calibrated.beta.unwrap_or([0.0; NUM_BETAS]));
    let moved: Vec<(&str, f32)> = calibrated
        .markers
        .iter()
        .filter_map(|m| {
            let p = placed(&m.label)?;
            Some((
                m.label.as_str(),
                (m.rest_position(&rest) - p.rest_position(&rest)).norm(),
            ))
        })
        .collect();
    let mut d: Vec<f32> = moved.iter().map(|(_, d)| *d).collect();
    d.sort_by(f32::total_cmp);
    let median = d.get(d.len() / 2).copied().unwrap_or(0.0);
    let relaxed = moved
        .iter()
        .filter(|(_, d)| *d > (OUTLIER_FACTOR * median).max(OUTLIER_FLOOR_M))
        .map(|(l, _)| l.to_string())
        .collect();
    (relaxed, median)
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

/// Per label of `set`, the distance (mm, to 0.1) from where `placed` puts the marker to where
/// `set` does, both on the rest mesh of `set`'s shape.
fn moved_mm(
    set: &MarkerSet,
    placed: &BTreeMap<String, Marker>,
    model: &BodyModel,
) -> BTreeMap<String, f64> {
    let (rest, _) = model.rest(&set.beta.unwrap_or([0.0; NUM_BETAS]));
    set.markers
        .iter()
        .filter_map(|m| {
            let before = placed.get(&m.label)?;
            let d =
                f64::from((m.rest_position(&rest) - before.rest_position(&rest)).norm()) * 1000.0;
            Some((m.label.clone(), (d * 10.0).round() / 10.0))
        })
        .collect()
}

/// A calibration fit's error when it used fewer than [`MIN_MARKERS`] markers.
fn check_usable(fit: &SegmentFit, path: &Path, seg: &Segment) -> Result<(), Error> {
    let used = fit.marker_set.as_ref().map_or(0, |s| s.markers.len());
    if used >= MIN_MARKERS {
        return Ok(());
    }
    Err(CaptureError::format(
        path,
        format!("segment {}", seg.name),
        format!(
            "{used} usable markers ({}): a calibration needs at least {MIN_MARKERS}",
            fit.markers_used.join(", ")
        ),
    )
    .into())
}

/// One pass's subject set from its fits (`capture`, fit): β the mean over the segments, each
/// label's rest position the mean of its calibrated ones, put back on the mean shape's surface.
fn combine(
    job: &SubjectJob,
    opts: &FitOptions,
    fits: &[(String, SegmentFit)],
    model: &BodyModel,
) -> MarkerSet {
    let n = fits.len() as f32;
    let beta: [f32; NUM_BETAS] =
        std::array::from_fn(|k| fits.iter().map(|(_, f)| f.beta[k]).sum::<f32>() / n);
    let mut order: Vec<(Marker, usize)> = Vec::new();
    let mut sums: BTreeMap<String, (Vec3, usize)> = BTreeMap::new();
    let mut residual: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    let mut segments = Vec::new();
    for (src, fit) in fits {
        let Some(set) = fit.marker_set.as_ref() else {
            continue;
        };
        segments.push(format!(
            "{src}: {} {:.3}-{:.3} s",
            fit.segment.name, fit.segment.start_s, fit.segment.end_s
        ));
        for (m, (r, j)) in set.markers.iter().zip(calibrated_rest(fit, set, model)) {
            let e = sums.entry(m.label.clone()).or_insert((Vec3::zeros(), 0));
            e.0 += r;
            e.1 += 1;
            if !order.iter().any(|(o, _)| o.label == m.label) {
                order.push((m.clone(), j));
            }
        }
        let rendered = Rendered {
            meshes: Vec::new(),
            markers: fit.render_markers(model),
        };
        for (l, v) in crate::report::fit::residuals(fit, &rendered).0 {
            let e = residual.entry(l).or_insert((0.0, 0));
            e.0 += v;
            e.1 += 1;
        }
    }
    let mut not_used: Vec<String> = fits
        .iter()
        .flat_map(|(_, f)| f.data.marker_labels.iter().cloned())
        .filter(|l| !sums.contains_key(l))
        .collect();
    not_used.sort();
    not_used.dedup();
    let (rest, _) = model.rest(&beta);
    let dense = model.weights.to_dense(rest.len());
    let markers: Vec<Marker> = order
        .iter()
        .map(|(m, j)| {
            let (s, c) = sums[&m.label];
            on_surface(s / c as f32, *j, &rest, model, &dense, m)
        })
        .collect();
    let mut set = MarkerSet::new(
        job.name.clone(),
        format!(
            "subject {} calibrated on {} segments ({} markers)",
            job.name,
            segments.len(),
            markers.len()
        ),
        markers,
    );
    set.beta = Some(beta);
    set.calibration = Some(CalibrationRecord {
        segments,
        placement: opts.placement.unwrap_or(0.0),
        passes: job.passes.max(1),
        residual_mm: residual
            .into_iter()
            .map(|(l, (s, c))| (l, (s / c as f64 * 10.0).round() / 10.0))
            .collect(),
        not_used,
        moved_mm: BTreeMap::new(),
        relaxed: opts.relaxed_markers.clone(),
    });
    set
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_marker_on_its_rule_is_put_back_where_it_was() {
        // Every shipped marker's own rest point, put on the surface of its dominant joint, stays
        // there, within 0.5 mm but for the sacrum markers (the acromion markers, on faces that
        // blend the clavicle and the upper arm, had moved 8.3 mm with the stricter face rule).
        let model = BodyModel::shipped().unwrap();
        let rest = &model.v_template;
        let dense = model.weights.to_dense(rest.len());
        for name in ["plugin_gait", "qualisys16", "helen_hayes"] {
            let set = MarkerSet::resolve(name, Path::new("."), model.num_vertices()).unwrap();
            for (m, p) in set.markers.iter().zip(set.rest_positions(rest)) {
                let w: Vec<f32> = (0..NUM_JOINTS)
                    .map(|j| {
                        m.vertices
                            .iter()
                            .zip(m.weights)
                            .map(|(v, b)| b * dense[*v as usize * NUM_JOINTS + j])
                            .sum()
                    })
                    .collect();
                let back = on_surface(Vec3::from(p), dominant_joint(&w), rest, &model, &dense, m);
                let d = (back.rest_position(rest) - Vec3::from(p)).norm() * 1000.0;
                // Up to 2.3 mm where the surface under a marker off the skin is hollow (sacrum).
                assert!(d < 3.0, "{name} {}: moved {d:.1} mm", m.label);
            }
        }
    }
}
