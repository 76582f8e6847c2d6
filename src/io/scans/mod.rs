//! A scan sequence: a folder of per-frame PLY point clouds, flat (`scans/*.ply`) or one
//! subfolder per view (`scans/<view>/*.ply`), merged per frame into the capture frame.
//!
//! The frame index of a file is the last group of digits in its name (`frame_0042.ply` → 42).
//! Times come from `timestamps.csv` (`file,time_s` rows, in `scans/` or in a view folder) when
//! present, else from `index / rate_hz`. Views are matched by index, or by time (within half a
//! frame period) when they have timestamps. Gaps in the numbering, frames missing in some views,
//! empty frames and dropped non-finite points are reported as warnings, never silently.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::math::Iso3;
use crate::warnings::Warnings;
use frames::{check_times, group_frames, list_views, read_frame, report_missing, timed_items};

mod files;
mod frames;

/// How to read a scan folder.
#[derive(Debug, Clone)]
pub struct ScanReadOptions {
    /// Scanner rate (Hz) for times from indices.
    pub rate_hz: f64,
    /// Factor from file units to metres.
    pub to_m: f32,
    /// Per-view transforms into the capture frame (views without an entry use identity, reported).
    pub capture_from_view: BTreeMap<String, Iso3>,
    /// Keep at most this many points per frame (uniform, seeded subsample).
    pub max_points: Option<usize>,
    /// Seed of the subsample.
    pub seed: u64,
}

/// One merged frame.
#[derive(Debug, Clone)]
pub struct ScanFrame {
    /// Frame index (from the file name).
    pub index: i64,
    /// Capture time (s).
    pub time_s: f64,
    /// Points in the capture frame (m).
    pub points: Vec<[f32; 3]>,
    /// Which view each point came from (index into [`ScanSequence::views`]).
    pub view_of_point: Vec<u16>,
    /// Points in the files before subsampling (after dropping non-finite ones).
    pub points_in_files: usize,
}

/// A read scan sequence, frames sorted by time.
#[derive(Debug, Clone)]
pub struct ScanSequence {
    /// The `scans/` folder.
    pub dir: PathBuf,
    /// View names (`""` for a flat folder), sorted.
    pub views: Vec<String>,
    /// Frames, sorted by time.
    pub frames: Vec<ScanFrame>,
    /// Scanner rate (Hz).
    pub rate_hz: f64,
    /// Non-finite points dropped, over all files.
    pub dropped_nonfinite: usize,
    /// What was skipped or suspicious.
    pub warnings: Warnings,
}

impl ScanSequence {
    /// Time span (first, last frame time), `None` when empty.
    pub fn time_range_s(&self) -> Option<(f64, f64)> {
        Some((self.frames.first()?.time_s, self.frames.last()?.time_s))
    }
}

/// The frame index of a file name: its last run of ASCII digits.
pub fn frame_index_of(name: &str) -> Option<i64> {
    let stem = name.rsplit_once('.').map_or(name, |(s, _)| s);
    let bytes = stem.as_bytes();
    let end = bytes.iter().rposition(|b| b.is_ascii_digit())? + 1;
    let start = bytes[..end]
        .iter()
        .rposition(|b| !b.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

/// Describes a sorted list of integers as ranges (`3, 7-9`), at most `max` items.
pub(crate) fn ranges(values: &[i64], max: usize) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < values.len() {
        let mut j = i;
        while j + 1 < values.len() && values[j + 1] == values[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            values[i].to_string()
        } else {
            format!("{}-{}", values[i], values[j])
        });
        i = j + 1;
    }
    if parts.len() > max {
        let more = parts.len() - max;
        parts.truncate(max);
        parts.push(format!("… ({more} more)"));
    }
    parts.join(", ")
}

