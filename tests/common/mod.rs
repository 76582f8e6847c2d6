//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};

/// Path of a file under `fixtures/`.
pub fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

/// The `complete4d` binary, ready for arguments.
pub fn bin() -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("complete4d").expect("binary built");
    c.env_remove("COMPLETE4D_LOG");
    c
}

/// The default fit options on the markers alone.
pub fn markers_only() -> complete4d::fit::FitOptions {
    complete4d::fit::FitOptions {
        selection: complete4d::capture::resample::DataSelection {
            scans: false,
            markers: true,
            ..Default::default()
        },
        ..Default::default()
    }
}
