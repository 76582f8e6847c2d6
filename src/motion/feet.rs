//! Foot placement on generated motion. The generator moves the root by one anchored sole point
//! per frame; the joint-angle trajectories (scaled, styled, made asymmetric) are not foot-consistent,
//! so the other foot would slide in double support and the swing foot could brush or cross the
//! floor. This stage fixes both with two-bone leg IK (hip, knee, ankle; the foot keeps its world
//! orientation):
//!
//! - **Stance:** while a foot is in its stance phase, until toe-off (its lowest sole point in the
//!   uncorrected motion rises `TOE_OFF_M` off the floor, or holding it would take more than
//!   `MAX_HOLD_M` of correction), its lowest sole point (heel or ball, whichever is lower, so the
//!   foot still rolls heel → ball) keeps its place on the floor horizontally, and no sole point
//!   goes below the floor.
//! - **Swing:** the horizontal correction left at toe-off is held for the first 15 % of the swing
//!   and faded out by 70 %; the lowest sole point clears the floor by at least
//!   `clearance · sin(π x)` at swing progress `x < 0.5` and `clearance · √sin(π x)` after (zero at
//!   toe-off and landing, steep at the landing).
//!
//! Targets out of the leg's reach are clamped to 99.9 % of its length (the residual stays).

use crate::body::model::{BodyModel, NUM_JOINTS, PARENTS, Skeleton};
use crate::body::rotation::rotation_between;
use crate::math::{Mat3, Vec3, na};
use crate::motion::clip::{Motion, SolePoints};

/// Hip, knee and ankle joints of the left and right legs.
const LEGS: [[usize; 3]; 2] = [[1, 4, 7], [2, 5, 8]];

/// Height (m) of the lowest sole point above the floor at which a stance foot counts as lifted.
const TOE_OFF_M: f32 = 0.01;

/// Largest horizontal correction (m) a planted foot is held by before it lifts off.
const MAX_HOLD_M: f32 = 0.12;

/// Plants stance feet and lifts swing feet; `stance[s][f]` says whether foot `f` (0 = left) is in
/// its stance phase at frame `s`; `clearance_m` is the mid-swing floor clearance of the lowest
/// sole point.
pub fn plant_feet(model: &BodyModel, motion: &mut Motion, stance: &[[bool; 2]], clearance_m: f32) {
    let n = motion.len().min(stance.len());
    if n < 2 {
        return;
    }
    let pts = SolePoints::of(model).track(model, motion);
    let skel = motion.skeletons(model);
    for (f, leg) in LEGS.iter().enumerate() {
        let delta = foot_offsets(&pts, stance, f, clearance_m, n);
        for s in 0..n {
            if delta[s].norm() > 1e-5 {
                leg_ik(&mut motion.rotations[s], &skel[s], *leg, delta[s]);
            }
        }
    }
}

/// Plants the feet of captured (retargeted) motion: stance read from its own feet
/// ([`stance_of`]), then [`plant_feet`] with a walk's or a run's swing clearance.
pub fn plant_captured_feet(model: &BodyModel, motion: &mut Motion, run: bool) {
    let stance = stance_of(model, motion);
    plant_feet(model, motion, &stance, if run { 0.06 } else { 0.025 });
}

/// The contact clean-up of a captured (retargeted) clip: the root grounded on the resting feet
/// ([`ground_to_contacts`]), the feet planted ([`plant_captured_feet`]), the toes bent up out of
/// the floor ([`lift_toes`]).
pub fn clean_contacts(model: &BodyModel, motion: &mut Motion, run: bool) {
    ground_to_contacts(model, motion);
    plant_captured_feet(model, motion, run);
    lift_toes(model, motion);
}

/// Height (m) of the body's lowest vertex at every `step`-th frame.
pub fn lowest_vertex_heights(model: &BodyModel, motion: &Motion, step: usize) -> Vec<f32> {
    let (rest, j) = model.rest(&motion.beta);
    (0..motion.len())
        .step_by(step.max(1))
        .map(|f| {
            let skel = crate::body::model::forward_kinematics(&j, &motion.pose(f));
            crate::body::model::skin(&rest, &model.weights, &skel)
                .iter()
                .map(|p| p[2])
                .fold(f32::MAX, f32::min)
        })
        .collect()
}

