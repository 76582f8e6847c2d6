//! The arm styles of the generator (swing, carrying on the head or in front, a handrail): the
//! arm joints' rotations per frame, about the rest skeleton's own elbow axes.

use crate::body::model::{BodyModel, NUM_JOINTS};
use crate::math::Vec3;
use crate::motion::gait::{GaitTemplate, rv};
use crate::motion::gait_params::ArmStyle;

/// Rest-skeleton axes the arm styles rotate about.
pub(crate) struct ArmAxes {
    /// Elbow flexion axis per side (left, right), in rest world axes.
    pub(crate) elbow: [Vec3; 2],
}

impl ArmAxes {
    pub(crate) fn of(model: &BodyModel, beta: &[f32; 8]) -> Self {
        let (_, j) = model.rest(beta);
        let v = |i: usize| Vec3::from(j[i]);
        let axis = |s: usize, e: usize, w: usize, sign: f32| {
            (v(e) - v(s)).cross(&(v(w) - v(e))).normalize() * sign
        };
        Self {
            elbow: [axis(16, 18, 20, 1.0), axis(17, 19, 21, -1.0)],
        }
    }
}

/// Sets the arm joints of one frame's rotation vectors `r` for the style.
pub(crate) fn apply_arms(
    r: &mut [Vec3; NUM_JOINTS],
    style: ArmStyle,
    template: &GaitTemplate,
    axes: &ArmAxes,
) {
    let hold = |r: &mut [Vec3; NUM_JOINTS], j: usize, v: Vec3| r[j] = v;
    match style {
        ArmStyle::Swing(a) => {
            for j in [13usize, 14, 16, 17, 18, 19, 20, 21] {
                let m = template.mean(j);
                r[j] = m + (r[j] - m) * a;
            }
        }
        ArmStyle::CarryHead => {
            // Upper arms raised in the frontal plane, elbows bent so the hands meet above the head.
            hold(r, 16, rv(0.0, -125.0, 0.0));
            hold(r, 17, rv(0.0, 125.0, 0.0));
            r[18] = axes.elbow[0] * 60f32.to_radians();
            r[19] = axes.elbow[1] * 60f32.to_radians();
            r[13] = rv(0.0, -10.0, 0.0);
            r[14] = rv(0.0, 10.0, 0.0);
        }
        ArmStyle::CarryFront => {
            hold(r, 16, rv(-30.0, 25.0, 0.0));
            hold(r, 17, rv(-30.0, -25.0, 0.0));
            r[18] = axes.elbow[0] * 45f32.to_radians();
            r[19] = axes.elbow[1] * 45f32.to_radians();
        }
        ArmStyle::HandrailLeft => {
            hold(r, 16, rv(-15.0, -20.0, 0.0));
            r[18] = axes.elbow[0] * 20f32.to_radians();
        }
        ArmStyle::HandrailRight => {
            hold(r, 17, rv(-15.0, 20.0, 0.0));
            r[19] = axes.elbow[1] * 20f32.to_radians();
        }
    }
}
