//! PLY point clouds and triangle meshes.
//!
//! Reads `ascii`, `binary_little_endian` and `binary_big_endian` files with any scalar type for the
//! vertex properties (x/y/z required; normals `nx/ny/nz`, colours `red/green/blue` and a confidence
//! (`confidence`, `quality` or `scalar_confidence`) optional) and an optional `face` element whose
//! index list is called `vertex_indices` or `vertex_index` (any count/index type; polygons are fan
//! triangulated). Unknown elements and properties are read past and reported at debug level.
//! Vertices with a non-finite coordinate are dropped and counted, with the faces that used them.
//!
//! Writes binary little-endian point clouds and meshes (atomically). Coordinates are passed through
//! unchanged: units are the caller's business (the calibration says what the scanner writes).
//!
//! Why not ply-rs (the design's PLY crate): measured side by side with criterion on the 10k-point
//! binary scan of `benches/io.rs` (positions and normals, file read included, 2 cores), this reader
//! takes 538 µs (median) and ply-rs 0.1.3 with typed `PropertyAccess` elements 1.61 ms, 3.0×
//! slower — it allocates a `String` key per property per vertex. On malformed files it returns
//! errors without panicking, but they name no element or position for binary bodies ("failed to
//! fill whole buffer"). The comparison lives in `tools/ply_rs_comparison/` (run it with
//! `CARGO_TARGET_DIR=../../target cargo bench` there), so ply-rs is no dependency of complete4d.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use crate::error::{PlyError, WriteError};
use crate::io::atomic::write_atomic;

/// Geometry read from or written to a PLY file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyData {
    /// Vertex positions.
    pub points: Vec<[f32; 3]>,
    /// Per-vertex normals, when the file has `nx/ny/nz`.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Per-vertex colours (0–255), when the file has `red/green/blue`.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Per-vertex confidence, when the file has one.
    pub confidence: Option<Vec<f32>>,
    /// Triangles (indices into `points`); empty for point clouds.
    pub faces: Vec<[u32; 3]>,
}

/// What a read had to skip or change.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PlyReadReport {
    /// `ascii`, `binary_little_endian` or `binary_big_endian`.
    pub format: String,
    /// Vertices dropped because a coordinate was NaN or infinite.
    pub dropped_nonfinite: usize,
    /// Faces dropped because they used a dropped vertex or had fewer than 3 corners.
    pub dropped_faces: usize,
    /// Polygons with more than 3 corners that were fan-triangulated.
    pub triangulated_polygons: usize,
    /// Elements and properties that were read past (`element.property` or `element`).
    pub skipped: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    BinLe,
    BinBe,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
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
    fn parse(name: &str) -> Option<Scalar> {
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

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug, Clone)]
enum PropKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: PropKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    body_start: usize,
    /// Line number (1-based) of the first body line, for ascii errors.
    body_line: usize,
}

fn parse_header(bytes: &[u8], path: &Path) -> Result<Header, PlyError> {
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

/// Reads values from the body, binary or ascii.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    format: Format,
    line: usize,
}

