//! Dispatch of the subcommands that are more than one library call.

use std::path::Path;

use anyhow::Context;

use complete4d::Error;
use complete4d::body::BodyModel;
use complete4d::motion::dataset::{BuildOptions, Dataset, build, stats_text};

use crate::cli::DatasetCmd;

pub fn dataset(cmd: DatasetCmd, quiet: bool) -> anyhow::Result<()> {
    let model = BodyModel::shipped()?;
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
            let bar = crate::progress_bar(count as u64, "segments", quiet);
            let t0 = std::time::Instant::now();
            let opts = BuildOptions {
                count,
                seed,
                calibration_bvh,
                real_copies,
                threads,
            };
            let (d, template) = build(&model, &opts, &|i| bar.set_position(i as u64))?;
            bar.finish_and_clear();
            d.save(&out)?;
            if let Some(t) = template_out {
                let text = serde_json::to_string_pretty(&template).context("template JSON")?;
                complete4d::io::atomic::write_bytes_atomic(&t, text.as_bytes())?;
            }
            let size = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
            println!(
                "{} segments ({} test) in {:.1} s -> {} ({:.1} MB)",
                d.len(),
                d.split(true).len(),
                t0.elapsed().as_secs_f64(),
                out.display(),
                size as f64 / 1e6
            );
        }
        DatasetCmd::GaitPlot {
            out,
            calibration_bvh,
        } => {
            let reals = complete4d::motion::dataset::real_cycles(&calibration_bvh, &model)?;
            let template = complete4d::motion::dataset::calibrate_template(&reals, &model);
            let n = complete4d::report::gait::plot_gait_curves(
                &model,
                &template,
                &calibration_bvh,
                &out,
            )?;
            println!("{n} real cycles and 3 generated walks -> {}", out.display());
        }
        DatasetCmd::Stats { dataset } => {
            let d = Dataset::load(&dataset)?;
            print!("{}", stats_text(&d));
        }
        DatasetCmd::Show {
            dataset,
            index,
            out,
        } => {
            let d = Dataset::load(&dataset)?;
            if index >= d.len() {
                return Err(Error::Usage(format!(
                    "--index {index}: the dataset has {} segments",
                    d.len()
                ))
                .into());
            }
            let slots = complete4d::motion::chi::decode(d.chi_of(index));
            let m = slots.to_motion(d.beta_of(index));
            write_meshes(&model, &m, &out)?;
            println!(
                "{} meshes of segment {index} ({}) -> {}",
                m.len(),
                d.meta[index].motion_type,
                out.display()
            );
        }
    }
    Ok(())
}

fn write_meshes(
    model: &BodyModel,
    m: &complete4d::motion::Motion,
    out: &Path,
) -> Result<(), Error> {
    for f in 0..m.len() {
        let (v, _) = model.posed(&m.beta, &m.pose(f));
        complete4d::io::ply::write_mesh(&out.join(format!("frame_{f:03}.ply")), &v, &model.faces)?;
    }
    Ok(())
}

