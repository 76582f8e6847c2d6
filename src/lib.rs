//! complete4d: dense, complete 4D body mesh sequences from sparse studio captures.
//!
//! The public surface is what the `complete4d` binary and a program embedding the pipeline use:
//!
//! - [`pipeline`]: a capture folder or a bare C3D file → fitted segments, the stitched trial and
//!   their files ([`pipeline::run_fit`]); [`batch`] runs many; [`subject`] calibrates a subject;
//! - [`capture`] ([`Capture`]) and [`io`]: reading captures and the file formats (PLY, C3D, BVH,
//!   scan folders) and writing outputs;
//! - [`fit`]: one segment's fit ([`fit::fit_segment`], [`fit::FitOptions`], [`fit::SegmentFit`]);
//! - [`body`], [`motion`], [`decoder`]: the body model, motion data and datasets, the motion prior
//!   and its training;
//! - [`trial`], [`report`]: the whole-trial outputs and the reports; [`synth`]: the simulator;
//!   [`eval`]: the evaluations;
//! - [`error`] ([`Error`], one type per boundary), [`warnings`] ([`Warnings`]), [`math`],
//!   [`backend`].
//!
//! Internals (the solver, the objective's terms, the gap fills, …) are `pub(crate)`. Data flows
//! one way: io → body → motion → capture → decoder → fit → fill → report → trial → pipeline
//! (docs/architecture.md).
//!
//! ```
//! use complete4d::io::ply::{PlyData, encode_ply, parse_ply};
//! let cloud = PlyData { points: vec![[0.0, 0.0, 1.0]], ..Default::default() };
//! let (back, _) = parse_ply(&encode_ply(&cloud), std::path::Path::new("mem.ply"))?;
//! assert_eq!(back.points, cloud.points);
//! # Ok::<(), complete4d::error::PlyError>(())
//! ```

pub mod backend;
pub mod batch;
pub mod body;
pub mod capture;
pub mod decoder;
pub mod error;
pub mod eval;
pub(crate) mod fill;
pub mod fit;
pub mod io;
pub mod math;
pub mod motion;
pub mod pipeline;
pub mod report;
pub mod subject;
pub mod synth;
pub mod trial;
pub mod warnings;

pub use capture::{Capture, CaptureOptions};
pub use error::{Error, Result};
pub use warnings::Warnings;