impl Body<'_> {
    fn read(&mut self, ty: Scalar) -> Result<f64, String> {
        match self.format {
            Format::Ascii => self.read_ascii(ty),
            Format::BinLe | Format::BinBe => self.read_binary(ty),
        }
    }

    fn read_binary(&mut self, ty: Scalar) -> Result<f64, String> {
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

    fn read_ascii(&mut self, ty: Scalar) -> Result<f64, String> {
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

    fn place(&self, element: &str, index: usize) -> String {
        match self.format {
            Format::Ascii => format!("line {}: {element} {index}", self.line),
            _ => format!("byte {}: {element} {index}", self.pos),
        }
    }
}

fn parse_ascii_float(tok: &str) -> Option<f64> {
    match tok.to_ascii_lowercase().as_str() {
        "nan" | "-nan" | "+nan" => Some(f64::NAN),
        "inf" | "+inf" | "infinity" => Some(f64::INFINITY),
        "-inf" | "-infinity" => Some(f64::NEG_INFINITY),
        _ => tok.parse().ok(),
    }
}

/// Which vertex property feeds which output slot.
#[derive(Clone, Copy)]
enum Slot {
    Pos(usize),
    Normal(usize),
    Color(usize, bool),
    Confidence,
    Skip,
}

/// Reads a PLY file.
///
/// # Errors
/// [`PlyError`] naming the file and the header line or body element where the file is wrong.
pub fn read_ply(path: &Path) -> Result<(PlyData, PlyReadReport), PlyError> {
    let bytes = std::fs::read(path).map_err(|e| PlyError::io(path, e))?;
    parse_ply(&bytes, path)
}

/// Parses PLY bytes; `path` is used in messages only.
///
/// # Errors
/// As [`read_ply`].
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<(PlyData, PlyReadReport), PlyError> {
    let header = parse_header(bytes, path)?;
    let mut report = PlyReadReport {
        format: match header.format {
            Format::Ascii => "ascii",
            Format::BinLe => "binary_little_endian",
            Format::BinBe => "binary_big_endian",
        }
        .to_string(),
        ..Default::default()
    };
    let mut body = Body {
        bytes,
        pos: header.body_start,
        format: header.format,
        line: header.body_line,
    };
    let remaining = bytes.len().saturating_sub(header.body_start);
    let mut data = PlyData::default();
    let mut raw_points: Vec<[f64; 3]> = Vec::new();
    let mut raw_faces: Vec<Vec<i64>> = Vec::new();
    let mut saw_vertex = false;
    for el in &header.elements {
        // A sanity bound: every element instance takes at least one byte (binary) or one token.
        let min_size: usize = match header.format {
            Format::Ascii => 2,
            _ => el
                .props
                .iter()
                .map(|p| match p.kind {
                    PropKind::Scalar(s) => s.size(),
                    PropKind::List { count, .. } => count.size(),
                })
                .sum(),
        };
        if el.props.is_empty() && el.count > 0 {
            return Err(PlyError::format(
                path,
                format!("element `{}`", el.name),
                "has instances but no properties",
            ));
        }
        if el.count.saturating_mul(min_size.max(1)) > remaining {
            return Err(PlyError::format(
                path,
                format!("element `{}`", el.name),
                format!(
                    "header declares {} instances but the file is too short to hold them",
                    el.count
                ),
            ));
        }
        match el.name.as_str() {
            "vertex" if !saw_vertex => {
                saw_vertex = true;
                read_vertices(el, &mut body, path, &mut data, &mut raw_points, &mut report)?;
            }
            "face" if raw_faces.is_empty() => {
                read_faces(el, &mut body, path, &mut raw_faces, &mut report)?;
            }
            _ => {
                tracing::debug!(
                    "{}: skipping element `{}` ({} instances)",
                    path.display(),
                    el.name,
                    el.count
                );
                report.skipped.push(el.name.clone());
                for i in 0..el.count {
                    for p in &el.props {
                        skip_property(&mut body, p)
                            .map_err(|m| PlyError::format(path, body.place(&el.name, i), m))?;
                    }
                }
            }
        }
    }
    if !saw_vertex {
        return Err(PlyError::format(path, "header", "no `vertex` element"));
    }
    // Drop non-finite vertices, remapping faces.
    let mut remap: Vec<u32> = Vec::with_capacity(raw_points.len());
    let keep: Vec<bool> = raw_points
        .iter()
        .map(|p| p.iter().all(|c| (*c as f32).is_finite()))
        .collect();
    let mut next = 0u32;
    for &k in &keep {
        remap.push(if k { next } else { u32::MAX });
        if k {
            next += 1;
        }
    }
    report.dropped_nonfinite = keep.iter().filter(|k| !**k).count();
    data.points = raw_points
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    if report.dropped_nonfinite > 0 {
        if let Some(n) = data.normals.as_mut() {
            retain_mask(n, &keep);
        }
        if let Some(c) = data.colors.as_mut() {
            retain_mask(c, &keep);
        }
        if let Some(c) = data.confidence.as_mut() {
            retain_mask(c, &keep);
        }
    }
    let num_raw = raw_points.len() as i64;
    for (fi, poly) in raw_faces.iter().enumerate() {
        if let Some(&bad) = poly.iter().find(|&&i| i < 0 || i >= num_raw) {
            return Err(PlyError::format(
                path,
                format!("face {fi}"),
                format!("vertex index {bad} is out of range (the file has {num_raw} vertices)"),
            ));
        }
        if poly.len() < 3 {
            report.dropped_faces += 1;
            continue;
        }
        let mapped: Vec<u32> = poly.iter().map(|&i| remap[i as usize]).collect();
        if mapped.contains(&u32::MAX) {
            report.dropped_faces += 1;
            continue;
        }
        if mapped.len() > 3 {
            report.triangulated_polygons += 1;
        }
        for k in 1..mapped.len() - 1 {
            data.faces.push([mapped[0], mapped[k], mapped[k + 1]]);
        }
    }
    if report.dropped_nonfinite > 0 {
        tracing::debug!(
            "{}: dropped {} non-finite vertices",
            path.display(),
            report.dropped_nonfinite
        );
    }
    Ok((data, report))
}

fn retain_mask<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut i = 0;
    v.retain(|_| {
        let k = keep.get(i).copied().unwrap_or(false);
        i += 1;
        k
    });
}

