//! A BVH skeleton's reference pose, axes and units.
//!
//! The reference pose is the one whose bone directions the retargeting aligns the body model's rest
//! pose to: the file's rest pose (all channels zero, the OFFSETs) when it is an upright body, else
//! the first upright frame (some exporters, e.g. iClone's, write offsets whose zero pose is folded).
//! Up is the direction from the ankles to the head in that pose and left the direction from the
//! right hip to the left one; each is snapped to the nearest file axis when within 20° (up) or 14°
//! (left).
//! Units follow from the standing height along up: metres, centimetres, millimetres, inches or CMU
//! units (0.056 444 m), unless given.

use std::path::Path;

use crate::body::model::NUM_JOINTS;
use crate::error::BvhError;
use crate::io::bvh::Bvh;
use crate::math::{Mat3, Vec3};
use crate::motion::bvh_map::JointMap;

/// One unit of the CMU BVH releases, in metres.
pub const CMU_UNIT_M: f32 = 0.056_444;

/// Source units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum BvhUnits {
    /// Decide from the skeleton height.
    #[default]
    Auto,
    /// Metres per file unit.
    Scale(f32),
}

/// The reference pose of a skeleton.
#[derive(Debug, Clone)]
pub struct Reference {
    /// The frame used, `None` for the file's rest pose.
    pub frame: Option<usize>,
    /// Global rotations of the file's joints in that pose.
    pub rotations: Vec<Mat3>,
    /// Body-model joint positions in that pose (file units and axes).
    pub joints: [Vec3; NUM_JOINTS],
    /// File axes to the body model's (`p_body = C p_file`; Z up, facing −Y, left +X).
    pub axes: Mat3,
    /// Up, as a file axis name (`+Y`, `+Z`, …) or `tilted`.
    pub up: String,
    /// Height of the skeleton along up, End Sites included (file units).
    pub height: f32,
}

/// Up and left of a pose when it is an upright body.
fn upright(p: &[Vec3; NUM_JOINTS]) -> Option<(Vec3, Vec3)> {
    let feet = (p[7] + p[8]) * 0.5;
    let up = p[15] - feet;
    let h = up.norm();
    if h.is_nan() || h <= 1e-6 {
        return None;
    }
    let u = up / h;
    let along = |a: Vec3, b: Vec3| (a - b).dot(&u);
    let legs_hang = [(1, 4, 7), (2, 5, 8)].iter().all(|&(hip, knee, ankle)| {
        along(p[hip], p[knee]) > 0.1 * h && along(p[knee], p[ankle]) > 0.1 * h
    });
    let left = p[1] - p[2];
    let left = left - u * left.dot(&u);
    (along(p[0], feet) > 0.3 * h
        && along(p[15], p[0]) > 0.2 * h
        && legs_hang
        && left.norm() > 0.03 * h)
        .then(|| (u, left.normalize()))
}

/// The file axis nearest a direction when within `cos`, else the direction.
fn snap(v: Vec3, cos: f32, perpendicular_to: Option<Vec3>) -> Vec3 {
    let axes = [
        Vec3::x(),
        Vec3::y(),
        Vec3::z(),
        -Vec3::x(),
        -Vec3::y(),
        -Vec3::z(),
    ];
    axes.iter()
        .filter(|a| perpendicular_to.is_none_or(|p| a.dot(&p).abs() < 1e-6))
        .map(|a| (a.dot(&v), *a))
        .filter(|(c, _)| *c > cos)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(v, |(_, a)| a)
}

fn axis_name(v: Vec3) -> String {
    let names = [
        (Vec3::x(), "+X"),
        (Vec3::y(), "+Y"),
        (Vec3::z(), "+Z"),
        (-Vec3::x(), "-X"),
        (-Vec3::y(), "-Y"),
        (-Vec3::z(), "-Z"),
    ];
    names
        .iter()
        .find(|(a, _)| *a == v)
        .map_or_else(|| "tilted".to_string(), |(_, n)| (*n).to_string())
}

/// Finds the reference pose: the rest pose if upright, else the first upright frame.
///
/// # Errors
/// Neither the rest pose nor any frame is an upright body.
pub fn reference(bvh: &Bvh, map: &JointMap, path: &Path) -> Result<Reference, BvhError> {
    let n = bvh.joints.len();
    let (rest, _) = bvh.rest_positions();
    let ident = vec![Mat3::identity(); n];
    let mut chosen = None;
    let rest_joints = map.positions(bvh, &ident, &rest);
    if let Some(ul) = upright(&rest_joints) {
        chosen = Some((None, ident, rest, rest_joints, ul));
    } else {
        for f in 0..bvh.num_frames() {
            let (rot, pos) = bvh.global(f);
            let joints = map.positions(bvh, &rot, &pos);
            if let Some(ul) = upright(&joints) {
                chosen = Some((Some(f), rot, pos, joints, ul));
                break;
            }
        }
    }
    let Some((frame, rotations, pos, joints, (u, l))) = chosen else {
        return Err(BvhError::format(
            path,
            "HIERARCHY",
            "neither the rest pose (the OFFSETs) nor any frame is an upright body (head above the pelvis above the feet, knees between hips and ankles)",
        ));
    };
    let up = snap(u, 0.94, None);
    let left = {
        let l = l - up * l.dot(&up);
        let l = l.normalize();
        snap(l, 0.97, (axis_name(up) != "tilted").then_some(up))
    };
    let forward = left.cross(&up);
    let axes = Mat3::from_rows(&[left.transpose(), -forward.transpose(), up.transpose()]);
    let ends = (0..n).filter_map(|i| bvh.joints[i].end_site.map(|e| pos[i] + rotations[i] * e));
    let heights: Vec<f32> = pos
        .iter()
        .copied()
        .chain(ends)
        .map(|p| p.dot(&up))
        .collect();
    let height = heights.iter().fold(f32::MIN, |a, b| a.max(*b))
        - heights.iter().fold(f32::MAX, |a, b| a.min(*b));
    Ok(Reference {
        frame,
        rotations,
        joints,
        axes,
        up: axis_name(up),
        height,
    })
}

/// Metres per file unit from the height, or as given.
///
/// # Errors
/// A height that fits no unit.
pub fn unit_of(height: f32, units: BvhUnits, path: &Path) -> Result<f32, BvhError> {
    match units {
        BvhUnits::Scale(s) => Ok(s),
        BvhUnits::Auto => {
            let ranges = [
                (1.0, 2.6, 1.0),
                (100.0, 260.0, 0.01),
                (1000.0, 2600.0, 0.001),
                (18.0, 46.0, CMU_UNIT_M),
                (46.0, 100.0, 0.0254),
            ];
            ranges
                .iter()
                .find(|(lo, hi, _)| (*lo..*hi).contains(&height))
                .map(|r| r.2)
                .ok_or_else(|| {
                    BvhError::format(
                        path,
                        "HIERARCHY",
                        format!(
                            "skeleton is {height:.2} units tall: cannot tell metres, centimetres, millimetres, inches or CMU units; give --bvh-units (metres per file unit)"
                        ),
                    )
                })
        }
    }
}
