//! Real clips: BVH files (or clips embedded in the binary), the gait cycles found in them, and
//! the generator template calibrated on those cycles.

use std::path::{Path, PathBuf};

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::body::model::{BodyModel, NUM_BETAS};
use crate::error::Error;
use crate::io::bvh::{parse_bvh, read_bvh};
use crate::motion::chi::{MAX_DURATION_S, MIN_DURATION_S, encode, resample_canonical};
use crate::motion::clip::{Motion, rest_leg_length};
use crate::motion::dataset::SegmentMeta;
use crate::motion::feet::plant_captured_feet;
use crate::motion::gait::{GaitTemplate, realized_speed, skate_mm_per_cycle};
use crate::motion::retarget::{BvhImport, retarget};
use crate::motion::segment::{Cycle, SegmentOptions, find_cycles};

/// A BVH clip: a file, or one embedded in the binary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BvhSource {
    /// A file on disk.
    File(PathBuf),
    /// A clip embedded in the binary: its name (as a path, for messages) and its text.
    Embedded(&'static str, &'static str),
}

impl BvhSource {
    /// The path shown in messages.
    pub fn path(&self) -> &Path {
        match self {
            BvhSource::File(p) => p,
            BvhSource::Embedded(name, _) => Path::new(name),
        }
    }

    /// The clip's name (file stem).
    pub fn name(&self) -> String {
        self.path()
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Reads and parses the clip.
    ///
    /// # Errors
    /// An unreadable or malformed file, naming it.
    pub fn read(&self) -> Result<crate::io::bvh::Bvh, crate::error::BvhError> {
        match self {
            BvhSource::File(p) => read_bvh(p),
            BvhSource::Embedded(name, text) => parse_bvh(text, Path::new(name)),
        }
    }
}

/// The real clips the shipped generator is calibrated on and whose cycles join every dataset:
/// CMU 02_01 (walk, subject 2) and 131_01 (start, walk, stop; subject 131), embedded from
/// `fixtures/bvh/` (CMU terms, see fixtures/README.md).
pub fn shipped_calibration_clips() -> Vec<BvhSource> {
    vec![
        BvhSource::Embedded(
            "fixtures/bvh/02_01.bvh (embedded)",
            include_str!("../../fixtures/bvh/02_01.bvh"),
        ),
        BvhSource::Embedded(
            "fixtures/bvh/131_01.bvh (embedded)",
            include_str!("../../fixtures/bvh/131_01.bvh"),
        ),
    ]
}

/// Real cycles found in clips, with the motions they come from.
///
/// # Errors
/// An unreadable clip, or one whose skeleton cannot be retargeted.
pub fn real_cycles(
    clips: &[BvhSource],
    model: &BodyModel,
) -> Result<Vec<(String, Motion, Cycle)>, Error> {
    let mut out = Vec::new();
    for clip in clips {
        out.extend(real_clip(clip, model)?.flat());
    }
    Ok(out)
}

/// Cycles at least this close to the normative reference (DTW cost) calibrate the template; the
/// others (stylised walks such as 131_01's) are training data only.
pub const CALIBRATION_MAX_COST: f32 = 0.15;

/// The generator template from real cycles: those within [`CALIBRATION_MAX_COST`] of the
/// normative reference (all of them if none is).
pub fn calibrate_template(reals: &[(String, Motion, Cycle)], model: &BodyModel) -> GaitTemplate {
    let good: Vec<(Motion, Cycle)> = reals
        .iter()
        .filter(|(_, _, c)| c.cost <= CALIBRATION_MAX_COST)
        .map(|(_, m, c)| (m.clone(), c.clone()))
        .collect();
    if good.is_empty() {
        let all: Vec<(Motion, Cycle)> = reals
            .iter()
            .map(|(_, m, c)| (m.clone(), c.clone()))
            .collect();
        return GaitTemplate::calibrate(&all, model);
    }
    GaitTemplate::calibrate(&good, model)
}

/// The CMU subject of a clip named after its trial (`02_01`, `cmu_daz_07_04`,
/// `cmu_iclone_007_04`, `cmu_mocapnet_102_01cc`): the number before the last `_`, when the part
/// after it starts with the trial number. `None` for other names (`mass_walk`,
/// `sfu_0005_Walking001`, `dataset-2_walk_normal_002`).
pub fn cmu_subject(name: &str) -> Option<u32> {
    let mut parts = name.rsplit('_');
    let trial = parts.next()?;
    let subject = parts.next()?;
    let trial_number = trial.bytes().take_while(u8::is_ascii_digit).count();
    if trial_number == 0
        || subject.is_empty()
        || subject.len() > 3
        || !subject.bytes().all(|b| b.is_ascii_digit())
    {
        return None;
    }
    subject.parse().ok()
}

/// A real clip's gait cycles, with what its import doubted.
#[derive(Debug, Clone)]
pub struct RealClip {
    /// Clip name (file stem).
    pub name: String,
    /// The retargeted motion.
    pub motion: Motion,
    /// Its gait cycles.
    pub cycles: Vec<Cycle>,
    /// What the import doubts (a Frame Time that contradicts the motion, a root that barely moves).
    pub doubts: Vec<String>,
}

/// Reads, retargets and segments one clip.
///
/// # Errors
/// An unreadable clip, or one whose skeleton cannot be retargeted.
pub fn real_clip(clip: &BvhSource, model: &BodyModel) -> Result<RealClip, Error> {
    let bvh = clip.read()?;
    let r = retarget(&bvh, clip.path(), model, &BvhImport::default())?;
    let cycles = find_cycles(&r.motion, model, &SegmentOptions::default());
    Ok(RealClip {
        name: clip.name(),
        motion: r.motion,
        cycles,
        doubts: r.warnings,
    })
}

/// Froude number `v² / (g L)` (speed `v`, leg length `L`) from which a real cycle counts as a run:
/// people switch from walking to running near 0.5 (Alexander 1989), brisk walks reach about 0.55.
pub const RUN_FROUDE: f32 = 0.6;

/// Walk or run, from the cycle's mean speed and the body's leg length (the Froude number; flight
/// phases cannot be told from retargeted feet, which float and sink by centimetres).
pub fn gait_kind_of(motion: &Motion, model: &BodyModel) -> &'static str {
    let leg = rest_leg_length(model, &motion.beta).max(1e-3);
    let v = realized_speed(motion, model);
    if v * v / (9.81 * leg) >= RUN_FROUDE {
        "run"
    } else {
        "walk"
    }
}

