//! The files of a scan folder: its PLY files by frame index and its timestamps.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::frame_index_of;
use crate::error::CaptureError;

/// A view's name, its files and its timestamps (when it has some).
pub(super) type ViewFiles = (String, Vec<FileEntry>, Option<BTreeMap<String, f64>>);

pub(super) struct FileEntry {
    pub(super) index: i64,
    pub(super) path: PathBuf,
    pub(super) name: String,
}

/// The PLY files of `dir`, by frame index.
pub(super) fn list_ply(dir: &Path) -> Result<Vec<FileEntry>, CaptureError> {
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

/// A `timestamps.csv`: time (s) by file name.
pub(super) fn read_timestamps(path: &Path) -> Result<BTreeMap<String, f64>, CaptureError> {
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
