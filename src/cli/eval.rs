//! The `eval` subcommands' arguments.

use super::*;

/// `eval` subcommands.
#[derive(Debug, Subcommand)]
pub enum EvalCmd {
    /// Reconstruction of the test split: PCA baseline and decoders (vertex, joint, time errors).
    Recon {
        /// Dataset.
        #[arg(long)]
        dataset: PathBuf,
        /// Decoder folders to compare (label=DIR or DIR; `shipped` is the embedded decoder, the default).
        #[arg(long)]
        decoder: Vec<complete4d::decoder::eval::DecoderSpec>,
        /// Evaluate at most this many test segments.
        #[arg(long)]
        max: Option<usize>,
        /// Which test segments: all, real (retargeted BVH cycles) or generated.
        #[arg(long, default_value = "all")]
        origin: complete4d::motion::dataset::Origin,
        /// Also write the table as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Completion of simulated captures of test motions over the seed's Table-1 grid.
    Completion {
        /// Dataset (its test split provides the motions).
        #[arg(long)]
        dataset: PathBuf,
        /// Number of test segments.
        #[arg(long, default_value_t = 8)]
        count: usize,
        /// Decoder folder; default: the shipped decoder.
        #[arg(long)]
        decoder: Option<PathBuf>,
        /// Grid: full (the seed's), quick (100 frames, M = 0 and 10000 only), or cells
        /// POINTS:FRAMES:m|n separated by commas (m: with markers, n: without).
        #[arg(long, default_value = "full")]
        grid: complete4d::eval::completion::Grid,
        /// Work folder for the simulated captures.
        #[arg(long, default_value = "target/eval-completion")]
        work: PathBuf,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Which test segments: all, real (retargeted BVH cycles) or generated.
        #[arg(long, default_value = "all")]
        origin: complete4d::motion::dataset::Origin,
        /// The simulated subjects' own marker placement: each marker moved over the skin from
        /// where the set puts it, standard deviation per tangent axis (mm; default 0: on the set).
        #[arg(long, default_value_t = 0.0)]
        placement_error: f32,
        /// Only this test segment of the first `--count` (its dataset index, as the tables name
        /// it; repeatable): the same simulated capture and seed as in the whole run.
        #[arg(long = "segment", value_name = "INDEX")]
        segments: Vec<usize>,
        /// Keep the simulated captures in the work folder (to rerun `fit` on them).
        #[arg(long)]
        keep: bool,
        /// Also write every result as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Fit tuning.
        #[command(flatten)]
        tuning: TuningArgs,
    },
    /// Markers-only completion of real gait trials: calibration on one gait cycle, held-out
    /// markers on the next.
    Real {
        /// Decoder folder; default: the shipped decoder.
        #[arg(long)]
        decoder: Option<PathBuf>,
        /// A trial FILE.c3d or FILE.c3d=MARKER_SET (repeatable); default: the embedded Walk1,
        /// vicon_zerowire and admarche2 trials.
        #[arg(long)]
        trial: Vec<String>,
        /// Also write every result as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Work folder.
        #[arg(long, default_value = "target/eval-real")]
        work: PathBuf,
        /// Fit tuning.
        #[command(flatten)]
        tuning: TuningArgs,
    },
    /// Gap filling of real trials: seeded artificial gaps filled by complete4d and, in the same
    /// run, by a cubic spline, the Gløersen–Federolf PCA fill and a rigid-body fill.
    Gaps {
        /// Decoder folder; default: the shipped decoder.
        #[arg(long)]
        decoder: Option<PathBuf>,
        /// A trial FILE.c3d or FILE.c3d=MARKER_SET (repeatable); default: the embedded Walk1,
        /// vicon_zerowire and admarche2 trials.
        #[arg(long)]
        trial: Vec<String>,
        /// Gap lengths (s), comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = complete4d::eval::gaps::GAP_LENGTHS_S)]
        lengths: Vec<f64>,
        /// Seed of the gaps' places.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Also write every result as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Work folder.
        #[arg(long, default_value = "target/eval-gaps")]
        work: PathBuf,
        /// Fit tuning.
        #[command(flatten)]
        tuning: TuningArgs,
    },
    /// How BVH files import: convention, units, clock, speed and stance-foot travel before and
    /// after retargeting, one row per file.
    Bvh {
        /// BVH files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// How to import them (applies to every file).
        #[command(flatten)]
        bvh: BvhArgs,
        /// Also write the table as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Gait events detected from the markers against the C3D files' own EVENT groups.
    Events {
        /// C3D files with an EVENT group.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Also write the table as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Whole-trial completion of a simulated long capture (default: a 9 s turning walk with a
    /// 1.5 s stop; no segments given) against its truth.
    Trial {
        /// Motion (as `synth --motion`).
        #[arg(long, default_value = "gen:speed=1.2,curvature=0.12,stop=4:1.5")]
        motion: String,
        /// Duration (s).
        #[arg(long, default_value_t = 9.0)]
        duration: f64,
        /// Scanner points per frame (0: markers only).
        #[arg(long, default_value_t = 10_000)]
        points: usize,
        /// Do not use the markers.
        #[arg(long)]
        no_markers: bool,
        /// Keep only K uniformly spaced frames of each segment (low frame rate).
        #[arg(long)]
        frames: Option<usize>,
        /// How to import a BVH motion.
        #[command(flatten)]
        bvh: BvhArgs,
        /// Decoder folder; default: the shipped decoder.
        #[arg(long)]
        decoder: Option<PathBuf>,
        /// Work folder.
        #[arg(long, default_value = "target/eval-trial")]
        work: PathBuf,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Also write the result as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Fit tuning.
        #[command(flatten)]
        tuning: TuningArgs,
    },
}
