//! Visibility by z-buffering: which surface points of a posed mesh each camera sees, one per pixel
//! (the nearest front-facing triangle through the pixel centre), with perspective-correct
//! barycentric coordinates.

use crate::math::{Point3, Vec3};
use crate::synth::rig::Camera;

/// A surface point seen by a camera.
#[derive(Debug, Clone, Copy)]
pub struct Seen {
    /// The point on the surface (m).
    pub point: Point3,
    /// Unit direction from the camera to the point.
    pub ray: Vec3,
}

/// All surface points a camera sees (one per covered pixel).
pub fn visible_points(cam: &Camera, verts: &[Point3], faces: &[[u32; 3]]) -> Vec<Seen> {
    let [w, h] = cam.size;
    let proj: Vec<Option<[f32; 3]>> = verts.iter().map(|p| cam.project(p)).collect();
    let mut depth = vec![f32::INFINITY; w * h];
    let mut hit = vec![(u32::MAX, [0f32; 3]); w * h];
    for (ti, f) in faces.iter().enumerate() {
        let [a, b, c] = f.map(|i| i as usize);
        let (Some(pa), Some(pb), Some(pc)) = (proj[a], proj[b], proj[c]) else {
            continue;
        };
        // Front-facing only (counter-clockwise triangles, normals outwards).
        let n = (verts[b] - verts[a]).cross(&(verts[c] - verts[a]));
        if n.dot(&(verts[a] - cam.center)) >= 0.0 {
            continue;
        }
        let area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        let (x0, x1) = (pa[0].min(pb[0]).min(pc[0]), pa[0].max(pb[0]).max(pc[0]));
        let (y0, y1) = (pa[1].min(pb[1]).min(pc[1]), pa[1].max(pb[1]).max(pc[1]));
        let (ix0, ix1) = (
            (x0 - 0.5).ceil().max(0.0) as usize,
            ((x1 - 0.5).floor().min(w as f32 - 1.0)).max(-1.0),
        );
        let (iy0, iy1) = (
            (y0 - 0.5).ceil().max(0.0) as usize,
            ((y1 - 0.5).floor().min(h as f32 - 1.0)).max(-1.0),
        );
        if ix1 < 0.0 || iy1 < 0.0 {
            continue;
        }
        for py in iy0..=iy1 as usize {
            for px in ix0..=ix1 as usize {
                let (x, y) = (px as f32 + 0.5, py as f32 + 0.5);
                let w0 = ((pb[0] - x) * (pc[1] - y) - (pb[1] - y) * (pc[0] - x)) / area;
                let w1 = ((pc[0] - x) * (pa[1] - y) - (pc[1] - y) * (pa[0] - x)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let inv = w0 / pa[2] + w1 / pb[2] + w2 / pc[2];
                let z = 1.0 / inv;
                let k = py * w + px;
                if z < depth[k] {
                    depth[k] = z;
                    hit[k] = (ti as u32, [w0 / pa[2] * z, w1 / pb[2] * z, w2 / pc[2] * z]);
                }
            }
        }
    }
    hit.iter()
        .filter(|(t, _)| *t != u32::MAX)
        .map(|&(t, bary)| {
            let f = faces[t as usize];
            let p = Point3::from(
                verts[f[0] as usize].coords * bary[0]
                    + verts[f[1] as usize].coords * bary[1]
                    + verts[f[2] as usize].coords * bary[2],
            );
            Seen {
                point: p,
                ray: (p - cam.center).normalize(),
            }
        })
        .collect()
}
