//! The training dataset: (β, χ) segments with metadata, mixing real gait cycles (retargeted CMU
//! walks, mirrored and time-scaled) and generated ones (random controls, β from the body model's
//! prior N(0, I)).
//!
//! Split: real cycles of the calibration clips (02_01, 131_01) are training data only; the cycles
//! of more real clips (`real_bvh`) are test data when their CMU subject (from the file name) is one
//! of `test_subjects` — whole people the decoder never sees — and training data otherwise;
//! generated segments belong to one of 500 virtual subjects (a seed that fixes their style noise),
//! and subjects 450–499 are held out for testing, for every motion type.
//!
//! Files: `DATASET.safetensors` (`chi` `[N, 100, 124]`, `beta` `[N, 8]`, `test` `[N]` as int32)
//! and `DATASET.json` (the χ constants and one metadata record per segment).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::body::model::{BodyModel, NUM_BETAS};
use crate::error::{DatasetError, Error};
use crate::io::atomic::write_bytes_atomic;
use crate::io::tensors::TensorFile;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS, constants_json};
use crate::motion::gait::GaitParams;

pub use crate::motion::dataset_build::{
    BuildOptions, BuildSummary, build, build_to_file, generated_chi, generated_segment,
};
pub use crate::motion::dataset_stats::stats_text;
pub use crate::motion::real_clips::{
    BvhSource, CALIBRATION_MAX_COST, ClipReport, RealClip, calibrate_template, clips_table,
    cmu_subject, real_clip, real_cycles, real_segments, shipped_calibration_clips,
};

/// Number of virtual subjects; the last [`TEST_SUBJECTS`] are the test split.
pub const SUBJECTS: u64 = 500;
/// Held-out subjects.
pub const TEST_SUBJECTS: u64 = 50;

/// Where segments come from, for evaluations that take part of a split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Origin {
    /// Every segment.
    #[default]
    All,
    /// Real cycles (retargeted BVH).
    Real,
    /// Generated locomotion.
    Generated,
}

impl Origin {
    /// Whether a segment is of this origin.
    pub fn admits(self, m: &SegmentMeta) -> bool {
        match self {
            Origin::All => true,
            Origin::Real => m.is_real(),
            Origin::Generated => !m.is_real(),
        }
    }

    /// The name `--origin` takes.
    pub fn name(self) -> &'static str {
        match self {
            Origin::All => "all",
            Origin::Real => "real",
            Origin::Generated => "generated",
        }
    }
}

impl std::str::FromStr for Origin {
    type Err = Error;

    /// `all`, `real` or `generated`.
    fn from_str(s: &str) -> Result<Self, Error> {
        match s {
            "all" => Ok(Origin::All),
            "real" => Ok(Origin::Real),
            "generated" => Ok(Origin::Generated),
            _ => Err(Error::Usage(format!(
                "segment origin {s:?}: expected all, real or generated"
            ))),
        }
    }
}

/// One segment's metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentMeta {
    /// `real:<clip>` or `generated`.
    pub source: String,
    /// Motion type (`walk`, `walk_backward`, `sidestep_left`, …, `run`; `_turn` when curving).
    pub motion_type: String,
    /// Mean horizontal speed (m/s).
    pub speed_m_s: f32,
    /// Duration (s).
    pub duration_s: f32,
    /// Stance-foot skating (mm per cycle per foot), sole points within 15 mm of the floor.
    pub skate_mm: f32,
    /// The same with a 5 mm contact band (only points resting on the floor; the 15 mm band also
    /// counts a landing heel's last centimetre and a low swing toe). NaN in datasets written
    /// before this figure existed (`dataset stats` prints "—" for them).
    #[serde(default = "not_measured")]
    pub skate_5mm: f32,
    /// In the test split.
    pub test: bool,
    /// Virtual subject (generated), or the CMU subject of a real clip (0 when not known).
    pub subject: u64,
    /// Generator controls (generated segments).
    pub params: Option<GaitParams>,
}

impl SegmentMeta {
    /// A real cycle (retargeted BVH), not a generated one.
    pub fn is_real(&self) -> bool {
        self.source.starts_with("real")
    }
}

fn not_measured() -> f32 {
    f32::NAN
}

/// A dataset in memory.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// χ, `N × NUM_SLOTS × CHI_DIM`.
    pub chi: Vec<f32>,
    /// β, `N × NUM_BETAS`.
    pub beta: Vec<f32>,
    /// Metadata.
    pub meta: Vec<SegmentMeta>,
}

#[derive(Serialize, Deserialize)]
struct Sidecar {
    constants: serde_json::Value,
    count: usize,
    segments: Vec<SegmentMeta>,
}

impl Dataset {
    /// Number of segments.
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// χ of segment `i`.
    pub fn chi_of(&self, i: usize) -> &[f32] {
        &self.chi[i * NUM_SLOTS * CHI_DIM..(i + 1) * NUM_SLOTS * CHI_DIM]
    }

    /// β of segment `i`.
    pub fn beta_of(&self, i: usize) -> [f32; NUM_BETAS] {
        std::array::from_fn(|k| self.beta[i * NUM_BETAS + k])
    }

    /// Indices of the training or test split.
    pub fn split(&self, test: bool) -> Vec<usize> {
        (0..self.len())
            .filter(|&i| self.meta[i].test == test)
            .collect()
    }

