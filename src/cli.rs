//! Command-line interface (clap derive).

use std::path::PathBuf;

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
}

/// `inspect` arguments.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A capture folder (with calib.toml), a scan folder, a .c3d or a .ply file.
    pub path: PathBuf,
    /// Print a machine-readable JSON report on stdout.
    #[arg(long)]
    pub json: bool,
    /// Scanner rate for a bare scan folder (Hz); a capture folder's calib.toml says its own.
    #[arg(long, default_value_t = 50.0)]
    pub rate: f64,
}
