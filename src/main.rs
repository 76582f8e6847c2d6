//! The `complete4d` binary: parses the command line, installs logging, calls the library and
//! maps errors to exit codes (0 ok, 1 processing failed, 2 bad input or usage).

mod cli;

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

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.cmd {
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
    }
    Ok(())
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
