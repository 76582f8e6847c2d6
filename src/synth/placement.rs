//! A simulated subject's own marker placement: each marker's skin point moved over the surface
//! from where its set puts it, by a seeded random tangential displacement (normal per tangent
//! axis), and put back on the mesh; the distance off the skin is kept. Real labs place markers by
//! hand, so their markers are never exactly where a set's rule says; the capture's calib still
//! names the set, as a lab's would.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::body::markers::MarkerSet;
use crate::body::surface::closest_point;
use crate::math::Vec3;

/// `set` with every marker moved by a tangential displacement of standard deviation `sigma_m`
/// per axis on the mesh (`rest`, `faces`); seeded by `seed`, so a capture is reproducible.
pub fn misplace(
    set: &MarkerSet,
    rest: &[[f32; 3]],
    faces: &[[u32; 3]],
    sigma_m: f32,
    seed: u64,
) -> MarkerSet {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x91AC_E5E7);
    let mut out = set.clone();
    for m in &mut out.markers {
        let (p, n) = m.skin_point(rest);
        let (g1, g2): (f32, f32) = (
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        );
        if n == Vec3::zeros() {
            continue;
        }
        // Any unit vector across the normal, then the second tangent.
        let seed_axis = if n.x.abs() < 0.9 {
            Vec3::x()
        } else {
            Vec3::y()
        };
        let t1 = n.cross(&seed_axis).normalize();
        let t2 = n.cross(&t1);
        let q = p + (t1 * g1 + t2 * g2) * sigma_m;
        if let Some(s) = closest_point(rest, faces, &q, |_| true) {
            m.vertices = s.vertices;
            m.weights = s.weights;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyModel;

    #[test]
    fn markers_move_over_the_skin_by_about_the_asked_spread() {
        let model = BodyModel::shipped().unwrap();
        let set = MarkerSet::resolve(
            "plugin_gait",
            std::path::Path::new("."),
            model.num_vertices(),
        )
        .unwrap();
        let rest = &model.v_template;
        let moved = misplace(&set, rest, &model.faces, 0.015, 3);
        let (a, b) = (set.rest_positions(rest), moved.rest_positions(rest));
        let d: Vec<f32> = a
            .iter()
            .zip(&b)
            .map(|(p, q)| (Vec3::from(*p) - Vec3::from(*q)).norm())
            .collect();
        // A 2D normal of σ per axis: mean length σ·√(π/2) ≈ 18.8 mm for σ = 15 mm.
        let mean = d.iter().sum::<f32>() / d.len() as f32;
        assert!((0.012..0.026).contains(&mean), "mean displacement {mean} m");
        assert!(d.iter().all(|x| *x < 0.08), "{d:?}");
        // Offsets and labels kept; the same seed gives the same placement, another seed another.
        for (m, o) in set.markers.iter().zip(&moved.markers) {
            assert_eq!((&m.label, m.offset_m), (&o.label, o.offset_m));
        }
        assert_eq!(
            misplace(&set, rest, &model.faces, 0.015, 3).rest_positions(rest),
            b
        );
        assert_ne!(
            misplace(&set, rest, &model.faces, 0.015, 4).rest_positions(rest),
            b
        );
    }
}
