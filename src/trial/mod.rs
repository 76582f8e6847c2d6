//! Whole-trial output: the segment fits stitched into one motion at the capture's own frame
//! times, written as files people open.
//!
//! ```text
//! OUT/trial/
//!   meshes/frame_<index>.ply  one mesh per scanner frame (per mocap frame without scans, or per
//!                             frame at --rate), named by the scan's frame index, capture frame
//!   params.npz                time_s, frame_index, rotations [N,22,3,3], translation [N,3],
//!                             joints [N,22,3], beta [8]
//!   trial.glb                 the animated skinned body (glTF 2.0, opens in Blender and viewers)
//!   trial.bvh                 the skeleton animation (MotionBuilder joint names, cm, Y up)
//!   markers_filled.c3d        the input C3D, its marker gaps filled over the fitted frames
//!                             (captures with markers; see crate::fill::filled_c3d)
//!   trial.json                frames, segments, shape spread, largest joint jump, what was left
//!                             out, what markers_filled.c3d filled
//!   preview.png               a filmstrip: six frames in the x–up and y–up planes, scan points and markers
//!                             coloured by their distance to the mesh
//! ```

pub(crate) mod bvh_write;
mod files;
pub(crate) mod glb;
pub(crate) mod stitch;

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::body::model::{BodyModel, JOINT_NAMES, Pose};
use crate::capture::Capture;
use crate::capture::align::up_rotation;
use crate::capture::cycles::SegmentPlan;
use crate::error::Error;
use crate::fill::donor::trial_donor;
use crate::fill::filled_c3d::{FillReport, FilledC3d, filled_c3d};
use crate::fit::SegmentFit;
use crate::io::atomic::{Replace, write_dir_atomic};
use crate::io::scans::ScanSequence;
use crate::math::Mat3;
use crate::warnings::Warnings;
pub use stitch::{
    TrialFrame, TrialMotion, fastest_joint, joint_jumps, joint_positions, largest_joint_jump,
    stitch,
};

/// Blending priority of a segment that is not a whole gait cycle (see [`stitch()`]).
pub const OTHER_PRIORITY: f64 = 0.1;

/// A joint moving faster than this between frames (m/s) is warned about: the fastest joint of the
/// walks measured (real and simulated) moved at 3.3–8.0 m/s (its truth 5.6 m/s on the simulated
/// one); much faster is a part of the fit the data do not hold (an
/// unobserved limb, a poor segment, motion outside the prior: 17.7 m/s on bts_type1, 48 m/s on
/// the acrobatics of cmu_85_02).
pub const FAST_JOINT_M_S: f64 = 15.0;

/// The rotation from a capture frame with `up` to glTF/BVH axes (Y up, the body facing +Z).
pub fn to_y_up(up: crate::math::Vec3) -> Mat3 {
    // Body frame Z up, facing −Y → Y up, facing +Z: the inverse of the BVH import's axis change.
    crate::motion::retarget::axis_change().transpose() * up_rotation(up).transpose()
}

/// Where the output frame times come from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameClock {
    /// The scanner frames.
    Scans,
    /// The mocap frames (no scans).
    Mocap,
    /// A given rate (Hz).
    Rate(f64),
}

