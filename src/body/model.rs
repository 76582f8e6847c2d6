//! The fitting body model: a 6933-vertex mesh, an 8-dim shape space β ~ N(0, I), rest joints linear
//! in β, 22 SMPL-ordered joints and top-4 skin weights (see models/body/MODEL_CARD.md), plus the
//! plain-Rust forward kinematics and skinning used wherever no gradient is needed.

use std::path::Path;

use crate::body::phenotype::{Phenotype, PhenotypeBasis};
use crate::error::BodyError;
use crate::io::tensors::TensorFile;
use crate::math::{Mat3, Vec3};

/// Number of joints.
pub const NUM_JOINTS: usize = 22;
/// Dimension of the shape space.
pub const NUM_BETAS: usize = 8;
/// Joint names in order.
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
];
/// Parent of each joint (the root has none); parents come before children.
pub const PARENTS: [Option<usize>; NUM_JOINTS] = [
    None,
    Some(0),
    Some(0),
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(4),
    Some(5),
    Some(6),
    Some(7),
    Some(8),
    Some(9),
    Some(9),
    Some(9),
    Some(12),
    Some(13),
    Some(14),
    Some(16),
    Some(17),
    Some(18),
    Some(19),
];

/// The index of a joint by name.
pub fn joint_index(name: &str) -> Option<usize> {
    JOINT_NAMES.iter().position(|n| *n == name)
}

/// A pose: one local rotation per joint (rest-pose world axes) and a root translation (m).
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    /// Local rotation of each joint relative to its parent.
    pub rotations: [Mat3; NUM_JOINTS],
    /// Root translation added to the rest root joint (m).
    pub translation: Vec3,
}

impl Default for Pose {
    /// The rest pose.
    fn default() -> Self {
        Self {
            rotations: [Mat3::identity(); NUM_JOINTS],
            translation: Vec3::zeros(),
        }
    }
}

/// Skinning weights: top-k sparse or dense over the joints.
#[derive(Debug, Clone)]
pub enum SkinWeights {
    /// Four (joint, weight) pairs per vertex.
    Top4 {
        /// Joint indices.
        indices: Vec<[u32; 4]>,
        /// Weights (sum 1).
        weights: Vec<[f32; 4]>,
    },
    /// `V × 22` weights, row-major.
    Dense(Vec<f32>),
}

impl SkinWeights {
    /// Dense `V × 22` weights.
    pub fn to_dense(&self, num_vertices: usize) -> Vec<f32> {
        match self {
            SkinWeights::Dense(w) => w.clone(),
            SkinWeights::Top4 { indices, weights } => {
                let mut d = vec![0.0; num_vertices * NUM_JOINTS];
                for (v, (i, w)) in indices.iter().zip(weights).enumerate() {
                    for k in 0..4 {
                        d[v * NUM_JOINTS + i[k] as usize] += w[k];
                    }
                }
                d
            }
        }
    }

    /// The (joint, weight) pairs of one vertex.
    fn for_vertex(&self, v: usize, mut f: impl FnMut(usize, f32)) {
        match self {
            SkinWeights::Top4 { indices, weights } => {
                for k in 0..4 {
                    f(indices[v][k] as usize, weights[v][k]);
                }
            }
            SkinWeights::Dense(w) => {
                for j in 0..NUM_JOINTS {
                    let x = w[v * NUM_JOINTS + j];
                    if x != 0.0 {
                        f(j, x);
                    }
                }
            }
        }
    }
}

/// World rotations and joint positions of a posed skeleton, and the skinning transforms.
#[derive(Debug, Clone)]
pub struct Skeleton {
    /// World rotation of each joint.
    pub world: [Mat3; NUM_JOINTS],
    /// Posed joint positions (m).
    pub joints: [Vec3; NUM_JOINTS],
    /// Skinning transform translations `t_j − G_j J_j`.
    pub offsets: [Vec3; NUM_JOINTS],
}

/// Forward kinematics: `G_0 = L_0`, `t_0 = J_0 + transl`, `G_j = G_p L_j`, `t_j = t_p + G_p (J_j − J_p)`.
pub fn forward_kinematics(rest_joints: &[[f32; 3]], pose: &Pose) -> Skeleton {
    let j = |i: usize| Vec3::from(rest_joints[i]);
    let mut world = [Mat3::identity(); NUM_JOINTS];
    let mut joints = [Vec3::zeros(); NUM_JOINTS];
    for i in 0..NUM_JOINTS {
        match PARENTS[i] {
            None => {
                world[i] = pose.rotations[i];
                joints[i] = j(i) + pose.translation;
            }
            Some(p) => {
                world[i] = world[p] * pose.rotations[i];
                joints[i] = joints[p] + world[p] * (j(i) - j(p));
            }
        }
    }
    let offsets = std::array::from_fn(|i| joints[i] - world[i] * j(i));
    Skeleton {
        world,
        joints,
        offsets,
    }
}

