//! `dataset build`: the real cycles (calibration clips, more real clips split by subject) and the
//! generated segments of a dataset, built over worker threads in a deterministic order.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::body::model::{BodyModel, NUM_BETAS};
use crate::error::Error;
use crate::io::atomic::write_bytes_atomic;
use crate::motion::chi::{encode, resample_canonical};
use crate::motion::dataset::{Dataset, SUBJECTS, SegmentMeta, TEST_SUBJECTS};
use crate::motion::gait::{
    GaitKind, GaitParams, GaitTemplate, generate, random_params, realized_speed, skate_mm_per_cycle,
};
use crate::motion::real_clips::{
    BvhSource, ClipReport, RealClip, calibrate_template, cmu_subject, real_clip, real_segments,
};

/// What `dataset build` does.
#[derive(Debug, Clone)]
pub struct BuildOptions {
    /// Segments in total.
    pub count: usize,
    /// Seed.
    pub seed: u64,
    /// Real clips (BVH) for calibration and real training cycles.
    pub calibration_bvh: Vec<BvhSource>,
    /// More real clips (BVH): training cycles, or test cycles for the subjects below. They do not
    /// calibrate the generator.
    pub real_bvh: Vec<BvhSource>,
    /// CMU subjects whose clips in `real_bvh` are test data only (each cycle once, as captured).
    pub test_subjects: Vec<u32>,
    /// Augmented copies per real training cycle (mirror × time scaling).
    pub real_copies: usize,
    /// Worker threads.
    pub threads: usize,
}

fn type_name(p: &GaitParams) -> String {
    use crate::motion::gait::Direction;
    let base = match (p.kind, p.direction) {
        (GaitKind::Run, _) => "run",
        (GaitKind::Walk, Direction::Forward) => "walk",
        (GaitKind::Walk, Direction::Backward) => "walk_backward",
        (GaitKind::Walk, Direction::SideLeft) => "sidestep_left",
        (GaitKind::Walk, Direction::SideRight) => "sidestep_right",
    };
    let arms = match p.arms {
        crate::motion::gait::ArmStyle::Swing(_) => "",
        crate::motion::gait::ArmStyle::CarryHead => "_carry_head",
        crate::motion::gait::ArmStyle::CarryFront => "_carry_front",
        crate::motion::gait::ArmStyle::HandrailLeft
        | crate::motion::gait::ArmStyle::HandrailRight => "_handrail",
    };
    let turn = if p.curvature_per_m.abs() > 0.05 {
        "_turn"
    } else {
        ""
    };
    format!("{base}{turn}{arms}")
}

/// χ of one generated cycle (the second of three, as in the dataset) for a mean body.
pub fn generated_chi(template: &GaitTemplate, model: &BodyModel, p: &GaitParams) -> Vec<f32> {
    let g = generate(template, model, [0.0; NUM_BETAS], p, 3);
    let start = g.cycle_s as f64;
    encode(&resample_canonical(&g.motion, model, start, 2.0 * start))
}

/// A generated segment: χ, β and metadata.
type Generated = (Vec<f32>, [f32; NUM_BETAS], SegmentMeta);

/// One generated segment (deterministic in `seed` and `index`).
pub fn generated_segment(
    template: &GaitTemplate,
    model: &BodyModel,
    seed: u64,
    index: u64,
) -> (Vec<f32>, [f32; NUM_BETAS], SegmentMeta) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index);
    let subject = rng.random_range(0..SUBJECTS);
    let mut srng = ChaCha8Rng::seed_from_u64(seed ^ (subject << 20) ^ 0xB0D7);
    let beta: [f32; NUM_BETAS] = std::array::from_fn(|_| StandardNormal.sample(&mut srng));
    let mut p = random_params(&mut rng);
    p.style_seed = subject;
    let g = generate(template, model, beta, &p, 3);
    let start = g.cycle_s as f64;
    let end = 2.0 * g.cycle_s as f64;
    let seg = g
        .motion
        .slice(g.samples_per_cycle, 2 * g.samples_per_cycle + 1);
    let slots = resample_canonical(&g.motion, model, start, end);
    let meta = SegmentMeta {
        source: "generated".into(),
        motion_type: type_name(&p),
        speed_m_s: realized_speed(&seg, model),
        duration_s: slots.duration_s(),
        skate_mm: skate_mm_per_cycle(&seg, model, 0.015, g.cycle_s as f64),
        skate_5mm: skate_mm_per_cycle(&seg, model, 0.005, g.cycle_s as f64),
        test: subject >= SUBJECTS - TEST_SUBJECTS,
        subject,
        params: Some(p),
    };
    (encode(&slots), beta, meta)
}

