//! The summaries `inspect` prints: marker trajectories, scan folders, PLY files and capture
//! folders (counts, rates, ranges, bounding boxes).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::capture::cycles::SegmentPlan;
use crate::io::c3d::{MarkerData, PointKind};
use crate::io::scans::ScanSequence;
use crate::math::median;

/// Summary of marker trajectories.
#[derive(Debug, Clone, Serialize)]
pub struct MarkerSummary {
    /// The file.
    pub file: String,
    /// MANUFACTURER:COMPANY.
    pub vendor: Option<String>,
    /// MANUFACTURER:SOFTWARE (+ version).
    pub software: Option<String>,
    /// Processor and storage of the file.
    pub encoding: String,
    /// Number of points per frame (markers, unlabelled, model outputs).
    pub count: usize,
    /// Labelled markers.
    pub markers: usize,
    /// Unlabelled points.
    pub unlabelled: usize,
    /// Model outputs stored as points.
    pub model_outputs: usize,
    /// Unique labels in file order.
    pub labels: Vec<String>,
    /// Frames per second.
    pub rate_hz: f64,
    /// Number of frames.
    pub frames: usize,
    /// Header first frame.
    pub first_frame: u32,
    /// Duration (s) from first to last sample.
    pub duration_s: f64,
    /// POINT:UNITS.
    pub units: String,
    /// Missing fraction over all points and frames.
    pub missing_fraction: f64,
    /// Missing fraction per label (sorted by label).
    pub missing_by_label: BTreeMap<String, f64>,
    /// SUBJECTS:NAMES.
    pub subjects: Vec<String>,
}

/// Summary of a scan sequence.
#[derive(Debug, Clone, Serialize)]
pub struct ScanSummary {
    /// The folder.
    pub folder: String,
    /// View names (empty for a flat folder).
    pub views: Vec<String>,
    /// Number of frames.
    pub frames: usize,
    /// Scanner rate (Hz).
    pub rate_hz: f64,
    /// First and last frame index.
    pub index_range: [i64; 2],
    /// First and last frame time (s).
    pub time_range_s: [f64; 2],
    /// Last minus first frame time (s).
    pub duration_s: f64,
    /// Points per frame: min, median, max.
    pub points_per_frame: PointsStats,
    /// Axis-aligned bounding box of all points (m, capture frame).
    pub bbox_m: Option<BBox>,
    /// Non-finite points dropped.
    pub dropped_nonfinite: usize,
}

/// Min / median / max point counts.
#[derive(Debug, Clone, Serialize)]
pub struct PointsStats {
    /// Fewest points in a frame.
    pub min: usize,
    /// Median points per frame.
    pub median: f64,
    /// Most points in a frame.
    pub max: usize,
}

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct BBox {
    /// Lower corner.
    pub min: [f32; 3],
    /// Upper corner.
    pub max: [f32; 3],
}

impl BBox {
    pub(crate) fn of(points: impl Iterator<Item = [f32; 3]>) -> Option<BBox> {
        let mut b: Option<BBox> = None;
        for p in points {
            let bb = b.get_or_insert(BBox { min: p, max: p });
            for (k, &c) in p.iter().enumerate() {
                bb.min[k] = bb.min[k].min(c);
                bb.max[k] = bb.max[k].max(c);
            }
        }
        b
    }

    pub(crate) fn contains(&self, p: [f32; 3], margin: f32) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] - margin && p[k] <= self.max[k] + margin)
    }
}

/// Summary of a single PLY file.
#[derive(Debug, Clone, Serialize)]
pub struct PlySummary {
    /// The file.
    pub file: String,
    /// PLY format.
    pub format: String,
    /// Vertices kept.
    pub points: usize,
    /// Triangles.
    pub faces: usize,
    /// Has normals / colours / confidence.
    pub attributes: Vec<String>,
    /// Bounding box (file units).
    pub bbox: Option<BBox>,
    /// Non-finite vertices dropped.
    pub dropped_nonfinite: usize,
    /// Elements and properties read past.
    pub skipped: Vec<String>,
}

/// Summary of a capture folder.
#[derive(Debug, Clone, Serialize)]
pub struct CaptureSummary {
    /// The folder.
    pub capture: String,
    /// The calibration file.
    pub calibration: String,
    /// Scanner rate (Hz).
    pub scanner_rate_hz: Option<f64>,
    /// Scans, when present.
    pub scans: Option<ScanSummary>,
    /// Markers, when present.
    pub markers: Option<MarkerSummary>,
    /// Markers used by the rig (after its label list), sorted.
    pub markers_used: Vec<String>,
    /// Capture-time overlap of scans and markers (s), when both exist and overlap.
    pub overlap_s: Option<[f64; 2]>,
    /// Segments from segments.toml.
    pub segments: Vec<crate::capture::Segment>,
    /// Without segments.toml: the segments `fit` would cut the trial into, and why.
    pub plan: Option<SegmentPlan>,
}

pub(crate) fn round6(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

/// Summarises marker data.
pub fn summarize_markers(m: &MarkerData) -> MarkerSummary {
    let count = |k: PointKind| m.kinds.iter().filter(|x| **x == k).count();
    MarkerSummary {
        file: m.path.display().to_string(),
        vendor: m.manufacturer.clone(),
        software: m.software.clone(),
        encoding: format!("{:?} {}", m.processor, m.storage).to_lowercase(),
        count: m.num_points(),
        markers: count(PointKind::Marker),
        unlabelled: count(PointKind::Unlabelled),
        model_outputs: count(PointKind::ModelOutput),
        labels: m.labels.clone(),
        rate_hz: m.rate_hz,
        frames: m.num_frames,
        first_frame: m.first_frame,
        duration_s: round6(m.num_frames.saturating_sub(1) as f64 / m.rate_hz),
        units: m.units.clone(),
        missing_fraction: round6(m.missing_fraction()),
        missing_by_label: m
            .labels
            .iter()
            .enumerate()
            .map(|(i, l)| (l.clone(), round6(m.missing_fraction_of(i))))
            .collect(),
        subjects: m.subjects.clone(),
    }
}

/// Summarises a scan sequence.
pub fn summarize_scans(s: &ScanSequence) -> ScanSummary {
    let counts: Vec<f64> = s.frames.iter().map(|f| f.points.len() as f64).collect();
    let (t0, t1) = s.time_range_s().unwrap_or((0.0, 0.0));
    ScanSummary {
        folder: s.dir.display().to_string(),
        views: s.views.iter().filter(|v| !v.is_empty()).cloned().collect(),
        frames: s.frames.len(),
        rate_hz: s.rate_hz,
        index_range: [
            s.frames.first().map_or(0, |f| f.index),
            s.frames.last().map_or(0, |f| f.index),
        ],
        time_range_s: [round6(t0), round6(t1)],
        duration_s: round6(t1 - t0),
        points_per_frame: PointsStats {
            min: s.frames.iter().map(|f| f.points.len()).min().unwrap_or(0),
            median: median(&counts).unwrap_or(0.0),
            max: s.frames.iter().map(|f| f.points.len()).max().unwrap_or(0),
        },
        bbox_m: BBox::of(s.frames.iter().flat_map(|f| f.points.iter().copied())),
        dropped_nonfinite: s.dropped_nonfinite,
    }
}
