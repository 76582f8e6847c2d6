//! Decoder weight files: `decoder.safetensors` (burn-store) and `decoder.json` (the architecture,
//! the χ constants and training facts). Loading checks the file against the code's architecture
//! and the χ constants, and fails naming what differs.

use std::path::Path;

use burn::tensor::Device;
use burn_store::{ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};

use crate::decoder::model::{Cvae, DecoderConfig, MotionVae};
use crate::error::{BodyError, Error};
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
        serde_json::to_string(&model.config).unwrap_or_default(),
    );
    model
        .net
        .save_into(&mut store)
        .map_err(|e| Error::Processing(format!("saving the decoder: {e}")))?;
    let bytes = store
        .get_bytes()
        .map_err(|e| Error::Processing(format!("saving the decoder: {e}")))?;
    write_bytes_atomic(&dir.join("decoder.safetensors"), &bytes)?;
    let card = DecoderCard {
        config: model.config.clone(),
        chi: constants_json(),
        training,
    };
    let text = serde_json::to_string_pretty(&card).map_err(|e| Error::Processing(e.to_string()))?;
    write_bytes_atomic(&dir.join("decoder.json"), text.as_bytes())?;
    Ok(())
}

fn from_parts(
    bytes: Vec<u8>,
    card_text: &str,
    what: &Path,
    device: &Device,
) -> Result<(Cvae, DecoderCard), Error> {
    let card: DecoderCard = serde_json::from_str(card_text)
        .map_err(|e| BodyError::format(what, "decoder.json", e.to_string()))?;
    if card.chi != constants_json() {
        return Err(BodyError::format(what, "decoder.json: chi", "the χ constants differ from this build's: the weights belong to another representation").into());
    }
    let mut model = Cvae::new(&card.config, device);
    let mut store = SafetensorsStore::from_bytes(Some(bytes))
        .validate(true)
        .allow_partial(false);
    let result = model.net.load_from(&mut store).map_err(|e| {
        BodyError::format(
            what,
            "decoder.safetensors",
            format!("does not match the architecture {:?}: {e}", card.config),
        )
    })?;
    if !result.missing.is_empty() || !result.unused.is_empty() || !result.errors.is_empty() {
        return Err(BodyError::format(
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

/// Loads `dir/decoder.safetensors` + `dir/decoder.json`.
///
/// # Errors
/// Missing files, a card for another architecture or χ, tensors that do not fit.
pub fn load(dir: &Path, device: &Device) -> Result<(Cvae, DecoderCard), Error> {
    let w = dir.join("decoder.safetensors");
    let c = dir.join("decoder.json");
    let bytes = std::fs::read(&w).map_err(|e| BodyError::io(&w, e))?;
    let text = std::fs::read_to_string(&c).map_err(|e| BodyError::io(&c, e))?;
    from_parts(bytes, &text, dir, device)
}

/// The shipped decoder (embedded in the binary).
///
/// # Errors
/// Only if the embedded files are corrupt.
pub fn shipped(device: &Device) -> Result<(Cvae, DecoderCard), Error> {
    load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("models/decoder"),
        device,
    )
}

/// The network type, for callers that train.
pub type Net = MotionVae;
