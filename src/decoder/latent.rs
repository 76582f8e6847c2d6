//! Latent-space uses of the decoder (seed §4.5): sampling motions from the prior for a body shape,
//! and interpolating between two encoded motions. Each decoded sequence is written as a folder of
//! 100 meshes in the canonical frame (floor z = 0, facing −Y at the first slot) with its
//! parameters and a summary (duration, speed).

use std::path::{Path, PathBuf};

use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::body::model::{BodyModel, NUM_BETAS};
use crate::decoder::model::Cvae;
use crate::error::{Error, WriteError};
use crate::io::atomic::{Replace, write_bytes_atomic, write_dir_atomic};
use crate::io::params::write_npz;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS, decode};

/// A decoded sequence.
#[derive(Debug, Clone, Serialize)]
pub struct Decoded {
    /// Latent code.
    pub z: Vec<f32>,
    /// Body shape.
    pub beta: [f32; NUM_BETAS],
    /// χ̂ (`NUM_SLOTS × CHI_DIM`).
    #[serde(skip)]
    pub chi: Vec<f32>,
    /// Decoded duration (s): the last slot's timestamp.
    pub duration_s: f32,
    /// Horizontal root travel over the duration (m/s).
    pub speed_m_s: f32,
}

fn tensor2(v: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

/// Decodes (z, β) pairs in one batch.
pub fn decode_batch(decoder: &Cvae, codes: &[(Vec<f32>, [f32; NUM_BETAS])]) -> Vec<Decoded> {
    if codes.is_empty() {
        return Vec::new();
    }
    let device = decoder.basis().device();
    let latent = codes[0].0.len();
    let n = codes.len();
    let z = tensor2(
        codes.iter().flat_map(|c| c.0.clone()).collect(),
        [n, latent],
        &device,
    );
    let b = tensor2(
        codes.iter().flat_map(|c| c.1).collect(),
        [n, NUM_BETAS],
        &device,
    );
    let chi = decoder
        .decode(z, b)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap_or_default();
    codes
        .iter()
        .enumerate()
        .map(|(i, (z, beta))| {
            let c = chi[i * NUM_SLOTS * CHI_DIM..(i + 1) * NUM_SLOTS * CHI_DIM].to_vec();
            let s = decode(&c);
            let duration_s = s.duration_s();
            let (a, e) = (s.translation[0], s.translation[NUM_SLOTS - 1]);
            let travel = ((e.x - a.x).powi(2) + (e.y - a.y).powi(2)).sqrt();
            Decoded {
                z: z.clone(),
                beta: *beta,
                chi: c,
                duration_s,
                speed_m_s: travel / duration_s.max(1e-3),
            }
        })
        .collect()
}

/// `count` motions from the prior z ~ N(0, I) for one body shape (seeded).
pub fn sample(decoder: &Cvae, beta: [f32; NUM_BETAS], count: usize, seed: u64) -> Vec<Decoded> {
    let latent = decoder.config.latent;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5A3E);
    let codes: Vec<_> = (0..count)
        .map(|_| {
            (
                (0..latent)
                    .map(|_| StandardNormal.sample(&mut rng))
                    .collect::<Vec<f32>>(),
                beta,
            )
        })
        .collect();
    decode_batch(decoder, &codes)
}

/// The posterior mean of z for a motion (χ, `NUM_SLOTS × CHI_DIM`).
pub fn encode_mean(decoder: &Cvae, chi: &[f32]) -> Vec<f32> {
    let device = decoder.basis().device();
    let x = Tensor::<3>::from_data(
        TensorData::new(chi.to_vec(), [1, NUM_SLOTS, CHI_DIM]),
        &device,
    );
    decoder
        .encode(x)
        .0
        .into_data()
        .try_to_vec::<f32>()
        .unwrap_or_default()
}

