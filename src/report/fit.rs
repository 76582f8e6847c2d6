//! Fit outputs, per segment in `OUT/<segment>/` (written into `OUT/.<segment>.partial/` and renamed
//! when complete, so an interrupted run never leaves a half-written segment):
//!
//! - `meshes/slot_XXX.ply`: the 100 completed meshes in the capture frame;
//! - `params.npz`: `z` \[latent, 64 for the shipped decoder\], `beta` \[8\], `chi` \[100, 124\], `capture_from_canonical` \[4, 4\],
//!   `slot_times_s` \[100\] (capture clock);
//! - `report.json`: losses per term and stage, iterations and stopping reasons, per-marker
//!   residuals (mm), scan-to-mesh distances per slot (mm), wall time per stage;
//! - `fit.png`: cost per evaluation of every stage and the per-slot residuals;
//! - `markers_fitted.c3d` (captures with markers): the fitted body's virtual markers at the input
//!   C3D's frames over the segment, every label of the fit's marker set, no gaps
//!   ([`crate::report::markers_fitted`]);
//! - `markers_filled.c3d` (captures with markers): the input C3D with its marker gaps filled by
//!   the body over the segment, every recorded sample and every other part of the file kept
//!   ([`crate::fill::filled_c3d`]); `report.json`'s `markers_filled` lists what was filled.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::body::model::BodyModel;
use crate::body::surface::surface_distances;
use crate::error::{Error, WriteError};
use crate::fill::filled_c3d::{FillReport, FilledC3d};
use crate::fit::{Rendered, SegmentFit};
use crate::io::atomic::{Replace, write_bytes_atomic, write_dir_atomic};
use crate::io::c3d_write::{C3dMarkers, encode_c3d};
use crate::io::params::write_npz;
use crate::io::plot::{Panel, Series, line_charts};
use crate::io::ply::write_mesh;
use crate::math::{median, quantile};
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};
use crate::report::floor::{FloorReport, floor_report};
use crate::report::markers_fitted::FittedMarkers;
use crate::warnings::Warning;

/// Scan-to-mesh distances of one slot (mm).
#[derive(Debug, Clone, Serialize)]
pub struct SlotResidual {
    /// Slot.
    pub slot: usize,
    /// Scanner frame used.
    pub frame: Option<i64>,
    /// Points.
    pub points: usize,
    /// Mean distance (mm).
    pub mean_mm: f64,
    /// Median (mm).
    pub median_mm: f64,
    /// 95th percentile (mm).
    pub p95_mm: f64,
    /// Share of the points more than [`FAR_MM`] from the surface (clothing standing off the
    /// body, clutter, or a part the body does not follow).
    pub far_share: f64,
}

/// A scan point further than this from the fitted surface (mm) counts in
/// [`SlotResidual::far_share`].
pub const FAR_MM: f64 = 50.0;

/// What `report.json` of a segment holds.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentReport<'a> {
    /// The fit (parameters, stages, times).
    pub fit: &'a SegmentFit,
    /// Mean marker residual per label (mm) over the slots where the marker is observed.
    pub marker_residuals_mm: BTreeMap<String, f64>,
    /// Mean over all observed marker samples (mm).
    pub marker_residual_mean_mm: Option<f64>,
    /// Distances from each slot's scan points to the fitted surface, per slot with a scan.
    pub scan_residuals: Vec<SlotResidual>,
    /// Marker residuals per slot with observed markers.
    pub marker_residuals_per_slot: Vec<SlotMarkerResidual>,
    /// What `markers_filled.c3d` filled and left open, per label.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub markers_filled: Option<&'a FillReport>,
    /// The floor the scans show and the fitted body's lowest vertex above it (with scans).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floor: Option<FloorReport>,
    /// Warnings of this segment.
    pub warnings: Vec<Warning>,
}

