//! Writing marker trajectories as C3D (Intel, float storage, millimetres) through c3dio.
//!
//! c3dio 0.8 stores a float file's residual word as `residual / scale` in the low byte with the
//! camera mask in the high byte, so it can never write the negative word that marks a gap; after
//! c3dio has written the file, the residual words of gap samples are set to −1 (and their
//! coordinates to 0), as every reader expects. Files with more than 65535 frames keep the exact
//! count in `POINT:FRAMES` (a float), which the reader honours. The file is written to a temporary
//! name and renamed.

use std::path::Path;

use c3dio::prelude::*;

use crate::error::WriteError;
use crate::io::atomic::{temp_path, write_bytes_atomic};

/// Marker trajectories to write.
#[derive(Debug, Clone)]
pub struct C3dMarkers<'a> {
    /// Labels, one per marker (at most 255 characters each).
    pub labels: &'a [String],
    /// Positions in metres, frame-major (`frame * labels.len() + marker`).
    pub positions_m: &'a [[f32; 3]],
    /// Whether each sample is present, same layout.
    pub valid: &'a [bool],
    /// Frames per second.
    pub rate_hz: f32,
    /// Header first frame number (≥ 1).
    pub first_frame: u16,
    /// MANUFACTURER:COMPANY.
    pub company: &'a str,
    /// MANUFACTURER:SOFTWARE.
    pub software: &'a str,
}

fn werr(path: &Path, msg: String) -> WriteError {
    WriteError {
        path: path.to_path_buf(),
        source: std::io::Error::other(msg),
    }
}

/// Writes a C3D file.
///
/// # Errors
/// [`WriteError`] when the inputs are inconsistent or the file cannot be written.
pub fn write_c3d(path: &Path, m: &C3dMarkers) -> Result<(), WriteError> {
    let n = m.labels.len();
    if n == 0
        || n > 32767
        || !m.positions_m.len().is_multiple_of(n)
        || m.valid.len() != m.positions_m.len()
    {
        return Err(werr(
            path,
            format!("{n} labels do not divide {} samples", m.positions_m.len()),
        ));
    }
    if !(m.rate_hz.is_finite() && m.rate_hz > 0.0) || m.first_frame == 0 {
        return Err(werr(
            path,
            "rate must be positive and the first frame at least 1".into(),
        ));
    }
    let frames = m.positions_m.len() / n;
    let scale = 0.1f32; // mm per residual unit
    let mut c3d = C3d::new();
    // c3dio's writer needs every group it may write to exist.
    for (g, d) in [
        ("POINT", "3-D point parameters"),
        ("ANALOG", "Analog data parameters"),
        ("FORCE_PLATFORM", "Force platforms"),
        ("EVENT", "Events"),
        ("EVENT_CONTEXT", "Event contexts"),
        ("MANUFACTURER", "Writer"),
        ("SEG", "Segments"),
    ] {
        c3d.parameters.insert_group(g, d.to_string());
    }
    let mut grid = grid::Grid::new(frames, n);
    for f in 0..frames {
        for j in 0..n {
            let i = f * n + j;
            let p = m.positions_m[i];
            let ok = m.valid[i] && p.iter().all(|c| c.is_finite());
            grid[(f, j)] = MarkerPoint {
                point: if ok {
                    [p[0] * 1000.0, p[1] * 1000.0, p[2] * 1000.0]
                } else {
                    [0.0; 3]
                },
                residual: if ok { 1.0 } else { 0.0 },
                cameras: [ok, ok, false, false, false, false, false],
            };
        }
    }
    c3d.points.points = grid;
    c3d.points.labels = m.labels.to_vec();
    c3d.points.descriptions = vec![String::new(); n];
    c3d.points.units = ['m', 'm', ' ', ' '];
    c3d.points.frame_rate = m.rate_hz;
    c3d.points.scale_factor = scale;
    c3d.points.first_frame = m.first_frame;
    let last = m.first_frame as usize + frames - 1;
    c3d.points.last_frame = last.min(u16::MAX as usize) as u16;
    c3d.points.format = c3dio::DataFormat::Float;
    c3d.manufacturer.company = Some(m.company.to_string());
    c3d.manufacturer.software = Some(m.software.to_string());
    // c3dio needs a path ending in .c3d; write beside the target, then patch and rename.
    let tmp = temp_path(path).with_extension("partial.c3d");
    let result = (|| {
        let name = tmp
            .to_str()
            .ok_or_else(|| werr(path, "path is not UTF-8".into()))?;
        c3d.write(name)
            .map_err(|e| werr(path, format!("c3dio: {e:?}")))?;
        let mut bytes = std::fs::read(&tmp).map_err(|source| WriteError {
            path: path.to_path_buf(),
            source,
        })?;
        let data_start = (u16::from_le_bytes([bytes[16], bytes[17]]) as usize - 1) * 512;
        for f in 0..frames {
            for j in 0..n {
                let i = f * n + j;
                if grid_gap(m, i) {
                    let at = data_start + (f * n + j) * 16;
                    let Some(slot) = bytes.get_mut(at..at + 16) else {
                        return Err(werr(path, "c3dio wrote a short data block".into()));
                    };
                    slot[..12].fill(0);
                    slot[12..16].copy_from_slice(&(-1.0f32).to_le_bytes());
                }
            }
        }
        write_bytes_atomic(path, &bytes)
    })();
    let _ = std::fs::remove_file(&tmp);
    result
}

fn grid_gap(m: &C3dMarkers, i: usize) -> bool {
    !m.valid[i] || !m.positions_m[i].iter().all(|c| c.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::c3d::read_c3d;

    #[test]
    fn write_then_read_back_with_gaps() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("m.c3d");
        let labels: Vec<String> = ["LASI", "RASI", "C7"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let frames = 40;
        let mut pos = Vec::new();
        let mut valid = Vec::new();
        for f in 0..frames {
            for j in 0..3 {
                pos.push([
                    0.1 * j as f32 + 0.01 * f as f32,
                    1.5,
                    0.9 + 0.001 * f as f32,
                ]);
                valid.push(!(j == 1 && (10..15).contains(&f)));
            }
        }
        let m = C3dMarkers {
            labels: &labels,
            positions_m: &pos,
            valid: &valid,
            rate_hz: 100.0,
            first_frame: 7,
            company: "complete4d",
            software: "test",
        };
        write_c3d(&path, &m).unwrap();
        let back = read_c3d(&path).unwrap();
        assert_eq!(back.labels, labels);
        assert_eq!(back.num_frames, frames);
        assert_eq!(back.first_frame, 7);
        assert_eq!(back.rate_hz, 100.0);
        assert_eq!(back.valid, valid);
        assert_eq!(back.manufacturer.as_deref(), Some("complete4d"));
        for (a, (b, v)) in back.positions_m.iter().zip(pos.iter().zip(&valid)) {
            if *v {
                assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-6), "{a:?} vs {b:?}");
            }
        }
        // The third-party reader agrees about the gaps' coordinates being zero.
        let other = c3dio::C3d::load_path(path.clone()).unwrap();
        assert_eq!(other.points[11][1].point, [0.0; 3]);
        assert!(
            !d.path().read_dir().unwrap().any(|e| e
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains("partial"))
        );
    }
}