fn skip_property(body: &mut Body, p: &Property) -> Result<(), String> {
    match p.kind {
        PropKind::Scalar(s) => {
            body.read(s)?;
        }
        PropKind::List { count, item } => {
            let n = list_count(body.read(count)?)?;
            for _ in 0..n {
                body.read(item)?;
            }
        }
    }
    Ok(())
}

fn list_count(v: f64) -> Result<usize, String> {
    if !(0.0..=1_000_000.0).contains(&v) || v.fract() != 0.0 {
        return Err(format!("bad list length {v}"));
    }
    Ok(v as usize)
}

fn read_vertices(
    el: &Element,
    body: &mut Body,
    path: &Path,
    data: &mut PlyData,
    raw_points: &mut Vec<[f64; 3]>,
    report: &mut PlyReadReport,
) -> Result<(), PlyError> {
    let mut slots = Vec::with_capacity(el.props.len());
    let mut have = [false; 3];
    let mut have_n = [false; 3];
    let mut have_c = [false; 3];
    let mut have_conf = false;
    for p in &el.props {
        let slot = match (&p.kind, p.name.as_str()) {
            (PropKind::Scalar(_), "x") => Slot::Pos(0),
            (PropKind::Scalar(_), "y") => Slot::Pos(1),
            (PropKind::Scalar(_), "z") => Slot::Pos(2),
            (PropKind::Scalar(_), "nx") => Slot::Normal(0),
            (PropKind::Scalar(_), "ny") => Slot::Normal(1),
            (PropKind::Scalar(_), "nz") => Slot::Normal(2),
            (PropKind::Scalar(s), "red" | "r" | "diffuse_red") => Slot::Color(0, s.is_float()),
            (PropKind::Scalar(s), "green" | "g" | "diffuse_green") => Slot::Color(1, s.is_float()),
            (PropKind::Scalar(s), "blue" | "b" | "diffuse_blue") => Slot::Color(2, s.is_float()),
            (PropKind::Scalar(_), "confidence" | "quality" | "scalar_confidence") if !have_conf => {
                Slot::Confidence
            }
            _ => {
                tracing::debug!("{}: skipping vertex property `{}`", path.display(), p.name);
                report.skipped.push(format!("vertex.{}", p.name));
                Slot::Skip
            }
        };
        match slot {
            Slot::Pos(i) => have[i] = true,
            Slot::Normal(i) => have_n[i] = true,
            Slot::Color(i, _) => have_c[i] = true,
            Slot::Confidence => have_conf = true,
            Slot::Skip => {}
        }
        slots.push(slot);
    }
    if have != [true; 3] {
        return Err(PlyError::format(
            path,
            "element `vertex`",
            "needs scalar properties x, y and z",
        ));
    }
    let want_n = have_n == [true; 3];
    let want_c = have_c == [true; 3];
    raw_points.reserve(el.count);
    let mut normals = Vec::with_capacity(if want_n { el.count } else { 0 });
    let mut colors = Vec::with_capacity(if want_c { el.count } else { 0 });
    let mut conf = Vec::with_capacity(if have_conf { el.count } else { 0 });
    for i in 0..el.count {
        let mut p = [0f64; 3];
        let mut n = [0f32; 3];
        let mut c = [0u8; 3];
        let mut q = 0f32;
        for (prop, slot) in el.props.iter().zip(&slots) {
            let place = |body: &Body| body.place("vertex", i);
            match (&prop.kind, *slot) {
                (PropKind::Scalar(s), slot) => {
                    let v = body
                        .read(*s)
                        .map_err(|m| PlyError::format(path, place(body), m))?;
                    match slot {
                        Slot::Pos(k) => p[k] = v,
                        Slot::Normal(k) => n[k] = v as f32,
                        Slot::Color(k, is_float) => {
                            let v = if is_float { v * 255.0 } else { v };
                            c[k] = v.round().clamp(0.0, 255.0) as u8;
                        }
                        Slot::Confidence => q = v as f32,
                        Slot::Skip => {}
                    }
                }
                (PropKind::List { .. }, _) => {
                    skip_property(body, prop)
                        .map_err(|m| PlyError::format(path, place(body), m))?;
                }
            }
        }
        raw_points.push(p);
        if want_n {
            normals.push(n);
        }
        if want_c {
            colors.push(c);
        }
        if have_conf {
            conf.push(q);
        }
    }
    data.normals = want_n.then_some(normals);
    data.colors = want_c.then_some(colors);
    data.confidence = have_conf.then_some(conf);
    Ok(())
}

