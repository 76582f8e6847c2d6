//! What a C3D read gives: the kind of each point and the marker trajectories.

use std::path::PathBuf;

use serde::Serialize;

use super::{C3dEvent, Processor};
use crate::warnings::Warnings;

/// What kind of entry a C3D point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PointKind {
    /// A labelled marker (or a virtual point the vendor computed from markers).
    Marker,
    /// An unlabelled trajectory (`*NN` or empty label).
    Unlabelled,
    /// A model output stored as a point (listed in POINT:ANGLES/FORCES/MOMENTS/POWERS/…).
    ModelOutput,
}

/// Marker trajectories read from a C3D file, in metres, on the C3D clock.
#[derive(Debug, Clone)]
pub struct MarkerData {
    /// The file read.
    pub path: PathBuf,
    /// Frames per second.
    pub rate_hz: f64,
    /// Header first frame number (often not 1).
    pub first_frame: u32,
    /// Number of frames read.
    pub num_frames: usize,
    /// Unique labels, one per point (after trimming, prefix stripping and disambiguation).
    pub labels: Vec<String>,
    /// Labels as stored (trimmed), one per point.
    pub raw_labels: Vec<String>,
    /// Kind of each point.
    pub kinds: Vec<PointKind>,
    /// Positions (m), frame-major: `positions_m[frame * num_points + point]`; zero where missing.
    pub positions_m: Vec<[f32; 3]>,
    /// Whether each sample is present, same layout.
    pub valid: Vec<bool>,
    /// `POINT:UNITS` as stored (or `mm (assumed)`).
    pub units: String,
    /// Processor that wrote the file.
    pub processor: Processor,
    /// `integer` or `float`.
    pub storage: &'static str,
    /// MANUFACTURER:COMPANY, when present.
    pub manufacturer: Option<String>,
    /// MANUFACTURER:SOFTWARE (with VERSION_LABEL/VERSION), when present.
    pub software: Option<String>,
    /// SUBJECTS:NAMES, when present.
    pub subjects: Vec<String>,
    /// The `EVENT` group's events (gait events marked in the capture software), sorted by time.
    pub events: Vec<C3dEvent>,
    /// What the read had to guess, skip or repair.
    pub warnings: Warnings,
    /// Where and how the samples are stored (to rewrite them in place).
    pub storage_layout: StorageLayout,
}

/// Where and how a C3D file stores its point samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StorageLayout {
    /// First byte of the data block.
    pub start: usize,
    /// Bytes per frame (points and analog samples).
    pub frame_bytes: usize,
    /// Float (else integer) storage.
    pub is_float: bool,
    /// Integer scale factor (file units per count).
    pub scale: f64,
    /// File units to metres.
    pub to_m: f64,
}

impl MarkerData {
    /// Number of points per frame.
    pub fn num_points(&self) -> usize {
        self.labels.len()
    }

    /// Position of `point` at `frame`, `None` when missing or out of range.
    pub fn position(&self, frame: usize, point: usize) -> Option<[f32; 3]> {
        let n = self.num_points();
        if point >= n || frame >= self.num_frames {
            return None;
        }
        let i = frame * n + point;
        self.valid[i].then(|| self.positions_m[i])
    }

    /// Time of `frame` on the C3D clock (s).
    pub fn time_s(&self, frame: usize) -> f64 {
        (self.first_frame as f64 - 1.0 + frame as f64) / self.rate_hz
    }

    /// Index of the point with this (unique) label.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }

    /// Fraction of missing samples over all points and frames (0 when there are none).
    pub fn missing_fraction(&self) -> f64 {
        if self.valid.is_empty() {
            return 0.0;
        }
        self.valid.iter().filter(|v| !**v).count() as f64 / self.valid.len() as f64
    }

    /// Fraction of missing samples of one point.
    pub fn missing_fraction_of(&self, point: usize) -> f64 {
        let n = self.num_points();
        if self.num_frames == 0 || point >= n {
            return 0.0;
        }
        let missing = (0..self.num_frames)
            .filter(|f| !self.valid[f * n + point])
            .count();
        missing as f64 / self.num_frames as f64
    }
}
