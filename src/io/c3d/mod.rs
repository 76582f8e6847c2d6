//! C3D motion-capture files: marker trajectories in metres.
//!
//! The reader is our own (the format is small, and real files from many vendors break in ways a
//! reader must survive): Intel, DEC (VAX floats) and SGI/MIPS processors, integer and float
//! storage, labels split over `POINT:LABELS`, `LABELS2`, … Input checks follow the files the rigs
//! actually write:
//!
//! - coordinates are converted to metres from `POINT:UNITS` (`mm`, `cm`, `m`); without it, mm is
//!   assumed and a warning says so;
//! - a sample is missing when its residual word is negative, and also when it is exactly (0, 0, 0)
//!   with residual 0 (how Qualisys writes gaps); a missing sample never becomes a coordinate;
//! - labels are trimmed, subject prefixes (`Male:RKNE`) stripped, duplicates renamed `LABEL#2`, …
//!   and reported; unlabelled `*NN` points are kept and flagged;
//! - where the header and the parameters disagree (point count, rate, scale, frame count), the value
//!   that is consistent with the size of the data block wins and a warning says so; where that
//!   cannot be decided the read fails with an error naming the file and both values.
//!
//! Sample `k` (0-based in the file) is at `(first_frame − 1 + k) / rate_hz` on the C3D clock.
//! New files are written through c3dio (see `synth`), which is also this reader's test oracle;
//! [`patch_samples`] rewrites samples of a file in place, every other byte kept.

mod data;
mod events;
mod header;
mod params;
mod patch;
mod points;

use std::path::Path;

use serde::Serialize;

use crate::error::C3dError;
use crate::warnings::Warnings;
pub use data::{MarkerData, PointKind, StorageLayout};
pub use events::C3dEvent;
use header::{Layout, read_header};
use params::parse_params;
pub use patch::{SampleEdit, patch_samples};

/// CPU that wrote the file (decides byte order and float format).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Processor {
    /// Little-endian integers, IEEE floats.
    Intel,
    /// Little-endian integers, VAX F floats.
    Dec,
    /// Big-endian integers and IEEE floats.
    Mips,
}

impl Processor {
    fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes(b),
            _ => u16::from_le_bytes(b),
        }
    }

    fn i16(self, b: [u8; 2]) -> i16 {
        self.u16(b) as i16
    }

    /// The bytes of a 16-bit integer.
    fn i16_bytes(self, v: i16) -> [u8; 2] {
        match self {
            Processor::Mips => v.to_be_bytes(),
            _ => v.to_le_bytes(),
        }
    }

    /// The bytes of a float (the inverse of [`Processor::f32`]).
    fn f32_bytes(self, v: f32) -> [u8; 4] {
        match self {
            Processor::Intel => v.to_le_bytes(),
            Processor::Mips => v.to_be_bytes(),
            Processor::Dec => {
                if v == 0.0 {
                    return [0; 4];
                }
                let w = (v * 4.0).to_le_bytes();
                [w[2], w[3], w[0], w[1]]
            }
        }
    }

    fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Mips => f32::from_be_bytes(b),
            Processor::Dec => {
                // VAX F: two little-endian 16-bit words, high word first; exponent bias 128 and
                // mantissa in [0.5, 1): the IEEE reading of the swapped words is 4x the value.
                if b[1] & 0x7f == 0 && b[0] & 0x80 == 0 {
                    return 0.0;
                }
                f32::from_le_bytes([b[2], b[3], b[0], b[1]]) / 4.0
            }
        }
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    path: &'a Path,
}

impl Reader<'_> {
    fn err(&self, place: impl Into<String>, msg: impl Into<String>) -> C3dError {
        C3dError::format(self.path, place, msg)
    }

    fn get<const N: usize>(&self, at: usize, place: &str) -> Result<[u8; N], C3dError> {
        self.bytes
            .get(at..at + N)
            .and_then(|s| s.try_into().ok())
            .ok_or_else(|| {
                self.err(
                    place,
                    format!(
                        "file ends at byte {} (needs byte {})",
                        self.bytes.len(),
                        at + N
                    ),
                )
            })
    }
}

/// Reads a C3D file.
///
/// # Errors
/// [`C3dError`] naming the file and the header word, parameter or frame that is wrong.
pub fn read_c3d(path: &Path) -> Result<MarkerData, C3dError> {
    let bytes = std::fs::read(path).map_err(|e| C3dError::io(path, e))?;
    parse_c3d(&bytes, path)
}

