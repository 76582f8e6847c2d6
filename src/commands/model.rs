//! `train`, `sample`, `interpolate` and `dataset`.

use anyhow::Context;

use complete4d::body::BodyModel;

use super::{parse_beta, usage};
use crate::cli::{self, DatasetCmd};
use crate::progress::Bar;

pub fn train(a: cli::TrainArgs, quiet: bool) -> anyhow::Result<()> {
    use complete4d::decoder::train::{TrainJob, run_job};
    let job = TrainJob {
        dataset: a.dataset,
        config: a.config,
        resume: a.resume,
        epochs_phase1: a.epochs_phase1,
        epochs_phase2: a.epochs_phase2,
        epochs_phase3: a.epochs_phase3,
        out: a.out,
    };
    let bar = Bar::new("epochs", quiet);
    let s = run_job(&job, &|i, n, msg| bar.set(i, n, msg))?;
    drop(bar);
    println!(
        "trained {} epochs in {:.0} s -> {}",
        s.epochs,
        s.seconds,
        job.out.display()
    );
    Ok(())
}

/// The β flag (default: the mean shape), the decoder and the body model.
fn latent_setup(
    beta: Option<&str>,
    decoder: Option<&std::path::Path>,
) -> anyhow::Result<([f32; 8], complete4d::decoder::Cvae, BodyModel)> {
    let beta = beta.map(parse_beta).transpose()?.unwrap_or([0.0; 8]);
    let device = complete4d::backend::autodiff_device();
    let dec = complete4d::decoder::load::load_or_shipped(decoder, &device)?;
    Ok((beta, dec, BodyModel::shipped()?))
}

pub fn sample(a: cli::SampleArgs) -> anyhow::Result<()> {
    use complete4d::decoder::latent::{sample, write_sequences};
    if a.count == 0 || a.count > 1000 {
        return Err(usage(format!("--count {}: must be 1-1000", a.count)).into());
    }
    let (beta, dec, model) = latent_setup(a.beta.as_deref(), a.decoder.path.as_deref())?;
    let seqs = sample(&dec, beta, a.count, a.seed.value);
    let dirs = write_sequences(&a.out, "sample", &seqs, &model)?;
    println!("{:<40} {:>12} {:>12}", "sample", "duration s", "speed m/s");
    for (d, s) in dirs.iter().zip(&seqs) {
        println!(
            "{:<40} {:>12.3} {:>12.3}",
            d.display(),
            s.duration_s,
            s.speed_m_s
        );
    }
    Ok(())
}

pub fn interpolate(a: cli::InterpolateArgs) -> anyhow::Result<()> {
    use complete4d::decoder::latent::{interpolate, monotone, write_sequences};
    use complete4d::synth::motion_endpoint;
    let (beta, dec, model) = latent_setup(a.beta.as_deref(), a.decoder.path.as_deref())?;
    let (ca, ba) = motion_endpoint(&a.a, &model, beta)?;
    let (cb, bb) = motion_endpoint(&a.b, &model, beta)?;
    let seqs = interpolate(&dec, (&ca, ba), (&cb, bb), a.steps).context("--steps")?;
    let dirs = write_sequences(&a.out, "step", &seqs, &model)?;
    let dur = |chi: &[f32]| complete4d::motion::chi::decode(chi).duration_s();
    println!(
        "A: {} (duration {:.3} s), B: {} (duration {:.3} s)",
        a.a,
        dur(&ca),
        a.b,
        dur(&cb)
    );
    println!(
        "{:<40} {:>6} {:>12} {:>12}",
        "step", "t", "duration s", "speed m/s"
    );
    for (k, (d, s)) in dirs.iter().zip(&seqs).enumerate() {
        println!(
            "{:<40} {:>6.3} {:>12.3} {:>12.3}",
            d.display(),
            k as f64 / (a.steps - 1) as f64,
            s.duration_s,
            s.speed_m_s
        );
    }
    let durs: Vec<f32> = seqs.iter().map(|s| s.duration_s).collect();
    println!(
        "duration monotone along the path: {}",
        if monotone(&durs) { "yes" } else { "no" }
    );
    Ok(())
}

fn clips(files: Vec<std::path::PathBuf>) -> Vec<complete4d::motion::dataset::BvhSource> {
    use complete4d::motion::dataset::{BvhSource, shipped_calibration_clips};
    if files.is_empty() {
        shipped_calibration_clips()
    } else {
        files.into_iter().map(BvhSource::File).collect()
    }
}

pub fn dataset(cmd: DatasetCmd, quiet: bool) -> anyhow::Result<()> {
    use complete4d::motion::dataset::{
        BuildOptions, BvhSource, Dataset, build_to_file, show_segment, stats_text,
    };
    match cmd {
        DatasetCmd::Build {
            count,
            seed,
            out,
            calibration_bvh,
            real_bvh,
            test_subjects,
            real_copies,
            threads,
            template_out,
        } => {
            let opts = BuildOptions {
                count,
                seed: seed.value,
                calibration_bvh: clips(calibration_bvh),
                real_bvh: real_bvh.into_iter().map(BvhSource::File).collect(),
                test_subjects,
                real_copies,
                threads,
            };
            let bar = Bar::new("segments", quiet);
            let s = build_to_file(&opts, &out, template_out.as_deref(), &|i| {
                bar.set(i as u64, count as u64, "")
            })?;
            drop(bar);
            print!("{}", complete4d::motion::dataset::clips_table(&s.clips));
            println!(
                "{} segments ({} test) in {:.1} s -> {} ({:.1} MB)",
                s.segments,
                s.test,
                s.seconds,
                out.display(),
                s.bytes as f64 / 1e6
            );
        }
        DatasetCmd::GaitPlot {
            out,
            calibration_bvh,
        } => {
            let n = complete4d::report::gait::gait_plot(&clips(calibration_bvh), &out)?;
            println!("{n} real cycles and 3 generated walks -> {}", out.display());
        }
        DatasetCmd::Stats { dataset } => {
            print!("{}", stats_text(&Dataset::load(&dataset)?));
        }
        DatasetCmd::Show {
            dataset,
            index,
            out,
        } => {
            let (n, kind) = show_segment(&dataset, index, &out).context("--index, -o")?;
            println!(
                "{n} meshes of segment {index} ({kind}) -> {}",
                out.display()
            );
        }
    }
    Ok(())
}
