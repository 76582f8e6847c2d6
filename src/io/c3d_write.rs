//! Writing marker trajectories as C3D (Intel, float storage, millimetres, residual −1 for gaps,
//! labels, MANUFACTURER).
//!
//! Our own writer, deterministic (the same input gives the same bytes), which the simulator needs
//! for reproducible captures; c3dio 0.8's writer is not (its parameter groups come out in hash-map
//! order) and cannot store the negative residual word of a gap. Files read back through our reader
//! and through c3dio (tests). Files with more than 65535 frames keep the exact count in
//! `TRIAL:ACTUAL_END_FIELD`. The file is written to a temporary name and renamed.

use std::path::Path;

use crate::error::WriteError;
use crate::io::atomic::write_bytes_atomic;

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

fn param_chars(out: &mut Vec<u8>, group: i8, name: &str, dims: &[u8], data: &[u8]) {
    param(out, group, name, -1, dims, data);
}

fn param(out: &mut Vec<u8>, group: i8, name: &str, ty: i8, dims: &[u8], data: &[u8]) {
    out.push(name.len() as u8);
    out.push(group as u8);
    out.extend_from_slice(name.as_bytes());
    let offset = (2 + 1 + 1 + dims.len() + data.len() + 1) as i16;
    out.extend_from_slice(&offset.to_le_bytes());
    out.push(ty as u8);
    out.push(dims.len() as u8);
    out.extend_from_slice(dims);
    out.extend_from_slice(data);
    out.push(0); // no description
}

fn group(out: &mut Vec<u8>, id: i8, name: &str) {
    out.push(name.len() as u8);
    out.push((-id) as u8);
    out.extend_from_slice(name.as_bytes());
    out.extend_from_slice(&3i16.to_le_bytes());
    out.push(0);
}

fn chars_grid(items: &[String]) -> (Vec<u8>, Vec<u8>) {
    let width = items
        .iter()
        .map(|s| s.len())
        .max()
        .unwrap_or(1)
        .clamp(1, 255);
    let mut data = Vec::with_capacity(width * items.len());
    for s in items {
        let mut b: Vec<u8> = s.bytes().take(width).collect();
        b.resize(width, b' ');
        data.extend(b);
    }
    (vec![width as u8, items.len() as u8], data)
}

/// Encodes marker trajectories as C3D bytes (Intel, float, mm), deterministically.
///
/// # Errors
/// A message when the inputs are inconsistent (no labels, sizes, more than 255 labels).
pub fn encode_c3d(m: &C3dMarkers) -> Result<Vec<u8>, String> {
    let n = m.labels.len();
    if n == 0
        || n > 255
        || !m.positions_m.len().is_multiple_of(n)
        || m.valid.len() != m.positions_m.len()
    {
        return Err(format!(
            "{n} labels (1-255) must divide {} samples",
            m.positions_m.len()
        ));
    }
    if !(m.rate_hz.is_finite() && m.rate_hz > 0.0) || m.first_frame == 0 {
        return Err("rate must be positive and the first frame at least 1".into());
    }
    let frames = m.positions_m.len() / n;
    let last = m.first_frame as usize + frames - 1;
    let scale = -0.1f32;
    let (p, data_start) = parameters(m, frames, last, scale);
    let mut out = header(m, last, scale, data_start);
    out.extend(p);
    out.reserve(frames * n * 16);
    push_samples(&mut out, m);
    let pad = out.len().div_ceil(512) * 512 - out.len();
    out.extend(std::iter::repeat_n(0u8, pad));
    Ok(out)
}

/// The parameter section (POINT, ANALOG, MANUFACTURER, TRIAL) in whole blocks, and the data's
/// first block.
fn parameters(m: &C3dMarkers, frames: usize, last: usize, scale: f32) -> (Vec<u8>, usize) {
    let n = m.labels.len();
    let mut p = vec![1u8, 0x50, 0, 84];
    group(&mut p, 1, "POINT");
    group(&mut p, 2, "ANALOG");
    group(&mut p, 3, "MANUFACTURER");
    group(&mut p, 4, "TRIAL");
    param(&mut p, 1, "USED", 2, &[], &(n as i16).to_le_bytes());
    param(
        &mut p,
        1,
        "FRAMES",
        2,
        &[],
        &(frames.min(65535) as u16).to_le_bytes(),
    );
    param(&mut p, 1, "SCALE", 4, &[], &scale.to_le_bytes());
    param(&mut p, 1, "RATE", 4, &[], &m.rate_hz.to_le_bytes());
    param_chars(&mut p, 1, "UNITS", &[2], b"mm");
    let (dims, data) = chars_grid(m.labels);
    param_chars(&mut p, 1, "LABELS", &dims, &data);
    let descs: Vec<String> = vec![String::new(); n];
    let (dims, data) = chars_grid(&descs);
    param_chars(&mut p, 1, "DESCRIPTIONS", &dims, &data);
    let data_start_at = p.len();
    param(&mut p, 1, "DATA_START", 2, &[], &0i16.to_le_bytes());
    param(&mut p, 2, "USED", 2, &[], &0i16.to_le_bytes());
    param(&mut p, 2, "RATE", 4, &[], &0f32.to_le_bytes()); // no analog channels
    param_chars(
        &mut p,
        3,
        "COMPANY",
        &[m.company.len().clamp(1, 255) as u8],
        m.company.as_bytes(),
    );
    param_chars(
        &mut p,
        3,
        "SOFTWARE",
        &[m.software.len().clamp(1, 255) as u8],
        m.software.as_bytes(),
    );
    let field = |v: usize| {
        let mut b = Vec::new();
        b.extend_from_slice(&((v & 0xffff) as u16).to_le_bytes());
        b.extend_from_slice(&((v >> 16) as u16).to_le_bytes());
        b
    };
    param(
        &mut p,
        4,
        "ACTUAL_START_FIELD",
        2,
        &[2],
        &field(m.first_frame as usize),
    );
    let end_at = p.len();
    param(&mut p, 4, "ACTUAL_END_FIELD", 2, &[2], &field(last));
    // The last entry's offset is 0 (end of the section).
    let name_len = "ACTUAL_END_FIELD".len();
    p[end_at + 2 + name_len] = 0;
    p[end_at + 3 + name_len] = 0;
    let blocks = p.len().div_ceil(512);
    p.resize(blocks * 512, 0);
    p[2] = blocks as u8;
    let data_start = 2 + blocks; // header is block 1, parameters start at block 2
    let ds_value = 2 + 1 + 1 + "DATA_START".len() + 2 + 2;
    let at = data_start_at + ds_value - 2;
    p[at..at + 2].copy_from_slice(&(data_start as i16).to_le_bytes());
    (p, data_start)
}

