//! The objective's body half: the capture's rigid transform around the alignment, and one pass of
//! the body model at χ — forward kinematics, skinning, the data terms and their backward to χ (the
//! pull), β, the rigid correction and the placement.

use rayon::prelude::*;

use crate::body::fk_grad::{
    Kinematics, KinematicsGrad, M3, Rigid, kinematics, kinematics_backward, skinning_transforms,
};
use crate::body::model::{NUM_BETAS, NUM_JOINTS};
use crate::fit::FitError;
use crate::fit::layout::Params;
use crate::fit::loss_dense::Dense;
use crate::fit::loss_markers::Markers;
use crate::fit::objective::{BodyGrad, BodyTerm, EvalState, Objective, Posed, Terms};
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};
use crate::motion::chi_pose::{pose_from_chi, pose_from_chi_backward};

/// The body side's output: the pull on χ (∂L/∂χ of the data terms) and the other gradients.
pub(crate) struct BodySide {
    pub(crate) pull: Vec<f32>,
    pub(crate) beta: [f64; NUM_BETAS],
    pub(crate) yaw: f64,
    pub(crate) dt: [f64; 3],
    pub(crate) delta: Vec<[f32; 3]>,
}

/// Slots per chunk of the body side's forward kinematics and its backward.
const SLOT_CHUNK: usize = 25;

/// One chunk's forward pass, kept for its backward.
struct Chunk {
    local: Vec<M3>,
    kin: Kinematics,
    transforms: Vec<crate::body::skin_grad::Affine>,
}

/// Rows of `n` values as arrays.
pub(crate) fn rows<const N: usize>(v: &[f32]) -> Vec<[f32; N]> {
    v.chunks_exact(N)
        .map(|c| std::array::from_fn(|k| c[k]))
        .collect()
}

impl Objective {
    /// `up` row-major and the heading rotation `R_z(yaw0 + δyaw)` with its derivative.
    pub(crate) fn heading(&self, dyaw: f64) -> (M3, M3, M3) {
        let up: M3 = std::array::from_fn(|c| self.up[(c / 3, c % 3)]);
        let yaw = self.yaw0 as f64 + dyaw;
        let (s, c) = (yaw.sin() as f32, yaw.cos() as f32);
        let rz = [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0];
        let drz = [-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0];
        (up, rz, drz)
    }

    /// capture_from_canonical at the correction (δyaw, δt): `R = up R_z`, `T = up (t0 + δt)`.
    pub(crate) fn rigid(&self, dyaw: f64, dt: [f64; 3]) -> Rigid {
        let (up, rz, _) = self.heading(dyaw);
        let t: [f32; 3] = std::array::from_fn(|a| self.t0[a] + dt[a] as f32);
        Rigid {
            rotation: std::array::from_fn(|c| {
                let (r, k) = (c / 3, c % 3);
                (0..3).map(|m| up[3 * r + m] * rz[3 * m + k]).sum()
            }),
            translation: std::array::from_fn(|r| (0..3).map(|m| up[3 * r + m] * t[m]).sum()),
        }
    }

    /// The gradients of δyaw and δt from those of `R` and `T`.
    pub(crate) fn rigid_backward(
        &self,
        dyaw: f64,
        d_rot: &M3,
        d_trans: &[f32; 3],
    ) -> (f64, [f64; 3]) {
        let (up, _, drz) = self.heading(dyaw);
        let mut g_yaw = 0.0f64;
        for r in 0..3 {
            for k in 0..3 {
                let d: f32 = (0..3).map(|m| up[3 * r + m] * drz[3 * m + k]).sum();
                g_yaw += d_rot[3 * r + k] as f64 * d as f64;
            }
        }
        let g_t = std::array::from_fn(|m| {
            (0..3)
                .map(|r| up[3 * r + m] as f64 * d_trans[r] as f64)
                .sum()
        });
        (g_yaw, g_t)
    }

    /// The body side at χ: forward kinematics and skinning, the data terms, and their backward to
    /// χ (the pull), β, the rigid correction and the placement.
    pub(crate) fn body_side(
        &self,
        v: &Params<'_>,
        chi_v: &[f32],
        st: &mut EvalState,
        terms: &mut Terms,
    ) -> Result<BodySide, FitError> {
        let beta: [f32; NUM_BETAS] = std::array::from_fn(|k| v.beta()[k] as f32);
        let rest_joints = self.joints.shape(&beta);
        let rigid = self.rigid(v.dyaw(), v.dt());
        // Slots in fixed chunks over the threads; each chunk's pose, kinematics and transforms
        // depend on its own slots only, and the chunks' sums are added in chunk order (the same
        // value whatever the number of threads).
        let chunks: Vec<Chunk> = chi_v
            .par_chunks(SLOT_CHUNK * CHI_DIM)
            .map(|c| {
                let (local, translation) = pose_from_chi(c);
                let kin = kinematics(&rest_joints, &local, &translation);
                let transforms = skinning_transforms(&kin, &rest_joints, &rigid);
                Chunk {
                    local,
                    kin,
                    transforms,
                }
            })
            .collect();
        let posed = Posed {
            beta,
            delta: (!v.placement().is_empty())
                .then(|| rows(&v.placement().iter().map(|x| *x as f32).collect::<Vec<_>>())),
            transforms: chunks
                .iter()
                .flat_map(|c| c.transforms.iter().copied())
                .collect(),
        };
        let mut grad = BodyGrad {
            transforms: vec![[0.0; 12]; NUM_SLOTS * NUM_JOINTS],
            beta: [0.0; NUM_BETAS],
            delta: vec![[0.0; 3]; v.placement().len() / 3],
        };
        let body_terms: [&dyn BodyTerm; 2] = [&Dense, &Markers];
        for term in body_terms {
            term.add(self, &posed, st, terms, &mut grad)?;
        }
        let backward: Vec<(KinematicsGrad, Vec<f32>)> = chunks
            .par_iter()
            .zip(grad.transforms.par_chunks(SLOT_CHUNK * NUM_JOINTS))
            .zip(chi_v.par_chunks(SLOT_CHUNK * CHI_DIM))
            .map(|((c, d_transforms), chi)| {
                let kg = kinematics_backward(&c.kin, &rest_joints, &c.local, &rigid, d_transforms);
                let pull = pose_from_chi_backward(chi, &kg.local, &kg.translation);
                (kg, pull)
            })
            .collect();
        let mut d_rest = vec![[0.0f32; 3]; NUM_JOINTS];
        let mut d_rot = [0.0f32; 9];
        let mut d_trans = [0.0f32; 3];
        let mut pull = Vec::with_capacity(chi_v.len());
        for (kg, p) in backward {
            for (a, b) in d_rest.iter_mut().zip(&kg.rest_joints) {
                (0..3).for_each(|k| a[k] += b[k]);
            }
            (0..9).for_each(|k| d_rot[k] += kg.rotation[k]);
            (0..3).for_each(|k| d_trans[k] += kg.rigid_translation[k]);
            pull.extend(p);
        }
        self.joints.backward(&d_rest, &mut grad.beta);
        let (yaw, dt) = self.rigid_backward(v.dyaw(), &d_rot, &d_trans);
        Ok(BodySide {
            pull,
            beta: grad.beta,
            yaw,
            dt,
            delta: grad.delta,
        })
    }
}
