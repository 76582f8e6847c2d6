//! The PLY header: format, elements, properties and their scalar types.

use std::path::Path;

use crate::error::PlyError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Format {
    Ascii,
    BinLe,
    BinBe,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    pub(super) fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    pub(super) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    pub(super) fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug, Clone)]
pub(super) enum PropKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
pub(super) struct Property {
    pub(super) name: String,
    pub(super) kind: PropKind,
}

#[derive(Debug, Clone)]
pub(super) struct Element {
    pub(super) name: String,
    pub(super) count: usize,
    pub(super) props: Vec<Property>,
}

pub(super) struct Header {
    pub(super) format: Format,
    pub(super) elements: Vec<Element>,
    pub(super) body_start: usize,
    /// Line number (1-based) of the first body line, for ascii errors.
    pub(super) body_line: usize,
}

pub(super) fn parse_header(bytes: &[u8], path: &Path) -> Result<Header, PlyError> {
    const MAX_HEADER: usize = 1 << 20;
    let err = |line: usize, msg: String| PlyError::format(path, format!("line {line}"), msg);
    if !bytes.starts_with(b"ply") {
        return Err(PlyError::format(
            path,
            "line 1",
            "not a PLY file (missing the `ply` magic line)",
        ));
    }
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        if pos >= bytes.len() || pos > MAX_HEADER {
            return Err(err(line_no, "header has no `end_header` line".into()));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| pos + i);
        let raw = &bytes[pos..end];
        pos = (end + 1).min(bytes.len() + 1);
        line_no += 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| err(line_no, "header line is not text".into()))?
            .trim_end_matches('\r')
            .trim();
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        match keyword {
            "ply" if line_no == 1 => {}
            "comment" | "obj_info" => {}
            "format" => {
                let f = match words.next() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::BinLe,
                    Some("binary_big_endian") => Format::BinBe,
                    other => {
                        return Err(err(
                            line_no,
                            format!("unknown format {:?}", other.unwrap_or("")),
                        ));
                    }
                };
                format = Some(f);
            }
            "element" => {
                let (Some(name), Some(count)) = (words.next(), words.next()) else {
                    return Err(err(line_no, "`element` needs a name and a count".into()));
                };
                let count: usize = count.parse().map_err(|_| {
                    err(
                        line_no,
                        format!("element `{name}` has a bad count {count:?}"),
                    )
                })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            "property" => {
                let Some(el) = elements.last_mut() else {
                    return Err(err(line_no, "`property` before any `element`".into()));
                };
                let ty = words.next().unwrap_or("");
                let prop = if ty == "list" {
                    let (Some(c), Some(i), Some(name)) = (words.next(), words.next(), words.next())
                    else {
                        return Err(err(
                            line_no,
                            "`property list` needs a count type, an item type and a name".into(),
                        ));
                    };
                    let count = Scalar::parse(c)
                        .ok_or_else(|| err(line_no, format!("unknown type {c:?}")))?;
                    let item = Scalar::parse(i)
                        .ok_or_else(|| err(line_no, format!("unknown type {i:?}")))?;
                    if count.is_float() {
                        return Err(err(
                            line_no,
                            format!("list count type {c:?} must be an integer type"),
                        ));
                    }
                    Property {
                        name: name.to_string(),
                        kind: PropKind::List { count, item },
                    }
                } else {
                    let Some(name) = words.next() else {
                        return Err(err(line_no, "`property` needs a type and a name".into()));
                    };
                    let s = Scalar::parse(ty)
                        .ok_or_else(|| err(line_no, format!("unknown type {ty:?}")))?;
                    Property {
                        name: name.to_string(),
                        kind: PropKind::Scalar(s),
                    }
                };
                el.props.push(prop);
            }
            "end_header" => break,
            other => return Err(err(line_no, format!("unknown header keyword {other:?}"))),
        }
    }
    let format = format.ok_or_else(|| err(line_no, "header has no `format` line".into()))?;
    Ok(Header {
        format,
        elements,
        body_start: pos.min(bytes.len()),
        body_line: line_no + 1,
    })
}
