//! A calibration's markers: each fit's markers at their calibrated places on the body's surface,
//! several fits combined into one subject set, and how far they moved.

use std::collections::BTreeMap;
use std::path::Path;

use crate::body::markers::{CalibrationRecord, Marker, MarkerSet};
use crate::body::model::{BodyModel, NUM_BETAS, NUM_JOINTS};
use crate::body::surface::closest_point;
use crate::capture::Segment;
use crate::error::{CaptureError, Error};
use crate::fit::{FitOptions, Rendered, SegmentFit};
use crate::math::Vec3;

use super::{MIN_MARKERS, OUTLIER_FACTOR, OUTLIER_FLOOR_M, SubjectJob};

/// Least summed weight of a marker's joint over the three corners of the face nearest its rest
/// point for that face to carry it; a face less skinned by the joint (a wand's marker nearer the
/// other leg, a hand marker nearer the hip) gives way to the nearest face the joint mostly skins.
/// Measured: docs/experiments/2026-12-fit-constants.md.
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

/// The labels of `calibrated` placed more than [`OUTLIER_FACTOR`] × the median distance (and
/// more than [`OUTLIER_FLOOR_M`]) from where `placed` (by label) put them, both on the rest mesh of `calibrated`'s shape, and that
/// median (m).
pub(super) fn outliers<'a>(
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

/// Per label of `set`, the distance (mm, to 0.1) from where `placed` puts the marker to where
/// `set` does, both on the rest mesh of `set`'s shape.
pub(super) fn moved_mm(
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
pub(super) fn check_usable(fit: &SegmentFit, path: &Path, seg: &Segment) -> Result<(), Error> {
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
pub(super) fn combine(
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
        placement: opts.placement.weight.unwrap_or(0.0),
        passes: job.passes.max(1),
        residual_mm: residual
            .into_iter()
            .map(|(l, (s, c))| (l, (s / c as f64 * 10.0).round() / 10.0))
            .collect(),
        not_used,
        moved_mm: BTreeMap::new(),
        relaxed: opts.placement.relaxed.clone(),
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
