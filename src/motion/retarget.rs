//! BVH → body-model motion.
//!
//! 0. Joints: matched by name with aliases for the common conventions, trunk from the hierarchy,
//!    missing spine, collar and toe joints made up (`crate::motion::bvh_map`).
//! 1. Reference pose, axes, units (`crate::motion::bvh_frame`): the rest pose, or the first upright
//!    frame when the rest pose is not an upright body; up and left from that pose (BVH is usually
//!    Y up with the character facing +Z and its left at +X; the body model is Z up, facing −Y,
//!    left at +X: then `p_body = C p_bvh` with `C = [[1,0,0],[0,0,−1],[0,1,0]]`); units from the
//!    height (m, cm, mm, inches, CMU units of 0.05644 m), or given.
//! 2. Shape: β is fitted so that the model's bone lengths match the source skeleton's (least
//!    squares, Gauss–Newton on the 8 coefficients with a small prior).
//! 3. Rest-pose alignment: each joint gets an offset rotation `Q_j` taking the model's rest bone
//!    direction (A-pose) to the source's bone direction in the reference pose (T-pose, A-pose or
//!    a frame); the pelvis and spine use two directions (the bone and the hip-to-hip axis) so their
//!    twist is defined too. The model's world rotation is `G_j(t) = C B_b(t) B_b(r)ᵀ Cᵀ Q_j`, with
//!    `B_b` the source joint's global rotation and `r` the reference pose.
//! 4. Root: the source hip position scaled by the ratio of leg lengths, then shifted so that the
//!    feet's lowest sole points rest on the floor z = 0 in stance (10th percentile per clip).

use std::path::Path;

use crate::body::model::{BodyModel, NUM_BETAS, NUM_JOINTS, PARENTS};
use crate::body::rotation::rotation_between;
use crate::error::BvhError;
use crate::io::bvh::Bvh;
use crate::math::{Mat3, Vec3, na};
use crate::motion::bvh_check::doubts;
pub use crate::motion::bvh_frame::{BvhUnits, CMU_UNIT_M};
use crate::motion::bvh_frame::{reference, unit_of};
use crate::motion::bvh_map::{JointMap, JointOverrides, map_joints};
use crate::motion::clip::{Motion, SolePoints, leg_length};

/// The MotionBuilder names of our joints (the names BVH output uses).
pub const MOTIONBUILDER_NAMES: [&str; NUM_JOINTS] = [
    "Hips",
    "LeftUpLeg",
    "RightUpLeg",
    "LowerBack",
    "LeftLeg",
    "RightLeg",
    "Spine",
    "LeftFoot",
    "RightFoot",
    "Spine1",
    "LeftToeBase",
    "RightToeBase",
    "Neck",
    "LeftShoulder",
    "RightShoulder",
    "Head",
    "LeftArm",
    "RightArm",
    "LeftForeArm",
    "RightForeArm",
    "LeftHand",
    "RightHand",
];

/// The child joint whose direction defines each joint's bone (None: use the parent's offset).
const BONE_CHILD: [Option<usize>; NUM_JOINTS] = [
    Some(3),
    Some(4),
    Some(5),
    Some(6),
    Some(7),
    Some(8),
    Some(9),
    Some(10),
    Some(11),
    Some(12),
    None,
    None,
    Some(15),
    Some(16),
    Some(17),
    None,
    Some(18),
    Some(19),
    Some(20),
    Some(21),
    None,
    None,
];

/// How to read a BVH file's skeleton and clock.
#[derive(Debug, Clone, Default)]
pub struct BvhImport {
    /// Units (default: from the height).
    pub units: BvhUnits,
    /// Frame rate overriding the file's Frame Time (Hz).
    pub rate_hz: Option<f64>,
    /// Joint-map overrides (body-model joint → file joint).
    pub joints: JointOverrides,
}

