//! Refinement (`FitOptions::refine_iters`): after the prior fit, the motion is freed from the
//! decoder — either a residual added to the prior fit's χ in the first K cosines over the slots
//! (`refine_basis` K, K × 124 unknowns, smooth by construction) or χ itself per slot (100 × 124
//! values) — held near the prior fit's χ (anchor) and smooth in time (mean squared second
//! difference), under the same data terms at the coarse stage's resolution, until the cost stops
//! falling (relative decrease over [`REFINE_BLOCK`] iterations below `refine_tol`; see
//! [`crate::fit::stall`]). The motion prior gives the sequence; the refinement follows the data the
//! decoder cannot express. With scans and markers the markers are refined first (an iteration
//! costs a tenth of one with scans) and the scans' refinement starts there. It is skipped when
//! fewer than `refine_min_slots` slots carry data.

use std::sync::Arc;

use crate::capture::align::Alignment;
use crate::fit::builder::ObjectiveBuilder;
use crate::fit::driver::{RunPlan, StageLog, Stop, TOL_COST, run_rounds};
use crate::fit::layout::{Layout, Motion};
use crate::fit::lbfgs::Memory;
use crate::fit::loss_priors::FreeChi;
use crate::fit::options::{DENSE_BLOCK, REFINE_BLOCK};
use crate::fit::stages::Stage;
use crate::fit::stall::Stall;
use crate::fit::weights::{Weights, balanced};
use crate::fit::{FitError, FitOptions};
use crate::motion::chi::CHI_DIM;

/// Refines from the latent-layout point `p` (of `layout`) whose decoded motion is `chi`: L-BFGS
/// (memory [`REFINE_MEMORY`]) until the last [`REFINE_BLOCK`] iterations lowered the cost by less
/// than `refine_tol` of it, or `refine_iters` are spent; with scans in blocks of [`DENSE_BLOCK`]
/// iterations (pairs refreshed before each, the L-BFGS memory carried from block to block) until
/// a block lowers the cost by less than `refine_tol` of it, at most
/// [`FitOptions::refine_iters_scans`]. Returns the refinement-layout
/// point, its χ and the log (the blocks' logs joined).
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
) -> Result<(Vec<f64>, Vec<f32>, Layout, StageLog), FitError> {
    let mut probe = builder.objective(stage, a, Weights::ZERO, layout);
    let mut w = balanced(
        &mut probe,
        p,
        stage.kind.dense(),
        builder.markers.is_some(),
        opts.priors.z,
        opts.priors.beta,
    )?;
    w.prior_z = 0.0;
    let free_layout = layout.refining(opts.refine.basis);
    let mut obj = builder.objective(stage, a, w, free_layout);
    obj.free = Some(FreeChi::new(
        chi,
        opts.refine.basis,
        opts.refine.smooth,
        opts.refine.anchor,
        &obj.device,
    ));
    let obj = Arc::new(obj);
    let motion: Vec<f64> = match free_layout.motion {
        Motion::Residual(k) => vec![0.0; k * CHI_DIM],
        _ => chi.iter().map(|x| *x as f64).collect(),
    };
    let mut q = free_layout.assemble(&motion, &layout.view(p));
    let dense = stage.kind.dense();
    // A handful of frames (at most SPARSE_BASIS cosines), or the marker placement estimated
    // with the motion: a looser fit, as below.
    let sparse = matches!(free_layout.motion, Motion::Residual(k) if k <= SPARSE_BASIS)
        || free_layout.placed_markers > 0;
    let cap = if dense {
        opts.refine.iters_scans
    } else if sparse {
        opts.refine.iters.min(SPARSE_ITERS)
    } else {
        opts.refine.iters
    };
    let memory = if sparse {
        crate::fit::driver::LBFGS_MEMORY
    } else {
        REFINE_MEMORY
    };
    // Without scans one run under the stall rule (the L-BFGS memory kept); with scans blocks of
    // [`DENSE_BLOCK`] iterations, each refreshing the pairs, until a block lowers the cost by less
    // than `refine_tol` of it.
    let stall = (!dense).then_some(Stall {
        window: REFINE_BLOCK,
        rel: opts.refine.tol,
    });
    let block = if dense { DENSE_BLOCK } else { cap };
    let mut log: Option<StageLog> = None;
    let mut spent = 0;
    // One L-BFGS memory over the blocks (see [`run_rounds`]).
    let mut carried = Memory::default();
    while spent < cap {
        let iters = block.min(cap - spent);
        let plan = RunPlan {
            rounds: 1,
            iters,
            robust: (opts.stages.robust_m, opts.stages.robust_m),
            tol_cost: TOL_COST,
            stall,
            memory,
        };
        let (next, run) = run_rounds(obj.clone(), q, plan, 0..1, "refine", &mut carried)?;
        q = next;
        spent += iters;
        let (before, after) = (run.start.total, run.end.total);
        let done = run.stop != Stop::MaxIterations
            || !(before.is_finite() && after.is_finite())
            || before - after < opts.refine.tol * before.abs();
        log = Some(match log {
            None => run,
            Some(l) => join(l, run),
        });
        if done {
            break;
        }
    }
    let log = log.ok_or_else(|| FitError::Optimiser("refinement without iterations".into()))?;
    // χ of the refinement-layout point: χ₀ + B C, or the free χ itself.
    let m = free_layout.view(&q);
    let chi = match obj.free.as_ref().and_then(|f| f.plain.as_ref()) {
        Some(basis) => basis.chi(m.motion()),
        None => m.motion().iter().map(|x| *x as f32).collect(),
    };
    Ok((q, chi, free_layout, log))
}

