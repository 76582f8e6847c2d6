//! A studio capture: calibration, scans, markers and segments, in the capture frame and clock.
//!
//! ```text
//! CAPTURE/
//!   calib.toml          rig calibration (may include a shared file under calib/)
//!   scans/*.ply         one point cloud per scanner frame (or scans/<view>/*.ply per view)
//!   markers.c3d         optional marker trajectories
//!   segments.toml       optional named segments [start_s, end_s] in capture time
//! ```

pub mod align;
pub mod calib;
pub mod cycles;
pub(crate) mod events;
pub mod marker_cycles;
pub mod resample;
pub(crate) mod segments;
pub(crate) mod span;
pub(crate) mod vertical;

use std::path::{Path, PathBuf};

use crate::error::{CaptureError, Error};
use crate::io::c3d::{MarkerData, PointKind, read_c3d};
use crate::io::scans::{ScanReadOptions, ScanSequence, read_scans};
use crate::math::Point3;
use crate::warnings::Warnings;
pub use calib::Calibration;
pub use segments::Segment;

/// What to load from a capture.
#[derive(Debug, Clone, Default)]
pub struct CaptureOptions {
    /// Keep at most this many points per scan frame (seeded uniform subsample).
    pub max_points: Option<usize>,
    /// Seed for subsampling.
    pub seed: u64,
    /// Do not read the scans even when present.
    pub skip_scans: bool,
    /// Do not read the markers even when present.
    pub skip_markers: bool,
}

/// Marker trajectories mapped into the capture frame and clock, with the rig's label selection.
#[derive(Debug, Clone)]
pub struct MarkerTracks {
    /// The file as read (mocap frame, C3D clock).
    pub data: MarkerData,
    /// Label of each point after the calibration's `label_map`.
    pub labels: Vec<String>,
    /// Whether each point is used: a marker (not a model output or unlabelled) in the rig's list.
    pub used: Vec<bool>,
    /// Positions in the capture frame (m), same layout as `data.positions_m`.
    pub positions_m: Vec<[f32; 3]>,
    /// Capture time = C3D time + this offset (s).
    pub time_offset_s: f64,
}

impl MarkerTracks {
    /// Capture time of a frame (s).
    pub fn time_s(&self, frame: usize) -> f64 {
        self.data.time_s(frame) + self.time_offset_s
    }

    /// Position of a point at a frame in the capture frame, `None` when missing.
    pub fn position(&self, frame: usize, point: usize) -> Option<[f32; 3]> {
        let n = self.labels.len();
        (frame < self.data.num_frames && point < n && self.data.valid[frame * n + point])
            .then(|| self.positions_m[frame * n + point])
    }

    /// Capture-time range (first, last frame).
    pub fn time_range_s(&self) -> (f64, f64) {
        (
            self.time_s(0),
            self.time_s(self.data.num_frames.saturating_sub(1)),
        )
    }
}

/// A loaded capture.
#[derive(Debug, Clone)]
pub struct Capture {
    /// The capture folder.
    pub root: PathBuf,
    /// The calibration.
    pub calib: Calibration,
    /// The scans, when present and wanted.
    pub scans: Option<ScanSequence>,
    /// The markers, when present and wanted.
    pub markers: Option<MarkerTracks>,
    /// Segments from `segments.toml` (empty when absent).
    pub segments: Vec<Segment>,
    /// Everything skipped or suspicious while loading.
    pub warnings: Warnings,
}

