//! One function per subcommand: typed arguments → the library call → printed results.

use std::io::Write;

use anyhow::Context;

use complete4d::body::BodyModel;
use complete4d::fit::FitOptions;

use crate::cli::{self, Cli, Command, DatasetCmd, EvalCmd};
use crate::progress::Bar;

/// A usage error found while turning arguments into library settings (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Runs the command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let quiet = cli.log.quiet;
    match cli.cmd {
        Command::Inspect(a) => inspect(a),
        Command::Body(a) => body(a),
        Command::Synth(a) => synth(a),
        Command::Fit(a) => fit(a, quiet),
        Command::Batch(a) => batch(a, quiet),
        Command::Eval(c) => eval(c, quiet),
        Command::Train(a) => train(a, quiet),
        Command::Sample(a) => sample(a),
        Command::Interpolate(a) => interpolate(a),
        Command::Dataset(c) => dataset(c, quiet),
    }
}

fn inspect(a: cli::InspectArgs) -> anyhow::Result<()> {
    let report = complete4d::report::inspect(&a.path, a.rate)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else {
        write!(out, "{}", report.to_text())?;
    }
    out.flush()?;
    Ok(())
}

/// Parses `--beta b1,…,b8`.
fn parse_beta(b: &str) -> anyhow::Result<[f32; 8]> {
    complete4d::body::parse_beta(b).context("--beta")
}

fn body(a: cli::BodyArgs) -> anyhow::Result<()> {
    use complete4d::body::job::{BodyJob, Shape};
    let shape = match (&a.beta, &a.phenotype) {
        (Some(b), _) => Shape::Beta(parse_beta(b)?),
        (None, Some(p)) => Shape::Phenotype {
            phenotype: complete4d::body::Phenotype::parse(p)
                .map_err(UsageError)
                .context("--phenotype")?,
            exact: a.exact,
        },
        (None, None) => Shape::Beta([0.0; 8]),
    };
    let job = BodyJob {
        shape,
        pose: a.pose,
        markers: a.markers,
        out: a.out,
        joints_out: a.joints_out,
    };
    let s = complete4d::body::job::run(&job)?;
    println!(
        "stature {:.3} m ({} vertices, {} markers) -> {}",
        s.stature_m,
        s.vertices,
        s.markers,
        job.out.display()
    );
    Ok(())
}

fn synth(a: cli::SynthArgs) -> anyhow::Result<()> {
    use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob};
    let motion = MotionSource::parse(&a.motion)
        .map_err(UsageError)
        .context("--motion")?;
    let body = match (&a.phenotype, &a.beta) {
        (Some(p), _) => SynthBody::Phenotype(
            complete4d::body::Phenotype::parse(p)
                .map_err(UsageError)
                .context("--phenotype")?,
        ),
        (None, Some(b)) => SynthBody::Beta(parse_beta(b)?),
        (None, None) => {
            SynthBody::Phenotype(complete4d::body::Phenotype::random_adult(a.seed ^ 0xAD17))
        }
    };
    let mut rig = match &a.rig {
        Some(p) => RigToml::load(p)?,
        None => RigToml::default(),
    };
    if let Some(n) = a.points {
        rig.scanner.points_per_frame = n;
    }
    if let Some(r) = a.rate {
        rig.scanner.rate_hz = r;
    }
    let job = SynthJob {
        motion,
        body,
        rig,
        seed: a.seed,
        duration_s: a.duration,
        markers: !a.no_markers,
        truth_meshes: !a.no_truth_meshes,
        out: a.out.clone(),
    };
    let (s, _warnings) = complete4d::synth::run(&job).context("--duration, --rig")?;
    println!(
        "{} frames ({} points median), {} mocap samples of {} markers ({:.1} % missing), {} segments in {:.2} s -> {}",
        s.frames,
        s.points_per_frame,
        s.mocap_samples,
        s.markers,
        100.0 * s.missing_fraction,
        s.segments,
        s.seconds,
        a.out.display()
    );
    if let Some(png) = a.picture {
        complete4d::report::capture_plot::plot_frame(&a.out, s.frames / 2, &png)?;
        println!("picture -> {}", png.display());
    }
    Ok(())
}

