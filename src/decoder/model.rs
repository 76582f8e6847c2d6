//! The motion CVAE (seed §3.2, Fig. 2): an encoder χ → (μ, log σ²) of z ∈ R⁶⁴ (not conditioned on
//! β) and a decoder (z, β) → χ̂, both fully connected with ReLU.
//!
//! A fixed temporal basis sits at both ends: χ's 124 channels are each expressed on the first
//! [`DecoderConfig::basis`] orthonormal DCT-II cosines over the 100 slots, so the encoder's first
//! layer reads 124·K coefficients and the decoder's last layer writes them (K = 20: a 1 s cycle
//! keeps frequencies up to 10 Hz). This shrinks the weight files 5× and makes every decoded
//! trajectory smooth; `eval recon` measures the basis' own truncation error.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use crate::body::model::NUM_BETAS;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};

/// Architecture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecoderConfig {
    /// Latent dimension.
    pub latent: usize,
    /// Hidden widths (encoder and decoder, mirrored).
    pub hidden: [usize; 2],
    /// Temporal basis size per channel.
    pub basis: usize,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        Self {
            latent: 64,
            hidden: [512, 512],
            basis: 20,
        }
    }
}

impl DecoderConfig {
    /// Coefficients per sequence.
    pub fn coeffs(&self) -> usize {
        CHI_DIM * self.basis
    }

    /// Number of trainable parameters.
    pub fn num_params(&self) -> usize {
        let lin = |i: usize, o: usize| i * o + o;
        let [h1, h2] = self.hidden;
        lin(self.coeffs(), h1)
            + lin(h1, h2)
            + 2 * lin(h2, self.latent)
            + lin(self.latent + NUM_BETAS, h2)
            + lin(h2, h1)
            + lin(h1, self.coeffs())
    }
}

/// The orthonormal DCT-II basis `[K, NUM_SLOTS]`.
pub fn dct_basis(k: usize) -> Vec<f32> {
    let n = NUM_SLOTS as f64;
    let mut out = Vec::with_capacity(k * NUM_SLOTS);
    for i in 0..k {
        let c = if i == 0 {
            (1.0 / n).sqrt()
        } else {
            (2.0 / n).sqrt()
        };
        for t in 0..NUM_SLOTS {
            out.push((c * (std::f64::consts::PI * i as f64 * (t as f64 + 0.5) / n).cos()) as f32);
        }
    }
    out
}

/// The network.
#[derive(Module, Debug)]
pub struct MotionVae {
    enc1: Linear,
    enc2: Linear,
    enc_mu: Linear,
    enc_logvar: Linear,
    dec1: Linear,
    dec2: Linear,
    dec_out: Linear,
}

/// The network with its fixed basis.
#[derive(Debug, Clone)]
pub struct Cvae {
    /// Trainable part.
    pub net: MotionVae,
    /// Architecture.
    pub config: DecoderConfig,
    basis: Tensor<2>,
}

impl MotionVae {
    fn new(c: &DecoderConfig, device: &Device) -> Self {
        let [h1, h2] = c.hidden;
        Self {
            enc1: LinearConfig::new(c.coeffs(), h1).init(device),
            enc2: LinearConfig::new(h1, h2).init(device),
            enc_mu: LinearConfig::new(h2, c.latent).init(device),
            enc_logvar: LinearConfig::new(h2, c.latent).init(device),
            dec1: LinearConfig::new(c.latent + NUM_BETAS, h2).init(device),
            dec2: LinearConfig::new(h2, h1).init(device),
            dec_out: LinearConfig::new(h1, c.coeffs()).init(device),
        }
    }
}

/// Intermediate activations of the decoder (for GradNorm's gradient norms).
#[derive(Debug, Clone)]
pub struct DecoderTrace {
    /// Input of the last hidden layer `[B, h2]` after ReLU of the first decoder layer.
    pub h1: Tensor<2>,
    /// Output of the last hidden layer after ReLU `[B, h1]`.
    pub h2: Tensor<2>,
}

