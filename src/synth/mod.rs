//! The studio-capture simulator (`complete4d synth`): a subject from the truth body model moves
//! through a multi-camera rig synchronised with a marker system; the output is exactly what a
//! studio writes (`calib.toml`, `scans/*.ply`, `markers.c3d`, `segments.toml`) plus `truth/`.
//!
//! Scans: every camera z-buffers the posed truth mesh (so scans have the holes real scans have:
//! under the arms, between the legs, the soles), each covered pixel gives the surface point, moved
//! along the camera ray by Gaussian depth noise; points of all cameras are merged and subsampled to
//! the point budget; a fraction is replaced by outliers (uniform around the body) and floor clutter
//! (on z = 0 around the feet). Markers: the marker set's points on the truth mesh, sampled at the
//! mocap rate on the mocap clock, with jitter and runs of missing samples, written in the mocap
//! frame (`capture_from_mocap` goes into calib.toml as a real calibration would).

pub mod placement;
pub mod raster;
pub mod rig;
mod source;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::body::markers::MarkerSet;
use crate::body::model::{BodyModel, Pose, forward_kinematics, skin};
use crate::body::phenotype::Phenotype;
use crate::body::rotation::axis_angle_from_matrix;
use crate::body::truth::TruthModel;
use crate::error::{ConfigError, Error};
use crate::io::atomic::write_bytes_atomic;
use crate::io::c3d_write::{C3dMarkers, write_c3d};
use crate::io::ply::{PlyData, write_mesh, write_ply};
use crate::math::{Point3, Vec3};
use crate::motion::clip::Motion;
use crate::warnings::Warnings;
pub use rig::RigToml;
pub use source::{MotionSource, motion_endpoint, segment_chi, source_motion};

pub use crate::motion::gait::shipped_template;

/// The simulated subject's body.
#[derive(Debug, Clone)]
pub enum SynthBody {
    /// A phenotype of the truth model (Anny's exact shape space).
    Phenotype(Phenotype),
    /// A shape of the fitting model.
    Beta([f32; 8]),
}

/// What `synth` does.
#[derive(Debug, Clone)]
pub struct SynthJob {
    /// Motion.
    pub motion: MotionSource,
    /// Body.
    pub body: SynthBody,
    /// Rig (defaults when absent).
    pub rig: RigToml,
    /// Seed.
    pub seed: u64,
    /// Capture duration (s); clipped to the motion.
    pub duration_s: f64,
    /// Write markers.c3d.
    pub markers: bool,
    /// Write the truth meshes (truth/meshes/*.ply).
    pub truth_meshes: bool,
    /// Output folder.
    pub out: PathBuf,
}

/// What was written.
#[derive(Debug, Clone, Serialize)]
pub struct SynthSummary {
    /// Scanner frames.
    pub frames: usize,
    /// Points per frame (median).
    pub points_per_frame: usize,
    /// Mocap samples and markers.
    pub mocap_samples: usize,
    /// Markers.
    pub markers: usize,
    /// Missing marker samples (fraction).
    pub missing_fraction: f64,
    /// Segments written.
    pub segments: usize,
    /// Wall time (s).
    pub seconds: f64,
}

/// Places the motion in the capture volume: a heading and an offset so that the root path is
/// centred on the ring's axis.
fn place(motion: &Motion, model: &BodyModel, rng: &mut ChaCha8Rng, duration_s: f64) -> Motion {
    let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
    let rotated = motion.transformed(model, yaw, Vec3::zeros());
    let sk_a = forward_kinematics(&model.rest(&motion.beta).1, &rotated.pose_at(0.0));
    let sk_b = forward_kinematics(&model.rest(&motion.beta).1, &rotated.pose_at(duration_s));
    let mid = (sk_a.joints[0] + sk_b.joints[0]) * 0.5;
    let jitter = Vec3::new(
        rng.random_range(-0.3..0.3),
        rng.random_range(-0.3..0.3),
        0.0,
    );
    rotated.transformed(model, 0.0, Vec3::new(-mid.x, -mid.y, 0.0) + jitter)
}

