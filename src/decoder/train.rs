//! Training (seed §3.3, §4.2).
//!
//! Phase 1: `L_init = ω_pose L_pose + ω_trans L_trans + ω_time L_time + ω_KL KL` on χ, Adam
//! (lr 1e-3, batch 256). Phase 2: `L = ω_spatial ‖M − M̂‖² + ω_time L_time + ω_KL KL` with the
//! meshes through the body model (metres, a fixed subset of vertices scaled to the full mesh),
//! Adam (lr 1e-4, batch 16). ω_KL = 0.01. Reconstruction terms are sums over a sequence's values,
//! averaged over the batch; KL is summed over the latent dimensions. Phase 3 (when
//! `epochs_phase3` > 0): phase 2's loss with its final task weights held, on epochs in which the
//! real training cycles are `real_share_phase3` of the segments (every real one, generated ones
//! drawn anew each epoch), Adam (lr `lr_phase3`), its own seeded streams, so that it continues a
//! phase-2 checkpoint exactly as it continues a run.
//!
//! The task weights follow GradNorm (Chen et al. 2018): each term's gradient norm with respect to
//! the last shared layer (the decoder's second hidden layer) is steered towards the mean norm times
//! the term's relative inverse training rate to the power α = 1, with a multiplicative step
//! (`ω ← ω·exp(∓0.05)`) and the weights renormalised to sum to the number of terms. The per-term
//! gradients with respect to χ̂ are formed directly (analytically for the χ terms, by autodiff through
//! the body model on a detached χ̂ for the mesh term) and pushed through the network in one backward
//! pass of `Σ χ̂ · Σ_i ω_i ∂L_i/∂χ̂`.

use std::path::Path;

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::body::model::{NUM_BETAS, NUM_JOINTS};
use crate::body::rotation::matrices_from_6d;
use crate::decoder::load::save;
use crate::decoder::model::Cvae;
use crate::error::{Error, FitError};
use crate::motion::chi::{CHI_DIM, CHI_JOINTS, NUM_SLOTS, TRANSLATION_SCALE_M};
use crate::motion::dataset::Dataset;

pub use crate::decoder::train_config::TrainConfig;
pub use crate::decoder::train_job::{TrainJob, TrainSummary, run_job};
pub use crate::decoder::train_state::{
    EpochLog, TrainState, plot_history, read_checkpoint, write_state,
};
use crate::decoder::train_step::Setup;

fn batch_tensors(d: &Dataset, idx: &[usize], device: &Device) -> (Tensor<3>, Tensor<2>) {
    let mut chi = Vec::with_capacity(idx.len() * NUM_SLOTS * CHI_DIM);
    let mut beta = Vec::with_capacity(idx.len() * NUM_BETAS);
    for &i in idx {
        chi.extend_from_slice(d.chi_of(i));
        beta.extend(d.beta_of(i));
    }
    (
        Tensor::from_data(
            TensorData::new(chi, [idx.len(), NUM_SLOTS, CHI_DIM]),
            device,
        ),
        Tensor::from_data(TensorData::new(beta, [idx.len(), NUM_BETAS]), device),
    )
}

/// Channel masks of χ: pose (120), translation (3), time (1).
pub(super) fn masks(device: &Device) -> [Tensor<3>; 3] {
    let mk = |lo: usize, hi: usize| {
        let v: Vec<f32> = (0..CHI_DIM)
            .map(|c| if (lo..hi).contains(&c) { 1.0 } else { 0.0 })
            .collect();
        Tensor::<1>::from_data(TensorData::new(v, [CHI_DIM]), device).reshape([1, 1, CHI_DIM])
    };
    [mk(0, 120), mk(120, 123), mk(123, 124)]
}

pub(super) fn scalar(t: Tensor<1>) -> Result<f32, Error> {
    let v = t
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| FitError::Tensor(format!("a training loss: {e:?}")))?;
    v.first()
        .copied()
        .ok_or_else(|| FitError::Tensor("a training loss: no value".into()).into())
}

/// KL divergence to N(0, I), summed over the latent, averaged over the batch.
pub fn kl(mu: Tensor<2>, logvar: Tensor<2>) -> Tensor<1> {
    let [b, _] = mu.dims();
    let t = (logvar.clone().exp() + mu.clone() * mu - logvar).sub_scalar(1.0);
    t.sum().mul_scalar(0.5 / b as f32)
}