/// Horizontal speed (m/s) under which a foot's lowest sole point counts as resting on the floor
/// when a whole clip is grounded (a stance foot of a retargeted walk slides at a few tenths).
const RESTING_SPEED_M_S: f32 = 0.5;

/// Half-width (s) of the triangle that smooths the grounding correction.
const GROUND_SMOOTH_S: f64 = 0.1;

/// Moves the root vertically, frame by frame, so that the feet that rest (a foot's lowest sole
/// point, heel or ball, slower than [`RESTING_SPEED_M_S`]) stand on the floor (z = 0) on average;
/// frames where no foot rests (a run's flight) take the correction interpolated from their
/// neighbours, and the correction is smoothed over ±[`GROUND_SMOOTH_S`]. A retargeted clip's
/// root bobs and drifts against its feet (another skeleton's proportions, a floor that is not
/// level in the source): grounded, the whole clip stands on one floor, not only its 10th
/// percentile. [`plant_feet`] then lifts a resting foot still under the floor, and
/// [`lift_toes`] the toes.
pub fn ground_to_contacts(model: &BodyModel, motion: &mut Motion) {
    let pts = SolePoints::of(model).track(model, motion);
    let n = pts.len();
    if n < 3 {
        return;
    }
    let dt = 1.0 / motion.rate_hz.max(1e-6) as f32;
    let raw: Vec<Option<f32>> = (0..n)
        .map(|s| {
            let resting: Vec<f32> = (0..2)
                .filter_map(|f| {
                    let (k, speed) = lowest_sole(&pts, s, f, dt);
                    (speed < RESTING_SPEED_M_S).then_some(pts[s][k].z)
                })
                .collect();
            (!resting.is_empty()).then(|| -resting.iter().sum::<f32>() / resting.len() as f32)
        })
        .collect();
    let Some(filled) = interpolate_missing(&raw) else {
        return;
    };
    let half = (GROUND_SMOOTH_S * motion.rate_hz).round().max(1.0) as i64;
    for (s, t) in motion.translation.iter_mut().enumerate() {
        let (mut acc, mut wsum) = (0.0f32, 0.0f32);
        for o in -half..=half {
            let k = s as i64 + o;
            if (0..n as i64).contains(&k) {
                let w = (half + 1 - o.abs()) as f32;
                acc += w * filled[k as usize];
                wsum += w;
            }
        }
        t.z += acc / wsum;
    }
}

/// Largest toe bend (rad) [`lift_toes`] applies.
const MAX_TOE_BEND: f32 = 1.0;