impl Cvae {
    /// A freshly initialised network (burn's default initialisation, seeded through the device).
    pub fn new(config: &DecoderConfig, device: &Device) -> Self {
        let basis = Tensor::from_data(
            TensorData::new(dct_basis(config.basis), [config.basis, NUM_SLOTS]),
            device,
        );
        Self {
            net: MotionVae::new(config, device),
            config: config.clone(),
            basis,
        }
    }

    /// Wraps a trained network.
    pub fn from_net(net: MotionVae, config: &DecoderConfig, device: &Device) -> Self {
        let basis = Tensor::from_data(
            TensorData::new(dct_basis(config.basis), [config.basis, NUM_SLOTS]),
            device,
        );
        Self {
            net,
            config: config.clone(),
            basis,
        }
    }

    /// χ → basis coefficients.
    ///
    /// # Shapes
    /// `chi`: `[B, 100, 124]` → `[B, 124·K]`.
    pub fn project(&self, chi: Tensor<3>) -> Tensor<2> {
        let [b, _, _] = chi.dims();
        let k = self.config.basis;
        let x = chi.swap_dims(1, 2).reshape([b * CHI_DIM, NUM_SLOTS]);
        x.matmul(self.basis.clone().transpose())
            .reshape([b, CHI_DIM * k])
    }

    /// Basis coefficients → χ.
    ///
    /// # Shapes
    /// `coeffs`: `[B, 124·K]` → `[B, 100, 124]`.
    pub fn expand(&self, coeffs: Tensor<2>) -> Tensor<3> {
        let [b, _] = coeffs.dims();
        let k = self.config.basis;
        coeffs
            .reshape([b * CHI_DIM, k])
            .matmul(self.basis.clone())
            .reshape([b, CHI_DIM, NUM_SLOTS])
            .swap_dims(1, 2)
    }

    /// Encoder.
    ///
    /// # Shapes
    /// `chi`: `[B, 100, 124]` → μ `[B, latent]`, log σ² `[B, latent]`.
    pub fn encode(&self, chi: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
        let x = self.project(chi);
        let h = burn::tensor::activation::relu(self.net.enc1.forward(x));
        let h = burn::tensor::activation::relu(self.net.enc2.forward(h));
        (
            self.net.enc_mu.forward(h.clone()),
            self.net.enc_logvar.forward(h).clamp(-12.0, 8.0),
        )
    }

    /// Decoder, with its last hidden activations.
    ///
    /// # Shapes
    /// `z`: `[B, latent]`, `beta`: `[B, 8]` → χ̂ `[B, 100, 124]`.
    pub fn decode_traced(&self, z: Tensor<2>, beta: Tensor<2>) -> (Tensor<3>, DecoderTrace) {
        let x = Tensor::cat(vec![z, beta], 1);
        let h1 = burn::tensor::activation::relu(self.net.dec1.forward(x));
        let h2 = burn::tensor::activation::relu(self.net.dec2.forward(h1.clone()));
        let c = self.net.dec_out.forward(h2.clone());
        (self.expand(c), DecoderTrace { h1, h2 })
    }

    /// Decoder.
    ///
    /// # Shapes
    /// `z`: `[B, latent]`, `beta`: `[B, 8]` → χ̂ `[B, 100, 124]`.
    pub fn decode(&self, z: Tensor<2>, beta: Tensor<2>) -> Tensor<3> {
        self.decode_traced(z, beta).0
    }

    /// Encoder, reparameterised sample, decoder.
    ///
    /// # Shapes
    /// returns χ̂ `[B, 100, 124]`, μ and log σ² `[B, latent]`, the trace.
    pub fn forward(
        &self,
        chi: Tensor<3>,
        beta: Tensor<2>,
    ) -> (Tensor<3>, Tensor<2>, Tensor<2>, DecoderTrace) {
        let (mu, logvar) = self.encode(chi);
        let eps = Tensor::<2>::random(mu.dims(), Distribution::Normal(0.0, 1.0), &mu.device());
        let z = mu.clone() + eps * (logvar.clone() * 0.5).exp();
        let (out, trace) = self.decode_traced(z, beta);
        (out, mu, logvar, trace)
    }

