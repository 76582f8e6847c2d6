//! Reports: inspection summaries now; meshes, parameters, report.json and plots of fits later.

pub mod inspect;

pub use inspect::{Inspection, inspect};
