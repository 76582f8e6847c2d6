//! Term weights. Each data term is weighted so that, at the start of a stage, its gradient with
//! respect to (motion code, β) has unit norm (seed ref. \[42\]); time pulls a quarter as hard; the
//! priors keep the weights of the options. ω = 0 for absent data.

use serde::Serialize;

use crate::fit::FitError;
use crate::fit::objective::{EvalState, Objective};

/// Weights of the terms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Weights {
    /// Dense (Chamfer).
    pub dense: f64,
    /// Markers.
    pub mocap: f64,
    /// Timestamps.
    pub time: f64,
    /// Latent prior.
    pub prior_z: f64,
    /// Shape prior.
    pub prior_beta: f64,
}

impl Weights {
    /// Every weight zero.
    pub const ZERO: Weights = Weights {
        dense: 0.0,
        mocap: 0.0,
        time: 0.0,
        prior_z: 0.0,
        prior_beta: 0.0,
    };
}

/// The share of a data term's pull given to the time term.
const TIME_SHARE: f64 = 0.25;

/// Balanced weights at `p`: the dense and marker terms (where `dense` / `markers`) at a unit
/// gradient norm over the motion code and β, time at a quarter, the priors as given. The
/// objective's own weights are left as they were.
///
/// # Errors
/// An evaluation that fails (see [`Objective::evaluate`]).
pub fn balanced(
    obj: &mut Objective,
    p: &[f64],
    dense: bool,
    markers: bool,
    prior_z: f64,
    prior_beta: f64,
) -> Result<Weights, FitError> {
    let saved = obj.weights;
    let layout = obj.layout;
    let n = layout.beta_range().end;
    // One state for the three evaluations: they are at the same point, so the nearest-neighbour
    // pairs of the first serve the others.
    let mut st = EvalState::refreshing();
    let mut norm_of = |w: Weights| -> Result<f64, FitError> {
        obj.weights = w;
        let (_, g, _) = obj.evaluate(p, &mut st)?;
        Ok(g[..n].iter().map(|x| x * x).sum::<f64>().sqrt())
    };
    let inv = |n: f64| {
        if n.is_finite() && n > 1e-12 {
            1.0 / n
        } else {
            0.0
        }
    };
    let dense_w = if dense {
        inv(norm_of(Weights {
            dense: 1.0,
            ..Weights::ZERO
        })?)
    } else {
        0.0
    };
    let mocap_w = if markers {
        inv(norm_of(Weights {
            mocap: 1.0,
            ..Weights::ZERO
        })?)
    } else {
        0.0
    };
    let time_w = TIME_SHARE
        * inv(norm_of(Weights {
            time: 1.0,
            ..Weights::ZERO
        })?);
    obj.weights = saved;
    Ok(Weights {
        dense: dense_w,
        mocap: mocap_w,
        time: time_w,
        prior_z,
        prior_beta,
    })
}
