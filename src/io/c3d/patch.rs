//! Samples of a C3D file rewritten in place: the header, the parameters, the analog channels and
//! every other sample keep their bytes, so every reader sees the file as it was but for the
//! samples changed.
//!
//! A filled sample gets residual word 0 (camera mask 0, residual 0): by the C3D convention a valid
//! point that no camera measured. A cleared sample gets residual word −1 and zero coordinates:
//! missing for every reader.

use super::{MarkerData, Processor};
use crate::error::C3dError;

/// One sample to rewrite: frame (0-based in the file), point index, the position (m, the file's
/// own frame) or `None` to mark it missing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleEdit {
    /// Frame, 0-based in the file.
    pub frame: usize,
    /// Point index in the file.
    pub point: usize,
    /// New position (m), or `None`: missing.
    pub position_m: Option<[f64; 3]>,
}

/// `bytes` (the file `data` was read from) with the samples of `edits` rewritten.
///
/// # Errors
/// An edit outside the file's frames or points, bytes that are not the file read, or (integer
/// storage) a position the file's scale cannot hold; the message names the frame and the point.
pub fn patch_samples(
    bytes: &[u8],
    data: &MarkerData,
    edits: &[SampleEdit],
) -> Result<Vec<u8>, C3dError> {
    let l = &data.storage_layout;
    let p = data.processor;
    let n = data.num_points();
    let word = if l.is_float { 4 } else { 2 };
    let end = l.start + data.num_frames * l.frame_bytes;
    if bytes.len() < end {
        return Err(C3dError::format(
            &data.path,
            "data",
            format!(
                "{} bytes, but the file read had its data up to byte {end}",
                bytes.len()
            ),
        ));
    }
    let mut out = bytes.to_vec();
    for e in edits {
        let place = || {
            format!(
                "frame {} (C3D frame {}), point {}",
                e.frame,
                data.first_frame as usize + e.frame,
                data.labels.get(e.point).map_or("?", String::as_str)
            )
        };
        if e.frame >= data.num_frames || e.point >= n {
            return Err(C3dError::format(
                &data.path,
                place(),
                "no such sample in the file",
            ));
        }
        let at = l.start + e.frame * l.frame_bytes + e.point * 4 * word;
        let units = e.position_m.map(|q| q.map(|c| c / l.to_m));
        let words = encode_sample(p, l.is_float, l.scale, units).ok_or_else(|| {
            C3dError::format(
                &data.path,
                place(),
                "the position does not fit the file's integer scale",
            )
        })?;
        out[at..at + 4 * word].copy_from_slice(&words[..4 * word]);
    }
    Ok(out)
}

/// The stored words of one sample (file units): 16 bytes for float storage, the first 8 for
/// integer storage; `None` when an integer coordinate overflows.
fn encode_sample(
    p: Processor,
    is_float: bool,
    scale: f64,
    units: Option<[f64; 3]>,
) -> Option<[u8; 16]> {
    let mut out = [0u8; 16];
    let (xyz, residual) = match units {
        Some(u) => (u, 0.0),
        None => ([0.0; 3], -1.0),
    };
    if is_float {
        for (k, v) in xyz.iter().chain(std::iter::once(&residual)).enumerate() {
            out[4 * k..4 * k + 4].copy_from_slice(&p.f32_bytes(*v as f32));
        }
    } else {
        for (k, v) in xyz.iter().enumerate() {
            let counts = (v / scale).round();
            if !(i16::MIN as f64..=i16::MAX as f64).contains(&counts) {
                return None;
            }
            out[2 * k..2 * k + 2].copy_from_slice(&p.i16_bytes(counts as i16));
        }
        out[6..8].copy_from_slice(&p.i16_bytes(residual as i16));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_and_integers_round_trip_on_every_processor() {
        for p in [Processor::Intel, Processor::Dec, Processor::Mips] {
            for v in [1.0f32, -2.5, 1234.5678, 0.0] {
                assert_eq!(p.f32(p.f32_bytes(v)), v, "{p:?} {v}");
            }
            assert_eq!(p.i16(p.i16_bytes(-1234)), -1234);
        }
        assert!(encode_sample(Processor::Intel, false, 0.1, Some([4000.0, 0.0, 0.0])).is_none());
        let w =
            encode_sample(Processor::Intel, false, 0.1, Some([100.0, -3.0, 0.5])).expect("fits");
        assert_eq!(i16::from_le_bytes([w[0], w[1]]), 1000);
        assert_eq!(i16::from_le_bytes([w[6], w[7]]), 0);
    }
}
