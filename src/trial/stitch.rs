//! Consecutive segment fits joined into one motion of the whole trial, in the capture frame, at
//! the capture's own frame times.
//!
//! - One body shape: the fits' β averaged, weighted by their observed slots (the spread is
//!   reported). Each fit's root joint keeps its place in the capture frame under the common shape.
//! - A frame inside one segment takes that fit's pose at its time (slerp / lerp between slots).
//!   Inside an overlap, the poses are blended: joint rotations in rotation space (slerp), the root
//!   translation linearly. Each fit's ramp rises from 0 at its ends to 1 at [`BLEND_S`] inside.
//!   Fits of equal priority are blended by their ramps, so across an overlap the weight moves
//!   linearly from the ending fit to the starting one. A fit of a whole gait cycle (priority 1)
//!   owns its frames over a lower-priority one (an edge window, a non-gait part) and hands over
//!   along its ramp: linearly over its last (first) [`BLEND_S`].
//! - A frame no successful fit covers is left out and counted.

use crate::body::model::{BodyModel, NUM_BETAS, NUM_JOINTS, Pose, forward_kinematics};
use crate::fit::SegmentFit;
use crate::math::Vec3;
use crate::motion::clip::{Motion, slerp};

/// The distance to a segment's end (s) over which its weight falls to zero.
pub const BLEND_S: f64 = 0.1;

/// One output frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialFrame {
    /// Frame index: the scan's index, the mocap frame number, or the count at `--rate`.
    pub index: i64,
    /// Capture time (s).
    pub time_s: f64,
    /// Pose in the capture frame (root translation relative to the rest root of the common
    /// shape).
    pub pose: Pose,
    /// The segments that made it (indices into the fits).
    pub segments: Vec<usize>,
}

/// The stitched motion.
#[derive(Debug, Clone)]
pub struct TrialMotion {
    /// Common body shape.
    pub beta: [f32; NUM_BETAS],
    /// Largest deviation of a segment's β from the common one (any coefficient).
    pub beta_spread: f32,
    /// Frames in time order.
    pub frames: Vec<TrialFrame>,
    /// Frames asked for that no fit covers: (index, time).
    pub uncovered: Vec<(i64, f64)>,
}

/// A fit ready to be sampled: its motion on the segment clock and its capture transform.
struct Sampled<'a> {
    fit: &'a SegmentFit,
    priority: f64,
    motion: Motion,
    root_rest: Vec3,
}

impl Sampled<'_> {
    fn pose_at(&self, time_s: f64, common_root: Vec3) -> Pose {
        let p = self.motion.pose_at(time_s - self.fit.segment.start_s);
        let (r, t) = self.fit.rigid();
        let root_world = r * (self.root_rest + p.translation) + t;
        let mut rotations = p.rotations;
        rotations[0] = r * rotations[0];
        Pose {
            rotations,
            translation: root_world - common_root,
        }
    }

    fn weight(&self, time_s: f64) -> Option<f64> {
        let s = &self.fit.segment;
        let eps = 1e-9;
        (time_s >= s.start_s - eps && time_s <= s.end_s + eps)
            .then(|| ((time_s - s.start_s).min(s.end_s - time_s) / BLEND_S).clamp(1e-6, 1.0))
    }
}

/// Stitches `fits` (any order; each with its blending priority in (0, 1]) at the frames `times`
/// (index, capture time).
pub fn stitch(fits: &[(&SegmentFit, f64)], model: &BodyModel, times: &[(i64, f64)]) -> TrialMotion {
    let weights: Vec<f32> = fits
        .iter()
        .map(|(f, _)| (f.slots_with_scans + f.slots_with_markers).max(1) as f32)
        .collect();
    let total: f32 = weights.iter().sum();
    let beta: [f32; NUM_BETAS] = std::array::from_fn(|k| {
        fits.iter()
            .zip(&weights)
            .map(|((f, _), w)| f.beta[k] * w)
            .sum::<f32>()
            / total.max(1.0)
    });
    let beta_spread = fits
        .iter()
        .flat_map(|(f, _)| f.beta.iter().zip(&beta).map(|(a, b)| (a - b).abs()))
        .fold(0.0f32, f32::max);
    let common_root = Vec3::from(model.rest(&beta).1[0]);
    let sampled: Vec<Sampled> = fits
        .iter()
        .map(|&(fit, priority)| Sampled {
            fit,
            priority: priority.clamp(1e-3, 1.0),
            motion: fit.motion_on_clock(),
            root_rest: Vec3::from(model.rest(&fit.beta).1[0]),
        })
        .collect();
    let mut frames = Vec::new();
    let mut uncovered = Vec::new();
    for &(index, time_s) in times {
        let mut covering: Vec<(usize, f64)> = sampled
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.weight(time_s).map(|w| (i, w)))
            .collect();
        if covering.is_empty() {
            uncovered.push((index, time_s));
            continue;
        }
        // Groups of equal priority, lowest first; each blended by its ramps.
        covering.sort_by(|a, b| {
            let (sa, sb) = (&sampled[a.0], &sampled[b.0]);
            sa.priority
                .total_cmp(&sb.priority)
                .then(sa.fit.segment.start_s.total_cmp(&sb.fit.segment.start_s))
        });
        let mut pose: Option<Pose> = None;
        let mut k = 0;
        while k < covering.len() {
            let pr = sampled[covering[k].0].priority;
            let mut group = sampled[covering[k].0].pose_at(time_s, common_root);
            let mut acc = covering[k].1;
            let mut ramp = covering[k].1;
            k += 1;
            while k < covering.len() && sampled[covering[k].0].priority == pr {
                let (i, w) = covering[k];
                let next = sampled[i].pose_at(time_s, common_root);
                group = blend(&group, &next, (w / (acc + w)) as f32);
                acc += w;
                ramp = ramp.max(w);
                k += 1;
            }
            pose = Some(match pose {
                None => group,
                Some(low) => blend(&low, &group, ramp as f32),
            });
        }
        let Some(pose) = pose else { continue };
        frames.push(TrialFrame {
            index,
            time_s,
            pose,
            segments: covering.iter().map(|c| c.0).collect(),
        });
    }
    TrialMotion {
        beta,
        beta_spread,
        frames,
        uncovered,
    }
}

