//! `eval trial`: whole-trial completion of a simulated capture against its truth. The simulator
//! makes a long capture (by default an 8 s turning walk); its `segments.toml` (the truth gait
//! cycles) is set aside, so `fit` cuts the trial itself, fits every segment and stitches them.
//! Measured: the segments found against the truth cycles, the error of the stitched mesh against
//! the truth mesh at every scanner frame (median, 95th percentile, worst), the largest joint jump
//! between frames against the truth's own, and wall time against the sum of the segment fits.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::body::model::{BodyModel, Pose};
use crate::body::phenotype::Phenotype;
use crate::capture::{Capture, CaptureOptions};
use crate::decoder::model::Cvae;
use crate::error::Error;
use crate::fit::FitOptions;
use crate::io::scans::ScanFrame;
use crate::pipeline::{FitJob, run_fit_with};
use crate::synth::MotionSource;
use crate::synth::rig::RigToml;
use crate::synth::{SynthBody, SynthJob, SynthTruth, run_with_truth};

/// What to simulate.
#[derive(Debug, Clone)]
pub struct TrialEvalJob {
    /// Motion source.
    pub motion: MotionSource,
    /// Duration (s).
    pub duration_s: f64,
    /// Seed (subject, capture noise, fit).
    pub seed: u64,
    /// Scanner points per frame (0: markers only).
    pub points: usize,
    /// Use the markers.
    pub markers: bool,
    /// Work folder.
    pub work: PathBuf,
    /// Fit settings.
    pub options: FitOptions,
}

/// The measurements.
#[derive(Debug, Clone, Serialize)]
pub struct TrialEval {
    /// Duration (s).
    pub duration_s: f64,
    /// Truth gait cycles (start, end; s).
    pub truth_cycles: Vec<[f64; 2]>,
    /// Planned segments (name, start, end).
    pub segments: Vec<(String, f64, f64)>,
    /// For each truth cycle start, the distance to the nearest planned cycle start (ms).
    pub cycle_start_offsets_ms: Vec<f64>,
    /// Scanner frames in the trial, frames written.
    pub frames: [usize; 2],
    /// Per-frame mean vertex error (mm): median, 95th percentile, worst.
    pub vertex_error_mm: [f64; 3],
    /// Capture time of the worst frame (s).
    pub worst_frame_s: f64,
    /// Largest joint jump between consecutive frames (mm): stitched, truth, stitched within
    /// 0.15 s of a segment end (the seams).
    pub largest_jump_mm: [f64; 3],
    /// The fastest any joint moves between frames (m/s): stitched, truth.
    pub fastest_joint_m_s: [f64; 2],
    /// Wall time of the whole fit and the sum of its segments' fits (s).
    pub wall_s: [f64; 2],
    /// Every written frame: capture time (s), mean vertex error (mm).
    pub per_frame: Vec<[f64; 2]>,
}

