//! `L_mocap`: the mean squared distance (m²) between the observed markers and the model's marker
//! points (a surface point moved along the normal by the marker's offset, plus the estimated
//! placement displacement when there is one) in the capture frame; missing samples are masked.

use burn::tensor::Tensor;

use crate::fit::FitError;
use crate::fit::objective::{EvalState, Forward, LossTerm, Objective, Terms, scalar};

/// The marker term.
pub(crate) struct Markers;

impl LossTerm for Markers {
    fn add(
        &self,
        obj: &Objective,
        f: &Forward,
        _st: &mut EvalState,
        terms: &mut Terms,
    ) -> Result<Option<Tensor<1>>, FitError> {
        let (Some(mt), Some(obs)) = (&obj.markers, &obj.marker_obs) else {
            return Ok(None);
        };
        if obj.weights.mocap <= 0.0 {
            return Ok(None);
        }
        let m = f.to_capture(match &f.delta {
            Some(dl) => {
                mt.posed_displaced(f.beta.clone(), dl.clone().reshape([mt.len(), 3]), &f.skel)
            }
            None => mt.posed(f.beta.clone(), &f.skel),
        });
        let r = (m - obs.positions.clone()) * obs.mask.clone();
        let l = (r.clone() * r).sum().div_scalar(obs.count.max(1.0));
        terms.mocap = scalar(l.clone())?;
        Ok(Some(l.mul_scalar(obj.weights.mocap as f32)))
    }
}
