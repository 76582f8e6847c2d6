//! A marker set as body points for the fit, in plain Rust with the analytic backward pass: each
//! marker is a point of a triangle (barycentric weights) moved along the triangle's normal by
//! its offset, plus an optional displacement of its own (the subject's placement); its skin
//! weights are the barycentric blend of its corners'.

use crate::body::markers::MarkerSet;
use crate::body::model::{BodyModel, NUM_BETAS};
use crate::body::skin_grad::{ShapeBasis, SkinTable};
use crate::math::{cross3 as cross, sub3 as sub};

/// The markers' rest geometry and skin.
#[derive(Debug, Clone)]
pub struct MarkerPoints {
    /// The corners' rest positions, `[3M]` (three per marker).
    corners: ShapeBasis,
    bary: Vec<[f32; 3]>,
    offset: Vec<f32>,
    /// The markers' skin weights.
    pub skin: SkinTable,
}

impl MarkerPoints {
    /// The markers of `set` on `model` (vertex indices of the full mesh).
    pub fn new(set: &MarkerSet, model: &BodyModel) -> Self {
        let tri: Vec<usize> = set
            .markers
            .iter()
            .flat_map(|k| k.vertices.map(|v| v as usize))
            .collect();
        let w = set.skin_weights(&model.weights, model.num_vertices());
        Self {
            corners: ShapeBasis::vertices(model, Some(&tri)),
            bary: set.markers.iter().map(|k| k.weights).collect(),
            offset: set.markers.iter().map(|k| k.offset_m).collect(),
            skin: SkinTable::from_dense(&w.to_dense(set.markers.len())),
        }
    }

    /// Number of markers.
    pub fn len(&self) -> usize {
        self.offset.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.offset.is_empty()
    }

    /// Rest positions of shape `beta`, displaced by `delta` (`[M]`, m) when given.
    pub fn rest(&self, beta: &[f32; NUM_BETAS], delta: Option<&[[f32; 3]]>) -> Vec<[f32; 3]> {
        let c = self.corners.shape(beta);
        (0..self.len())
            .map(|i| {
                let [a, b, cc] = [c[3 * i], c[3 * i + 1], c[3 * i + 2]];
                let w = self.bary[i];
                let n = cross(&sub(&b, &a), &sub(&cc, &a));
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                let s = if len > 0.0 { self.offset[i] / len } else { 0.0 };
                let d = delta.map_or([0.0; 3], |d| d[i]);
                std::array::from_fn(|k| w[0] * a[k] + w[1] * b[k] + w[2] * cc[k] + s * n[k] + d[k])
            })
            .collect()
    }

    /// Adds the gradient with respect to β of `Σ_i d_i · rest_i` to `d_beta` (the gradient with
    /// respect to a displacement is `d_i` itself).
    pub fn backward(&self, beta: &[f32; NUM_BETAS], d: &[[f32; 3]], d_beta: &mut [f64; NUM_BETAS]) {
        let c = self.corners.shape(beta);
        let mut dc = vec![[0.0f32; 3]; c.len()];
        for (i, g) in d.iter().enumerate() {
            let [a, b, cc] = [c[3 * i], c[3 * i + 1], c[3 * i + 2]];
            let w = self.bary[i];
            for k in 0..3 {
                for a_ in 0..3 {
                    dc[3 * i + k][a_] += w[k] * g[a_];
                }
            }
            let (e1, e2) = (sub(&b, &a), sub(&cc, &a));
            let nraw = cross(&e1, &e2);
            let len = (nraw[0] * nraw[0] + nraw[1] * nraw[1] + nraw[2] * nraw[2]).sqrt();
            if len <= 0.0 {
                continue;
            }
            let n = nraw.map(|x| x / len);
            // rest += off · n with n = c / |c|: dc = off (g − n (n·g)) / |c|.
            let dn = g.map(|x| x * self.offset[i]);
            let nd = n[0] * dn[0] + n[1] * dn[1] + n[2] * dn[2];
            let dcr: [f32; 3] = std::array::from_fn(|k| (dn[k] - n[k] * nd) / len);
            // c = e1 × e2.
            let de1 = cross(&e2, &dcr);
            let de2 = cross(&dcr, &e1);
            for k in 0..3 {
                dc[3 * i][k] -= de1[k] + de2[k];
                dc[3 * i + 1][k] += de1[k];
                dc[3 * i + 2][k] += de2[k];
            }
        }
        self.corners.backward(&dc, d_beta);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyModel;

    #[test]
    fn rest_matches_the_marker_set_and_its_gradient_matches_finite_differences() {
        let model = BodyModel::shipped().unwrap();
        let set = MarkerSet::resolve(
            "qualisys16",
            std::path::Path::new("."),
            model.num_vertices(),
        )
        .unwrap();
        let mp = MarkerPoints::new(&set, &model);
        let beta = [0.5f32, -0.3, 0.2, 0.1, -0.4, 0.3, 0.0, 0.2];
        let (rest_mesh, _) = model.rest(&beta);
        let want = set.rest_positions(&rest_mesh);
        let got = mp.rest(&beta, None);
        for (a, b) in want.iter().zip(&got) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-5, "{a:?} vs {b:?}");
            }
        }
        let coef: Vec<[f32; 3]> = (0..mp.len())
            .map(|i| [(i as f32 * 0.37).sin(), (i as f32 * 0.11).cos(), 0.5])
            .collect();
        let loss = |b: &[f32; NUM_BETAS]| -> f64 {
            mp.rest(b, None)
                .iter()
                .zip(&coef)
                .map(|(x, c)| (0..3).map(|k| x[k] as f64 * c[k] as f64).sum::<f64>())
                .sum()
        };
        let mut g = [0.0f64; NUM_BETAS];
        mp.backward(&beta, &coef, &mut g);
        let h = 1e-2f32;
        for k in 0..NUM_BETAS {
            let mut bp = beta;
            bp[k] += h;
            let mut bm = beta;
            bm[k] -= h;
            let fd = (loss(&bp) - loss(&bm)) / (2.0 * h as f64);
            assert!(
                (fd - g[k]).abs() <= 1e-2 * fd.abs().max(g[k].abs()) + 1e-4,
                "β[{k}]: analytic {} vs finite differences {fd}",
                g[k]
            );
        }
    }
}