/// Encodes A and B, interpolates z and β linearly in `steps` points from A to B (both included),
/// decodes.
///
/// # Errors
/// Fewer than two steps.
pub fn interpolate(
    decoder: &Cvae,
    a: (&[f32], [f32; NUM_BETAS]),
    b: (&[f32], [f32; NUM_BETAS]),
    steps: usize,
) -> Result<Vec<Decoded>, Error> {
    if steps < 2 {
        return Err(Error::Usage(format!(
            "an interpolation needs at least 2 steps, got {steps}"
        )));
    }
    let (za, zb) = (encode_mean(decoder, a.0), encode_mean(decoder, b.0));
    let codes: Vec<_> = (0..steps)
        .map(|k| {
            let t = k as f32 / (steps - 1) as f32;
            let z = za.iter().zip(&zb).map(|(p, q)| p + t * (q - p)).collect();
            let beta = std::array::from_fn(|i| a.1[i] + t * (b.1[i] - a.1[i]));
            (z, beta)
        })
        .collect();
    Ok(decode_batch(decoder, &codes))
}

/// Writes sequences under `out`: `out/<prefix>_NN/` with `meshes/slot_XXX.ply` (canonical frame),
/// `params.npz` (z, beta, chi, slot_times_s) and `summary.json`; each folder appears whole
/// (written under a temporary name, then renamed). Returns the folders.
///
/// # Errors
/// Write failures.
pub fn write_sequences(
    out: &Path,
    prefix: &str,
    seqs: &[Decoded],
    model: &BodyModel,
) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(out).map_err(|source| WriteError {
        path: out.to_path_buf(),
        source,
    })?;
    let mut dirs = Vec::new();
    for (i, s) in seqs.iter().enumerate() {
        let dir = out.join(format!("{prefix}_{i:02}"));
        write_dir_atomic(&dir, Replace::Ours, |tmp| {
            decode(&s.chi)
                .to_motion(s.beta)
                .write_meshes(model, &tmp.join("meshes"), "slot")?;
            let slots = decode(&s.chi);
            write_npz(
                &tmp.join("params.npz"),
                &[
                    ("z", vec![s.z.len() as u64], &s.z),
                    ("beta", vec![NUM_BETAS as u64], &s.beta),
                    ("chi", vec![NUM_SLOTS as u64, CHI_DIM as u64], &s.chi),
                    ("slot_times_s", vec![NUM_SLOTS as u64], &slots.times_s),
                ],
            )?;
            let text = crate::error::to_json_pretty(s, "sequence JSON")?;
            write_bytes_atomic(&tmp.join("summary.json"), text.as_bytes())?;
            Ok(())
        })?;
        dirs.push(dir);
    }
    Ok(dirs)
}

/// True when the values never decrease, or never increase.
pub fn monotone(v: &[f32]) -> bool {
    v.windows(2).all(|w| w[1] >= w[0]) || v.windows(2).all(|w| w[1] <= w[0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decoder::model::DecoderConfig;

    #[test]
    fn sampling_is_seeded_and_interpolation_hits_the_ends() {
        let device = crate::backend::autodiff_device();
        let cfg = DecoderConfig {
            hidden: [32, 32],
            ..Default::default()
        };
        let dec = Cvae::new(&cfg, &device);
        let a = sample(&dec, [0.0; 8], 3, 7);
        let b = sample(&dec, [0.0; 8], 3, 7);
        assert_eq!(a.len(), 3);
        assert_eq!(a[0].chi, b[0].chi);
        assert_ne!(a[0].z, a[1].z);
        let chi_a = a[0].chi.clone();
        let chi_b = a[1].chi.clone();
        let path = interpolate(&dec, (&chi_a, [0.0; 8]), (&chi_b, [1.0; 8]), 5).unwrap();
        assert_eq!(path.len(), 5);
        // Equal up to rounding: a batched matrix product may sum in another order.
        let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        assert!(close(&path[0].z, &encode_mean(&dec, &chi_a)));
        assert!(close(&path[4].z, &encode_mean(&dec, &chi_b)));
        assert!(!close(&path[0].z, &path[4].z));
        assert_eq!(path[2].beta, [0.5; 8]);
        assert!(interpolate(&dec, (&chi_a, [0.0; 8]), (&chi_b, [0.0; 8]), 1).is_err());
        assert!(monotone(&[1.0, 1.0, 2.0]) && monotone(&[3.0, 2.0]) && !monotone(&[1.0, 2.0, 1.0]));
    }
}
