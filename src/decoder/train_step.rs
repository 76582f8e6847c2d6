//! One training batch's task losses and their gradients with respect to χ̂, and what every batch
//! of a run shares (the body on its vertex subset, χ's channel masks, the real and generated
//! training segments).

use std::path::Path;

use burn::tensor::{Device, Tensor};

use crate::body::lbs::BodyTensors;
use crate::body::model::BodyModel;
use crate::decoder::train::{TrainConfig, chi_to_pose, masks, scalar};
use crate::error::Error;
use crate::motion::chi::NUM_SLOTS;
use crate::motion::dataset::Dataset;

/// What every batch of a training run uses: the body on its vertex subset, χ's channel masks,
/// and the training segments split into real and generated.
pub(super) struct Setup {
    body: BodyTensors,
    vertex_scale: f32,
    masks: [Tensor<3>; 3],
    pub(super) real_idx: Vec<usize>,
    pub(super) generated_idx: Vec<usize>,
}

impl Setup {
    pub(super) fn new(
        data: &Dataset,
        cfg: &TrainConfig,
        train_idx: &[usize],
        device: &Device,
    ) -> Result<Self, Error> {
        let body_model = BodyModel::shipped()?;
        let subset: Vec<usize> = (0..body_model.num_vertices())
            .step_by(cfg.mesh_vertex_stride.max(1))
            .collect();
        let vertex_scale = body_model.num_vertices() as f32 / subset.len() as f32;
        let body = BodyTensors::with_vertices(&body_model, Some(&subset), device);
        let (real_idx, generated_idx): (Vec<usize>, Vec<usize>) =
            train_idx.iter().partition(|&&i| data.meta[i].is_real());
        if cfg.epochs_phase3 > 0 && real_idx.is_empty() {
            return Err(crate::error::DatasetError::format(
                Path::new("dataset"),
                "split",
                "phase 3 (epochs_phase3 > 0) needs real training segments; the dataset has none",
            )
            .into());
        }
        Ok(Setup {
            body,
            vertex_scale,
            masks: masks(device),
            real_idx,
            generated_idx,
        })
    }

    /// Each task's loss and its gradient with respect to χ̂ (`out_chi`): phase 1 the pose,
    /// translation and time terms on χ; later phases the mesh term (by autodiff through the body
    /// model on a detached copy of χ̂) and the time term.
    pub(super) fn task_gradients(
        &self,
        phase: u8,
        out_chi: &Tensor<3>,
        chi: Tensor<3>,
        beta: Tensor<2>,
        device: &Device,
    ) -> Result<(Vec<f32>, Vec<Tensor<3>>), Error> {
        let [m_pose, m_trans, m_time] = &self.masks;
        let (body, vertex_scale) = (&self.body, self.vertex_scale);
        let b = chi.dims()[0] as f32;
        let diff = out_chi.clone() - chi.clone();
        if phase == 1 {
            let mut losses = Vec::with_capacity(3);
            let mut grads = Vec::with_capacity(3);
            for m in [m_pose, m_trans, m_time] {
                let d = diff.clone().detach() * m.clone();
                losses.push(scalar((d.clone() * d.clone()).sum())? / b);
                grads.push(d.mul_scalar(2.0 / b));
            }
            return Ok((losses, grads));
        }
        let leaf = Tensor::<3>::from_data(out_chi.clone().into_data(), device).require_grad();
        let (rot, tr) = chi_to_pose(leaf.clone());
        let (rot_t, tr_t) = chi_to_pose(Tensor::<3>::from_data(chi.into_data(), device));
        let beta_c = Tensor::<2>::from_data(beta.into_data(), device);
        let pred = body.forward_batch(rot, tr, beta_c.clone(), NUM_SLOTS);
        let target = body.forward_batch(rot_t, tr_t, beta_c, NUM_SLOTS).detach();
        let e = pred - target;
        let spatial = (e.clone() * e).sum().mul_scalar(vertex_scale / b);
        let l_spatial = scalar(spatial.clone().detach())?;
        let g = spatial.backward();
        let dchi = leaf
            .grad(&g)
            .map(|t| Tensor::<3>::from_data(t.into_data(), device))
            .unwrap_or_else(|| leaf.zeros_like().detach());
        let d_time = diff.detach() * m_time.clone();
        let l_time = scalar((d_time.clone() * d_time.clone()).sum())? / b;
        Ok((
            vec![l_spatial, l_time],
            vec![dchi, d_time.mul_scalar(2.0 / b)],
        ))
    }
}
