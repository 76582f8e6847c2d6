//! Integration tests: the CLI end to end on `fixtures/`, and every real file the readers must handle.
//! One test binary (see Cargo.toml); each module covers one stage.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

mod batch;
mod binary;
mod body_cli;
mod body_model;
mod bvh_import;
mod c3d_files;
mod capture_folder;
mod decoder;
mod fill;
mod fit;
mod fit_gradient;
mod marker_labels;
mod motion;
mod refine;
mod synth;
mod trial;
