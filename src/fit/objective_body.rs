//! The objective's body half: the capture's rigid transform around the alignment, and one pass of
//! the body model at χ — forward kinematics, skinning, the data terms and their backward to χ (the
//! pull), β, the rigid correction and the placement.

use crate::body::fk_grad::{M3, Rigid, kinematics, kinematics_backward, skinning_transforms};
use crate::body::model::{NUM_BETAS, NUM_JOINTS};
use crate::fit::FitError;
use crate::fit::layout::Params;
use crate::fit::loss_dense::Dense;
use crate::fit::loss_markers::Markers;
use crate::fit::objective::{BodyGrad, BodyTerm, EvalState, Objective, Posed, Terms};
use crate::motion::chi::NUM_SLOTS;
use crate::motion::chi_pose::{pose_from_chi, pose_from_chi_backward};

/// The body side's output: the pull on χ (∂L/∂χ of the data terms) and the other gradients.
pub(crate) struct BodySide {
    pub(crate) pull: Vec<f32>,
    pub(crate) beta: [f64; NUM_BETAS],
    pub(crate) yaw: f64,
    pub(crate) dt: [f64; 3],
    pub(crate) delta: Vec<[f32; 3]>,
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
        let (local, translation) = pose_from_chi(chi_v);
        let beta: [f32; NUM_BETAS] = std::array::from_fn(|k| v.beta()[k] as f32);
        let rest_joints = self.joints.shape(&beta);
        let kin = kinematics(&rest_joints, &local, &translation);
        let rigid = self.rigid(v.dyaw(), v.dt());
        let posed = Posed {
            beta,
            delta: (!v.placement().is_empty())
                .then(|| rows(&v.placement().iter().map(|x| *x as f32).collect::<Vec<_>>())),
            transforms: skinning_transforms(&kin, &rest_joints, &rigid),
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
        let kg = kinematics_backward(&kin, &rest_joints, &local, &rigid, &grad.transforms);
        self.joints.backward(&kg.rest_joints, &mut grad.beta);
        let (yaw, dt) = self.rigid_backward(v.dyaw(), &kg.rotation, &kg.rigid_translation);
        Ok(BodySide {
            pull: pose_from_chi_backward(chi_v, &kg.local, &kg.translation),
            beta: grad.beta,
            yaw,
            dt,
            delta: grad.delta,
        })
    }
}
