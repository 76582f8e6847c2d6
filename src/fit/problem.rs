//! The objective as an argmin problem: cost and gradient are computed together by
//! [`Objective::evaluate`] and cached per parameter vector (argmin asks for them separately);
//! every evaluation is recorded in the shared [`EvalState`] (history, best point, timings).

use std::sync::{Arc, Mutex};

use argmin::core::{CostFunction, Error as ArgminError, Gradient};

use crate::fit::FitError;
use crate::fit::objective::{EvalState, Objective};

/// The argmin problem (shares its state so that the caller reads it after the run).
pub struct FitProblem {
    /// The objective.
    pub obj: Arc<Objective>,
    /// State.
    pub state: Arc<Mutex<EvalState>>,
}

impl FitProblem {
    fn eval_cached(&self, p: &[f64]) -> Result<(f64, Vec<f64>), FitError> {
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((q, c, g, _)) = &st.cache
            && q.as_slice() == p
        {
            return Ok((*c, g.clone()));
        }
        let (c, g, terms) = self.obj.evaluate(p, &mut st)?;
        st.history.push(terms);
        if c < f64::MAX && st.best.as_ref().is_none_or(|b| c < b.1) {
            st.best = Some((p.to_vec(), c));
        }
        st.cache = Some((p.to_vec(), c, g.clone(), terms));
        Ok((c, g))
    }
}

impl CostFunction for FitProblem {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Self::Param) -> Result<f64, ArgminError> {
        Ok(self.eval_cached(p)?.0)
    }
}

impl Gradient for FitProblem {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, p: &Self::Param) -> Result<Vec<f64>, ArgminError> {
        Ok(self.eval_cached(p)?.1)
    }
}