/// Runs the evaluation.
///
/// # Errors
/// Synthesis, fit or read failures.
pub fn run(job: &TrialEvalJob, decoder: &Cvae, model: &BodyModel) -> Result<TrialEval, Error> {
    let cap_dir = job.work.join("capture");
    let out = job.work.join("out");
    let _ = std::fs::remove_dir_all(&job.work);
    let mut rig = RigToml::default();
    rig.scanner.points_per_frame = job.points.max(1);
    let synth = SynthJob {
        motion: job.motion.clone(),
        body: SynthBody::Phenotype(Phenotype::random_adult(job.seed ^ 0x7A11)),
        rig,
        seed: job.seed,
        duration_s: job.duration_s,
        markers: true,
        truth_meshes: false,
        out: cap_dir.clone(),
    };
    let (_, _, truth) = run_with_truth(&synth)?;
    let truth_cap = Capture::load(&cap_dir, &CaptureOptions::default())?;
    let truth_cycles: Vec<[f64; 2]> = truth_cap
        .segments
        .iter()
        .map(|s| [s.start_s, s.end_s])
        .collect();
    let seg_file = cap_dir.join("segments.toml");
    std::fs::remove_file(&seg_file).map_err(|source| crate::error::WriteError {
        path: seg_file.clone(),
        source,
    })?;
    let mut options = job.options.clone();
    options.selection.scans = job.points > 0;
    options.selection.markers = job.markers;
    let fit_job = FitJob {
        capture: cap_dir.clone(),
        out: out.clone(),
        segments: Vec::new(),
        options,
        decoder: None,
        rate_hz: None,
    };
    let t0 = std::time::Instant::now();
    let run = run_fit_with(&fit_job, decoder, model, &|i, n, name| {
        tracing::info!("segment {}/{n}: {name}", i + 1);
    })?;
    let outcomes = &run.segments;
    let wall = t0.elapsed().as_secs_f64();
    let seg_sum: f64 = outcomes.iter().map(|o| o.seconds).sum();
    let report = run.trial.as_ref().ok_or_else(|| {
        crate::error::CaptureError::format(&cap_dir, "", "no segment was fitted: no trial output")
    })?;
    let segments: Vec<(String, f64, f64)> = report
        .plan
        .segments
        .iter()
        .map(|s| (s.segment.name.clone(), s.segment.start_s, s.segment.end_s))
        .collect();
    let cycle_starts = report.plan.cycle_starts();
    let cycle_start_offsets_ms = truth_cycles
        .iter()
        .map(|c| {
            cycle_starts
                .iter()
                .map(|s| (s - c[0]).abs() * 1000.0)
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    // Every scanner frame of the capture against the truth at its time.
    let scans = truth_cap
        .scans
        .as_ref()
        .map(|s| s.frames.clone())
        .unwrap_or_default();
    let meshes = out.join("trial").join("meshes");
    let (errors, truth_poses, truth_times) = frame_errors(&scans, &meshes, &truth)?;
    let mut sorted: Vec<f64> = errors.iter().map(|e| e.0).collect();
    sorted.sort_by(f64::total_cmp);
    let q = |p: f64| -> f64 {
        if sorted.is_empty() {
            return f64::NAN;
        }
        sorted[((sorted.len() - 1) as f64 * p).round() as usize]
    };
    let worst = errors
        .iter()
        .copied()
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((f64::NAN, f64::NAN));
    let truth_joints = crate::trial::joint_positions(&truth.joints, &truth_poses);
    let truth_jump =
        crate::trial::largest_joint_jump(&crate::trial::joint_jumps(&truth_joints)).0 * 1000.0;
    let truth_fast = crate::trial::fastest_joint(&truth_joints, &truth_times).map_or(0.0, |f| f.0);
    Ok(TrialEval {
        duration_s: job.duration_s,
        truth_cycles,
        segments,
        cycle_start_offsets_ms,
        frames: [scans.len(), errors.len()],
        vertex_error_mm: [q(0.5), q(0.95), worst.0],
        worst_frame_s: worst.1,
        largest_jump_mm: [
            report.largest_joint_jump_mm,
            truth_jump,
            report.largest_seam_jump_mm,
        ],
        fastest_joint_m_s: [report.fastest_joint_m_s, truth_fast],
        wall_s: [wall, seg_sum],
        per_frame: errors.iter().map(|&(e, t)| [t, e]).collect(),
    })
}

/// Per scanner frame written: the mean vertex error against the truth (mm) and the frame's time,
/// with the truth pose at that time.
#[allow(clippy::type_complexity)]
fn frame_errors(
    scans: &[ScanFrame],
    meshes: &Path,
    truth: &SynthTruth,
) -> Result<(Vec<(f64, f64)>, Vec<Pose>, Vec<f64>), Error> {
    let mut errors: Vec<(f64, f64)> = Vec::new();
    let mut truth_poses: Vec<Pose> = Vec::new();
    let mut truth_times: Vec<f64> = Vec::new();
    for f in scans {
        let path = meshes.join(format!("frame_{:06}.ply", f.index));
        if !path.is_file() {
            continue;
        }
        let (ply, _) = crate::io::ply::read_ply(&path)?;
        let t = truth.mesh_at(f.time_s);
        let e = ply
            .points
            .iter()
            .zip(&t)
            .map(|(a, b)| {
                f64::from(
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt(),
                )
            })
            .sum::<f64>()
            / t.len() as f64;
        errors.push((e * 1000.0, f.time_s));
        truth_poses.push(truth.motion.pose_at(f.time_s));
        truth_times.push(f.time_s);
    }
    Ok((errors, truth_poses, truth_times))
}

/// The summary table.
pub fn table(r: &TrialEval) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let cycles = r
        .segments
        .iter()
        .filter(|x| x.0.ends_with("_cycle"))
        .count();
    let _ = writeln!(
        s,
        "trial {:.1} s: {} segments ({} gait cycles) for {} truth cycles; cycle starts off by median {:.0} ms, worst {:.0} ms",
        r.duration_s,
        r.segments.len(),
        cycles,
        r.truth_cycles.len(),
        median(&r.cycle_start_offsets_ms),
        r.cycle_start_offsets_ms.iter().copied().fold(0.0, f64::max)
    );
    let _ = writeln!(
        s,
        "frames: {} of {} scanner frames written",
        r.frames[1], r.frames[0]
    );
    let _ = writeln!(
        s,
        "vertex error per frame: median {:.1} mm, p95 {:.1} mm, worst {:.1} mm (at {:.2} s)",
        r.vertex_error_mm[0], r.vertex_error_mm[1], r.vertex_error_mm[2], r.worst_frame_s
    );
    let _ = writeln!(
        s,
        "largest joint jump between frames: {:.2} mm (truth {:.2} mm); at the seams between segments {:.2} mm",
        r.largest_jump_mm[0], r.largest_jump_mm[1], r.largest_jump_mm[2]
    );
    let _ = writeln!(
        s,
        "fastest joint: {:.2} m/s (truth {:.2} m/s)",
        r.fastest_joint_m_s[0], r.fastest_joint_m_s[1]
    );
    let _ = writeln!(
        s,
        "wall {:.1} s = {:.2} x the sum of the segment fits ({:.1} s); {:.1} s per second of capture",
        r.wall_s[0],
        r.wall_s[0] / r.wall_s[1].max(1e-9),
        r.wall_s[1],
        r.wall_s[0] / r.duration_s
    );
    s
}

fn median(x: &[f64]) -> f64 {
    let mut v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}