/// Linear blend skinning of rest-pose points.
pub fn skin(rest: &[[f32; 3]], weights: &SkinWeights, skel: &Skeleton) -> Vec<[f32; 3]> {
    rest.iter()
        .enumerate()
        .map(|(v, p)| {
            let p = Vec3::from(*p);
            let mut r = Mat3::zeros();
            let mut t = Vec3::zeros();
            weights.for_vertex(v, |j, w| {
                r += skel.world[j] * w;
                t += skel.offsets[j] * w;
            });
            let q = r * p + t;
            [q.x, q.y, q.z]
        })
        .collect()
}

/// The fitting model.
#[derive(Debug, Clone)]
pub struct BodyModel {
    /// Mean-shape rest vertices (m).
    pub v_template: Vec<[f32; 3]>,
    /// Triangles.
    pub faces: Vec<[u32; 3]>,
    /// Shape directions `[V, 3, NUM_BETAS]`, row-major.
    pub shapedirs: Vec<f32>,
    /// Mean rest joints (m).
    pub j_template: Vec<[f32; 3]>,
    /// Joint shape directions `[22, 3, NUM_BETAS]`.
    pub j_shapedirs: Vec<f32>,
    /// Skinning weights (top-4).
    pub weights: SkinWeights,
    /// Phenotype → blend weights.
    pub basis: PhenotypeBasis,
    /// `β = w(phenotype) · phenotype_to_beta − beta_offset`, `[624, NUM_BETAS]`.
    pub phenotype_to_beta: Vec<f32>,
    /// See `phenotype_to_beta`.
    pub beta_offset: [f32; NUM_BETAS],
}

/// The fitting model shipped in models/body/, embedded in the binary.
static FITTING_BYTES: &[u8] = include_bytes!("../../models/body/fitting.safetensors");

pub(crate) fn check_faces(
    path: &Path,
    faces: &[i32],
    num_vertices: usize,
) -> Result<Vec<[u32; 3]>, BodyError> {
    if let Some(i) = faces
        .iter()
        .position(|&f| f < 0 || f as usize >= num_vertices)
    {
        return Err(BodyError::format(
            path,
            format!("faces[{}]", i / 3),
            format!("vertex index {} out of range", faces[i]),
        ));
    }
    Ok(faces
        .chunks_exact(3)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
        .collect())
}

