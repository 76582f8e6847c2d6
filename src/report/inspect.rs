//! `inspect`: what a capture folder, a scan folder, a C3D, BVH or PLY file holds, as a human summary
//! or a stable JSON report (keys in a fixed order, maps sorted).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::capture::cycles::SegmentPlan;
use crate::capture::{Capture, CaptureOptions};
use crate::error::{CaptureError, Error};
use crate::io::c3d::{MarkerData, PointKind};
use crate::io::ply::read_ply;
use crate::io::scans::{ScanReadOptions, ScanSequence, read_scans};
use crate::math::median;
use crate::warnings::{Warning, Warnings};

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
    fn of(points: impl Iterator<Item = [f32; 3]>) -> Option<BBox> {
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

    fn contains(&self, p: [f32; 3], margin: f32) -> bool {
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

/// What `inspect` found.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Inspection {
    /// A capture folder.
    Capture {
        /// Its summary.
        #[serde(flatten)]
        summary: CaptureSummary,
        /// Warnings.
        warnings: Vec<Warning>,
    },
    /// A C3D file.
    Markers {
        /// Its summary.
        #[serde(flatten)]
        summary: MarkerSummary,
        /// The segments `fit` would cut the trial into, and why.
        plan: Option<SegmentPlan>,
        /// How each labelled marker maps to the body: (label, set / dictionary / attached).
        label_map: Vec<(String, String)>,
        /// Warnings.
        warnings: Vec<Warning>,
    },
    /// A scan folder (rate from `--rate`, default 50 Hz).
    Scans {
        /// Its summary.
        #[serde(flatten)]
        summary: ScanSummary,
        /// Warnings.
        warnings: Vec<Warning>,
    },
    /// A BVH file.
    Bvh {
        /// Its summary.
        #[serde(flatten)]
        summary: crate::report::inspect_bvh::BvhSummary,
        /// Warnings.
        warnings: Vec<Warning>,
    },
    /// A PLY file.
    Ply {
        /// Its summary.
        #[serde(flatten)]
        summary: PlySummary,
        /// Warnings.
        warnings: Vec<Warning>,
    },
}

fn round6(v: f64) -> f64 {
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

/// Inspects a capture folder, a `scans` folder, a `.c3d`, `.bvh` or `.ply` file (`bvh`: how to
/// import a BVH file).
///
/// # Errors
/// Any read error of the inspected files.
pub fn inspect(
    path: &Path,
    scan_rate_hz: f64,
    bvh: &crate::motion::retarget::BvhImport,
) -> Result<Inspection, Error> {
    if path.is_dir() {
        if path.join("calib.toml").is_file() {
            return inspect_capture(path);
        }
        if path.join("scans").is_dir() || path.join("markers.c3d").is_file() {
            return Err(CaptureError::format(
                path,
                "",
                "looks like a capture folder (scans/ or markers.c3d) but has no calib.toml",
            )
            .into());
        }
        let opts = ScanReadOptions {
            rate_hz: scan_rate_hz,
            to_m: 1.0,
            capture_from_view: BTreeMap::new(),
            max_points: None,
            seed: 0,
        };
        let s = read_scans(path, &opts)?;
        return Ok(Inspection::Scans {
            summary: summarize_scans(&s),
            warnings: s.warnings.as_slice().to_vec(),
        });
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "c3d" => {
            let cap = Capture::load(path, &CaptureOptions::default())?;
            let Some(m) = &cap.markers else {
                return Err(CaptureError::format(path, "", "no markers read").into());
            };
            let summary = summarize_markers(&m.data);
            let mut warnings = cap.warnings.clone();
            let plan = plan_of(&cap, &mut warnings);
            let model = crate::body::BodyModel::shipped()?;
            let labels: Vec<String> = m
                .labels
                .iter()
                .zip(&m.used)
                .filter(|(_, u)| **u)
                .map(|(l, _)| l.clone())
                .collect();
            let label_map = crate::body::labels::describe(&labels, None, &model)?;
            Ok(Inspection::Markers {
                summary,
                plan,
                label_map,
                warnings: warnings.as_slice().to_vec(),
            })
        }
        "bvh" => {
            let (summary, notes) = crate::report::inspect_bvh::inspect_bvh(path, bvh)?;
            let mut warnings = Warnings::new();
            for n in notes {
                warnings.push(path.display().to_string(), n);
            }
            Ok(Inspection::Bvh {
                summary,
                warnings: warnings.as_slice().to_vec(),
            })
        }
        "ply" => {
            let (d, rep) = read_ply(path)?;
            let mut attributes = Vec::new();
            if d.normals.is_some() {
                attributes.push("normals".to_string());
            }
            if d.colors.is_some() {
                attributes.push("colors".to_string());
            }
            if d.confidence.is_some() {
                attributes.push("confidence".to_string());
            }
            let mut warnings = Warnings::new();
            if rep.dropped_nonfinite > 0 {
                warnings.push(
                    path.display().to_string(),
                    format!(
                        "{} vertices with non-finite coordinates dropped",
                        rep.dropped_nonfinite
                    ),
                );
            }
            if rep.dropped_faces > 0 {
                warnings.push(
                    path.display().to_string(),
                    format!(
                        "{} faces dropped (degenerate or using dropped vertices)",
                        rep.dropped_faces
                    ),
                );
            }
            Ok(Inspection::Ply {
                summary: PlySummary {
                    file: path.display().to_string(),
                    format: rep.format,
                    points: d.points.len(),
                    faces: d.faces.len(),
                    attributes,
                    bbox: BBox::of(d.points.iter().copied()),
                    dropped_nonfinite: rep.dropped_nonfinite,
                    skipped: rep.skipped,
                },
                warnings: warnings.as_slice().to_vec(),
            })
        }
        _ if !path.exists() => Err(CaptureError::format(path, "", "no such file or folder").into()),
        _ => Err(CaptureError::format(
            path,
            "",
            "not a capture folder, scan folder, .c3d, .bvh or .ply file",
        )
        .into()),
    }
}

/// The segment plan of a capture without segments; a failure is a warning.
fn plan_of(cap: &Capture, warnings: &mut Warnings) -> Option<SegmentPlan> {
    match crate::capture::cycles::plan(cap) {
        Ok(p) => Some(p),
        Err(e) => {
            warnings.push(
                cap.root.display().to_string(),
                format!("no segments can be planned: {e}"),
            );
            None
        }
    }
}

fn inspect_capture(root: &Path) -> Result<Inspection, Error> {
    let cap = Capture::load(root, &CaptureOptions::default())?;
    let mut warnings = cap.warnings.clone();
    let scans = cap.scans.as_ref().map(summarize_scans);
    let markers = cap.markers.as_ref().map(|m| summarize_markers(&m.data));
    let mut markers_used: Vec<String> = cap
        .markers
        .as_ref()
        .map(|m| {
            m.labels
                .iter()
                .zip(&m.used)
                .filter(|(_, u)| **u)
                .map(|(l, _)| l.clone())
                .collect()
        })
        .unwrap_or_default();
    markers_used.sort();
    let overlap = cap.data_time_range_s();
    let src = root.display().to_string();
    if let (Some(s), Some(m)) = (&cap.scans, &cap.markers) {
        match overlap {
            None => warnings.push(
                &src,
                "scans and markers do not overlap in capture time: check mocap.time_offset_s",
            ),
            Some((lo, hi)) => {
                // Markers should fall inside the scanned volume after calibration.
                let bbox = BBox::of(
                    s.frames
                        .iter()
                        .filter(|f| f.time_s >= lo && f.time_s <= hi)
                        .flat_map(|f| f.points.iter().copied()),
                );
                if let Some(b) = bbox {
                    let (mut inside, mut total) = (0usize, 0usize);
                    for f in 0..m.data.num_frames {
                        let t = m.time_s(f);
                        if t < lo || t > hi {
                            continue;
                        }
                        for p in 0..m.labels.len() {
                            if let (Some(x), true) = (m.position(f, p), m.used[p]) {
                                total += 1;
                                inside += b.contains(x, 0.3) as usize;
                            }
                        }
                    }
                    if total > 0 && (inside as f64) < 0.9 * total as f64 {
                        warnings.push(
                            &src,
                            format!(
                                "only {:.0} % of marker samples fall inside the scanned volume (+0.3 m): check mocap.capture_from_mocap",
                                100.0 * inside as f64 / total as f64
                            ),
                        );
                    }
                }
            }
        }
    }
    if let Some((lo, hi)) = overlap {
        for seg in &cap.segments {
            if seg.start_s < lo - 1e-9 || seg.end_s > hi + 1e-9 {
                warnings.push(
                    &src,
                    format!(
                        "segment {} [{}, {}] s lies partly outside the data [{lo:.3}, {hi:.3}] s",
                        seg.name, seg.start_s, seg.end_s
                    ),
                );
            }
        }
    }
    let summary = CaptureSummary {
        capture: src,
        calibration: cap.calib.path.display().to_string(),
        scanner_rate_hz: cap.calib.scanner_rate_hz,
        scans,
        markers,
        markers_used,
        overlap_s: overlap.map(|(a, b)| [round6(a), round6(b)]),
        segments: cap.segments.clone(),
        plan: if cap.segments.is_empty() {
            plan_of(&cap, &mut warnings)
        } else {
            None
        },
    };
    Ok(Inspection::Capture {
        summary,
        warnings: warnings.as_slice().to_vec(),
    })
}
