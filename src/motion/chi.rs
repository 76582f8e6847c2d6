//! χ, the motion representation the decoder works in (seed §3.1, §4.2): 100 time slots × 124 values
//! = 20 joint rotations in 6D with the identity [1, 0, 0, 0, 1, 0] subtracted, the root translation
//! divided by [`TRANSLATION_SCALE_M`] (so that it lies in [−1, 1]³), and the slot time divided by
//! [`MAX_DURATION_S`] (so that the duration is encoded). The 20 joints are the body model's 22
//! without the two toe joints (`left_foot`, `right_foot`), which decode to the identity.
//!
//! The canonical frame of a segment: the floor is z = 0, the root translation is zero in the ground
//! plane at the first slot, and the root heading at the first slot is the identity (the body faces
//! −Y). Slot k of a segment of duration T sits at τ_k = k·T/99.

use crate::body::model::{BodyModel, NUM_JOINTS, Pose};
use crate::body::rotation::{matrix_from_6d, matrix_to_6d};
use crate::math::{Mat3, Vec3};
use crate::motion::clip::{Motion, rot_z};

/// Time slots per segment.
pub const NUM_SLOTS: usize = 100;
/// Joints carried by χ (all but the two toe joints).
pub const CHI_JOINTS: [usize; 20] = [
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21,
];
/// Values per slot.
pub const CHI_DIM: usize = 20 * 6 + 3 + 1;
/// Root translation normalisation (m): x lateral, y forward/backward, z vertical.
pub const TRANSLATION_SCALE_M: [f32; 3] = [2.5, 5.0, 1.5];
/// Timestamp normalisation (s): the longest segment.
pub const MAX_DURATION_S: f32 = 3.0;
/// Shortest segment (s).
pub const MIN_DURATION_S: f32 = 0.3;
const IDENTITY_6D: [f32; 6] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// A segment resampled to the 100 slots, in its canonical frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Slots {
    /// Local rotations of all 22 joints per slot.
    pub rotations: Vec<[Mat3; NUM_JOINTS]>,
    /// Root translation per slot (m).
    pub translation: Vec<Vec3>,
    /// Slot times from the segment start (s).
    pub times_s: Vec<f32>,
}

impl Slots {
    /// Duration (s): the last slot time.
    pub fn duration_s(&self) -> f32 {
        self.times_s.last().copied().unwrap_or(0.0)
    }

    /// As a motion at the slot rate (times assumed uniform).
    pub fn to_motion(&self, beta: [f32; 8]) -> Motion {
        let d = self.duration_s().max(1e-3);
        Motion {
            rate_hz: (NUM_SLOTS - 1) as f64 / d as f64,
            beta,
            rotations: self.rotations.clone(),
            translation: self.translation.clone(),
        }
    }
}

/// Slot times of a segment of the given duration.
pub fn slot_times(duration_s: f32) -> Vec<f32> {
    (0..NUM_SLOTS)
        .map(|k| k as f32 * duration_s / (NUM_SLOTS - 1) as f32)
        .collect()
}

/// The heading (yaw, radians) of a root rotation: the angle of its forward direction (−Y at rest)
/// in the ground plane, 0 when it faces −Y.
pub fn heading_of(root: &Mat3) -> f32 {
    let f = root * Vec3::new(0.0, -1.0, 0.0);
    // yaw such that rot_z(yaw) * (0, -1, 0) = (f.x, f.y) direction
    (f.x).atan2(-f.y)
}

/// Resamples `motion` between `start_s` and `end_s` (from its first frame) to the 100 slots by
/// interpolation, and moves it to the canonical frame. The floor is assumed at z = 0 already.
pub fn resample_canonical(motion: &Motion, model: &BodyModel, start_s: f64, end_s: f64) -> Slots {
    let dur = (end_s - start_s) as f32;
    let times = slot_times(dur);
    let mut poses: Vec<_> = times
        .iter()
        .map(|t| motion.pose_at(start_s + *t as f64))
        .collect();
    let (_, j) = model.rest(&motion.beta);
    let j0 = Vec3::from(j[0]);
    let yaw = heading_of(&poses[0].rotations[0]);
    let r = rot_z(-yaw);
    let p0 = r * (j0 + poses[0].translation);
    for p in poses.iter_mut() {
        p.rotations[0] = r * p.rotations[0];
        let root = r * (j0 + p.translation);
        p.translation =
            Vec3::new(root.x - p0.x, root.y - p0.y, root.z) - j0 + Vec3::new(j0.x, j0.y, 0.0);
    }
    Slots {
        rotations: poses.iter().map(|p| p.rotations).collect(),
        translation: poses.iter().map(|p| p.translation).collect(),
        times_s: times,
    }
}

/// Encodes slots as χ (`NUM_SLOTS × CHI_DIM`, row-major).
pub fn encode(s: &Slots) -> Vec<f32> {
    let mut out = Vec::with_capacity(NUM_SLOTS * CHI_DIM);
    for k in 0..NUM_SLOTS {
        for &j in &CHI_JOINTS {
            let six = matrix_to_6d(&s.rotations[k][j]);
            out.extend(six.iter().zip(IDENTITY_6D).map(|(a, b)| a - b));
        }
        for d in 0..3 {
            out.push(s.translation[k][d] / TRANSLATION_SCALE_M[d]);
        }
        out.push(s.times_s[k] / MAX_DURATION_S);
    }
    out
}