/// Marker residuals of one slot (mm).
#[derive(Debug, Clone, Serialize)]
pub struct SlotMarkerResidual {
    /// Slot.
    pub slot: usize,
    /// Capture time of the slot (s).
    pub time_s: f64,
    /// Markers observed.
    pub markers: usize,
    /// Mean residual (mm).
    pub mean_mm: f64,
    /// Largest residual (mm) and its label.
    pub max_mm: f64,
    /// The label of the largest.
    pub max_label: String,
}

/// Every observed marker sample of the fit: (slot, marker of the set, distance to the model's
/// point in mm).
fn marker_samples(fit: &SegmentFit, rendered: &Rendered) -> Vec<(usize, usize, f64)> {
    let Some(set) = &fit.marker_set else {
        return Vec::new();
    };
    let cols: Vec<Option<usize>> = set
        .markers
        .iter()
        .map(|m| fit.data.marker_labels.iter().position(|l| l == &m.label))
        .collect();
    let mut out = Vec::new();
    for (k, row) in fit.data.markers.iter().enumerate() {
        let (Some(row), Some(pos)) = (row, rendered.markers.get(k)) else {
            continue;
        };
        for (i, c) in cols.iter().enumerate() {
            if let Some(o) = c.and_then(|j| row.get(j).copied().flatten()) {
                out.push((k, i, dist(&o, &pos[i]) * 1000.0));
            }
        }
    }
    out
}

/// The marker residuals per slot with observed markers.
pub fn slot_marker_residuals(fit: &SegmentFit, rendered: &Rendered) -> Vec<SlotMarkerResidual> {
    let Some(set) = &fit.marker_set else {
        return Vec::new();
    };
    let samples = marker_samples(fit, rendered);
    samples
        .chunk_by(|a, b| a.0 == b.0)
        .map(|d| {
            let (_, i, max_mm) = d
                .iter()
                .copied()
                .max_by(|a, b| a.2.total_cmp(&b.2))
                .unwrap_or((0, 0, 0.0));
            let k = d[0].0;
            SlotMarkerResidual {
                slot: k,
                time_s: fit.segment.start_s + fit.times_s[k] as f64,
                markers: d.len(),
                mean_mm: d.iter().map(|x| x.2).sum::<f64>() / d.len() as f64,
                max_mm,
                max_label: set.markers[i].label.clone(),
            }
        })
        .collect()
}

/// The headline residuals of a written segment.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Residuals {
    /// Mean over all observed marker samples (mm).
    pub marker_mean_mm: Option<f64>,
    /// Mean over the slots of the mean scan-to-mesh distance (mm).
    pub scan_mean_mm: Option<f64>,
}

fn dist(a: &[f32; 3], b: &[f32; 3]) -> f64 {
    (((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)) as f64).sqrt()
}

/// Marker residuals of a fit: per-marker means (mm) and the overall mean.
pub fn residuals(fit: &SegmentFit, rendered: &Rendered) -> (BTreeMap<String, f64>, Option<f64>) {
    let mut per: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    if let Some(set) = &fit.marker_set {
        for (_, i, d) in marker_samples(fit, rendered) {
            let e = per.entry(set.markers[i].label.clone()).or_insert((0.0, 0));
            e.0 += d;
            e.1 += 1;
        }
    }
    let total: (f64, usize) = per.values().fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    let mean = (total.1 > 0).then(|| total.0 / total.1 as f64);
    let markers = per
        .into_iter()
        .map(|(l, (s, n))| (l, s / n as f64))
        .collect();
    (markers, mean)
}

