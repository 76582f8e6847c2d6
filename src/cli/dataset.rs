//! The `dataset` subcommands' arguments.

use super::*;

/// `dataset` subcommands.
#[derive(Debug, Subcommand)]
pub enum DatasetCmd {
    /// Build a dataset of (β, χ) segments: real CMU cycles (augmented) and generated locomotion.
    Build {
        /// Number of segments.
        #[arg(long, default_value_t = 10_000)]
        count: usize,
        #[command(flatten)]
        seed: SeedArg,
        /// Output file (a .json sidecar is written beside it).
        #[arg(short, long)]
        out: PathBuf,
        /// Real clips used to calibrate the generator and as real training cycles (default: the
        /// embedded CMU 02_01 and 131_01).
        #[arg(long)]
        calibration_bvh: Vec<PathBuf>,
        /// More real clips (BVH, repeatable; any humanoid skeleton): training cycles, or test
        /// cycles when the clip's CMU subject (from its name, `…_07_04`) is in --test-subjects.
        /// A clip whose import has doubts is left out (reported). Only clips whose terms allow a
        /// redistributed model belong in a dataset for shipped weights.
        #[arg(long, num_args = 1..)]
        real_bvh: Vec<PathBuf>,
        /// CMU subjects whose --real-bvh clips are test data only (comma-separated: 7,9).
        #[arg(long, value_delimiter = ',')]
        test_subjects: Vec<u32>,
        /// Augmented copies per real training cycle (original, mirror, then time-scaled).
        #[arg(long, default_value_t = 8)]
        real_copies: usize,
        /// Worker threads.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Also write the calibrated gait template (JSON).
        #[arg(long)]
        template_out: Option<PathBuf>,
    },
    /// Plot hip/knee/ankle angle curves of generated walks against the real calibration cycles.
    GaitPlot {
        /// Output PNG.
        #[arg(short, long)]
        out: PathBuf,
        /// Real clips (as for `build`; default: the embedded CMU 02_01 and 131_01).
        #[arg(long)]
        calibration_bvh: Vec<PathBuf>,
    },
    /// Counts by type and split, duration and speed histograms, foot-skate figures.
    Stats {
        /// The dataset file.
        dataset: PathBuf,
    },
    /// Write one segment as 100 PLY meshes through the body model.
    Show {
        /// The dataset file.
        dataset: PathBuf,
        /// Segment index.
        #[arg(long)]
        index: usize,
        /// Output folder.
        #[arg(short, long)]
        out: PathBuf,
    },
}
