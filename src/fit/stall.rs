//! A stop rule over a window of iterations: L-BFGS wrapped so that a run ends when its best cost
//! fell by less than a fraction of itself over the last `window` iterations. A rule on one
//! iteration's decrease (argmin's cost tolerance) ends an ill-conditioned run at the first short
//! step, far from the minimum: the refinement's cost keeps falling by about 1 % per 25 iterations
//! for over a thousand iterations on real motion.

use argmin::core::{
    Error as ArgminError, KV, Problem, Solver, TerminationReason, TerminationStatus,
};

use crate::fit::lbfgs::FitState;

/// A stall rule: stop when the best cost fell by less than `rel` of itself over `window`
/// iterations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stall {
    /// Iterations looked back over.
    pub window: u64,
    /// Relative decrease below which the run stops.
    pub rel: f64,
}

/// A solver with the stall rule on top of its own stop rules.
pub struct Stalling<S> {
    inner: S,
    rule: Stall,
    best: Vec<f64>,
}

impl<S> Stalling<S> {
    /// The wrapped solver.
    pub fn inner_mut(&mut self) -> &mut S {
        &mut self.inner
    }

    /// `inner` under `rule`.
    pub fn new(inner: S, rule: Stall) -> Self {
        Self {
            inner,
            rule,
            best: Vec::new(),
        }
    }
}

/// Whether the best costs (one per iteration, oldest first) have stalled under `rule`.
pub fn stalled(best: &[f64], rule: Stall) -> bool {
    let w = rule.window as usize;
    if w == 0 || best.len() <= w {
        return false;
    }
    let (then, now) = (best[best.len() - 1 - w], best[best.len() - 1]);
    then.is_finite() && now.is_finite() && then - now < rule.rel * now.abs()
}

impl<O, S: Solver<O, FitState>> Solver<O, FitState> for Stalling<S> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn init(
        &mut self,
        problem: &mut Problem<O>,
        state: FitState,
    ) -> Result<(FitState, Option<KV>), ArgminError> {
        self.inner.init(problem, state)
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<O>,
        state: FitState,
    ) -> Result<(FitState, Option<KV>), ArgminError> {
        self.inner.next_iter(problem, state)
    }

    fn terminate(&mut self, state: &FitState) -> TerminationStatus {
        let own = self.inner.terminate(state);
        if own.terminated() {
            return own;
        }
        self.best.push(state.get_best_cost());
        if stalled(&self.best, self.rule) {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stalls_only_when_the_window_fell_less_than_the_fraction() {
        let rule = Stall {
            window: 3,
            rel: 0.01,
        };
        // 2 % per iteration: never stalls.
        let falling: Vec<f64> = (0..10).map(|i| 0.98f64.powi(i)).collect();
        assert!((1..=falling.len()).all(|n| !stalled(&falling[..n], rule)));
        // One short step does not stop it; three do.
        let steps = [1.0, 0.9, 0.8999, 0.8, 0.7999, 0.79985, 0.7998];
        assert!(!stalled(&steps[..4], rule));
        assert!(stalled(&steps, rule));
        // Too short a history, or no window: no stop.
        assert!(!stalled(&[1.0, 1.0], rule));
        assert!(!stalled(
            &[1.0; 9],
            Stall {
                window: 0,
                rel: 0.5
            }
        ));
    }
}