pub fn synth(a: crate::cli::SynthArgs) -> anyhow::Result<()> {
    use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob};
    let motion = MotionSource::parse(&a.motion).map_err(Error::Usage)?;
    let body = match (&a.phenotype, &a.beta) {
        (Some(p), _) => {
            SynthBody::Phenotype(complete4d::body::Phenotype::parse(p).map_err(Error::Usage)?)
        }
        (None, Some(b)) => SynthBody::Beta(crate::parse_beta(b)?),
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
    if !(a.duration.is_finite() && a.duration > 0.0 && a.duration <= 60.0) {
        return Err(
            Error::Usage(format!("--duration {}: must be in (0, 60] s", a.duration)).into(),
        );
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
    let (s, _warnings) = complete4d::synth::run(&job)?;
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

pub fn train(a: crate::cli::TrainArgs, quiet: bool) -> anyhow::Result<()> {
    use complete4d::decoder::train::{TrainConfig, plot_history, read_checkpoint, train};
    let device = complete4d::backend::autodiff_device();
    let (mut cfg, resume) = match &a.resume {
        Some(dir) => {
            if let Some(p) = &a.config {
                tracing::warn!(
                    "{}: ignored: a resumed run keeps the configuration stored in {}",
                    p.display(),
                    dir.display()
                );
            }
            let (m, s, c) = read_checkpoint(dir, &device)?;
            (c, Some((m, s)))
        }
        None => {
            let cfg = match &a.config {
                Some(p) => {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    toml::from_str(&text).map_err(|e| {
                        complete4d::error::ConfigError::format(
                            p,
                            "",
                            e.to_string().replace('\n', " "),
                        )
                    })?
                }
                None => TrainConfig::default(),
            };
            (cfg, None)
        }
    };
    if let Some(e) = a.epochs_phase1 {
        cfg.epochs_phase1 = e;
    }
    if let Some(e) = a.epochs_phase2 {
        cfg.epochs_phase2 = e;
    }
    let data = Dataset::load(&a.dataset)?;
    let total = (cfg.epochs_phase1 + cfg.epochs_phase2) as u64;
    let bar = crate::progress_bar(total, "epochs", quiet);
    let done_before = resume.as_ref().map_or(0, |(_, s)| s.history.len() as u64);
    bar.set_position(done_before);
    let ckpt = a.out.join("checkpoints");
    let (model, state) = train(&data, &cfg, &ckpt, resume, &|phase, epoch, epochs, msg| {
        bar.inc(1);
        bar.set_message(format!("phase {phase} {epoch}/{epochs}: {msg}"));
        tracing::debug!("phase {phase} epoch {epoch}/{epochs}: {msg}");
    })?;
    bar.finish_and_clear();
    let facts = serde_json::json!({
        "dataset": a.dataset.display().to_string(),
        "segments_train": data.split(false).len(),
        "config": cfg,
        "seconds": state.seconds,
        "epochs": state.history.len(),
        "final": state.history.last(),
    });
    complete4d::decoder::load::save(&model, facts, &a.out)?;
    plot_history(&state, &a.out.join("loss_curves.png"))?;
    println!(
        "trained {} epochs in {:.0} s -> {}",
        state.history.len(),
        state.seconds,
        a.out.display()
    );
    Ok(())
}

pub fn fit(a: crate::cli::FitArgs, quiet: bool) -> anyhow::Result<()> {
    use complete4d::capture::Segment;
    use complete4d::capture::resample::DataSelection;
    use complete4d::fit::FitOptions;
    use complete4d::pipeline::{FitJob, run_fit};
    let segments = a
        .segment
        .iter()
        .enumerate()
        .map(|(k, s)| Segment::parse_cli(s, k + 1))
        .collect::<Result<Vec<_>, _>>()
        .map_err(Error::Usage)?;
    if a.no_scans && a.no_markers {
        return Err(Error::Usage("--no-scans and --no-markers leave nothing to fit".into()).into());
    }
    if let Some(k) = a.frames.filter(|k| *k < 2 || *k > 100) {
        return Err(Error::Usage(format!("--frames {k}: must be 2-100")).into());
    }
    if let Some(s) = a.observe_first.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(Error::Usage(format!("--observe-first {s}: must be positive")).into());
    }
    let selection = DataSelection {
        scans: !a.no_scans,
        markers: !a.no_markers,
        frames: a.frames,
        points_per_scan: a.points_per_scan,
        observe_first_s: a.observe_first,
        seed: a.seed,
    };
    let mut options = FitOptions {
        selection,
        marker_set: a.marker_set,
        seed: a.seed,
        ..Default::default()
    };
    apply_tuning(&a.tuning, &mut options)?;
    let job = FitJob {
        capture: a.capture,
        out: a.out.clone(),
        segments,
        options,
        decoder: a.decoder,
    };
    let bar = crate::progress_bar(0, "segments", quiet);
    let (outcomes, _) = run_fit(&job, &|i, n, name| {
        bar.set_length(n as u64);
        bar.set_position(i as u64);
        bar.set_message(name.to_string());
    })?;
    bar.finish_and_clear();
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
                eprintln!("{}: failed: {}", o.name, e.clone().unwrap_or_default());
            }
        }
    }
    if failed > 0 {
        return Err(
            Error::Processing(format!("{failed} of {} segments failed", outcomes.len())).into(),
        );
    }
    Ok(())
}

