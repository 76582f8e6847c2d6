//! The truth body model: Anny's exact 6-phenotype shape model on the fitting mesh (float16
//! blendshapes), with dense folded skin weights. The simulator draws bodies from it, so that
//! benchmarks are not limited to the 8-dim space the fit searches.

use std::path::Path;

use crate::body::model::{
    NUM_JOINTS, Pose, Skeleton, SkinWeights, check_faces, forward_kinematics, skin, to_vec3s,
};
use crate::body::phenotype::{Phenotype, PhenotypeBasis};
use crate::error::BodyError;
use crate::io::tensors::TensorFile;

static TRUTH_BYTES: &[u8] = include_bytes!("../../models/body/truth.safetensors");

/// Anny's exact shape model.
#[derive(Debug, Clone)]
pub struct TruthModel {
    /// Template vertices (phenotype coefficients 0).
    pub v_template: Vec<[f32; 3]>,
    /// Faces (same mesh as the fitting model).
    pub faces: Vec<[u32; 3]>,
    /// Blendshapes `[K, V, 3]`.
    pub blendshapes: Vec<f32>,
    /// Template joints.
    pub j_template: Vec<[f32; 3]>,
    /// Joint blendshapes `[K, 22, 3]`.
    pub j_blendshapes: Vec<f32>,
    /// `[624, K]`: blend weights → blendshape coefficients.
    pub projection: Vec<f32>,
    /// Phenotype → blend weights.
    pub basis: PhenotypeBasis,
    /// Dense skin weights.
    pub weights: SkinWeights,
    k: usize,
}

impl TruthModel {
    /// The shipped truth model.
    ///
    /// # Errors
    /// Only if the embedded file is corrupt.
    pub fn shipped() -> Result<Self, BodyError> {
        Self::from_bytes(
            TRUTH_BYTES,
            Path::new("models/body/truth.safetensors (embedded)"),
        )
    }

    /// Parses and validates a truth model.
    ///
    /// # Errors
    /// Wrong shapes, non-finite values, bad skin weights or faces.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, BodyError> {
        let t = TensorFile::parse(bytes, path)?;
        let bs = t.shape("blendshapes")?;
        let (k, nv) = match bs.as_slice() {
            [k, nv, 3] => (*k, *nv),
            other => {
                return Err(BodyError::format(
                    path,
                    "blendshapes",
                    format!("shape {other:?}, expected [K, V, 3]"),
                ));
            }
        };
        let basis = PhenotypeBasis::load(&t)?;
        let w = t.f32s("skin_weights_dense", &[nv, NUM_JOINTS])?;
        for (v, row) in w.chunks_exact(NUM_JOINTS).enumerate() {
            let s: f32 = row.iter().sum();
            if row.iter().any(|x| *x < -1e-6) || (s - 1.0).abs() > 1e-3 {
                return Err(BodyError::format(
                    path,
                    format!("skin_weights_dense[{v}]"),
                    format!("must be ≥ 0 and sum to 1 (sum {s})"),
                ));
            }
        }
        let nf = t.shape("faces").map(|s| s[0]).ok();
        let faces = match nf {
            Some(nf) => check_faces(path, &t.i32s("faces", &[nf, 3])?, nv)?,
            None => crate::body::BodyModel::shipped()?.faces,
        };
        Ok(Self {
            v_template: to_vec3s(&t.f32s("v_template", &[nv, 3])?),
            faces,
            blendshapes: t.f32s("blendshapes", &[k, nv, 3])?,
            j_template: to_vec3s(&t.f32s("j_template", &[NUM_JOINTS, 3])?),
            j_blendshapes: t.f32s("j_blendshapes", &[k, NUM_JOINTS, 3])?,
            projection: t.f32s("projection", &[basis.len(), k])?,
            basis,
            weights: SkinWeights::Dense(w),
            k,
        })
    }

    /// Blendshape coefficients of a phenotype.
    pub fn coefficients(&self, ph: &Phenotype) -> Vec<f64> {
        let w = self.basis.blend_weights(ph);
        let mut c = vec![0.0f64; self.k];
        for (i, wi) in w.iter().enumerate() {
            if *wi == 0.0 {
                continue;
            }
            let row = &self.projection[i * self.k..(i + 1) * self.k];
            for (ck, p) in c.iter_mut().zip(row) {
                *ck += wi * *p as f64;
            }
        }
        c
    }

    /// Exact rest vertices and joints of a phenotype.
    pub fn rest(&self, ph: &Phenotype) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let c = self.coefficients(ph);
        let nv = self.v_template.len();
        let mut v: Vec<[f64; 3]> = self.v_template.iter().map(|p| p.map(f64::from)).collect();
        let mut j: Vec<[f64; 3]> = self.j_template.iter().map(|p| p.map(f64::from)).collect();
        for (k, ck) in c.iter().enumerate() {
            if *ck == 0.0 {
                continue;
            }
            let bs = &self.blendshapes[k * nv * 3..(k + 1) * nv * 3];
            for (p, d) in v.iter_mut().zip(bs.chunks_exact(3)) {
                for a in 0..3 {
                    p[a] += ck * d[a] as f64;
                }
            }
            let jb = &self.j_blendshapes[k * NUM_JOINTS * 3..(k + 1) * NUM_JOINTS * 3];
            for (p, d) in j.iter_mut().zip(jb.chunks_exact(3)) {
                for a in 0..3 {
                    p[a] += ck * d[a] as f64;
                }
            }
        }
        let f = |x: Vec<[f64; 3]>| x.into_iter().map(|p| p.map(|c| c as f32)).collect();
        (f(v), f(j))
    }

    /// Posed vertices and skeleton of a phenotype.
    pub fn posed(&self, ph: &Phenotype, pose: &Pose) -> (Vec<[f32; 3]>, Skeleton) {
        let (v, j) = self.rest(ph);
        let skel = forward_kinematics(&j, pose);
        (skin(&v, &self.weights, &skel), skel)
    }
}
