//! `complete4d body`: write a body mesh (rest or posed), its joints and optionally its markers.
//!
//! Poses are JSON: `{"translation_m": [x, y, z], "axis_angle": {"left_knee": [rx, ry, rz], …},
//! "matrix": {"head": [[…], […], […]]}}` with local rotations in the rest-pose world axes
//! (radians; joints not named stay at rest).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::body::markers::MarkerSet;
use crate::body::model::{
    BodyModel, JOINT_NAMES, NUM_BETAS, PARENTS, Pose, joint_index, stature_m,
};
use crate::body::phenotype::Phenotype;
use crate::body::rotation::matrix_from_axis_angle;
use crate::body::truth::TruthModel;
use crate::error::{ConfigError, Error};
use crate::io::atomic::write_bytes_atomic;
use crate::io::ply::write_mesh;
use crate::math::{Mat3, Vec3};

/// Which body to make.
#[derive(Debug, Clone)]
pub enum Shape {
    /// Shape coefficients of the fitting model.
    Beta([f32; NUM_BETAS]),
    /// Phenotype sliders, through the fitting model's exact phenotype → β map, or exactly
    /// through the truth model.
    Phenotype {
        /// The sliders.
        phenotype: Phenotype,
        /// Use Anny's exact shape model instead of the 8-dim fitting space.
        exact: bool,
    },
}

/// What `complete4d body` does.
#[derive(Debug, Clone)]
pub struct BodyJob {
    /// The shape.
    pub shape: Shape,
    /// A pose JSON file (rest pose when absent).
    pub pose: Option<PathBuf>,
    /// A marker set to place (name or path).
    pub markers: Option<String>,
    /// Output mesh (PLY).
    pub out: PathBuf,
    /// Output joints (and markers) JSON.
    pub joints_out: Option<PathBuf>,
}

/// What was written.
#[derive(Debug, Clone, Serialize)]
pub struct BodySummary {
    /// Rest-pose standing height (m).
    pub stature_m: f32,
    /// β used (the fitting model's; for `exact` the β the phenotype maps to).
    pub beta: [f32; NUM_BETAS],
    /// Number of vertices written.
    pub vertices: usize,
    /// Markers placed.
    pub markers: usize,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseJson {
    #[serde(default)]
    translation_m: Option<[f32; 3]>,
    #[serde(default)]
    axis_angle: BTreeMap<String, [f32; 3]>,
    #[serde(default)]
    matrix: BTreeMap<String, [[f32; 3]; 3]>,
}

/// Reads a pose file.
///
/// # Errors
/// [`ConfigError`] naming the file and the joint or field that is wrong.
pub fn read_pose(path: &Path) -> Result<Pose, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::io(path, e))?;
    let raw: PoseJson = serde_json::from_str(&text)
        .map_err(|e| ConfigError::format(path, format!("line {}", e.line()), e.to_string()))?;
    let mut pose = Pose::default();
    if let Some(t) = raw.translation_m {
        if t.iter().any(|c| !c.is_finite()) {
            return Err(ConfigError::format(path, "translation_m", "must be finite"));
        }
        pose.translation = Vec3::from(t);
    }
    let index = |name: &str, field: &str| {
        joint_index(name).ok_or_else(|| {
            ConfigError::format(
                path,
                format!("{field}.{name}"),
                format!("unknown joint (joints: {})", JOINT_NAMES.join(", ")),
            )
        })
    };
    for (name, aa) in &raw.axis_angle {
        let j = index(name, "axis_angle")?;
        if aa.iter().any(|c| !c.is_finite()) {
            return Err(ConfigError::format(
                path,
                format!("axis_angle.{name}"),
                "must be finite",
            ));
        }
        pose.rotations[j] = matrix_from_axis_angle(&Vec3::from(*aa));
    }
    for (name, m) in &raw.matrix {
        let j = index(name, "matrix")?;
        if raw.axis_angle.contains_key(name) {
            return Err(ConfigError::format(
                path,
                format!("matrix.{name}"),
                "also given as axis_angle",
            ));
        }
        let r = Mat3::from_fn(|a, b| m[a][b]);
        let err = (r.transpose() * r - Mat3::identity()).abs().max();
        if !(err < 1e-3 && r.determinant() > 0.0) {
            return Err(ConfigError::format(
                path,
                format!("matrix.{name}"),
                "not a rotation matrix",
            ));
        }
        pose.rotations[j] = r;
    }
    Ok(pose)
}

