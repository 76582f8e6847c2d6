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

use rand::SeedableRng;
use rand::seq::index::sample;

use crate::error::{CaptureError, Error};
use crate::io::ply::read_ply;
use crate::math::{Iso3, Point3};
use crate::warnings::Warnings;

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

/// A view's name, its files and its timestamps (when it has some).
type ViewFiles = (String, Vec<FileEntry>, Option<BTreeMap<String, f64>>);

struct FileEntry {
    index: i64,
    path: PathBuf,
    name: String,
}

fn list_ply(dir: &Path) -> Result<Vec<FileEntry>, CaptureError> {
    let rd = std::fs::read_dir(dir).map_err(|e| CaptureError::io(dir, e))?;
    let mut out = Vec::new();
    for ent in rd {
        let ent = ent.map_err(|e| CaptureError::io(dir, e))?;
        let path = ent.path();
        let name = ent.file_name().to_string_lossy().into_owned();
        if path.is_file() && name.to_ascii_lowercase().ends_with(".ply") && !name.starts_with('.') {
            let index = frame_index_of(&name).ok_or_else(|| {
                CaptureError::format(
                    &path,
                    "",
                    "file name has no digits: cannot tell its frame index",
                )
            })?;
            out.push(FileEntry { index, path, name });
        }
    }
    out.sort_by(|a, b| a.index.cmp(&b.index).then(a.name.cmp(&b.name)));
    for w in out.windows(2) {
        if w[0].index == w[1].index {
            return Err(CaptureError::format(
                &w[1].path,
                "",
                format!("frame index {} also used by {}", w[1].index, w[0].name),
            ));
        }
    }
    Ok(out)
}

