//! `complete4d train` as one call: settings (or a checkpoint to resume), dataset, training, then
//! the weights, their card and the loss curves.

use std::path::PathBuf;

use serde::Serialize;

use crate::decoder::train::{TrainConfig, plot_history, read_checkpoint, train};
use crate::error::Error;
use crate::motion::dataset::Dataset;

/// What `complete4d train` does.
#[derive(Debug, Clone)]
pub struct TrainJob {
    /// Dataset built by `dataset build`.
    pub dataset: PathBuf,
    /// Training settings (else the defaults); ignored when resuming.
    pub config: Option<PathBuf>,
    /// A checkpoint folder to resume from (its stored settings are used).
    pub resume: Option<PathBuf>,
    /// Phase-1 epochs instead of the settings'.
    pub epochs_phase1: Option<usize>,
    /// Phase-2 epochs instead of the settings'.
    pub epochs_phase2: Option<usize>,
    /// Phase-3 epochs instead of the settings'.
    pub epochs_phase3: Option<usize>,
    /// Output folder (weights, card, loss curves, `checkpoints/`).
    pub out: PathBuf,
}

/// What a training run did.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    /// Epochs in the history (every phase, resumed ones included).
    pub epochs: usize,
    /// Training wall time (s).
    pub seconds: f64,
}

/// Runs a training job: settings, dataset, training (or resumption), weights, card and loss
/// curves. `progress(done, total, message)` after every epoch.
///
/// # Errors
/// Invalid settings, an unreadable dataset or checkpoint, write failures.
pub fn run_job(job: &TrainJob, progress: &dyn Fn(u64, u64, &str)) -> Result<TrainSummary, Error> {
    let device = crate::backend::autodiff_device();
    let (mut cfg, resume) = match &job.resume {
        Some(dir) => {
            if let Some(p) = &job.config {
                tracing::warn!(
                    "{}: ignored: a resumed run keeps the configuration stored in {}",
                    p.display(),
                    dir.display()
                );
            }
            let (m, s, c) = read_checkpoint(dir, &device)?;
            (c, Some((m, s)))
        }
        None => (
            match &job.config {
                Some(p) => TrainConfig::load(p)?,
                None => TrainConfig::default(),
            },
            None,
        ),
    };
    if let Some(e) = job.epochs_phase1 {
        cfg.epochs_phase1 = e;
    }
    if let Some(e) = job.epochs_phase2 {
        cfg.epochs_phase2 = e;
    }
    if let Some(e) = job.epochs_phase3 {
        cfg.epochs_phase3 = e;
    }
    let data = Dataset::load(&job.dataset)?;
    let total = (cfg.epochs_phase1 + cfg.epochs_phase2 + cfg.epochs_phase3) as u64;
    let done = std::sync::atomic::AtomicU64::new(
        resume.as_ref().map_or(0, |(_, s)| s.history.len() as u64),
    );
    progress(done.load(std::sync::atomic::Ordering::Relaxed), total, "");
    let ckpt = job.out.join("checkpoints");
    let (model, state) = train(&data, &cfg, &ckpt, resume, &|phase, epoch, epochs, msg| {
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        tracing::debug!("phase {phase} epoch {epoch}/{epochs}: {msg}");
        progress(n, total, &format!("phase {phase} {epoch}/{epochs}: {msg}"));
    })?;
    let facts = serde_json::json!({
        "dataset": job.dataset.display().to_string(),
        "segments_train": data.split(false).len(),
        "config": cfg,
        "seconds": state.seconds,
        "epochs": state.history.len(),
        "final": state.history.last(),
    });
    crate::decoder::load::save(&model, facts, &job.out)?;
    plot_history(&state, &job.out.join("loss_curves.png"))?;
    Ok(TrainSummary {
        epochs: state.history.len(),
        seconds: state.seconds,
    })
}
