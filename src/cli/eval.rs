//! The `eval` subcommands' arguments.

use super::*;

/// `eval` subcommands.
#[derive(Debug, Subcommand)]
pub enum EvalCmd {
    /// Reconstruction of the test split: PCA baseline and decoders (vertex, joint, time errors).
    Recon(EvalRecon),
    /// Completion of simulated captures of test motions over the seed's Table-1 grid.
    Completion(EvalCompletion),
    /// Markers-only completion of real gait trials: calibration on one gait cycle, held-out
    /// markers on the next.
    Real(EvalReal),
    /// Gap filling of real trials: seeded artificial gaps filled by complete4d and, in the same
    /// run, by a cubic spline, the Gløersen–Federolf PCA fill and a rigid-body fill.
    Gaps(EvalGaps),
    /// How BVH files import: convention, units, clock, speed and stance-foot travel before and
    /// after retargeting, one row per file.
    Bvh(EvalBvh),
    /// Gait events detected from the markers against the C3D files' own EVENT groups.
    Events(EvalEvents),
    /// Whole-trial completion of a simulated long capture (default: a 9 s turning walk with a
    /// 1.5 s stop; no segments given) against its truth.
    Trial(EvalTrial),
}

/// `eval recon` arguments.
#[derive(Debug, clap::Args)]
pub struct EvalRecon {
    /// Dataset.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Decoder folders to compare (label=DIR or DIR; `shipped` is the embedded decoder, the default).
    #[arg(long)]
    pub decoder: Vec<complete4d::decoder::eval::DecoderSpec>,
    /// Evaluate at most this many test segments.
    #[arg(long)]
    pub max: Option<usize>,
    /// Which test segments: all, real (retargeted BVH cycles) or generated.
    #[arg(long, default_value = "all")]
    pub origin: complete4d::motion::dataset::Origin,
    #[command(flatten)]
    pub json: JsonArg,
}

/// `eval completion` arguments.
#[derive(Debug, clap::Args)]
pub struct EvalCompletion {
    /// Dataset (its test split provides the motions).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Number of test segments.
    #[arg(long, default_value_t = 8)]
    pub count: usize,
    #[command(flatten)]
    pub decoder: DecoderArg,
    /// Grid: full (the seed's), quick (100 frames, M = 0 and 10000 only), or cells
    /// POINTS:FRAMES:m|n separated by commas (m: with markers, n: without).
    #[arg(long, default_value = "full")]
    pub grid: complete4d::eval::completion::Grid,
    /// Work folder for the simulated captures.
    #[arg(long, default_value = "target/eval-completion")]
    pub work: PathBuf,
    #[command(flatten)]
    pub seed: SeedArg,
    /// Which test segments: all, real (retargeted BVH cycles) or generated.
    #[arg(long, default_value = "all")]
    pub origin: complete4d::motion::dataset::Origin,
    /// The simulated subjects' own marker placement: each marker moved over the skin from
    /// where the set puts it, standard deviation per tangent axis (mm; default 0: on the set).
    #[arg(long, default_value_t = 0.0)]
    pub placement_error: f32,
    /// The simulated subjects wear a skirt this long from the waist (m; default 0: none), which
    /// the scanner sees instead of their legs.
    #[arg(long, default_value_t = 0.0, value_name = "M")]
    pub skirt: f32,
    /// Only this test segment of the first `--count` (its dataset index, as the tables name
    /// it; repeatable): the same simulated capture and seed as in the whole run.
    #[arg(long = "segment", value_name = "INDEX")]
    pub segments: Vec<usize>,
    /// Keep the simulated captures in the work folder (to rerun `fit` on them).
    #[arg(long)]
    pub keep: bool,
    #[command(flatten)]
    pub json: JsonArg,
    /// Fit tuning.
    #[command(flatten)]
    pub tuning: TuningArgs,
}

/// `eval real` arguments.
#[derive(Debug, clap::Args)]
pub struct EvalReal {
    #[command(flatten)]
    pub decoder: DecoderArg,
    /// A trial FILE.c3d or FILE.c3d=MARKER_SET (repeatable); default: the embedded Walk1,
    /// vicon_zerowire and admarche2 trials.
    #[arg(long)]
    pub trial: Vec<String>,
    #[command(flatten)]
    pub json: JsonArg,
    /// Work folder.
    #[arg(long, default_value = "target/eval-real")]
    pub work: PathBuf,
    /// Fit tuning.
    #[command(flatten)]
    pub tuning: TuningArgs,
}

/// `eval gaps` arguments.
#[derive(Debug, clap::Args)]
pub struct EvalGaps {
    #[command(flatten)]
    pub decoder: DecoderArg,
    /// A trial FILE.c3d or FILE.c3d=MARKER_SET (repeatable); default: the embedded Walk1,
    /// vicon_zerowire and admarche2 trials.
    #[arg(long)]
    pub trial: Vec<String>,
    /// Gap lengths (s), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = complete4d::eval::gaps::GAP_LENGTHS_S)]
    pub lengths: Vec<f64>,
    #[command(flatten)]
    pub seed: SeedArg,
    #[command(flatten)]
    pub json: JsonArg,
    /// Work folder.
    #[arg(long, default_value = "target/eval-gaps")]
    pub work: PathBuf,
    /// Fit tuning.
    #[command(flatten)]
    pub tuning: TuningArgs,
}

/// `eval bvh` arguments.
#[derive(Debug, clap::Args)]
pub struct EvalBvh {
    /// BVH files.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// How to import them (applies to every file).
    #[command(flatten)]
    pub bvh: BvhArgs,
    #[command(flatten)]
    pub json: JsonArg,
}

/// `eval events` arguments.
#[derive(Debug, clap::Args)]
pub struct EvalEvents {
    /// C3D files with an EVENT group.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    #[command(flatten)]
    pub json: JsonArg,
}

/// `eval trial` arguments.
#[derive(Debug, clap::Args)]
pub struct EvalTrial {
    /// Motion (as `synth --motion`).
    #[arg(long, default_value = "gen:speed=1.2,curvature=0.12,stop=4:1.5")]
    pub motion: String,
    /// Duration (s).
    #[arg(long, default_value_t = 9.0)]
    pub duration: f64,
    /// Scanner points per frame (0: markers only).
    #[arg(long, default_value_t = 10_000)]
    pub points: usize,
    /// Do not use the markers.
    #[arg(long)]
    pub no_markers: bool,
    /// Keep only K uniformly spaced frames of each segment (low frame rate).
    #[arg(long)]
    pub frames: Option<usize>,
    /// How to import a BVH motion.
    #[command(flatten)]
    pub bvh: BvhArgs,
    #[command(flatten)]
    pub decoder: DecoderArg,
    /// Work folder.
    #[arg(long, default_value = "target/eval-trial")]
    pub work: PathBuf,
    #[command(flatten)]
    pub seed: SeedArg,
    #[command(flatten)]
    pub json: JsonArg,
    /// Fit tuning.
    #[command(flatten)]
    pub tuning: TuningArgs,
}