fn gaps(rng: &mut ChaCha8Rng, n: usize, rate: f32, mean_len: f32) -> Vec<bool> {
    // Two-state Markov chain with the requested missing fraction and mean gap length.
    let p_end = 1.0 / mean_len;
    let p_start = if rate <= 0.0 {
        0.0
    } else {
        (rate * p_end / (1.0 - rate)).min(1.0)
    };
    let mut missing = rng.random::<f32>() < rate;
    (0..n)
        .map(|_| {
            missing = if missing {
                rng.random::<f32>() >= p_end
            } else {
                rng.random::<f32>() < p_start
            };
            !missing
        })
        .collect()
}

/// One simulated frame: scan points, their cameras, the truth vertices.
type FrameData = (Vec<[f32; 3]>, Vec<u16>, Vec<[f32; 3]>);

/// Runs the simulation.
///
/// # Errors
/// Bad sources or rig, write failures.
pub fn run(job: &SynthJob) -> Result<(SynthSummary, Warnings), Error> {
    run_with_truth(job).map(|(s, w, _)| (s, w))
}

/// The simulated subject, for in-process evaluation: the placed motion (capture frame and clock)
/// and the body it moves.
#[derive(Debug, Clone)]
pub struct SynthTruth {
    /// Motion, capture frame, time 0 = first scanner frame.
    pub motion: Motion,
    /// Rest vertices of the subject.
    pub rest: Vec<[f32; 3]>,
    /// Rest joints.
    pub joints: Vec<[f32; 3]>,
    /// Skin weights.
    pub weights: crate::body::model::SkinWeights,
}

impl SynthTruth {
    /// The truth mesh at a capture time.
    pub fn mesh_at(&self, time_s: f64) -> Vec<[f32; 3]> {
        let skel = forward_kinematics(&self.joints, &self.motion.pose_at(time_s));
        skin(&self.rest, &self.weights, &skel)
    }
}

