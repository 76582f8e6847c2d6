//! Writing PLY: binary little-endian point clouds and meshes (atomically), and ascii for tests
//! and for reading by eye.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use super::PlyData;
use crate::error::WriteError;
use crate::io::atomic::write_atomic;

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
