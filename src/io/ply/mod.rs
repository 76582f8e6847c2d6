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

mod body;
mod header;
mod mesh;
mod write;

use std::path::Path;

use crate::error::PlyError;
use body::Body;
use header::{Element, Format, PropKind, Property, parse_header};
use mesh::{keep_finite, triangulate};

pub use write::{encode_ply, encode_ply_ascii, write_mesh, write_ply};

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
        check_size(el, header.format, remaining, path)?;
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
    let remap = keep_finite(&raw_points, &mut data, &mut report);
    triangulate(&raw_faces, &remap, &mut data, &mut report, path)?;
    if report.dropped_nonfinite > 0 {
        tracing::debug!(
            "{}: dropped {} non-finite vertices",
            path.display(),
            report.dropped_nonfinite
        );
    }
    Ok((data, report))
}

/// An element with instances has properties, and the file can hold its instances (each takes at
/// least one byte in binary, one token in ASCII).
fn check_size(el: &Element, format: Format, remaining: usize, path: &Path) -> Result<(), PlyError> {
    let min_size: usize = match format {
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
    Ok(())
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
