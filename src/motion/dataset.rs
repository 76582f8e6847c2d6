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

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::body::model::{BodyModel, NUM_BETAS};
use crate::error::{DatasetError, Error};
use crate::io::atomic::write_bytes_atomic;
use crate::io::tensors::TensorFile;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS, constants_json, encode, resample_canonical};
use crate::motion::gait::{
    GaitKind, GaitParams, GaitTemplate, generate, random_params, realized_speed, skate_mm_per_cycle,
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
        let real = m.source.starts_with("real");
        match self {
            Origin::All => true,
            Origin::Real => real,
            Origin::Generated => !real,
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

/// What `dataset build` does.
#[derive(Debug, Clone)]
pub struct BuildOptions {
    /// Segments in total.
    pub count: usize,
    /// Seed.
    pub seed: u64,
    /// Real clips (BVH) for calibration and real training cycles.
    pub calibration_bvh: Vec<BvhSource>,
    /// More real clips (BVH): training cycles, or test cycles for the subjects below. They do not
    /// calibrate the generator.
    pub real_bvh: Vec<BvhSource>,
    /// CMU subjects whose clips in `real_bvh` are test data only (each cycle once, as captured).
    pub test_subjects: Vec<u32>,
    /// Augmented copies per real training cycle (mirror × time scaling).
    pub real_copies: usize,
    /// Worker threads.
    pub threads: usize,
}

fn type_name(p: &GaitParams) -> String {
    use crate::motion::gait::Direction;
    let base = match (p.kind, p.direction) {
        (GaitKind::Run, _) => "run",
        (GaitKind::Walk, Direction::Forward) => "walk",
        (GaitKind::Walk, Direction::Backward) => "walk_backward",
        (GaitKind::Walk, Direction::SideLeft) => "sidestep_left",
        (GaitKind::Walk, Direction::SideRight) => "sidestep_right",
    };
    let arms = match p.arms {
        crate::motion::gait::ArmStyle::Swing(_) => "",
        crate::motion::gait::ArmStyle::CarryHead => "_carry_head",
        crate::motion::gait::ArmStyle::CarryFront => "_carry_front",
        crate::motion::gait::ArmStyle::HandrailLeft
        | crate::motion::gait::ArmStyle::HandrailRight => "_handrail",
    };
    let turn = if p.curvature_per_m.abs() > 0.05 {
        "_turn"
    } else {
        ""
    };
    format!("{base}{turn}{arms}")
}

/// χ of one generated cycle (the second of three, as in the dataset) for a mean body.
pub fn generated_chi(template: &GaitTemplate, model: &BodyModel, p: &GaitParams) -> Vec<f32> {
    let g = generate(template, model, [0.0; NUM_BETAS], p, 3);
    let start = g.cycle_s as f64;
    encode(&resample_canonical(&g.motion, model, start, 2.0 * start))
}

/// A generated segment: χ, β and metadata.
type Generated = (Vec<f32>, [f32; NUM_BETAS], SegmentMeta);

/// One generated segment (deterministic in `seed` and `index`).
pub fn generated_segment(
    template: &GaitTemplate,
    model: &BodyModel,
    seed: u64,
    index: u64,
) -> (Vec<f32>, [f32; NUM_BETAS], SegmentMeta) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index);
    let subject = rng.random_range(0..SUBJECTS);
    let mut srng = ChaCha8Rng::seed_from_u64(seed ^ (subject << 20) ^ 0xB0D7);
    let beta: [f32; NUM_BETAS] = std::array::from_fn(|_| StandardNormal.sample(&mut srng));
    let mut p = random_params(&mut rng);
    p.style_seed = subject;
    let g = generate(template, model, beta, &p, 3);
    let start = g.cycle_s as f64;
    let end = 2.0 * g.cycle_s as f64;
    let seg = g
        .motion
        .slice(g.samples_per_cycle, 2 * g.samples_per_cycle + 1);
    let slots = resample_canonical(&g.motion, model, start, end);
    let meta = SegmentMeta {
        source: "generated".into(),
        motion_type: type_name(&p),
        speed_m_s: realized_speed(&seg, model),
        duration_s: slots.duration_s(),
        skate_mm: skate_mm_per_cycle(&seg, model, 0.015, g.cycle_s as f64),
        skate_5mm: skate_mm_per_cycle(&seg, model, 0.005, g.cycle_s as f64),
        test: subject >= SUBJECTS - TEST_SUBJECTS,
        subject,
        params: Some(p),
    };
    (encode(&slots), beta, meta)
}

