//! Automatic attachment of labels that no set or dictionary knows (wands, cluster plates, custom
//! names): after a first fit on the known labels, each unknown marker's observations are taken
//! into the frame of every body joint; the joint in whose frame it moves least is the body part
//! that carries it, its mean position there is its rest position, and the nearest point of the
//! surface that joint skins (triangle, barycentric weights, distance along the normal) is its
//! marker. Markers that move with no body part, lie inside the body (computed joint centres) or
//! far off it are not attached, with the reason.

use crate::body::labels::Source;
use crate::body::markers::Marker;
use crate::body::model::{BodyModel, JOINT_NAMES, NUM_JOINTS, forward_kinematics};
use crate::body::surface::closest_point;
use crate::capture::resample::SlotData;
use crate::fit::SegmentFit;
use crate::math::Vec3;
use crate::motion::chi::{NUM_SLOTS, decode};

/// Most a marker may move in its body part's frame, RMS (m).
pub const MAX_SPREAD_M: f32 = 0.03;
/// Fewest observed slots to attach a marker.
pub const MIN_SLOTS: usize = 3;
/// Deepest under the surface a marker may lie (m); deeper points are computed, not markers.
pub const MAX_DEPTH_M: f32 = 0.02;
/// Farthest off the surface (m): the marker-set limit.
pub const MAX_HEIGHT_M: f32 = 0.3;

/// The result of attaching.
#[derive(Debug, Clone, Default)]
pub struct Attached {
    /// Markers attached, with the column of their label in the slot data and their source.
    pub markers: Vec<(usize, Marker, Source)>,
    /// Labels not attached and why.
    pub rejected: Vec<(String, String)>,
}

/// Attaches the labels of `columns` (columns of `data`'s markers) to the body of `fit`.
pub fn attach(fit: &SegmentFit, data: &SlotData, columns: &[usize], model: &BodyModel) -> Attached {
    let motion = decode(&fit.chi).to_motion(fit.beta);
    let (rest, joints) = model.rest(&fit.beta);
    let skels: Vec<_> = (0..NUM_SLOTS)
        .map(|k| forward_kinematics(&joints, &motion.pose(k)))
        .collect();
    let (r, t) = fit.rigid();
    let dense = model.weights.to_dense(rest.len());
    let mut out = Attached::default();
    for &c in columns {
        let label = data.marker_labels[c].clone();
        let obs: Vec<(usize, Vec3)> = (0..NUM_SLOTS)
            .filter_map(|k| {
                let x = data.markers[k].as_ref()?.get(c).copied().flatten()?;
                Some((k, r.transpose() * (Vec3::from(x) - t)))
            })
            .collect();
        if obs.len() < MIN_SLOTS {
            out.rejected.push((
                label,
                format!(
                    "observed at {} slots (at least {MIN_SLOTS} needed)",
                    obs.len()
                ),
            ));
            continue;
        }
        // The joint in whose frame the marker moves least.
        let (best, spread, at_rest) = (0..NUM_JOINTS)
            .map(|j| {
                let local: Vec<Vec3> = obs
                    .iter()
                    .map(|(k, y)| skels[*k].world[j].transpose() * (y - skels[*k].offsets[j]))
                    .collect();
                let mean = local.iter().sum::<Vec3>() / local.len() as f32;
                let var = local.iter().map(|q| (q - mean).norm_squared()).sum::<f32>()
                    / local.len() as f32;
                (j, var.sqrt(), mean)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, f32::INFINITY, Vec3::zeros()));
        let joint = JOINT_NAMES[best];
        if spread > MAX_SPREAD_M {
            out.rejected.push((
                label,
                format!(
                    "moves with no body part (least {:.0} mm RMS, with the {joint})",
                    spread * 1000.0
                ),
            ));
            continue;
        }
        // The nearest surface the joint skins (half its weight at least), else any.
        let skinned = |f: usize| {
            model.faces[f]
                .iter()
                .map(|v| dense[*v as usize * NUM_JOINTS + best])
                .sum::<f32>()
                >= 1.5
        };
        let Some(s) = closest_point(&rest, &model.faces, &at_rest, skinned)
            .or_else(|| closest_point(&rest, &model.faces, &at_rest, |_| true))
        else {
            out.rejected.push((label, "the body has no surface".into()));
            continue;
        };
        let height = (at_rest - s.point).dot(&s.normal);
        if height < -MAX_DEPTH_M {
            out.rejected.push((
                label,
                format!(
                    "lies {:.0} mm inside the body (a computed point such as a joint centre?)",
                    -height * 1000.0
                ),
            ));
            continue;
        }
        if height > MAX_HEIGHT_M {
            out.rejected
                .push((label, format!("{:.0} mm off the body", height * 1000.0)));
            continue;
        }
        let how = format!(
            "{joint}, {:.0} mm off the skin, {:.0} mm RMS motion",
            height * 1000.0,
            spread * 1000.0
        );
        out.markers.push((
            c,
            Marker {
                label: label.clone(),
                landmark: format!("attached to the {joint}"),
                vertices: s.vertices,
                weights: s.weights,
                offset_m: height.max(-0.05),
            },
            Source::Attached(how),
        ));
    }
    out
}
