//! L-BFGS (Nocedal & Wright, algorithm 7.4) as an argmin solver, with argmin's More–Thuente line
//! search, over the fit's `Vec<f64>` parameters. The two-loop recursion works in place with
//! unrolled dot products and keeps ρ = 1 / sᵀy per stored pair: the refinement has about 3,000
//! unknowns and memory 20, where argmin's own L-BFGS (a new vector per operation, every ρ
//! recomputed at every iteration) spent about a third of the refinement's time outside the
//! objective. Stop rules as argmin's: gradient norm below `tol_grad`, or one iteration's cost
//! change below `tol_cost`. A pair with sᵀy ≤ 0 (not positive definite) is not stored.
//!
//! A run can start from an earlier run's stored pairs ([`Memory`]): the rounds of a stage and the
//! blocks of the scans' refinement change the objective only a little between runs (refreshed
//! nearest-neighbour pairs, a narrower robust kernel), and the curvature the pairs carry still
//! holds, where a fresh memory starts every run with a steepest-descent step.

use std::collections::VecDeque;

use argmin::core::{
    CostFunction, Error as ArgminError, Executor, Gradient, IterState, KV, Problem, Solver, State,
    TerminationReason, TerminationStatus,
};
use argmin::solver::linesearch::{LineSearch, MoreThuenteLineSearch};

use crate::fit::FitError;

/// The state of the fit's runs.
pub type FitState = IterState<Vec<f64>, Vec<f64>, (), (), (), f64>;

/// The line search.
type Search = MoreThuenteLineSearch<Vec<f64>, Vec<f64>, f64>;

/// `Σ a_i b_i` in four partial sums (vectorisable; summed in a fixed order).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut s = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            s[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// `y += a x`.
fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (o, v) in y.iter_mut().zip(x) {
        *o += a * v;
    }
}

/// One stored pair (s, y, ρ = 1 / sᵀy).
type Pair = (Vec<f64>, Vec<f64>, f64);

/// The pairs an L-BFGS run stored, oldest first, for a later run over the same unknowns to go on
/// from ([`Lbfgs::with_memory`]); empty by default (a fresh start).
#[derive(Debug, Clone, Default)]
pub struct Memory(VecDeque<Pair>);

/// L-BFGS with memory `m`.
#[derive(Clone)]
pub struct Lbfgs {
    search: Search,
    m: usize,
    /// Stored pairs (s, y, ρ), oldest first.
    pairs: VecDeque<Pair>,
    tol_grad: f64,
    tol_cost: f64,
}

impl Lbfgs {
    /// Memory `m` (at least 1) and the two tolerances.
    pub fn new(m: usize, tol_grad: f64, tol_cost: f64) -> Self {
        Self {
            search: MoreThuenteLineSearch::new(),
            m: m.max(1),
            pairs: VecDeque::new(),
            tol_grad,
            tol_cost,
        }
    }

    /// Starts from the pairs of an earlier run (the newest `m` of them; none that do not match
    /// the start point's size, checked when the run starts).
    pub fn with_memory(mut self, memory: Memory) -> Self {
        self.pairs = memory.0;
        while self.pairs.len() > self.m {
            self.pairs.pop_front();
        }
        self
    }

    /// The stored pairs, for a later run (this solver keeps none).
    pub fn take_memory(&mut self) -> Memory {
        Memory(std::mem::take(&mut self.pairs))
    }

    /// The quasi-Newton direction `−H g` of the two-loop recursion.
    pub fn direction(&self, g: &[f64]) -> Vec<f64> {
        let mut q = g.to_vec();
        let mut alpha = vec![0.0; self.pairs.len()];
        for (i, (s, y, rho)) in self.pairs.iter().enumerate().rev() {
            alpha[i] = rho * dot(s, &q);
            axpy(&mut q, -alpha[i], y);
        }
        if let Some((s, y, _)) = self.pairs.back() {
            let gamma = dot(s, y) / dot(y, y);
            q.iter_mut().for_each(|x| *x *= gamma);
        }
        for (i, (s, y, rho)) in self.pairs.iter().enumerate() {
            let beta = rho * dot(y, &q);
            axpy(&mut q, alpha[i] - beta, s);
        }
        q.iter_mut().for_each(|x| *x = -*x);
        q
    }

