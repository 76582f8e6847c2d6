//! `inspect`: what a capture folder, a scan folder, a C3D, BVH or PLY file holds, as a human summary
//! or a stable JSON report (keys in a fixed order, maps sorted).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::capture::cycles::SegmentPlan;
use crate::capture::{Capture, CaptureOptions};
use crate::error::{CaptureError, Error};
use crate::io::ply::read_ply;
use crate::io::scans::{ScanReadOptions, read_scans};
use crate::report::summaries::round6;
pub use crate::report::summaries::{
    BBox, CaptureSummary, MarkerSummary, PlySummary, PointsStats, ScanSummary, summarize_markers,
    summarize_scans,
};
use crate::warnings::{Warning, Warnings};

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
        return inspect_scans(path, scan_rate_hz);
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "c3d" => inspect_c3d(path),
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
        "ply" => inspect_ply(path),
        _ if !path.exists() => Err(CaptureError::format(path, "", "no such file or folder").into()),
        _ => Err(CaptureError::format(
            path,
            "",
            "not a capture folder, scan folder, .c3d, .bvh or .ply file",
        )
        .into()),
    }
}

/// A scan folder at `rate_hz`.
fn inspect_scans(path: &Path, rate_hz: f64) -> Result<Inspection, Error> {
    let opts = ScanReadOptions {
        rate_hz,
        to_m: 1.0,
        capture_from_view: BTreeMap::new(),
        max_points: None,
        seed: 0,
    };
    let s = read_scans(path, &opts)?;
    Ok(Inspection::Scans {
        summary: summarize_scans(&s),
        warnings: s.warnings.as_slice().to_vec(),
    })
}

/// A C3D file: its markers, the segment plan and how its labels map to the body.
fn inspect_c3d(path: &Path) -> Result<Inspection, Error> {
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

/// A PLY file: counts, attributes, bounding box and what was dropped.
fn inspect_ply(path: &Path) -> Result<Inspection, Error> {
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
