//! The simulated mocap: the marker set (misplaced when the rig says so) on the moving body at the
//! mocap rate and clock, with dropouts (a two-state chain) and jitter, written as a C3D file.

use std::path::Path;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::scanner::Body;
use super::{SynthJob, placement};
use crate::body::markers::MarkerSet;
use crate::body::model::{BodyModel, forward_kinematics, skin};
use crate::error::{ConfigError, Error};
use crate::io::c3d_write::{C3dMarkers, write_c3d};
use crate::math::Point3;

/// The simulated marker samples.
pub(super) struct Mocap {
    pub(super) set: MarkerSet,
    /// First mocap sample (k: at k / rate + offset on the capture clock) and the count.
    pub(super) first_k: usize,
    pub(super) n_samples: usize,
    /// Per sample and marker: the truth (capture frame), recorded or not, the observed (mocap frame).
    pub(super) truth_markers: Vec<[f32; 3]>,
    pub(super) valid: Vec<bool>,
    pub(super) observed: Vec<[f32; 3]>,
    pub(super) rate_hz: f64,
}

/// Samples the markers of the rig's set on `body` over `[0, duration]`.
pub(super) fn simulate(
    job: &SynthJob,
    model: &BodyModel,
    body: &Body,
    duration: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Mocap, Error> {
    let rig = &job.rig;
    let set = MarkerSet::resolve(&rig.mocap.marker_set, Path::new("."), model.num_vertices())?;
    let set = if rig.mocap.placement_error_mm > 0.0 {
        placement::misplace(
            &set,
            body.rest_v,
            body.faces,
            rig.mocap.placement_error_mm * 1e-3,
            job.seed,
        )
    } else {
        set
    };
    let mocap_iso =
        rig.mocap.capture_from_mocap.to_iso().map_err(|e| {
            ConfigError::format(Path::new("RIG.toml"), "mocap.capture_from_mocap", e)
        })?;
    let mrate = rig.mocap.rate_hz;
    let offset = rig.mocap.time_offset_s;
    // Mocap sample k is at capture time (k / rate) + offset (first frame k + 1); cover at least
    // [0, duration] where the clock allows (the pose is held at the ends).
    let first_k = ((-offset) * mrate).floor().max(0.0) as usize;
    let last_k = ((duration - offset) * mrate).ceil().max(0.0) as usize;
    let n_samples = last_k.saturating_sub(first_k) + 1;
    let mut truth_markers = Vec::with_capacity(n_samples * set.markers.len());
    let w = set.skin_weights(body.weights, body.rest_v.len());
    let marker_rest = set.rest_positions(body.rest_v);
    for k in first_k..first_k + n_samples {
        let t = k as f64 / mrate + offset;
        let skel = forward_kinematics(body.rest_j, &body.motion.pose_at(t.clamp(0.0, duration)));
        truth_markers.extend(skin(&marker_rest, &w, &skel));
    }
    let nm = set.markers.len();
    let mut valid = vec![true; n_samples * nm];
    for j in 0..nm {
        let g = gaps(
            rng,
            n_samples,
            rig.mocap.dropout_rate,
            rig.mocap.mean_gap_samples,
        );
        for k in 0..n_samples {
            valid[k * nm + j] = g[k];
        }
    }
    let jitter = Normal::new(0.0f32, rig.mocap.jitter_mm * 1e-3)
        .map_err(|e| Error::Usage(format!("mocap jitter {} mm: {e}", rig.mocap.jitter_mm)))?;
    let mocap_from_capture = mocap_iso.inverse();
    let observed: Vec<[f32; 3]> = truth_markers
        .iter()
        .map(|p| {
            let q = Point3::new(
                p[0] + jitter.sample(rng),
                p[1] + jitter.sample(rng),
                p[2] + jitter.sample(rng),
            );
            let m = mocap_from_capture * q;
            [m.x, m.y, m.z]
        })
        .collect();
    Ok(Mocap {
        set,
        first_k,
        n_samples,
        truth_markers,
        valid,
        observed,
        rate_hz: mrate,
    })
}

impl Mocap {
    /// Writes the observed markers as a C3D file.
    pub(super) fn write(&self, path: &Path) -> Result<(), Error> {
        let labels = self.set.labels();
        let first_frame = (self.first_k + 1).min(u16::MAX as usize) as u16;
        write_c3d(
            path,
            &C3dMarkers {
                labels: &labels,
                positions_m: &self.observed,
                valid: &self.valid,
                rate_hz: self.rate_hz as f32,
                first_frame,
                company: "complete4d",
                software: "complete4d synth",
            },
        )?;
        Ok(())
    }
}

/// Which samples of a marker are recorded: a two-state Markov chain with the requested missing
/// fraction and mean gap length.
fn gaps(rng: &mut ChaCha8Rng, n: usize, rate: f32, mean_len: f32) -> Vec<bool> {
    let p_end = 1.0 / mean_len;
    let p_start = if rate <= 0.0 {
        0.0
    } else {
        (rate * p_end / (1.0 - rate)).min(1.0)
    };
    let mut missing = rng.random::<f32>() < rate;
    (0..n)
        .map(|_| {
            missing = if missing {
                rng.random::<f32>() >= p_end
            } else {
                rng.random::<f32>() < p_start
            };
            !missing
        })
        .collect()
}