pub(crate) fn to_vec3s(v: &[f32]) -> Vec<[f32; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

impl BodyModel {
    /// The shipped fitting model.
    ///
    /// # Errors
    /// Only if the embedded file is corrupt (a build problem).
    pub fn shipped() -> Result<Self, BodyError> {
        Self::from_bytes(
            FITTING_BYTES,
            Path::new("models/body/fitting.safetensors (embedded)"),
        )
    }

    /// Reads a fitting model file.
    ///
    /// # Errors
    /// [`BodyError`] naming the file and the array that is wrong.
    pub fn load(path: &Path) -> Result<Self, BodyError> {
        let bytes = std::fs::read(path).map_err(|e| BodyError::io(path, e))?;
        Self::from_bytes(&bytes, path)
    }

    /// Parses and validates a fitting model.
    ///
    /// # Errors
    /// Wrong shapes, non-finite values, a parent tree other than the 22-joint one, skin weights
    /// that are negative or do not sum to 1, out-of-range indices.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, BodyError> {
        let t = TensorFile::parse(bytes, path)?;
        let vshape = t.shape("v_template")?;
        let nv = vshape.first().copied().unwrap_or(0);
        if nv == 0 {
            return Err(BodyError::format(path, "v_template", "no vertices"));
        }
        let v_template = to_vec3s(&t.f32s("v_template", &[nv, 3])?);
        let nf = t.shape("faces")?.first().copied().unwrap_or(0);
        let faces = check_faces(path, &t.i32s("faces", &[nf, 3])?, nv)?;
        let shapedirs = t.f32s("shapedirs", &[nv, 3, NUM_BETAS])?;
        let j_template = to_vec3s(&t.f32s("j_template", &[NUM_JOINTS, 3])?);
        let j_shapedirs = t.f32s("j_shapedirs", &[NUM_JOINTS, 3, NUM_BETAS])?;
        let parents = t.i32s("parents", &[NUM_JOINTS])?;
        for (i, (&p, want)) in parents.iter().zip(PARENTS).enumerate() {
            let got = if p < 0 { None } else { Some(p as usize) };
            if got != want {
                return Err(BodyError::format(
                    path,
                    format!("parents[{i}]"),
                    format!("{p}: the parent tree must be the 22-joint SMPL tree"),
                ));
            }
        }
        let idx = t.i32s("skin_indices", &[nv, 4])?;
        let w = t.f32s("skin_weights", &[nv, 4])?;
        let mut indices = Vec::with_capacity(nv);
        let mut weights = Vec::with_capacity(nv);
        for v in 0..nv {
            let i = &idx[v * 4..v * 4 + 4];
            let ww = &w[v * 4..v * 4 + 4];
            if i.iter().any(|&j| j < 0 || j as usize >= NUM_JOINTS) {
                return Err(BodyError::format(
                    path,
                    format!("skin_indices[{v}]"),
                    "joint index out of range",
                ));
            }
            let sum: f32 = ww.iter().sum();
            if ww.iter().any(|&x| x < 0.0) || (sum - 1.0).abs() > 1e-3 {
                return Err(BodyError::format(
                    path,
                    format!("skin_weights[{v}]"),
                    format!("weights must be ≥ 0 and sum to 1 (sum {sum})"),
                ));
            }
            indices.push([i[0] as u32, i[1] as u32, i[2] as u32, i[3] as u32]);
            weights.push([ww[0], ww[1], ww[2], ww[3]]);
        }
        let basis = PhenotypeBasis::load(&t)?;
        let phenotype_to_beta = t.f32s("phenotype_to_beta", &[basis.len(), NUM_BETAS])?;
        let off = t.f32s("beta_offset", &[NUM_BETAS])?;
        Ok(Self {
            v_template,
            faces,
            shapedirs,
            j_template,
            j_shapedirs,
            weights: SkinWeights::Top4 { indices, weights },
            basis,
            phenotype_to_beta,
            beta_offset: std::array::from_fn(|k| off[k]),
        })
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.v_template.len()
    }

    /// The β of a phenotype (exact map into the PCA space).
    pub fn beta_of_phenotype(&self, ph: &Phenotype) -> [f32; NUM_BETAS] {
        let w = self.basis.blend_weights(ph);
        std::array::from_fn(|k| {
            let s: f64 = w
                .iter()
                .enumerate()
                .map(|(i, wi)| wi * self.phenotype_to_beta[i * NUM_BETAS + k] as f64)
                .sum();
            (s - self.beta_offset[k] as f64) as f32
        })
    }

    /// Rest vertices and joints of a shape.
    pub fn rest(&self, beta: &[f32; NUM_BETAS]) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let blend = |base: &[[f32; 3]], dirs: &[f32]| -> Vec<[f32; 3]> {
            base.iter()
                .enumerate()
                .map(|(v, p)| {
                    std::array::from_fn(|d| {
                        let row = &dirs[(v * 3 + d) * NUM_BETAS..(v * 3 + d + 1) * NUM_BETAS];
                        p[d] + row.iter().zip(beta).map(|(a, b)| a * b).sum::<f32>()
                    })
                })
                .collect()
        };
        (
            blend(&self.v_template, &self.shapedirs),
            blend(&self.j_template, &self.j_shapedirs),
        )
    }

    /// Posed vertices and joints.
    pub fn posed(&self, beta: &[f32; NUM_BETAS], pose: &Pose) -> (Vec<[f32; 3]>, Skeleton) {
        let (v, j) = self.rest(beta);
        let skel = forward_kinematics(&j, pose);
        (skin(&v, &self.weights, &skel), skel)
    }
}

