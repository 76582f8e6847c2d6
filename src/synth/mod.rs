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

pub(crate) mod clothing;
mod files;
mod mocap;
pub(crate) mod placement;
pub(crate) mod raster;
pub(crate) mod rig;
mod scanner;
mod source;

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::body::model::{BodyModel, forward_kinematics, skin};
use crate::body::phenotype::Phenotype;
use crate::body::truth::TruthModel;
use crate::error::Error;
use crate::math::Vec3;
use crate::motion::clip::Motion;
use crate::warnings::Warnings;
pub use rig::RigToml;
pub use scanner::scan_frame;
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

/// The motion moved vertically so that the subject's own mesh stands on the floor: the 10th
/// percentile over the capture's frames (at 50 Hz) of its lowest vertex at z = 0. The motion is
/// made for the fitting model's body; a truth-model subject's feet sit higher or lower on it.
fn on_floor(
    mut motion: Motion,
    rest_v: &[[f32; 3]],
    rest_j: &[[f32; 3]],
    weights: &crate::body::model::SkinWeights,
    duration_s: f64,
) -> Motion {
    let n = (duration_s * 50.0).floor() as usize + 1;
    let mut lows: Vec<f32> = (0..n)
        .map(|k| {
            let skel = forward_kinematics(rest_j, &motion.pose_at(k as f64 / 50.0));
            skin(rest_v, weights, &skel)
                .iter()
                .map(|p| p[2])
                .fold(f32::MAX, f32::min)
        })
        .filter(|z| z.is_finite())
        .collect();
    if lows.is_empty() {
        return motion;
    }
    lows.sort_by(f32::total_cmp);
    let floor = lows[lows.len() / 10];
    for t in &mut motion.translation {
        t.z -= floor;
    }
    motion
}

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
    let motion = on_floor(motion, &rest_v, &rest_j, &skin_w, duration);
    let out = &job.out;
    std::fs::create_dir_all(out).map_err(|source| crate::error::WriteError {
        path: out.clone(),
        source,
    })?;
    let body = scanner::Body {
        motion: &motion,
        rest_v: &rest_v,
        rest_j: &rest_j,
        weights: &skin_w,
        faces: &truth.faces,
    };
    let frames = (duration * job.rig.scanner.rate_hz).floor() as usize + 1;
    let counts = scanner::write_scans(job, &body, frames)?;
    let mocap = mocap::simulate(job, &model, &body, duration, &mut rng)?;
    if job.markers {
        mocap.write(&out.join("markers.c3d"))?;
    }
    files::write_calib(job)?;
    let nseg = files::write_segments(&out.join("segments.toml"), &cycles, duration)?;
    files::write_truth(job, &motion, frames, (beta, phenotype), &mocap, &cycles)?;
    let mut sorted = counts.clone();
    sorted.sort_unstable();
    let (valid, nm) = (&mocap.valid, mocap.set.markers.len());
    let missing = valid.iter().filter(|v| !**v).count() as f64 / valid.len().max(1) as f64;
    Ok((
        SynthSummary {
            frames,
            points_per_frame: sorted.get(sorted.len() / 2).copied().unwrap_or(0),
            mocap_samples: mocap.n_samples,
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

/// The longest capture simulated (s).
pub const MAX_DURATION_S: f64 = 60.0;
