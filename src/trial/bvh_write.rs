//! BVH output of a body-model motion, for animation tools (Blender, MotionBuilder, Maya).
//!
//! The joints take MotionBuilder names (`Hips`, `LeftUpLeg`, …, the family the BVH import reads),
//! the rest pose is the body model's for the given shape (its A-pose: every channel zero), units
//! are centimetres, axes Y up. The root has six channels (`Xposition Yposition Zposition Zrotation
//! Xrotation Yrotation`, absolute position, zero OFFSET), every other joint three (`Zrotation
//! Xrotation Yrotation`, so `R = R_z R_x R_y`); a joint without children ends in an End Site.

use std::fmt::Write as _;

use crate::body::model::Pose;
use crate::math::{Mat3, Vec3};

/// Centimetres per metre.
pub const BVH_UNITS_PER_M: f32 = 100.0;

/// A skeleton and its motion to write.
#[derive(Debug, Clone)]
pub struct BvhMotion<'a> {
    /// Joint names.
    pub names: &'a [&'a str],
    /// Parent of each joint (parents before children).
    pub parents: &'a [Option<usize>],
    /// Rest joint positions (m, the data's frame).
    pub joints: &'a [[f32; 3]],
    /// One pose per frame (local rotations; root translation relative to the rest root).
    pub poses: &'a [Pose],
    /// Seconds per frame.
    pub frame_time_s: f64,
    /// Rotation taking the data's frame to BVH's (Y up).
    pub to_bvh: Mat3,
}

/// Euler angles (degrees) with `R = R_z(z) R_x(x) R_y(y)`, as (z, x, y).
pub fn euler_zxy_deg(r: &Mat3) -> [f32; 3] {
    let x = r[(2, 1)].clamp(-1.0, 1.0).asin();
    let (z, y) = if x.cos().abs() > 1e-6 {
        ((-r[(0, 1)]).atan2(r[(1, 1)]), (-r[(2, 0)]).atan2(r[(2, 2)]))
    } else {
        // Gimbal lock: the z and y rotations share an axis; put it all in z.
        (r[(1, 0)].atan2(r[(0, 0)]), 0.0)
    };
    [z.to_degrees(), x.to_degrees(), y.to_degrees()]
}

/// Joints in depth-first order from the roots.
fn depth_first(parents: &[Option<usize>]) -> Vec<usize> {
    fn visit(j: usize, parents: &[Option<usize>], out: &mut Vec<usize>) {
        out.push(j);
        for c in 0..parents.len() {
            if parents[c] == Some(j) {
                visit(c, parents, out);
            }
        }
    }
    let mut out = Vec::new();
    for r in (0..parents.len()).filter(|&j| parents[j].is_none()) {
        visit(r, parents, &mut out);
    }
    out
}

/// The BVH text.
///
/// # Errors
/// A message when the inputs disagree in length, there is no frame, or the frame time is not
/// positive.
pub fn encode_bvh(m: &BvhMotion) -> Result<String, String> {
    let n = m.joints.len();
    if m.names.len() != n || m.parents.len() != n {
        return Err("joints, names and parents differ in length".into());
    }
    if m.poses.is_empty() {
        return Err("no frames to write".into());
    }
    if !(m.frame_time_s.is_finite() && m.frame_time_s > 0.0) {
        return Err(format!("frame time {} s must be positive", m.frame_time_s));
    }
    let s = BVH_UNITS_PER_M;
    let c = m.to_bvh;
    let rest = |j: usize| Vec3::from(m.joints[j]);
    let order = depth_first(m.parents);
    let mut text = String::from("HIERARCHY\n");
    // Depth of each joint for indentation and closing braces.
    let depth = |mut j: usize| {
        let mut d = 0;
        while let Some(p) = m.parents[j] {
            d += 1;
            j = p;
        }
        d
    };
    let mut open: Vec<usize> = Vec::new();
    for &j in &order {
        while open.last().is_some_and(|&o| Some(o) != m.parents[j]) {
            let o = open.pop().unwrap_or(0);
            let _ = writeln!(text, "{}}}", "  ".repeat(depth(o)));
        }
        let ind = "  ".repeat(depth(j));
        match m.parents[j] {
            None => {
                let _ = writeln!(text, "ROOT {}\n{ind}{{", m.names[j]);
                let _ = writeln!(text, "{ind}  OFFSET 0.000000 0.000000 0.000000");
                let _ = writeln!(
                    text,
                    "{ind}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
                );
            }
            Some(p) => {
                let o = c * (rest(j) - rest(p)) * s;
                let _ = writeln!(text, "{ind}JOINT {}\n{ind}{{", m.names[j]);
                let _ = writeln!(text, "{ind}  OFFSET {:.6} {:.6} {:.6}", o.x, o.y, o.z);
                let _ = writeln!(text, "{ind}  CHANNELS 3 Zrotation Xrotation Yrotation");
            }
        }
        let leaf = !m.parents.contains(&Some(j));
        if leaf {
            // The end site continues the bone by a third of its length.
            let e = m.parents[j].map_or(Vec3::zeros(), |p| (rest(j) - rest(p)) / 3.0);
            let e = c * e * s;
            let _ = writeln!(
                text,
                "{ind}  End Site\n{ind}  {{\n{ind}    OFFSET {:.6} {:.6} {:.6}\n{ind}  }}",
                e.x, e.y, e.z
            );
        }
        open.push(j);
    }
    while let Some(o) = open.pop() {
        let _ = writeln!(text, "{}}}", "  ".repeat(depth(o)));
    }
    let _ = writeln!(
        text,
        "MOTION\nFrames: {}\nFrame Time: {:.8}",
        m.poses.len(),
        m.frame_time_s
    );
    for p in m.poses {
        let mut row: Vec<String> = Vec::with_capacity(3 + 3 * n);
        for &j in &order {
            if m.parents[j].is_none() {
                let q = c * (rest(j) + p.translation) * s;
                row.extend([q.x, q.y, q.z].iter().map(|v| format!("{v:.4}")));
            }
            let e = euler_zxy_deg(&(c * p.rotations[j] * c.transpose()));
            row.extend(e.iter().map(|v| format!("{v:.4}")));
        }
        text.push_str(&row.join(" "));
        text.push('\n');
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::na;

    #[test]
    fn euler_zxy_round_trips() {
        for (a, b, g) in [
            (0.3f32, -0.4f32, 1.1f32),
            (-2.0, 0.2, -0.7),
            (0.0, 0.0, 0.0),
        ] {
            let r = *(na::Rotation3::from_axis_angle(&Vec3::z_axis(), a)
                * na::Rotation3::from_axis_angle(&Vec3::x_axis(), b)
                * na::Rotation3::from_axis_angle(&Vec3::y_axis(), g))
            .matrix();
            let [z, x, y] = euler_zxy_deg(&r);
            let back = *(na::Rotation3::from_axis_angle(&Vec3::z_axis(), z.to_radians())
                * na::Rotation3::from_axis_angle(&Vec3::x_axis(), x.to_radians())
                * na::Rotation3::from_axis_angle(&Vec3::y_axis(), y.to_radians()))
            .matrix();
            assert!((back - r).norm() < 1e-5, "{a} {b} {g}");
        }
    }
}
