//! The stage driver: one run of a stage is `rounds` × (refresh the nearest-neighbour pairs, then
//! L-BFGS with More–Thuente line search for `iters` iterations), the robust Chamfer scale going
//! geometrically from its first to its last value over the rounds. Each round continues from the
//! best point evaluated in the previous one, with the previous round's L-BFGS memory (see
//! [`run_rounds`] for what that gained). A round whose optimiser stops on an error (a line
//! search that fails, a non-finite gradient) ends at the best point so far and the next round goes
//! on from there; the log lists those rounds and the fit reports them as warnings.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{
    Error as ArgminError, Executor, KV, State, TerminationReason, TerminationStatus,
};
use serde::Serialize;

use crate::fit::FitError;
use crate::fit::lbfgs::{Lbfgs, Memory};
use crate::fit::objective::{EvalState, Objective, Terms};
use crate::fit::problem::FitProblem;
use crate::fit::stall::{Stall, Stalling};
use crate::fit::weights::Weights;

/// L-BFGS memory of the prior fit's stages.
pub const LBFGS_MEMORY: usize = 7;

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    /// The iteration budget was spent.
    MaxIterations,
    /// The gradient or cost tolerance was reached.
    Converged,
    /// Another argmin termination reason.
    Other(String),
    /// The optimiser stopped on an error; the best point so far is kept.
    Failed(String),
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stop::MaxIterations => write!(f, "max iterations"),
            Stop::Converged => write!(f, "converged"),
            Stop::Other(s) => write!(f, "{s}"),
            Stop::Failed(s) => write!(f, "stopped: {s}"),
        }
    }
}

