//! Decoder weight files: `decoder.safetensors` (burn-store) and `decoder.json` (the architecture,
//! the χ constants and training facts). Loading checks the file against the code's architecture
//! and the χ constants, and fails naming what differs.

use std::path::Path;

use burn::tensor::Device;
use burn_store::{ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};

use crate::decoder::model::{Cvae, DecoderConfig, MotionVae};
use crate::error::{DecoderError, Error};
use crate::io::atomic::write_bytes_atomic;
use crate::motion::chi::constants_json;

/// The sidecar of a weight file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DecoderCard {
    /// Architecture.
    pub config: DecoderConfig,
    /// χ constants the network was trained with.
    pub chi: serde_json::Value,
    /// Free-form training facts (phase, epochs, wall time, losses).
    pub training: serde_json::Value,
}

/// Saves weights and card into `dir` (`decoder.safetensors`, `decoder.json`), atomically.
///
/// # Errors
/// Serialisation or write failures.
pub fn save(model: &Cvae, training: serde_json::Value, dir: &Path) -> Result<(), Error> {
    let mut store = SafetensorsStore::from_bytes(None).metadata(
        "architecture",
        serde_json::to_string(&model.config).map_err(|e| Error::encode("decoder config", e))?,
    );
    model
        .net
        .save_into(&mut store)
        .map_err(|e| Error::encode("decoder.safetensors", e))?;
    let bytes = store
        .get_bytes()
        .map_err(|e| Error::encode("decoder.safetensors", e))?;
    let bytes = canonical_header(&bytes)?;
    write_bytes_atomic(&dir.join("decoder.safetensors"), &bytes)?;
    let card = DecoderCard {
        config: model.config.clone(),
        chi: constants_json(),
        training,
    };
    let text = crate::error::to_json_pretty(&card, "decoder.json")?;
    write_bytes_atomic(&dir.join("decoder.json"), text.as_bytes())?;
    let reference = serde_json::to_string(&reference_output(model)?)
        .map_err(|e| Error::encode("reference.json", e))?;
    write_bytes_atomic(&dir.join("reference.json"), reference.as_bytes())?;
    Ok(())
}

/// A fixed input and the decoder's output for it, stored beside the weights so that a build can
/// check it decodes them as they were trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceOutput {
    /// Latent code (a seeded N(0, I) draw).
    pub z: Vec<f32>,
    /// Body shape.
    pub beta: Vec<f32>,
    /// Every `stride`-th value of χ̂ (row-major `NUM_SLOTS × CHI_DIM`).
    pub stride: usize,
    /// Those values.
    pub chi: Vec<f32>,
}

/// The reference input and the model's output for it.
///
/// # Errors
/// Unreadable output tensor data.
pub fn reference_output(model: &Cvae) -> Result<ReferenceOutput, Error> {
    use burn::tensor::{Tensor, TensorData};
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let device = model.basis().device();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x2EF);
    let z: Vec<f32> = (0..model.config.latent)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let beta: Vec<f32> = (0..8).map(|k| 0.5 - 0.125 * k as f32).collect();
    let out = model
        .decode(
            Tensor::from_data(TensorData::new(z.clone(), [1, z.len()]), &device),
            Tensor::from_data(TensorData::new(beta.clone(), [1, 8]), &device),
        )
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| Error::encode("decoder output", format!("{e:?}")))?;
    let stride = 7;
    Ok(ReferenceOutput {
        z,
        beta,
        stride,
        chi: out.into_iter().step_by(stride).collect(),
    })
}

/// Rewrites a safetensors header with its keys sorted (the writer's metadata order varies between
/// runs), so that the same weights always give the same bytes.
fn canonical_header(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let bad = || Error::encode("decoder.safetensors", "malformed safetensors output");
    let n = bytes
        .get(..8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(u64::from_le_bytes)
        .ok_or_else(bad)? as usize;
    let header = bytes.get(8..8 + n).ok_or_else(bad)?;
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|_| bad())?;
    let mut text = serde_json::to_string(&value)
        .map_err(|_| bad())?
        .into_bytes();
    while text.len() % 8 != 0 {
        text.push(b' ');
    }
    let mut out = Vec::with_capacity(bytes.len());
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}

fn from_parts(
    bytes: Vec<u8>,
    card_text: &str,
    what: &Path,
    device: &Device,
) -> Result<(Cvae, DecoderCard), Error> {
    let card: DecoderCard = serde_json::from_str(card_text)
        .map_err(|e| DecoderError::format(what, "decoder.json", e.to_string()))?;
    if card.chi != constants_json() {
        return Err(DecoderError::format(what, "decoder.json: chi", "the χ constants differ from this build's: the weights belong to another representation").into());
    }
    let mut model = Cvae::new(&card.config, device);
    let mut store = SafetensorsStore::from_bytes(Some(bytes))
        .validate(true)
        .allow_partial(false);
    let result = model.net.load_from(&mut store).map_err(|e| {
        DecoderError::format(
            what,
            "decoder.safetensors",
            format!("does not match the architecture {:?}: {e}", card.config),
        )
    })?;
    if !result.missing.is_empty() || !result.unused.is_empty() || !result.errors.is_empty() {
        return Err(DecoderError::format(
            what,
            "decoder.safetensors",
            format!(
                "does not match the architecture {:?}: missing {:?}, unused {:?}, errors {:?}",
                card.config, result.missing, result.unused, result.errors
            ),
        )
        .into());
    }
    Ok((model, card))
}

/// Loads `dir/decoder.safetensors` + `dir/decoder.json`, trainable (for resuming training;
/// fitting takes [`load_or_shipped`]).
///
/// # Errors
/// Missing files, a card for another architecture or χ, tensors that do not fit.
pub fn load(dir: &Path, device: &Device) -> Result<(Cvae, DecoderCard), Error> {
    let w = dir.join("decoder.safetensors");
    let c = dir.join("decoder.json");
    let bytes = std::fs::read(&w).map_err(|e| DecoderError::io(&w, e))?;
    let text = std::fs::read_to_string(&c).map_err(|e| DecoderError::io(&c, e))?;
    from_parts(bytes, &text, dir, device)
}

const SHIPPED_WEIGHTS: &[u8] = include_bytes!("../../models/decoder/decoder.safetensors");
const SHIPPED_CARD: &str = include_str!("../../models/decoder/decoder.json");
/// The shipped decoder's reference output (see [`reference_output`]).
pub const SHIPPED_REFERENCE: &str = include_str!("../../models/decoder/reference.json");

/// The shipped decoder (embedded in the binary from `models/decoder/`), frozen
/// ([`Cvae::frozen`]).
///
/// # Errors
/// Only if the embedded files are corrupt.
pub fn shipped(device: &Device) -> Result<(Cvae, DecoderCard), Error> {
    let (model, card) = from_parts(
        SHIPPED_WEIGHTS.to_vec(),
        SHIPPED_CARD,
        Path::new("models/decoder (embedded)"),
        device,
    )?;
    Ok((model.frozen(), card))
}

/// The network type, for callers that train.
pub type Net = MotionVae;

/// The decoder of `dir`, or the shipped one, frozen for fitting and evaluation
/// ([`Cvae::frozen`]).
///
/// # Errors
/// As [`load`] and [`shipped`].
pub fn load_or_shipped(dir: Option<&Path>, device: &Device) -> Result<Cvae, Error> {
    Ok(match dir {
        Some(d) => load(d, device)?.0.frozen(),
        None => shipped(device)?.0,
    })
}