impl RealClip {
    /// Its cycles, each with the clip's name and motion.
    pub fn flat(&self) -> Vec<(String, Motion, Cycle)> {
        self.cycles
            .iter()
            .map(|c| (self.name.clone(), self.motion.clone(), c.clone()))
            .collect()
    }
}

/// What one real clip gave a dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClipReport {
    /// Clip name.
    pub clip: String,
    /// CMU subject (from the name), if any.
    pub subject: Option<u32>,
    /// In the test split.
    pub test: bool,
    /// Gait cycles found.
    pub cycles: usize,
    /// Segments written.
    pub segments: usize,
    /// What was left out, and why.
    pub skipped: Vec<String>,
}

/// A dataset segment: χ, β and metadata.
pub type Segment = (Vec<f32>, [f32; NUM_BETAS], SegmentMeta);

/// Real segments from clips: each cycle of a training clip in `copies` copies (as captured,
/// mirrored, then time-scaled 0.85–1.15 and alternately mirrored), each cycle of a test clip
/// (`report.test`) once, as captured; at most `max` segments in all. Every copy is put on its own
/// body, β drawn from the prior N(0, I) (clamped to ±2.5) by `bodies` ([`Motion::on_body`]), and
/// its feet planted. Cycles whose (scaled) duration leaves the decoder's range, and what `max`
/// cut, are written into each clip's report.
pub fn real_segments(
    clips: &mut [(RealClip, ClipReport)],
    copies: usize,
    max: usize,
    model: &BodyModel,
    rng: &mut ChaCha8Rng,
    bodies: &mut ChaCha8Rng,
) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::new();
    for (clip, report) in clips.iter_mut() {
        let copies = if report.test { 1 } else { copies };
        let mut cut = 0usize;
        let (mut out_of_range, mut first_out) = (0usize, String::new());
        if clip.cycles.is_empty() {
            report
                .skipped
                .push("the clip: no gait cycle was found in it".into());
        }
        for (ci, c) in clip.cycles.iter().enumerate() {
            let cycle = clip.motion.slice(c.start, c.end + 1);
            let kind = gait_kind_of(&cycle, model);
            for k in 0..copies {
                if out.len() >= max {
                    cut += copies - k;
                    break;
                }
                // A body from the prior: the β fitted to a BVH skeleton's bone lengths often sits
                // at the ±4 bounds (Daz figures, the CMU skeleton), where the decoder never sees
                // generated data.
                let body: [f32; NUM_BETAS] = std::array::from_fn(|_| {
                    let x: f32 = StandardNormal.sample(&mut *bodies);
                    x.clamp(-2.5, 2.5)
                });
                let mut seg = cycle.on_body(model, body);
                // Retargeted feet slide (another skeleton's proportions, the source's own
                // slide): stance feet planted and swing feet lifted as for generated motion.
                plant_captured_feet(model, &mut seg, kind == "run");
                let seg = if k % 2 == 1 { seg.mirrored(model) } else { seg };
                let scale = if k < 2 {
                    1.0
                } else {
                    rng.random_range(0.85..1.15)
                };
                let mut scaled = seg.clone();
                scaled.rate_hz = seg.rate_hz / scale;
                let dur = scaled.duration_s();
                if !(MIN_DURATION_S as f64..=MAX_DURATION_S as f64).contains(&dur) {
                    if out_of_range == 0 {
                        first_out = format!(
                            "cycle {} (frames {}–{}) {dur:.2} s",
                            ci + 1,
                            c.start + 1,
                            c.end + 1
                        );
                    }
                    out_of_range += 1;
                    continue;
                }
                let slots = resample_canonical(&scaled, model, 0.0, dur);
                let meta = SegmentMeta {
                    source: format!("real:{}", clip.name),
                    motion_type: kind.into(),
                    speed_m_s: realized_speed(&scaled, model),
                    duration_s: dur as f32,
                    skate_mm: skate_mm_per_cycle(&scaled, model, 0.015, dur),
                    skate_5mm: skate_mm_per_cycle(&scaled, model, 0.005, dur),
                    test: report.test,
                    subject: report.subject.unwrap_or(0) as u64,
                    params: None,
                };
                out.push((encode(&slots), scaled.beta, meta));
                report.segments += 1;
            }
        }
        if out_of_range > 0 {
            report.skipped.push(format!(
                "{out_of_range} copies of cycles whose duration is outside {MIN_DURATION_S}–{MAX_DURATION_S} s (first: {first_out})"
            ));
        }
        if cut > 0 {
            report
                .skipped
                .push(format!("{cut} segments: the dataset's count was reached"));
        }
    }
    out
}