/// A retargeted clip.
#[derive(Debug, Clone)]
pub struct Retargeted {
    /// The motion, at the source rate, floor at z = 0.
    pub motion: Motion,
    /// The naming convention recognised (a label).
    pub family: String,
    /// Which file joint drives each body-model joint.
    pub map: JointMap,
    /// The frame whose pose is the reference (`None`: the rest pose of the OFFSETs).
    pub reference_frame: Option<usize>,
    /// The file's up axis (`+Y`, `+Z`, …).
    pub up: String,
    /// The rate declared by the Frame Time (Hz).
    pub declared_rate_hz: f64,
    /// File axes to the body model's (`p_body = C p_file`).
    pub axes: Mat3,
    /// What the import doubts (a Frame Time that contradicts the motion).
    pub warnings: Vec<String>,
    /// The file's first frame in the motion (1 when a leading T-pose frame was left out).
    pub first_frame: usize,
    /// What the import did that a user should know (a frame left out).
    pub notes: Vec<String>,
    /// Metres per file unit used.
    pub unit_m: f32,
    /// Source skeleton height (m).
    pub source_height_m: f32,
    /// Leg-length ratio applied to the root translation (model / source).
    pub leg_ratio: f32,
}

/// BVH axes (Y up, facing +Z) to the body model's (Z up, facing −Y): `p_body = C p_bvh`.
pub(crate) fn axis_change() -> Mat3 {
    Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)
}

/// Rotation taking the frame (a1, a2) to (b1, b2): a1 exactly onto b1, a2 as close as possible to b2.
fn align2(a1: Vec3, a2: Vec3, b1: Vec3, b2: Vec3) -> Mat3 {
    let frame = |x: Vec3, y: Vec3| {
        let x = x.normalize();
        let z = x.cross(&y).normalize();
        let y = z.cross(&x);
        Mat3::from_columns(&[x, y, z])
    };
    frame(b1, b2) * frame(a1, a2).transpose()
}

/// Fits β so that the model's bone lengths match the source's (m).
fn fit_beta(model: &BodyModel, target: &[(usize, usize, f32)]) -> [f32; NUM_BETAS] {
    let lengths = |b: &[f32; NUM_BETAS]| -> Vec<f32> {
        let (_, j) = model.rest(b);
        target
            .iter()
            .map(|&(a, c, _)| (Vec3::from(j[a]) - Vec3::from(j[c])).norm())
            .collect()
    };
    let mut beta = [0.0f32; NUM_BETAS];
    let lambda = 1e-4f32;
    for _ in 0..15 {
        let l0 = lengths(&beta);
        let r: Vec<f32> = l0.iter().zip(target).map(|(l, t)| l - t.2).collect();
        let mut jac = vec![[0.0f32; NUM_BETAS]; target.len()];
        for k in 0..NUM_BETAS {
            let mut b = beta;
            b[k] += 1e-2;
            let l1 = lengths(&b);
            for (i, row) in jac.iter_mut().enumerate() {
                row[k] = (l1[i] - l0[i]) / 1e-2;
            }
        }
        // (JᵀJ + λI) Δ = −(Jᵀ r + λ β)
        let mut a = na::SMatrix::<f32, NUM_BETAS, NUM_BETAS>::identity() * lambda;
        let mut g = na::SVector::<f32, NUM_BETAS>::from_fn(|k, _| lambda * beta[k]);
        for (row, ri) in jac.iter().zip(&r) {
            let jr = na::SVector::<f32, NUM_BETAS>::from_row_slice(row);
            a += jr * jr.transpose();
            g += jr * *ri;
        }
        let Some(delta) = a.lu().solve(&(-g)) else {
            break;
        };
        for k in 0..NUM_BETAS {
            beta[k] = (beta[k] + delta[k]).clamp(-4.0, 4.0);
        }
        if delta.norm() < 1e-5 {
            break;
        }
    }
    beta
}

