//! `markers_fitted.c3d`'s content: the fitted body's virtual markers (computed by the fill stage,
//! which takes them as its donor).

pub use crate::fill::virtual_markers::{FittedMarkers, fitted_markers};