/// Fit options from the tuning flags (defaults: the fit's).
fn tuned(t: &cli::TuningArgs, mut o: FitOptions) -> anyhow::Result<FitOptions> {
    if let Some(v) = t.prior_z {
        o = o.with_prior_z(v).context("--prior-z")?;
    }
    if let Some(v) = t.prior_beta {
        o = o.with_prior_beta(v).context("--prior-beta")?;
    }
    if let Some(v) = t.placement {
        o = o.with_placement(v).context("--placement")?;
    }
    if let Some(v) = t.refine {
        o = o.with_refine_iters(v);
    }
    if let Some(v) = t.refine_smooth {
        o = o.with_refine_smooth(v).context("--refine-smooth")?;
    }
    if let Some(v) = t.refine_anchor {
        o = o.with_refine_anchor(v).context("--refine-anchor")?;
    }
    if let Some(v) = t.refine_min_slots {
        o = o.with_refine_min_slots(v);
    }
    Ok(o)
}

fn fit(a: cli::FitArgs, quiet: bool) -> anyhow::Result<()> {
    use complete4d::capture::Segment;
    use complete4d::capture::resample::DataSelection;
    use complete4d::pipeline::{FitJob, run_fit};
    let segments = a
        .segment
        .iter()
        .enumerate()
        .map(|(k, s)| Segment::parse_cli(s, k + 1))
        .collect::<Result<Vec<_>, _>>()
        .map_err(UsageError)
        .context("--segment")?;
    let selection = DataSelection {
        scans: !a.no_scans,
        markers: !a.no_markers,
        frames: a.frames,
        points_per_scan: a.points_per_scan,
        observe_first_s: a.observe_first,
        seed: a.seed,
    };
    let base = FitOptions {
        marker_set: a.marker_set,
        seed: a.seed,
        ..Default::default()
    }
    .with_selection(selection)
    .context("--no-scans, --no-markers, --frames, --points-per-scan, --observe-first")?;
    let job = FitJob {
        capture: a.capture,
        out: a.out,
        segments,
        options: tuned(&a.tuning, base)?,
        decoder: a.decoder,
    };
    let bar = Bar::new("segments", quiet);
    let (outcomes, _) = run_fit(&job, &|i, n, name| bar.set(i as u64, n as u64, name))?;
    drop(bar);
    let mut failed = 0;
    for o in &outcomes {
        match (&o.dir, &o.error) {
            (Some(d), _) => println!(
                "{}: {} ({:.1} s; markers {} mm, scan→mesh {} mm)",
                o.name,
                d.display(),
                o.seconds,
                o.marker_residual_mm
                    .map_or("-".into(), |v| format!("{v:.1}")),
                o.scan_residual_mm.map_or("-".into(), |v| format!("{v:.1}"))
            ),
            (None, e) => {
                failed += 1;
                eprintln!("{}: failed: {}", o.name, e.as_deref().unwrap_or("unknown"));
            }
        }
    }
    if failed > 0 {
        anyhow::bail!("{failed} of {} segments failed", outcomes.len());
    }
    Ok(())
}

fn batch(a: cli::BatchArgs, quiet: bool) -> anyhow::Result<()> {
    use complete4d::batch::{BatchJob, run_batch};
    let job = BatchJob {
        manifest: a.manifest,
        out: a.out,
        shard: a.shard,
        jobs: a.jobs,
        threads: a.threads,
        decoder: a.decoder,
    };
    let bar = Bar::new("entries", quiet);
    let summary = run_batch(&job, &|i, n, name| bar.set(i as u64, n as u64, name))?;
    drop(bar);
    print!("{}", summary.table());
    println!("summary -> {}", summary.summary_file.display());
    if summary.failed() > 0 {
        anyhow::bail!(
            "{} of {} entries failed",
            summary.failed(),
            summary.entries.len()
        );
    }
    Ok(())
}

