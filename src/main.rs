//! The `complete4d` binary: parses the command line, installs logging, calls the library and
//! maps errors to exit codes (0 ok, 1 processing failed, 2 bad input or usage).

mod cli;
mod commands;

use std::io::Write;
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use tracing_subscriber::EnvFilter;

use cli::{Cli, Command};

fn init_logging(log: &cli::LogArgs) {
    let level = if log.quiet {
        "error"
    } else {
        match log.verbose {
            0 => "info",
            1 => "debug",
            _ => "trace",
        }
    };
    let filter = EnvFilter::try_from_env("COMPLETE4D_LOG")
        .unwrap_or_else(|_| EnvFilter::new(format!("complete4d={level},warn")));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .without_time()
        .try_init();
}

/// A progress bar on stderr (hidden with -q).
pub fn progress_bar(len: u64, what: &str, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(&format!(
        "{{bar:40}} {{pos}}/{{len}} {what} {{elapsed}} (eta {{eta}})"
    )) {
        bar.set_style(style);
    }
    bar
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let quiet = cli.log.quiet;
    match cli.cmd {
        Command::Dataset(c) => commands::dataset(c, quiet)?,
        Command::Synth(a) => commands::synth(a)?,
        Command::Train(a) => commands::train(a, quiet)?,
        Command::Sample(a) => commands::sample(a)?,
        Command::Interpolate(a) => commands::interpolate(a)?,
        Command::Fit(a) => commands::fit(a, quiet)?,
        Command::Eval(c) => commands::eval(c, quiet)?,
        Command::Inspect(a) => {
            let report = complete4d::report::inspect(&a.path, a.rate)?;
            let mut out = std::io::stdout().lock();
            if a.json {
                serde_json::to_writer_pretty(&mut out, &report).context("writing JSON")?;
                writeln!(out)?;
            } else {
                write!(out, "{}", report.to_text())?;
            }
        }
        Command::Body(a) => {
            let job = body_job(a)?;
            let s = complete4d::body::job::run(&job)?;
            println!(
                "stature {:.3} m ({} vertices, {} markers) -> {}",
                s.stature_m,
                s.vertices,
                s.markers,
                job.out.display()
            );
        }
    }
    Ok(())
}

/// Parses `--beta b1,…,b8`.
pub fn parse_beta(b: &str) -> Result<[f32; 8], complete4d::Error> {
    use complete4d::Error;
    let v: Vec<f32> = b
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f32>()
                .map_err(|_| Error::Usage(format!("--beta: bad number {x:?}")))
        })
        .collect::<Result<_, _>>()?;
    let beta: [f32; 8] = v
        .as_slice()
        .try_into()
        .map_err(|_| Error::Usage(format!("--beta needs 8 numbers, got {}", v.len())))?;
    if beta.iter().any(|x| !x.is_finite() || x.abs() > 10.0) {
        return Err(Error::Usage(
            "--beta values must be finite and within ±10 (β ~ N(0, I))".into(),
        ));
    }
    Ok(beta)
}

fn body_job(a: cli::BodyArgs) -> Result<complete4d::body::job::BodyJob, complete4d::Error> {
    use complete4d::Error;
    use complete4d::body::job::{BodyJob, Shape};
    let shape = match (&a.beta, &a.phenotype) {
        (Some(b), _) => Shape::Beta(parse_beta(b)?),
        (None, Some(p)) => Shape::Phenotype {
            phenotype: complete4d::body::Phenotype::parse(p).map_err(Error::Usage)?,
            exact: a.exact,
        },
        (None, None) => Shape::Beta([0.0; 8]),
    };
    Ok(BodyJob {
        shape,
        pose: a.pose,
        markers: a.markers,
        out: a.out,
        joints_out: a.joints_out,
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(&cli.log);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if let Some(io) = e.downcast_ref::<std::io::Error>()
                && io.kind() == std::io::ErrorKind::BrokenPipe
            {
                return ExitCode::SUCCESS;
            }
            let code = e
                .downcast_ref::<complete4d::Error>()
                .map_or(1, |e| e.exit_code());
            eprintln!("error: {e:#}");
            ExitCode::from(code as u8)
        }
    }
}
