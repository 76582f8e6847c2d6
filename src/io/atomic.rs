//! Atomic file output: write to a temporary name beside the target, then rename.
//!
//! A crash or an error while writing never leaves a partial file under the final name; the
//! temporary file is removed on error.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::WriteError;

/// The temporary name used while `path` is written: `.<name>.partial` in the same folder.
pub(crate) fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.partial"))
}

/// Writes `path` through `fill`, atomically. Parent folders are created.
///
/// # Errors
/// Any I/O error of `fill`, of creating the folder, or of the rename, as [`WriteError`].
pub fn write_atomic<F>(path: &Path, fill: F) -> Result<(), WriteError>
where
    F: FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
{
    let wrap = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent).map_err(wrap)?;
    }
    let tmp = temp_path(path);
    let result = (|| {
        let file = File::create(&tmp)?;
        let mut w = BufWriter::new(file);
        fill(&mut w)?;
        w.flush()?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(wrap)
}

/// Writes bytes to `path` atomically.
///
/// # Errors
/// As [`write_atomic`].
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// Whether an existing folder at the target is replaced by [`write_dir_atomic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Replace {
    /// Replace a folder this program wrote before (a segment or sequence folder).
    Ours,
    /// Never remove files that may be the user's: an existing non-empty folder is an error.
    OnlyIfEmpty,
}

/// Writes the folder `dir` through `fill`, which fills a temporary sibling folder
/// (`.<name>.partial`); the folder then replaces `dir` by a rename, so that `dir` is either
/// complete or absent. A stale temporary folder from an interrupted run is removed first; on
/// error the temporary folder is removed.
///
/// # Errors
/// `fill`'s error; creating, removing or renaming folders ([`WriteError`]); an existing
/// non-empty `dir` with [`Replace::OnlyIfEmpty`].
pub fn write_dir_atomic<T>(
    dir: &Path,
    replace: Replace,
    fill: impl FnOnce(&Path) -> Result<T, crate::error::Error>,
) -> Result<T, crate::error::Error> {
    let wrap = |p: &Path| {
        let p = p.to_path_buf();
        move |source| WriteError { path: p, source }
    };
    if replace == Replace::OnlyIfEmpty
        && dir.is_dir()
        && fs::read_dir(dir).map_err(wrap(dir))?.next().is_some()
    {
        return Err(WriteError {
            path: dir.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "the folder exists and is not empty",
            ),
        }
        .into());
    }
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent).map_err(wrap(parent))?;
    }
    let tmp = temp_path(dir);
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(wrap(&tmp))?;
    }
    fs::create_dir_all(&tmp).map_err(wrap(&tmp))?;
    let value = match fill(&tmp) {
        Ok(v) => v,
        Err(e) => {
            let _ = fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    let placed = (|| {
        if dir.is_dir() {
            fs::remove_dir_all(dir)?;
        }
        fs::rename(&tmp, dir)
    })();
    if let Err(source) = placed {
        let _ = fs::remove_dir_all(&tmp);
        return Err(WriteError {
            path: dir.to_path_buf(),
            source,
        }
        .into());
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        let err = write_atomic(&path, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("interrupted"))
        });
        assert!(err.is_err());
        assert!(!path.exists());
        assert!(!temp_path(&path).exists());
        write_bytes_atomic(&path, b"whole").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"whole");
    }

    #[test]
    fn a_failed_folder_leaves_nothing_and_a_stale_one_is_cleaned() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("seg");
        // A stale temporary folder of an interrupted run.
        fs::create_dir_all(temp_path(&dir).join("meshes")).unwrap();
        fs::write(temp_path(&dir).join("meshes/junk.ply"), b"x").unwrap();
        let r: Result<(), _> = write_dir_atomic(&dir, Replace::Ours, |tmp| {
            fs::write(tmp.join("a.txt"), b"half").unwrap();
            Err(crate::error::Error::Usage("interrupted".into()))
        });
        assert!(r.is_err());
        assert!(!dir.exists());
        assert!(!temp_path(&dir).exists());
        write_dir_atomic(&dir, Replace::Ours, |tmp| {
            write_bytes_atomic(&tmp.join("a.txt"), b"whole")?;
            Ok(())
        })
        .unwrap();
        assert_eq!(fs::read(dir.join("a.txt")).unwrap(), b"whole");
        assert!(!dir.join("meshes").exists());
        // A failed rewrite keeps the complete folder that was there.
        let r: Result<(), _> = write_dir_atomic(&dir, Replace::Ours, |_| {
            Err(crate::error::Error::Usage("interrupted".into()))
        });
        assert!(r.is_err());
        assert_eq!(fs::read(dir.join("a.txt")).unwrap(), b"whole");
        // A user's non-empty folder is never replaced.
        let user = root.path().join("mine");
        fs::create_dir_all(&user).unwrap();
        fs::write(user.join("keep.txt"), b"k").unwrap();
        let r = write_dir_atomic(&user, Replace::OnlyIfEmpty, |_| Ok(()));
        assert!(r.is_err());
        assert!(user.join("keep.txt").exists());
    }
}
