//! The gait template: per joint, a Fourier series over the gait phase of the local rotation
//! vectors, calibrated on real cycles; the shipped one is embedded from
//! `models/motion/gait_template.json`.

use crate::body::model::{BodyModel, NUM_JOINTS};
use crate::body::rotation::axis_angle_from_matrix;
use crate::math::{Mat3, Vec3};
use crate::motion::chi::heading_of;
use crate::motion::clip::{Motion, rot_z};
use crate::motion::gait::wrap;
use crate::motion::segment::{Cycle, Lead};

/// Fourier order of the template.
pub const ORDER: usize = 4;
const NC: usize = 2 * ORDER + 1;

/// The gait template shipped in models/motion/ (calibrated on the CMU fixtures).
static TEMPLATE_JSON: &str = include_str!("../../models/motion/gait_template.json");

/// The shipped gait template.
///
/// # Errors
/// Only if the embedded file is corrupt.
pub fn shipped_template() -> Result<GaitTemplate, crate::error::Error> {
    serde_json::from_str(TEMPLATE_JSON).map_err(|e| crate::error::Error::Embedded {
        what: "models/motion/gait_template.json",
        message: e.to_string(),
    })
}

/// The calibrated template: Fourier coefficients `[joint][axis][c]` of the local rotation vectors,
/// with `c = [a0, a1, b1, a2, b2, …]` over the phase.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaitTemplate {
    /// Coefficients.
    pub coeffs: Vec<[[f32; NC]; 3]>,
    /// Number of real cycles it was fitted on.
    pub num_cycles: usize,
    /// Mean speed of those cycles (m/s).
    pub mean_speed_m_s: f32,
}

fn basis(phase: f32) -> [f32; NC] {
    let mut b = [0.0; NC];
    b[0] = 1.0;
    for k in 1..=ORDER {
        let w = std::f32::consts::TAU * k as f32 * phase;
        b[2 * k - 1] = w.cos();
        b[2 * k] = w.sin();
    }
    b
}

fn eval(c: &[f32; NC], phase: f32) -> f32 {
    basis(phase).iter().zip(c).map(|(b, c)| b * c).sum()
}

/// Rotation vector continuous along a sequence (flip to the equivalent vector nearest the previous).
fn continuous_rotvec(prev: Option<Vec3>, r: &Mat3) -> Vec3 {
    let v = axis_angle_from_matrix(r);
    let Some(p) = prev else { return v };
    let angle = v.norm();
    if angle < 1e-6 {
        return v;
    }
    let axis = v / angle;
    let alt = -axis * (std::f32::consts::TAU - angle);
    if (alt - p).norm() < (v - p).norm() {
        alt
    } else {
        v
    }
}

impl GaitTemplate {
    /// Fits the template on real cycles (motions with their cycle boundaries).
    ///
    /// # Panics
    /// Never; an empty list gives a template at rest.
    pub fn calibrate(cycles: &[(Motion, Cycle)], model: &BodyModel) -> Self {
        let mut sums = vec![[[0.0f32; NC]; 3]; NUM_JOINTS];
        let mut speed = 0.0;
        let n = cycles.len().max(1) as f32;
        for (motion, c) in cycles {
            let m = match c.lead {
                Lead::Left => motion.slice(c.start, c.end + 1),
                Lead::Right => motion.slice(c.start, c.end + 1).mirrored(model),
            };
            let frames = m.len();
            let skel = m.skeletons(model);
            let d = skel[frames - 1].joints[0] - skel[0].joints[0];
            speed += (d.x * d.x + d.y * d.y).sqrt() / m.duration_s() as f32;
            // Remove the heading from the root: express it relative to the direction of travel,
            // turning linearly over the cycle by the change in facing.
            let travel = d.x.atan2(-d.y);
            let turn =
                wrap(heading_of(&m.rotations[frames - 1][0]) - heading_of(&m.rotations[0][0]));
            let yaw0 = travel - 0.5 * turn;
            let yaw1 = travel + 0.5 * turn;
            for j in 0..NUM_JOINTS {
                let mut prev = None;
                let series: Vec<Vec3> = (0..frames)
                    .map(|f| {
                        let mut r = m.rotations[f][j];
                        if j == 0 {
                            let t = f as f32 / (frames - 1) as f32;
                            r = rot_z(-(yaw0 + t * wrap(yaw1 - yaw0))) * r;
                        }
                        let v = continuous_rotvec(prev, &r);
                        prev = Some(v);
                        v
                    })
                    .collect();
                // Least squares on the Fourier basis (uniform phase samples, excluding the repeated end).
                let samples = frames - 1;
                for axis in 0..3 {
                    let mut c = [0.0f32; NC];
                    for (f, v) in series.iter().take(samples).enumerate() {
                        let b = basis(f as f32 / samples as f32);
                        for k in 0..NC {
                            c[k] +=
                                v[axis] * b[k] * if k == 0 { 1.0 } else { 2.0 } / samples as f32;
                        }
                    }
                    for k in 0..NC {
                        sums[j][axis][k] += c[k] / n;
                    }
                }
            }
        }
        // Symmetrise: average with the mirror image shifted by half a cycle (which is again a
        // left-start cycle), so that left and right steps are alike and the walk goes straight.
        let mirror_of = |j: usize| match j {
            1 | 4 | 7 | 10 | 13 | 16 | 18 | 20 => j + 1,
            2 | 5 | 8 | 11 | 14 | 17 | 19 | 21 => j - 1,
            _ => j,
        };
        let sym: Vec<[[f32; NC]; 3]> = (0..NUM_JOINTS)
            .map(|j| {
                let m = &sums[mirror_of(j)];
                std::array::from_fn(|axis| {
                    let flip = if axis == 0 { 1.0 } else { -1.0 };
                    std::array::from_fn(|c| {
                        let k = c.div_ceil(2);
                        let shift = if k % 2 == 1 { -1.0 } else { 1.0 };
                        0.5 * (sums[j][axis][c] + flip * shift * m[axis][c])
                    })
                })
            })
            .collect();
        Self {
            coeffs: sym,
            num_cycles: cycles.len(),
            mean_speed_m_s: speed / n,
        }
    }

    /// The template's local rotation vector of a joint at a phase.
    pub fn rotvec(&self, joint: usize, phase: f32) -> Vec3 {
        let c = &self.coeffs[joint];
        Vec3::new(eval(&c[0], phase), eval(&c[1], phase), eval(&c[2], phase))
    }

    /// The mean (phase-averaged) rotation vector of a joint.
    pub fn mean(&self, joint: usize) -> Vec3 {
        let c = &self.coeffs[joint];
        Vec3::new(c[0][0], c[1][0], c[2][0])
    }
}
