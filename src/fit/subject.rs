//! A subject's calibrated markers: each marker of a fit moved by its estimated placement
//! displacement and put back on the surface of the fitted shape's rest mesh (the nearest point of
//! the surface the marker's body part skins, and the distance along its normal). The result is a
//! marker set in the shipped format, reused by later fits of the same subject (`--marker-set`).

use crate::body::markers::{Marker, MarkerSet};
use crate::body::model::{BodyModel, NUM_JOINTS};
use crate::body::surface::closest_point;
use crate::fit::SegmentFit;
use crate::math::Vec3;

/// The fit's markers at their calibrated places (`None` without markers). Offsets are kept inside
/// the marker-set bounds (−5 to 300 mm).
pub fn calibrated_set(fit: &SegmentFit, model: &BodyModel, name: &str) -> Option<MarkerSet> {
    let set = fit.marker_set.as_ref()?;
    let (rest, _) = model.rest(&fit.beta);
    let placed = set.rest_positions(&rest);
    let skin = set
        .skin_weights(&model.weights, rest.len())
        .to_dense(set.markers.len());
    let dense = model.weights.to_dense(rest.len());
    let markers = set
        .markers
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let d = fit.marker_offsets.get(i).copied().unwrap_or([0.0; 3]);
            let r = Vec3::from(placed[i]) + Vec3::from(d);
            let w = &skin[i * NUM_JOINTS..(i + 1) * NUM_JOINTS];
            let joint = (0..NUM_JOINTS)
                .max_by(|a, b| w[*a].total_cmp(&w[*b]))
                .unwrap_or(0);
            let skinned = |f: usize| {
                model.faces[f]
                    .iter()
                    .map(|v| dense[*v as usize * NUM_JOINTS + joint])
                    .sum::<f32>()
                    >= 1.5
            };
            let Some(s) = closest_point(&rest, &model.faces, &r, skinned)
                .or_else(|| closest_point(&rest, &model.faces, &r, |_| true))
            else {
                return m.clone();
            };
            Marker {
                label: m.label.clone(),
                landmark: m.landmark.clone(),
                vertices: s.vertices,
                weights: s.weights,
                offset_m: (r - s.point).dot(&s.normal).clamp(-0.05, 0.3),
            }
        })
        .collect();
    Some(MarkerSet {
        name: name.to_string(),
        description: format!(
            "{} markers calibrated on segment {} ({:.2}-{:.2} s)",
            set.markers.len(),
            fit.segment.name,
            fit.segment.start_s,
            fit.segment.end_s
        ),
        markers,
    })
}
