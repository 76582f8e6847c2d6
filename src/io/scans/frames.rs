//! A scan folder's files grouped into frames: the views found, each file's time, the files of a
//! frame (same index, or same time within half a period), and each frame read and merged.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::seq::index::sample;

use super::files::{ViewFiles, list_ply, read_timestamps};
use super::{ScanFrame, ScanReadOptions, ranges};
use crate::error::{CaptureError, Error};
use crate::io::ply::read_ply;
use crate::math::{Iso3, Point3};
use crate::warnings::Warnings;

/// The views of `dir` with their files and timestamps: the top-level files as one view, else one
/// per subfolder (empty ones skipped, reported).
pub(super) fn list_views(
    dir: &Path,
    opts: &ScanReadOptions,
    warnings: &mut Warnings,
) -> Result<Vec<ViewFiles>, Error> {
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
    Ok(per_view)
}

/// One file with its view and time.
pub(super) struct Item {
    view: usize,
    index: i64,
    time_s: f64,
    path: PathBuf,
}

/// Every file with its time: from its view's timestamps, else its index over the rate.
pub(super) fn timed_items(
    per_view: &[ViewFiles],
    opts: &ScanReadOptions,
) -> Result<Vec<Item>, Error> {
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
    Ok(items)
}

/// The items of each frame: by time (within half a `period`, one file a view) when several views
/// have timestamps, else by index.
pub(super) fn group_frames(
    items: &[Item],
    views: usize,
    use_time: bool,
    period: f64,
) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    if use_time && views > 1 {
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
    groups
}

/// Warns of frames missing in some views and of gaps in the numbering.
pub(super) fn report_missing(
    items: &[Item],
    groups: &[Vec<usize>],
    per_view: &[ViewFiles],
    use_time: bool,
    src: &str,
    warnings: &mut Warnings,
) {
    if per_view.len() > 1 {
        for (vi, (vname, _, _)) in per_view.iter().enumerate() {
            let missing: Vec<i64> = groups
                .iter()
                .filter(|g| !g.iter().any(|&k| items[k].view == vi))
                .map(|g| items[g[0]].index)
                .collect();
            if !missing.is_empty() {
                warnings.push(
                    src,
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
            src,
            format!(
                "{} frame indices missing between {} and {}: {}",
                gaps.len(),
                indices[0],
                indices[indices.len() - 1],
                ranges(&gaps, 8)
            ),
        );
    }
}

/// Reads the files of one frame, merged into the capture frame and subsampled; also the count of
/// non-finite points dropped.
pub(super) fn read_frame(
    g: &[usize],
    items: &[Item],
    views: &[String],
    opts: &ScanReadOptions,
    warnings: &mut Warnings,
) -> Result<(ScanFrame, usize), Error> {
    let mut dropped_total = 0;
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
    Ok((
        ScanFrame {
            index: first.index,
            time_s: time_acc / g.len() as f64,
            points,
            view_of_point,
            points_in_files,
        },
        dropped_total,
    ))
}

/// No two frames at the same time.
pub(super) fn check_times(dir: &Path, frames: &[ScanFrame]) -> Result<(), Error> {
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
    Ok(())
}