    /// Weight and bias of the output layer `[h1, coeffs]`, `[coeffs]` (detached copies).
    pub fn output_layer(&self) -> (Tensor<2>, Tensor<2>) {
        let w = self.net.dec_out.weight.val().detach();
        let w2 = self.net.dec2.weight.val().detach();
        (w, w2)
    }

    /// The same model with its weights out of autodiff: a decode then builds a graph only from
    /// tracked inputs (the fit's z and β), and a decode of plain inputs builds none. Fitting and
    /// evaluation use this; a long process would otherwise keep every decode's graph alive as
    /// an orphan that autodiff's cleanup scans after each backward (it grew until one fit took
    /// minutes). Training loads the trainable model instead.
    pub fn frozen(self) -> Self {
        use burn::module::Module;
        Self {
            net: self.net.no_grad(),
            ..self
        }
    }

    /// The basis `[K, 100]`.
    pub fn basis(&self) -> Tensor<2> {
        self.basis.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frozen_decoder_builds_no_graph_from_plain_inputs_and_keeps_the_gradient_to_z() {
        let device = crate::backend::autodiff_device();
        let c = DecoderConfig {
            latent: 8,
            hidden: [32, 16],
            basis: 6,
        };
        let m = Cvae::new(&c, &device);
        let beta = || Tensor::<2>::zeros([1, NUM_BETAS], &device);
        let z0 = Tensor::<2>::random([1, 8], Distribution::Normal(0.0, 1.0), &device);
        // Trainable: every decode joins the weights' graph, even of plain inputs.
        assert!(m.decode(z0.clone(), beta()).is_tracked());
        let grad_of = |m: &Cvae| {
            let zt = z0.clone().require_grad();
            let g = m
                .decode(zt.clone(), beta())
                .powf_scalar(2.0)
                .sum()
                .backward();
            zt.grad(&g)
                .unwrap()
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
        };
        let trainable = grad_of(&m);
        let f = m.frozen();
        assert!(!f.decode(z0.clone(), beta()).is_tracked());
        let frozen = grad_of(&f);
        assert_eq!(trainable.len(), 8);
        for (a, b) in trainable.iter().zip(&frozen) {
            assert!((a - b).abs() <= 1e-5 * (1.0 + a.abs()), "{a} vs {b}");
        }
    }

    #[test]
    fn basis_is_orthonormal_and_shapes_hold() {
        let b = dct_basis(20);
        for i in 0..20 {
            for j in 0..20 {
                let d: f32 = (0..NUM_SLOTS)
                    .map(|t| b[i * NUM_SLOTS + t] * b[j * NUM_SLOTS + t])
                    .sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-5);
            }
        }
        let device = crate::backend::device();
        let c = DecoderConfig {
            latent: 8,
            hidden: [32, 16],
            basis: 6,
        };
        let m = Cvae::new(&c, &device);
        let chi = Tensor::<3>::random(
            [3, NUM_SLOTS, CHI_DIM],
            Distribution::Normal(0.0, 0.1),
            &device,
        );
        let beta = Tensor::<2>::zeros([3, NUM_BETAS], &device);
        let (out, mu, lv, _) = m.forward(chi, beta);
        assert_eq!(out.dims(), [3, NUM_SLOTS, CHI_DIM]);
        assert_eq!(mu.dims(), [3, 8]);
        assert_eq!(lv.dims(), [3, 8]);
        // Projection then expansion keeps a signal that lies in the basis.
        let coeffs = Tensor::<2>::random([2, CHI_DIM * 6], Distribution::Normal(0.0, 1.0), &device);
        let back = m.project(m.expand(coeffs.clone()));
        let err = (back - coeffs)
            .abs()
            .max()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()[0];
        assert!(err < 1e-4, "{err}");
        assert_eq!(
            c.num_params(),
            124 * 6 * 32
                + 32
                + 32 * 16
                + 16
                + 2 * (16 * 8 + 8)
                + 16 * 16
                + 16
                + 16 * 32
                + 32
                + 32 * 124 * 6
                + 124 * 6
        );
    }
}
