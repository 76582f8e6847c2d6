//! The simulated studio (`RIG.toml`): cameras on a ring, depth noise, outliers, floor clutter, the
//! point budget and rate of the scanner; the marker set, rate, noise, gaps, clock offset and frame
//! of the mocap system. Every field has a default resembling a real platform (tens of cameras on a
//! ring, 50 fps, a Qualisys-like 16-marker set at 100 Hz); a RIG.toml overrides any of them.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::capture::calib::RigidToml;
use crate::error::ConfigError;
use crate::error::toml_msg;
use crate::math::{Mat3, Point3, Vec3};
use crate::synth::clothing::ClothingSimToml;

/// The cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CamerasToml {
    /// Number of cameras, spread evenly on the ring.
    pub count: usize,
    /// Ring radius (m).
    pub radius_m: f32,
    /// Camera heights (m); cameras cycle through them.
    pub heights_m: Vec<f32>,
    /// Height of the point the cameras look at (m).
    pub look_at_height_m: f32,
    /// Image width and height (pixels).
    pub resolution: [usize; 2],
    /// Horizontal field of view (degrees).
    pub fov_deg: f32,
}

impl Default for CamerasToml {
    fn default() -> Self {
        Self {
            count: 24,
            radius_m: 4.5,
            heights_m: vec![0.6, 1.4, 2.3],
            look_at_height_m: 0.9,
            resolution: [200, 150],
            fov_deg: 55.0,
        }
    }
}

/// The scanner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScannerSimToml {
    /// Frames per second.
    pub rate_hz: f64,
    /// Points per frame after merging the cameras (0 = keep all).
    pub points_per_frame: usize,
    /// Depth noise along the camera ray (mm, standard deviation).
    pub depth_noise_mm: f32,
    /// Fraction of points replaced by outliers spread around the body.
    pub outlier_rate: f32,
    /// Fraction of points replaced by floor clutter around the feet.
    pub floor_clutter_rate: f32,
}

impl Default for ScannerSimToml {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            points_per_frame: 10_000,
            depth_noise_mm: 2.0,
            outlier_rate: 0.002,
            floor_clutter_rate: 0.01,
        }
    }
}

/// The mocap system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MocapSimToml {
    /// Marker set of the body model (name or path).
    pub marker_set: String,
    /// Samples per second.
    pub rate_hz: f64,
    /// Marker jitter (mm, standard deviation per axis).
    pub jitter_mm: f32,
    /// The subject's own placement (mm, standard deviation per tangent axis): each marker moved
    /// over the skin from where the set puts it (0: on the set's points). The calib still names
    /// the set.
    pub placement_error_mm: f32,
    /// Fraction of missing samples per marker.
    pub dropout_rate: f32,
    /// Mean length of a gap (samples).
    pub mean_gap_samples: f32,
    /// Capture time = C3D time + this offset (s).
    pub time_offset_s: f64,
    /// Mocap → capture transform written into calib.toml.
    pub capture_from_mocap: RigidToml,
}

impl Default for MocapSimToml {
    fn default() -> Self {
        Self {
            marker_set: "qualisys16".into(),
            rate_hz: 100.0,
            jitter_mm: 1.0,
            placement_error_mm: 0.0,
            dropout_rate: 0.03,
            mean_gap_samples: 8.0,
            time_offset_s: -0.0125,
            capture_from_mocap: RigidToml {
                rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
                translation_m: [0.35, -0.2, 0.0],
            },
        }
    }
}

/// A rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RigToml {
    /// Cameras.
    pub cameras: CamerasToml,
    /// Scanner.
    pub scanner: ScannerSimToml,
    /// Mocap; `enabled = false` is written as no markers.
    pub mocap: MocapSimToml,
    /// The subject's clothing (default: none).
    pub clothing: ClothingSimToml,
}

/// A pinhole camera.
#[derive(Debug, Clone)]
pub struct Camera {
    /// Optical centre (m, capture frame).
    pub center: Point3,
    /// Rotation capture → camera (rows: right, down, forward).
    pub cam_from_capture: Mat3,
    /// Focal length (pixels).
    pub focal_px: f32,
    /// Principal point (pixels).
    pub principal: [f32; 2],
    /// Image size.
    pub size: [usize; 2],
}

impl Camera {
    /// Projects a point: (u, v, depth), `None` behind the camera.
    pub fn project(&self, p: &Point3) -> Option<[f32; 3]> {
        let q = self.cam_from_capture * (p - self.center);
        (q.z > 1e-3).then(|| {
            [
                self.focal_px * q.x / q.z + self.principal[0],
                self.focal_px * q.y / q.z + self.principal[1],
                q.z,
            ]
        })
    }
}

