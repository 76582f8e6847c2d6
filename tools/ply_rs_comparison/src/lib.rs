//! A PLY point-cloud reader on ply-rs with typed elements (no map per vertex).

use std::io::BufRead;

use ply_rs::parser::Parser;
use ply_rs::ply::{Property, PropertyAccess};

/// One vertex: position and normal.
#[derive(Debug, Default, Clone, Copy)]
pub struct Vertex {
    /// Position.
    pub p: [f32; 3],
    /// Normal.
    pub n: [f32; 3],
}

fn as_f32(p: &Property) -> Option<f32> {
    Some(match *p {
        Property::Float(x) => x,
        Property::Double(x) => x as f32,
        Property::Char(x) => x as f32,
        Property::UChar(x) => x as f32,
        Property::Short(x) => x as f32,
        Property::UShort(x) => x as f32,
        Property::Int(x) => x as f32,
        Property::UInt(x) => x as f32,
        _ => return None,
    })
}

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Self::default()
    }

    fn set_property(&mut self, key: String, property: Property) {
        let Some(v) = as_f32(&property) else { return };
        match key.as_str() {
            "x" => self.p[0] = v,
            "y" => self.p[1] = v,
            "z" => self.p[2] = v,
            "nx" => self.n[0] = v,
            "ny" => self.n[1] = v,
            "nz" => self.n[2] = v,
            _ => {}
        }
    }
}

/// Reads the vertex element of a PLY stream.
///
/// # Errors
/// ply-rs's own errors.
pub fn read_vertices<R: BufRead>(r: &mut R) -> std::io::Result<Vec<Vertex>> {
    let parser = Parser::<Vertex>::new();
    let header = parser.read_header(r)?;
    let mut out = Vec::new();
    for (name, el) in &header.elements {
        let v = parser.read_payload_for_element(r, el, &header)?;
        if name == "vertex" {
            out = v;
        }
    }
    Ok(out)
}