/// Scan-to-surface distances per slot with a scan: each scan point to the fitted mesh's surface
/// (`faces`), mm.
pub fn scan_residuals(
    fit: &SegmentFit,
    rendered: &Rendered,
    faces: &[[u32; 3]],
) -> Vec<SlotResidual> {
    use rayon::prelude::*;
    (0..NUM_SLOTS)
        .into_par_iter()
        .filter_map(|k| {
            let (s, mesh) = (fit.data.scans[k].as_ref()?, rendered.meshes.get(k)?);
            let d: Vec<f64> = surface_distances(s, mesh, faces)
                .iter()
                .map(|x| *x as f64 * 1000.0)
                .collect();
            Some(SlotResidual {
                slot: k,
                frame: fit.data.scan_frame_of_slot[k],
                points: d.len(),
                mean_mm: d.iter().sum::<f64>() / d.len().max(1) as f64,
                median_mm: median(&d).unwrap_or(f64::NAN),
                p95_mm: quantile(&d, 0.95).unwrap_or(f64::NAN),
                far_share: d.iter().filter(|x| **x > FAR_MM).count() as f64 / d.len().max(1) as f64,
            })
        })
        .collect()
}

/// Writes `markers_fitted.c3d` (no gaps).
///
/// # Errors
/// A first frame past the C3D header's 16-bit field, or a failed write.
fn write_fitted_markers(path: &Path, fm: &FittedMarkers) -> Result<(), Error> {
    let first_frame = u16::try_from(fm.first_frame.max(1)).map_err(|_| {
        Error::encode(
            "markers_fitted.c3d",
            format!("first frame {} does not fit the C3D header", fm.first_frame),
        )
    })?;
    let valid = vec![true; fm.positions_m.len()];
    let bytes = encode_c3d(&C3dMarkers {
        labels: &fm.labels,
        positions_m: &fm.positions_m,
        valid: &valid,
        rate_hz: fm.rate_hz as f32,
        first_frame,
        company: "complete4d",
        software: concat!("complete4d ", env!("CARGO_PKG_VERSION")),
    })
    .map_err(|e| Error::encode("markers_fitted.c3d", e))?;
    write_bytes_atomic(path, &bytes)?;
    Ok(())
}

/// `params.npz`: z, β, χ, the capture-from-canonical transform and the slot times.
fn write_params(path: &Path, fit: &SegmentFit) -> Result<(), Error> {
    let (r, t) = fit.rigid();
    let m4: Vec<f32> = vec![
        r[(0, 0)],
        r[(0, 1)],
        r[(0, 2)],
        t.x,
        r[(1, 0)],
        r[(1, 1)],
        r[(1, 2)],
        t.y,
        r[(2, 0)],
        r[(2, 1)],
        r[(2, 2)],
        t.z,
        0.0,
        0.0,
        0.0,
        1.0,
    ];
    let times: Vec<f32> = fit
        .times_s
        .iter()
        .map(|x| x + fit.segment.start_s as f32)
        .collect();
    write_npz(
        path,
        &[
            ("z", vec![fit.z.len() as u64], &fit.z),
            ("beta", vec![8], &fit.beta),
            ("chi", vec![NUM_SLOTS as u64, CHI_DIM as u64], &fit.chi),
            ("capture_from_canonical", vec![4, 4], &m4),
            ("slot_times_s", vec![NUM_SLOTS as u64], &times),
        ],
    )?;
    Ok(())
}