    /// Stores the pair of a step from `x0` (gradient `g0`) to `x1` (gradient `g1`).
    fn remember(&mut self, x0: &[f64], x1: &[f64], g0: &[f64], g1: &[f64]) {
        let s: Vec<f64> = x1.iter().zip(x0).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = g1.iter().zip(g0).map(|(a, b)| a - b).collect();
        let sy = dot(&s, &y);
        if !(sy > 0.0 && sy.is_finite()) {
            return;
        }
        if self.pairs.len() == self.m {
            self.pairs.pop_front();
        }
        self.pairs.push_back((s, y, 1.0 / sy));
    }
}

/// A line-search error that is the objective's own (not a failed search) goes up unchanged.
fn objective_error(e: &ArgminError) -> bool {
    e.downcast_ref::<FitError>()
        .is_some_and(|f| !matches!(f, FitError::NonFinite { .. }))
}

impl<O> Solver<O, FitState> for Lbfgs
where
    O: CostFunction<Param = Vec<f64>, Output = f64>
        + Gradient<Param = Vec<f64>, Gradient = Vec<f64>>,
{
    fn name(&self) -> &str {
        "L-BFGS"
    }

    fn init(
        &mut self,
        problem: &mut Problem<O>,
        mut state: FitState,
    ) -> Result<(FitState, Option<KV>), ArgminError> {
        let param = state
            .take_param()
            .ok_or_else(|| FitError::Optimiser("L-BFGS needs a start point".into()))?;
        if self.pairs.iter().any(|(s, _, _)| s.len() != param.len()) {
            self.pairs.clear();
        }
        let cost = match state.get_cost() {
            c if c.is_infinite() => problem.cost(&param)?,
            c => c,
        };
        let grad = match state.take_gradient() {
            Some(g) => g,
            None => problem.gradient(&param)?,
        };
        Ok((state.param(param).cost(cost).gradient(grad), None))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<O>,
        mut state: FitState,
    ) -> Result<(FitState, Option<KV>), ArgminError> {
        let param = state
            .take_param()
            .ok_or_else(|| FitError::Optimiser("L-BFGS state has no point".into()))?;
        let grad = state
            .take_gradient()
            .ok_or_else(|| FitError::Optimiser("L-BFGS state has no gradient".into()))?;
        let cost = state.get_cost();
        let d = self.direction(&grad);
        self.search.search_direction(d);
        let inner = problem
            .take_problem()
            .ok_or_else(|| FitError::Optimiser("L-BFGS lost its problem".into()))?;
        let run = Executor::new(inner, self.search.clone())
            .configure(|c| c.param(param.clone()).gradient(grad.clone()).cost(cost))
            .ctrlc(false)
            .run();
        let mut result = match run {
            Ok(r) => r,
            Err(e) if objective_error(&e) => return Err(e),
            Err(e) => {
                // The problem went with the failed run: a fresh one is not needed, the run ends.
                return Ok((
                    state.param(param).gradient(grad).terminate_with(
                        TerminationReason::SolverExit(format!(
                            "Line search terminated with: '{e}'"
                        )),
                    ),
                    None,
                ));
            }
        };
        let x1 = result
            .state
            .take_param()
            .ok_or_else(|| FitError::Optimiser("line search returned no point".into()))?;
        let c1 = result.state.get_cost();
        problem.consume_problem(result.problem);
        let g1 = problem.gradient(&x1)?;
        self.remember(&param, &x1, &grad, &g1);
        Ok((state.param(x1).cost(c1).gradient(g1), None))
    }

    fn terminate(&mut self, state: &FitState) -> TerminationStatus {
        let small_gradient = state
            .get_gradient()
            .is_some_and(|g| dot(g, g).sqrt() < self.tol_grad);
        if small_gradient || (state.get_prev_cost() - state.get_cost()).abs() < self.tol_cost {
            return TerminationStatus::Terminated(TerminationReason::SolverConverged);
        }
        TerminationStatus::NotTerminated
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An ill-conditioned quadratic `½ Σ c_i (x_i − 1)²` with `c_i` from 1 to 100.
    struct Quadratic(Vec<f64>);

    impl CostFunction for Quadratic {
        type Param = Vec<f64>;
        type Output = f64;
        fn cost(&self, x: &Vec<f64>) -> Result<f64, ArgminError> {
            Ok(x.iter()
                .zip(&self.0)
                .map(|(x, c)| 0.5 * c * (x - 1.0).powi(2))
                .sum())
        }
    }

    impl Gradient for Quadratic {
        type Param = Vec<f64>;
        type Gradient = Vec<f64>;
        fn gradient(&self, x: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
            Ok(x.iter().zip(&self.0).map(|(x, c)| c * (x - 1.0)).collect())
        }
    }

    /// `n` curvatures spread evenly over `decades` powers of ten from 1.
    fn curvatures(n: usize, decades: f64) -> Vec<f64> {
        (0..n)
            .map(|i| 10f64.powf(decades * i as f64 / n as f64))
            .collect()
    }

    #[test]
    fn dot_matches_the_plain_sum() {
        let a: Vec<f64> = (0..103).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..103).map(|i| (i as f64 * 0.11).cos()).collect();
        let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - plain).abs() < 1e-12);
    }

    #[test]
    fn the_two_loop_direction_is_the_inverse_hessian_on_a_quadratic() {
        // After n independent steps on a diagonal quadratic with memory n, the recursion's
        // H equals the inverse Hessian exactly: −H g = −g / c.
        let c = [1.0, 4.0, 9.0];
        let mut solver = Lbfgs::new(3, 0.0, 0.0);
        let g = |x: &[f64]| -> Vec<f64> { x.iter().zip(&c).map(|(x, c)| c * x).collect() };
        let mut x = vec![0.0; 3];
        for k in 0..3 {
            let mut x1 = x.clone();
            x1[k] += 1.0;
            solver.remember(&x, &x1, &g(&x), &g(&x1));
            x = x1;
        }
        let d = solver.direction(&g(&x));
        for k in 0..3 {
            assert!((d[k] + x[k]).abs() < 1e-12, "{d:?}");
        }
    }

    #[test]
    fn a_run_continued_with_the_memory_of_an_earlier_one_is_one_run() {
        // 15 + 15 iterations on an ill-conditioned quadratic, the second run with the first's
        // memory, end where 30 in one run end; continued with a fresh memory they do not.
        let n = 40;
        let c = curvatures(n, 3.0);
        let run = |x0: Vec<f64>, solver: Lbfgs, iters: u64| {
            let mut r = Executor::new(Quadratic(c.clone()), solver)
                .configure(|s| s.param(x0).max_iters(iters))
                .run()
                .unwrap();
            (r.state.take_param().unwrap(), r.solver.take_memory())
        };
        let (whole, _) = run(vec![0.0; n], Lbfgs::new(10, 0.0, 0.0), 30);
        let (x1, memory) = run(vec![0.0; n], Lbfgs::new(10, 0.0, 0.0), 15);
        assert_eq!(memory.0.len(), 10);
        let with = Lbfgs::new(10, 0.0, 0.0).with_memory(memory.clone());
        let (continued, _) = run(x1.clone(), with, 15);
        let (fresh, _) = run(x1, Lbfgs::new(10, 0.0, 0.0), 15);
        let gap = |a: &[f64]| {
            a.iter()
                .zip(&whole)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        assert!(gap(&continued) < 1e-12, "{}", gap(&continued));
        assert!(gap(&fresh) > 1e-6, "{}", gap(&fresh));
        // A memory of other unknowns is dropped when the run starts: a fresh run.
        let mut other = memory;
        other.0.iter_mut().for_each(|(s, _, _)| s.push(0.0));
        let (a, _) = run(
            vec![0.0; n],
            Lbfgs::new(10, 0.0, 0.0).with_memory(other),
            15,
        );
        let (b, _) = run(vec![0.0; n], Lbfgs::new(10, 0.0, 0.0), 15);
        assert_eq!(a, b);
    }

    #[test]
    fn it_solves_an_ill_conditioned_quadratic() {
        let n = 50;
        let c = curvatures(n, 2.0);
        let r = Executor::new(Quadratic(c), Lbfgs::new(10, 1e-10, 0.0))
            .configure(|s| s.param(vec![0.0; n]).max_iters(300))
            .run()
            .unwrap();
        let x = r.state.get_best_param().unwrap();
        let err = x.iter().map(|x| (x - 1.0).abs()).fold(0.0, f64::max);
        assert!(
            err < 1e-6,
            "max error {err} after {} iterations",
            r.state.get_iter()
        );
        assert!(r.state.get_iter() < 300);
    }
}
