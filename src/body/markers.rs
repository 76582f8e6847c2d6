//! Marker sets on the body: each marker is a surface point (three vertices and barycentric weights
//! of a triangle) moved `offset_m` along the surface normal (marker radius + base, or a wand).
//!
//! A marker is skinned as a virtual vertex: its rest position (the surface point plus the offset
//! along the rest normal) is moved by the barycentric blend of its triangle's skin weights. For a
//! locally rigid surface this equals the posed surface point plus the offset along the posed normal.
//! Shipped sets live in models/body/markers/ (`qualisys16`, `plugin_gait`, `helen_hayes`,
//! `biogesta17`); a path to a TOML file in the same format selects another.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::body::model::{NUM_BETAS, NUM_JOINTS, Skeleton, SkinWeights, skin};
use crate::error::BodyError;
use crate::error::toml_msg;
use crate::math::Vec3;

/// One marker.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Marker {
    /// The label it has in C3D files.
    pub label: String,
    /// Anatomical landmark (documentation).
    #[serde(default)]
    pub landmark: String,
    /// Triangle vertices.
    pub vertices: [u32; 3],
    /// Barycentric weights (≥ 0, sum 1).
    pub weights: [f32; 3],
    /// Distance from the skin along the normal (m).
    pub offset_m: f32,
}

impl Marker {
    /// The marker's point on the skin of a mesh (`rest`) and that triangle's unit outward normal
    /// (zero for a degenerate triangle).
    pub fn skin_point(&self, rest: &[[f32; 3]]) -> (Vec3, Vec3) {
        let [a, b, c] = self.vertices.map(|v| Vec3::from(rest[v as usize]));
        let p = a * self.weights[0] + b * self.weights[1] + c * self.weights[2];
        let n = (b - a).cross(&(c - a));
        let n = if n.norm() > 0.0 {
            n.normalize()
        } else {
            Vec3::zeros()
        };
        (p, n)
    }

    /// The marker's point on a mesh (`rest`): its skin point moved `offset_m` along the normal.
    pub fn rest_position(&self, rest: &[[f32; 3]]) -> Vec3 {
        let (p, n) = self.skin_point(rest);
        p + n * self.offset_m
    }
}

/// A named marker set.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerSet {
    /// Name.
    pub name: String,
    /// What it is.
    #[serde(default)]
    pub description: String,
    /// A subject's shape, when the set is a subject calibration (`complete4d subject`): fits
    /// with this set start from it and their shape prior pulls toward it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<[f32; NUM_BETAS]>,
    /// What a subject calibration used and how well it fitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationRecord>,
    /// Markers, in file order.
    #[serde(rename = "marker")]
    pub markers: Vec<Marker>,
}

/// What a subject calibration used and its residuals.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CalibrationRecord {
    /// The segments fitted (`capture: name start-end s`).
    pub segments: Vec<String>,
    /// Placement prior weight.
    pub placement: f64,
    /// Calibration passes (each centred on the one before; files written before passes: 1).
    #[serde(default = "one_pass")]
    pub passes: usize,
    /// Mean residual per label over the segments (mm).
    pub residual_mm: std::collections::BTreeMap<String, f64>,
    /// Labels of the captures that are not in the set (not mapped, not attached: see the log).
    #[serde(default)]
    pub not_used: Vec<String>,
    /// Per label, how far the calibration moved the marker from where the set's rule (or the
    /// attachment) put it, both under the subject's shape (mm): a misplaced marker or a wand
    /// stands out. Files written before it: empty.
    #[serde(default)]
    pub moved_mm: std::collections::BTreeMap<String, f64>,
    /// Labels the first pass found far off where the set put them, calibrated with a relaxed
    /// placement prior ([`crate::subject::OUTLIER_FACTOR`]). Files written before it: empty.
    #[serde(default)]
    pub relaxed: Vec<String>,
}

fn one_pass() -> usize {
    1
}

impl MarkerSet {
    /// A set of `markers` without a subject shape.
    pub fn new(
        name: impl Into<String>,
        description: impl Into<String>,
        markers: Vec<Marker>,
    ) -> Self {
        Self {
            name: name.into(),
            description: description.into(),
            beta: None,
            calibration: None,
            markers,
        }
    }
}