/// `fit.png`: the cost per evaluation of each stage, and the per-slot residuals.
fn write_fit_plot(
    path: &Path,
    fit: &SegmentFit,
    rendered: &Rendered,
    scans: &[SlotResidual],
) -> Result<(), Error> {
    let name = &fit.segment.name;
    let colors = [(220, 40, 40), (30, 110, 220), (20, 160, 60), (200, 120, 0)];
    let cost = Panel {
        title: format!("segment {name}: cost per evaluation"),
        x_label: "evaluation".into(),
        y_label: "weighted cost".into(),
        series: fit
            .stages
            .iter()
            .enumerate()
            .map(|(i, s)| Series {
                name: s.name.clone(),
                color: colors[i % 4],
                points: s
                    .history
                    .iter()
                    .enumerate()
                    .map(|(k, c)| (k as f64, *c))
                    .collect(),
                dots: false,
            })
            .collect(),
        log_y: true,
    };
    let pos = &rendered.markers;
    let mut marker_slots = Vec::new();
    if let Some(set) = &fit.marker_set {
        for (k, row) in fit.data.markers.iter().enumerate() {
            let Some(row) = row else { continue };
            let mut s = 0.0;
            let mut n = 0;
            for (i, m) in set.markers.iter().enumerate() {
                if let Some(j) = fit.data.marker_labels.iter().position(|l| l == &m.label)
                    && let Some(o) = row[j]
                {
                    s += dist(&o, &pos[k][i]) * 1000.0;
                    n += 1;
                }
            }
            if n > 0 {
                marker_slots.push((k as f64, s / n as f64));
            }
        }
    }
    let resid = Panel {
        title: "residuals per slot".into(),
        x_label: "slot".into(),
        y_label: "mm".into(),
        series: vec![
            Series {
                name: "scan → mesh mean".into(),
                color: colors[1],
                points: scans.iter().map(|s| (s.slot as f64, s.mean_mm)).collect(),
                dots: true,
            },
            Series {
                name: "markers mean".into(),
                color: colors[0],
                points: marker_slots,
                dots: true,
            },
        ],
        log_y: false,
    };
    line_charts(path, &[cost, resid], 2, (520, 340))?;
    Ok(())
}

/// Writes a segment's outputs; returns the folder and the residuals written to its report
/// (per-marker means, the overall marker mean, per-slot scan distances).
///
/// # Errors
/// Write failures (the partial folder is removed).
pub fn write_segment(
    out: &Path,
    fit: &SegmentFit,
    rendered: &Rendered,
    model: &BodyModel,
    fitted: Option<&FittedMarkers>,
    filled: Option<&FilledC3d>,
    warnings: &[Warning],
) -> Result<(PathBuf, Residuals), Error> {
    let name = &fit.segment.name;
    let final_dir = out.join(name);
    let summary = write_dir_atomic(
        &final_dir,
        Replace::Ours,
        |tmp| -> Result<Residuals, Error> {
            std::fs::create_dir_all(tmp.join("meshes")).map_err(|source| WriteError {
                path: tmp.join("meshes"),
                source,
            })?;
            for (k, v) in rendered.meshes.iter().enumerate() {
                write_mesh(
                    &tmp.join(format!("meshes/slot_{k:03}.ply")),
                    v,
                    &model.faces,
                )?;
            }
            write_params(&tmp.join("params.npz"), fit)?;
            let (markers, mean) = residuals(fit, rendered);
            let scans = scan_residuals(fit, rendered, &model.faces);
            let summary = Residuals {
                marker_mean_mm: mean,
                scan_mean_mm: (!scans.is_empty())
                    .then(|| scans.iter().map(|s| s.mean_mm).sum::<f64>() / scans.len() as f64),
            };
            let report = SegmentReport {
                fit,
                marker_residuals_mm: markers,
                marker_residual_mean_mm: mean,
                scan_residuals: scans.clone(),
                marker_residuals_per_slot: slot_marker_residuals(fit, rendered),
                markers_filled: filled.map(|f| &f.report),
                floor: floor_report(fit, rendered),
                warnings: warnings.to_vec(),
            };
            let text = crate::error::to_json_pretty(&report, "report.json")?;
            write_bytes_atomic(&tmp.join("report.json"), text.as_bytes())?;
            if let Some(fm) = fitted {
                write_fitted_markers(&tmp.join("markers_fitted.c3d"), fm)?;
            }
            if let Some(f) = filled {
                write_bytes_atomic(&tmp.join("markers_filled.c3d"), &f.bytes)?;
            }
            write_fit_plot(&tmp.join("fit.png"), fit, rendered, &scans)?;
            Ok(summary)
        },
    )?;
    Ok((final_dir, summary))
}