/// GradNorm gradient norm of a term: ‖∂L/∂W‖ for the decoder's second hidden layer W, from the
/// term's gradient with respect to χ̂.
fn grad_norm(
    model: &Cvae,
    dchi: Tensor<3>,
    trace: &crate::decoder::model::DecoderTrace,
) -> Result<f32, Error> {
    let (w_out, _) = model.output_layer(); // [h1, coeffs]
    let dc = model.project(dchi); // [B, coeffs]
    let mask = trace.h2.clone().detach().greater_elem(0.0).float();
    let delta = dc.matmul(w_out.transpose()) * mask; // [B, h1]
    let gw = trace.h1.clone().detach().transpose().matmul(delta); // [h2, h1]
    scalar((gw.clone() * gw).sum().sqrt())
}

/// One GradNorm weight update.
pub fn gradnorm_update(
    weights: &mut [f32],
    norms: &[f32],
    losses: &[f32],
    initial: &[f32],
    alpha: f32,
    step: f32,
) {
    let n = weights.len();
    let g: Vec<f32> = weights.iter().zip(norms).map(|(w, g)| w * g).collect();
    let rel: Vec<f32> = losses
        .iter()
        .zip(initial)
        .map(|(l, l0)| l / l0.max(1e-12))
        .collect();
    // Terms with a non-finite norm or loss keep their weight and are left out of the means.
    let valid: Vec<bool> = (0..n)
        .map(|i| g[i].is_finite() && rel[i].is_finite())
        .collect();
    let nv = valid.iter().filter(|v| **v).count();
    if nv == 0 {
        return;
    }
    let gbar = (0..n).filter(|&i| valid[i]).map(|i| g[i]).sum::<f32>() / nv as f32;
    let rbar = (0..n).filter(|&i| valid[i]).map(|i| rel[i]).sum::<f32>() / nv as f32;
    for i in 0..n {
        if !(valid[i] && gbar.is_finite() && gbar > 0.0) {
            continue;
        }
        let target = gbar * (rel[i] / rbar.max(1e-12)).powf(alpha);
        let dir = if g[i] > target { -1.0 } else { 1.0 };
        weights[i] *= (step * dir).exp();
    }
    let sum: f32 = weights.iter().sum();
    for w in weights.iter_mut() {
        *w = (*w * n as f32 / sum).clamp(1e-9, n as f32);
    }
}

/// The weights applied to the loss terms. Phase 1: GradNorm's weights as they are. Phase 2: their
/// ratios, with the spatial term's weight held at 1, so the mesh loss keeps its scale in metres
/// against the fixed ω_KL (seed §4.3: ω_KL is tied to that scale). Normalised to a sum of 2, the
/// mesh term's gradient is 10⁵ times the time term's, GradNorm shrinks ω_spatial to ~10⁻⁵, and the
/// KL term takes over: measured, the mesh loss rose from 5.0·10³ to 6.8·10³ in one epoch.
pub fn applied_weights(phase: u8, weights: &[f32]) -> Vec<f32> {
    match (phase, weights.first()) {
        (2 | 3, Some(&w0)) if w0 > 0.0 => weights.iter().map(|w| w / w0).collect(),
        _ => weights.to_vec(),
    }
}

/// The per-slot 6D → rotation and translation of χ̂, for the body model.
///
/// # Shapes
/// `chi`: `[B, 100, 124]` → rotations `[B·100, 22, 3, 3]`, translation `[B·100, 3]`.
pub fn chi_to_pose(chi: Tensor<3>) -> (Tensor<4>, Tensor<2>) {
    let [b, t, _] = chi.dims();
    let device = chi.device();
    let f = b * t;
    let six = chi.clone().narrow(2, 0, 120).reshape([f * 20, 6]);
    let id: Vec<f32> = (0..6)
        .map(|c| if c == 0 || c == 4 { 1.0 } else { 0.0 })
        .collect();
    let six = six + Tensor::<1>::from_data(TensorData::new(id, [6]), &device).reshape([1, 6]);
    let rot20 = matrices_from_6d(six).reshape([f, 20, 3, 3]);
    // Insert identity for the two toe joints.
    let eye = Tensor::<2>::eye(3, &device)
        .reshape([1, 1, 3, 3])
        .expand([f, 1, 3, 3]);
    let mut parts = Vec::with_capacity(NUM_JOINTS);
    let mut k = 0;
    for j in 0..NUM_JOINTS {
        if CHI_JOINTS.contains(&j) {
            parts.push(rot20.clone().narrow(1, k, 1));
            k += 1;
        } else {
            parts.push(eye.clone());
        }
    }
    let rot = Tensor::cat(parts, 1);
    let scale = Tensor::<1>::from_data(TensorData::new(TRANSLATION_SCALE_M.to_vec(), [3]), &device)
        .reshape([1, 3]);
    let tr = chi.narrow(2, 120, 3).reshape([f, 3]) * scale;
    (rot, tr)
}