const SHIPPED: [(&str, &str); 4] = [
    (
        "qualisys16",
        include_str!("../../models/body/markers/qualisys16.toml"),
    ),
    (
        "plugin_gait",
        include_str!("../../models/body/markers/plugin_gait.toml"),
    ),
    (
        "helen_hayes",
        include_str!("../../models/body/markers/helen_hayes.toml"),
    ),
    (
        "biogesta17",
        include_str!("../../models/body/markers/biogesta17.toml"),
    ),
];

/// Names of the shipped marker sets.
pub fn shipped_marker_sets() -> Vec<&'static str> {
    SHIPPED.iter().map(|(n, _)| *n).collect()
}

impl MarkerSet {
    /// A shipped set by name, or a TOML file by path (relative paths against `base`).
    ///
    /// # Errors
    /// Unknown name, unreadable or invalid file, vertices outside a mesh of `num_vertices`.
    pub fn resolve(
        name_or_path: &str,
        base: &Path,
        num_vertices: usize,
    ) -> Result<Self, BodyError> {
        if let Some((n, text)) = SHIPPED.iter().find(|(n, _)| *n == name_or_path) {
            return Self::parse(
                text,
                Path::new(&format!("models/body/markers/{n}.toml")),
                num_vertices,
            );
        }
        let path = base.join(name_or_path);
        if !path.is_file() {
            return Err(BodyError::format(
                Path::new(name_or_path),
                "",
                format!(
                    "not a shipped marker set ({}) nor a file",
                    shipped_marker_sets().join(", ")
                ),
            ));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| BodyError::io(&path, e))?;
        Self::parse(&text, &path, num_vertices)
    }

    /// Parses and validates a marker-set TOML.
    ///
    /// # Errors
    /// Syntax errors, duplicate or empty labels, bad vertices, weights or offsets.
    pub fn parse(text: &str, path: &Path, num_vertices: usize) -> Result<Self, BodyError> {
        let set: MarkerSet =
            toml::from_str(text).map_err(|e| BodyError::format(path, "", toml_msg(&e)))?;
        if set.markers.is_empty() {
            return Err(BodyError::format(path, "", "no [[marker]] entries"));
        }
        if let Some(b) = set.beta
            && let Some(k) = b.iter().position(|x| !(x.is_finite() && x.abs() <= 10.0))
        {
            return Err(BodyError::format(
                path,
                format!("beta[{k}]"),
                format!("{}: must be finite and within ±10", b[k]),
            ));
        }
        for (i, m) in set.markers.iter().enumerate() {
            let place = format!("marker {i} ({})", m.label);
            if m.label.trim().is_empty() {
                return Err(BodyError::format(path, place, "empty label"));
            }
            if set.markers[..i].iter().any(|o| o.label == m.label) {
                return Err(BodyError::format(path, place, "duplicate label"));
            }
            if let Some(v) = m.vertices.iter().find(|&&v| v as usize >= num_vertices) {
                return Err(BodyError::format(
                    path,
                    place,
                    format!("vertex {v} outside the mesh ({num_vertices} vertices)"),
                ));
            }
            let s: f32 = m.weights.iter().sum();
            if m.weights.iter().any(|w| !w.is_finite() || *w < 0.0) || (s - 1.0).abs() > 1e-3 {
                return Err(BodyError::format(
                    path,
                    place,
                    format!("weights must be ≥ 0 and sum to 1 (sum {s})"),
                ));
            }
            if !(m.offset_m.is_finite() && (-0.05..=0.3).contains(&m.offset_m)) {
                return Err(BodyError::format(
                    path,
                    place,
                    format!("offset_m {} outside [-0.05, 0.3]", m.offset_m),
                ));
            }
        }
        Ok(set)
    }

    /// The set as marker-set TOML (what [`MarkerSet::parse`] reads), after `header` (comment lines).
    ///
    /// # Errors
    /// A value TOML cannot hold (a bug).
    pub fn to_toml(&self, header: &str) -> Result<String, BodyError> {
        let body = toml::to_string(self)
            .map_err(|e| BodyError::format(Path::new(&self.name), "", e.to_string()))?;
        let mut out = String::new();
        for line in header.lines() {
            out.push_str("# ");
            out.push_str(line);
            out.push('\n');
        }
        out.push_str(&body);
        Ok(out)
    }

