//! Real clips: BVH files (or clips embedded in the binary), the gait cycles found in them, and
//! the generator template calibrated on those cycles.

use std::path::{Path, PathBuf};

use crate::body::model::BodyModel;
use crate::error::Error;
use crate::io::bvh::{parse_bvh, read_bvh};
use crate::motion::clip::Motion;
use crate::motion::gait::GaitTemplate;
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
        let bvh = clip.read()?;
        let r = retarget(&bvh, clip.path(), model, &BvhImport::default())?;
        let name = clip.name();
        for c in find_cycles(&r.motion, model, &SegmentOptions::default()) {
            out.push((name.clone(), r.motion.clone(), c));
        }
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
