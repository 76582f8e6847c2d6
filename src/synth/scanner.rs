//! The simulated scanner: each frame's body seen by the rig's cameras (z-buffer visibility),
//! with depth noise, a point budget, outliers and floor clutter, written as PLY files.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::clothing::skirt;
use super::{RigToml, SynthJob, raster, rig};
use crate::body::model::{SkinWeights, forward_kinematics, skin};
use crate::error::Error;
use crate::io::ply::{PlyData, write_mesh, write_ply};
use crate::math::{Point3, Vec3};
use crate::motion::clip::Motion;

/// The simulated body: its motion, rest mesh and joints, skinning and faces.
pub(super) struct Body<'a> {
    pub(super) motion: &'a Motion,
    pub(super) rest_v: &'a [[f32; 3]],
    pub(super) rest_j: &'a [[f32; 3]],
    pub(super) weights: &'a SkinWeights,
    pub(super) faces: &'a [[u32; 3]],
}

/// One simulated frame: scan points, their cameras, the truth vertices.
type FrameData = (Vec<[f32; 3]>, Vec<u16>, Vec<[f32; 3]>);

/// Simulates and writes `frames` scanner frames (`scans/`, and `truth/meshes/` when asked);
/// returns each frame's point count.
pub(super) fn write_scans(job: &SynthJob, body: &Body, frames: usize) -> Result<Vec<usize>, Error> {
    let rig = &job.rig;
    let cams = rig.cameras();
    let rate = rig.scanner.rate_hz;
    let out = &job.out;
    // Scanner frames, two threads; each frame has its own RNG (deterministic).
    let frame_data: Vec<FrameData> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..2)
            .map(|t| {
                let (motion, faces, cams, rest_v, rest_j, skin_w) = (
                    body.motion,
                    body.faces,
                    &cams,
                    body.rest_v,
                    body.rest_j,
                    body.weights,
                );
                s.spawn(move || {
                    (t..frames)
                        .step_by(2)
                        .map(|f| {
                            let pose = motion.pose_at(f as f64 / rate);
                            let skel = forward_kinematics(rest_j, &pose);
                            let verts = skin(rest_v, skin_w, &skel);
                            let (pts, views) = match skirt(&rig.clothing, &skel) {
                                None => scan_frame(rig, cams, &verts, faces, job.seed, f),
                                Some((sv, sf)) => {
                                    let (all, all_f) = dressed(&verts, faces, &sv, &sf);
                                    scan_frame(rig, cams, &all, &all_f, job.seed, f)
                                }
                            };
                            (pts, views, verts)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut parts = Vec::new();
        for w in workers {
            parts.push(w.join().map_err(|_| Error::Worker("scan"))?.into_iter());
        }
        Ok::<Vec<FrameData>, Error>((0..frames).filter_map(|f| parts[f % 2].next()).collect())
    })?;
    if frame_data.len() != frames {
        return Err(Error::Worker("scan"));
    }
    let palette = |v: u16| -> [u8; 3] {
        let h = (v as f32 * 0.618_034).fract();
        let x =
            |o: f32| ((((h + o) * std::f32::consts::TAU).sin() * 0.5 + 0.5) * 200.0 + 40.0) as u8;
        [x(0.0), x(0.33), x(0.66)]
    };
    let mut counts = Vec::with_capacity(frames);
    for (f, (pts, views, verts)) in frame_data.iter().enumerate() {
        counts.push(pts.len());
        let colors = views.iter().map(|v| palette(*v)).collect();
        write_ply(
            &out.join(format!("scans/frame_{f:05}.ply")),
            &PlyData {
                points: pts.clone(),
                colors: Some(colors),
                ..Default::default()
            },
        )?;
        if job.truth_meshes {
            write_mesh(
                &out.join(format!("truth/meshes/frame_{f:05}.ply")),
                verts,
                body.faces,
            )?;
        }
    }
    Ok(counts)
}

/// The body's mesh with a garment's appended (the scanner sees whichever is nearer).
fn dressed(
    verts: &[[f32; 3]],
    faces: &[[u32; 3]],
    cloth: &[Point3],
    cloth_faces: &[[u32; 3]],
) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let n = verts.len() as u32;
    let mut v = verts.to_vec();
    v.extend(cloth.iter().map(|p| [p.x, p.y, p.z]));
    let mut f = faces.to_vec();
    f.extend(cloth_faces.iter().map(|t| t.map(|i| i + n)));
    (v, f)
}

/// One scan frame: points (m, capture frame) and the camera of each point (the last index is used
/// for outliers and clutter).
pub fn scan_frame(
    rig: &RigToml,
    cams: &[rig::Camera],
    verts: &[[f32; 3]],
    faces: &[[u32; 3]],
    seed: u64,
    frame: usize,
) -> (Vec<[f32; 3]>, Vec<u16>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5CA7 ^ ((frame as u64) << 24));
    let pts: Vec<Point3> = verts
        .iter()
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect();
    let sigma = rig.scanner.depth_noise_mm * 1e-3;
    let noise = Normal::new(0.0f32, sigma.max(1e-9)).ok();
    let mut all: Vec<([f32; 3], u16)> = Vec::new();
    for (ci, cam) in cams.iter().enumerate() {
        for s in raster::visible_points(cam, &pts, faces) {
            let d = if sigma > 0.0 {
                noise.map_or(0.0, |n| n.sample(&mut rng))
            } else {
                0.0
            };
            let p = s.point + s.ray * d;
            all.push(([p.x, p.y, p.z], ci as u16));
        }
    }
    let budget = if rig.scanner.points_per_frame == 0 {
        all.len()
    } else {
        rig.scanner.points_per_frame.min(all.len())
    };
    let keep = rand::seq::index::sample(&mut rng, all.len(), budget).into_vec();
    let mut keep = keep;
    keep.sort_unstable();
    let mut points: Vec<[f32; 3]> = keep.iter().map(|&i| all[i].0).collect();
    let mut views: Vec<u16> = keep.iter().map(|&i| all[i].1).collect();
    // Outliers and floor clutter replace some of the points.
    let (lo, hi) = pts.iter().fold(
        (Vec3::repeat(f32::MAX), Vec3::repeat(f32::MIN)),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    );
    let n = points.len();
    let n_out = (rig.scanner.outlier_rate * n as f32).round() as usize;
    let n_floor = (rig.scanner.floor_clutter_rate * n as f32).round() as usize;
    let extra = cams.len() as u16;
    for k in 0..(n_out + n_floor).min(n) {
        let i = rng.random_range(0..n);
        let p = if k < n_out {
            let m = Vec3::repeat(0.5);
            let a = lo - m;
            let b = hi + m;
            [
                rng.random_range(a.x..b.x),
                rng.random_range(a.y..b.y),
                rng.random_range(a.z.max(0.0)..b.z),
            ]
        } else {
            let c = (lo + hi) * 0.5;
            let r = 0.6 * rng.random::<f32>().sqrt();
            let a = rng.random_range(0.0..std::f32::consts::TAU);
            [c.x + r * a.cos(), c.y + r * a.sin(), 0.0]
        };
        points[i] = p;
        views[i] = extra;
    }
    (points, views)
}
