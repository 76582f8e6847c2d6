//! `eval recon`, `eval completion`, `eval real`.

use anyhow::Context;

use complete4d::fit::FitOptions;

use super::tuned;
use crate::cli::EvalCmd;
use crate::cli::{EvalBvh, EvalCompletion, EvalEvents, EvalGaps, EvalReal, EvalRecon, EvalTrial};
use crate::progress::Bar;

pub fn eval(cmd: EvalCmd, quiet: bool) -> anyhow::Result<()> {
    match cmd {
        EvalCmd::Recon(a) => recon(a, quiet),
        EvalCmd::Completion(a) => completion(a, quiet),
        EvalCmd::Real(a) => real(a, quiet),
        EvalCmd::Gaps(a) => gaps(a, quiet),
        EvalCmd::Bvh(a) => bvh(a),
        EvalCmd::Events(a) => events(a),
        EvalCmd::Trial(a) => trial(a),
    }
}

/// `eval recon`: the reconstruction table.
fn recon(a: EvalRecon, quiet: bool) -> anyhow::Result<()> {
    let EvalRecon {
        dataset,
        decoder,
        max,
        origin,
        json,
    } = a;
    let bar = Bar::new("sequences", quiet);
    let (rows, n) = complete4d::decoder::eval::recon(&dataset, &decoder, max, origin, &|i, t| {
        bar.set(i as u64, t as u64, "")
    })?;
    drop(bar);
    print!("{}", complete4d::decoder::eval::table(&rows, n));
    write_json(json.path, &rows, "reconstruction table")?;
    Ok(())
}

/// `eval completion`: the completion grid on simulated captures.
fn completion(a: EvalCompletion, quiet: bool) -> anyhow::Result<()> {
    let EvalCompletion {
        dataset,
        count,
        decoder,
        grid,
        work,
        seed,
        origin,
        placement_error,
        skirt,
        segments,
        keep,
        json,
        tuning,
    } = a;
    let seed = seed.value;
    use complete4d::eval::completion::{TestSet, run};
    use complete4d::eval::completion_table::{outliers, table};
    if !(0.0..=100.0).contains(&placement_error) {
        return Err(super::usage(format!(
            "--placement-error {placement_error}: must be in [0, 100] mm"
        ))
        .into());
    }
    if !(0.0..=1.2).contains(&skirt) {
        return Err(super::usage(format!("--skirt {skirt}: must be in [0, 1.2] m")).into());
    }
    let (base, dec) = seeded(&tuning, seed, decoder.path.as_deref())?;
    let bar = Bar::new("fits", quiet);
    let set = TestSet {
        dataset: &dataset,
        count,
        origin,
        placement_error_mm: placement_error,
        skirt_m: skirt,
        only: &segments,
        keep,
    };
    let results = run(&set, &grid.0, &dec, &work, &base, &|i, n| {
        bar.set(i as u64, n as u64, "")
    })?;
    drop(bar);
    print!("{}{}", table(&results), outliers(&results));
    write_json(json.path, &results, "completion results")?;
    Ok(())
}

/// `eval real`: the real-trial table.
fn real(a: EvalReal, quiet: bool) -> anyhow::Result<()> {
    let EvalReal {
        decoder,
        trial,
        json,
        work,
        tuning,
    } = a;
    use complete4d::eval::real::{run_all, table};
    let base = tuned(&tuning, FitOptions::default())?;
    let trials = real_trials(&trial)?;
    let device = complete4d::backend::autodiff_device();
    let dec = complete4d::decoder::load::load_or_shipped(decoder.path.as_deref(), &device)?;
    let bar = Bar::new("trials", quiet);
    let rows = run_all(&trials, &dec, &work, &base, &|i, n, name| {
        bar.set(i as u64, n as u64, name)
    });
    drop(bar);
    print!("{}", table(&rows));
    let ok: Vec<_> = rows.iter().filter_map(|r| r.1.as_ref().ok()).collect();
    write_json(json.path, &ok, "real-trial results")?;
    Ok(())
}

/// `eval gaps`: the gap-filling table beside the lab's fills.
fn gaps(a: EvalGaps, quiet: bool) -> anyhow::Result<()> {
    let EvalGaps {
        decoder,
        trial,
        lengths,
        seed,
        json,
        work,
        tuning,
    } = a;
    let seed = seed.value;
    use complete4d::eval::gaps::{run_all, table};
    if lengths.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
        return Err(super::usage(format!(
            "--lengths {lengths:?}: every gap length must be a positive number of seconds"
        ))
        .into());
    }
    let base = tuned(&tuning, FitOptions::default())?;
    let trials = real_trials(&trial)?;
    let device = complete4d::backend::autodiff_device();
    let dec = complete4d::decoder::load::load_or_shipped(decoder.path.as_deref(), &device)?;
    let bar = Bar::new("trials", quiet);
    let rows = run_all(
        &trials,
        &dec,
        &work,
        &base,
        &lengths,
        seed,
        &|i, n, name| bar.set(i as u64, n as u64, name),
    );
    drop(bar);
    print!("{}", table(&rows));
    let ok: Vec<_> = rows.iter().filter_map(|r| r.1.as_ref().ok()).collect();
    write_json(json.path, &ok, "gap-filling results")?;
    Ok(())
}