    /// Labels in order.
    pub fn labels(&self) -> Vec<String> {
        self.markers.iter().map(|m| m.label.clone()).collect()
    }

    /// Index of a label.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.markers.iter().position(|m| m.label == label)
    }

    /// Rest positions of the markers on a rest mesh (surface point + offset along its normal).
    pub fn rest_positions(&self, rest: &[[f32; 3]]) -> Vec<[f32; 3]> {
        self.markers
            .iter()
            .map(|m| {
                let q = m.rest_position(rest);
                [q.x, q.y, q.z]
            })
            .collect()
    }

    /// Dense skin weights of the markers (barycentric blend of their vertices' weights).
    pub fn skin_weights(&self, weights: &SkinWeights, num_vertices: usize) -> SkinWeights {
        let dense = weights.to_dense(num_vertices);
        let mut out = vec![0.0f32; self.markers.len() * NUM_JOINTS];
        for (i, m) in self.markers.iter().enumerate() {
            for (v, w) in m.vertices.iter().zip(m.weights) {
                for j in 0..NUM_JOINTS {
                    out[i * NUM_JOINTS + j] += w * dense[*v as usize * NUM_JOINTS + j];
                }
            }
        }
        SkinWeights::Dense(out)
    }

    /// Posed marker positions for a rest mesh and skeleton.
    pub fn posed_positions(
        &self,
        rest: &[[f32; 3]],
        weights: &SkinWeights,
        skel: &Skeleton,
    ) -> Vec<[f32; 3]> {
        let w = self.skin_weights(weights, rest.len());
        skin(&self.rest_positions(rest), &w, skel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyModel;

    #[test]
    fn shipped_sets_are_valid_and_outside_the_skin() {
        let m = BodyModel::shipped().unwrap();
        for name in shipped_marker_sets() {
            let s = MarkerSet::resolve(name, Path::new("."), m.num_vertices()).unwrap();
            let p = s.rest_positions(&m.v_template);
            // Offsets point outwards: the marker is farther from the body's vertical axis region than
            // its surface point for lateral markers; check the head marker points up and C7 backwards.
            if let Some(i) = s.index_of("HEAD").or(s.index_of("THEA")) {
                let top = m.v_template.iter().map(|v| v[2]).fold(f32::MIN, f32::max);
                assert!(p[i][2] > top, "{name}: head marker above the head");
            }
            if let Some(i) = s.index_of("C7") {
                let mk = &s.markers[i];
                let surf: f32 = mk
                    .vertices
                    .iter()
                    .zip(mk.weights)
                    .map(|(v, w)| w * m.v_template[*v as usize][1])
                    .sum();
                assert!(p[i][1] > surf, "{name}: C7 sits behind the skin (+Y)");
            }
        }
        assert_eq!(
            MarkerSet::resolve("plugin_gait", Path::new("."), 6933)
                .unwrap()
                .markers
                .len(),
            39
        );
        assert_eq!(
            MarkerSet::resolve("qualisys16", Path::new("."), 6933)
                .unwrap()
                .markers
                .len(),
            16
        );
    }

    #[test]
    fn invalid_sets_are_rejected() {
        let ok = "name = \"x\"\n[[marker]]\nlabel = \"A\"\nvertices = [0, 1, 2]\nweights = [0.2, 0.3, 0.5]\noffset_m = 0.01\n";
        assert!(MarkerSet::parse(ok, Path::new("s.toml"), 10).is_ok());
        for (bad, needle) in [
            (ok.replace("[0, 1, 2]", "[0, 1, 20]"), "outside the mesh"),
            (ok.replace("0.5]", "0.6]"), "sum to 1"),
            (ok.replace("0.01", "2.0"), "offset_m"),
            (
                format!(
                    "{ok}[[marker]]\nlabel = \"A\"\nvertices = [0, 1, 2]\nweights = [1, 0, 0]\noffset_m = 0.0\n"
                ),
                "duplicate",
            ),
            (ok.replace("label", "lable"), "lable"),
        ] {
            let e = MarkerSet::parse(&bad, Path::new("s.toml"), 10)
                .unwrap_err()
                .to_string();
            assert!(e.contains("s.toml") && e.contains(needle), "{e}");
        }
        assert!(
            MarkerSet::resolve("nope", Path::new("."), 10)
                .unwrap_err()
                .to_string()
                .contains("qualisys16")
        );
    }
}