impl RigToml {
    /// Reads and validates a rig file.
    ///
    /// # Errors
    /// [`ConfigError`] naming the file and the field.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::io(path, e))?;
        let rig: RigToml =
            toml::from_str(&text).map_err(|e| ConfigError::format(path, "", toml_msg(&e)))?;
        rig.validate(path)?;
        Ok(rig)
    }

    /// Checks ranges.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |f: &str, m: &str| Err(ConfigError::format(path, f, m));
        let c = &self.cameras;
        if c.count == 0 || c.count > 512 {
            return bad("cameras.count", "must be 1-512");
        }
        if !(c.radius_m > 0.5 && c.radius_m < 50.0) {
            return bad("cameras.radius_m", "must be in (0.5, 50)");
        }
        if c.heights_m.is_empty() || c.heights_m.iter().any(|h| !h.is_finite()) {
            return bad("cameras.heights_m", "needs at least one finite height");
        }
        if c.resolution.iter().any(|&r| !(8..=4096).contains(&r)) {
            return bad("cameras.resolution", "each side must be 8-4096 pixels");
        }
        if !(c.fov_deg > 5.0 && c.fov_deg < 170.0) {
            return bad("cameras.fov_deg", "must be in (5, 170)");
        }
        let cl = &self.clothing;
        if !(0.0..=1.2).contains(&cl.skirt_length_m) {
            return bad("clothing.skirt_length_m", "must be in [0, 1.2]");
        }
        if !(0.0..=0.6).contains(&cl.skirt_flare_m) {
            return bad("clothing.skirt_flare_m", "must be in [0, 0.6]");
        }
        let s = &self.scanner;
        if !(s.rate_hz > 0.0 && s.rate_hz <= 1000.0) {
            return bad("scanner.rate_hz", "must be in (0, 1000]");
        }
        if !(s.depth_noise_mm >= 0.0 && s.depth_noise_mm < 1000.0) {
            return bad("scanner.depth_noise_mm", "must be in [0, 1000)");
        }
        for (f, v) in [
            ("scanner.outlier_rate", s.outlier_rate),
            ("scanner.floor_clutter_rate", s.floor_clutter_rate),
            ("mocap.dropout_rate", self.mocap.dropout_rate),
        ] {
            if !(0.0..0.9).contains(&v) {
                return bad(f, "must be in [0, 0.9)");
            }
        }
        let m = &self.mocap;
        if !(m.rate_hz > 0.0 && m.rate_hz <= 2000.0) {
            return bad("mocap.rate_hz", "must be in (0, 2000]");
        }
        let ok = (0.0..100.0).contains(&m.jitter_mm)
            && m.mean_gap_samples >= 1.0
            && m.time_offset_s.is_finite();
        if !ok {
            return bad(
                "mocap",
                "jitter_mm in [0, 100), mean_gap_samples ≥ 1, finite time_offset_s",
            );
        }
        if !(0.0..=100.0).contains(&m.placement_error_mm) {
            return bad("mocap.placement_error_mm", "must be in [0, 100] mm");
        }
        m.capture_from_mocap
            .to_iso()
            .map_err(|e| ConfigError::format(path, "mocap.capture_from_mocap", e))?;
        Ok(())
    }

    /// The cameras of the ring, looking at the ring's axis.
    pub fn cameras(&self) -> Vec<Camera> {
        let c = &self.cameras;
        let focal = 0.5 * c.resolution[0] as f32 / (0.5 * c.fov_deg.to_radians()).tan();
        (0..c.count)
            .map(|i| {
                let a = std::f32::consts::TAU * i as f32 / c.count as f32;
                let h = c.heights_m[i % c.heights_m.len()];
                let center = Point3::new(c.radius_m * a.cos(), c.radius_m * a.sin(), h);
                let target = Point3::new(0.0, 0.0, c.look_at_height_m);
                let fwd = (target - center).normalize();
                let right = fwd.cross(&Vec3::z()).normalize();
                let down = fwd.cross(&right);
                let r = Mat3::from_rows(&[right.transpose(), down.transpose(), fwd.transpose()]);
                Camera {
                    center,
                    cam_from_capture: r,
                    focal_px: focal,
                    principal: [0.5 * c.resolution[0] as f32, 0.5 * c.resolution[1] as f32],
                    size: c.resolution,
                }
            })
            .collect()
    }
}