/// The clip reports as a table, what each clip left out under it.
pub fn clips_table(reports: &[ClipReport]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    if reports.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "{:<30} {:>7} {:>5} {:>6} {:>8}",
        "real clip", "subject", "split", "cycles", "segments"
    );
    for r in reports {
        let subject = r
            .subject
            .map_or_else(|| "-".to_string(), |x| format!("{x:02}"));
        let split = if r.test { "test" } else { "train" };
        let _ = writeln!(
            s,
            "{:<30} {subject:>7} {split:>5} {:>6} {:>8}",
            r.clip, r.cycles, r.segments
        );
        for k in &r.skipped {
            let _ = writeln!(s, "    left out: {k}");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cmu_subjects_come_from_trial_names() {
        assert_eq!(cmu_subject("02_01"), Some(2));
        assert_eq!(cmu_subject("cmu_daz_07_04"), Some(7));
        assert_eq!(cmu_subject("cmu_iclone_007_04"), Some(7));
        assert_eq!(cmu_subject("cmu_mocapnet_102_01cc"), Some(102));
        assert_eq!(cmu_subject("131_01"), Some(131));
        assert_eq!(cmu_subject("mass_walk"), None);
        assert_eq!(cmu_subject("sfu_0005_Walking001"), None);
        assert_eq!(cmu_subject("dataset-2_walk_normal_002"), None);
        assert_eq!(cmu_subject("walk"), None);
    }
}
