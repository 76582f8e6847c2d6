//! A motion: per-frame local joint rotations and root translation for one body shape, at a fixed
//! rate, plus what can be derived from it (joint positions, foot-sole points, joint angles).

use crate::body::model::{
    BodyModel, NUM_BETAS, NUM_JOINTS, Pose, Skeleton, SkinWeights, forward_kinematics, skin,
};
use crate::math::{Mat3, Vec3, na};

/// Mean hip-to-ankle length of the two legs (joints in the body model's order).
pub fn leg_length(j: &[Vec3]) -> f32 {
    ((j[1] - j[4]).norm() + (j[4] - j[7]).norm() + (j[2] - j[5]).norm() + (j[5] - j[8]).norm())
        / 2.0
}

/// [`leg_length`] of the body model's rest skeleton for a shape.
pub fn rest_leg_length(model: &BodyModel, beta: &[f32; NUM_BETAS]) -> f32 {
    let (_, j) = model.rest(beta);
    leg_length(&j.iter().map(|p| Vec3::from(*p)).collect::<Vec<_>>())
}

/// Joint pairs swapped by a left/right mirror.
const MIRROR_PAIRS: [(usize, usize); 8] = [
    (1, 2),
    (4, 5),
    (7, 8),
    (10, 11),
    (13, 14),
    (16, 17),
    (18, 19),
    (20, 21),
];

/// A sequence of poses of one body.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Frames per second.
    pub rate_hz: f64,
    /// Body shape.
    pub beta: [f32; NUM_BETAS],
    /// Local joint rotations per frame (rest-pose world axes).
    pub rotations: Vec<[Mat3; NUM_JOINTS]>,
    /// Root translation per frame (m), added to the rest root joint.
    pub translation: Vec<Vec3>,
}

/// Spherical interpolation between two rotations.
pub fn slerp(a: &Mat3, b: &Mat3, t: f32) -> Mat3 {
    let qa = na::UnitQuaternion::from_matrix(a);
    let qb = na::UnitQuaternion::from_matrix(b);
    *qa.slerp(&qb, t).to_rotation_matrix().matrix()
}

/// Rotation about +Z (radians).
pub fn rot_z(angle: f32) -> Mat3 {
    *na::Rotation3::from_axis_angle(&Vec3::z_axis(), angle).matrix()
}

impl Motion {
    /// Writes every frame through the body model as `out/<prefix>_XXX.ply` (the motion's frame);
    /// returns the number of meshes.
    ///
    /// # Errors
    /// Write failures.
    pub fn write_meshes(
        &self,
        model: &BodyModel,
        out: &std::path::Path,
        prefix: &str,
    ) -> Result<usize, crate::error::WriteError> {
        for f in 0..self.len() {
            let (v, _) = model.posed(&self.beta, &self.pose(f));
            crate::io::ply::write_mesh(
                &out.join(format!("{prefix}_{f:03}.ply")),
                &v,
                &model.faces,
            )?;
        }
        Ok(self.len())
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.rotations.len()
    }

    /// True when there are no frames.
    pub fn is_empty(&self) -> bool {
        self.rotations.is_empty()
    }

    /// Time from first to last frame (s).
    pub fn duration_s(&self) -> f64 {
        self.len().saturating_sub(1) as f64 / self.rate_hz
    }

    /// The pose of a frame.
    pub fn pose(&self, frame: usize) -> Pose {
        Pose {
            rotations: self.rotations[frame],
            translation: self.translation[frame],
        }
    }

    /// The pose at a time (s from the first frame), interpolated (slerp / lerp), clamped to the ends.
    pub fn pose_at(&self, time_s: f64) -> Pose {
        let x = (time_s * self.rate_hz).clamp(0.0, self.len().saturating_sub(1) as f64);
        let i = (x.floor() as usize).min(self.len() - 1);
        let j = (i + 1).min(self.len() - 1);
        let t = (x - i as f64) as f32;
        if i == j || t == 0.0 {
            return self.pose(i);
        }
        Pose {
            rotations: std::array::from_fn(|k| {
                slerp(&self.rotations[i][k], &self.rotations[j][k], t)
            }),
            translation: self.translation[i] * (1.0 - t) + self.translation[j] * t,
        }
    }