/// Retargets a BVH clip onto the body model.
///
/// # Errors
/// [`BvhError`] when the joints cannot be mapped, no pose is upright or the units cannot be told.
pub fn retarget(
    bvh: &Bvh,
    path: &Path,
    model: &BodyModel,
    opts: &BvhImport,
) -> Result<Retargeted, BvhError> {
    if bvh.num_frames() == 0 {
        return Err(BvhError::format(path, "MOTION", "no frames"));
    }
    let map = map_joints(bvh, path, &opts.joints)?;
    let reference = reference(bvh, &map, path)?;
    let c = reference.axes;
    let height = reference.height;
    let unit_m = unit_of(height, opts.units, path)?;
    let rest_src: Vec<Vec3> = reference.joints.iter().map(|p| c * p * unit_m).collect();
    let made_up = |j: usize| map.is_made_up(j);
    // Shape from bone lengths.
    let bones: Vec<(usize, usize, f32)> = (0..NUM_JOINTS)
        .filter_map(|j| {
            BONE_CHILD[j]
                .filter(|_| ![0, 3, 6, 9, 12].contains(&j))
                .map(|ch| (j, ch, (rest_src[ch] - rest_src[j]).norm()))
        })
        .chain(std::iter::once((1, 2, (rest_src[1] - rest_src[2]).norm())))
        .chain(std::iter::once((
            0,
            15,
            (rest_src[15] - rest_src[0]).norm(),
        )))
        .filter(|b| b.2 > 0.02 && !made_up(b.0) && !made_up(b.1))
        .collect();
    let beta = fit_beta(model, &bones);
    let (_, rest_j) = model.rest(&beta);
    let rj = |j: usize| Vec3::from(rest_j[j]);
    let rs = |j: usize| rest_src[j];
    // Offset rotations.
    // The bone of a joint ends at the first joint down its chain that is at least 1 cm away in the
    // source (CMU files stack several joints at one place).
    let far_child = |j: usize| {
        let mut ch = BONE_CHILD[j];
        while let Some(c) = ch {
            if (rs(c) - rs(j)).norm() > 0.01 {
                break;
            }
            ch = BONE_CHILD[c];
        }
        ch
    };
    let mut q = [Mat3::identity(); NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        q[j] = match (j, far_child(j)) {
            (0 | 3 | 6 | 9, Some(ch)) => {
                align2(rj(ch) - rj(j), rj(1) - rj(2), rs(ch) - rs(j), rs(1) - rs(2))
            }
            (_, Some(ch)) if (rs(ch) - rs(j)).norm() > 1e-4 => {
                rotation_between((rj(ch) - rj(j)).normalize(), (rs(ch) - rs(j)).normalize())
            }
            _ => PARENTS[j].map_or(Mat3::identity(), |p| q[p]),
        };
    }
    // A reference frame's own rotations are undone: `Q_j ← C B_j(r)ᵀ Cᵀ Q_j`.
    if reference.frame.is_some() {
        let b0 = map.rotations(&reference.rotations);
        for j in 0..NUM_JOINTS {
            q[j] = c * b0[j].transpose() * c.transpose() * q[j];
        }
    }
    // Leg ratio: hip to ankle, model / source.
    let model_rest: Vec<Vec3> = (0..NUM_JOINTS).map(rj).collect();
    let leg_ratio = leg_length(&model_rest) / leg_length(&rest_src).max(1e-6);
    let j0 = rj(0);
    let first_frame = usize::from(leading_rest_frame(bvh));
    let mut notes = Vec::new();
    if first_frame == 1 {
        notes.push(
            "frame 1 is a pose put before the motion (a joint turns by over 20° into frame 2, ten times the usual frame-to-frame turn) and was left out"
                .to_string(),
        );
    }
    let mut rotations = Vec::with_capacity(bvh.num_frames());
    let mut translation = Vec::with_capacity(bvh.num_frames());
    for f in first_frame..bvh.num_frames() {
        let (grot, gpos) = bvh.global(f);
        let b = map.rotations(&grot);
        let world: [Mat3; NUM_JOINTS] = std::array::from_fn(|j| c * b[j] * c.transpose() * q[j]);
        let local: [Mat3; NUM_JOINTS] = std::array::from_fn(|j| match PARENTS[j] {
            None => world[j],
            Some(p) => world[p].transpose() * world[j],
        });
        // Orthonormalise (float drift).
        let local = local.map(|r| na::Rotation3::from_matrix(&r).into_inner());
        rotations.push(local);
        let hips = c * map.positions(bvh, &grot, &gpos)[0] * unit_m;
        translation.push(hips * leg_ratio - j0);
    }
    let mut motion = Motion {
        rate_hz: opts.rate_hz.unwrap_or(bvh.rate_hz()),
        beta,
        rotations,
        translation,
    };
    level_feet(model, &mut motion);
    motion.put_soles_on_floor(model);
    let warnings = doubts(&motion, model, bvh.frame_time_s, opts.rate_hz.is_some());
    Ok(Retargeted {
        motion,
        axes: c,
        warnings,
        first_frame,
        notes,
        family: map.convention.clone(),
        reference_frame: reference.frame,
        up: reference.up.clone(),
        declared_rate_hz: bvh.rate_hz(),
        map,
        unit_m,
        source_height_m: height * unit_m,
        leg_ratio,
    })
}