fn read_faces(
    el: &Element,
    body: &mut Body,
    path: &Path,
    faces: &mut Vec<Vec<i64>>,
    report: &mut PlyReadReport,
) -> Result<(), PlyError> {
    let index_prop = el.props.iter().position(|p| {
        matches!(p.kind, PropKind::List { .. })
            && (p.name == "vertex_indices" || p.name == "vertex_index")
    });
    if index_prop.is_none() {
        report.skipped.push("face".into());
    }
    for p in el
        .props
        .iter()
        .enumerate()
        .filter(|(i, _)| Some(*i) != index_prop)
    {
        report.skipped.push(format!("face.{}", p.1.name));
    }
    faces.reserve(if index_prop.is_some() { el.count } else { 0 });
    for i in 0..el.count {
        for (pi, p) in el.props.iter().enumerate() {
            let place = |body: &Body| body.place("face", i);
            if Some(pi) == index_prop {
                let PropKind::List { count, item } = p.kind else {
                    continue;
                };
                let n = body
                    .read(count)
                    .and_then(list_count)
                    .map_err(|m| PlyError::format(path, place(body), m))?;
                // Every index takes at least one byte: a count beyond the bytes left is caught
                // by the reads below without allocating for it.
                let mut poly = Vec::with_capacity(n.min(body.bytes.len().saturating_sub(body.pos)));
                for _ in 0..n {
                    let v = body
                        .read(item)
                        .map_err(|m| PlyError::format(path, place(body), m))?;
                    if v.fract() != 0.0 || !v.is_finite() {
                        return Err(PlyError::format(
                            path,
                            place(body),
                            format!("vertex index {v} is not an integer"),
                        ));
                    }
                    poly.push(v as i64);
                }
                faces.push(poly);
            } else {
                skip_property(body, p).map_err(|m| PlyError::format(path, place(body), m))?;
            }
        }
    }
    Ok(())
}