/// The output frames `(index, capture time)` in `[lo, hi]`: the scanner frames (of `scans`, else
/// the capture's), else the mocap frames (their C3D frame numbers), or every `1/rate` s from `lo`
/// when a rate is given.
pub fn frame_times(
    scans: Option<&ScanSequence>,
    cap: &Capture,
    lo: f64,
    hi: f64,
    rate: Option<f64>,
) -> (Vec<(i64, f64)>, FrameClock) {
    let eps = 1e-9;
    if let Some(r) = rate {
        let n = ((hi - lo) * r + eps).floor() as i64;
        return (
            (0..=n).map(|k| (k, lo + k as f64 / r)).collect(),
            FrameClock::Rate(r),
        );
    }
    if let Some(s) = scans.or(cap.scans.as_ref()) {
        let t = s
            .frames
            .iter()
            .filter(|f| f.time_s >= lo - eps && f.time_s <= hi + eps)
            .map(|f| (f.index, f.time_s))
            .collect();
        return (t, FrameClock::Scans);
    }
    let t = cap
        .markers
        .as_ref()
        .map(|m| {
            (0..m.data.num_frames)
                .map(|f| (m.data.first_frame as i64 + f as i64, m.time_s(f)))
                .filter(|&(_, t)| t >= lo - eps && t <= hi + eps)
                .collect()
        })
        .unwrap_or_default();
    (t, FrameClock::Mocap)
}

/// What `OUT/trial/trial.json` says.
#[derive(Debug, Clone, Serialize)]
pub struct TrialReport {
    /// The trial folder.
    #[serde(skip)]
    pub dir: PathBuf,
    /// Frame clock.
    pub clock: FrameClock,
    /// Frames written.
    pub frames: usize,
    /// First and last frame time (s, capture clock).
    pub time_range_s: [f64; 2],
    /// Frames no fit covers (index, time): not written.
    pub uncovered: Vec<(i64, f64)>,
    /// Segments stitched (names) and the planned ones that failed.
    pub segments: Vec<String>,
    /// Failed segments.
    pub failed_segments: Vec<String>,
    /// Common shape.
    pub beta: [f32; 8],
    /// Largest deviation of a segment's β from the common one.
    pub beta_spread: f32,
    /// Largest joint displacement between consecutive frames (mm), and where.
    pub largest_joint_jump_mm: f64,
    /// Frame index and time where that jump ends.
    pub largest_jump_at: (i64, f64),
    /// The largest joint jump (mm) between frames within 0.15 s of a segment's start or end,
    /// where fits are joined.
    pub largest_seam_jump_mm: f64,
    /// The fastest any joint moves between frames (m/s): 3.3–8.0 m/s on the walks measured; far
    /// more points to a part the markers do not hold ([`FAST_JOINT_M_S`]).
    pub fastest_joint_m_s: f64,
    /// Which joint, and the capture time (s) of the frame that movement ends at.
    pub fastest_joint_at: (String, f64),
    /// The segment plan (events and why each segment).
    pub plan: SegmentPlan,
    /// BVH frame rate (Hz; the median frame interval).
    pub bvh_rate_hz: f64,
    /// Joint names (params.npz order).
    pub joint_names: Vec<&'static str>,
    /// What `markers_filled.c3d` filled and left open, per label (captures with markers).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub markers_filled: Option<FillReport>,
}

/// Each fit with its blending priority: whole gait cycles outweigh the edge windows and non-gait
/// parts in long overlaps.
pub fn priorities<'a>(plan: &SegmentPlan, fits: &[&'a SegmentFit]) -> Vec<(&'a SegmentFit, f64)> {
    fits.iter()
        .map(|&f| {
            let cycle = plan.segments.iter().any(|p| {
                p.segment.name == f.segment.name
                    && matches!(p.kind, crate::capture::cycles::SegmentKind::Cycle { .. })
            });
            (f, if cycle { 1.0 } else { OTHER_PRIORITY })
        })
        .collect()
}