/// Runs the job.
///
/// # Errors
/// Bad pose or marker files; write failures.
pub fn run(job: &BodyJob) -> Result<BodySummary, Error> {
    if job.markers.is_some() && job.joints_out.is_none() {
        return Err(Error::Usage(
            "marker positions need a joints output file to be written to".into(),
        ));
    }
    let model = BodyModel::shipped()?;
    let markers = match &job.markers {
        Some(name) => Some(MarkerSet::resolve(
            name,
            Path::new("."),
            model.num_vertices(),
        )?),
        None => None,
    };
    let pose = match &job.pose {
        Some(p) => read_pose(p)?,
        None => Pose::default(),
    };
    let (beta, rest, rest_joints, weights) = match &job.shape {
        Shape::Beta(b) => {
            let (v, j) = model.rest(b);
            (*b, v, j, model.weights.clone())
        }
        Shape::Phenotype {
            phenotype,
            exact: false,
        } => {
            let b = model.beta_of_phenotype(phenotype);
            let (v, j) = model.rest(&b);
            (b, v, j, model.weights.clone())
        }
        Shape::Phenotype {
            phenotype,
            exact: true,
        } => {
            let truth = TruthModel::shipped()?;
            let (v, j) = truth.rest(phenotype);
            (
                model.beta_of_phenotype(phenotype),
                v,
                j,
                truth.weights.clone(),
            )
        }
    };
    let skel = crate::body::model::forward_kinematics(&rest_joints, &pose);
    let posed = crate::body::model::skin(&rest, &weights, &skel);
    write_mesh(&job.out, &posed, &model.faces)?;
    let marker_pos = markers
        .as_ref()
        .map(|s| s.posed_positions(&rest, &weights, &skel));
    if let Some(jp) = &job.joints_out {
        let joints: Vec<serde_json::Value> = (0..JOINT_NAMES.len())
            .map(|i| {
                let p = skel.joints[i];
                serde_json::json!({
                    "name": JOINT_NAMES[i],
                    "parent": PARENTS[i].map(|p| JOINT_NAMES[p]),
                    "position_m": [p.x, p.y, p.z],
                })
            })
            .collect();
        let mut doc = serde_json::json!({ "units": "m", "joints": joints, "beta": beta, "stature_m": stature_m(&rest) });
        if let (Some(set), Some(pos)) = (&markers, &marker_pos) {
            doc["marker_set"] = serde_json::json!(set.name);
            doc["markers"] = set
                .markers
                .iter()
                .zip(pos)
                .map(|(m, p)| serde_json::json!({"label": m.label, "position_m": p}))
                .collect();
        }
        let text = crate::error::to_json_pretty(&doc, "joints JSON")?;
        write_bytes_atomic(jp, text.as_bytes())?;
    }
    Ok(BodySummary {
        stature_m: stature_m(&rest),
        beta,
        vertices: posed.len(),
        markers: marker_pos.map_or(0, |m| m.len()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_files_are_checked() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("pose.json");
        std::fs::write(
            &p,
            r#"{"translation_m": [0, 0, 1], "axis_angle": {"left_knee": [1.0, 0, 0]}}"#,
        )
        .unwrap();
        let pose = read_pose(&p).unwrap();
        assert!(
            (pose.rotations[4] - matrix_from_axis_angle(&Vec3::new(1.0, 0.0, 0.0)))
                .abs()
                .max()
                < 1e-6
        );
        for (text, needle) in [
            (
                r#"{"axis_angle": {"left_kne": [1, 0, 0]}}"#,
                "axis_angle.left_kne",
            ),
            (
                r#"{"matrix": {"head": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}}"#,
                "not a rotation",
            ),
            (r#"{"rotations": {}}"#, "rotations"),
            (r#"{"axis_angle": {"head": [1, 0]}}"#, "line 1"),
        ] {
            std::fs::write(&p, text).unwrap();
            let e = read_pose(&p).unwrap_err().to_string();
            assert!(
                e.contains("pose.json") && e.contains(needle),
                "{text} -> {e}"
            );
        }
    }
}
