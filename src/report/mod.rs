//! Reports: inspection summaries now; meshes, parameters, report.json and plots of fits later.

pub mod capture_plot;
pub mod fit;
pub(crate) mod floor;
pub mod gait;
pub mod inspect;
pub mod inspect_bvh;
mod inspect_text;
pub mod markers_fitted;
pub(crate) mod preview;
mod summaries;

pub use inspect::{Inspection, inspect};
