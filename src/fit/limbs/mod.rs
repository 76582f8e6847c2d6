//! Limbs the prior left where the scans do not show them. The refinement follows the scans by
//! nearest points within a robust kernel of a few centimetres, so an arm spread or a knee raised
//! 20–30 cm away from where the gait prior put it is never pulled there: its points are nearer
//! the head, the shoulder or the other leg than the limb. At each slot with a scan whose points
//! within a limb's reach are far from the body, the limb is searched for instead, coarse to fine:
//! the upper segment turned towards each of a sphere of directions (the lower one kept or
//! straightened), then the lower segment turned likewise from the two best, then the best one's
//! neighbours; each scored by the truncated Chamfer distance between the slot's scan and the
//! body, both ways. The best is kept where it beats the fitted limb clearly.

mod candidates;
mod parts;

use crate::body::model::{BodyModel, Pose, forward_kinematics, skin};
use crate::math::{Mat3, Vec3};
use crate::motion::chi::{CHI_DIM, decode_slot, set_slot_rotation};

use crate::fit::chamfer::ScanSlot;
use candidates::{LimbSearch, MAX_SPEED_M_S};
use parts::{Limb, Parts, limb_cost, parts};

/// A scan point this far from the body (m) is unexplained.
const FAR_M: f32 = 0.05;
/// A limb is searched for when this share of the slot's points is unexplained within its reach.
const TRIGGER_SHARE: f64 = 0.02;
/// Scan points per slot scored, evenly spread.
const SCORED_POINTS: usize = 2000;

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
    let slot = ScanSlot::new(points);
    let mut pose = decode_slot(row);
    let skel = forward_kinematics(rest_j, &pose);
    // Most slots' scans are explained: checked first against the whole body.
    let body = ScanSlot::new(skin(&parts.body.rest, &parts.body.weights, &skel));
    let far = slot
        .points
        .iter()
        .filter(|p| body.distance(p) > FAR_M)
        .count();
    if (far as f64) < TRIGGER_SHARE * slot.points.len() as f64 {
        return (pose, 0);
    }
    let others = ScanSlot::new(skin(&parts.others.rest, &parts.others.weights, &skel));
    let to_others: Vec<f32> = slot.points.iter().map(|p| others.distance(p)).collect();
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
        let found = LimbSearch {
            scan: &slot,
            limb,
            rest_j,
            rest_of_body: &rest_of_body,
            scored: parts.scored,
            previous,
        }
        .run(&pose);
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