/// Decodes χ into slots (toe joints at the identity).
///
/// # Panics
/// Never on a vector of the right length; `chi.len()` must be `NUM_SLOTS * CHI_DIM`.
pub fn decode(chi: &[f32]) -> Slots {
    debug_assert_eq!(chi.len(), NUM_SLOTS * CHI_DIM);
    let mut rotations = Vec::with_capacity(NUM_SLOTS);
    let mut translation = Vec::with_capacity(NUM_SLOTS);
    let mut times_s = Vec::with_capacity(NUM_SLOTS);
    for row in chi.chunks_exact(CHI_DIM).take(NUM_SLOTS) {
        let pose = decode_slot(row);
        rotations.push(pose.rotations);
        translation.push(pose.translation);
        times_s.push(row[123] * MAX_DURATION_S);
    }
    Slots {
        rotations,
        translation,
        times_s,
    }
}

/// The pose of one slot's [`CHI_DIM`] values (toe joints at the identity).
pub fn decode_slot(row: &[f32]) -> Pose {
    let mut r = [Mat3::identity(); NUM_JOINTS];
    for (i, &j) in CHI_JOINTS.iter().enumerate() {
        let six: [f32; 6] = std::array::from_fn(|c| row[i * 6 + c] + IDENTITY_6D[c]);
        r[j] = matrix_from_6d(&six);
    }
    Pose {
        rotations: r,
        translation: Vec3::new(
            row[120] * TRANSLATION_SCALE_M[0],
            row[121] * TRANSLATION_SCALE_M[1],
            row[122] * TRANSLATION_SCALE_M[2],
        ),
    }
}

/// Writes joint `joint`'s local rotation into one slot's χ row; a toe joint, which χ does not
/// carry, is left out.
pub(crate) fn set_slot_rotation(row: &mut [f32], joint: usize, r: &Mat3) {
    if let Some(i) = CHI_JOINTS.iter().position(|&j| j == joint) {
        let six = matrix_to_6d(r);
        for c in 0..6 {
            row[i * 6 + c] = six[c] - IDENTITY_6D[c];
        }
    }
}

/// The constants, for datasets and model cards.
pub fn constants_json() -> serde_json::Value {
    serde_json::json!({
        "num_slots": NUM_SLOTS,
        "chi_dim": CHI_DIM,
        "chi_joints": CHI_JOINTS,
        "rotation": "6D (first two matrix columns) minus [1,0,0,0,1,0]",
        "translation_scale_m": TRANSLATION_SCALE_M,
        "max_duration_s": MAX_DURATION_S,
        "min_duration_s": MIN_DURATION_S,
        "canonical_frame": "floor z = 0; root translation x, y = 0 and heading identity (facing -Y) at slot 0",
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::rotation::matrix_from_axis_angle;

    fn sample_slots() -> Slots {
        let rotations = (0..NUM_SLOTS)
            .map(|k| {
                std::array::from_fn(|j| {
                    if j == 10 || j == 11 {
                        Mat3::identity()
                    } else {
                        matrix_from_axis_angle(&Vec3::new(
                            0.01 * k as f32,
                            0.02 * j as f32 - 0.2,
                            0.3,
                        ))
                    }
                })
            })
            .collect();
        Slots {
            rotations,
            translation: (0..NUM_SLOTS)
                .map(|k| Vec3::new(0.1, -0.013 * k as f32, 0.9))
                .collect(),
            times_s: slot_times(1.1),
        }
    }

    #[test]
    fn round_trip_is_exact() {
        let s = sample_slots();
        let chi = encode(&s);
        assert_eq!(chi.len(), NUM_SLOTS * CHI_DIM);
        let back = decode(&chi);
        for k in 0..NUM_SLOTS {
            for j in 0..NUM_JOINTS {
                assert!((back.rotations[k][j] - s.rotations[k][j]).abs().max() < 1e-6);
            }
            assert!((back.translation[k] - s.translation[k]).norm() < 1e-6);
            assert!((back.times_s[k] - s.times_s[k]).abs() < 1e-6);
        }
        let again = encode(&back);
        let worst = again
            .iter()
            .zip(&chi)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-6,
            "decode → encode is the identity on χ (to float rounding): {worst}"
        );
        assert!(chi.iter().all(|v| v.abs() <= 2.0));
        // The identity rotation encodes to zeros.
        let mut id = s.clone();
        id.rotations
            .iter_mut()
            .for_each(|r| *r = [Mat3::identity(); NUM_JOINTS]);
        assert!(
            encode(&id)
                .chunks(CHI_DIM)
                .all(|row| row[..120].iter().all(|v| *v == 0.0))
        );
    }

    #[test]
    fn canonical_frame_zeroes_heading_and_ground_translation() {
        let model = BodyModel::shipped().unwrap();
        let s = sample_slots();
        let m = s
            .to_motion([0.0; 8])
            .transformed(&model, 1.1, Vec3::new(3.0, -2.0, 0.0));
        let c = resample_canonical(&m, &model, 0.0, m.duration_s());
        assert!(heading_of(&c.rotations[0][0]).abs() < 1e-5);
        assert!(c.translation[0].x.abs() < 1e-5 && c.translation[0].y.abs() < 1e-5);
        assert!((c.translation[0].z - 0.9).abs() < 1e-5, "height kept");
        // Same relative motion as the original (displacement between slots rotated back).
        let orig = resample_canonical(&s.to_motion([0.0; 8]), &model, 0.0, m.duration_s());
        assert!((c.translation[50] - orig.translation[50]).norm() < 1e-4);
    }
}