/// Stitches the fits of a planned trial and writes `out/trial/` (atomically). `clock` gives the
/// scanner frames when the fit did not read the scans (markers only) but the capture has them.
///
/// # Errors
/// No successful fit, no frame to write, write failures.
#[allow(clippy::too_many_arguments)]
pub fn write_trial(
    out: &Path,
    cap: &Capture,
    plan: SegmentPlan,
    fits: &[&SegmentFit],
    failed: Vec<String>,
    model: &BodyModel,
    clock: Option<&ScanSequence>,
    rate: Option<f64>,
    warnings: &mut Warnings,
) -> Result<TrialReport, Error> {
    let src = out.join("trial").display().to_string();
    if fits.is_empty() {
        return Err(Error::Segments {
            failed: failed.len(),
            total: failed.len(),
            details: format!(
                "no segment of the trial was fitted ({}): nothing to stitch",
                failed.join("; ")
            ),
        });
    }
    let lo = fits
        .iter()
        .map(|f| f.segment.start_s)
        .fold(f64::INFINITY, f64::min);
    let hi = fits
        .iter()
        .map(|f| f.segment.end_s)
        .fold(f64::NEG_INFINITY, f64::max);
    let (times, clock) = frame_times(clock, cap, lo, hi, rate);
    let weighted = priorities(&plan, fits);
    let motion = stitch(&weighted, model, &times);
    if motion.frames.is_empty() {
        return Err(Error::Usage(format!(
            "no output frame in {lo:.3}-{hi:.3} s: nothing to write"
        )));
    }
    if !motion.uncovered.is_empty() {
        warnings.push(
            &src,
            format!(
                "{} frames lie in failed segments and are not written (first at {:.3} s)",
                motion.uncovered.len(),
                motion.uncovered[0].1
            ),
        );
    }
    let (rest_v, rest_j) = model.rest(&motion.beta);
    let poses: Vec<Pose> = motion.frames.iter().map(|f| f.pose.clone()).collect();
    let checks = check_motion(&motion, &rest_j, &poses, fits, &src, warnings);
    let (dt, bvh_poses) = bvh_clock(&motion, &weighted, model, &src, warnings);
    let filled = fill_markers(cap, &weighted, model)?;
    let at_frame = &motion.frames[checks.jump_at];
    let (t0, t1) = (
        motion.frames[0].time_s,
        motion.frames[motion.frames.len() - 1].time_s,
    );
    let report = TrialReport {
        dir: out.join("trial"),
        clock,
        frames: motion.frames.len(),
        time_range_s: [t0, t1],
        uncovered: motion.uncovered.clone(),
        segments: fits.iter().map(|f| f.segment.name.clone()).collect(),
        failed_segments: failed,
        beta: motion.beta,
        beta_spread: motion.beta_spread,
        largest_joint_jump_mm: checks.jump * 1000.0,
        largest_jump_at: (at_frame.index, at_frame.time_s),
        largest_seam_jump_mm: checks.seam_jump * 1000.0,
        fastest_joint_m_s: checks.speed,
        fastest_joint_at: (
            JOINT_NAMES[checks.fast_joint].to_string(),
            motion.frames[checks.fast_at].time_s,
        ),
        plan,
        bvh_rate_hz: 1.0 / dt,
        joint_names: JOINT_NAMES.to_vec(),
        markers_filled: filled.as_ref().map(|f| f.report.clone()),
    };
    let dir = out.join("trial");
    let files = files::TrialFiles {
        cap,
        model,
        motion: &motion,
        rest_v: &rest_v,
        rest_j: &rest_j,
        poses: &poses,
        bvh_poses: &bvh_poses,
        bvh_frame_s: dt,
        filled: filled.as_ref(),
        report: &report,
    };
    write_dir_atomic(&dir, Replace::Ours, |tmp| files.write(tmp))?;
    Ok(report)
}

/// Joint motion of a stitched trial, for the report.
struct MotionChecks {
    /// Largest joint jump between frames (m) and the frame it ends at.
    jump: f64,
    jump_at: usize,
    /// Largest jump within 0.15 s of a segment's start or end (m).
    seam_jump: f64,
    /// Fastest joint (m/s), which, and the frame it ends at.
    speed: f64,
    fast_joint: usize,
    fast_at: usize,
}

