//! Training's record: where a run is (phase, epoch, task weights, history), its checkpoint file
//! beside the weights, and the loss curves.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::decoder::model::Cvae;
use crate::decoder::train::{TrainConfig, applied_weights};
use crate::error::Error;
use crate::io::plot::{Panel, Series, line_charts};
use burn::tensor::Device;

/// Where training is, for checkpoints and resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TrainState {
    /// Phase (1, 2 or 3) of the next epoch.
    pub phase: u8,
    /// Epochs done in that phase.
    pub epoch: usize,
    /// Task weights of phase 1 (pose, trans, time) and 2 (spatial, time; held in phase 3).
    pub weights: Vec<f32>,
    /// Initial task losses of the phase (GradNorm's reference).
    pub initial: Vec<f32>,
    /// Per epoch: phase, epoch, mean loss terms, weights, seconds.
    pub history: Vec<EpochLog>,
    /// Total training seconds.
    pub seconds: f64,
}

/// One epoch's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    /// Phase.
    pub phase: u8,
    /// Epoch within the phase (1-based).
    pub epoch: usize,
    /// Mean task losses (phase 1: pose, trans, time; phase 2: spatial, time).
    pub losses: Vec<f32>,
    /// Mean KL.
    pub kl: f32,
    /// Task weights at the end of the epoch.
    pub weights: Vec<f32>,
    /// Wall time of the epoch (s).
    pub seconds: f64,
}

/// Writes the training state and config beside a checkpoint.
///
/// # Errors
/// Write failures.
pub fn write_state(dir: &Path, state: &TrainState, cfg: &TrainConfig) -> Result<(), Error> {
    let text = crate::error::to_json_pretty(
        &serde_json::json!({ "state": state, "config": cfg }),
        "train_state.json",
    )?;
    crate::io::atomic::write_bytes_atomic(&dir.join("train_state.json"), text.as_bytes())?;
    Ok(())
}

/// Reads a checkpoint folder for resuming.
///
/// # Errors
/// Missing or invalid files.
pub fn read_checkpoint(
    dir: &Path,
    device: &Device,
) -> Result<(Cvae, TrainState, TrainConfig), Error> {
    let (model, _) = crate::decoder::load::load(dir, device)?;
    let p: PathBuf = dir.join("train_state.json");
    let text = std::fs::read_to_string(&p).map_err(|e| crate::error::DecoderError::io(&p, e))?;
    #[derive(Deserialize)]
    struct Both {
        state: TrainState,
        config: TrainConfig,
    }
    let both: Both = serde_json::from_str(&text).map_err(|e| {
        crate::error::DecoderError::format(&p, format!("line {}", e.line()), e.to_string())
    })?;
    Ok((model, both.state, both.config))
}

/// Loss curves (log scale) of a training history.
///
/// # Errors
/// Write failures.
pub fn plot_history(state: &TrainState, out: &Path) -> Result<(), Error> {
    let mut panels = Vec::new();
    for (phase, names) in [
        (1u8, vec!["pose", "trans", "time"]),
        (2, vec!["mesh", "time"]),
        (3, vec!["mesh", "time"]),
    ] {
        let rows: Vec<&EpochLog> = state.history.iter().filter(|h| h.phase == phase).collect();
        if rows.is_empty() {
            continue;
        }
        let colors = [
            (220, 40, 40),
            (30, 110, 220),
            (20, 160, 60),
            (120, 120, 120),
        ];
        let mut series: Vec<Series> = names
            .iter()
            .enumerate()
            .map(|(i, n)| Series {
                name: n.to_string(),
                color: colors[i],
                points: rows
                    .iter()
                    .map(|h| (h.epoch as f64, h.losses[i] as f64))
                    .collect(),
                dots: false,
            })
            .collect();
        series.push(Series {
            name: "KL".into(),
            color: colors[3],
            points: rows.iter().map(|h| (h.epoch as f64, h.kl as f64)).collect(),
            dots: false,
        });
        panels.push(Panel {
            title: format!("phase {phase} losses"),
            x_label: "epoch".into(),
            y_label: "loss (sum per sequence)".into(),
            series,
            log_y: true,
        });
        let wseries = names
            .iter()
            .enumerate()
            .map(|(i, n)| Series {
                name: format!("ω {n}"),
                color: colors[i],
                points: rows
                    .iter()
                    .map(|h| {
                        let w = applied_weights(phase, &h.weights);
                        (h.epoch as f64, w.get(i).copied().unwrap_or(0.0) as f64)
                    })
                    .collect(),
                dots: false,
            })
            .collect();
        panels.push(Panel {
            title: format!("phase {phase} GradNorm weights (applied)"),
            x_label: "epoch".into(),
            y_label: "weight".into(),
            series: wseries,
            log_y: phase >= 2,
        });
    }
    line_charts(out, &panels, 2, (480, 320))?;
    Ok(())
}