/// Runs training (phases 1 and 2, phase 3 when `epochs_phase3` > 0, or what remains after a
/// resume). `progress` gets
/// `(phase, epoch, epochs, message)` after every epoch.
///
/// # Errors
/// An empty training split; write failures.
pub fn train(
    data: &Dataset,
    cfg: &TrainConfig,
    out: &Path,
    resume: Option<(Cvae, TrainState)>,
    progress: &dyn Fn(u8, usize, usize, &str),
) -> Result<(Cvae, TrainState), Error> {
    let device = crate::backend::autodiff_device();
    device.seed(cfg.seed);
    let train_idx = data.split(false);
    if train_idx.is_empty() {
        return Err(crate::error::DatasetError::format(
            Path::new("dataset"),
            "split",
            "no training segments",
        )
        .into());
    }
    let (mut model, mut state) = match resume {
        Some((m, s)) => (m, s),
        None => (
            Cvae::new(&cfg.model, &device),
            TrainState {
                phase: 1,
                epoch: 0,
                weights: vec![1.0; 3],
                ..Default::default()
            },
        ),
    };
    let setup = Setup::new(data, cfg, &train_idx, &device)?;
    let mut rng =
        ChaCha8Rng::seed_from_u64(cfg.seed ^ ((state.phase as u64) << 32) ^ state.epoch as u64);
    let mut optim = AdamConfig::new().init();
    loop {
        let (phase, epochs, lr, batch) = match state.phase {
            1 => (1u8, cfg.epochs_phase1, cfg.lr_phase1, cfg.batch_phase1),
            2 => (2u8, cfg.epochs_phase2, cfg.lr_phase2, cfg.batch_phase2),
            3 => (3u8, cfg.epochs_phase3, cfg.lr_phase3, cfg.batch_phase2),
            _ => break,
        };
        if state.epoch >= epochs {
            next_phase(&mut state);
            optim = AdamConfig::new().init();
            continue;
        }
        if phase == 3 && state.epoch == 0 && state.history.last().is_none_or(|h| h.phase != 3) {
            // Phase 3 starts its own seeded streams: run on from phase 2 or resumed from its
            // last checkpoint, it is the same run.
            rng = ChaCha8Rng::seed_from_u64(phase3_seed(cfg.seed));
            device.seed(phase3_seed(cfg.seed));
        }
        let t0 = std::time::Instant::now();
        let order = if phase == 3 {
            real_weighted_order(
                &setup.real_idx,
                &setup.generated_idx,
                cfg.real_share_phase3,
                &mut rng,
            )
        } else {
            let mut order = train_idx.clone();
            order.shuffle(&mut rng);
            order
        };
        let n_tasks = state.weights.len();
        let mut sums = vec![0.0f64; n_tasks];
        let mut kl_sum = 0.0f64;
        let mut batches = 0usize;
        for chunk in order.chunks(batch.max(1)) {
            let (chi, beta) = batch_tensors(data, chunk, &device);
            let (out_chi, mu, logvar, trace) = model.forward(chi.clone(), beta.clone());
            let (losses, grads) = setup.task_gradients(phase, &out_chi, chi, beta, &device)?;
            if state.initial.is_empty() {
                state.initial = losses.clone();
            }
            if phase < 3 {
                let norms = grads
                    .iter()
                    .map(|g| grad_norm(&model, g.clone(), &trace))
                    .collect::<Result<Vec<f32>, Error>>()?;
                gradnorm_update(
                    &mut state.weights,
                    &norms,
                    &losses,
                    &state.initial,
                    cfg.gradnorm_alpha,
                    cfg.gradnorm_step,
                );
            }
            let applied = applied_weights(phase, &state.weights);
            let mut total = grads[0].clone().mul_scalar(applied[0]);
            for i in 1..n_tasks {
                total = total + grads[i].clone().mul_scalar(applied[i]);
            }
            let kl_t = kl(mu, logvar);
            let kl_v = scalar(kl_t.clone().detach())?;
            let proxy = (out_chi * total.detach()).sum() + kl_t.mul_scalar(cfg.kl_weight);
            let g = proxy.backward();
            let gp = GradientsParams::from_grads(g, &model.net);
            model.net = optim.step(lr, model.net, gp);
            for i in 0..n_tasks {
                sums[i] += losses[i] as f64;
            }
            kl_sum += kl_v as f64;
            batches += 1;
        }
        let losses: Vec<f32> = sums.iter().map(|s| (s / batches as f64) as f32).collect();
        let kl_mean = (kl_sum / batches as f64) as f32;
        end_epoch(&mut state, (phase, epochs), losses, kl_mean, t0, progress)?;
        if state.epoch % cfg.checkpoint_every.max(1) == 0 || state.epoch >= epochs {
            let dir = out.join(format!("checkpoint_phase{phase}"));
            let meta =
                serde_json::to_value(&state).map_err(|e| Error::encode("training state", e))?;
            save(&model, meta, &dir)?;
            write_state(&dir, &state, cfg)?;
        }
    }
    Ok((model, state))
}