/// `eval bvh`: the BVH import table.
fn bvh(a: EvalBvh) -> anyhow::Result<()> {
    let EvalBvh { files, bvh, json } = a;
    use complete4d::report::inspect_bvh::inspect_bvh;
    let opts = super::bvh_import(&bvh)?;
    let rows: Vec<_> = files
        .iter()
        .map(|f| (f.clone(), inspect_bvh(f, &opts).map_err(|e| e.to_string())))
        .collect();
    print!("{}", complete4d::eval::bvh::table(&rows));
    let ok: Vec<_> = rows
        .iter()
        .filter_map(|r| r.1.as_ref().ok().map(|x| &x.0))
        .collect();
    write_json(json.path, &ok, "BVH imports")?;
    let failed = rows.iter().filter(|r| r.1.is_err()).count();
    if failed > 0 {
        anyhow::bail!("{failed} of {} BVH files did not import", rows.len());
    }
    Ok(())
}

/// `eval events`: gait events against the file's own.
fn events(a: EvalEvents) -> anyhow::Result<()> {
    let EvalEvents { files, json } = a;
    use complete4d::eval::events::{compare, table};
    let rows: Vec<_> = files
        .iter()
        .map(|f| (f.clone(), compare(f).map_err(|e| e.to_string())))
        .collect();
    print!("{}", table(&rows));
    let ok: Vec<_> = rows.iter().filter_map(|r| r.1.as_ref().ok()).collect();
    write_json(json.path, &ok, "event agreement")?;
    Ok(())
}

/// `eval trial`: a simulated whole trial.
fn trial(a: EvalTrial) -> anyhow::Result<()> {
    let EvalTrial {
        motion,
        duration,
        points,
        no_markers,
        frames,
        bvh,
        decoder,
        work,
        seed,
        json,
        tuning,
    } = a;
    let seed = seed.value;
    use complete4d::eval::trial::{TrialEvalJob, run, table};
    let motion = complete4d::synth::MotionSource::parse(&motion)
        .map_err(super::usage)
        .context("--motion")?
        .with_bvh_import(super::bvh_import(&bvh)?);
    let (mut options, dec) = seeded(&tuning, seed, decoder.path.as_deref())?;
    options.selection.frames = frames;
    let model = complete4d::body::model::BodyModel::shipped()?;
    let job = TrialEvalJob {
        motion,
        duration_s: duration,
        seed,
        points,
        markers: !no_markers,
        work,
        options,
    };
    let r = run(&job, &dec, &model)?;
    print!("{}", table(&r));
    write_json(json.path, &r, "trial evaluation")?;
    Ok(())
}

/// The trials of `--trial` (default: the embedded ones).
fn real_trials(specs: &[String]) -> anyhow::Result<Vec<complete4d::eval::real::RealTrial>> {
    use complete4d::eval::real::{RealTrial, shipped_trials};
    if specs.is_empty() {
        return Ok(shipped_trials());
    }
    specs
        .iter()
        .map(|t| RealTrial::parse(t))
        .collect::<Result<_, _>>()
        .context("--trial")
}

/// Writes `value` as pretty JSON to `path` when one is given.
fn write_json<T: serde::Serialize + ?Sized>(
    path: Option<std::path::PathBuf>,
    value: &T,
    what: &str,
) -> anyhow::Result<()> {
    if let Some(p) = path {
        let text = complete4d::error::to_json_pretty(value, what)?;
        complete4d::io::atomic::write_bytes_atomic(&p, text.as_bytes())?;
    }
    Ok(())
}

/// The fit options of the tuning flags with `seed`, and the decoder (given or shipped).
fn seeded(
    tuning: &crate::cli::TuningArgs,
    seed: u64,
    decoder: Option<&std::path::Path>,
) -> anyhow::Result<(FitOptions, complete4d::decoder::model::Cvae)> {
    let options = tuned(
        tuning,
        FitOptions {
            seed,
            ..Default::default()
        },
    )?;
    let device = complete4d::backend::autodiff_device();
    let dec = complete4d::decoder::load::load_or_shipped(decoder, &device)?;
    Ok((options, dec))
}
