//! The PLY body: values read in the header's format (ascii or binary of either byte order), with
//! the line or byte position for messages.

use super::header::{Format, Scalar};

/// Reads values from the body, binary or ascii.
pub(super) struct Body<'a> {
    pub(super) bytes: &'a [u8],
    pub(super) pos: usize,
    pub(super) format: Format,
    pub(super) line: usize,
}

impl Body<'_> {
    pub(super) fn read(&mut self, ty: Scalar) -> Result<f64, String> {
        match self.format {
            Format::Ascii => self.read_ascii(ty),
            Format::BinLe | Format::BinBe => self.read_binary(ty),
        }
    }

    pub(super) fn read_binary(&mut self, ty: Scalar) -> Result<f64, String> {
        let n = ty.size();
        let Some(b) = self.bytes.get(self.pos..self.pos + n) else {
            return Err("file ends early (truncated body)".into());
        };
        self.pos += n;
        let le = self.format == Format::BinLe;
        macro_rules! num {
            ($t:ty) => {{
                let mut a = [0u8; std::mem::size_of::<$t>()];
                a.copy_from_slice(b);
                if le {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }
            }};
        }
        Ok(match ty {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => num!(i16) as f64,
            Scalar::U16 => num!(u16) as f64,
            Scalar::I32 => num!(i32) as f64,
            Scalar::U32 => num!(u32) as f64,
            Scalar::F32 => num!(f32) as f64,
            Scalar::F64 => num!(f64),
        })
    }

    pub(super) fn read_ascii(&mut self, ty: Scalar) -> Result<f64, String> {
        // Skip whitespace, counting lines.
        while let Some(&c) = self.bytes.get(self.pos) {
            if c == b'\n' {
                self.line += 1;
            } else if !c.is_ascii_whitespace() {
                break;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while let Some(&c) = self.bytes.get(self.pos) {
            if c.is_ascii_whitespace() {
                break;
            }
            self.pos += 1;
        }
        if start == self.pos {
            return Err("file ends early (fewer values than the header declares)".into());
        }
        let tok = std::str::from_utf8(&self.bytes[start..self.pos])
            .map_err(|_| "value is not text".to_string())?;
        let v: f64 = if ty.is_float() {
            parse_ascii_float(tok).ok_or_else(|| format!("bad number {tok:?}"))?
        } else {
            let v: i64 = tok.parse().map_err(|_| format!("bad integer {tok:?}"))?;
            v as f64
        };
        Ok(v)
    }

    pub(super) fn place(&self, element: &str, index: usize) -> String {
        match self.format {
            Format::Ascii => format!("line {}: {element} {index}", self.line),
            _ => format!("byte {}: {element} {index}", self.pos),
        }
    }
}

pub(super) fn parse_ascii_float(tok: &str) -> Option<f64> {
    match tok.to_ascii_lowercase().as_str() {
        "nan" | "-nan" | "+nan" => Some(f64::NAN),
        "inf" | "+inf" | "infinity" => Some(f64::INFINITY),
        "-inf" | "-infinity" => Some(f64::NEG_INFINITY),
        _ => tok.parse().ok(),
    }
}
