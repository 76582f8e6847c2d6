//! The header and the parameters that say how the data block is laid out: storage and scale,
//! rate, where the data starts, the frame and point counts. Where the header and the parameters
//! disagree, the value consistent with the data block wins and a warning says so.

use super::params::{Param, Params};
use super::{Processor, Reader};
use crate::error::C3dError;
use crate::warnings::Warnings;

/// The header's words (the first 512 bytes) and the parameter section's first four bytes.
pub(super) struct Header {
    /// Block of the parameter section (1-based).
    pub(super) param_block: usize,
    /// Byte where the parameter section starts.
    pub(super) param_start: usize,
    /// Blocks of the parameter section, as its own header says.
    pub(super) param_blocks: usize,
    pub(super) processor: Processor,
    pub(super) points: usize,
    pub(super) analog_total: usize,
    pub(super) first: u32,
    pub(super) last: u32,
    pub(super) scale: f64,
    pub(super) data_start: usize,
    pub(super) rate: f64,
}

/// Reads and checks the header.
pub(super) fn read_header(r: &Reader) -> Result<Header, C3dError> {
    let bytes = r.bytes;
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
    let param_start = (param_block - 1) * 512;
    let phead: [u8; 4] = r.get(param_start, "parameter section")?;
    let p = match phead[3] {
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
    let w = |word: usize| -> Result<u16, C3dError> {
        Ok(p.u16(r.get((word - 1) * 2, &format!("header word {word}"))?))
    };
    Ok(Header {
        param_block,
        param_start,
        param_blocks: phead[2] as usize,
        processor: p,
        points: w(2)? as usize,
        analog_total: w(3)? as usize,
        first: w(4)? as u32,
        last: w(5)? as u32,
        scale: p.f32(r.get(12, "header scale")?) as f64,
        data_start: w(9)? as usize,
        rate: p.f32(r.get(20, "header rate")?) as f64,
    })
}

impl Header {
    /// Where the parameters end: where the data starts (the block count in the parameter header
    /// is wrong in some files); without a valid data start, the block count.
    pub(super) fn param_end(&self, len: usize) -> usize {
        let end = if self.data_start > self.param_block {
            (self.data_start - 1) * 512
        } else {
            self.param_start + self.param_blocks.max(1) * 512
        };
        end.min(len)
    }
}

/// The header and the parameters read together, for the checks between them.
pub(super) struct Layout<'a> {
    pub(super) r: &'a Reader<'a>,
    pub(super) h: &'a Header,
    pub(super) params: &'a Params,
    pub(super) src: &'a str,
}

