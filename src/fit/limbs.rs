//! Limbs the prior left where the scans do not show them. The refinement follows the scans by
//! nearest points within a robust kernel of a few centimetres, so an arm spread or a knee raised
//! 20–30 cm away from where the gait prior put it is never pulled there: its points are nearer
//! the head, the shoulder or the other leg than the limb. At each slot with a scan whose points
//! within a limb's reach are far from the body, the limb is searched for instead, coarse to fine:
//! the upper segment turned towards each of a sphere of directions (the lower one kept or
//! straightened), then the lower segment turned likewise from the two best, then the best one's
//! neighbours; each scored by the truncated Chamfer distance between the slot's scan and the
//! body, both ways. The best is kept where it beats the fitted limb clearly.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::body::model::{
    BodyModel, NUM_JOINTS, PARENTS, Pose, SkinWeights, forward_kinematics, skin,
};
use crate::body::rotation::rotation_between;
use crate::math::{Mat3, Vec3};
use crate::motion::chi::{CHI_DIM, decode_slot, set_slot_rotation};

/// The limbs searched (upper, lower, end joint; then the joints whose vertices move with them)
/// and how far from the upper joint their points can be (m).
const LIMBS: [([usize; 3], &[usize], f32); 4] = [
    ([16, 18, 20], &[16, 18, 20], 0.8),
    ([17, 19, 21], &[17, 19, 21], 0.8),
    ([1, 4, 7], &[1, 4, 7, 10], 1.0),
    ([2, 5, 8], &[2, 5, 8, 11], 1.0),
];
/// Distances are truncated here (m): a point farther from the body counts as unexplained.
const TRUNCATE_M: f32 = 0.15;
/// A scan point this far from the body (m) is unexplained.
const FAR_M: f32 = 0.05;
/// A limb is searched for when this share of the slot's points is unexplained within its reach.
const TRIGGER_SHARE: f64 = 0.02;
/// Directions of a segment tried in a coarse round.
const DIRECTIONS: usize = 64;
/// Upper-segment directions the lower segment's round starts from.
const KEPT: usize = 2;
/// Fastest a limb's end may move against its upper joint between two slots (m/s): a new pose
/// farther from the previous slot's is not taken.
const MAX_SPEED_M_S: f32 = 6.0;
/// How much a limb's new pose may raise the slot's median point distance (m).
const MEDIAN_SLACK_M: f64 = 0.0005;
/// The best candidate must lower the slot's cost by this share.
const MIN_GAIN: f64 = 0.1;
/// Scan points per slot scored, evenly spread.
const SCORED_POINTS: usize = 2000;
/// Every this-many vertex is scored.
const VERTEX_STEP: usize = 4;

/// Nearest distance from `p` to the points of `tree` (m); infinite for no tree.
fn nearest(tree: &Option<ImmutableKdTree<f32, 3>>, p: &[f32; 3]) -> f32 {
    tree.as_ref().map_or(f32::INFINITY, |t| {
        t.query(p)
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute()
            .distance
            .sqrt()
    })
}

fn tree_of(points: &[[f32; 3]]) -> Option<ImmutableKdTree<f32, 3>> {
    if points.is_empty() {
        return None;
    }
    ImmutableKdTree::new_from_slice(points).ok()
}

