//! Shell completions and man pages, generated from the command line's own definition so they
//! never drift from it.

use std::path::PathBuf;

use anyhow::Context;
use clap::CommandFactory;

use crate::cli::Cli;

/// Prints the completion script for `shell`.
pub fn completions(shell: clap_complete::Shell) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut cmd = Cli::command();
    // Into a buffer first: the generator panics on a closed pipe (`| head`), our writer does not.
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut cmd, "complete4d", &mut script);
    std::io::stdout()
        .write_all(&script)
        .context("writing the completion script")
}

/// Prints the man page, or writes a page per command into `out`.
pub fn man(out: Option<PathBuf>) -> anyhow::Result<()> {
    let cmd = Cli::command();
    match out {
        None => clap_mangen::Man::new(cmd)
            .render(&mut std::io::stdout())
            .context("writing the man page"),
        Some(dir) => {
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            clap_mangen::generate_to(cmd, &dir)
                .with_context(|| format!("writing man pages into {}", dir.display()))
        }
    }
}
