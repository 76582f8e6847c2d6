//! One function per subcommand: typed arguments → the library call → printed results. Files by
//! side: `capture` (inspect, body, synth, fit, batch), `eval` (the evaluations), `model` (datasets,
//! training, sampling, interpolation), `shell` (completions, man pages).

mod capture;
mod eval;
mod model;
mod shell;

use anyhow::Context;

use complete4d::fit::FitOptions;

use crate::cli::{self, Cli, Command};

/// A usage error found while turning arguments into library settings (exit code 2): the
/// library's own [`complete4d::Error::Usage`], the one kind of usage error.
fn usage(message: String) -> complete4d::Error {
    complete4d::Error::Usage(message)
}

/// Runs the command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let quiet = cli.log.quiet;
    match cli.cmd {
        Command::Inspect(a) => capture::inspect(a),
        Command::Body(a) => capture::body(a),
        Command::Synth(a) => capture::synth(a),
        Command::Fit(a) => capture::fit(a, quiet),
        Command::Subject(a) => capture::subject(a),
        Command::Batch(a) => capture::batch(a, quiet),
        Command::Eval(c) => eval::eval(c, quiet),
        Command::Train(a) => model::train(a, quiet),
        Command::Sample(a) => model::sample(a),
        Command::Interpolate(a) => model::interpolate(a),
        Command::Dataset(c) => model::dataset(c, quiet),
        Command::Completions { shell } => shell::completions(shell),
        Command::Man { out } => shell::man(out),
    }
}

/// Parses `--beta b1,…,b8`.
pub(crate) fn parse_beta(b: &str) -> anyhow::Result<[f32; 8]> {
    complete4d::body::parse_beta(b).context("--beta")
}

/// BVH import settings from the `--bvh-*` flags.
pub(crate) fn bvh_import(
    a: &cli::BvhArgs,
) -> anyhow::Result<complete4d::motion::retarget::BvhImport> {
    use complete4d::motion::retarget::{BvhImport, BvhUnits};
    let units = match a.bvh_units {
        None => BvhUnits::Auto,
        Some(u) if u.is_finite() && u > 0.0 => BvhUnits::Scale(u),
        Some(u) => {
            return Err(usage(format!(
                "--bvh-units {u}: must be a positive number of metres per unit"
            ))
            .into());
        }
    };
    let rate_hz = match a.bvh_rate {
        Some(r) if !(r.is_finite() && r > 0.0) => {
            return Err(usage(format!("--bvh-rate {r}: must be a positive rate in Hz")).into());
        }
        r => r,
    };
    let joints = match &a.joint_map {
        Some(p) => {
            complete4d::motion::bvh_map::read_joint_map(p).map_err(complete4d::Error::from)?
        }
        None => Default::default(),
    };
    Ok(BvhImport {
        units,
        rate_hz,
        joints,
    })
}

/// Fit options from the tuning flags (defaults: the fit's).
pub(crate) fn tuned(t: &cli::TuningArgs, mut o: FitOptions) -> anyhow::Result<FitOptions> {
    if let Some(v) = t.priors.prior_z {
        o = o.with_prior_z(v).context("--prior-z")?;
    }
    if let Some(v) = t.priors.prior_beta {
        o = o.with_prior_beta(v).context("--prior-beta")?;
    }
    if let Some(v) = t.placement.placement {
        o = o.with_placement(v).context("--placement")?;
    }
    if let Some(v) = t.placement.placement_scale {
        o = o
            .with_placement_scale_m(v / 1000.0)
            .context("--placement-scale")?;
    }
    if let Some(v) = t.refine.refine {
        o = o.with_refine_iters(v);
    }
    if let Some(v) = t.refine.refine_dense {
        o = o.with_refine_iters_dense(v);
    }
    if let Some(v) = t.refine.refine_basis {
        o = o.with_refine_basis(v);
    }
    if let Some(v) = t.refine.refine_tol {
        o = o.with_refine_tol(v).context("--refine-tol")?;
    }
    if let Some(v) = t.refine.refine_smooth {
        o = o.with_refine_smooth(v).context("--refine-smooth")?;
    }
    if let Some(v) = t.refine.refine_anchor {
        o = o.with_refine_anchor(v).context("--refine-anchor")?;
    }
    if let Some(v) = t.refine.refine_min_slots {
        o = o.with_refine_min_slots(v);
    }
    Ok(o)
}