    /// Indices of the training or test split whose segments come from `origin`.
    pub fn split_of(&self, test: bool, origin: Origin) -> Vec<usize> {
        self.split(test)
            .into_iter()
            .filter(|&i| origin.admits(&self.meta[i]))
            .collect()
    }

    /// The test segments of `origin`, for an evaluation of the dataset at `path`.
    ///
    /// # Errors
    /// None of that origin.
    pub fn test_of(&self, origin: Origin, path: &Path) -> Result<Vec<usize>, Error> {
        let test = self.split_of(true, origin);
        if test.is_empty() {
            return Err(Error::Usage(format!(
                "{}: no test segments of origin {}",
                path.display(),
                origin.name()
            )));
        }
        Ok(test)
    }

    /// Writes `path` (safetensors) and `path.json`.
    ///
    /// # Errors
    /// Write failures.
    pub fn save(&self, path: &Path) -> Result<(), Error> {
        let n = self.len();
        let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let chi = bytes(&self.chi);
        let beta = bytes(&self.beta);
        let test: Vec<u8> = self
            .meta
            .iter()
            .flat_map(|m| (m.test as i32).to_le_bytes())
            .collect();
        let views = vec![
            (
                "chi".to_string(),
                safetensors::tensor::TensorView::new(
                    safetensors::Dtype::F32,
                    vec![n, NUM_SLOTS, CHI_DIM],
                    &chi,
                )
                .map_err(|e| Error::encode("dataset", e))?,
            ),
            (
                "beta".to_string(),
                safetensors::tensor::TensorView::new(
                    safetensors::Dtype::F32,
                    vec![n, NUM_BETAS],
                    &beta,
                )
                .map_err(|e| Error::encode("dataset", e))?,
            ),
            (
                "test".to_string(),
                safetensors::tensor::TensorView::new(safetensors::Dtype::I32, vec![n], &test)
                    .map_err(|e| Error::encode("dataset", e))?,
            ),
        ];
        let data = safetensors::serialize(views, None).map_err(|e| Error::encode("dataset", e))?;
        write_bytes_atomic(path, &data)?;
        let side = Sidecar {
            constants: constants_json(),
            count: n,
            segments: self.meta.clone(),
        };
        let text = serde_json::to_string_pretty(&side).map_err(|e| Error::encode("dataset", e))?;
        write_bytes_atomic(&sidecar_path(path), text.as_bytes())?;
        Ok(())
    }

    /// Reads a dataset written by [`Dataset::save`].
    ///
    /// # Errors
    /// Missing or inconsistent files; χ constants other than this build's.
    pub fn load(path: &Path) -> Result<Self, Error> {
        let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
        let t = TensorFile::parse(&bytes, path).map_err(DatasetError::from)?;
        let n = t
            .shape("beta")
            .map_err(DatasetError::from)?
            .first()
            .copied()
            .unwrap_or(0);
        let chi = t
            .f32s("chi", &[n, NUM_SLOTS, CHI_DIM])
            .map_err(DatasetError::from)?;
        let beta = t
            .f32s("beta", &[n, NUM_BETAS])
            .map_err(DatasetError::from)?;
        let test = t.i32s("test", &[n]).map_err(DatasetError::from)?;
        let sp = sidecar_path(path);
        let text = std::fs::read_to_string(&sp).map_err(|e| DatasetError::io(&sp, e))?;
        let side: Sidecar = serde_json::from_str(&text)
            .map_err(|e| DatasetError::format(&sp, format!("line {}", e.line()), e.to_string()))?;
        if side.constants != constants_json() {
            return Err(DatasetError::format(
                &sp,
                "constants",
                "χ constants differ from this build's: rebuild the dataset",
            )
            .into());
        }
        if side.segments.len() != n {
            return Err(DatasetError::format(
                &sp,
                "segments",
                format!("{} records for {n} segments", side.segments.len()),
            )
            .into());
        }
        if side
            .segments
            .iter()
            .zip(&test)
            .any(|(m, t)| m.test != (*t != 0))
        {
            return Err(DatasetError::format(
                &sp,
                "segments",
                "test flags disagree with the tensor file",
            )
            .into());
        }
        Ok(Self {
            chi,
            beta,
            meta: side.segments,
        })
    }
}

/// `DATASET.json` beside `DATASET`.
pub fn sidecar_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

/// Writes segment `index` of the dataset at `path` as 100 meshes `out/frame_XXX.ply` (canonical
/// frame, shipped body model); the folder appears whole and an existing non-empty one is never
/// replaced. Returns the number of meshes and the segment's motion type.
///
/// # Errors
/// An unreadable dataset, an index out of range, write failures.
pub fn show_segment(path: &Path, index: usize, out: &Path) -> Result<(usize, String), Error> {
    let model = BodyModel::shipped()?;
    let d = Dataset::load(path)?;
    if index >= d.len() {
        return Err(Error::Usage(format!(
            "segment index {index}: the dataset has {} segments",
            d.len()
        )));
    }
    let m = crate::motion::chi::decode(d.chi_of(index)).to_motion(d.beta_of(index));
    let n =
        crate::io::atomic::write_dir_atomic(out, crate::io::atomic::Replace::OnlyIfEmpty, |tmp| {
            Ok(m.write_meshes(&model, tmp, "frame")?)
        })?;
    Ok((n, d.meta[index].motion_type.clone()))
}
