//! `L_mocap`: the mean squared distance (m²) between the observed markers and the model's marker
//! points (a surface point moved along the normal by the marker's offset, plus the estimated
//! placement displacement when there is one) in the capture frame; missing samples are masked.
//! The marker points are skinned at the slots with an observation only.

use crate::body::skin_grad::{skin, skin_backward};
use crate::fit::FitError;
use crate::fit::objective::{BodyGrad, BodyTerm, EvalState, Objective, Posed, Terms};

/// The marker term.
pub(crate) struct Markers;

impl BodyTerm for Markers {
    fn add(
        &self,
        obj: &Objective,
        posed: &Posed,
        _st: &mut EvalState,
        terms: &mut Terms,
        grad: &mut BodyGrad,
    ) -> Result<f64, FitError> {
        let (Some(mp), Some(obs)) = (&obj.markers, &obj.marker_obs) else {
            return Ok(0.0);
        };
        if obj.weights.mocap <= 0.0 || mp.is_empty() || mp.len() != obs.markers {
            return Ok(0.0);
        }
        let m = mp.len();
        let frames = &obs.slots;
        let rest = mp.rest(&posed.beta, posed.delta.as_deref());
        let pts = skin(&rest, &mp.skin, &posed.transforms, frames);
        let count = obs.count.max(1.0) as f64;
        let scale = (2.0 * obj.weights.mocap / count) as f32;
        let mut value = 0.0f64;
        let mut g = vec![[0.0f32; 3]; pts.len()];
        for (r, &k) in frames.iter().enumerate() {
            for i in 0..m {
                if !obs.mask[k * m + i] {
                    continue;
                }
                let (x, o) = (pts[r * m + i], obs.positions[k * m + i]);
                let d = [x[0] - o[0], x[1] - o[1], x[2] - o[2]];
                value += d.iter().map(|e| (*e as f64) * (*e as f64)).sum::<f64>();
                g[r * m + i] = d.map(|e| e * scale);
            }
        }
        let value = value / count;
        terms.mocap = value;
        let d_rest = skin_backward(
            &rest,
            &mp.skin,
            &posed.transforms,
            frames,
            &g,
            &mut grad.transforms,
        );
        mp.backward(&posed.beta, &d_rest, &mut grad.beta);
        if !grad.delta.is_empty() {
            for (a, b) in grad.delta.iter_mut().zip(&d_rest) {
                for k in 0..3 {
                    a[k] += b[k];
                }
            }
        }
        Ok(obj.weights.mocap * value)
    }
}
