//! Groups of flags that several commands share (clap flatten): the data a fit uses, its
//! markers, the decoder, the seed, a JSON copy of the output, and the fit's tuning (priors,
//! placement, refinement), each under its own help heading.

use std::path::PathBuf;

use clap::Args;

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