    /// Frames `[start, end)` as a new motion.
    pub fn slice(&self, start: usize, end: usize) -> Motion {
        Motion {
            rate_hz: self.rate_hz,
            beta: self.beta,
            rotations: self.rotations[start..end].to_vec(),
            translation: self.translation[start..end].to_vec(),
        }
    }

    /// The skeleton of every frame.
    pub fn skeletons(&self, model: &BodyModel) -> Vec<Skeleton> {
        let (_, j) = model.rest(&self.beta);
        (0..self.len())
            .map(|f| forward_kinematics(&j, &self.pose(f)))
            .collect()
    }

    /// The left/right mirror image (reflection through the body's sagittal plane x = 0).
    ///
    /// Rotations `R → M R M` with `M = diag(−1, 1, 1)` and left/right joints swapped; the
    /// translation's x flips. The body shape is kept (the model is nearly symmetric).
    pub fn mirrored(&self, model: &BodyModel) -> Motion {
        let m = Mat3::from_diagonal(&Vec3::new(-1.0, 1.0, 1.0));
        let (_, j) = model.rest(&self.beta);
        let j0 = Vec3::from(j[0]);
        let mut out = self.clone();
        for f in 0..self.len() {
            let mut r: [Mat3; NUM_JOINTS] = std::array::from_fn(|k| m * self.rotations[f][k] * m);
            for (a, b) in MIRROR_PAIRS {
                r.swap(a, b);
            }
            out.rotations[f] = r;
            // Mirror the root position (J0 + t), not just t.
            let p = m * (j0 + self.translation[f]);
            out.translation[f] = p - j0;
        }
        out
    }

    /// The same motion on another body: joint rotations kept, the root's path scaled by the ratio
    /// of the two bodies' leg lengths (about the world origin, so strides scale with the legs), and
    /// the soles put back on the floor (the lowest sole point's 10th percentile at z = 0).
    pub fn on_body(&self, model: &BodyModel, beta: [f32; NUM_BETAS]) -> Motion {
        let root = |b: &[f32; NUM_BETAS]| Vec3::from(model.rest(b).1[0]);
        let (old, new) = (root(&self.beta), root(&beta));
        let ratio = rest_leg_length(model, &beta) / rest_leg_length(model, &self.beta).max(1e-6);
        let mut out = self.clone();
        out.beta = beta;
        for (t, s) in out.translation.iter_mut().zip(&self.translation) {
            *t = (old + s) * ratio - new;
        }
        out.put_soles_on_floor(model);
        out
    }

    /// Moves the motion vertically so that the 10th percentile over frames of its lowest sole
    /// point is at z = 0 (the floor of a captured clip, whose feet float and sink a little).
    pub fn put_soles_on_floor(&mut self, model: &BodyModel) {
        let mut lows: Vec<f32> = SolePoints::of(model)
            .track(model, self)
            .iter()
            .map(|s| s.iter().map(|p| p.z).fold(f32::MAX, f32::min))
            .collect();
        if lows.is_empty() {
            return;
        }
        lows.sort_by(f32::total_cmp);
        let floor = lows[lows.len() / 10];
        for t in &mut self.translation {
            t.z -= floor;
        }
    }

    /// Rotates the whole motion about the vertical axis through the world origin and shifts it.
    pub fn transformed(&self, model: &BodyModel, yaw: f32, shift: Vec3) -> Motion {
        let r = rot_z(yaw);
        let (_, j) = model.rest(&self.beta);
        let j0 = Vec3::from(j[0]);
        let mut out = self.clone();
        for f in 0..self.len() {
            out.rotations[f][0] = r * self.rotations[f][0];
            out.translation[f] = r * (j0 + self.translation[f]) + shift - j0;
        }
        out
    }
}

/// Points on the soles (heel and ball of each foot) used for foot contact and skating figures.
#[derive(Debug, Clone)]
pub struct SolePoints {
    /// Vertex indices: left heel, left ball, right heel, right ball.
    pub vertices: [usize; 4],
}

