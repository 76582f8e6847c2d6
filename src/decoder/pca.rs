//! The linear baseline (seed §4.4): PCA on `[χ, β]` with `latent + 8` (72) components, fitted on
//! the training split by a randomised SVD (range finder with two power iterations, Halko et al.
//! 2011), evaluated with the true β.

use burn::tensor::{Device, Distribution, Tensor, TensorData};
use nalgebra::DMatrix;

use crate::body::model::NUM_BETAS;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};
use crate::motion::dataset::Dataset;

/// A fitted PCA.
#[derive(Debug, Clone)]
pub struct Pca {
    mean: Tensor<2>,
    components: Tensor<2>,
    dim: usize,
}

const D: usize = NUM_SLOTS * CHI_DIM + NUM_BETAS;

fn rows(d: &Dataset, idx: &[usize], device: &Device) -> Tensor<2> {
    let mut v = Vec::with_capacity(idx.len() * D);
    for &i in idx {
        v.extend_from_slice(d.chi_of(i));
        v.extend(d.beta_of(i));
    }
    Tensor::from_data(TensorData::new(v, [idx.len(), D]), device)
}

fn orthonormalise(y: Tensor<2>, device: &Device) -> Tensor<2> {
    let [n, k] = y.dims();
    let data = y.into_data().try_to_vec::<f32>().unwrap_or_default();
    let m = DMatrix::<f64>::from_row_iterator(n, k, data.iter().map(|x| *x as f64));
    let q = m.qr().q();
    let out: Vec<f32> = (0..n)
        .flat_map(|r| (0..q.ncols()).map(move |c| (r, c)))
        .map(|(r, c)| q[(r, c)] as f32)
        .collect();
    Tensor::from_data(TensorData::new(out, [n, q.ncols()]), device)
}

impl Pca {
    /// Fits `components` principal components on the given rows of a dataset.
    pub fn fit(d: &Dataset, idx: &[usize], components: usize, seed: u64, device: &Device) -> Self {
        device.seed(seed);
        let x = rows(d, idx, device);
        let mean = x.clone().mean_dim(0); // [1, D]
        let xc = x - mean.clone();
        // N rows span at most N − 1 directions about their mean.
        let components = components.min(idx.len().saturating_sub(1)).max(1);
        let k = (components + 10).min(idx.len().max(1));
        let omega = Tensor::<2>::random([D, k], Distribution::Normal(0.0, 1.0), device);
        let mut q = orthonormalise(xc.clone().matmul(omega), device); // [N, k]
        for _ in 0..2 {
            let z = orthonormalise(xc.clone().transpose().matmul(q), device); // [D, k]
            q = orthonormalise(xc.clone().matmul(z), device);
        }
        // B = Qᵀ X (k × D); its right singular vectors from the small k × k matrix B Bᵀ.
        let b = q.transpose().matmul(xc); // [k, D]
        let bbt = b.clone().matmul(b.clone().transpose());
        let data = bbt.into_data().try_to_vec::<f32>().unwrap_or_default();
        let m = DMatrix::<f64>::from_row_iterator(k, k, data.iter().map(|x| *x as f64));
        let eig = m.symmetric_eigen();
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
        // v_i = Bᵀ u_i / σ_i
        let mut u = Vec::with_capacity(k * components);
        let mut inv = Vec::with_capacity(components);
        for r in 0..k {
            for &c in order.iter().take(components) {
                u.push(eig.eigenvectors[(r, c)] as f32);
            }
        }
        for &c in order.iter().take(components) {
            inv.push((1.0 / eig.eigenvalues[c].max(1e-12).sqrt()) as f32);
        }
        let u = Tensor::<2>::from_data(TensorData::new(u, [k, components]), device);
        let inv = Tensor::<2>::from_data(TensorData::new(inv, [1, components]), device);
        let components_t = b.transpose().matmul(u) * inv; // [D, c]
        Self {
            mean,
            components: components_t,
            dim: components,
        }
    }

    /// Number of components.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Reconstructs rows; returns χ̂ `[B, 100, 124]` (β̂ is dropped: the true β is used).
    pub fn reconstruct(&self, d: &Dataset, idx: &[usize], device: &Device) -> Tensor<3> {
        let x = rows(d, idx, device) - self.mean.clone();
        let c = x.matmul(self.components.clone());
        let r = c.matmul(self.components.clone().transpose()) + self.mean.clone();
        r.narrow(1, 0, NUM_SLOTS * CHI_DIM)
            .reshape([idx.len(), NUM_SLOTS, CHI_DIM])
    }
}