/// `a` moved by `u` ∈ [0, 1] toward `b`.
pub fn blend(a: &Pose, b: &Pose, u: f32) -> Pose {
    Pose {
        rotations: std::array::from_fn(|j| slerp(&a.rotations[j], &b.rotations[j], u)),
        translation: a.translation * (1.0 - u) + b.translation * u,
    }
}

/// The joints' positions (capture frame, m) at each pose.
pub fn joint_positions(rest_joints: &[[f32; 3]], poses: &[Pose]) -> Vec<[Vec3; NUM_JOINTS]> {
    poses
        .iter()
        .map(|p| forward_kinematics(rest_joints, p).joints)
        .collect()
}

/// The largest displacement of any joint from each frame to the next (m); one value fewer than
/// `joints` ([`joint_positions`]).
pub fn joint_jumps(joints: &[[Vec3; NUM_JOINTS]]) -> Vec<f64> {
    joints
        .windows(2)
        .map(|w| {
            (0..NUM_JOINTS)
                .map(|j| f64::from((w[1][j] - w[0][j]).norm()))
                .fold(0.0, f64::max)
        })
        .collect()
}

/// The fastest any joint moves between consecutive frames at `times_s` (m/s): the speed, the
/// joint and the frame (position in `joints`) it ends at; `None` for fewer than two frames.
pub fn fastest_joint(
    joints: &[[Vec3; NUM_JOINTS]],
    times_s: &[f64],
) -> Option<(f64, usize, usize)> {
    let mut best: Option<(f64, usize, usize)> = None;
    for i in 1..joints.len().min(times_s.len()) {
        let dt = times_s[i] - times_s[i - 1];
        if dt <= 0.0 {
            continue;
        }
        for j in 0..NUM_JOINTS {
            let v = f64::from((joints[i][j] - joints[i - 1][j]).norm()) / dt;
            if best.is_none_or(|b| v > b.0) {
                best = Some((v, j, i));
            }
        }
    }
    best
}

/// The largest of `jumps` ([`joint_jumps`], m) and the frame it ends at; `(0, 0)` when empty.
pub fn largest_joint_jump(jumps: &[f64]) -> (f64, usize) {
    jumps.iter().enumerate().fold(
        (0.0, 0),
        |best, (i, &d)| if d > best.0 { (d, i + 1) } else { best },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::clip::rot_z;

    #[test]
    fn the_fastest_joint_is_found_with_its_speed_and_frame() {
        let rest = vec![[0.0f32, 0.0, 1.0]; NUM_JOINTS];
        let mut poses = vec![Pose::default(); 4];
        poses[2].translation = Vec3::new(0.05, 0.0, 0.0);
        poses[3].translation = Vec3::new(0.25, 0.0, 0.0);
        // 5 m/s into frame 2, 20 m/s into frame 3 (every joint moves with the root).
        let joints = joint_positions(&rest, &poses);
        let (v, _, at) = fastest_joint(&joints, &[0.0, 0.01, 0.02, 0.03]).unwrap();
        assert!((v - 20.0).abs() < 1e-3, "{v}");
        assert_eq!(at, 3);
        // A repeated time is skipped, not divided by.
        let (v, _, _) = fastest_joint(&joints, &[0.0, 0.01, 0.02, 0.02]).unwrap();
        assert!((v - 5.0).abs() < 1e-3, "{v}");
        assert!(fastest_joint(&joints[..1], &[0.0]).is_none());
    }

    #[test]
    fn the_marker_donor_hands_over_where_the_motion_does() {
        assert_eq!(super::BLEND_S, crate::fill::donor::HANDOVER_S);
    }

    #[test]
    fn blending_moves_rotations_and_translation_continuously() {
        let a = Pose::default();
        let mut b = Pose::default();
        b.rotations[4] = rot_z(0.8);
        b.translation = Vec3::new(0.2, 0.0, 0.0);
        let half = blend(&a, &b, 0.5);
        let angle = crate::math::na::UnitQuaternion::from_matrix(&half.rotations[4]).angle();
        assert!((angle - 0.4).abs() < 1e-4, "{angle}");
        assert!((half.translation.x - 0.1).abs() < 1e-6);
        let start = blend(&a, &b, 0.0);
        assert!((start.rotations[4] - a.rotations[4]).norm() < 1e-6);
        assert!(start.translation.norm() < 1e-9);
    }
}
