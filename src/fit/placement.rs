//! Marker placement (`FitOptions::placement`): after the first stage, a displacement per marker
//! in the body's rest frame is estimated jointly with the motion, under a Gaussian prior whose
//! weight is a ratio of the balanced marker weight — for subjects whose markers sit elsewhere
//! than the set's rules put them. The displacements then stay in the parameter vector of every
//! later stage and the refinement.

use std::sync::Arc;

use crate::body::markers::MarkerSet;
use crate::capture::align::Alignment;
use crate::fit::FitError;
use crate::fit::builder::ObjectiveBuilder;
use crate::fit::driver::{StageLog, run_stage};
use crate::fit::options::RELAXED_PLACEMENT;
use crate::fit::stages::Stage;
use crate::fit::weights::{Weights, balanced};

/// Runs the placement stage from the latent-layout point `p`; returns the point with its
/// placement block and the log.
///
/// # Errors
/// An evaluation or run that fails.
pub fn estimate_placement(
    builder: &ObjectiveBuilder,
    first: &Stage,
    a: &Alignment,
    p: &[f64],
    prior_z: f64,
    prior_beta: f64,
) -> Result<(Vec<f64>, StageLog), FitError> {
    let plain = builder.layout(false);
    let placed = builder.layout(true);
    let mut probe = builder.objective(first, a, Weights::ZERO, plain);
    let w = balanced(&mut probe, p, first.kind.dense(), true, prior_z, prior_beta)?;
    let obj = builder.objective(first, a, w, placed);
    let p0 = placed.assemble(plain.view(p).motion(), &plain.view(p));
    run_stage(Arc::new(obj), p0, first.plan, "placement")
}

/// The placement prior's weight per marker of `set`: [`RELAXED_PLACEMENT`] for the labels in
/// `relaxed`, 1 for the others; empty when none of `set` is relaxed.
pub fn marker_weights(set: &MarkerSet, relaxed: &[String]) -> Vec<f64> {
    let is_relaxed = |l: &str| relaxed.iter().any(|r| r == l);
    if !set.markers.iter().any(|m| is_relaxed(&m.label)) {
        return Vec::new();
    }
    set.markers
        .iter()
        .map(|m| {
            if is_relaxed(&m.label) {
                RELAXED_PLACEMENT
            } else {
                1.0
            }
        })
        .collect()
}
