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
mod params;
mod patch;
mod points;

use std::path::Path;

use serde::Serialize;

use crate::error::C3dError;
use crate::warnings::Warnings;
pub use data::{MarkerData, PointKind, StorageLayout};
pub use events::C3dEvent;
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
    if bytes.is_empty() {
        return Err(r.err(
            "",
            "file is empty (0 bytes); a C3D file starts with a 512-byte header",
        ));
    }
    if bytes.len() < 512 {
        return Err(r.err(
            "header",
            format!(
                "file is {} bytes, shorter than the 512-byte header",
                bytes.len()
            ),
        ));
    }
    if bytes[1] != 0x50 {
        return Err(r.err(
            "header",
            format!(
                "not a C3D file: header byte 2 is 0x{:02x}, expected 0x50",
                bytes[1]
            ),
        ));
    }
    let param_block = bytes[0] as usize;
    if param_block < 2 {
        return Err(r.err(
            "header",
            format!("parameter section starts at block {param_block}; it must be 2 or later"),
        ));
    }
    let pstart = (param_block - 1) * 512;
    let phead: [u8; 4] = r.get(pstart, "parameter section")?;
    let processor = match phead[3] {
        84 => Processor::Intel,
        85 => Processor::Dec,
        86 => Processor::Mips,
        other => {
            return Err(r.err(
                "parameter section",
                format!("unknown processor type {other} (expected 84, 85 or 86)"),
            ));
        }
    };
    let p = processor;
    let w = |word: usize| -> Result<u16, C3dError> {
        Ok(p.u16(r.get((word - 1) * 2, &format!("header word {word}"))?))
    };
    let h_points = w(2)? as usize;
    let h_analog_total = w(3)? as usize;
    let h_first = w(4)? as u32;
    let h_last = w(5)? as u32;
    let h_scale = p.f32(r.get(12, "header scale")?) as f64;
    let h_data_start = w(9)? as usize;
    let h_rate = p.f32(r.get(20, "header rate")?) as f64;

    // Parameter section.
    let num_blocks = phead[2] as usize;
    // The parameters end where the data starts (the block count in the parameter header is
    // wrong in some files); without a valid data start, trust the block count.
    let pend = if h_data_start > param_block {
        (h_data_start - 1) * 512
    } else {
        pstart + num_blocks.max(1) * 512
    };
    let pend = pend.min(bytes.len());
    let params = parse_params(&r, p, pstart + 4, pend, &mut warnings)?;
    let get = |g: &str, n: &str| params.get(&(g.to_string(), n.to_string()));

    // Storage and scale.
    let param_scale = get("POINT", "SCALE").and_then(|x| x.first_float(p));
    let is_float = h_scale < 0.0;
    if let Some(ps) = param_scale
        && (ps < 0.0) != is_float
        && ps != 0.0
    {
        warnings.push(
                &src,
                format!("header scale {h_scale} and POINT:SCALE {ps} disagree in sign; the header's {} storage is used", if is_float { "float" } else { "integer" }),
            );
    }
    let scale = match param_scale {
        Some(ps) if (ps.abs() - h_scale.abs()).abs() > 1e-6 * h_scale.abs().max(1e-12) => {
            if !is_float {
                return Err(r.err(
                    "POINT:SCALE",
                    format!("header scale factor {:.6} disagrees with POINT:SCALE {:.6}; integer coordinates cannot be scaled reliably", h_scale.abs(), ps.abs()),
                ));
            }
            warnings.push(
                &src,
                format!(
                    "header scale {} disagrees with POINT:SCALE {}; only residuals use it",
                    h_scale.abs(),
                    ps.abs()
                ),
            );
            ps.abs()
        }
        Some(ps) => ps.abs(),
        None => h_scale.abs(),
    };
    let word_size = if is_float { 4 } else { 2 };

    // Rate.
    let param_rate = get("POINT", "RATE").and_then(|x| x.first_float(p));
    let rate_hz = match param_rate {
        Some(pr) if pr.is_finite() && pr > 0.0 => {
            if (pr - h_rate).abs() > 1e-3 * pr {
                warnings.push(&src, format!("header rate {h_rate} Hz disagrees with POINT:RATE {pr} Hz; POINT:RATE is used"));
            }
            pr
        }
        _ if h_rate.is_finite() && h_rate > 0.0 => h_rate,
        _ => {
            return Err(r.err(
                "POINT:RATE",
                "no valid frame rate in the header or the parameters",
            ));
        }
    };

    // Data block.
    let data_start_block = if h_data_start > param_block {
        h_data_start
    } else {
        match get("POINT", "DATA_START").and_then(|x| x.ints(p).first().copied()) {
            Some(v) if v as usize > param_block => {
                warnings.push(&src, format!("header data start block {h_data_start} is invalid; POINT:DATA_START {v} is used"));
                v as u16 as usize
            }
            _ => {
                return Err(r.err(
                    "header word 9",
                    format!("data start block {h_data_start} is invalid"),
                ));
            }
        }
    };
    if let Some(v) = get("POINT", "DATA_START").and_then(|x| x.ints(p).first().copied())
        && v as u16 as usize != data_start_block
    {
        warnings.push(&src, format!("POINT:DATA_START {v} disagrees with the header's data start block {data_start_block}; the header is used"));
    }
    let dstart = (data_start_block - 1) * 512;
    if dstart > bytes.len() {
        return Err(r.err(
            "header word 9",
            format!("data starts at block {data_start_block}, past the end of the file"),
        ));
    }
    let data_len = bytes.len() - dstart;

    // Frame count.
    let header_frames = if h_last >= h_first {
        (h_last - h_first + 1) as usize
    } else {
        0
    };
    let mut first_frame = h_first;
    let mut num_frames = header_frames;
    let field = |n: &str| {
        get("TRIAL", n)
            .map(|x| x.ints(p))
            .filter(|v| v.len() == 2)
            .map(|v| (v[0] as u16 as usize) + ((v[1] as u16 as usize) << 16))
    };
    if let (Some(s), Some(e)) = (field("ACTUAL_START_FIELD"), field("ACTUAL_END_FIELD")) {
        if e >= s && e - s + 1 != header_frames {
            num_frames = e - s + 1;
            first_frame = s as u32;
        }
    } else if let Some(lf) = get("POINT", "LONG_FRAMES").and_then(|x| x.first_float(p))
        && lf > header_frames as f64
        && lf.is_finite()
    {
        num_frames = lf as usize;
    } else if h_last == u16::MAX as u32
        && let Some(pf) = get("POINT", "FRAMES").and_then(|x| x.first_float(p))
        && pf > header_frames as f64
        && pf.is_finite()
    {
        // The header's 16-bit last frame saturated; POINT:FRAMES (a float here) has the count.
        num_frames = pf as usize;
    }

    // Point count: header vs POINT:USED.
    let used = get("POINT", "USED").and_then(|x| x.ints(p).first().map(|v| *v as u16 as usize));
    let mut labels_raw = Vec::new();
    for key in std::iter::once("LABELS".to_string()).chain((2..100).map(|i| format!("LABELS{i}"))) {
        match get("POINT", &key) {
            Some(x) => labels_raw.extend(x.strings()),
            None if key != "LABELS" => break,
            None => {}
        }
    }
    let analog_total = h_analog_total;
    let bpf = |n: usize| (n * 4 + analog_total) * word_size;
    let fits = |n: usize| {
        if bpf(n) == 0 {
            usize::MAX
        } else {
            data_len / bpf(n)
        }
    };
    let num_points = match used {
        Some(u) if u == h_points => u,
        Some(u) => {
            let cands = [u, h_points];
            let consistent: Vec<usize> = cands
                .iter()
                .copied()
                .filter(|&n| n > 0 && fits(n) >= num_frames)
                .collect();
            let chosen = if consistent.len() == 1 {
                consistent[0]
            } else if let Some(&c) = consistent.iter().find(|&&n| n == labels_raw.len()) {
                c
            } else if u > 0 {
                u
            } else {
                h_points
            };
            warnings.push(
                &src,
                format!("header declares {h_points} points but POINT:USED says {u}; {chosen} is used (consistent with the data block size and {} labels)", labels_raw.len()),
            );
            chosen
        }
        None => {
            if h_points > 0 {
                warnings.push(
                    &src,
                    format!("no POINT:USED parameter; the header's {h_points} points are read"),
                );
            }
            h_points
        }
    };
    if num_points == 0 {
        if header_frames > 0 {
            return Err(r.err(
                "POINT:USED",
                "the file holds no 3D points (POINT:USED and the header both say 0)",
            ));
        }
        return Err(r.err("POINT:USED", "the file holds no 3D points and no frames"));
    }
    if num_frames == 0 {
        return Err(r.err(
            "header words 4-5",
            format!("no frames (first frame {h_first}, last frame {h_last})"),
        ));
    }
    let available = fits(num_points);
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
    if used == Some(0) && num_points > 0 {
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
        processor,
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