/// L-BFGS memory of the refinement: its cost is ill-conditioned (a pelvis rotation moves every
/// marker, a wrist's one); 20 pairs reach in 1,500 iterations the cost that 7 reach in 3,000, at
/// 1.3× the time per iteration.
pub const REFINE_MEMORY: usize = 20;

/// The most cosines of a sparse refinement (fewer than 10 filled slots): L-BFGS memory 7 and at
/// most [`SPARSE_ITERS`] iterations. Measured: docs/experiments/2026-12-fit-constants.md.
pub const SPARSE_BASIS: usize = 8;
/// The iteration cap of a sparse refinement.
pub const SPARSE_ITERS: u64 = 600;

/// The cosines a refinement uses with `filled` slots carrying data: at most `k`, and at most one
/// per filled slot (from 5 frames 5 cosines, from 20 frames 20), so that sparse observations are
/// not interpolated by frequencies they cannot determine; 0 stays 0 (χ free per slot). Measured:
/// docs/experiments/2026-12-fit-constants.md.
pub fn basis_for(k: usize, filled: usize) -> usize {
    if k == 0 { 0 } else { k.min(filled).max(1) }
}

/// Two consecutive runs' logs as one.
fn join(mut a: StageLog, b: StageLog) -> StageLog {
    a.iterations += b.iterations;
    a.evaluations += b.evaluations;
    a.stop = b.stop;
    a.failures.extend(b.failures);
    a.non_finite_evaluations += b.non_finite_evaluations;
    if b.end.total < a.end.total {
        a.end = b.end;
    }
    a.seconds += b.seconds;
    a.dense_s += b.dense_s;
    a.model_s += b.model_s;
    a.decoder_s += b.decoder_s;
    a.history.extend(b.history);
    a
}

#[cfg(test)]
mod tests {
    use super::basis_for;

    #[test]
    fn the_basis_has_at_most_one_cosine_per_filled_slot() {
        assert_eq!(basis_for(24, 5), 5);
        assert_eq!(basis_for(24, 20), 20);
        assert_eq!(basis_for(24, 100), 24);
        assert_eq!(basis_for(8, 5), 5);
        assert_eq!(basis_for(8, 9), 8);
        assert_eq!(basis_for(24, 0), 1);
        assert_eq!(basis_for(0, 50), 0);
    }
}