/// The 512-byte header.
fn header(m: &C3dMarkers, last: usize, scale: f32, data_start: usize) -> Vec<u8> {
    let n = m.labels.len();
    let mut h = vec![0u8; 512];
    h[0] = 2;
    h[1] = 0x50;
    let w = |h: &mut Vec<u8>, word: usize, v: u16| {
        h[(word - 1) * 2..(word - 1) * 2 + 2].copy_from_slice(&v.to_le_bytes())
    };
    w(&mut h, 2, n as u16);
    w(&mut h, 3, 0);
    w(&mut h, 4, m.first_frame);
    w(&mut h, 5, last.min(65535) as u16);
    w(&mut h, 6, 10);
    h[12..16].copy_from_slice(&scale.to_le_bytes());
    w(&mut h, 9, data_start as u16);
    w(&mut h, 10, 0);
    h[20..24].copy_from_slice(&m.rate_hz.to_le_bytes());
    h
}

/// Each sample as x, y, z (mm) and its residual word (−1: missing).
fn push_samples(out: &mut Vec<u8>, m: &C3dMarkers) {
    for i in 0..m.positions_m.len() {
        let q = m.positions_m[i];
        let ok = m.valid[i] && q.iter().all(|c| c.is_finite());
        let (xyz, word) = if ok {
            (
                [q[0] * 1000.0, q[1] * 1000.0, q[2] * 1000.0],
                (0x03 << 8 | 10) as f32,
            )
        } else {
            ([0.0; 3], -1.0)
        };
        for c in xyz {
            out.extend_from_slice(&c.to_le_bytes());
        }
        out.extend_from_slice(&word.to_le_bytes());
    }
}

/// Writes a C3D file with our deterministic writer.
///
/// # Errors
/// [`WriteError`] when the inputs are inconsistent or the file cannot be written.
pub fn write_c3d(path: &Path, m: &C3dMarkers) -> Result<(), WriteError> {
    let bytes = encode_c3d(m).map_err(|e| werr(path, e))?;
    write_bytes_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::c3d::read_c3d;

    #[test]
    fn our_writer_is_deterministic_and_readable() {
        let d = tempfile::tempdir().unwrap();
        let labels: Vec<String> = ["LASI", "RASI", "C7LONGLABEL"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let frames = 30;
        let pos: Vec<[f32; 3]> = (0..frames * 3)
            .map(|i| [0.01 * i as f32, 1.0, 0.5])
            .collect();
        let valid: Vec<bool> = (0..frames * 3).map(|i| i % 7 != 3).collect();
        let m = C3dMarkers {
            labels: &labels,
            positions_m: &pos,
            valid: &valid,
            rate_hz: 120.0,
            first_frame: 3,
            company: "complete4d",
            software: "synth",
        };
        let (a, b) = (d.path().join("a.c3d"), d.path().join("b.c3d"));
        write_c3d(&a, &m).unwrap();
        write_c3d(&b, &m).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let back = read_c3d(&a).unwrap();
        assert_eq!(
            (
                back.labels.clone(),
                back.num_frames,
                back.first_frame,
                back.rate_hz
            ),
            (labels.clone(), frames, 3, 120.0)
        );
        assert_eq!(back.valid, valid);
        assert!(back.warnings.is_empty(), "{:?}", back.warnings);
        assert_eq!(back.software.as_deref(), Some("synth"));
        let other = c3dio::C3d::load_path(a.clone()).unwrap();
        assert_eq!(other.points.labels[2].trim(), "C7LONGLABEL");
        assert!((other.points[5][1].point[0] - 160.0).abs() < 1e-3);
    }

    #[test]
    fn gaps_read_back_through_both_readers() {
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