/// Reads a scan folder.
///
/// # Errors
/// [`CaptureError`] when the folder is unreadable, empty or inconsistent; a PLY error for a bad file.
pub fn read_scans(dir: &Path, opts: &ScanReadOptions) -> Result<ScanSequence, Error> {
    let mut warnings = Warnings::new();
    let src = dir.display().to_string();
    let per_view = list_views(dir, opts, &mut warnings)?;
    // Assign every file a time, then group files into frames by index or by time.
    let use_time = per_view.iter().all(|(_, _, ts)| ts.is_some());
    let items = timed_items(&per_view, opts)?;
    let groups = group_frames(&items, per_view.len(), use_time, 1.0 / opts.rate_hz);
    report_missing(&items, &groups, &per_view, use_time, &src, &mut warnings);
    let views: Vec<String> = per_view.iter().map(|(v, _, _)| v.clone()).collect();
    let mut frames = Vec::with_capacity(groups.len());
    let mut dropped_total = 0usize;
    for g in &groups {
        let (frame, dropped) = read_frame(g, &items, &views, opts, &mut warnings)?;
        dropped_total += dropped;
        frames.push(frame);
    }
    frames.sort_by(|a, b| a.time_s.total_cmp(&b.time_s).then(a.index.cmp(&b.index)));
    check_times(dir, &frames)?;
    Ok(ScanSequence {
        dir: dir.to_path_buf(),
        views,
        frames,
        rate_hz: opts.rate_hz,
        dropped_nonfinite: dropped_total,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::ply::{PlyData, write_ply};

    #[test]
    fn frame_indices() {
        assert_eq!(frame_index_of("frame_0042.ply"), Some(42));
        assert_eq!(frame_index_of("cam2_f10_0007.PLY"), Some(7));
        assert_eq!(frame_index_of("scan.ply"), None);
        assert_eq!(ranges(&[1, 2, 3, 7, 9, 10], 8), "1-3, 7, 9-10");
    }

    fn cloud(n: usize, x: f32) -> PlyData {
        PlyData {
            points: (0..n).map(|i| [x, i as f32, 0.0]).collect(),
            ..Default::default()
        }
    }

    fn opts() -> ScanReadOptions {
        ScanReadOptions {
            rate_hz: 50.0,
            to_m: 1.0,
            capture_from_view: BTreeMap::new(),
            max_points: None,
            seed: 7,
        }
    }

    #[test]
    fn flat_folder_with_gap_and_subsample() {
        let d = tempfile::tempdir().unwrap();
        for i in [2, 3, 5, 10] {
            write_ply(
                &d.path().join(format!("f_{i:04}.ply")),
                &cloud(20, i as f32),
            )
            .unwrap();
        }
        let s = read_scans(d.path(), &opts()).unwrap();
        assert_eq!(
            s.frames.iter().map(|f| f.index).collect::<Vec<_>>(),
            vec![2, 3, 5, 10]
        );
        assert!((s.frames[1].time_s - 0.06).abs() < 1e-12);
        assert!(s.warnings.contains("4, 6-9"), "{:?}", s.warnings);
        let mut o = opts();
        o.max_points = Some(5);
        let a = read_scans(d.path(), &o).unwrap();
        let b = read_scans(d.path(), &o).unwrap();
        assert_eq!(a.frames[0].points.len(), 5);
        assert_eq!(
            a.frames[0].points, b.frames[0].points,
            "seeded subsample is deterministic"
        );
        assert_eq!(a.frames[0].points_in_files, 20);
    }

    #[test]
    fn views_are_merged_and_missing_frames_reported() {
        let d = tempfile::tempdir().unwrap();
        for v in ["camA", "camB"] {
            std::fs::create_dir(d.path().join(v)).unwrap();
        }
        for i in 0..3 {
            write_ply(&d.path().join(format!("camA/a{i}.ply")), &cloud(4, 0.0)).unwrap();
        }
        for i in [0, 2] {
            write_ply(&d.path().join(format!("camB/b{i}.ply")), &cloud(3, 1.0)).unwrap();
        }
        let mut o = opts();
        let shift = Iso3::translation(10.0, 0.0, 0.0);
        o.capture_from_view.insert("camB".into(), shift);
        let s = read_scans(d.path(), &o).unwrap();
        assert_eq!(s.views, vec!["camA", "camB"]);
        assert_eq!(s.frames.len(), 3);
        assert_eq!(s.frames[0].points.len(), 7);
        assert_eq!(s.frames[1].points.len(), 4);
        assert!(
            s.frames[0].points.iter().any(|p| p[0] == 11.0),
            "camB points moved into the capture frame"
        );
        assert!(
            s.warnings
                .contains("\"camB\" has no file for 1 of 3 frames: 1"),
            "{:?}",
            s.warnings
        );
        assert!(
            s.warnings.contains("camA"),
            "camA has no transform: reported"
        );
    }

    #[test]
    fn timestamps_and_errors() {
        let d = tempfile::tempdir().unwrap();
        write_ply(&d.path().join("s1.ply"), &cloud(2, 0.0)).unwrap();
        write_ply(&d.path().join("s2.ply"), &cloud(2, 0.0)).unwrap();
        std::fs::write(
            d.path().join("timestamps.csv"),
            "file,time_s\ns1.ply,0.5\ns2.ply,0.52\n",
        )
        .unwrap();
        let s = read_scans(d.path(), &opts()).unwrap();
        assert_eq!(s.frames[1].time_s, 0.52);
        std::fs::write(d.path().join("timestamps.csv"), "s1.ply,0.5\n").unwrap();
        let e = read_scans(d.path(), &opts()).unwrap_err().to_string();
        assert!(e.contains("s2.ply") && e.contains("timestamps"), "{e}");
        std::fs::write(d.path().join("s01.ply"), b"ply\nformat ascii 1.0\n").unwrap();
        let e = read_scans(d.path(), &opts()).unwrap_err().to_string();
        assert!(e.contains("frame index 1"), "{e}");
    }
}
