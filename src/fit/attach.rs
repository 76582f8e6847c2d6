//! Automatic attachment of labels that no set or dictionary knows (wands, cluster plates, custom
//! names): after a first fit on the known labels, each unknown marker's observations are taken
//! into the frame of every body joint; for the joints in whose frames it moves least, its mean
//! position there is a rest position, and the nearest surface point (triangle, barycentric
//! weights, distance along the normal) a candidate marker; the candidate that, skinned, follows
//! the observations best is the marker. Markers that move with no body part, lie inside the body (computed joint centres) or
//! far off it are not attached, with the reason.

use crate::body::labels::Source;
use crate::body::markers::Marker;
use crate::body::model::{BodyModel, JOINT_NAMES, NUM_JOINTS, Skeleton, forward_kinematics};
use crate::body::surface::{SurfacePoint, closest_point};
use crate::fit::SegmentFit;
use crate::math::{Mat3, Vec3};
use crate::motion::chi::{NUM_SLOTS, decode};

/// Most a marker may move in its body part's frame, RMS (m).
pub const MAX_SPREAD_M: f32 = 0.03;
/// Fewest observed slots to attach a marker.
pub const MIN_SLOTS: usize = 3;
/// Joints tried per marker (those it moves least with).
const CANDIDATES: usize = 4;
/// Deepest under the surface a marker may lie (m); deeper points are computed, not markers.
pub const MAX_DEPTH_M: f32 = 0.02;
/// Farthest off the surface (m): the marker-set limit.
pub const MAX_HEIGHT_M: f32 = 0.3;

/// Surface → rest point refits per candidate.
const REFIT_STEPS: usize = 3;

/// The skin weights of a surface point (its corners' blended).
fn blend(s: &SurfacePoint, dense: &[f32]) -> [f32; NUM_JOINTS] {
    let mut w = [0.0f32; NUM_JOINTS];
    for (v, b) in s.vertices.iter().zip(s.weights) {
        for (i, wi) in w.iter_mut().enumerate() {
            *wi += b * dense[*v as usize * NUM_JOINTS + i];
        }
    }
    w
}

/// The linear map rest point → posed point of skin weights `w`: `A q + b`.
fn posed_map(sk: &Skeleton, w: &[f32; NUM_JOINTS]) -> (Mat3, Vec3) {
    let (mut a, mut b) = (Mat3::zeros(), Vec3::zeros());
    for (i, wi) in w.iter().enumerate().filter(|(_, wi)| **wi > 0.0) {
        a += sk.world[i] * *wi;
        b += sk.offsets[i] * *wi;
    }
    (a, b)
}

/// The result of attaching.
#[derive(Debug, Clone, Default)]
pub struct Attached {
    /// Markers attached, with the column of their label in the slot data and their source.
    pub markers: Vec<(usize, Marker, Source)>,
    /// Labels not attached and why.
    pub rejected: Vec<(String, String)>,
}

/// Attaches the labels of `columns` (columns of the fit's slot data) to the body of `fit`.
pub fn attach(fit: &SegmentFit, columns: &[usize], model: &BodyModel) -> Attached {
    let data = &fit.data;
    let motion = decode(&fit.chi).to_motion(fit.beta);
    let (rest, joints) = model.rest(&fit.beta);
    let skels: Vec<_> = (0..NUM_SLOTS)
        .map(|k| forward_kinematics(&joints, &motion.pose(k)))
        .collect();
    let (r, t) = fit.rigid();
    let body = Posed {
        skels: &skels,
        rest: &rest,
        faces: &model.faces,
        dense: &model.weights.to_dense(rest.len()),
    };
    let mut out = Attached::default();
    for &c in columns {
        let label = data.marker_labels[c].clone();
        let obs: Vec<(usize, Vec3)> = (0..NUM_SLOTS)
            .filter_map(|k| {
                let x = data.markers[k].as_ref()?.get(c).copied().flatten()?;
                Some((k, r.transpose() * (Vec3::from(x) - t)))
            })
            .collect();
        match attach_one(&label, &obs, &body) {
            Ok((marker, how)) => out.markers.push((c, marker, Source::Attached(how))),
            Err(why) => out.rejected.push((label, why)),
        }
    }
    out
}

/// The fitted body at every slot: its skeletons, rest mesh and dense skin weights.
struct Posed<'a> {
    skels: &'a [Skeleton],
    rest: &'a [[f32; 3]],
    faces: &'a [[u32; 3]],
    dense: &'a [f32],
}

