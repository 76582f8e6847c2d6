//! `inspect`, `body`, `synth`, `fit` and `batch`.

use std::io::Write;

use anyhow::Context;

use complete4d::fit::FitOptions;

use super::{parse_beta, tuned, usage};
use crate::cli;
use crate::progress::Bar;

pub fn inspect(a: cli::InspectArgs) -> anyhow::Result<()> {
    let report = complete4d::report::inspect(&a.path, a.rate, &super::bvh_import(&a.bvh)?)?;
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

pub fn body(a: cli::BodyArgs) -> anyhow::Result<()> {
    use complete4d::body::job::{BodyJob, Shape};
    let shape = match (&a.beta, &a.phenotype) {
        (Some(b), _) => Shape::Beta(parse_beta(b)?),
        (None, Some(p)) => Shape::Phenotype {
            phenotype: complete4d::body::Phenotype::parse(p)
                .map_err(usage)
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

pub fn synth(a: cli::SynthArgs) -> anyhow::Result<()> {
    use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob};
    let motion = MotionSource::parse(&a.motion)
        .map_err(usage)
        .context("--motion")?
        .with_bvh_import(super::bvh_import(&a.bvh)?);
    let body = match (&a.phenotype, &a.beta) {
        (Some(p), _) => SynthBody::Phenotype(
            complete4d::body::Phenotype::parse(p)
                .map_err(usage)
                .context("--phenotype")?,
        ),
        (None, Some(b)) => SynthBody::Beta(parse_beta(b)?),
        (None, None) => SynthBody::Phenotype(complete4d::body::Phenotype::random_adult(
            a.seed.value ^ 0xAD17,
        )),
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
        seed: a.seed.value,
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

/// `--segment START_S:END_S` values as segments `seg_01`, `seg_02`, ….
fn cli_segments(specs: &[String]) -> anyhow::Result<Vec<complete4d::capture::Segment>> {
    specs
        .iter()
        .enumerate()
        .map(|(k, s)| complete4d::capture::Segment::parse_cli(s, k + 1))
        .collect::<Result<Vec<_>, _>>()
        .map_err(usage)
        .context("--segment")
}

/// A `--marker-set`/`--subject` value: a file given relative to the working folder becomes
/// absolute (the fit resolves relative set paths against the capture's calibration folder, as
/// `calib.toml` names them); a shipped set's name stays a name.
fn cli_marker_set(v: String) -> String {
    let p = std::path::Path::new(&v);
    match std::path::absolute(p) {
        Ok(abs) if p.is_relative() && p.is_file() => abs.display().to_string(),
        _ => v,
    }
}

/// A `--marker-set` value, checked before any fitting (a shipped name, or a file that parses as a
/// marker set; its vertices are checked by the fit against the body model), then as
/// [`cli_marker_set`].
fn checked_marker_set(v: String) -> anyhow::Result<String> {
    complete4d::body::MarkerSet::resolve(&v, std::path::Path::new("."), usize::MAX)
        .map_err(complete4d::Error::from)
        .context("--marker-set")?;
    Ok(cli_marker_set(v))
}

pub fn fit(a: cli::FitArgs, quiet: bool) -> anyhow::Result<()> {
    use complete4d::capture::resample::DataSelection;
    use complete4d::pipeline::{FitJob, run_fit};
    let segments = cli_segments(&a.segment)?;
    let selection = DataSelection {
        scans: !a.data.no_scans,
        markers: !a.data.no_markers,
        frames: a.data.frames,
        points_per_scan: a.data.points_per_scan,
        observe_first_s: a.data.observe_first,
        seed: a.seed.value,
    };
    let marker_set = match &a.markers.subject {
        Some(p) => {
            // Only whether it is a subject file; the fit checks its vertices against the model.
            let text = std::fs::read_to_string(p)
                .map_err(|e| complete4d::Error::from(complete4d::error::BodyError::io(p, e)))
                .context("--subject")?;
            let s = complete4d::body::MarkerSet::parse(&text, p, usize::MAX)
                .map_err(complete4d::Error::from)
                .context("--subject")?;
            if s.beta.is_none() {
                return Err(usage(format!(
                    "{}: a marker set without beta, not a subject file (use --marker-set)",
                    p.display()
                )))
                .context("--subject");
            }
            Some(cli_marker_set(p.display().to_string()))
        }
        None => a.markers.marker_set.map(checked_marker_set).transpose()?,
    };
    let mut base = FitOptions {
        seed: a.seed.value,
        ..Default::default()
    };
    base.markers.set = marker_set;
    base.markers.attach = !a.markers.no_attach;
    let base = base.with_selection(selection).map_err(|e| {
        let flag = match &e {
            complete4d::fit::FitError::Option { option, .. } => match *option {
                "frames" => "--frames",
                "points_per_scan" => "--points-per-scan",
                "observe_first_s" => "--observe-first",
                _ => "--no-scans, --no-markers",
            },
            _ => "fit options",
        };
        anyhow::Error::new(e).context(flag)
    })?;
    let job = FitJob {
        capture: a.capture,
        out: a.out,
        segments,
        options: tuned(&a.tuning, base)?,
        decoder: a.decoder.path,
        rate_hz: match a.rate {
            Some(r) if !(r.is_finite() && r > 0.0 && r <= 10_000.0) => {
                return Err(usage(format!("{r} Hz: must be in (0, 10000]"))).context("--rate");
            }
            r => r,
        },
    };
    let bar = Bar::new("segments", quiet);
    let run = run_fit(&job, &|i, n, name| bar.set(i as u64, n as u64, name))?;
    drop(bar);
    let outcomes = run.segments;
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
    if let Some(t) = &run.trial {
        println!(
            "trial: {} ({} frames, {:.3}-{:.3} s, {} segments; largest joint jump {:.1} mm; fastest joint {} {:.1} m/s at {:.3} s)",
            t.dir.display(),
            t.frames,
            t.time_range_s[0],
            t.time_range_s[1],
            t.segments.len(),
            t.largest_joint_jump_mm,
            t.fastest_joint_at.0,
            t.fastest_joint_m_s,
            t.fastest_joint_at.1
        );
    }
    if failed > 0 {
        anyhow::bail!("{failed} of {} segments failed", outcomes.len());
    }
    Ok(())
}

pub fn batch(a: cli::BatchArgs, quiet: bool) -> anyhow::Result<()> {
    use complete4d::batch::{BatchJob, run_batch};
    let job = BatchJob {
        manifest: a.manifest,
        out: a.out,
        shard: a.shard,
        jobs: a.jobs,
        threads: a.threads,
        decoder: a.decoder.path,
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

pub fn subject(a: cli::SubjectArgs) -> anyhow::Result<()> {
    use complete4d::subject::{CALIBRATION_PLACEMENT, SubjectJob, calibrate};
    let segments = cli_segments(&a.segment)?;
    let mut base = FitOptions {
        seed: a.seed.value,
        ..Default::default()
    };
    base.markers.set = a.marker_set.map(checked_marker_set).transpose()?;
    base.markers.attach = !a.no_attach;
    let name = a.name.clone().unwrap_or_else(|| {
        a.out
            .file_stem()
            .map_or("subject".into(), |s| s.to_string_lossy().into_owned())
    });
    let job = SubjectJob {
        captures: a.captures,
        segments,
        cycles: a.cycles,
        passes: a.passes,
        options: tuned(&a.tuning, base)?,
        placement: a
            .tuning
            .placement
            .placement
            .unwrap_or(CALIBRATION_PLACEMENT),
        name,
    };
    let device = complete4d::backend::autodiff_device();
    let decoder = complete4d::decoder::load::load_or_shipped(a.decoder.path.as_deref(), &device)?;
    let model = complete4d::body::BodyModel::shipped()?;
    let mut warnings = complete4d::warnings::Warnings::new();
    let set = calibrate(&job, &decoder, &model, &mut warnings)?;
    let header = format!(
        "Subject calibration written by complete4d subject: a marker set with the subject's\nshape (beta). Reuse: complete4d fit CAPTURE --subject {}",
        a.out.display()
    );
    complete4d::io::atomic::write_bytes_atomic(&a.out, set.to_toml(&header)?.as_bytes())?;
    let cal = set.calibration.as_ref();
    let res: Vec<f64> = cal.map_or(Vec::new(), |c| c.residual_mm.values().copied().collect());
    println!(
        "subject {}: {} markers from {} segments ({} passes), mean residual {:.1} mm -> {}",
        set.name,
        set.markers.len(),
        cal.map_or(0, |c| c.segments.len()),
        cal.map_or(0, |c| c.passes),
        res.iter().sum::<f64>() / res.len().max(1) as f64,
        a.out.display()
    );
    let mut moved: Vec<(&String, &f64)> = cal.map_or(Vec::new(), |c| c.moved_mm.iter().collect());
    moved.sort_by(|a, b| b.1.total_cmp(a.1).then(a.0.cmp(b.0)));
    if !moved.is_empty() {
        let top: Vec<String> = moved
            .iter()
            .take(MOVED_SHOWN)
            .map(|(l, d)| format!("{l} {d:.1} mm"))
            .collect();
        println!("  moved most from the set's placement: {}", top.join(", "));
    }
    if let Some(c) = cal.filter(|c| !c.relaxed.is_empty()) {
        println!(
            "  outliers of the first pass, placed under a relaxed prior: {}",
            c.relaxed.join(", ")
        );
    }
    Ok(())
}

/// Labels named in `subject`'s summary of the markers the calibration moved most.
const MOVED_SHOWN: usize = 5;