/// Some scored vertices: rest positions and skin weights.
struct Vertices {
    rest: Vec<[f32; 3]>,
    weights: SkinWeights,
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
struct Limb {
    joints: [usize; 3],
    reach_m: f32,
    all: Vertices,
    upper: Vertices,
}

/// The vertices scored: each limb's, the rest of the body's, and all of them.
struct Parts {
    limbs: Vec<Limb>,
    others: Vertices,
    body: Vertices,
    /// Vertices scored in all (the body → scan side's denominator).
    scored: usize,
}

fn parts(model: &BodyModel, rest: &[[f32; 3]]) -> Parts {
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

/// Unit directions spread over the sphere (a Fibonacci lattice).
fn sphere(n: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f32;
            Vec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// Four directions around `d` at `step` (rad, small).
fn around(d: Vec3, step: f32) -> [Vec3; 4] {
    let a = if d.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let u = d.cross(&a).normalize();
    let v = d.cross(&u);
    [u, -u, v, -v].map(|o| (d + o * step).normalize())
}

/// One slot's scan (canonical frame) and what the body explains of it.
struct SlotScan {
    points: Vec<[f32; 3]>,
    tree: Option<ImmutableKdTree<f32, 3>>,
}

/// How a candidate limb scores: the slot's cost with it (the mean truncated distance of the
/// scan's points to the body plus the limb's share of the body's mean truncated distance to the
/// scan: both halves of a Chamfer distance) and its distances to the points.
fn limb_cost(
    scan: &SlotScan,
    limb: &Limb,
    part: &Vertices,
    rest_j: &[[f32; 3]],
    pose: &Pose,
    rest_of_body: &[f32],
    scored: usize,
) -> (f64, Vec<f32>) {
    let skel = forward_kinematics(rest_j, pose);
    let verts = skin(&part.rest, &part.weights, &skel);
    let tree = tree_of(&verts);
    let root = skel.joints[limb.joints[0]];
    let reach = limb.reach_m + TRUNCATE_M;
    let mut to_limb = vec![f32::INFINITY; scan.points.len()];
    let mut sum = 0.0f64;
    for (i, p) in scan.points.iter().enumerate() {
        let base = rest_of_body[i];
        let d = if (Vec3::from(*p) - root).norm() < reach {
            to_limb[i] = nearest(&tree, p);
            base.min(to_limb[i])
        } else {
            base
        };
        sum += f64::from(d.min(TRUNCATE_M));
    }
    let back: f64 = verts
        .iter()
        .map(|v| f64::from(nearest(&scan.tree, v).min(TRUNCATE_M)))
        .sum();
    let n = scan.points.len().max(1) as f64;
    (sum / n + back / scored.max(1) as f64, to_limb)
}

/// The pose with joint `j`'s segment (towards `child`) turned to `dir` (canonical frame).
fn turned(pose: &Pose, rest_j: &[[f32; 3]], j: usize, child: usize, dir: Vec3) -> Pose {
    let skel = forward_kinematics(rest_j, pose);
    let current = skel.joints[child] - skel.joints[j];
    if current.norm() < 1e-6 {
        return pose.clone();
    }
    let delta = rotation_between(current.normalize(), dir);
    let parent = PARENTS[j].map_or(Mat3::identity(), |p| skel.world[p]);
    let mut out = pose.clone();
    out.rotations[j] = parent.transpose() * delta * skel.world[j];
    out
}

/// The best pose of one limb at one slot, coarse to fine, with its cost; `None` where no
/// candidate beats the current pose.
#[allow(clippy::too_many_arguments)]
fn search_limb(
    scan: &SlotScan,
    limb: &Limb,
    rest_j: &[[f32; 3]],
    pose: &Pose,
    previous: Option<(&Pose, f32)>,
    rest_of_body: &[f32],
    scored: usize,
) -> Option<Pose> {
    let [upper, lower, end] = limb.joints;
    let reach = |p: &Pose| {
        let s = forward_kinematics(rest_j, p);
        s.joints[end] - s.joints[upper]
    };
    let before = previous.map(|(p, dt)| (reach(p), MAX_SPEED_M_S * dt));
    // A candidate whose end moved faster than a limb does since the previous slot is refused.
    let too_fast = |p: &Pose| before.is_some_and(|(r, max)| (reach(p) - r).norm() > max);
    let score = |p: &Pose| {
        if too_fast(p) {
            f64::INFINITY
        } else {
            limb_cost(scan, limb, &limb.all, rest_j, p, rest_of_body, scored).0
        }
    };
    let score_upper = |p: &Pose| {
        if too_fast(p) {
            f64::INFINITY
        } else {
            limb_cost(scan, limb, &limb.upper, rest_j, p, rest_of_body, scored).0
        }
    };
    let fitted = limb_cost(scan, limb, &limb.all, rest_j, pose, rest_of_body, scored).0;
    // The fitted pose too is held to the limb's speed when the previous slot's limb was moved.
    let current = if too_fast(pose) {
        f64::INFINITY
    } else {
        fitted
    };
    let dirs = sphere(DIRECTIONS);
    let spacing = (4.0 * std::f32::consts::PI / DIRECTIONS as f32).sqrt();
    // The upper segment, the lower one kept or straightened.
    let mut straight = pose.clone();
    straight.rotations[lower] = Mat3::identity();
    let mut ups: Vec<(f64, Pose)> = [pose, &straight]
        .iter()
        .flat_map(|base| dirs.iter().map(|&d| turned(base, rest_j, upper, lower, d)))
        .map(|p| (score_upper(&p), p))
        .collect();
    ups.sort_by(|a, b| a.0.total_cmp(&b.0));
    ups.truncate(KEPT);
    // The lower segment from the best upper ones; the limb as the previous slot with a scan
    // left it (so a limb found there carries on where the scan still shows it).
    let mut best = (current, pose.clone());
    let mut carried = None;
    if let Some((prev, _)) = previous {
        let mut p = pose.clone();
        for &j in &limb.joints[..2] {
            p.rotations[j] = prev.rotations[j];
        }
        let c = score(&p);
        if c < best.0 {
            best = (c, p.clone());
        }
        if c.is_finite() {
            carried = Some((c, p));
        }
    }
    for (_, up) in ups {
        let c = score(&up);
        if c < best.0 {
            best = (c, up.clone());
        }
        for &d in &dirs {
            let p = turned(&up, rest_j, lower, end, d);
            let c = score(&p);
            if c < best.0 {
                best = (c, p);
            }
        }
    }
    // The neighbourhood of the best, both segments.
    for (j, child) in [(upper, lower), (lower, end)] {
        let skel = forward_kinematics(rest_j, &best.1);
        let d = (skel.joints[child] - skel.joints[j]).normalize();
        let base = best.1.clone();
        for dir in around(d, 0.5 * spacing) {
            let p = turned(&base, rest_j, j, child, dir);
            let c = score(&p);
            if c < best.0 {
                best = (c, p);
            }
        }
    }
    // A new pose must beat the fitted one clearly; the previous slot's, only not be worse.
    if !best.0.is_finite() {
        return None;
    }
    let chosen = match carried.clone() {
        Some((c, p)) if c < current && best.0 >= c * (1.0 - MIN_GAIN) => Some(p),
        _ if !current.is_finite() => Some(best.1),
        _ => (best.0 < current * (1.0 - MIN_GAIN)).then_some(best.1),
    }?;
    // Nor may it take the limb off the points the body already explains: the slot's median
    // point distance must not rise (a body placed wrong as a whole has far points everywhere).
    let median = |p: &Pose| {
        let to_limb = limb_cost(scan, limb, &limb.all, rest_j, p, rest_of_body, scored).1;
        let d: Vec<f64> = to_limb
            .iter()
            .zip(rest_of_body)
            .map(|(a, b)| f64::from(a.min(*b)))
            .collect();
        crate::math::median(&d).unwrap_or(0.0)
    };
    let base = median(pose);
    if median(&chosen) <= base + MEDIAN_SLACK_M {
        return Some(chosen);
    }
    // Where the fitted limb is too far from the previous slot's, the previous slot's limb
    // carries on if it passes the same test.
    let (_, p) = carried.filter(|_| !current.is_finite())?;
    (median(&p) <= base + MEDIAN_SLACK_M).then_some(p)
}

/// One slot's pose with its limbs searched out of the scan `scan` (capture frame), and how many
/// limbs changed.
fn search_slot(
    parts: &Parts,
    rest: &(Vec<[f32; 3]>, Vec<[f32; 3]>),
    row: &[f32],
    previous: Option<(&Pose, f32)>,
    scan: &[[f32; 3]],
    to_canonical: &dyn Fn(&[f32; 3]) -> [f32; 3],
) -> (Pose, usize) {
    let rest_j = &rest.1;
    let step = scan.len().div_ceil(SCORED_POINTS).max(1);
    let points: Vec<[f32; 3]> = scan.iter().step_by(step).map(to_canonical).collect();
    let slot = SlotScan {
        tree: tree_of(&points),
        points,
    };
    let mut pose = decode_slot(row);
    let skel = forward_kinematics(rest_j, &pose);
    // Most slots' scans are explained: checked first against the whole body.
    let body_tree = tree_of(&skin(&parts.body.rest, &parts.body.weights, &skel));
    let far = slot
        .points
        .iter()
        .filter(|p| nearest(&body_tree, p) > FAR_M)
        .count();
    if (far as f64) < TRIGGER_SHARE * slot.points.len() as f64 {
        return (pose, 0);
    }
    let others_tree = tree_of(&skin(&parts.others.rest, &parts.others.weights, &skel));
    let to_others: Vec<f32> = slot
        .points
        .iter()
        .map(|p| nearest(&others_tree, p))
        .collect();
    let none = vec![f32::INFINITY; slot.points.len()];
    let mut dist: Vec<Vec<f32>> = parts
        .limbs
        .iter()
        .map(|l| limb_cost(&slot, l, &l.all, rest_j, &pose, &none, parts.scored).1)
        .collect();
    let mut changed = 0;
    for (l, limb) in parts.limbs.iter().enumerate() {
        let rest_of_body: Vec<f32> = (0..slot.points.len())
            .map(|i| {
                (0..dist.len())
                    .filter(|&m| m != l)
                    .fold(to_others[i], |d, m| d.min(dist[m][i]))
            })
            .collect();
        let root = forward_kinematics(rest_j, &pose).joints[limb.joints[0]];
        let unexplained = slot
            .points
            .iter()
            .enumerate()
            .filter(|&(i, p)| {
                rest_of_body[i].min(dist[l][i]) > FAR_M
                    && (Vec3::from(*p) - root).norm() < limb.reach_m
            })
            .count();
        if (unexplained as f64) < TRIGGER_SHARE * slot.points.len() as f64 {
            continue;
        }
        let found = search_limb(
            &slot,
            limb,
            rest_j,
            &pose,
            previous,
            &rest_of_body,
            parts.scored,
        );
        if let Some(p) = found {
            pose = p;
            dist[l] = limb_cost(&slot, limb, &limb.all, rest_j, &pose, &none, parts.scored).1;
            changed += 1;
        }
    }
    (pose, changed)
}

/// Searches the limbs at every slot with a scan, in time order, in a segment's χ (`beta` its
/// body, `rigid` its canonical → capture rotation and translation, `scans` and `times_s` per
/// slot); returns how many (slot, limb) pairs changed.
pub(crate) fn search_limbs(
    chi: &mut [f32],
    beta: &[f32; 8],
    rigid: (Mat3, Vec3),
    scans: &[Option<Vec<[f32; 3]>>],
    times_s: &[f32],
    model: &BodyModel,
) -> usize {
    let rest = model.rest(beta);
    let parts = parts(model, &rest.0);
    let (r, t) = rigid;
    let to_canonical = |p: &[f32; 3]| -> [f32; 3] {
        let q = r.transpose() * (Vec3::from(*p) - t);
        [q.x, q.y, q.z]
    };
    let slots = scans.len().min(chi.len() / CHI_DIM).min(times_s.len());
    // (slot, its fitted pose, its searched pose) at the slots with a scan, in time order.
    let mut found: Vec<(usize, Pose, Pose)> = Vec::new();
    for k in 0..slots {
        let Some(scan) = scans[k].as_ref().filter(|s| !s.is_empty()) else {
            continue;
        };
        let row = &chi[k * CHI_DIM..(k + 1) * CHI_DIM];
        let previous = found
            .last()
            .map(|(at, _, p)| (p, (times_s[k] - times_s[*at]).abs()));
        let (pose, _) = search_slot(&parts, &rest, row, previous, scan, &to_canonical);
        found.push((k, decode_slot(row), pose));
    }
    keep_limbs_in_time(&parts, &rest.1, times_s, &mut found);
    let mut changed = 0;
    for (k, fitted, pose) in &found {
        let row = &mut chi[k * CHI_DIM..(k + 1) * CHI_DIM];
        for limb in &parts.limbs {
            if limb.joints[..2]
                .iter()
                .any(|&j| pose.rotations[j] != fitted.rotations[j])
            {
                for &j in &limb.joints[..2] {
                    set_slot_rotation(row, j, &pose.rotations[j]);
                }
                changed += 1;
            }
        }
    }
    changed
}

/// Undoes searched limb poses that move a limb's end faster than [`MAX_SPEED_M_S`] against its
/// upper joint between two slots with scans where the fitted poses did not: the search adds no
/// jump the prior's motion does not have.
fn keep_limbs_in_time(
    parts: &Parts,
    rest_j: &[[f32; 3]],
    times_s: &[f32],
    found: &mut [(usize, Pose, Pose)],
) {
    let reach = |p: &Pose, limb: &Limb| {
        let s = forward_kinematics(rest_j, p);
        s.joints[limb.joints[2]] - s.joints[limb.joints[0]]
    };
    for limb in &parts.limbs {
        let moved = |f: &(usize, Pose, Pose)| {
            limb.joints[..2]
                .iter()
                .any(|&j| f.2.rotations[j] != f.1.rotations[j])
        };
        let undo = |f: &mut (usize, Pose, Pose)| {
            for &j in &limb.joints[..2] {
                f.2.rotations[j] = f.1.rotations[j];
            }
        };
        // Each pass undoes at least one pose; at most one pass per slot.
        for _ in 0..found.len() {
            let mut undone = false;
            for i in 1..found.len() {
                let (a, b) = (&found[i - 1], &found[i]);
                if !(moved(a) || moved(b)) {
                    continue;
                }
                let max = MAX_SPEED_M_S * (times_s[b.0] - times_s[a.0]).abs();
                let step = (reach(&b.2, limb) - reach(&a.2, limb)).norm();
                let fitted_step = (reach(&b.1, limb) - reach(&a.1, limb)).norm();
                if step > max && step > fitted_step {
                    if moved(b) {
                        undo(&mut found[i]);
                    } else {
                        undo(&mut found[i - 1]);
                    }
                    undone = true;
                }
            }
            if !undone {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::rotation::matrix_from_axis_angle;

    #[test]
    fn an_arm_raised_away_from_the_fitted_one_is_found_and_the_rest_is_left() {
        let model = BodyModel::shipped().unwrap();
        let rest = model.rest(&[0.0; 8]);
        // The fit: the rest pose (χ of zeros decodes to identity rotations); the scan: the same
        // body with its left arm turned by 80° about the forward axis and the elbow bent 60°.
        let row = vec![0.0f32; CHI_DIM];
        let fitted = decode_slot(&row);
        let mut raised = fitted.clone();
        raised.rotations[16] = matrix_from_axis_angle(&Vec3::new(0.0, 1.4, 0.0));
        raised.rotations[18] = matrix_from_axis_angle(&Vec3::new(0.0, 0.0, 1.0));
        let truth = forward_kinematics(&rest.1, &raised);
        let scan: Vec<[f32; 3]> = skin(&rest.0, &model.weights, &truth)
            .into_iter()
            .step_by(2)
            .collect();
        let before = forward_kinematics(&rest.1, &fitted);
        assert!(
            (before.joints[20] - truth.joints[20]).norm() > 0.3,
            "the test needs a far arm"
        );
        let parts = parts(&model, &rest.0);
        let (pose, changed) = search_slot(&parts, &rest, &row, None, &scan, &|p| *p);
        let found = forward_kinematics(&rest.1, &pose);
        for j in [18, 20] {
            let off = (found.joints[j] - truth.joints[j]).norm();
            assert!(off < 0.06, "joint {j} is {off} m from the scan's");
        }
        assert_eq!(changed, 1, "only the raised arm changes");
        for j in [19, 21, 4, 5, 7, 8] {
            assert!(
                (found.joints[j] - before.joints[j]).norm() < 1e-5,
                "joint {j} moved"
            );
        }
    }
}
