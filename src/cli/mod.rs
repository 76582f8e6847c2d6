//! Command-line interface (clap derive).

use std::path::PathBuf;

mod dataset;
mod eval;
pub use dataset::DatasetCmd;
mod groups;

pub use eval::{
    EvalBvh, EvalCmd, EvalCompletion, EvalEvents, EvalGaps, EvalReal, EvalRecon, EvalTrial,
};
pub use groups::*;

use clap::{Args, Parser, Subcommand};

/// complete4d: dense, complete 4D body mesh sequences from sparse studio captures.
#[derive(Debug, Parser)]
#[command(name = "complete4d", version, about, long_about = None)]
pub struct Cli {
    /// Logging.
    #[command(flatten)]
    pub log: LogArgs,
    /// What to do.
    #[command(subcommand)]
    pub cmd: Command,
}

/// Logging verbosity.
#[derive(Debug, Args)]
pub struct LogArgs {
    /// More log output (-v: debug, -vv: trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Only errors; no progress bars.
    #[arg(short, long, global = true)]
    pub quiet: bool,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Summarise a capture folder, a scan folder, a C3D or a PLY file.
    Inspect(InspectArgs),
    /// Write a body mesh (rest or posed), its joints and optionally its markers.
    Body(BodyArgs),
    /// Simulate a studio capture (scans, markers, calibration, segments) with ground truth.
    Synth(SynthArgs),
    /// Complete a capture: a dense 100-frame mesh sequence per segment.
    Fit(FitArgs),
    /// Calibrate a subject from markers: β and every marker's place on the body, written as a
    /// marker set with the subject's shape (reuse with `fit --subject`).
    Subject(SubjectArgs),
    /// Fit every capture of a manifest (resumable; shardable for cluster job arrays).
    Batch(BatchArgs),
    /// Evaluations that print tables.
    #[command(subcommand)]
    Eval(EvalCmd),
    /// Train the motion decoder (two phases, and a real-weighted third when configured) on a dataset.
    Train(TrainArgs),
    /// Decode random motions from the latent prior for a body shape.
    Sample(SampleArgs),
    /// Encode two motions, interpolate z and β linearly, decode.
    Interpolate(InterpolateArgs),
    /// Build, summarise or look at motion datasets.
    #[command(subcommand)]
    Dataset(DatasetCmd),
    /// Print a shell completion script (source it, or put it where the shell looks).
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Print the man page, or write one page per command into a folder.
    Man {
        /// Folder for complete4d.1 and a page per subcommand (complete4d-fit.1, …).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// `batch` arguments.
#[derive(Debug, Args)]
pub struct BatchArgs {
    /// Manifest: a list of capture folders (one per line) or a TOML file with per-entry settings.
    pub manifest: PathBuf,
    /// Output folder (one folder per entry).
    #[arg(short, long)]
    pub out: PathBuf,
    /// Take the I-th of N shares of the entries (round robin), e.g. for a SLURM job array.
    #[arg(long, default_value = "1/1")]
    pub shard: complete4d::batch::Shard,
    /// Entries fitted at once.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Threads per entry.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    #[command(flatten)]
    pub decoder: DecoderArg,
}

/// `fit` arguments.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// Capture folder.
    pub capture: PathBuf,
    /// Output folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Segment START_S:END_S in capture time (repeatable); default: segments.toml, else the whole
    /// trial cut into gait cycles and stitched into OUT/trial/.
    #[arg(long)]
    pub segment: Vec<String>,
    /// Output rate of the stitched trial (Hz); default: the scanner's (the mocap's without scans).
    #[arg(long)]
    pub rate: Option<f64>,
    #[command(flatten)]
    pub data: DataArgs,
    #[command(flatten)]
    pub markers: MarkerArgs,
    #[command(flatten)]
    pub tuning: TuningArgs,
    #[command(flatten)]
    pub decoder: DecoderArg,
    #[command(flatten)]
    pub seed: SeedArg,
}

/// `subject` arguments.
#[derive(Debug, Args)]
pub struct SubjectArgs {
    /// Captures of the subject (capture folders or bare C3D files).
    #[arg(required = true)]
    pub captures: Vec<PathBuf>,
    /// Output subject file (TOML).
    #[arg(short, long)]
    pub out: PathBuf,
    /// Segment START_S:END_S to use in every capture (repeatable); default: each capture's
    /// segments.toml, else its first gait cycles from the markers.
    #[arg(long)]
    pub segment: Vec<String>,
    /// Gait cycles per capture when they are found from the markers.
    #[arg(long, default_value_t = 2)]
    pub cycles: usize,
    /// Calibration passes, each with the placement prior centred on the pass before's
    /// placement (1: one fit per segment).
    #[arg(long, default_value_t = complete4d::subject::CALIBRATION_PASSES,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=10))]
    pub passes: usize,
    /// Marker set for the labels (name or TOML path); default as for `fit`.
    #[arg(long)]
    pub marker_set: Option<String>,
    /// Do not attach unknown labels.
    #[arg(long)]
    pub no_attach: bool,
    /// Subject name (default: the output file's stem).
    #[arg(long)]
    pub name: Option<String>,
    #[command(flatten)]
    pub decoder: DecoderArg,
    /// Fit tuning (the placement prior defaults to 0.05 here).
    #[command(flatten)]
    pub tuning: TuningArgs,
    #[command(flatten)]
    pub seed: SeedArg,
}

/// `sample` arguments.
#[derive(Debug, Args)]
pub struct SampleArgs {
    /// Body shape: 8 comma-separated coefficients (default: the mean shape).
    #[arg(long, allow_hyphen_values = true)]
    pub beta: Option<String>,
    /// Number of motions.
    #[arg(long, default_value_t = 4)]
    pub count: usize,
    #[command(flatten)]
    pub seed: SeedArg,
    #[command(flatten)]
    pub decoder: DecoderArg,
    /// Output folder (sample_NN/ per motion).
    #[arg(short, long)]
    pub out: PathBuf,
}

/// `interpolate` arguments.
#[derive(Debug, Args)]
pub struct InterpolateArgs {
    /// First motion: DATASET:INDEX, a BVH file, or gen:key=value,… (as `synth --motion`).
    pub a: String,
    /// Second motion.
    pub b: String,
    /// Points along the path, both ends included.
    #[arg(long, default_value_t = 8)]
    pub steps: usize,
    /// Body shape for BVH and generator motions (dataset segments carry their own).
    #[arg(long, allow_hyphen_values = true)]
    pub beta: Option<String>,
    #[command(flatten)]
    pub decoder: DecoderArg,
    /// Output folder (step_NN/ per point).
    #[arg(short, long)]
    pub out: PathBuf,
}

/// `train` arguments.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset built by `dataset build`.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Training settings (TOML; fields of `TrainConfig`, all optional).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder (decoder.safetensors, decoder.json, loss curves, checkpoints/).
    #[arg(short, long, default_value = "models/decoder")]
    pub out: PathBuf,
    /// Resume from a checkpoint folder (its stored configuration is used; `--config` is ignored).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Override the phase-1 epochs.
    #[arg(long)]
    pub epochs_phase1: Option<usize>,
    /// Override the phase-2 epochs.
    #[arg(long)]
    pub epochs_phase2: Option<usize>,
    /// Override the phase-3 epochs (real-weighted fine-tuning; 0: none).
    #[arg(long)]
    pub epochs_phase3: Option<usize>,
}