/// Whether the first frame is a pose put before the motion (the cgspeed CMU releases start with a
/// T-pose): some joint turns by more than 20° from frame 0 to frame 1, ten times the median of the
/// largest turn between the next 20 pairs of frames.
fn leading_rest_frame(bvh: &Bvh) -> bool {
    let n = bvh.num_frames();
    if n < 4 {
        return false;
    }
    let rots: Vec<Vec<Mat3>> = (0..n.min(22)).map(|f| bvh.global(f).0).collect();
    let turn = |f: usize| {
        rots[f]
            .iter()
            .zip(&rots[f + 1])
            .map(|(a, b)| {
                let c = ((a.transpose() * b).trace() - 1.0) / 2.0;
                c.clamp(-1.0, 1.0).acos().to_degrees()
            })
            .fold(0.0f32, f32::max)
    };
    let first = turn(0);
    let rest: Vec<f64> = (1..rots.len() - 1).map(|f| turn(f) as f64).collect();
    let typical = crate::math::median(&rest).unwrap_or(0.0) as f32;
    first > 20.0 && first > 10.0 * typical
}

/// Foot pitch calibration: the source skeleton's toe joint sits higher or lower on the foot than
/// the body model's, so the retargeted foot is pitched by a constant angle (on CMU 02_01 the heel
/// stayed about 30 mm above the ball through stance). For each foot this finds the frames where it
/// carries weight (its lowest sole point within 15 mm of the clip's floor) and turns the ankle
/// about its lateral axis by the constant angle that brings the median heel − ball height
/// difference over those frames to zero (a flat foot in mid-stance).
fn level_feet(model: &BodyModel, motion: &mut Motion) {
    let soles = SolePoints::of(model);
    let (rest, _) = model.rest(&motion.beta);
    for (f, ankle) in [(0usize, 7usize), (1, 8)] {
        let pitch_gap = |m: &Motion| -> Option<f32> {
            let pts = soles.track(model, m);
            let low = |p: &[Vec3; 4]| p[2 * f].z.min(p[2 * f + 1].z);
            let mut lows: Vec<f32> = pts.iter().map(low).collect();
            lows.sort_by(f32::total_cmp);
            let floor = *lows.get(lows.len() / 10)?;
            let gaps: Vec<f64> = pts
                .iter()
                .filter(|p| low(p) < floor + 0.015)
                .map(|p| (p[2 * f].z - p[2 * f + 1].z) as f64)
                .collect();
            crate::math::median(&gaps).map(|g| g as f32)
        };
        let Some(gap) = pitch_gap(motion) else {
            continue;
        };
        let (heel, ball) = (
            Vec3::from(rest[soles.vertices[2 * f]]),
            Vec3::from(rest[soles.vertices[2 * f + 1]]),
        );
        let length = (ball - heel).norm().max(0.05);
        let angle = (gap / length).clamp(-0.5, 0.5).asin();
        let turned = |m: &Motion, a: f32| {
            let mut m = m.clone();
            let r = *na::Rotation3::from_axis_angle(&Vec3::x_axis(), a).matrix();
            for rot in &mut m.rotations {
                rot[ankle] *= r;
            }
            m
        };
        // The sign that levels the foot (the lateral axis points the same way on both sides).
        let plus = turned(motion, angle);
        let minus = turned(motion, -angle);
        let g_plus = pitch_gap(&plus).map_or(f32::MAX, f32::abs);
        let g_minus = pitch_gap(&minus).map_or(f32::MAX, f32::abs);
        if g_plus.min(g_minus) < gap.abs() {
            *motion = if g_plus <= g_minus { plus } else { minus };
        }
    }
}