pub fn eval(cmd: crate::cli::EvalCmd, quiet: bool) -> anyhow::Result<()> {
    use complete4d::decoder::eval::{Method, evaluate, table};
    use complete4d::decoder::pca::Pca;
    match cmd {
        crate::cli::EvalCmd::Recon {
            dataset,
            decoder,
            max,
            json,
        } => {
            let device = complete4d::backend::device();
            let d = Dataset::load(&dataset)?;
            let mut test = d.split(true);
            if let Some(m) = max {
                test.truncate(m);
            }
            let t0 = std::time::Instant::now();
            let pca = Pca::fit(&d, &d.split(false), 72, 1, &device);
            tracing::info!("PCA fitted in {:.1} s", t0.elapsed().as_secs_f64());
            let mut decoders = Vec::new();
            let specs = if decoder.is_empty() {
                vec!["decoder (shipped)=shipped".to_string()]
            } else {
                decoder
            };
            for spec in &specs {
                let (label, dir) = spec
                    .split_once('=')
                    .map_or((spec.as_str(), spec.as_str()), |(a, b)| (a, b));
                let (m, _) = if dir == "shipped" {
                    complete4d::decoder::load::shipped(&device)?
                } else {
                    complete4d::decoder::load::load(Path::new(dir), &device)?
                };
                decoders.push((label.to_string(), m));
            }
            let mut methods: Vec<(String, Method)> =
                vec![("PCA (72, true β)".into(), Method::Pca(&pca))];
            for (l, m) in &decoders {
                methods.push((l.clone(), Method::Decoder(m)));
            }
            if let Some((_, m)) = decoders.first() {
                methods.push((
                    format!("DCT basis alone (K={})", m.config.basis),
                    Method::Basis(m),
                ));
            }
            let bar = crate::progress_bar((test.len() * methods.len()) as u64, "sequences", quiet);
            let done = std::sync::atomic::AtomicUsize::new(0);
            let rows = evaluate(&d, &test, &methods, &device, &|_| {
                let n = done.fetch_add(8, std::sync::atomic::Ordering::Relaxed);
                bar.set_position(n as u64);
            });
            bar.finish_and_clear();
            print!("{}", table(&rows, test.len()));
            if let Some(p) = json {
                let text = serde_json::to_string_pretty(&rows)?;
                complete4d::io::atomic::write_bytes_atomic(&p, text.as_bytes())?;
            }
        }
        crate::cli::EvalCmd::Completion {
            dataset,
            count,
            decoder,
            grid,
            work,
            seed,
            json,
            tuning,
        } => {
            let mut base = complete4d::fit::FitOptions {
                seed,
                ..Default::default()
            };
            apply_tuning(&tuning, &mut base)?;
            use complete4d::eval::completion::{Config, full_grid, run, table};
            let device = complete4d::backend::autodiff_device();
            let dec = load_decoder(decoder.as_deref(), &device)?;
            let grid: Vec<Config> = match grid.as_str() {
                "full" => full_grid(),
                "quick" => full_grid()
                    .into_iter()
                    .filter(|c| c.frames == 100 && (c.points == 0 || c.points == 10_000))
                    .collect(),
                cells => cells
                    .split(',')
                    .map(|c| {
                        let f: Vec<&str> = c.trim().split(':').collect();
                        let bad = || {
                            Error::Usage(format!(
                                "--grid: cell {c:?} is not POINTS:FRAMES:m|n (or full, quick)"
                            ))
                        };
                        match f.as_slice() {
                            [p, fr, m] if *m == "m" || *m == "n" => Ok(Config {
                                points: p.parse().map_err(|_| bad())?,
                                frames: fr
                                    .parse::<usize>()
                                    .ok()
                                    .filter(|k| (2..=100).contains(k))
                                    .ok_or_else(bad)?,
                                markers: *m == "m",
                            }),
                            _ => Err(bad()),
                        }
                    })
                    .collect::<Result<Vec<_>, _>>()?,
            };
            let bar = crate::progress_bar(0, "fits", quiet);
            let results = run(&dataset, count, &grid, &dec, &work, &base, &|i, n| {
                bar.set_length(n as u64);
                bar.set_position(i as u64);
            })?;
            bar.finish_and_clear();
            print!("{}", table(&results));
            if let Some(p) = json {
                complete4d::io::atomic::write_bytes_atomic(
                    &p,
                    serde_json::to_string_pretty(&results)?.as_bytes(),
                )?;
            }
        }
        crate::cli::EvalCmd::Real {
            decoder,
            work,
            tuning,
        } => {
            let mut base = complete4d::fit::FitOptions::default();
            apply_tuning(&tuning, &mut base)?;
            let device = complete4d::backend::autodiff_device();
            let dec = load_decoder(decoder.as_deref(), &device)?;
            println!(
                "{:<34} {:<12} {:>15} {:>6} {:>9} {:>14} {:>16} {:>7}",
                "trial",
                "marker set",
                "cycle (s)",
                "used",
                "held out",
                "residual mm",
                "held-out err mm",
                "time s"
            );
            for (file, set) in [
                ("fixtures/c3d/Walk1.c3d", "helen_hayes"),
                ("fixtures/c3d/vicon_zerowire.c3d", "plugin_gait"),
                ("fixtures/c3d/admarche2.c3d", "biogesta17"),
            ] {
                let name = Path::new(file)
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                match complete4d::eval::real::run_trial(
                    Path::new(file),
                    set,
                    &dec,
                    &work.join(&name),
                    &base,
                ) {
                    Ok(r) => println!(
                        "{:<34} {:<12} {:>15} {:>6} {:>9} {:>14.1} {:>16.1} {:>7.2}",
                        name,
                        set,
                        format!("{:.2}-{:.2}", r.segment[0], r.segment[1]),
                        r.used,
                        r.held_out,
                        r.used_residual_mm,
                        r.held_out_error_mm,
                        r.seconds
                    ),
                    Err(e) => println!("{name:<34} {set:<12} failed: {e}"),
                }
            }
        }
    }
    Ok(())
}