/// `synth` arguments.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// FILE.bvh, DATASET:INDEX, or gen:kind=walk|run,dir=forward|backward|side_left|side_right,speed=…,curvature=…,arms=…,lean=…,subject=…
    #[arg(long, default_value = "gen:speed=1.3")]
    pub motion: String,
    /// How to import a BVH motion.
    #[command(flatten)]
    pub bvh: BvhArgs,
    /// Truth-model phenotype (gender=…,age=…,…); default: a random adult drawn from the seed.
    #[arg(long, conflicts_with = "beta")]
    pub phenotype: Option<String>,
    /// A fitting-model shape instead of a phenotype (8 numbers).
    #[arg(long, allow_hyphen_values = true)]
    pub beta: Option<String>,
    /// Rig description (TOML); defaults resemble a 24-camera ring at 50 fps with 16 markers at 100 Hz.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    #[command(flatten)]
    pub seed: SeedArg,
    /// Capture duration (s).
    #[arg(long, default_value_t = 2.0)]
    pub duration: f64,
    /// Points per scan frame (overrides the rig).
    #[arg(long)]
    pub points: Option<usize>,
    /// Scanner rate (Hz, overrides the rig).
    #[arg(long)]
    pub rate: Option<f64>,
    /// No markers.c3d.
    #[arg(long)]
    pub no_markers: bool,
    /// Do not write truth/meshes/*.ply (truth.json is always written).
    #[arg(long)]
    pub no_truth_meshes: bool,
    /// Output capture folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Also write a PNG of the middle frame from three views.
    #[arg(long)]
    pub picture: Option<PathBuf>,
}