fn read_timestamps(path: &Path) -> Result<BTreeMap<String, f64>, CaptureError> {
    let text = std::fs::read_to_string(path).map_err(|e| CaptureError::io(path, e))?;
    let mut out = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (file, t) = line.split_once(',').ok_or_else(|| {
            CaptureError::format(path, format!("line {}", i + 1), "expected `file,time_s`")
        })?;
        let (file, t) = (file.trim(), t.trim());
        let Ok(time) = t.parse::<f64>() else {
            if i == 0 {
                continue; // header row
            }
            return Err(CaptureError::format(
                path,
                format!("line {}", i + 1),
                format!("bad time {t:?}"),
            ));
        };
        if !time.is_finite() {
            return Err(CaptureError::format(
                path,
                format!("line {}", i + 1),
                "time must be finite",
            ));
        }
        let name = Path::new(file)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if out.insert(name.clone(), time).is_some() {
            return Err(CaptureError::format(
                path,
                format!("line {}", i + 1),
                format!("{name} listed twice"),
            ));
        }
    }
    Ok(out)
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
    let mut view_dirs: Vec<(String, PathBuf)> = Vec::new();
    let flat = list_ply(dir)?;
    let rd = std::fs::read_dir(dir).map_err(|e| CaptureError::io(dir, e))?;
    for ent in rd {
        let ent = ent.map_err(|e| CaptureError::io(dir, e))?;
        if ent.path().is_dir() {
            let name = ent.file_name().to_string_lossy().into_owned();
            if !name.starts_with('.') {
                view_dirs.push((name, ent.path()));
            }
        }
    }
    view_dirs.sort();
    let mut per_view: Vec<ViewFiles> = Vec::new();
    let root_ts = dir.join("timestamps.csv");
    let root_ts = if root_ts.is_file() {
        Some(read_timestamps(&root_ts)?)
    } else {
        None
    };
    if !flat.is_empty() {
        if !view_dirs.is_empty() {
            warnings.push(&src, format!("PLY files at the top level and {} view folders: only the top-level files are read", view_dirs.len()));
        }
        per_view.push((String::new(), flat, root_ts.clone()));
    } else {
        for (name, path) in &view_dirs {
            let files = list_ply(path)?;
            if files.is_empty() {
                warnings.push(
                    path.display().to_string(),
                    "view folder holds no PLY files; skipped",
                );
                continue;
            }
            let ts_path = path.join("timestamps.csv");
            let ts = if ts_path.is_file() {
                Some(read_timestamps(&ts_path)?)
            } else {
                root_ts.clone()
            };
            if !opts.capture_from_view.contains_key(name) {
                warnings.push(
                    path.display().to_string(),
                    format!(
                        "view {name:?} has no capture_from_view in the calibration; identity used"
                    ),
                );
            }
            per_view.push((name.clone(), files, ts));
        }
    }
    if per_view.is_empty() {
        return Err(CaptureError::format(
            dir,
            "",
            "no PLY files (neither scans/*.ply nor scans/<view>/*.ply)",
        )
        .into());
    }
    let flat_folder = per_view.len() == 1 && per_view[0].0.is_empty();
    for name in opts.capture_from_view.keys() {
        if !flat_folder && !per_view.iter().any(|(v, _, _)| v == name) {
            warnings.push(
                &src,
                format!("calibration names view {name:?} but scans/{name}/ holds no files"),
            );
        }
    }

    // Assign every file a time, then group files into frames by index or by time.
    let period = 1.0 / opts.rate_hz;
    let use_time = per_view.iter().all(|(_, _, ts)| ts.is_some());
    struct Item {
        view: usize,
        index: i64,
        time_s: f64,
        path: PathBuf,
    }
    let mut items: Vec<Item> = Vec::new();
    for (vi, (vname, files, ts)) in per_view.iter().enumerate() {
        for f in files {
            let time_s = match ts {
                Some(map) => match map.get(&f.name) {
                    Some(&t) => t,
                    None => {
                        return Err(CaptureError::format(
                            &f.path,
                            "",
                            format!("not listed in the timestamps.csv of view {vname:?}"),
                        )
                        .into());
                    }
                },
                None => f.index as f64 / opts.rate_hz,
            };
            items.push(Item {
                view: vi,
                index: f.index,
                time_s,
                path: f.path.clone(),
            });
        }
    }
    // Group.
    let mut groups: Vec<Vec<usize>> = Vec::new();
    if use_time && per_view.len() > 1 {
        let mut order: Vec<usize> = (0..items.len()).collect();
        order.sort_by(|&a, &b| {
            items[a]
                .time_s
                .total_cmp(&items[b].time_s)
                .then(items[a].view.cmp(&items[b].view))
        });
        for i in order {
            match groups.last_mut() {
                Some(g)
                    if (items[i].time_s - items[g[0]].time_s).abs() < 0.5 * period
                        && !g.iter().any(|&k| items[k].view == items[i].view) =>
                {
                    g.push(i)
                }
                _ => groups.push(vec![i]),
            }
        }
    } else {
        let mut by_index: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
        for (i, it) in items.iter().enumerate() {
            by_index.entry(it.index).or_default().push(i);
        }
        groups = by_index.into_values().collect();
    }

    // Report frames missing in some views and gaps in numbering.
    if per_view.len() > 1 {
        for (vi, (vname, _, _)) in per_view.iter().enumerate() {
            let missing: Vec<i64> = groups
                .iter()
                .filter(|g| !g.iter().any(|&k| items[k].view == vi))
                .map(|g| items[g[0]].index)
                .collect();
            if !missing.is_empty() {
                warnings.push(
                    &src,
                    format!(
                        "view {vname:?} has no file for {} of {} frames: {}",
                        missing.len(),
                        groups.len(),
                        ranges(&missing, 8)
                    ),
                );
            }
        }
    }
    let indices: Vec<i64> = groups.iter().map(|g| items[g[0]].index).collect();
    let mut gaps = Vec::new();
    for w in indices.windows(2) {
        for m in w[0] + 1..w[1] {
            gaps.push(m);
            if gaps.len() > 100_000 {
                break;
            }
        }
    }
    if !gaps.is_empty() && !use_time {
        warnings.push(
            &src,
            format!(
                "{} frame indices missing between {} and {}: {}",
                gaps.len(),
                indices[0],
                indices[indices.len() - 1],
                ranges(&gaps, 8)
            ),
        );
    }

    // Read and merge.
    let views: Vec<String> = per_view.iter().map(|(v, _, _)| v.clone()).collect();
    let mut frames = Vec::with_capacity(groups.len());
    let mut dropped_total = 0usize;
    for g in &groups {
        let mut points = Vec::new();
        let mut view_of_point = Vec::new();
        let mut time_acc = 0.0;
        for &k in g {
            let it = &items[k];
            let (data, rep) = read_ply(&it.path).map_err(Error::from)?;
            if rep.dropped_nonfinite > 0 {
                dropped_total += rep.dropped_nonfinite;
                warnings.push(
                    it.path.display().to_string(),
                    format!(
                        "{} points with non-finite coordinates dropped",
                        rep.dropped_nonfinite
                    ),
                );
            }
            let iso = opts
                .capture_from_view
                .get(&views[it.view])
                .copied()
                .unwrap_or_else(Iso3::identity);
            let s = opts.to_m;
            for p in data.points {
                let q = iso * Point3::new(p[0] * s, p[1] * s, p[2] * s);
                points.push([q.x, q.y, q.z]);
                view_of_point.push(it.view as u16);
            }
            time_acc += it.time_s;
        }
        let first = &items[g[0]];
        let points_in_files = points.len();
        if points.is_empty() {
            warnings.push(
                first.path.display().to_string(),
                format!("frame {} has no points", first.index),
            );
        }
        if let Some(m) = opts.max_points.filter(|&m| points.len() > m) {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                opts.seed ^ (first.index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            let mut keep = sample(&mut rng, points.len(), m).into_vec();
            keep.sort_unstable();
            points = keep.iter().map(|&i| points[i]).collect();
            view_of_point = keep.iter().map(|&i| view_of_point[i]).collect();
        }
        frames.push(ScanFrame {
            index: first.index,
            time_s: time_acc / g.len() as f64,
            points,
            view_of_point,
            points_in_files,
        });
    }
    frames.sort_by(|a, b| a.time_s.total_cmp(&b.time_s).then(a.index.cmp(&b.index)));
    for w in frames.windows(2) {
        if w[1].time_s - w[0].time_s <= 0.0 {
            return Err(CaptureError::format(
                dir,
                "",
                format!(
                    "frames {} and {} have the same time {} s",
                    w[0].index, w[1].index, w[0].time_s
                ),
            )
            .into());
        }
    }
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
