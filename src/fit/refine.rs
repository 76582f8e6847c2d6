//! Per-slot refinement (`FitOptions::refine_iters`): after the prior fit, χ itself (100 × 124
//! values) is the unknown, starting from and held near the prior fit's χ (anchor) and smooth in
//! time (mean squared second difference), under the same data terms at the coarse stage's
//! resolution. The motion prior gives the sequence; the refinement follows the data the decoder
//! cannot express. It is skipped when fewer than `refine_min_slots` slots carry data: from 5
//! frames it made the error worse.

use std::sync::Arc;

use crate::capture::align::Alignment;
use crate::fit::builder::ObjectiveBuilder;
use crate::fit::driver::{RunPlan, StageLog, run_stage};
use crate::fit::layout::Layout;
use crate::fit::loss_priors::FreeChi;
use crate::fit::stages::Stage;
use crate::fit::weights::{Weights, balanced};
use crate::fit::{FitError, FitOptions};

/// Rounds of the refinement with scans (pairs refreshed between them); one without.
const DENSE_ROUNDS: usize = 3;

/// Refines from the latent-layout point `p` (of `layout`) whose decoded motion is `chi`; returns
/// the refinement-layout point and the log.
///
/// # Errors
/// An evaluation or run that fails.
pub fn refine(
    builder: &ObjectiveBuilder,
    stage: &Stage,
    a: &Alignment,
    layout: Layout,
    p: &[f64],
    chi: &[f32],
    opts: &FitOptions,
) -> Result<(Vec<f64>, StageLog), FitError> {
    let mut probe = builder.objective(stage, a, Weights::ZERO, layout);
    let mut w = balanced(
        &mut probe,
        p,
        stage.kind.dense(),
        builder.markers.is_some(),
        opts.prior_z,
        opts.prior_beta,
    )?;
    w.prior_z = 0.0;
    let free_layout = layout.refining();
    let mut obj = builder.objective(stage, a, w, free_layout);
    obj.free = Some(FreeChi {
        anchor: chi.to_vec(),
        smooth: opts.refine_smooth,
        anchor_w: opts.refine_anchor,
    });
    let motion: Vec<f64> = chi.iter().map(|x| *x as f64).collect();
    let q = free_layout.assemble(&motion, &layout.view(p));
    let rounds = if stage.kind.dense() { DENSE_ROUNDS } else { 1 };
    let plan = RunPlan {
        rounds,
        iters: opts.refine_iters.div_ceil(rounds as u64),
        robust: (opts.robust_m, opts.robust_m),
    };
    run_stage(Arc::new(obj), q, plan, "refine")
}
