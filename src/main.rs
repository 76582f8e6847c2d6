//! The `complete4d` binary: parses the command line, installs logging and progress bars, calls
//! the library (one function per command, in [`commands`]) and maps errors to exit codes: 0 ok
//! (a closed output pipe included), 1 processing failed, 2 bad input or usage.

mod cli;
mod commands;
mod progress;

use std::process::ExitCode;

use clap::Parser;

fn exit_code(e: &anyhow::Error) -> u8 {
    for cause in e.chain() {
        if let Some(io) = cause.downcast_ref::<std::io::Error>()
            && io.kind() == std::io::ErrorKind::BrokenPipe
        {
            return 0;
        }
        if let Some(serde) = cause.downcast_ref::<serde_json::Error>()
            && serde.io_error_kind() == Some(std::io::ErrorKind::BrokenPipe)
        {
            return 0;
        }
    }
    for cause in e.chain() {
        if let Some(lib) = cause.downcast_ref::<complete4d::Error>() {
            return lib.exit_code() as u8;
        }
        if cause
            .downcast_ref::<complete4d::fit::FitError>()
            .is_some_and(|f| f.is_usage())
        {
            return 2;
        }
    }
    1
}

/// The error and its causes, joined by ": ", leaving out a cause whose text its wrapper already
/// shows (the library's file errors print their I/O cause themselves).
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    progress::init_logging(cli.log.verbose, cli.log.quiet);
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let code = exit_code(&e);
            if code != 0 {
                eprintln!("error: {}", message(&e));
            }
            ExitCode::from(code)
        }
    }
}