/// Applies the tuning flags to fit options.
fn apply_tuning(
    t: &crate::cli::TuningArgs,
    o: &mut complete4d::fit::FitOptions,
) -> Result<(), Error> {
    for (name, v) in [
        ("--prior-z", t.prior_z),
        ("--prior-beta", t.prior_beta),
        ("--refine-smooth", t.refine_smooth),
        ("--refine-anchor", t.refine_anchor),
        ("--placement", t.placement),
    ] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(Error::Usage(format!(
                "{name} {v}: must be a non-negative number"
            )));
        }
    }
    o.prior_z = t.prior_z.unwrap_or(o.prior_z);
    o.prior_beta = t.prior_beta.unwrap_or(o.prior_beta);
    o.placement = match t.placement {
        Some(v) if v > 0.0 => Some(v),
        Some(_) => None,
        None => o.placement,
    };
    o.refine_iters = t.refine.unwrap_or(o.refine_iters);
    o.refine_smooth = t.refine_smooth.unwrap_or(o.refine_smooth);
    o.refine_anchor = t.refine_anchor.unwrap_or(o.refine_anchor);
    o.refine_min_slots = t.refine_min_slots.unwrap_or(o.refine_min_slots);
    Ok(())
}

fn load_decoder(
    dir: Option<&Path>,
    device: &burn::tensor::Device,
) -> anyhow::Result<complete4d::decoder::Cvae> {
    Ok(match dir {
        Some(d) => complete4d::decoder::load::load(d, device)?.0,
        None => complete4d::decoder::load::shipped(device)?.0,
    })
}

/// The β flag (default: mean shape), the decoder and the body model for `sample`/`interpolate`.
fn latent_setup(
    beta: Option<&str>,
    decoder: Option<&std::path::Path>,
) -> anyhow::Result<(
    [f32; 8],
    complete4d::decoder::model::Cvae,
    complete4d::body::BodyModel,
)> {
    let beta = beta.map(crate::parse_beta).transpose()?.unwrap_or([0.0; 8]);
    let device = complete4d::backend::autodiff_device();
    let dec = load_decoder(decoder, &device)?;
    Ok((beta, dec, complete4d::body::BodyModel::shipped()?))
}

pub fn sample(a: crate::cli::SampleArgs) -> anyhow::Result<()> {
    use complete4d::decoder::latent::{sample, write_sequences};
    if a.count == 0 || a.count > 1000 {
        return Err(Error::Usage(format!("--count {}: must be 1-1000", a.count)).into());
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

pub fn interpolate(a: crate::cli::InterpolateArgs) -> anyhow::Result<()> {
    use complete4d::decoder::latent::{interpolate, monotone, write_sequences};
    use complete4d::synth::{MotionSource, segment_chi};
    let (beta, dec, model) = latent_setup(a.beta.as_deref(), a.decoder.as_deref())?;
    let mut ends = Vec::new();
    for text in [&a.a, &a.b] {
        let src = MotionSource::parse(text).map_err(|e| Error::Usage(format!("{text}: {e}")))?;
        let b = match &src {
            MotionSource::Segment(p, i) => {
                let d = complete4d::motion::dataset::Dataset::load(p)?;
                if *i >= d.len() {
                    return Err(Error::Usage(format!(
                        "{text}: segment {i} out of range ({} segments)",
                        d.len()
                    ))
                    .into());
                }
                d.beta_of(*i)
            }
            _ => beta,
        };
        ends.push((segment_chi(&src, &model, b, text)?, b));
    }
    let seqs = interpolate(
        &dec,
        (&ends[0].0, ends[0].1),
        (&ends[1].0, ends[1].1),
        a.steps,
    )?;
    let dirs = write_sequences(&a.out, "step", &seqs, &model)?;
    let ref_dur = |chi: &[f32]| complete4d::motion::chi::decode(chi).duration_s();
    println!(
        "A: {} (duration {:.3} s), B: {} (duration {:.3} s)",
        a.a,
        ref_dur(&ends[0].0),
        a.b,
        ref_dur(&ends[1].0)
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