/// Logs an epoch of `phase` (of `epochs`) in the state and reports it to `progress`.
fn end_epoch(
    state: &mut TrainState,
    (phase, epochs): (u8, usize),
    losses: Vec<f32>,
    kl: f32,
    t0: std::time::Instant,
    progress: &dyn Fn(u8, usize, usize, &str),
) -> Result<(), Error> {
    state.epoch += 1;
    let secs = t0.elapsed().as_secs_f64();
    state.seconds += secs;
    let log = EpochLog {
        phase,
        epoch: state.epoch,
        losses,
        kl,
        weights: state.weights.clone(),
        seconds: secs,
    };
    let msg = epoch_message(&log);
    state.history.push(log);
    progress(phase, state.epoch, epochs, &msg);
    Ok(())
}

/// On to the next phase; phase 2 starts its task weights afresh, phase 3 keeps phase 2's final
/// ones (and does not update them).
fn next_phase(state: &mut TrainState) {
    state.phase += 1;
    state.epoch = 0;
    if state.phase == 2 {
        state.initial.clear();
        state.weights = vec![1.0; 2];
    }
}

/// One epoch's line of progress: each term's loss and applied weight, and the KL.
fn epoch_message(log: &EpochLog) -> String {
    let names = if log.phase == 1 {
        vec!["pose", "trans", "time"]
    } else {
        vec!["mesh", "time"]
    };
    names
        .iter()
        .zip(
            log.losses
                .iter()
                .zip(&applied_weights(log.phase, &log.weights)),
        )
        .map(|(n, (l, w))| format!("{n} {l:.4} (ω {w:.3})"))
        .chain(std::iter::once(format!("KL {:.1}", log.kl)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The seed of phase 3's shuffles and sampling.
fn phase3_seed(seed: u64) -> u64 {
    seed ^ (3u64 << 32)
}

/// One phase-3 epoch's segments in order: every real training segment and generated ones drawn
/// without replacement so that the real ones are `real_share` of the epoch (all generated ones
/// if there are too few), shuffled together.
pub fn real_weighted_order(
    real: &[usize],
    generated: &[usize],
    real_share: f32,
    rng: &mut ChaCha8Rng,
) -> Vec<usize> {
    let share = f64::from(real_share.clamp(f32::EPSILON, 1.0));
    let n_gen = ((real.len() as f64 * (1.0 - share) / share).round() as usize).min(generated.len());
    let mut gen_pool = generated.to_vec();
    gen_pool.shuffle(rng);
    let mut order: Vec<usize> = real
        .iter()
        .copied()
        .chain(gen_pool.into_iter().take(n_gen))
        .collect();
    order.shuffle(rng);
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_phase_three_epoch_holds_every_real_segment_at_the_share() {
        let real: Vec<usize> = (0..10).collect();
        let generated: Vec<usize> = (10..100).collect();
        let draw = |share: f32, seed: u64| {
            real_weighted_order(
                &real,
                &generated,
                share,
                &mut ChaCha8Rng::seed_from_u64(seed),
            )
        };
        let o = draw(0.5, 7);
        assert_eq!(o.len(), 20);
        let mut sorted = o.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 20, "a segment drawn twice: {o:?}");
        assert!(real.iter().all(|r| o.contains(r)));
        assert_eq!(o, draw(0.5, 7), "not deterministic");
        assert_ne!(o, draw(0.5, 8), "the seed changes nothing");
        assert_eq!(draw(1.0, 7).len(), 10);
        assert_eq!(draw(0.25, 7).len(), 40);
        // Too few generated segments for the share: all of them.
        assert_eq!(draw(0.01, 7).len(), 100);
    }

    #[test]
    fn gradnorm_weights_stay_positive_and_finite() {
        let mut w = vec![1.0, 1.0, 1.0];
        for step in 0..500 {
            let norms = [1e3, 1e-3 * (step as f32 + 1.0), f32::NAN];
            let losses = [1.0, 0.5, 1e-9];
            gradnorm_update(&mut w, &norms, &losses, &[2.0, 1.0, 1e-3], 1.0, 0.05);
            assert!(w.iter().all(|x| x.is_finite() && *x > 0.0), "{w:?}");
            assert!((w.iter().sum::<f32>() - 3.0).abs() < 0.05);
        }
        // The term with the largest gradient loses weight.
        assert!(w[0] < w[1], "{w:?}");
    }
}