fn eval(cmd: EvalCmd, quiet: bool) -> anyhow::Result<()> {
    match cmd {
        EvalCmd::Recon {
            dataset,
            decoder,
            max,
            json,
        } => {
            let bar = Bar::new("sequences", quiet);
            let (rows, n) = complete4d::decoder::eval::recon(&dataset, &decoder, max, &|i, t| {
                bar.set(i as u64, t as u64, "")
            })?;
            drop(bar);
            print!("{}", complete4d::decoder::eval::table(&rows, n));
            if let Some(p) = json {
                let text = complete4d::error::to_json_pretty(&rows, "reconstruction table")?;
                complete4d::io::atomic::write_bytes_atomic(&p, text.as_bytes())?;
            }
        }
        EvalCmd::Completion {
            dataset,
            count,
            decoder,
            grid,
            work,
            seed,
            json,
            tuning,
        } => {
            use complete4d::eval::completion::{run, table};
            let base = tuned(
                &tuning,
                FitOptions {
                    seed,
                    ..Default::default()
                },
            )?;
            let device = complete4d::backend::autodiff_device();
            let dec = complete4d::decoder::load::load_or_shipped(decoder.as_deref(), &device)?;
            let bar = Bar::new("fits", quiet);
            let results = run(&dataset, count, &grid.0, &dec, &work, &base, &|i, n| {
                bar.set(i as u64, n as u64, "")
            })?;
            drop(bar);
            print!("{}", table(&results));
            if let Some(p) = json {
                let text = complete4d::error::to_json_pretty(&results, "completion results")?;
                complete4d::io::atomic::write_bytes_atomic(&p, text.as_bytes())?;
            }
        }
        EvalCmd::Real {
            decoder,
            trial,
            work,
            tuning,
        } => {
            use complete4d::eval::real::{RealTrial, run_all, shipped_trials, table};
            let base = tuned(&tuning, FitOptions::default())?;
            let trials = if trial.is_empty() {
                shipped_trials()
            } else {
                trial
                    .iter()
                    .map(|t| RealTrial::parse(t))
                    .collect::<Result<_, _>>()
                    .context("--trial")?
            };
            let device = complete4d::backend::autodiff_device();
            let dec = complete4d::decoder::load::load_or_shipped(decoder.as_deref(), &device)?;
            let bar = Bar::new("trials", quiet);
            let rows = run_all(&trials, &dec, &work, &base, &|i, n, name| {
                bar.set(i as u64, n as u64, name)
            });
            drop(bar);
            print!("{}", table(&rows));
        }
    }
    Ok(())
}

fn train(a: cli::TrainArgs, quiet: bool) -> anyhow::Result<()> {
    use complete4d::decoder::train::{TrainJob, run_job};
    let job = TrainJob {
        dataset: a.dataset,
        config: a.config,
        resume: a.resume,
        epochs_phase1: a.epochs_phase1,
        epochs_phase2: a.epochs_phase2,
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

fn sample(a: cli::SampleArgs) -> anyhow::Result<()> {
    use complete4d::decoder::latent::{sample, write_sequences};
    if a.count == 0 || a.count > 1000 {
        return Err(UsageError(format!("--count {}: must be 1-1000", a.count)).into());
    }
    let (beta, dec, model) = latent_setup(a.beta.as_deref(), a.decoder.as_deref())?;
    let seqs = sample(&dec, beta, a.count, a.seed);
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

fn interpolate(a: cli::InterpolateArgs) -> anyhow::Result<()> {
    use complete4d::decoder::latent::{interpolate, monotone, write_sequences};
    use complete4d::synth::motion_endpoint;
    let (beta, dec, model) = latent_setup(a.beta.as_deref(), a.decoder.as_deref())?;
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

fn dataset(cmd: DatasetCmd, quiet: bool) -> anyhow::Result<()> {
    use complete4d::motion::dataset::{
        BuildOptions, Dataset, build_to_file, show_segment, stats_text,
    };
    match cmd {
        DatasetCmd::Build {
            count,
            seed,
            out,
            calibration_bvh,
            real_copies,
            threads,
            template_out,
        } => {
            let opts = BuildOptions {
                count,
                seed,
                calibration_bvh: clips(calibration_bvh),
                real_copies,
                threads,
            };
            let bar = Bar::new("segments", quiet);
            let s = build_to_file(&opts, &out, template_out.as_deref(), &|i| {
                bar.set(i as u64, count as u64, "")
            })?;
            drop(bar);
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