/// Attaches one label from its observations (slot, point in the body's frame): the marker and how
/// it was attached, or why it could not be.
fn attach_one(
    label: &str,
    obs: &[(usize, Vec3)],
    body: &Posed,
) -> Result<(Marker, String), String> {
    if obs.len() < MIN_SLOTS {
        return Err(format!(
            "observed at {} slots (at least {MIN_SLOTS} needed)",
            obs.len()
        ));
    }
    let by_joint = joint_spreads(obs, body.skels);
    let (least_joint, least) = (JOINT_NAMES[by_joint[0].0], by_joint[0].1);
    if least > MAX_SPREAD_M {
        return Err(format!(
            "moves with no body part (least {:.0} mm RMS, with the {least_joint})",
            least * 1000.0
        ));
    }
    let Some((rms, best_joint, s, height)) = best_surface_point(obs, &by_joint, body) else {
        return Err("the body has no surface".into());
    };
    let joint = JOINT_NAMES[best_joint];
    if rms > MAX_SPREAD_M {
        return Err(format!(
            "follows no body point (least {:.0} mm RMS, near the {joint})",
            rms * 1000.0
        ));
    }
    if height < -MAX_DEPTH_M {
        return Err(format!(
            "lies {:.0} mm inside the body (a computed point such as a joint centre?)",
            -height * 1000.0
        ));
    }
    if height > MAX_HEIGHT_M {
        return Err(format!("{:.0} mm off the body", height * 1000.0));
    }
    let how = format!(
        "{joint}, {:.0} mm off the skin, {:.0} mm RMS residual",
        height * 1000.0,
        rms * 1000.0
    );
    let marker = Marker {
        label: label.to_string(),
        landmark: format!("attached to the {joint}"),
        vertices: s.vertices,
        weights: s.weights,
        offset_m: height.max(-0.05),
    };
    Ok((marker, how))
}

/// Per joint: how much the marker moves in its frame (RMS, m) and its mean place there, the
/// stillest first.
fn joint_spreads(obs: &[(usize, Vec3)], skels: &[Skeleton]) -> Vec<(usize, f32, Vec3)> {
    let mut by_joint: Vec<(usize, f32, Vec3)> = (0..NUM_JOINTS)
        .map(|j| {
            let local: Vec<Vec3> = obs
                .iter()
                .map(|(k, y)| skels[*k].world[j].transpose() * (y - skels[*k].offsets[j]))
                .collect();
            let mean = local.iter().sum::<Vec3>() / local.len() as f32;
            let var =
                local.iter().map(|q| (q - mean).norm_squared()).sum::<f32>() / local.len() as f32;
            (j, var.sqrt(), mean)
        })
        .collect();
    by_joint.sort_by(|a, b| a.1.total_cmp(&b.1));
    by_joint
}

/// The candidates' surface points, judged by how the marker, skinned there, follows its
/// observations (a point rigid with a joint may sit where that joint's skin is not): the best's
/// RMS residual, joint, surface point and height off the skin.
fn best_surface_point(
    obs: &[(usize, Vec3)],
    by_joint: &[(usize, f32, Vec3)],
    body: &Posed,
) -> Option<(f32, usize, SurfacePoint, f32)> {
    let Posed {
        skels,
        rest,
        faces,
        dense,
    } = *body;
    let mut best: Option<(f32, usize, SurfacePoint, f32)> = None;
    for &(j, spread, at_rest) in by_joint.iter().take(CANDIDATES) {
        if spread > MAX_SPREAD_M {
            break;
        }
        // Rest point → surface point → the rest point that, skinned with that surface
        // point's weights, fits the observations best (linear least squares), a few times.
        let mut r = at_rest;
        let mut found = None;
        for _ in 0..REFIT_STEPS {
            let Some(s) = closest_point(rest, faces, &r, |_| true) else {
                break;
            };
            let w = blend(&s, dense);
            let (mut ata, mut atb) = (Mat3::zeros(), Vec3::zeros());
            for (k, y) in obs {
                let (a, b) = posed_map(&skels[*k], &w);
                ata += a.transpose() * a;
                atb += a.transpose() * (y - b);
            }
            if let Some(q) = ata.try_inverse().map(|m| m * atb) {
                r = q;
            }
            found = Some(s);
        }
        let Some(s) = closest_point(rest, faces, &r, |_| true).or(found) else {
            continue;
        };
        let height = (r - s.point).dot(&s.normal);
        let q = s.point + s.normal * height;
        let w = blend(&s, dense);
        let sq: f32 = obs
            .iter()
            .map(|(k, y)| {
                let (a, b) = posed_map(&skels[*k], &w);
                (a * q + b - y).norm_squared()
            })
            .sum();
        let rms = (sq / obs.len() as f32).sqrt();
        if best.as_ref().is_none_or(|b| rms < b.0) {
            best = Some((rms, j, s, height));
        }
    }
    best
}
