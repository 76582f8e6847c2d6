//! The parts of a segment's objective that stay the same across its stages and starts (device,
//! decoder, marker model and observations, slot times, the up rotation), and the objective of one
//! stage, alignment, weighting and layout built from them.

use crate::body::model::NUM_BETAS;
use std::sync::Arc;

use burn::tensor::Device;

use crate::body::marker_points::MarkerPoints;
use crate::body::skin_grad::ShapeBasis;
use crate::capture::align::Alignment;
use crate::decoder::model::Cvae;
use crate::fit::data::MarkerObs;
use crate::fit::floor::Floor;
use crate::fit::layout::Layout;
use crate::fit::objective::Objective;
use crate::fit::stages::Stage;
use crate::fit::weights::Weights;
use crate::math::Mat3;

/// What every objective of a segment shares.
pub struct ObjectiveBuilder {
    /// Device (autodiff).
    pub device: Device,
    /// Decoder.
    pub decoder: Cvae,
    /// Marker model of the matched set.
    pub markers: Option<MarkerPoints>,
    /// The rest joints' shape basis.
    pub joints: ShapeBasis,
    /// Observed markers.
    pub marker_obs: Option<MarkerObs>,
    /// Slot times (s).
    pub times_s: Vec<f32>,
    /// Where each slot's scan lies between slots ([`crate::capture::resample::SlotData::scan_blend`]).
    pub scan_blend: Vec<Option<(usize, f32)>>,
    /// Capture up rotation.
    pub up: Mat3,
    /// The floor the scans show (`None`: no floor term).
    pub floor: Option<Arc<Floor>>,
    /// Robust Chamfer scale (m).
    pub robust_m: f32,
    /// Placement prior weight relative to the balanced marker weight, when estimated.
    pub placement_ratio: Option<f64>,
    /// Scale of the placement prior's robust form (`None`: quadratic).
    pub placement_scale_m: Option<f64>,
    /// The placement prior's weight per marker (empty: all 1).
    pub placement_weights: Vec<f64>,
    /// Mean of the shape prior and the starts' shape (a subject's β, else zero).
    pub beta_mean: [f64; NUM_BETAS],
}

impl ObjectiveBuilder {
    /// The latent layout of the decoder, with the placement block when it is estimated.
    pub fn layout(&self, placement: bool) -> Layout {
        let m = match (&self.markers, placement) {
            (Some(mt), true) => mt.len(),
            _ => 0,
        };
        Layout::latent(self.decoder.config.latent).with_placement(m)
    }

    /// The objective of `stage` at alignment `a` with `weights` over `layout`. With a placement
    /// block, its prior weighs `placement_ratio × ω_mocap`.
    pub fn objective(
        &self,
        stage: &Stage,
        a: &Alignment,
        weights: Weights,
        layout: Layout,
    ) -> Objective {
        let placement = (layout.placed_markers > 0)
            .then(|| self.placement_ratio.map(|r| r * weights.mocap))
            .flatten();
        Objective {
            device: self.device.clone(),
            decoder: self.decoder.clone(),
            layout,
            body: stage.body.clone(),
            joints: self.joints.clone(),
            markers: self.markers.clone(),
            scans: stage.scans.clone(),
            floor: self.floor.clone(),
            marker_obs: self.marker_obs.clone(),
            times_s: self.times_s.clone(),
            scan_blend: self.scan_blend.clone(),
            up: self.up,
            yaw0: a.yaw,
            t0: a.translation,
            weights,
            robust_m: Some(self.robust_m),
            refresh_always: false,
            free: None,
            placement,
            placement_scale_m: self.placement_scale_m,
            placement_weights: self.placement_weights.clone(),
            beta_mean: self.beta_mean,
        }
    }
}