/// Encodes `data` as binary little-endian PLY bytes.
pub fn encode_ply(data: &PlyData) -> Vec<u8> {
    let n = data.points.len();
    let mut header =
        String::from("ply\nformat binary_little_endian 1.0\ncomment written by complete4d\n");
    let _ = writeln!(header, "element vertex {n}");
    header.push_str("property float x\nproperty float y\nproperty float z\n");
    let normals = data.normals.as_ref().filter(|v| v.len() == n);
    let colors = data.colors.as_ref().filter(|v| v.len() == n);
    let conf = data.confidence.as_ref().filter(|v| v.len() == n);
    if normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if conf.is_some() {
        header.push_str("property float confidence\n");
    }
    if !data.faces.is_empty() {
        let _ = writeln!(header, "element face {}", data.faces.len());
        header.push_str("property list uchar int vertex_indices\n");
    }
    header.push_str("end_header\n");
    let per_vertex =
        12 + normals.map_or(0, |_| 12) + colors.map_or(0, |_| 3) + conf.map_or(0, |_| 4);
    let mut out = Vec::with_capacity(header.len() + n * per_vertex + data.faces.len() * 13);
    out.extend_from_slice(header.as_bytes());
    for i in 0..n {
        for c in data.points[i] {
            out.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(nv) = normals {
            for c in nv[i] {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        if let Some(cv) = colors {
            out.extend_from_slice(&cv[i]);
        }
        if let Some(q) = conf {
            out.extend_from_slice(&q[i].to_le_bytes());
        }
    }
    for f in &data.faces {
        out.push(3);
        for &i in f {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

/// Writes `data` as a binary little-endian PLY file, atomically.
///
/// # Errors
/// [`WriteError`] when the file cannot be written.
pub fn write_ply(path: &Path, data: &PlyData) -> Result<(), WriteError> {
    let bytes = encode_ply(data);
    write_atomic(path, |w| w.write_all(&bytes))
}

/// Writes a triangle mesh (positions + faces) as binary little-endian PLY.
///
/// # Errors
/// [`WriteError`] when the file cannot be written.
pub fn write_mesh(path: &Path, verts: &[[f32; 3]], faces: &[[u32; 3]]) -> Result<(), WriteError> {
    write_ply(
        path,
        &PlyData {
            points: verts.to_vec(),
            faces: faces.to_vec(),
            ..Default::default()
        },
    )
}

/// Encodes `data` as an ascii PLY (for tests and for users who want to read a file by eye).
pub fn encode_ply_ascii(data: &PlyData) -> Vec<u8> {
    let n = data.points.len();
    let mut s = String::from("ply\nformat ascii 1.0\n");
    let _ = writeln!(s, "element vertex {n}");
    s.push_str("property float x\nproperty float y\nproperty float z\n");
    let normals = data.normals.as_ref().filter(|v| v.len() == n);
    let colors = data.colors.as_ref().filter(|v| v.len() == n);
    let conf = data.confidence.as_ref().filter(|v| v.len() == n);
    if normals.is_some() {
        s.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if colors.is_some() {
        s.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if conf.is_some() {
        s.push_str("property float confidence\n");
    }
    if !data.faces.is_empty() {
        let _ = writeln!(s, "element face {}", data.faces.len());
        s.push_str("property list uchar int vertex_indices\n");
    }
    s.push_str("end_header\n");
    for i in 0..n {
        let p = data.points[i];
        let _ = write!(s, "{} {} {}", p[0], p[1], p[2]);
        if let Some(nv) = normals {
            let _ = write!(s, " {} {} {}", nv[i][0], nv[i][1], nv[i][2]);
        }
        if let Some(cv) = colors {
            let _ = write!(s, " {} {} {}", cv[i][0], cv[i][1], cv[i][2]);
        }
        if let Some(q) = conf {
            let _ = write!(s, " {}", q[i]);
        }
        s.push('\n');
    }
    for f in &data.faces {
        let _ = writeln!(s, "3 {} {} {}", f[0], f[1], f[2]);
    }
    s.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(with_faces: bool) -> PlyData {
        PlyData {
            points: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.5, -0.25],
                [0.0, 1.0, 2.0],
                [1.5, 1.5, 1.5],
            ],
            normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
            colors: Some(vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 20, 30]]),
            confidence: Some(vec![0.5, 1.0, 0.25, 0.0]),
            faces: if with_faces {
                vec![[0, 1, 2], [1, 3, 2]]
            } else {
                vec![]
            },
        }
    }

    fn to_be(le: &[u8]) -> Vec<u8> {
        // Re-encode a little-endian file as big-endian by parsing and writing each value swapped.
        let (d, _) = parse_ply(le, Path::new("x")).unwrap();
        let text = encode_ply(&d);
        let hdr_end = text.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let header = String::from_utf8(text[..hdr_end].to_vec())
            .unwrap()
            .replace("binary_little_endian", "binary_big_endian");
        let mut bytes = header.into_bytes();
        for i in 0..d.points.len() {
            for c in d.points[i] {
                bytes.extend_from_slice(&c.to_be_bytes());
            }
            for c in d.normals.as_ref().unwrap()[i] {
                bytes.extend_from_slice(&c.to_be_bytes());
            }
            bytes.extend_from_slice(&d.colors.as_ref().unwrap()[i]);
            bytes.extend_from_slice(&d.confidence.as_ref().unwrap()[i].to_be_bytes());
        }
        for f in &d.faces {
            bytes.push(3);
            for &i in f {
                bytes.extend_from_slice(&(i as i32).to_be_bytes());
            }
        }
        bytes
    }

    #[test]
    fn round_trip_all_formats() {
        for with_faces in [false, true] {
            let d = sample(with_faces);
            let le = encode_ply(&d);
            let ascii = encode_ply_ascii(&d);
            let be = to_be(&le);
            for (name, bytes) in [("le", &le), ("ascii", &ascii), ("be", &be)] {
                let (back, rep) = parse_ply(bytes, Path::new(name)).unwrap();
                assert_eq!(back, d, "{name} faces={with_faces}");
                assert_eq!(rep.dropped_nonfinite, 0);
            }
        }
    }

    #[test]
    fn doubles_lists_and_unknown_properties() {
        let text = "ply\r\nformat ascii 1.0\r\ncomment x\r\nelement vertex 4\r\nproperty double x\r\nproperty double y\r\n\
            property double z\r\nproperty int tag\r\nelement face 1\r\nproperty uchar flags\r\n\
            property list ushort uint vertex_index\r\nelement edge 1\r\nproperty int a\r\nproperty int b\r\nend_header\r\n\
            0 0 0 7\r\n1 0 0 7\r\n1 1 0 7\r\nnan 1 0 7\r\n9 4 0 1 2 3\r\n0 1\r\n";
        let (d, rep) = parse_ply(text.as_bytes(), Path::new("q.ply")).unwrap();
        assert_eq!(d.points.len(), 3);
        assert_eq!(rep.dropped_nonfinite, 1);
        assert_eq!(rep.dropped_faces, 1, "the quad used the NaN vertex");
        assert!(rep.skipped.contains(&"vertex.tag".to_string()));
        assert!(rep.skipped.contains(&"edge".to_string()));
        let ok = text.replace("nan 1 0 7", "0 1 0 7");
        let (d, rep) = parse_ply(ok.as_bytes(), Path::new("q.ply")).unwrap();
        assert_eq!(rep.triangulated_polygons, 1);
        assert_eq!(d.faces, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn errors_name_the_place() {
        let e = parse_ply(
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n2\n",
            Path::new("a.ply"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("a.ply") && e.contains("x, y and z"), "{e}");
        let e = parse_ply(
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 oops\n",
            Path::new("b.ply"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("b.ply: line 9: vertex 1") && e.contains("oops"),
            "{e}"
        );
        let e = parse_ply(b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\nproperty float y\nproperty float z\nend_header\n", Path::new("c.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("too short"), "{e}");
        let e = parse_ply(
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 1 2\n",
            Path::new("d.ply"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("face 0") && e.contains("out of range"), "{e}");
        assert!(parse_ply(b"", Path::new("e.ply")).is_err());
        assert!(parse_ply(b"ply\nformat ascii 1.0\n", Path::new("e.ply")).is_err());
    }

    #[test]
    fn write_then_read_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.ply");
        write_mesh(
            &p,
            &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            &[[0, 1, 2]],
        )
        .unwrap();
        let (d, _) = read_ply(&p).unwrap();
        assert_eq!(d.faces, vec![[0, 1, 2]]);
        assert_eq!(d.points[1], [1.0, 0.0, 0.0]);
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config {
            cases: 1024,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x00c4_d0c4),
            failure_persistence: None,
            ..Default::default()
        })]
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..2000)) {
            let _ = parse_ply(&bytes, Path::new("r.ply"));
        }

        #[test]
        fn random_body_after_valid_header_never_panics(
            fmt in 0usize..3,
            body in proptest::collection::vec(proptest::num::u8::ANY, 0..600),
        ) {
            let f = ["ascii", "binary_little_endian", "binary_big_endian"][fmt];
            let mut bytes = format!(
                "ply\nformat {f} 1.0\nelement vertex 5\nproperty float x\nproperty double y\nproperty uchar z\n\
                 element face 3\nproperty list uchar int vertex_indices\nend_header\n"
            ).into_bytes();
            bytes.extend(body);
            let _ = parse_ply(&bytes, Path::new("r.ply"));
        }
    }
}