impl Serialize for Stop {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One run's record.
#[derive(Debug, Clone, Serialize)]
pub struct StageLog {
    /// Name (the stage, and the start for the first stage).
    pub name: String,
    /// Iterations.
    pub iterations: u64,
    /// Cost evaluations.
    pub evaluations: usize,
    /// Why the last round stopped.
    pub stop: Stop,
    /// Rounds that ended on an optimiser error (the next round goes on from the best point).
    pub failures: Vec<String>,
    /// Evaluations with a non-finite cost (treated as infinite by the line search).
    pub non_finite_evaluations: usize,
    /// Term weights used.
    pub weights: Weights,
    /// Terms at the start.
    pub start: Terms,
    /// Terms at the best point.
    pub end: Terms,
    /// Wall time (s).
    pub seconds: f64,
    /// Of which the dense term: skinning at the scan slots, nearest neighbours, Chamfer and the
    /// skinning's backward (s).
    pub dense_s: f64,
    /// Of which decoder, body model and backward (s), the dense term included.
    pub model_s: f64,
    /// Of `model_s`, the decoder side in burn (decoder, time term, priors, their backward) (s).
    pub decoder_s: f64,
    /// Total cost per evaluation.
    pub history: Vec<f64>,
}

/// How a run is driven.
#[derive(Debug, Clone, Copy)]
pub struct RunPlan {
    /// Rounds of (pair refresh, L-BFGS).
    pub rounds: usize,
    /// L-BFGS iterations per round.
    pub iters: u64,
    /// Robust scale (m) of the first and the last round.
    pub robust: (f32, f32),
    /// An iteration that lowers the cost by less than this ends a round (absolute).
    pub tol_cost: f64,
    /// A window of iterations over which too small a relative decrease ends a round.
    pub stall: Option<Stall>,
    /// L-BFGS memory (pairs kept).
    pub memory: usize,
}

/// The cost tolerance of the fit's stages (they run their iteration budget).
pub const TOL_COST: f64 = 1e-10;

/// Logs every iteration at trace level.
struct TraceObserver {
    name: String,
}

impl<I: State<Float = f64>> Observe<I> for TraceObserver {
    fn observe_iter(&mut self, state: &I, _kv: &KV) -> Result<(), ArgminError> {
        tracing::trace!(
            "{}: iteration {} cost {:.6e} (best {:.6e})",
            self.name,
            state.get_iter(),
            state.get_cost(),
            state.get_best_cost()
        );
        Ok(())
    }
}

/// Runs one stage from `p0` with a fresh L-BFGS memory; returns the best point and the log.
///
/// # Errors
/// Errors of the objective that are not the optimiser's (a worker that stopped, unreadable
/// tensors); an optimiser error only ends the run (see [`Stop::Failed`]).
pub fn run_stage(
    obj: Arc<Objective>,
    p0: Vec<f64>,
    plan: RunPlan,
    name: &str,
) -> Result<(Vec<f64>, StageLog), FitError> {
    run_rounds(
        obj,
        p0,
        plan,
        0..plan.rounds.max(1),
        name,
        &mut Memory::default(),
    )
}

/// Runs rounds `rounds` of a stage's plan from `p0` (the robust scale follows the whole plan's
/// schedule, so that a run of the first rounds continued by one of the rest, with the memory it
/// left, is the whole stage); returns the best point and the log. Measured:
/// docs/experiments/2026-12-fit-constants.md.
///
/// # Errors
/// As [`run_stage`].
pub fn run_rounds(
    obj: Arc<Objective>,
    p0: Vec<f64>,
    plan: RunPlan,
    rounds_run: std::ops::Range<usize>,
    name: &str,
    memory: &mut Memory,
) -> Result<(Vec<f64>, StageLog), FitError> {
    let t0 = Instant::now();
    let state = Arc::new(Mutex::new(EvalState::default()));
    let mut p = p0;
    let mut total_iters = 0;
    let mut stop = Stop::MaxIterations;
    let mut failures = Vec::new();
    let rounds = plan.rounds.max(1);
    let (r0, r1) = plan.robust;
    for round in rounds_run {
        {
            let mut st = state.lock().unwrap_or_else(|e| e.into_inner());
            let f = if rounds > 1 {
                round as f32 / (rounds - 1) as f32
            } else {
                1.0
            };
            st.robust_override = Some(r0 * (r1 / r0).powf(f));
            st.refresh_next = true;
            st.cache = None;
            st.best = None;
        }
        let problem = FitProblem {
            obj: obj.clone(),
            state: state.clone(),
        };
        let lbfgs =
            Lbfgs::new(plan.memory, 1e-7, plan.tol_cost).with_memory(std::mem::take(memory));
        let never = Stall {
            window: 0,
            rel: 0.0,
        };
        let solver = Stalling::new(lbfgs, plan.stall.unwrap_or(never));
        let result = Executor::new(problem, solver)
            .configure(|s| s.param(p.clone()).max_iters(plan.iters))
            .add_observer(
                TraceObserver {
                    name: format!("{name} round {}", round + 1),
                },
                ObserverMode::Always,
            )
            .run();
        match result {
            Ok(mut r) => {
                *memory = r.solver.inner_mut().take_memory();
                let st = &r.state;
                stop = match st.get_termination_status() {
                    TerminationStatus::Terminated(TerminationReason::MaxItersReached) => {
                        Stop::MaxIterations
                    }
                    TerminationStatus::Terminated(TerminationReason::SolverConverged) => {
                        Stop::Converged
                    }
                    TerminationStatus::Terminated(other) => Stop::Other(format!("{other:?}")),
                    TerminationStatus::NotTerminated => Stop::Other("not terminated".into()),
                };
                total_iters += st.get_iter();
            }
            Err(e) => match e.downcast::<FitError>() {
                Ok(fe @ FitError::NonFinite { .. }) => stop = Stop::Failed(fe.to_string()),
                Ok(fe) => return Err(fe),
                Err(other) => stop = Stop::Failed(format!("line search: {other}")),
            },
        }
        let st = state.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((q, _)) = &st.best {
            p = q.clone();
        }
        if let Stop::Failed(why) = &stop {
            failures.push(format!("round {}: {why}", round + 1));
        }
    }
    let st = state.lock().unwrap_or_else(|e| e.into_inner());
    let log = StageLog {
        name: name.into(),
        iterations: total_iters,
        evaluations: st.history.len(),
        stop,
        failures,
        non_finite_evaluations: st.non_finite,
        weights: obj.weights,
        start: st.history.first().copied().unwrap_or_default(),
        end: st
            .history
            .iter()
            .copied()
            .filter(|t| t.total.is_finite())
            .min_by(|a, b| a.total.total_cmp(&b.total))
            .unwrap_or_default(),
        seconds: t0.elapsed().as_secs_f64(),
        dense_s: st.dense_s,
        model_s: st.model_s,
        decoder_s: st.decoder_s,
        history: st.history.iter().map(|t| t.total).collect(),
    };
    Ok((p, log))
}
