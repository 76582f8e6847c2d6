//! Command-line interface (clap derive).

use std::path::PathBuf;

mod dataset;
mod eval;
pub use dataset::DatasetCmd;
pub use eval::{
    EvalBvh, EvalCmd, EvalCompletion, EvalEvents, EvalGaps, EvalReal, EvalRecon, EvalTrial,
};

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

/// Which data a fit uses.
#[derive(Debug, Args)]
#[command(next_help_heading = "Data selection")]
pub struct DataArgs {
    /// Do not use the markers.
    #[arg(long)]
    pub no_markers: bool,
    /// Do not use the scans (markers only).
    #[arg(long)]
    pub no_scans: bool,
    /// Keep only K uniformly spaced frames of each segment (low frame rate).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Keep at most M points per scan (spatial sparsity).
    #[arg(long)]
    pub points_per_scan: Option<usize>,
    /// Observe only the first S seconds of each segment and predict the rest.
    #[arg(long)]
    pub observe_first: Option<f64>,
}

/// Which markers a fit knows and how its labels map to the body.
#[derive(Debug, Args)]
#[command(next_help_heading = "Markers")]
pub struct MarkerArgs {
    /// Marker set (name or TOML path); default: the calibration's, else the shipped set that knows
    /// the most labels. Labels it does not know go to the landmark dictionary, then are attached.
    #[arg(long)]
    pub marker_set: Option<String>,
    /// Do not attach unknown labels (wands, clusters, custom names) after a first fit: ignore them.
    #[arg(long)]
    pub no_attach: bool,
    /// A subject file from `complete4d subject`: its markers as calibrated, its β as the start
    /// and the shape prior's mean (instead of --marker-set).
    #[arg(long, conflicts_with = "marker_set")]
    pub subject: Option<PathBuf>,
}

/// The motion decoder a command uses.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Model and seed")]
pub struct DecoderArg {
    /// Decoder folder; default: the shipped decoder.
    #[arg(id = "decoder", long = "decoder", value_name = "DIR")]
    pub path: Option<PathBuf>,
}

/// The seed of a command's random draws (starts, subsamples, simulated data, gap places).
#[derive(Debug, Clone, Copy, Args)]
#[command(next_help_heading = "Model and seed")]
pub struct SeedArg {
    /// Seed of the random draws.
    #[arg(id = "seed", long = "seed", value_name = "SEED", default_value_t = 1)]
    pub value: u64,
}

/// A JSON copy of what a command prints.
#[derive(Debug, Clone, Args)]
pub struct JsonArg {
    /// Also write the results as JSON.
    #[arg(id = "json", long = "json", value_name = "FILE")]
    pub path: Option<PathBuf>,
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

/// Fit tuning shared by `fit` and the evaluations (defaults: the fit's).
#[derive(Debug, Clone, Default, Args)]
pub struct TuningArgs {
    #[command(flatten)]
    pub priors: PriorArgs,
    #[command(flatten)]
    pub placement: PlacementArgs,
    #[command(flatten)]
    pub refine: RefineArgs,
}

/// The priors' weights.
#[derive(Debug, Clone, Default, Args)]
#[command(next_help_heading = "Priors")]
pub struct PriorArgs {
    /// Weight of the latent prior ‖z‖² (default: the fit's).
    #[arg(long)]
    pub prior_z: Option<f64>,
    /// Weight of the shape prior ‖β‖² (default: the fit's).
    #[arg(long)]
    pub prior_beta: Option<f64>,
}

/// Where the markers sit on the body.
#[derive(Debug, Clone, Default, Args)]
#[command(next_help_heading = "Placement")]
pub struct PlacementArgs {
    /// Marker placement (a displacement per marker) estimated with this prior weight relative to
    /// the marker term: default 0.2 in a fit with markers, 0.05 in a subject calibration (and in
    /// `eval real`'s calibration cycle, whose test fits take this value); 0 uses the set as placed;
    /// larger keeps markers nearer the set's placement.
    #[arg(long)]
    pub placement: Option<f64>,
    /// Robust placement prior: a marker displaced by d costs c²d² / (c² + d²) with this scale c in
    /// mm, so a few markers far from the set's placement (a wand, a misplaced marker) move there
    /// without pulling the shape and the other markers with them (default and `inf`: Gaussian).
    #[arg(long, value_name = "MM")]
    pub placement_scale: Option<f64>,
}

/// The refinement after the prior fit.
#[derive(Debug, Clone, Default, Args)]
#[command(next_help_heading = "Refinement")]
pub struct RefineArgs {
    /// After the prior fit, refine the motion for at most this many L-BFGS iterations on the
    /// markers (0: off; default 1000); with scans and markers the scans' refinement follows it.
    #[arg(long)]
    pub refine: Option<u64>,
    /// The refinement's iteration cap when scans are fitted (default 1200, with markers after
    /// their refinement and without).
    #[arg(long)]
    pub refine_dense: Option<u64>,
    /// Refinement freedom: a residual in at most this many DCT cosines over the 100 slots (default
    /// 24, and at most one per slot with data; 0: χ free per slot).
    #[arg(long)]
    pub refine_basis: Option<usize>,
    /// Refinement stop: relative decrease of the cost over the last 25 iterations (with scans: over
    /// a block of 50) below which it stops (default 0.001).
    #[arg(long)]
    pub refine_tol: Option<f64>,
    /// Refinement: weight of the temporal smoothness (mean squared second difference of χ).
    #[arg(long)]
    pub refine_smooth: Option<f64>,
    /// Refinement: weight of the pull towards the prior fit's χ.
    #[arg(long)]
    pub refine_anchor: Option<f64>,
    /// Refinement runs only when at least this many of the 100 slots carry data (default 1; use
    /// 10 or more with `--refine-basis 0`).
    #[arg(long)]
    pub refine_min_slots: Option<usize>,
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