impl Layout<'_> {
    fn get(&self, g: &str, n: &str) -> Option<&Param> {
        self.params.get(&(g.to_string(), n.to_string()))
    }

    fn float(&self, g: &str, n: &str) -> Option<f64> {
        self.get(g, n).and_then(|x| x.first_float(self.h.processor))
    }

    fn first_int(&self, g: &str, n: &str) -> Option<i64> {
        self.get(g, n)
            .and_then(|x| x.ints(self.h.processor).first().copied())
    }

    /// Float storage (a negative header scale) and the scale of integer coordinates.
    pub(super) fn storage(&self, warnings: &mut Warnings) -> Result<(bool, f64), C3dError> {
        let h_scale = self.h.scale;
        let param_scale = self.float("POINT", "SCALE");
        let is_float = h_scale < 0.0;
        if let Some(ps) = param_scale
            && (ps < 0.0) != is_float
            && ps != 0.0
        {
            warnings.push(
                self.src,
                format!("header scale {h_scale} and POINT:SCALE {ps} disagree in sign; the header's {} storage is used", if is_float { "float" } else { "integer" }),
            );
        }
        let scale = match param_scale {
            Some(ps) if (ps.abs() - h_scale.abs()).abs() > 1e-6 * h_scale.abs().max(1e-12) => {
                if !is_float {
                    return Err(self.r.err(
                        "POINT:SCALE",
                        format!("header scale factor {:.6} disagrees with POINT:SCALE {:.6}; integer coordinates cannot be scaled reliably", h_scale.abs(), ps.abs()),
                    ));
                }
                warnings.push(
                    self.src,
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
        Ok((is_float, scale))
    }

    /// The frame rate: POINT:RATE, else the header's.
    pub(super) fn rate(&self, warnings: &mut Warnings) -> Result<f64, C3dError> {
        let h_rate = self.h.rate;
        match self.float("POINT", "RATE") {
            Some(pr) if pr.is_finite() && pr > 0.0 => {
                if (pr - h_rate).abs() > 1e-3 * pr {
                    warnings.push(self.src, format!("header rate {h_rate} Hz disagrees with POINT:RATE {pr} Hz; POINT:RATE is used"));
                }
                Ok(pr)
            }
            _ if h_rate.is_finite() && h_rate > 0.0 => Ok(h_rate),
            _ => Err(self.r.err(
                "POINT:RATE",
                "no valid frame rate in the header or the parameters",
            )),
        }
    }

    /// The byte where the data block starts: the header's block, else POINT:DATA_START.
    pub(super) fn data_start(&self, warnings: &mut Warnings) -> Result<usize, C3dError> {
        let h_data_start = self.h.data_start;
        let param = self.first_int("POINT", "DATA_START");
        let block = if h_data_start > self.h.param_block {
            h_data_start
        } else {
            match param {
                Some(v) if v as usize > self.h.param_block => {
                    warnings.push(self.src, format!("header data start block {h_data_start} is invalid; POINT:DATA_START {v} is used"));
                    v as u16 as usize
                }
                _ => {
                    return Err(self.r.err(
                        "header word 9",
                        format!("data start block {h_data_start} is invalid"),
                    ));
                }
            }
        };
        if let Some(v) = param
            && v as u16 as usize != block
        {
            warnings.push(self.src, format!("POINT:DATA_START {v} disagrees with the header's data start block {block}; the header is used"));
        }
        let start = (block - 1) * 512;
        if start > self.r.bytes.len() {
            return Err(self.r.err(
                "header word 9",
                format!("data starts at block {block}, past the end of the file"),
            ));
        }
        Ok(start)
    }

    /// The frames the header declares.
    pub(super) fn header_frames(&self) -> usize {
        if self.h.last >= self.h.first {
            (self.h.last - self.h.first + 1) as usize
        } else {
            0
        }
    }

    /// First frame and frame count: the header's, else TRIAL:ACTUAL_*_FIELD, POINT:LONG_FRAMES or
    /// (a saturated 16-bit last frame) POINT:FRAMES where they say more.
    pub(super) fn frames(&self) -> (u32, usize) {
        let header_frames = self.header_frames();
        let p = self.h.processor;
        let field = |n: &str| {
            self.get("TRIAL", n)
                .map(|x| x.ints(p))
                .filter(|v| v.len() == 2)
                .map(|v| (v[0] as u16 as usize) + ((v[1] as u16 as usize) << 16))
        };
        if let (Some(s), Some(e)) = (field("ACTUAL_START_FIELD"), field("ACTUAL_END_FIELD")) {
            if e >= s && e - s + 1 != header_frames {
                return (s as u32, e - s + 1);
            }
        } else if let Some(lf) = self.float("POINT", "LONG_FRAMES")
            && lf > header_frames as f64
            && lf.is_finite()
        {
            return (self.h.first, lf as usize);
        } else if self.h.last == u16::MAX as u32
            && let Some(pf) = self.float("POINT", "FRAMES")
            && pf > header_frames as f64
            && pf.is_finite()
        {
            // The header's 16-bit last frame saturated; POINT:FRAMES (a float here) has the count.
            return (self.h.first, pf as usize);
        }
        (self.h.first, header_frames)
    }

    /// POINT:USED.
    pub(super) fn used(&self) -> Option<usize> {
        self.get("POINT", "USED")
            .and_then(|x| x.ints(self.h.processor).first().map(|v| *v as u16 as usize))
    }

    /// POINT:LABELS and its continuations LABELS2, LABELS3, …
    pub(super) fn labels_raw(&self) -> Vec<String> {
        let mut labels = Vec::new();
        for key in
            std::iter::once("LABELS".to_string()).chain((2..100).map(|i| format!("LABELS{i}")))
        {
            match self.get("POINT", &key) {
                Some(x) => labels.extend(x.strings()),
                None if key != "LABELS" => break,
                None => {}
            }
        }
        labels
    }

    /// The point count: the header's and POINT:USED where they agree, else the one the data block
    /// holds `num_frames` of (`frames_of(n)`: whole frames of `n` points it holds), else the one
    /// the labels match.
    pub(super) fn points(
        &self,
        labels: usize,
        num_frames: usize,
        frames_of: impl Fn(usize) -> usize,
        warnings: &mut Warnings,
    ) -> Result<usize, C3dError> {
        let h_points = self.h.points;
        let num_points = match self.used() {
            Some(u) if u == h_points => u,
            Some(u) => {
                let consistent: Vec<usize> = [u, h_points]
                    .iter()
                    .copied()
                    .filter(|&n| n > 0 && frames_of(n) >= num_frames)
                    .collect();
                let chosen = if consistent.len() == 1 {
                    consistent[0]
                } else if let Some(&c) = consistent.iter().find(|&&n| n == labels) {
                    c
                } else if u > 0 {
                    u
                } else {
                    h_points
                };
                warnings.push(
                    self.src,
                    format!("header declares {h_points} points but POINT:USED says {u}; {chosen} is used (consistent with the data block size and {labels} labels)"),
                );
                chosen
            }
            None => {
                if h_points > 0 {
                    warnings.push(
                        self.src,
                        format!("no POINT:USED parameter; the header's {h_points} points are read"),
                    );
                }
                h_points
            }
        };
        if num_points == 0 {
            if self.header_frames() > 0 {
                return Err(self.r.err(
                    "POINT:USED",
                    "the file holds no 3D points (POINT:USED and the header both say 0)",
                ));
            }
            return Err(self
                .r
                .err("POINT:USED", "the file holds no 3D points and no frames"));
        }
        Ok(num_points)
    }
}