impl Capture {
    /// Loads a capture folder, or a bare `.c3d` file as a markers-only capture.
    ///
    /// # Errors
    /// Any read or validation error of its files; a folder with neither scans nor markers.
    pub fn load(root: &Path, opts: &CaptureOptions) -> Result<Self, Error> {
        if root.is_file()
            && root
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("c3d"))
        {
            return Self::load_c3d(root, opts);
        }
        if !root.is_dir() {
            let what = if root.exists() {
                "not a folder"
            } else {
                "no such file or folder"
            };
            let why = format!("{what} (a capture is a folder or a .c3d file)");
            return Err(CaptureError::format(root, "", why).into());
        }
        let calib_path = root.join("calib.toml");
        if !calib_path.is_file() {
            return Err(CaptureError::format(
                root,
                "",
                "no calib.toml: a capture folder needs its rig calibration",
            )
            .into());
        }
        let mut calib = Calibration::load(&calib_path)?;
        let mut warnings = Warnings::new();
        let scans_dir = root.join("scans");
        let scans = if !opts.skip_scans && scans_dir.is_dir() {
            let Some(rate_hz) = calib.scanner_rate_hz else {
                return Err(crate::error::ConfigError::format(
                    &calib_path,
                    "scanner",
                    "the capture has a scans/ folder but the calibration no [scanner] table (rate_hz is needed)",
                )
                .into());
            };
            let sopts = ScanReadOptions {
                rate_hz,
                to_m: calib.scanner_to_m,
                capture_from_view: calib.capture_from_view.clone(),
                max_points: opts.max_points,
                seed: opts.seed,
            };
            let s = read_scans(&scans_dir, &sopts)?;
            warnings.extend(s.warnings.clone());
            Some(s)
        } else {
            None
        };
        let c3d_path = root.join("markers.c3d");
        let markers = if !opts.skip_markers && c3d_path.is_file() {
            let data = read_c3d(&c3d_path)?;
            warnings.extend(data.warnings.clone());
            let m = map_markers(data, &calib, &mut warnings);
            settle_vertical(&mut calib, &m, &mut warnings);
            Some(m)
        } else {
            None
        };
        if scans.is_none() && markers.is_none() {
            return Err(CaptureError::format(
                root,
                "",
                "holds neither scans/ nor markers.c3d (or both were switched off)",
            )
            .into());
        }
        let seg_path = root.join("segments.toml");
        let segments = if seg_path.is_file() {
            segments::load_segments(&seg_path)?
        } else {
            Vec::new()
        };
        let capture = Self {
            root: root.to_path_buf(),
            calib,
            scans,
            markers,
            segments,
            warnings,
        };
        Ok(capture)
    }

    /// A bare C3D file as a markers-only capture: the C3D's own frame and clock (up from the
    /// markers, else Z), no segments (give them), the marker set from the options of the fit.
    ///
    /// # Errors
    /// An unreadable or malformed C3D; markers switched off.
    fn load_c3d(path: &Path, opts: &CaptureOptions) -> Result<Self, Error> {
        if opts.skip_markers {
            return Err(CaptureError::format(
                path,
                "",
                "a bare C3D file holds markers only, and the markers were switched off",
            )
            .into());
        }
        let raw = calib::CalibToml {
            include: None,
            scanner: None,
            mocap: Some(calib::MocapToml::default()),
        };
        let calib = Calibration::from_toml(path, raw)?;
        let mut warnings = Warnings::new();
        let data = read_c3d(path)?;
        warnings.extend(data.warnings.clone());
        let markers = map_markers(data, &calib, &mut warnings);
        let mut calib = calib;
        settle_vertical(&mut calib, &markers, &mut warnings);
        let markers = Some(markers);
        Ok(Self {
            root: path.to_path_buf(),
            calib,
            scans: None,
            markers,
            segments: Vec::new(),
            warnings,
        })
    }

    /// Capture-time range covered by the scans and the markers together (their overlap when
    /// both exist); `None` when they do not overlap.
    pub fn data_time_range_s(&self) -> Option<(f64, f64)> {
        let s = self.scans.as_ref().and_then(|s| s.time_range_s());
        let m = self.markers.as_ref().map(|m| m.time_range_s());
        match (s, m) {
            (Some(a), Some(b)) => {
                let lo = a.0.max(b.0);
                let hi = a.1.min(b.1);
                (hi >= lo).then_some((lo, hi))
            }
            (Some(a), None) | (None, Some(a)) => Some(a),
            (None, None) => None,
        }
    }
}