/// Standing height (m) of a rest mesh: top of the head to the soles.
pub fn stature_m(verts: &[[f32; 3]]) -> f32 {
    let (lo, hi) = verts.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
        (lo.min(p[2]), hi.max(p[2]))
    });
    hi - lo
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::rotation::matrix_from_axis_angle;

    #[test]
    fn identity_pose_gives_the_rest_mesh() {
        let m = BodyModel::shipped().unwrap();
        let beta = [0.5, -1.0, 0.3, 0.0, 0.2, -0.4, 1.0, 0.1];
        let (rest, _) = m.rest(&beta);
        let (posed, skel) = m.posed(&beta, &Pose::default());
        let worst = rest
            .iter()
            .zip(&posed)
            .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max))
            .fold(0.0, f32::max);
        assert!(worst < 1e-5, "{worst}");
        let (_, j) = m.rest(&beta);
        assert!((skel.joints[7] - Vec3::from(j[7])).norm() < 1e-6);
    }

    #[test]
    fn fk_matches_a_hand_computed_chain() {
        // Rest joints on a line along +X; bend the hip 90° about Z, the knee 90° about Z.
        let mut rest = vec![[0.0f32; 3]; NUM_JOINTS];
        rest[1] = [1.0, 0.0, 0.0];
        rest[4] = [2.0, 0.0, 0.0];
        rest[7] = [3.0, 0.0, 0.0];
        let mut pose = Pose {
            translation: Vec3::new(0.0, 0.0, 1.0),
            ..Default::default()
        };
        let quarter = matrix_from_axis_angle(&Vec3::new(0.0, 0.0, std::f32::consts::FRAC_PI_2));
        pose.rotations[1] = quarter;
        pose.rotations[4] = quarter;
        let s = forward_kinematics(&rest, &pose);
        // hip stays at (1,0,1); the knee swings to (1,1,1); the ankle, with two quarter turns, to (0,1,1).
        assert!((s.joints[1] - Vec3::new(1.0, 0.0, 1.0)).norm() < 1e-6);
        assert!((s.joints[4] - Vec3::new(1.0, 1.0, 1.0)).norm() < 1e-6);
        assert!((s.joints[7] - Vec3::new(0.0, 1.0, 1.0)).norm() < 1e-6);
        assert!((s.world[7] - quarter * quarter).abs().max() < 1e-6);
    }

    /// The shipped file with one array replaced.
    fn with_array(
        name: &str,
        dtype: safetensors::Dtype,
        shape: Vec<usize>,
        data: Vec<u8>,
    ) -> Vec<u8> {
        let st = safetensors::SafeTensors::deserialize(FITTING_BYTES).unwrap();
        let mut owned: Vec<(String, safetensors::tensor::TensorView)> = Vec::new();
        for (n, v) in st.tensors() {
            if n != name {
                owned.push((n.to_string(), v));
            }
        }
        owned.push((
            name.to_string(),
            safetensors::tensor::TensorView::new(dtype, shape, &data).unwrap(),
        ));
        safetensors::serialize(owned, None).unwrap()
    }

    #[test]
    fn corrupt_files_are_rejected() {
        let p = Path::new("bad.safetensors");
        let i32s = |v: Vec<i32>| {
            v.into_iter()
                .flat_map(|x| x.to_le_bytes())
                .collect::<Vec<u8>>()
        };
        let f32s = |v: Vec<f32>| {
            v.into_iter()
                .flat_map(|x| x.to_le_bytes())
                .collect::<Vec<u8>>()
        };
        let mut parents: Vec<i32> = PARENTS.iter().map(|p| p.map_or(-1, |x| x as i32)).collect();
        parents[15] = 3;
        let e = BodyModel::from_bytes(
            &with_array("parents", safetensors::Dtype::I32, vec![22], i32s(parents)),
            p,
        )
        .unwrap_err();
        assert!(e.to_string().contains("parents[15]"), "{e}");
        let mut w = vec![0.25f32; 6933 * 4];
        w[40] = 0.9;
        let e = BodyModel::from_bytes(
            &with_array(
                "skin_weights",
                safetensors::Dtype::F32,
                vec![6933, 4],
                f32s(w),
            ),
            p,
        )
        .unwrap_err();
        assert!(e.to_string().contains("skin_weights[10]"), "{e}");
        let mut v = BodyModel::shipped().unwrap().v_template.concat();
        v[7] = f32::NAN;
        let e = BodyModel::from_bytes(
            &with_array(
                "v_template",
                safetensors::Dtype::F32,
                vec![6933, 3],
                f32s(v),
            ),
            p,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("v_template") && e.to_string().contains("not finite"),
            "{e}"
        );
        let e = BodyModel::from_bytes(
            &with_array(
                "j_template",
                safetensors::Dtype::F32,
                vec![21, 3],
                f32s(vec![0.0; 63]),
            ),
            p,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("j_template") && e.to_string().contains("[22, 3]"),
            "{e}"
        );
    }

    #[test]
    fn validation_errors() {
        let bytes = FITTING_BYTES;
        let p = Path::new("x.safetensors");
        assert!(
            BodyModel::from_bytes(&bytes[..100], p)
                .unwrap_err()
                .to_string()
                .contains("x.safetensors")
        );
        let m = BodyModel::shipped().unwrap();
        assert_eq!(m.num_vertices(), 6933);
        assert_eq!(m.faces.len(), 13862);
        let s = stature_m(&m.v_template);
        assert!((1.5..1.9).contains(&s), "mean adult stature {s}");
    }
}
