//! What the limb search scores: the body's vertices split into limbs and the rest, and the
//! truncated Chamfer cost of one limb's pose against a slot's scan.

use crate::body::model::{BodyModel, NUM_JOINTS, Pose, SkinWeights, forward_kinematics, skin};
use crate::fit::chamfer::ScanSlot;
use crate::math::Vec3;

/// The limbs searched (upper, lower, end joint; then the joints whose vertices move with them)
/// and how far from the upper joint their points can be (m).
pub(super) const LIMBS: [([usize; 3], &[usize], f32); 4] = [
    ([16, 18, 20], &[16, 18, 20], 0.8),
    ([17, 19, 21], &[17, 19, 21], 0.8),
    ([1, 4, 7], &[1, 4, 7, 10], 1.0),
    ([2, 5, 8], &[2, 5, 8, 11], 1.0),
];
/// Distances are truncated here (m): a point farther from the body counts as unexplained.
pub(super) const TRUNCATE_M: f32 = 0.15;
/// Every this-many vertex is scored.
pub(super) const VERTEX_STEP: usize = 4;

/// Some scored vertices: rest positions and skin weights.
pub(super) struct Vertices {
    pub(super) rest: Vec<[f32; 3]>,
    pub(super) weights: SkinWeights,
}

impl Vertices {
    fn of(ids: &[usize], rest: &[[f32; 3]], dense: &[f32]) -> Self {
        let w: Vec<f32> = ids
            .iter()
            .flat_map(|&i| dense[i * NUM_JOINTS..(i + 1) * NUM_JOINTS].to_vec())
            .collect();
        Self {
            rest: ids.iter().map(|&i| rest[i]).collect(),
            weights: SkinWeights::Dense(w),
        }
    }
}

/// One limb: its joints, reach, vertices, and the vertices of its upper segment alone (scored
/// while the upper segment is searched, so that a lower segment still wrong does not hide it).
pub(super) struct Limb {
    pub(super) joints: [usize; 3],
    pub(super) reach_m: f32,
    pub(super) all: Vertices,
    pub(super) upper: Vertices,
}

/// The vertices scored: each limb's, the rest of the body's, and all of them.
pub(super) struct Parts {
    pub(super) limbs: Vec<Limb>,
    pub(super) others: Vertices,
    pub(super) body: Vertices,
    /// Vertices scored in all (the body → scan side's denominator).
    pub(super) scored: usize,
}

pub(super) fn parts(model: &BodyModel, rest: &[[f32; 3]]) -> Parts {
    let n = model.num_vertices();
    let dense = model.weights.to_dense(n);
    let share = |i: usize, joints: &[usize]| -> f32 {
        joints.iter().map(|&j| dense[i * NUM_JOINTS + j]).sum()
    };
    let scored: Vec<usize> = (0..n).step_by(VERTEX_STEP).collect();
    let limbs = LIMBS
        .iter()
        .map(|&(joints, moved, reach_m)| {
            let ids: Vec<usize> = scored
                .iter()
                .copied()
                .filter(|&i| share(i, moved) > 0.5)
                .collect();
            let upper: Vec<usize> = ids
                .iter()
                .copied()
                .filter(|&i| share(i, &joints[..1]) > 0.5)
                .collect();
            Limb {
                joints,
                reach_m,
                all: Vertices::of(&ids, rest, &dense),
                upper: Vertices::of(&upper, rest, &dense),
            }
        })
        .collect();
    let others: Vec<usize> = scored
        .iter()
        .copied()
        .filter(|&i| LIMBS.iter().all(|l| share(i, l.1) <= 0.5))
        .collect();
    Parts {
        limbs,
        others: Vertices::of(&others, rest, &dense),
        body: Vertices::of(&scored, rest, &dense),
        scored: scored.len(),
    }
}

/// How a candidate limb scores: the slot's cost with it (the mean truncated distance of the
/// scan's points to the body plus the limb's share of the body's mean truncated distance to the
/// scan: both halves of a Chamfer distance) and its distances to the points.
pub(super) fn limb_cost(
    scan: &ScanSlot,
    limb: &Limb,
    part: &Vertices,
    rest_j: &[[f32; 3]],
    pose: &Pose,
    rest_of_body: &[f32],
    scored: usize,
) -> (f64, Vec<f32>) {
    let skel = forward_kinematics(rest_j, pose);
    let verts = skin(&part.rest, &part.weights, &skel);
    let tree = ScanSlot::new(verts);
    let root = skel.joints[limb.joints[0]];
    let reach = limb.reach_m + TRUNCATE_M;
    let mut to_limb = vec![f32::INFINITY; scan.points.len()];
    let mut sum = 0.0f64;
    for (i, p) in scan.points.iter().enumerate() {
        let base = rest_of_body[i];
        let d = if (Vec3::from(*p) - root).norm() < reach {
            to_limb[i] = tree.distance(p);
            base.min(to_limb[i])
        } else {
            base
        };
        sum += f64::from(d.min(TRUNCATE_M));
    }
    let back: f64 = tree
        .points
        .iter()
        .map(|v| f64::from(scan.distance(v).min(TRUNCATE_M)))
        .sum();
    let n = scan.points.len().max(1) as f64;
    (sum / n + back / scored.max(1) as f64, to_limb)
}
