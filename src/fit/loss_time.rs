//! `L_time`: the mean squared difference (s²) between the decoded timestamps of the 100 slots and
//! the slot times of the segment.

use burn::tensor::Tensor;

use crate::fit::FitError;
use crate::fit::objective::{EvalState, Forward, LossTerm, Objective, Terms, scalar, t1};
use crate::motion::chi::{CHI_DIM, MAX_DURATION_S, NUM_SLOTS};

/// The time term.
pub(crate) struct Time;

impl LossTerm for Time {
    fn add(
        &self,
        obj: &Objective,
        f: &Forward,
        _st: &mut EvalState,
        terms: &mut Terms,
    ) -> Result<Option<Tensor<1>>, FitError> {
        if obj.weights.time <= 0.0 {
            return Ok(None);
        }
        let phi = f
            .chi
            .clone()
            .narrow(2, CHI_DIM - 1, 1)
            .reshape([NUM_SLOTS])
            .mul_scalar(MAX_DURATION_S);
        let target = t1(
            &obj.times_s.iter().map(|x| *x as f64).collect::<Vec<_>>(),
            &obj.device,
        );
        let e = phi - target;
        let l = (e.clone() * e).mean();
        terms.time = scalar(l.clone())?;
        Ok(Some(l.mul_scalar(obj.weights.time as f32)))
    }
}