/// Builds a dataset; also returns the generator template and what each real clip gave.
///
/// # Errors
/// Unreadable real clips, or skeletons that cannot be retargeted.
pub fn build(
    model: &BodyModel,
    opts: &BuildOptions,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(Dataset, GaitTemplate, Vec<ClipReport>), Error> {
    let calibration = opts
        .calibration_bvh
        .iter()
        .map(|c| real_clip(c, model))
        .collect::<Result<Vec<_>, _>>()?;
    let cycles: Vec<_> = calibration.iter().flat_map(RealClip::flat).collect();
    let template = calibrate_template(&cycles, model);
    let (clips, mut reports) = training_clips(calibration, opts, model)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x4EA1);
    let mut bodies = ChaCha8Rng::seed_from_u64(opts.seed ^ 0xB0D1E5);
    let mut chi = Vec::new();
    let mut beta = Vec::new();
    let mut meta = Vec::new();
    for (c, b, m) in real_segments(
        &clips,
        &mut reports,
        opts.real_copies,
        opts.count,
        model,
        &mut rng,
        &mut bodies,
    ) {
        chi.extend(c);
        beta.extend(b);
        meta.push(m);
    }
    let n_real = meta.len();
    let n_gen = opts.count.saturating_sub(n_real);
    let threads = opts.threads.max(1);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let chunks: Vec<Vec<Generated>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let template = &template;
                let done = &done;
                s.spawn(move || {
                    (t..n_gen)
                        .step_by(threads)
                        .map(|i| {
                            let r = generated_segment(template, model, opts.seed, i as u64);
                            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                            progress(n_real + d);
                            r
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_default())
            .collect()
    });
    // Interleave back into index order (deterministic whatever the thread timing).
    let mut iters: Vec<_> = chunks.into_iter().map(|c| c.into_iter()).collect();
    for i in 0..n_gen {
        if let Some((c, b, m)) = iters[i % threads].next() {
            chi.extend(c);
            beta.extend(b);
            meta.push(m);
        }
    }
    if meta.len() != n_real + n_gen {
        return Err(Error::Worker("generator"));
    }
    Ok((Dataset { chi, beta, meta }, template, reports))
}

/// The real clips of a dataset: the calibration clips (training data), then the other real clips
/// sorted by name, each in the test split when its CMU subject is one of `test_subjects`. A clip
/// whose import has doubts, or whose name repeats an earlier clip's, is left out (reported).
fn training_clips(
    calibration: Vec<RealClip>,
    opts: &BuildOptions,
    model: &BodyModel,
) -> Result<(Vec<RealClip>, Vec<ClipReport>), Error> {
    let report = |c: &RealClip| {
        let subject = cmu_subject(&c.name);
        ClipReport {
            clip: c.name.clone(),
            subject,
            test: subject.is_some_and(|s| opts.test_subjects.contains(&s)),
            cycles: c.cycles.len(),
            segments: 0,
            skipped: Vec::new(),
        }
    };
    let mut reports: Vec<ClipReport> = calibration.iter().map(report).collect();
    let mut clips = calibration;
    // The calibration clips stay training data whatever their subject.
    for r in &mut reports {
        r.test = false;
    }
    let mut extra = opts.real_bvh.clone();
    extra.sort_by_key(BvhSource::name);
    let mut left_out = Vec::new();
    for source in &extra {
        let c = real_clip(source, model)?;
        let mut r = report(&c);
        if clips.iter().any(|k| k.name == c.name) {
            r.skipped
                .push("the clip: its name repeats an earlier clip's".into());
            left_out.push(r);
        } else if !c.doubts.is_empty() {
            r.skipped.push(format!(
                "the clip: its import doubts it ({})",
                c.doubts.join("; ")
            ));
            left_out.push(r);
        } else {
            reports.push(r);
            clips.push(c);
        }
    }
    reports.extend(left_out.iter().cloned());
    // Left-out clips have no entry in `clips`; `real_segments` zips the two, so they come last.
    Ok((clips, reports))
}

/// What [`build_to_file`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct BuildSummary {
    /// Segments.
    pub segments: usize,
    /// Of which in the test split.
    pub test: usize,
    /// Wall time (s).
    pub seconds: f64,
    /// Size of the tensor file (bytes).
    pub bytes: u64,
    /// What each real clip gave (calibration clips first).
    pub clips: Vec<ClipReport>,
}

/// Builds a dataset with the shipped body model and writes it to `out` (and the calibrated gait
/// template to `template_out`); `progress(i)` after each segment.
///
/// # Errors
/// Unreadable clips, write failures.
pub fn build_to_file(
    opts: &BuildOptions,
    out: &Path,
    template_out: Option<&Path>,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<BuildSummary, Error> {
    let model = BodyModel::shipped()?;
    let t0 = std::time::Instant::now();
    let (d, template, clips) = build(&model, opts, progress)?;
    d.save(out)?;
    if let Some(t) = template_out {
        let text = crate::error::to_json_pretty(&template, "gait template")?;
        write_bytes_atomic(t, text.as_bytes())?;
    }
    Ok(BuildSummary {
        segments: d.len(),
        test: d.split(true).len(),
        seconds: t0.elapsed().as_secs_f64(),
        bytes: std::fs::metadata(out).map(|m| m.len()).unwrap_or(0),
        clips,
    })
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
