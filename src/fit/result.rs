//! A fitted segment and its rendering: the completed meshes and the model's marker points on the
//! 100 slots, in the capture frame, computed once where results are written or evaluated.

use serde::Serialize;

use crate::body::markers::{Marker, MarkerSet};
use crate::body::model::{BodyModel, SkinWeights, forward_kinematics, skin};
use crate::capture::Segment;
use crate::capture::align::Alignment;
use crate::capture::resample::SlotData;
use crate::fit::driver::StageLog;
use crate::math::{Mat3, Vec3};
use crate::motion::chi::{NUM_SLOTS, decode};

/// A fitted segment.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentFit {
    /// Segment.
    pub segment: Segment,
    /// Latent code.
    pub z: Vec<f32>,
    /// Shape.
    pub beta: [f32; 8],
    /// capture_from_canonical: `p_c = up (R_z(yaw) p + t)`.
    pub yaw: f32,
    /// Translation (m).
    pub translation: [f32; 3],
    /// Up rotation (row-major).
    pub up: [[f32; 3]; 3],
    /// The initial alignment chosen.
    pub initial: Alignment,
    /// Decoded (and refined) χ.
    #[serde(skip)]
    pub chi: Vec<f32>,
    /// Between the slots with data, the weight of the prior's own motion against the
    /// interpolation of the fitted slots (`fit::between`; 1: the prior's, 0: interpolated;
    /// `None`: not measured, χ as refined).
    pub between_prior_weight: Option<f64>,
    /// Slot times (s from the segment start).
    pub times_s: Vec<f32>,
    /// Stages.
    pub stages: Vec<StageLog>,
    /// Seconds: resampling and alignment, optimisation.
    pub seconds_prepare: f64,
    /// Seconds of optimisation (all stages and starts).
    pub seconds_optimise: f64,
    /// Markers used (labels).
    pub markers_used: Vec<String>,
    /// Observed slots (with scans, with markers).
    pub slots_with_scans: usize,
    /// Slots with markers.
    pub slots_with_markers: usize,
    /// The slot data, for reports.
    #[serde(skip)]
    pub data: SlotData,
    /// The marker set used (matched to the observed labels).
    #[serde(skip)]
    pub marker_set: Option<MarkerSet>,
    /// Where each marker of `marker_set` comes from (set, dictionary, attached).
    pub marker_sources: Vec<String>,
    /// Markers of the set whose labels the data lacks (as the set places them).
    #[serde(skip)]
    pub absent_markers: Vec<Marker>,
    /// Estimated placement displacement per marker of `marker_set` (m, rest frame); empty when
    /// the placement was not estimated.
    pub marker_offsets: Vec<[f32; 3]>,
}

/// The fit drawn on the slots, in the capture frame (m).
#[derive(Debug, Clone)]
pub struct Rendered {
    /// Mesh vertices per slot.
    pub meshes: Vec<Vec<[f32; 3]>>,
    /// The model's points of `marker_set`'s markers per slot (empty without markers).
    pub markers: Vec<Vec<[f32; 3]>>,
}

impl SegmentFit {
    /// The capture_from_canonical rotation and translation.
    pub fn rigid(&self) -> (Mat3, Vec3) {
        let up = Mat3::from_fn(|i, j| self.up[i][j]);
        let rz = crate::motion::clip::rot_z(self.yaw);
        (up * rz, up * Vec3::from(self.translation))
    }

    fn to_capture(&self, pts: &[[f32; 3]]) -> Vec<[f32; 3]> {
        let (r, t) = self.rigid();
        pts.iter()
            .map(|p| {
                let q = r * Vec3::from(*p) + t;
                [q.x, q.y, q.z]
            })
            .collect()
    }

    /// The completed meshes (100 slots) in the capture frame.
    pub fn meshes(&self, model: &BodyModel) -> Vec<Vec<[f32; 3]>> {
        let m = decode(&self.chi).to_motion(self.beta);
        (0..NUM_SLOTS)
            .map(|k| self.to_capture(&model.posed(&self.beta, &m.pose(k)).0))
            .collect()
    }

    /// The decoded motion on the segment's clock (time 0 at the segment start, slot k at
    /// `times_s[k]`), for sampling between slots.
    pub fn motion_on_clock(&self) -> crate::motion::clip::Motion {
        let duration = self.times_s.last().copied().unwrap_or(0.0).max(1e-3) as f64;
        let mut m = decode(&self.chi).to_motion(self.beta);
        m.rate_hz = (NUM_SLOTS - 1) as f64 / duration;
        m
    }

    /// The rest positions of `set`'s markers under this fit's shape, each moved by its entry of
    /// `offsets` (m, rest frame; missing entries are zero), their skin weights and the rest
    /// joints.
    pub fn marker_rig(
        &self,
        model: &BodyModel,
        set: &MarkerSet,
        offsets: &[[f32; 3]],
    ) -> (Vec<[f32; 3]>, SkinWeights, Vec<[f32; 3]>) {
        let (rest, j) = model.rest(&self.beta);
        let mut at_rest = set.rest_positions(&rest);
        for (p, d) in at_rest.iter_mut().zip(offsets) {
            for a in 0..3 {
                p[a] += d[a];
            }
        }
        (at_rest, set.skin_weights(&model.weights, rest.len()), j)
    }

    /// The model's points of `set` per slot in the capture frame, each moved by its entry of
    /// `offsets` (m, rest frame; missing entries are zero).
    pub fn marker_points(
        &self,
        model: &BodyModel,
        set: &MarkerSet,
        offsets: &[[f32; 3]],
    ) -> Vec<Vec<[f32; 3]>> {
        let m = decode(&self.chi).to_motion(self.beta);
        let (at_rest, w, j) = self.marker_rig(model, set, offsets);
        (0..NUM_SLOTS)
            .map(|k| self.to_capture(&skin(&at_rest, &w, &forward_kinematics(&j, &m.pose(k)))))
            .collect()
    }

    /// The meshes and the fitted marker set's points.
    pub fn render(&self, model: &BodyModel) -> Rendered {
        Rendered {
            meshes: self.meshes(model),
            markers: self.render_markers(model),
        }
    }

    /// The fitted marker set's points only (markers-only evaluations need no meshes).
    pub fn render_markers(&self, model: &BodyModel) -> Vec<Vec<[f32; 3]>> {
        match &self.marker_set {
            Some(set) => self.marker_points(model, set, &self.marker_offsets),
            None => Vec::new(),
        }
    }
}
