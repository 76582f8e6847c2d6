//! complete4d: dense, complete 4D body mesh sequences from sparse studio captures.
//!
//! A capture (multi-view point clouds per frame and/or C3D marker trajectories) is read
//! ([`io`], [`capture`]) and summarised ([`report`]). Each stage lives in its own module and data
//! flows one way: io → capture → body/decoder → fit → fill (gap-filled markers) → report.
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
pub mod fill;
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