/// Parses C3D bytes; `path` is used in messages only.
///
/// # Errors
/// As [`read_c3d`].
pub fn parse_c3d(bytes: &[u8], path: &Path) -> Result<MarkerData, C3dError> {
    let r = Reader { bytes, path };
    let mut warnings = Warnings::new();
    let src = path.display().to_string();
    let h = read_header(&r)?;
    let p = h.processor;
    let params = parse_params(
        &r,
        p,
        h.param_start + 4,
        h.param_end(bytes.len()),
        &mut warnings,
    )?;
    let lay = Layout {
        r: &r,
        h: &h,
        params: &params,
        src: &src,
    };
    let (is_float, scale) = lay.storage(&mut warnings)?;
    let word_size = if is_float { 4 } else { 2 };
    let rate_hz = lay.rate(&mut warnings)?;
    let dstart = lay.data_start(&mut warnings)?;
    let data_len = bytes.len() - dstart;
    let (first_frame, mut num_frames) = lay.frames();
    let labels_raw = lay.labels_raw();
    let bpf = |n: usize| (n * 4 + h.analog_total) * word_size;
    let frames_of = |n: usize| data_len.checked_div(bpf(n)).unwrap_or(usize::MAX);
    let num_points = lay.points(labels_raw.len(), num_frames, frames_of, &mut warnings)?;
    if num_frames == 0 {
        return Err(r.err(
            "header words 4-5",
            format!("no frames (first frame {}, last frame {})", h.first, h.last),
        ));
    }
    let available = frames_of(num_points);
    if available < num_frames {
        if available == 0 {
            return Err(r.err(
                "data",
                format!(
                    "the data block holds no complete frame ({} bytes, {} per frame)",
                    data_len,
                    bpf(num_points)
                ),
            ));
        }
        warnings.push(&src, format!("the data block holds only {available} of the {num_frames} declared frames (file truncated?)"));
        num_frames = available;
    }

    let (raw_labels, labels, kinds) =
        points::labels(&params, &labels_raw, num_points, &src, &mut warnings);
    let (units, to_m) = points::units(&params, &r, &src, &mut warnings)?;
    let layout = points::SampleLayout {
        start: dstart,
        frame_bytes: bpf(num_points),
        num_frames,
        num_points,
        is_float,
        word_size,
        scale,
        to_m,
    };
    let (positions_m, valid) = points::samples(&r, p, &layout, &src, &mut warnings)?;
    if lay.used() == Some(0) && num_points > 0 {
        warnings.push(&src, format!("no POINT description in the parameters; {num_points} points were read from the header as unlabelled"));
    }
    let (manufacturer, software, subjects) = points::metadata(&params, p);
    let events = events::read_events(&params, p, &src, &mut warnings);

    Ok(MarkerData {
        path: path.to_path_buf(),
        rate_hz,
        first_frame,
        num_frames,
        labels,
        raw_labels,
        kinds,
        positions_m,
        valid,
        units,
        processor: p,
        storage: if is_float { "float" } else { "integer" },
        manufacturer,
        software,
        subjects,
        events,
        warnings,
        storage_layout: StorageLayout {
            start: dstart,
            frame_bytes: bpf(num_points),
            is_float,
            scale,
            to_m,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::points::strip_prefix;
    use super::*;

    #[test]
    fn dec_float_matches_ieee() {
        // 1.0 in VAX F is 0x4080 0x0000 (words), stored little-endian per word.
        assert_eq!(Processor::Dec.f32([0x80, 0x40, 0x00, 0x00]), 1.0);
        assert_eq!(Processor::Dec.f32([0x80, 0xc0, 0x00, 0x00]), -1.0);
        assert_eq!(Processor::Dec.f32([0, 0, 0, 0]), 0.0);
        assert_eq!(Processor::Mips.f32(1.5f32.to_be_bytes()), 1.5);
    }

    #[test]
    fn prefixes_are_stripped() {
        assert_eq!(strip_prefix("Male:RKNE "), "RKNE");
        assert_eq!(strip_prefix("RKNE"), "RKNE");
        assert_eq!(strip_prefix("odd:"), "odd:");
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config {
            cases: 1024,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x00c4_d0c4),
            failure_persistence: None,
            ..Default::default()
        })]
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..3000)) {
            let _ = parse_c3d(&bytes, Path::new("r.c3d"));
        }

        #[test]
        fn random_bytes_with_valid_magic_never_panic(
            mut bytes in proptest::collection::vec(proptest::num::u8::ANY, 1100..3000),
            block in 0u8..4,
            proc_ in 83u8..88,
        ) {
            bytes[0] = block;
            bytes[1] = 0x50;
            if bytes.len() > 515 { bytes[512 + 3] = proc_; }
            let _ = parse_c3d(&bytes, Path::new("r.c3d"));
        }
    }
}