/// Runs the simulation and also returns the truth.
///
/// # Errors
/// As [`run`].
pub fn run_with_truth(job: &SynthJob) -> Result<(SynthSummary, Warnings, SynthTruth), Error> {
    let t0 = std::time::Instant::now();
    let mut warnings = Warnings::new();
    if !(job.duration_s.is_finite() && job.duration_s > 0.0 && job.duration_s <= MAX_DURATION_S) {
        return Err(Error::Usage(format!(
            "capture duration {} s: must be in (0, {MAX_DURATION_S}] s",
            job.duration_s
        )));
    }
    job.rig.validate(Path::new("RIG.toml"))?;
    let model = BodyModel::shipped()?;
    let truth = TruthModel::shipped()?;
    let (beta, phenotype) = match &job.body {
        SynthBody::Phenotype(ph) => (model.beta_of_phenotype(ph), Some(*ph)),
        SynthBody::Beta(b) => (*b, None),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(job.seed);
    let (motion, cycles) = source_motion(&job.motion, &model, beta)?;
    let duration = job.duration_s.min(motion.duration_s());
    if duration + 1e-9 < job.duration_s {
        warnings.push(
            "synth",
            format!(
                "the motion lasts {:.3} s: capture shortened from {:.3} s",
                motion.duration_s(),
                job.duration_s
            ),
        );
    }
    let motion = place(&motion, &model, &mut rng, duration);
    let (rest_v, rest_j, skin_w) = match phenotype {
        Some(ph) => {
            let (v, j) = truth.rest(&ph);
            (v, j, truth.weights.clone())
        }
        None => {
            let (v, j) = model.rest(&beta);
            (v, j, model.weights.clone())
        }
    };
    let rig = &job.rig;
    let cams = rig.cameras();
    let rate = rig.scanner.rate_hz;
    let frames = (duration * rate).floor() as usize + 1;
    let out = &job.out;
    std::fs::create_dir_all(out).map_err(|source| crate::error::WriteError {
        path: out.clone(),
        source,
    })?;
    // Scanner frames, two threads; each frame has its own RNG (deterministic).
    let frame_data: Vec<FrameData> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..2)
            .map(|t| {
                let (motion, truth, cams, rest_v, rest_j, skin_w) =
                    (&motion, &truth, &cams, &rest_v, &rest_j, &skin_w);
                s.spawn(move || {
                    (t..frames)
                        .step_by(2)
                        .map(|f| {
                            let pose = motion.pose_at(f as f64 / rate);
                            let skel = forward_kinematics(rest_j, &pose);
                            let verts = skin(rest_v, skin_w, &skel);
                            let (pts, views) =
                                scan_frame(rig, cams, &verts, &truth.faces, job.seed, f);
                            (pts, views, verts)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut parts: Vec<_> = workers
            .into_iter()
            .map(|w| w.join().unwrap_or_default().into_iter())
            .collect();
        (0..frames).filter_map(|f| parts[f % 2].next()).collect()
    });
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
                &truth.faces,
            )?;
        }
    }
    // Markers.
    let set = MarkerSet::resolve(&rig.mocap.marker_set, Path::new("."), model.num_vertices())?;
    let set = if rig.mocap.placement_error_mm > 0.0 {
        placement::misplace(
            &set,
            &rest_v,
            &truth.faces,
            rig.mocap.placement_error_mm * 1e-3,
            job.seed,
        )
    } else {
        set
    };
    let mocap_iso =
        rig.mocap.capture_from_mocap.to_iso().map_err(|e| {
            ConfigError::format(Path::new("RIG.toml"), "mocap.capture_from_mocap", e)
        })?;
    let mrate = rig.mocap.rate_hz;
    let offset = rig.mocap.time_offset_s;
    // Mocap sample k is at capture time (k / rate) + offset (first frame k + 1); cover at least
    // [0, duration] where the clock allows (the pose is held at the ends).
    let first_k = ((-offset) * mrate).floor().max(0.0) as usize;
    let last_k = ((duration - offset) * mrate).ceil().max(0.0) as usize;
    let n_samples = last_k.saturating_sub(first_k) + 1;
    let mut truth_markers = Vec::with_capacity(n_samples * set.markers.len());
    let w = set.skin_weights(&skin_w, rest_v.len());
    let marker_rest = set.rest_positions(&rest_v);
    for k in first_k..first_k + n_samples {
        let t = k as f64 / mrate + offset;
        let skel = forward_kinematics(&rest_j, &motion.pose_at(t.clamp(0.0, duration)));
        truth_markers.extend(skin(&marker_rest, &w, &skel));
    }
    let nm = set.markers.len();
    let mut valid = vec![true; n_samples * nm];
    for j in 0..nm {
        let g = gaps(
            &mut rng,
            n_samples,
            rig.mocap.dropout_rate,
            rig.mocap.mean_gap_samples,
        );
        for k in 0..n_samples {
            valid[k * nm + j] = g[k];
        }
    }
    let jitter = Normal::new(0.0f32, rig.mocap.jitter_mm * 1e-3)
        .map_err(|e| Error::Usage(format!("mocap jitter {} mm: {e}", rig.mocap.jitter_mm)))?;
    let mocap_from_capture = mocap_iso.inverse();
    let observed: Vec<[f32; 3]> = truth_markers
        .iter()
        .map(|p| {
            let q = Point3::new(
                p[0] + jitter.sample(&mut rng),
                p[1] + jitter.sample(&mut rng),
                p[2] + jitter.sample(&mut rng),
            );
            let m = mocap_from_capture * q;
            [m.x, m.y, m.z]
        })
        .collect();
    let labels = set.labels();
    if job.markers {
        let first_frame = (first_k + 1).min(u16::MAX as usize) as u16;
        write_c3d(
            &out.join("markers.c3d"),
            &C3dMarkers {
                labels: &labels,
                positions_m: &observed,
                valid: &valid,
                rate_hz: mrate as f32,
                first_frame,
                company: "complete4d",
                software: "complete4d synth",
            },
        )?;
    }
    // calib.toml, segments.toml, truth.
    let r = rig.mocap.capture_from_mocap.rotation;
    let t = rig.mocap.capture_from_mocap.translation_m;
    let mut calib = format!(
        "# Written by complete4d synth (seed {}).\n[scanner]\nrate_hz = {rate}\nunits = \"m\"\nup_axis = \"+z\"\n",
        job.seed
    );
    if job.markers {
        let _ = write!(
            calib,
            "\n[mocap]\ncapture_from_mocap = {{ rotation = [[{}, {}, {}], [{}, {}, {}], [{}, {}, {}]], translation_m = [{}, {}, {}] }}\ntime_offset_s = {offset}\nmarker_set = \"{}\"\n",
            r[0][0],
            r[0][1],
            r[0][2],
            r[1][0],
            r[1][1],
            r[1][2],
            r[2][0],
            r[2][1],
            r[2][2],
            t[0],
            t[1],
            t[2],
            rig.mocap.marker_set
        );
    }
    write_bytes_atomic(&out.join("calib.toml"), calib.as_bytes())?;
    let mut seg = String::from("# Gait cycles of the simulated motion, capture clock.\n");
    let mut nseg = 0;
    for &(a, b) in &cycles {
        // A cycle that ends with the motion may end a rounding error after the capture (the
        // motion's length from its frame rate): it ends with the capture then.
        let b = if b > duration && b <= duration + 1e-6 {
            duration
        } else {
            b
        };
        if b <= duration && a >= 0.0 && b - a >= 0.3 {
            nseg += 1;
            let _ = write!(
                seg,
                "\n[[segment]]\nname = \"cycle_{nseg:02}\"\nstart_s = {a:.4}\nend_s = {b:.4}\n"
            );
        }
    }
    write_bytes_atomic(&out.join("segments.toml"), seg.as_bytes())?;
    let poses: Vec<serde_json::Value> = (0..frames)
        .map(|f| {
            let p: Pose = motion.pose_at(f as f64 / rate);
            serde_json::json!({
                "time_s": f as f64 / rate,
                "translation_m": [p.translation.x, p.translation.y, p.translation.z],
                "axis_angle": p.rotations.iter().map(|r| { let a = axis_angle_from_matrix(r); [a.x, a.y, a.z] }).collect::<Vec<_>>(),
            })
        })
        .collect();
    let truth_doc = serde_json::json!({
        "body": if phenotype.is_some() { "truth model (Anny phenotype)" } else { "fitting model (beta)" },
        "phenotype": phenotype.map(|p| p.values),
        "phenotype_labels": crate::body::phenotype::PHENOTYPE_LABELS,
        "beta_fitting": beta,
        "seed": job.seed,
        "rig": rig,
        "scanner_frames": poses,
        "marker_set": set.name,
        "marker_labels": labels,
        "mocap_first_sample": first_k,
        "markers_truth_capture_m": truth_markers,
        "cycles_s": cycles,
    });
    let text = serde_json::to_string(&truth_doc).map_err(|e| Error::encode("truth.json", e))?;
    write_bytes_atomic(&out.join("truth/truth.json"), text.as_bytes())?;
    let mut sorted = counts.clone();
    sorted.sort_unstable();
    let missing = valid.iter().filter(|v| !**v).count() as f64 / valid.len().max(1) as f64;
    Ok((
        SynthSummary {
            frames,
            points_per_frame: sorted.get(sorted.len() / 2).copied().unwrap_or(0),
            mocap_samples: n_samples,
            markers: nm,
            missing_fraction: missing,
            segments: nseg,
            seconds: t0.elapsed().as_secs_f64(),
        },
        warnings,
        SynthTruth {
            motion,
            rest: rest_v,
            joints: rest_j,
            weights: skin_w,
        },
    ))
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

/// The longest capture simulated (s).
pub const MAX_DURATION_S: f64 = 60.0;