/// Builds a dataset; also returns the generator template and what each real clip gave.
///
/// # Errors
/// Unreadable real clips, or skeletons that cannot be retargeted.
pub fn build(
    model: &BodyModel,
    opts: &BuildOptions,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(Dataset, GaitTemplate, Vec<ClipReport>), Error> {
    let calibration = opts
        .calibration_bvh
        .iter()
        .map(|c| real_clip(c, model))
        .collect::<Result<Vec<_>, _>>()?;
    let cycles: Vec<_> = calibration.iter().flat_map(RealClip::flat).collect();
    let template = calibrate_template(&cycles, model);
    let (mut clips, left_out) = training_clips(calibration, opts, model)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x4EA1);
    let mut bodies = ChaCha8Rng::seed_from_u64(opts.seed ^ 0xB0D1E5);
    let mut chi = Vec::new();
    let mut beta = Vec::new();
    let mut meta = Vec::new();
    for (c, b, m) in real_segments(
        &mut clips,
        opts.real_copies,
        opts.count,
        model,
        &mut rng,
        &mut bodies,
    ) {
        chi.extend(c);
        beta.extend(b);
        meta.push(m);
    }
    let reports: Vec<ClipReport> = clips.into_iter().map(|(_, r)| r).chain(left_out).collect();
    let n_real = meta.len();
    let n_gen = opts.count.saturating_sub(n_real);
    let threads = opts.threads.max(1);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let chunks: Vec<Vec<Generated>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let template = &template;
                let done = &done;
                s.spawn(move || {
                    (t..n_gen)
                        .step_by(threads)
                        .map(|i| {
                            let r = generated_segment(template, model, opts.seed, i as u64);
                            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                            progress(n_real + d);
                            r
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            // A worker that panicked is a bug: raise it here rather than lose its samples.
            .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    // Interleave back into index order (deterministic whatever the thread timing).
    let mut iters: Vec<_> = chunks.into_iter().map(|c| c.into_iter()).collect();
    for i in 0..n_gen {
        if let Some((c, b, m)) = iters[i % threads].next() {
            chi.extend(c);
            beta.extend(b);
            meta.push(m);
        }
    }
    if meta.len() != n_real + n_gen {
        return Err(Error::Worker("generator"));
    }
    Ok((Dataset { chi, beta, meta }, template, reports))
}

/// The real clips of a dataset with their reports: the calibration clips (training data), then the
/// other real clips sorted by name, each in the test split when its CMU subject is one of
/// `test_subjects`. A clip whose import has doubts, or whose name repeats an earlier clip's, is
/// left out: its report comes second.
type ClipsAndLeftOut = (Vec<(RealClip, ClipReport)>, Vec<ClipReport>);

fn training_clips(
    calibration: Vec<RealClip>,
    opts: &BuildOptions,
    model: &BodyModel,
) -> Result<ClipsAndLeftOut, Error> {
    let report = |c: &RealClip| {
        let subject = cmu_subject(&c.name);
        ClipReport {
            clip: c.name.clone(),
            subject,
            test: subject.is_some_and(|s| opts.test_subjects.contains(&s)),
            cycles: c.cycles.len(),
            segments: 0,
            skipped: Vec::new(),
        }
    };
    // The calibration clips stay training data whatever their subject.
    let mut clips: Vec<(RealClip, ClipReport)> = calibration
        .into_iter()
        .map(|c| {
            let r = ClipReport {
                test: false,
                ..report(&c)
            };
            (c, r)
        })
        .collect();
    let mut extra = opts.real_bvh.clone();
    extra.sort_by_key(BvhSource::name);
    let mut left_out = Vec::new();
    for source in &extra {
        let c = real_clip(source, model)?;
        let mut r = report(&c);
        if clips.iter().any(|(k, _)| k.name == c.name) {
            r.skipped
                .push("the clip: its name repeats an earlier clip's".into());
            left_out.push(r);
        } else if !c.doubts.is_empty() {
            r.skipped.push(format!(
                "the clip: its import doubts it ({})",
                c.doubts.join("; ")
            ));
            left_out.push(r);
        } else {
            clips.push((c, r));
        }
    }
    Ok((clips, left_out))
}

/// What [`build_to_file`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct BuildSummary {
    /// Segments.
    pub segments: usize,
    /// Of which in the test split.
    pub test: usize,
    /// Wall time (s).
    pub seconds: f64,
    /// Size of the tensor file (bytes).
    pub bytes: u64,
    /// What each real clip gave (calibration clips first).
    pub clips: Vec<ClipReport>,
}

/// Builds a dataset with the shipped body model and writes it to `out` (and the calibrated gait
/// template to `template_out`); `progress(i)` after each segment.
///
/// # Errors
/// Unreadable clips, write failures.
pub fn build_to_file(
    opts: &BuildOptions,
    out: &Path,
    template_out: Option<&Path>,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<BuildSummary, Error> {
    let model = BodyModel::shipped()?;
    let t0 = std::time::Instant::now();
    let (d, template, clips) = build(&model, opts, progress)?;
    d.save(out)?;
    if let Some(t) = template_out {
        let text = crate::error::to_json_pretty(&template, "gait template")?;
        write_bytes_atomic(t, text.as_bytes())?;
    }
    Ok(BuildSummary {
        segments: d.len(),
        test: d.split(true).len(),
        seconds: t0.elapsed().as_secs_f64(),
        bytes: std::fs::metadata(out).map(|m| m.len()).unwrap_or(0),
        clips,
    })
}
