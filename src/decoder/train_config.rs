//! Training settings (`train.toml`), read and checked field by field.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::decoder::model::DecoderConfig;

/// Training settings (`train.toml`; every field optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Architecture.
    pub model: DecoderConfig,
    /// Phase-1 epochs.
    pub epochs_phase1: usize,
    /// Phase-2 epochs.
    pub epochs_phase2: usize,
    /// Phase-3 epochs (0: no phase 3): phase 2's loss and final task weights on epochs in which
    /// the real training cycles make up `real_share_phase3` of the segments.
    pub epochs_phase3: usize,
    /// Phase-1 learning rate.
    pub lr_phase1: f64,
    /// Phase-2 learning rate.
    pub lr_phase2: f64,
    /// Phase-3 learning rate.
    pub lr_phase3: f64,
    /// Share of real cycles in a phase-3 epoch: every real training segment, and as many
    /// generated ones (drawn anew each epoch) as make this share.
    pub real_share_phase3: f32,
    /// Phase-1 batch size.
    pub batch_phase1: usize,
    /// Phase-2 batch size.
    pub batch_phase2: usize,
    /// KL weight.
    pub kl_weight: f32,
    /// GradNorm asymmetry α.
    pub gradnorm_alpha: f32,
    /// GradNorm multiplicative step.
    pub gradnorm_step: f32,
    /// Vertices used by the phase-2 mesh loss (every k-th of the mesh).
    pub mesh_vertex_stride: usize,
    /// Save a checkpoint every this many epochs.
    pub checkpoint_every: usize,
    /// Seed.
    pub seed: u64,
}

impl TrainConfig {
    /// Reads a `train.toml` and checks its values.
    ///
    /// # Errors
    /// [`ConfigError`](crate::error::ConfigError) naming the file and the field: unreadable,
    /// malformed, unknown fields, zero sizes, non-positive rates.
    pub fn load(path: &Path) -> Result<Self, crate::error::ConfigError> {
        use crate::error::ConfigError;
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::io(path, e))?;
        let cfg: TrainConfig = toml::from_str(&text)
            .map_err(|e| ConfigError::format(path, "", crate::error::toml_msg(&e)))?;
        cfg.validate()
            .map_err(|(field, m)| ConfigError::format(path, field, m))?;
        Ok(cfg)
    }

    /// Checks the values; the error names the field.
    ///
    /// # Errors
    /// `(field, message)` for a zero size or a non-positive or non-finite rate or weight.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let m = &self.model;
        for (field, v) in [
            ("model.latent", m.latent),
            ("model.hidden", m.hidden[0].min(m.hidden[1])),
            ("model.basis", m.basis),
            ("batch_phase1", self.batch_phase1),
            ("batch_phase2", self.batch_phase2),
            ("mesh_vertex_stride", self.mesh_vertex_stride),
            ("checkpoint_every", self.checkpoint_every),
        ] {
            if v == 0 {
                return Err((field, "must be at least 1".into()));
            }
        }
        if m.basis > crate::motion::chi::NUM_SLOTS {
            return Err((
                "model.basis",
                format!(
                    "{}: at most {} (the slots)",
                    m.basis,
                    crate::motion::chi::NUM_SLOTS
                ),
            ));
        }
        for (field, v) in [
            ("lr_phase1", self.lr_phase1),
            ("lr_phase2", self.lr_phase2),
            ("lr_phase3", self.lr_phase3),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((field, format!("{v}: must be positive")));
            }
        }
        for (field, v) in [
            ("kl_weight", self.kl_weight),
            ("gradnorm_alpha", self.gradnorm_alpha),
            ("gradnorm_step", self.gradnorm_step),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((field, format!("{v}: must be a non-negative number")));
            }
        }
        let share = self.real_share_phase3;
        if !(share.is_finite() && share > 0.0 && share <= 1.0) {
            return Err(("real_share_phase3", format!("{share}: must be in (0, 1]")));
        }
        Ok(())
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            model: DecoderConfig::default(),
            epochs_phase1: 250,
            epochs_phase2: 10,
            epochs_phase3: 0,
            lr_phase1: 1e-3,
            lr_phase2: 1e-4,
            lr_phase3: 1e-4,
            real_share_phase3: 0.5,
            batch_phase1: 256,
            batch_phase2: 16,
            kl_weight: 0.01,
            gradnorm_alpha: 1.0,
            gradnorm_step: 0.05,
            mesh_vertex_stride: 7,
            checkpoint_every: 25,
            seed: 1,
        }
    }
}
