//! Points on the body surface: the closest surface point to a point and the first surface hit of
//! a ray, as a triangle (vertex indices in the face's order, so the cross product of its edges is
//! the outward normal) and barycentric weights. Marker sets are made of such points.

use crate::math::Vec3;

/// A point of a triangle of the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// Face index.
    pub face: usize,
    /// The face's vertices.
    pub vertices: [u32; 3],
    /// Barycentric weights (≥ 0, sum 1).
    pub weights: [f32; 3],
    /// The point.
    pub point: Vec3,
    /// The face's unit outward normal.
    pub normal: Vec3,
}

fn corners(verts: &[[f32; 3]], f: &[u32; 3]) -> [Vec3; 3] {
    f.map(|v| Vec3::from(verts[v as usize]))
}

fn unit_normal(c: &[Vec3; 3]) -> Vec3 {
    let n = (c[1] - c[0]).cross(&(c[2] - c[0]));
    if n.norm() > 0.0 {
        n.normalize()
    } else {
        Vec3::zeros()
    }
}

/// Barycentric weights of the point of triangle `c` closest to `p` (Ericson, Real-Time Collision
/// Detection §5.1.5).
fn closest_on_triangle(p: &Vec3, c: &[Vec3; 3]) -> [f32; 3] {
    let (a, b, cc) = (c[0], c[1], c[2]);
    let (ab, ac, ap) = (b - a, cc - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - cc;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    [1.0 - v - w, v, w]
}

fn point_of(verts: &[[f32; 3]], faces: &[[u32; 3]], face: usize, w: [f32; 3]) -> SurfacePoint {
    let c = corners(verts, &faces[face]);
    SurfacePoint {
        face,
        vertices: faces[face],
        weights: w,
        point: c[0] * w[0] + c[1] * w[1] + c[2] * w[2],
        normal: unit_normal(&c),
    }
}

/// The surface point closest to `p` among the faces `keep` accepts (`None` when it accepts none).
pub fn closest_point(
    verts: &[[f32; 3]],
    faces: &[[u32; 3]],
    p: &Vec3,
    keep: impl Fn(usize) -> bool,
) -> Option<SurfacePoint> {
    let mut best: Option<(f32, usize, [f32; 3])> = None;
    for (i, f) in faces.iter().enumerate() {
        if !keep(i) {
            continue;
        }
        let c = corners(verts, f);
        let w = closest_on_triangle(p, &c);
        let q = c[0] * w[0] + c[1] * w[1] + c[2] * w[2];
        let d = (q - p).norm_squared();
        if best.is_none_or(|(bd, _, _)| d < bd) {
            best = Some((d, i, w));
        }
    }
    best.map(|(_, i, w)| point_of(verts, faces, i, w))
}

/// The first surface point hit by the ray from `origin` along `dir` (Möller–Trumbore), if any.
pub fn ray_hit(
    verts: &[[f32; 3]],
    faces: &[[u32; 3]],
    origin: &Vec3,
    dir: &Vec3,
) -> Option<SurfacePoint> {
    let d = dir.normalize();
    let mut best: Option<(f32, usize, [f32; 3])> = None;
    for (i, f) in faces.iter().enumerate() {
        let c = corners(verts, f);
        let (e1, e2) = (c[1] - c[0], c[2] - c[0]);
        let h = d.cross(&e2);
        let a = e1.dot(&h);
        if a.abs() < 1e-12 {
            continue;
        }
        let s = origin - c[0];
        let u = s.dot(&h) / a;
        if !(0.0..=1.0).contains(&u) {
            continue;
        }
        let q = s.cross(&e1);
        let v = d.dot(&q) / a;
        if v < 0.0 || u + v > 1.0 {
            continue;
        }
        let t = e2.dot(&q) / a;
        if t > 1e-6 && best.is_none_or(|(bt, _, _)| t < bt) {
            best = Some((t, i, [1.0 - u - v, u, v]));
        }
    }
    best.map(|(_, i, w)| point_of(verts, faces, i, w))
}

/// Vertices whose incident faces are searched for a point's closest surface point: the surface
/// point nearest a point lies on a face of one of its nearest vertices on a mesh of even
/// triangles.
const SURFACE_NEIGHBOURS: usize = 8;

/// Each point's distance to the surface of the mesh (`verts`, `faces`): the closest point on the
/// faces incident to its [`SURFACE_NEIGHBOURS`] nearest vertices. Never more than the distance to
/// the nearest vertex; empty for a mesh without vertices.
pub fn surface_distances(points: &[[f32; 3]], verts: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<f32> {
    use kiddo::{ImmutableKdTree, SquaredEuclidean};
    if verts.is_empty() {
        return Vec::new();
    }
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(verts) else {
        return Vec::new();
    };
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); verts.len()];
    for (i, f) in faces.iter().enumerate() {
        for &v in f {
            if let Some(list) = incident.get_mut(v as usize) {
                list.push(i as u32);
            }
        }
    }
    let k = std::num::NonZero::new(SURFACE_NEIGHBOURS.min(verts.len()))
        .unwrap_or(std::num::NonZero::<usize>::MIN);
    points
        .iter()
        .map(|p| {
            let near = tree
                .query(p)
                .nearest_n::<SquaredEuclidean<f32>>(k)
                .execute();
            let q = Vec3::from(*p);
            let mut best = near.first().map_or(f32::INFINITY, |n| n.distance);
            for n in &near {
                for &fi in &incident[n.item as usize] {
                    let c = corners(verts, &faces[fi as usize]);
                    let w = closest_on_triangle(&q, &c);
                    let d = (c[0] * w[0] + c[1] * w[1] + c[2] * w[2] - q).norm_squared();
                    best = best.min(d);
                }
            }
            best.sqrt()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube, outward-wound.
    fn cube() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let v: Vec<[f32; 3]> = (0..8)
            .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
            .collect();
        let quads = [
            [0, 2, 3, 1], // z = 0, normal −z
            [4, 5, 7, 6], // z = 1, +z
            [0, 1, 5, 4], // y = 0, −y
            [2, 6, 7, 3], // y = 1, +y
            [0, 4, 6, 2], // x = 0, −x
            [1, 3, 7, 5], // x = 1, +x
        ];
        let f = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        (v, f)
    }

    #[test]
    fn closest_point_and_ray_hit_find_the_right_face_with_an_outward_normal() {
        let (v, f) = cube();
        let p = closest_point(&v, &f, &Vec3::new(0.3, 0.6, 1.4), |_| true).unwrap();
        assert!((p.point - Vec3::new(0.3, 0.6, 1.0)).norm() < 1e-6);
        assert!((p.normal - Vec3::z()).norm() < 1e-6);
        assert!((p.weights.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        // A point outside an edge goes to the edge.
        let e = closest_point(&v, &f, &Vec3::new(1.5, 0.5, 1.5), |_| true).unwrap();
        assert!((e.point - Vec3::new(1.0, 0.5, 1.0)).norm() < 1e-6);
        // From inside, a ray along +x leaves through x = 1.
        let h = ray_hit(&v, &f, &Vec3::new(0.5, 0.4, 0.3), &Vec3::x()).unwrap();
        assert!((h.point - Vec3::new(1.0, 0.4, 0.3)).norm() < 1e-6);
        assert!((h.normal - Vec3::x()).norm() < 1e-6);
        assert!(ray_hit(&v, &f, &Vec3::new(2.0, 0.5, 0.5), &Vec3::x()).is_none());
        assert!(closest_point(&v, &f, &Vec3::zeros(), |_| false).is_none());
    }

    #[test]
    fn surface_distances_are_to_the_faces_not_the_vertices() {
        let (v, f) = cube();
        let pts = [
            [0.5, 0.5, 1.2],
            [1.5, 0.5, 1.5],
            [0.5, 0.5, 0.9],
            [2.0, 2.0, 2.0],
        ];
        let d = surface_distances(&pts, &v, &f);
        // Above a face's middle: 0.2 (the nearest vertex is 0.81 away); past an edge: to the
        // edge; inside, 0.1 below the top; beyond a corner: to the corner.
        let want = [0.2, 0.5f32.hypot(0.5), 0.1, 3f32.sqrt()];
        for (got, want) in d.iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{d:?}");
        }
        assert!(surface_distances(&pts, &[], &f).is_empty());
    }
}
