//! The simulated clothing: a skirt the scanner sees instead of the legs under it — a surface of
//! revolution hanging from the waist, its axis from the pelvis towards the middle of the knees
//! (so that it swings with the legs), flaring from the hips' width to the knees' spread. The
//! truth stays the body: the fit must find the legs inside the cloth.

use serde::{Deserialize, Serialize};

use crate::body::model::Skeleton;
use crate::math::{Point3, Vec3};

/// Clothing of the simulated subject.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ClothingSimToml {
    /// Skirt length from the waist (m; 0: no skirt).
    pub skirt_length_m: f32,
    /// How much wider the hem is than the waist (m).
    pub skirt_flare_m: f32,
}

/// Rings of the skirt mesh from waist to hem, and points around each.
const RINGS: usize = 8;
const AROUND: usize = 48;
/// The waist above the pelvis joint (m) and the cloth's clearance over the hips (m).
const WAIST_ABOVE_PELVIS_M: f32 = 0.06;
const CLEARANCE_M: f32 = 0.06;

// Joint indices of the body model.
const PELVIS: usize = 0;
const LEFT_HIP: usize = 1;
const RIGHT_HIP: usize = 2;
const LEFT_KNEE: usize = 4;
const RIGHT_KNEE: usize = 5;

/// The skirt's vertices and outward-wound faces for a posed skeleton (z up), or `None` without
/// a skirt.
pub fn skirt(c: &ClothingSimToml, skel: &Skeleton) -> Option<(Vec<Point3>, Vec<[u32; 3]>)> {
    if c.skirt_length_m <= 0.0 {
        return None;
    }
    let j = &skel.joints;
    let pelvis = j[PELVIS];
    let knees = 0.5 * (j[LEFT_KNEE] + j[RIGHT_KNEE]);
    // The axis: pelvis to the knees' middle, the skirt's height measured along z.
    let axis = knees - pelvis;
    let drop = (-axis.z).max(0.1);
    let top_r = 0.5 * (j[LEFT_HIP] - j[RIGHT_HIP]).norm() + CLEARANCE_M + 0.05;
    let knee_r = 0.5 * (j[LEFT_KNEE] - j[RIGHT_KNEE]).norm() + CLEARANCE_M + 0.05;
    let hem_r = (top_r + c.skirt_flare_m).max(knee_r);
    let mut verts = Vec::with_capacity((RINGS + 1) * AROUND);
    for i in 0..=RINGS {
        let t = i as f32 / RINGS as f32;
        let below = t * c.skirt_length_m - WAIST_ABOVE_PELVIS_M;
        let centre = pelvis + axis * (below / drop);
        let centre = Vec3::new(centre.x, centre.y, pelvis.z - below);
        let r = top_r + t * (hem_r - top_r);
        for a in 0..AROUND {
            let th = std::f32::consts::TAU * a as f32 / AROUND as f32;
            verts.push(Point3::from(
                centre + r * Vec3::new(th.cos(), th.sin(), 0.0),
            ));
        }
    }
    let at = |i: usize, a: usize| (i * AROUND + a % AROUND) as u32;
    let mut faces = Vec::with_capacity(2 * RINGS * AROUND);
    for i in 0..RINGS {
        for a in 0..AROUND {
            let (p, down, next, both) = (at(i, a), at(i + 1, a), at(i, a + 1), at(i + 1, a + 1));
            faces.push([p, down, next]);
            faces.push([next, down, both]);
        }
    }
    Some((verts, faces))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::model::{BodyModel, NUM_JOINTS, Pose, forward_kinematics};
    use crate::math::Mat3;

    #[test]
    fn the_skirt_hangs_from_the_waist_around_the_legs_facing_out() {
        let model = BodyModel::shipped().unwrap();
        let (_, rest_j) = model.rest(&[0.0; 8]);
        let pose = Pose {
            rotations: [Mat3::identity(); NUM_JOINTS],
            translation: Vec3::zeros(),
        };
        let skel = forward_kinematics(&rest_j, &pose);
        let c = ClothingSimToml {
            skirt_length_m: 0.5,
            skirt_flare_m: 0.1,
        };
        let (v, f) = skirt(&c, &skel).unwrap();
        assert_eq!(v.len(), (RINGS + 1) * AROUND);
        let pelvis = skel.joints[PELVIS];
        let (lo, hi) = v
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.z), b.max(p.z)));
        assert!(
            (hi - pelvis.z - WAIST_ABOVE_PELVIS_M).abs() < 1e-4 && (hi - lo - 0.5).abs() < 1e-4
        );
        // Every face's normal points away from the axis (outward).
        for t in &f {
            let [a, b, cc] = t.map(|i| v[i as usize]);
            let n = (b - a).cross(&(cc - a));
            let mid = (a.coords + b.coords + cc.coords) / 3.0;
            let radial = Vec3::new(mid.x - pelvis.x, mid.y - pelvis.y, 0.0);
            assert!(n.dot(&radial) > 0.0);
        }
        // Wider than the hips: the legs are inside it.
        let hips = (skel.joints[LEFT_HIP] - skel.joints[RIGHT_HIP]).norm();
        assert!(
            v.iter()
                .all(|p| (p.x - pelvis.x).hypot(p.y - pelvis.y) > 0.5 * hips + 0.05)
        );
        assert!(skirt(&ClothingSimToml::default(), &skel).is_none());
    }
}