impl SolePoints {
    /// Picks the lowest rear and front vertices of each foot on the mean rest mesh.
    pub fn of(model: &BodyModel) -> Self {
        let v = &model.v_template;
        let floor = v.iter().map(|p| p[2]).fold(f32::MAX, f32::min);
        let pick = |left: bool, heel: bool| {
            let mut best = (f32::MAX, 0usize);
            for (i, p) in v.iter().enumerate() {
                if (p[0] > 0.0) != left || p[2] > floor + 0.02 {
                    continue;
                }
                // Heel: most posterior (+Y); ball: most anterior (−Y) among the lowest vertices.
                let key = if heel { -p[1] } else { p[1] };
                if key < best.0 {
                    best = (key, i);
                }
            }
            best.1
        };
        let heel_l = pick(true, true);
        let toe_l = pick(true, false);
        let heel_r = pick(false, true);
        let toe_r = pick(false, false);
        // The ball sits a little behind the toe tip.
        let ball = |heel: usize, toe: usize| {
            let h = Vec3::from(v[heel]);
            let t = Vec3::from(v[toe]);
            let target = h + (t - h) * 0.75;
            let mut best = (f32::MAX, toe);
            for (i, p) in v.iter().enumerate() {
                if p[2] > floor + 0.02 {
                    continue;
                }
                let d = (Vec3::from(*p) - target).norm();
                if d < best.0 {
                    best = (d, i);
                }
            }
            best.1
        };
        Self {
            vertices: [heel_l, ball(heel_l, toe_l), heel_r, ball(heel_r, toe_r)],
        }
    }

    /// Posed sole points of every frame: `[left heel, left ball, right heel, right ball]`.
    pub fn track(&self, model: &BodyModel, motion: &Motion) -> Vec<[Vec3; 4]> {
        track_vertices(model, motion, &self.vertices)
            .iter()
            .map(|p| std::array::from_fn(|k| p[k]))
            .collect()
    }
}

/// Posed positions of some vertices at every frame of a motion.
pub fn track_vertices(model: &BodyModel, motion: &Motion, vertices: &[usize]) -> Vec<Vec<Vec3>> {
    let (rest, j) = model.rest(&motion.beta);
    let pts: Vec<[f32; 3]> = vertices.iter().map(|&i| rest[i]).collect();
    let dense = model.weights.to_dense(model.num_vertices());
    let w: Vec<f32> = vertices
        .iter()
        .flat_map(|&i| dense[i * NUM_JOINTS..(i + 1) * NUM_JOINTS].to_vec())
        .collect();
    let weights = SkinWeights::Dense(w);
    (0..motion.len())
        .map(|f| {
            let s = forward_kinematics(&j, &motion.pose(f));
            skin(&pts, &weights, &s)
                .into_iter()
                .map(Vec3::from)
                .collect()
        })
        .collect()
}

/// Sagittal joint angles (degrees) from a skeleton, in the pelvis heading frame, per side
/// `[left, right]`: hip flexion (thigh forward of vertical, positive), knee flexion (angle between
/// thigh and shank), ankle dorsiflexion (the foot segment ankle→toe joint against the
/// perpendicular to the shank; the model's rest pose reads about −19° because that segment slopes
/// down to the ball of the foot).
pub fn sagittal_angles(skel: &Skeleton) -> [[f32; 3]; 2] {
    let heading = {
        let f = skel.world[0] * Vec3::new(0.0, -1.0, 0.0);
        Vec3::new(f.x, f.y, 0.0)
            .try_normalize(1e-9)
            .unwrap_or(Vec3::new(0.0, -1.0, 0.0))
    };
    let up = Vec3::z();
    // Angle of a vector in the sagittal plane: 0 = straight down, positive = pointing forward.
    let sag = |d: Vec3| {
        let fwd = d.dot(&heading);
        let down = -d.dot(&up);
        fwd.atan2(down).to_degrees()
    };
    let side = |hip: usize, knee: usize, ankle: usize, foot: usize| {
        let thigh = skel.joints[knee] - skel.joints[hip];
        let shank = skel.joints[ankle] - skel.joints[knee];
        let foot_v = skel.joints[foot] - skel.joints[ankle];
        let hip_flex = sag(thigh);
        let knee_flex = hip_flex - sag(shank);
        // Foot segment angle relative to the shank, 0 when perpendicular.
        let foot_ang = fwd_angle(foot_v, heading, up);
        let shank_ang = sag(shank);
        let ankle = foot_ang - (shank_ang + 90.0);
        [hip_flex, knee_flex, ankle]
    };
    [side(1, 4, 7, 10), side(2, 5, 8, 11)]
}

fn fwd_angle(d: Vec3, heading: Vec3, up: Vec3) -> f32 {
    let fwd = d.dot(&heading);
    let down = -d.dot(&up);
    fwd.atan2(down).to_degrees()
}