/// Bends the toes up where they would go through the floor: a foot rolling over its toes bends
/// them at the ball, but a retargeted toe joint often stays straight, so the toe tip of a rigid
/// foot sinks as the heel rises. Per frame and foot, the smallest turn of the toe joint about
/// the foot's lateral axis that brings its toe underside to z ≥ 0 (at most [`MAX_TOE_BEND`]).
pub fn lift_toes(model: &BodyModel, motion: &mut Motion) {
    let bottoms = foot_bottoms(model);
    let (rest, j) = model.rest(&motion.beta);
    let dense = model.weights.to_dense(model.num_vertices());
    for (f, (ankle, toe)) in [(7usize, 10usize), (8, 11)].into_iter().enumerate() {
        // The underside vertices the toe joint moves (weight over one half).
        let toes: Vec<Vec3> = bottoms[f]
            .iter()
            .filter(|&&i| dense[i * NUM_JOINTS + toe] > 0.5)
            .map(|&i| Vec3::from(rest[i]))
            .collect();
        if toes.is_empty() {
            continue;
        }
        let rest_toe = Vec3::from(j[toe]);
        for s in 0..motion.len() {
            let skel = crate::body::model::forward_kinematics(&j, &motion.pose(s));
            let wt = skel.world[toe];
            let jt = skel.joints[toe];
            let lowest = |a: f32, axis: &Vec3| {
                let r =
                    *na::Rotation3::from_axis_angle(&na::Unit::new_normalize(*axis), a).matrix();
                toes.iter()
                    .map(|p| (jt + r * wt * (p - rest_toe)).z)
                    .fold(f32::MAX, f32::min)
            };
            let axis = skel.world[ankle] * Vec3::x();
            if lowest(0.0, &axis) >= 0.0 {
                continue;
            }
            // The sense that lifts the tip.
            let sense = if lowest(0.1, &axis) > lowest(-0.1, &axis) {
                1.0
            } else {
                -1.0
            };
            let (mut lo, mut hi) = (0.0f32, MAX_TOE_BEND);
            if lowest(sense * hi, &axis) < 0.0 {
                lo = hi;
            } else {
                for _ in 0..20 {
                    let mid = 0.5 * (lo + hi);
                    if lowest(sense * mid, &axis) < 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                lo = hi;
            }
            let r = *na::Rotation3::from_axis_angle(&na::Unit::new_normalize(axis), sense * lo)
                .matrix();
            let parent = skel.world[PARENTS[toe].unwrap_or(ankle)];
            motion.rotations[s][toe] = parent.transpose() * r * wt;
        }
    }
}

/// The vertices of each foot's underside `[left, right]`: within 2 cm of the rest mesh's lowest
/// point (heel, sole and toes).
fn foot_bottoms(model: &BodyModel) -> [Vec<usize>; 2] {
    let v = &model.v_template;
    let floor = v.iter().map(|p| p[2]).fold(f32::MAX, f32::min);
    let side = |left: bool| -> Vec<usize> {
        (0..v.len())
            .filter(|&i| (v[i][0] > 0.0) == left && v[i][2] < floor + 0.02)
            .collect()
    };
    [side(true), side(false)]
}

/// Missing values linearly interpolated between their neighbours and held at the ends; `None`
/// when every value is missing.
fn interpolate_missing(v: &[Option<f32>]) -> Option<Vec<f32>> {
    let known: Vec<(usize, f32)> = v
        .iter()
        .enumerate()
        .filter_map(|(i, x)| x.map(|x| (i, x)))
        .collect();
    let (&first, &last) = (known.first()?, known.last()?);
    let mut out = vec![0.0; v.len()];
    for (i, o) in out.iter_mut().enumerate() {
        *o = if i <= first.0 {
            first.1
        } else if i >= last.0 {
            last.1
        } else {
            let j = known.partition_point(|k| k.0 <= i);
            let ((i0, a), (i1, b)) = (known[j - 1], known[j]);
            a + (b - a) * (i - i0) as f32 / (i1 - i0).max(1) as f32
        };
    }
    Some(out)
}

/// Height (m) under which a real foot's lowest sole point may be in stance.
const CONTACT_M: f32 = 0.03;

/// Horizontal speed (m/s) of a foot's lowest sole point under which it may be in stance (a
/// sliding stance foot of a retargeted clip moves at a few tenths; a swing foot at 2–5 m/s).
const CONTACT_SPEED_M_S: f32 = 0.8;

/// Stance phases read from a motion's own feet (for captured, retargeted motion, whose feet slide
/// and float by centimetres): a foot is in stance where its lowest sole point is within
/// `CONTACT_M` of the floor (z = 0) and moves slower than `CONTACT_SPEED_M_S`.
pub fn stance_of(model: &BodyModel, motion: &Motion) -> Vec<[bool; 2]> {
    let pts = SolePoints::of(model).track(model, motion);
    let n = pts.len();
    let dt = 1.0 / motion.rate_hz.max(1e-6) as f32;
    (0..n)
        .map(|s| {
            std::array::from_fn(|f| {
                let (k, speed) = lowest_sole(&pts, s, f, dt);
                pts[s][k].z < CONTACT_M && speed < CONTACT_SPEED_M_S
            })
        })
        .collect()
}

/// Foot `f`'s lower sole point at frame `s` (its index in the frame's four) and that point's
/// horizontal speed (m/s, central difference; `dt` the frame period).
fn lowest_sole(pts: &[[Vec3; 4]], s: usize, f: usize, dt: f32) -> (usize, f32) {
    let n = pts.len();
    let k = if pts[s][2 * f].z <= pts[s][2 * f + 1].z {
        2 * f
    } else {
        2 * f + 1
    };
    let (a, b) = (pts[s.saturating_sub(1)][k], pts[(s + 1).min(n - 1)][k]);
    let span = ((s + 1).min(n - 1) - s.saturating_sub(1)).max(1) as f32 * dt;
    (k, ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt() / span)
}

/// Per-frame ankle displacement for foot `f` (see the module text).
fn foot_offsets(
    pts: &[[Vec3; 4]],
    stance: &[[bool; 2]],
    f: usize,
    clearance_m: f32,
    n: usize,
) -> Vec<Vec3> {
    let low = |s: usize| pts[s][2 * f].z.min(pts[s][2 * f + 1].z);
    let mut horizontal = vec![Vec3::zeros(); n];
    let mut lift = vec![0.0f32; n];
    let mut c = Vec3::zeros();
    let mut swing = (0usize, Vec3::zeros(), 1usize); // start, correction at toe-off, length
    // In contact: in the stance phase and not yet lifted by the joint angles (toe-off comes when
    // the lowest sole point of the uncorrected motion rises 1 cm off the floor).
    let mut contact: Vec<bool> = (0..n).map(|s| stance[s][f] && low(s) < TOE_OFF_M).collect();
    for s in 0..n {
        if contact[s] && s > 0 && contact[s - 1] {
            let k = if pts[s - 1][2 * f].z <= pts[s - 1][2 * f + 1].z {
                2 * f
            } else {
                2 * f + 1
            };
            let d = pts[s][k] - pts[s - 1][k];
            let next = c - Vec3::new(d.x, d.y, 0.0);
            // A foot that would need more than MAX_HOLD_M of correction lifts off instead (the
            // trailing foot late in double support, when the leg cannot reach further).
            if next.norm() > MAX_HOLD_M {
                for later in contact.iter_mut().skip(s).take_while(|x| **x) {
                    *later = false;
                }
            } else {
                c = next;
            }
        }
        if contact[s] {
            lift[s] = (-low(s)).max(0.0);
        } else {
            if s == 0 || contact[s - 1] {
                let len = (s..n).take_while(|&k| !contact[k]).count().max(1);
                swing = (s, c, len);
            }
            let x = (s - swing.0 + 1) as f32 / (swing.2 + 1) as f32;
            // Held while the foot leaves the floor, then faded out by 70 % of the swing.
            c = swing.1 * (1.0 - smoothstep(((x - 0.15) / 0.55).clamp(0.0, 1.0)));
            // Lifting gently off the floor, coming down steeply at the landing.
            let rise = (std::f32::consts::PI * x).sin().max(0.0);
            let target = clearance_m * if x < 0.5 { rise } else { rise.sqrt() };
            lift[s] = (target - low(s)).max(0.0);
        }
        horizontal[s] = c;
    }
    // Smooth the lift a little (a 5-tap triangle) so that it has no kinks.
    let smooth: Vec<f32> = (0..n)
        .map(|s| {
            let mut acc = 0.0;
            let mut wsum = 0.0;
            for (o, w) in [(-2i64, 1.0f32), (-1, 2.0), (0, 3.0), (1, 2.0), (2, 1.0)] {
                let k = s as i64 + o;
                if (0..n as i64).contains(&k) {
                    acc += w * lift[k as usize];
                    wsum += w;
                }
            }
            // Never below the unsmoothed lift: no floor contact is lost to smoothing.
            (acc / wsum).max(lift[s])
        })
        .collect();
    (0..n)
        .map(|s| horizontal[s] + Vec3::new(0.0, 0.0, smooth[s]))
        .collect()
}

fn smoothstep(x: f32) -> f32 {
    x * x * (3.0 - 2.0 * x)
}

/// Moves the ankle of `leg` by `delta` (world) by rotating the hip and knee; the knee stays in the
/// leg's current bending plane and the foot keeps its world orientation.
fn leg_ik(rot: &mut [Mat3; NUM_JOINTS], skel: &Skeleton, leg: [usize; 3], delta: Vec3) {
    let [hip, knee, ankle] = leg;
    let (h, k, a) = (skel.joints[hip], skel.joints[knee], skel.joints[ankle]);
    let (l1, l2) = ((k - h).norm(), (a - k).norm());
    let to_target = a + delta - h;
    let dist = to_target.norm();
    if l1 < 1e-4 || l2 < 1e-4 || dist < 1e-4 {
        return;
    }
    let u = to_target / dist;
    let d = dist.clamp((l1 - l2).abs() + 1e-4, 0.999 * (l1 + l2));
    // Knee direction: keep the knee's bending sense about its hinge axis (the normal of the
    // hip–knee–ankle plane; the thigh's lateral axis when the leg is straight), so that a leg
    // pulled straight never flips into bending backwards.
    let bend = (k - h).cross(&(a - k));
    let (hinge, sense) = if bend.norm() > 1e-3 * l1 * l2 {
        let n = bend.normalize();
        let u0 = (a - h).normalize();
        let p0 = (k - h) - u0 * (k - h).dot(&u0);
        (n, p0.dot(&n.cross(&u0)).signum())
    } else {
        let n = skel.world[hip] * Vec3::x();
        let front = skel.world[hip] * Vec3::new(0.0, -1.0, 0.0);
        (n, front.dot(&n.cross(&u)).signum())
    };
    let w = hinge.cross(&u) * sense;
    if w.norm() < 1e-6 {
        return;
    }
    let w = w.normalize();
    let along = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d);
    let up = (l1 * l1 - along * along).max(0.0).sqrt();
    let k_new = h + u * along + w * up;
    let a_new = h + u * d;
    let r1 = rotation_between((k - h) / l1, (k_new - h).normalize());
    let r2 = rotation_between((r1 * (a - k)).normalize(), (a_new - k_new).normalize());
    let parent = PARENTS[hip].map_or(Mat3::identity(), |q| skel.world[q]);
    let hip_world = r1 * skel.world[hip];
    let knee_world = r2 * r1 * skel.world[knee];
    if !(hip_world
        .iter()
        .chain(knee_world.iter())
        .all(|x| x.is_finite()))
    {
        return;
    }
    rot[hip] = parent.transpose() * hip_world;
    rot[knee] = hip_world.transpose() * knee_world;
    rot[ankle] = knee_world.transpose() * skel.world[ankle];
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::model::forward_kinematics;
    use crate::body::rotation::matrix_from_axis_angle;

    #[test]
    fn leg_ik_reaches_a_target_and_keeps_the_foot_orientation() {
        let model = BodyModel::shipped().unwrap();
        let (_, j) = model.rest(&[0.0; 8]);
        let mut pose = crate::body::model::Pose::default();
        pose.rotations[4] = matrix_from_axis_angle(&Vec3::new(0.4, 0.0, 0.0));
        let skel = forward_kinematics(&j, &pose);
        let delta = Vec3::new(0.03, -0.05, 0.02);
        let mut rot = pose.rotations;
        leg_ik(&mut rot, &skel, LEGS[0], delta);
        let moved = forward_kinematics(
            &j,
            &crate::body::model::Pose {
                rotations: rot,
                translation: pose.translation,
            },
        );
        let err = (moved.joints[7] - (skel.joints[7] + delta)).norm();
        assert!(err < 1e-4, "ankle off target by {err} m");
        let turn = (moved.world[7] - skel.world[7]).norm();
        assert!(turn < 1e-4, "foot orientation changed by {turn}");
        // The other leg and the trunk do not move.
        assert!((moved.joints[8] - skel.joints[8]).norm() < 1e-6);
        assert!((moved.joints[15] - skel.joints[15]).norm() < 1e-6);
    }
}