/// Measures the trial's joint jumps and speeds; warns of a joint faster than [`FAST_JOINT_M_S`].
fn check_motion(
    motion: &TrialMotion,
    rest_j: &[[f32; 3]],
    poses: &[Pose],
    fits: &[&SegmentFit],
    src: &str,
    warnings: &mut Warnings,
) -> MotionChecks {
    let joints = joint_positions(rest_j, poses);
    let jumps = joint_jumps(&joints);
    let (jump, at) = largest_joint_jump(&jumps);
    let frame_times: Vec<f64> = motion.frames.iter().map(|f| f.time_s).collect();
    let (speed, fast_joint, fast_at) = fastest_joint(&joints, &frame_times).unwrap_or((0.0, 0, 0));
    if speed > FAST_JOINT_M_S {
        warnings.push(
            src,
            format!(
                "the {} moves at {speed:.1} m/s between frames at {:.3} s, faster than a joint in gait (>{FAST_JOINT_M_S} m/s): the fit there is not held by the data (few markers, a poor segment, or motion outside the prior)",
                JOINT_NAMES[fast_joint], motion.frames[fast_at].time_s
            ),
        );
    }
    let near_seam = |t: f64| {
        fits.iter()
            .any(|f| (t - f.segment.start_s).abs() <= 0.15 || (t - f.segment.end_s).abs() <= 0.15)
    };
    let seam_jump = jumps
        .iter()
        .enumerate()
        .filter(|(i, _)| {
            near_seam(motion.frames[i + 1].time_s) || near_seam(motion.frames[*i].time_s)
        })
        .map(|(_, d)| *d)
        .fold(0.0, f64::max);
    MotionChecks {
        jump,
        jump_at: at,
        seam_jump,
        speed,
        fast_joint,
        fast_at,
    }
}

/// The BVH's frame interval (the median interval of the trial's frames) and its poses at that
/// constant rate (frames in failed segments hold the previous pose, reported).
fn bvh_clock(
    motion: &TrialMotion,
    weighted: &[(&SegmentFit, f64)],
    model: &BodyModel,
    src: &str,
    warnings: &mut Warnings,
) -> (f64, Vec<Pose>) {
    let mut dts: Vec<f64> = motion
        .frames
        .windows(2)
        .map(|w| w[1].time_s - w[0].time_s)
        .collect();
    dts.sort_by(f64::total_cmp);
    let dt = dts
        .get(dts.len() / 2)
        .copied()
        .unwrap_or(1.0 / 30.0)
        .max(1e-4);
    let t0 = motion.frames[0].time_s;
    let t1 = motion.frames[motion.frames.len() - 1].time_s;
    let n_bvh = ((t1 - t0) / dt + 1e-6).floor() as i64;
    let bvh_times: Vec<(i64, f64)> = (0..=n_bvh).map(|k| (k, t0 + k as f64 * dt)).collect();
    let bvh_motion = stitch(weighted, model, &bvh_times);
    if !bvh_motion.uncovered.is_empty() {
        warnings.push(
            src,
            format!(
                "trial.bvh: {} of its {} frames lie in failed segments and hold the previous pose",
                bvh_motion.uncovered.len(),
                bvh_times.len()
            ),
        );
    }
    let bvh_poses = files::fill_uncovered(&bvh_times, &bvh_motion);
    (dt, bvh_poses)
}

/// `markers_filled.c3d` of a capture with markers, timed in the log.
fn fill_markers(
    cap: &Capture,
    weighted: &[(&SegmentFit, f64)],
    model: &BodyModel,
) -> Result<Option<FilledC3d>, Error> {
    let fill_clock = std::time::Instant::now();
    let filled = match trial_donor(cap, weighted, model) {
        Some(d) => filled_c3d(cap, &d)?,
        None => None,
    };
    if let Some(f) = &filled {
        tracing::info!(
            "markers_filled.c3d: {} samples filled, {} left open ({:.2} s)",
            f.report.filled_samples,
            f.report.open_samples,
            fill_clock.elapsed().as_secs_f64()
        );
    }
    Ok(filled)
}