/// A markers-only rig whose calibration does not say which way is up (no `[scanner]` table, no
/// `[mocap] up_axis`): the markers say it where they can ([`vertical`]), else it stays `+z`. A
/// vertical other than `+z` is said in the warnings.
fn settle_vertical(calib: &mut Calibration, markers: &MarkerTracks, warnings: &mut Warnings) {
    let given = calib.raw.scanner.is_some()
        || calib
            .raw
            .mocap
            .as_ref()
            .is_some_and(|m| m.up_axis.is_some());
    if given {
        return;
    }
    let Some(v) = vertical::detect_vertical(markers) else {
        return;
    };
    if v.axis != calib::Axis::PosZ {
        let [x, y, z] = v.extent_m;
        warnings.push(
            markers.data.path.display().to_string(),
            format!(
                "the markers stand along {} (median extent per frame {x:.2} / {y:.2} / {z:.2} m along x / y / z, {:.2} m above the origin over {} frames): the capture frame is taken as {}-up (`up_axis` in calib.toml's [mocap] table sets it)",
                v.axis.name(),
                v.height_m,
                v.frames,
                v.axis.name()
            ),
        );
    }
    calib.up = v.axis.vector();
}

fn map_markers(data: MarkerData, calib: &Calibration, warnings: &mut Warnings) -> MarkerTracks {
    let src = data.path.display().to_string();
    let mocap = calib.raw.mocap.clone().unwrap_or_default();
    if calib.raw.mocap.is_none() {
        warnings.push(calib.path.display().to_string(), "markers.c3d present but calib.toml has no [mocap] section: identity transform and zero time offset used");
    }
    let labels: Vec<String> = data
        .labels
        .iter()
        .map(|l| mocap.label_map.get(l).cloned().unwrap_or_else(|| l.clone()))
        .collect();
    let mut used: Vec<bool> = data.kinds.iter().map(|k| *k == PointKind::Marker).collect();
    if !mocap.labels.is_empty() {
        for (u, l) in used.iter_mut().zip(&labels) {
            *u = *u && mocap.labels.contains(l);
        }
        let missing: Vec<&str> = mocap
            .labels
            .iter()
            .filter(|l| !labels.contains(l))
            .map(|s| s.as_str())
            .collect();
        if !missing.is_empty() {
            warnings.push(
                &src,
                format!(
                    "{} rig labels are not in the file: {}",
                    missing.len(),
                    missing.join(", ")
                ),
            );
        }
        let ignored = data
            .kinds
            .iter()
            .zip(&labels)
            .filter(|(k, l)| **k == PointKind::Marker && !mocap.labels.contains(l))
            .count();
        if ignored > 0 {
            warnings.push(
                &src,
                format!(
                    "{ignored} labelled points are not in the rig's label list and are ignored"
                ),
            );
        }
    }
    // A label with no sample in any frame (an empty duplicate, a marker never seen) is reported
    // once here rather than by every segment.
    let n = data.labels.len();
    let empty: Vec<usize> = (0..n)
        .filter(|&p| used[p] && !(0..data.num_frames).any(|f| data.valid[f * n + p]))
        .collect();
    if !empty.is_empty() {
        let names: Vec<&str> = empty.iter().map(|&p| labels[p].as_str()).collect();
        warnings.push(
            &src,
            format!(
                "{} labels hold no sample in any frame and are ignored: {}",
                names.len(),
                names.join(", ")
            ),
        );
        empty.iter().for_each(|&p| used[p] = false);
    }
    let iso = calib.capture_from_mocap;
    let positions_m = data
        .positions_m
        .iter()
        .map(|p| {
            let q = iso * Point3::new(p[0], p[1], p[2]);
            [q.x, q.y, q.z]
        })
        .collect();
    MarkerTracks {
        data,
        labels,
        used,
        positions_m,
        time_offset_s: mocap.time_offset_s,
    }
}