/// `body` arguments.
#[derive(Debug, Args)]
pub struct BodyArgs {
    /// Shape coefficients of the fitting model: 8 comma-separated numbers (β ~ N(0, I)).
    #[arg(long, conflicts_with = "phenotype", allow_hyphen_values = true)]
    pub beta: Option<String>,
    /// Anny phenotype sliders: gender=…,age=…,muscle=…,weight=…,height=…,proportions=… (0..1; age -1/3..1).
    #[arg(long)]
    pub phenotype: Option<String>,
    /// With --phenotype: use Anny's exact shape model instead of the 8-dim fitting space.
    #[arg(long, requires = "phenotype")]
    pub exact: bool,
    /// Pose JSON: {"translation_m": [..], "axis_angle": {"left_knee": [rx, ry, rz], …}, "matrix": {…}}.
    #[arg(long)]
    pub pose: Option<PathBuf>,
    /// Marker set to place (qualisys16, plugin_gait, helen_hayes, biogesta17, or a TOML path); needs --joints-out.
    #[arg(long, requires = "joints_out")]
    pub markers: Option<String>,
    /// Output mesh (binary PLY).
    #[arg(short, long)]
    pub out: PathBuf,
    /// Output joints (names, parents, positions in metres) and markers, as JSON.
    #[arg(long)]
    pub joints_out: Option<PathBuf>,
}

/// `inspect` arguments.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A capture folder (with calib.toml), a scan folder, a .c3d, .bvh or .ply file.
    pub path: PathBuf,
    /// How to import a BVH file.
    #[command(flatten)]
    pub bvh: BvhArgs,
    /// Print a machine-readable JSON report on stdout.
    #[arg(long)]
    pub json: bool,
    /// Scanner rate for a bare scan folder (Hz); a capture folder's calib.toml says its own.
    #[arg(long, default_value_t = 50.0)]
    pub rate: f64,
}

/// How to import BVH files.
#[derive(Debug, Clone, clap::Args, Default)]
pub struct BvhArgs {
    /// BVH units: metres per file unit (e.g. 0.01 for cm, 0.0254 for inches); default: from the
    /// skeleton's height.
    #[arg(long, value_name = "M_PER_UNIT")]
    pub bvh_units: Option<f32>,
    /// BVH frame rate (Hz) overriding the file's Frame Time.
    #[arg(long, value_name = "HZ")]
    pub bvh_rate: Option<f64>,
    /// Joint map for BVH skeletons the names do not map: a TOML `[joints]` table of body-model
    /// joint (pelvis, left_hip, …, right_wrist) = file joint name.
    #[arg(long, value_name = "FILE.toml")]
    pub joint_map: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn every_command_line_is_well_formed() {
        // Unique argument ids and flags, valid defaults, in every subcommand.
        super::Cli::command().debug_assert();
    }
}
