//! Rig calibration (`calib.toml`): scanner rate, units and up axis, per-view transforms, the
//! mocap-to-capture rigid transform and clock offset, and the marker set the rig uses.
//!
//! The file may `include` another calibration (a path relative to the including file, typically a
//! shared rig file under `calib/`); keys of the including file override the included one, table
//! by table. Every field is documented in `calib/README.md`. Unknown keys are errors.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, toml_msg};
use crate::math::{Iso3, Mat3, Vec3, iso_from_parts};

/// Length unit of a file's coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// Metres.
    #[default]
    M,
    /// Centimetres.
    Cm,
    /// Millimetres.
    Mm,
}

impl Units {
    /// Factor that converts a value in these units to metres.
    pub fn to_m(self) -> f32 {
        match self {
            Units::M => 1.0,
            Units::Cm => 0.01,
            Units::Mm => 0.001,
        }
    }
}

/// A signed coordinate axis (`+z`, `-y`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Axis {
    /// +X
    #[serde(rename = "+x")]
    PosX,
    /// −X
    #[serde(rename = "-x")]
    NegX,
    /// +Y
    #[serde(rename = "+y")]
    PosY,
    /// −Y
    #[serde(rename = "-y")]
    NegY,
    /// +Z
    #[default]
    #[serde(rename = "+z")]
    PosZ,
    /// −Z
    #[serde(rename = "-z")]
    NegZ,
}

impl Axis {
    /// The axis as calib.toml writes it (`+z`).
    pub fn name(self) -> &'static str {
        match self {
            Axis::PosX => "+x",
            Axis::NegX => "-x",
            Axis::PosY => "+y",
            Axis::NegY => "-y",
            Axis::PosZ => "+z",
            Axis::NegZ => "-z",
        }
    }

    /// The unit vector of the axis.
    pub fn vector(self) -> Vec3 {
        match self {
            Axis::PosX => Vec3::x(),
            Axis::NegX => -Vec3::x(),
            Axis::PosY => Vec3::y(),
            Axis::NegY => -Vec3::y(),
            Axis::PosZ => Vec3::z(),
            Axis::NegZ => -Vec3::z(),
        }
    }
}

/// A rigid transform as written in TOML: a 3x3 rotation (rows) and a translation in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidToml {
    /// Rotation matrix, row by row; must be orthonormal with determinant +1.
    pub rotation: [[f64; 3]; 3],
    /// Translation (m).
    pub translation_m: [f64; 3],
}

impl Default for RigidToml {
    fn default() -> Self {
        Self {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation_m: [0.0; 3],
        }
    }
}

impl RigidToml {
    /// Checks the rotation and converts.
    ///
    /// # Errors
    /// A message when the matrix is not a rotation or a value is not finite.
    pub fn to_iso(&self) -> Result<Iso3, String> {
        let r = nalgebra::Matrix3::from_fn(|i, j| self.rotation[i][j]);
        let t = nalgebra::Vector3::from_fn(|i, _| self.translation_m[i]);
        if r.iter().chain(t.iter()).any(|v| !v.is_finite()) {
            return Err("values must be finite".into());
        }
        let err = (r.transpose() * r - nalgebra::Matrix3::identity())
            .abs()
            .max();
        if err > 1e-4 {
            return Err(format!(
                "rotation is not orthonormal (|RᵀR − I| = {err:.2e} > 1e-4)"
            ));
        }
        let det = r.determinant();
        if det < 0.0 {
            return Err(format!(
                "rotation has determinant {det:.4}: a reflection, not a rotation"
            ));
        }
        let rf: Mat3 = r.cast();
        Ok(iso_from_parts(&rf, &t.cast()))
    }
}

/// One view (camera, depth sensor) of a multi-view scanner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ViewToml {
    /// Maps the view's PLY coordinates (after the unit conversion) into the capture frame.
    #[serde(default)]
    pub capture_from_view: RigidToml,
}

/// The scanner (point-cloud) side of the rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScannerToml {
    /// Frames per second; the frame with index `i` is at `i / rate_hz` s on the capture clock
    /// (unless `scans/timestamps.csv` gives times).
    pub rate_hz: f64,
    /// Unit of the PLY coordinates.
    #[serde(default)]
    pub units: Units,
    /// Direction of "up" in the capture frame.
    #[serde(default)]
    pub up_axis: Axis,
    /// Per-view transforms, for `scans/<view>/*.ply` folders, by view (folder) name.
    #[serde(default)]
    pub views: BTreeMap<String, ViewToml>,
}

/// The marker (mocap) side of the rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MocapToml {
    /// Maps mocap coordinates (metres, after POINT:UNITS) into the capture frame.
    #[serde(default)]
    pub capture_from_mocap: RigidToml,
    /// Capture time = C3D time + this offset (s).
    #[serde(default)]
    pub time_offset_s: f64,
    /// Marker set of the body model that the labels refer to (a name such as `qualisys16`, or a
    /// path to a marker-set TOML relative to this file).
    #[serde(default)]
    pub marker_set: Option<String>,
    /// Labels the rig uses; others in the C3D file are ignored (and reported). Empty: all.
    #[serde(default)]
    pub labels: Vec<String>,
    /// Renames C3D labels to the marker set's labels (`"L.ASIS" = "LASI"`).
    #[serde(default)]
    pub label_map: BTreeMap<String, String>,
    /// Direction of "up" in the capture frame of a markers-only rig (no `[scanner]` table);
    /// absent: found from the markers ([`crate::capture::vertical`]), else `+z`.
    #[serde(default)]
    pub up_axis: Option<Axis>,
}

/// The calibration file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibToml {
    /// Another calibration file this one extends (relative path).
    #[serde(default, skip_serializing)]
    pub include: Option<String>,
    /// The scanner; absent for a markers-only rig (then `[mocap] up_axis`, else the markers
    /// say which way is up, else the capture frame is Z-up).
    #[serde(default)]
    pub scanner: Option<ScannerToml>,
    /// The mocap system; absent when the rig has none.
    #[serde(default)]
    pub mocap: Option<MocapToml>,
}

/// A validated calibration.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The file it was read from.
    pub path: PathBuf,
    /// The values as written (after includes), for reports.
    pub raw: CalibToml,
    /// Scanner rate (Hz); `None` when the calibration has no `[scanner]` table.
    pub scanner_rate_hz: Option<f64>,
    /// Factor from PLY units to metres.
    pub scanner_to_m: f32,
    /// Up direction in the capture frame.
    pub up: Vec3,
    /// `capture_from_view` per view name.
    pub capture_from_view: BTreeMap<String, Iso3>,
    /// Mocap → capture transform (identity without mocap).
    pub capture_from_mocap: Iso3,
    /// Capture time = C3D time + offset (s).
    pub mocap_time_offset_s: f64,
}

fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) if slot.is_table() && v.is_table() => merge(slot, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// Reads a TOML file and resolves `include = "…"` chains (relative to each file).
///
/// # Errors
/// [`ConfigError`] for unreadable files, syntax errors, include cycles.
pub fn load_toml_with_includes(path: &Path) -> Result<toml::Value, ConfigError> {
    let mut chain: Vec<PathBuf> = Vec::new();
    load_rec(path, &mut chain)
}

fn load_rec(path: &Path, chain: &mut Vec<PathBuf>) -> Result<toml::Value, ConfigError> {
    let canon = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    if chain.contains(&canon) || chain.len() > 8 {
        return Err(ConfigError::format(
            path,
            "include",
            "include cycle or chain deeper than 8 files",
        ));
    }
    chain.push(canon);
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::io(path, e))?;
    let mut value: toml::Value =
        toml::from_str(&text).map_err(|e| ConfigError::format(path, "", toml_msg(&e)))?;
    let include = value.as_table_mut().and_then(|t| t.remove("include"));
    let result = match include {
        Some(toml::Value::String(inc)) => {
            let inc_path = path.parent().unwrap_or(Path::new(".")).join(&inc);
            let mut base = load_rec(&inc_path, chain)?;
            merge(&mut base, value);
            base
        }
        Some(_) => {
            return Err(ConfigError::format(
                path,
                "include",
                "must be a string (a relative path)",
            ));
        }
        None => value,
    };
    chain.pop();
    Ok(result)
}

impl Calibration {
    /// Reads and validates a calibration file.
    ///
    /// # Errors
    /// [`ConfigError`] naming the file and the field.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let value = load_toml_with_includes(path)?;
        let raw: CalibToml = CalibToml::deserialize(value)
            .map_err(|e| ConfigError::format(path, "", toml_msg(&e)))?;
        Self::from_toml(path, raw)
    }

    /// Validates parsed values.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field.
    pub fn from_toml(path: &Path, raw: CalibToml) -> Result<Self, ConfigError> {
        let no_views = BTreeMap::new();
        let mut views = BTreeMap::new();
        if let Some(rate) = raw.scanner.as_ref().map(|s| s.rate_hz)
            && !(rate.is_finite() && rate > 0.0 && rate <= 10_000.0)
        {
            return Err(ConfigError::format(
                path,
                "scanner.rate_hz",
                format!("must be in (0, 10000], got {rate}"),
            ));
        }
        for (name, v) in raw.scanner.as_ref().map_or(&no_views, |s| &s.views) {
            let iso = v.capture_from_view.to_iso().map_err(|m| {
                ConfigError::format(path, format!("scanner.views.{name}.capture_from_view"), m)
            })?;
            views.insert(name.clone(), iso);
        }
        let (capture_from_mocap, offset) = match &raw.mocap {
            Some(m) => {
                let iso = m
                    .capture_from_mocap
                    .to_iso()
                    .map_err(|e| ConfigError::format(path, "mocap.capture_from_mocap", e))?;
                if !m.time_offset_s.is_finite() {
                    return Err(ConfigError::format(
                        path,
                        "mocap.time_offset_s",
                        "must be finite",
                    ));
                }
                if m.up_axis.is_some() && raw.scanner.is_some() {
                    return Err(ConfigError::format(
                        path,
                        "mocap.up_axis",
                        "a rig with a [scanner] table says which way is up there (scanner.up_axis)",
                    ));
                }
                (iso, m.time_offset_s)
            }
            None => (Iso3::identity(), 0.0),
        };
        Ok(Self {
            path: path.to_path_buf(),
            scanner_rate_hz: raw.scanner.as_ref().map(|s| s.rate_hz),
            scanner_to_m: raw
                .scanner
                .as_ref()
                .map_or(Units::default(), |s| s.units)
                .to_m(),
            up: raw
                .scanner
                .as_ref()
                .map(|s| s.up_axis)
                .or(raw.mocap.as_ref().and_then(|m| m.up_axis))
                .unwrap_or_default()
                .vector(),
            capture_from_view: views,
            capture_from_mocap,
            mocap_time_offset_s: offset,
            raw,
        })
    }

    /// The marker-set name or path, when the calibration names one.
    pub fn marker_set(&self) -> Option<&str> {
        self.raw
            .mocap
            .as_ref()
            .and_then(|m| m.marker_set.as_deref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn include_and_override() {
        let d = tempfile::tempdir().unwrap();
        write(
            d.path(),
            "rig.toml",
            "[scanner]\nrate_hz = 50.0\nunits = \"mm\"\n[mocap]\ntime_offset_s = 0.5\n",
        );
        let p = write(
            d.path(),
            "calib.toml",
            "include = \"rig.toml\"\n[mocap]\ntime_offset_s = 0.25\n",
        );
        let c = Calibration::load(&p).unwrap();
        assert_eq!(c.scanner_rate_hz, Some(50.0));
        assert_eq!(c.scanner_to_m, 0.001);
        assert_eq!(c.mocap_time_offset_s, 0.25);
    }

    #[test]
    fn validation_errors_name_the_field() {
        let d = tempfile::tempdir().unwrap();
        let cases = [
            ("[scanner]\nrate_hz = -5.0\n", "scanner.rate_hz"),
            ("[scanner]\nrate_hz = 50.0\nbogus = 1\n", "bogus"),
            ("[scanner]\nrate_hz = 50.0\nunits = \"inch\"\n", "inch"),
            (
                "[scanner]\nrate_hz = 50.0\n[mocap.capture_from_mocap]\nrotation = [[1,0,0],[0,2,0],[0,0,1]]\ntranslation_m = [0,0,0]\n",
                "mocap.capture_from_mocap",
            ),
            (
                "[scanner]\nrate_hz = 50.0\n[mocap.capture_from_mocap]\nrotation = [[1,0,0],[0,1,0],[0,0,-1]]\ntranslation_m = [0,0,0]\n",
                "reflection",
            ),
            (
                "[scanner]\nrate_hz = 50.0\n[scanner.views.cam1.capture_from_view]\nrotation = [[0,1,0],[1,0,0],[0,0,1]]\ntranslation_m = [0,0,0]\n",
                "reflection",
            ),
            (
                "include = \"calib.toml\"\n[scanner]\nrate_hz = 50.0\n",
                "include",
            ),
            ("[scanner\nrate_hz = 50.0\n", "calib.toml"),
            (
                "[scanner]\nrate_hz = 50.0\n[mocap]\nup_axis = \"+y\"\n",
                "mocap.up_axis",
            ),
        ];
        for (text, needle) in cases {
            let p = write(d.path(), "calib.toml", text);
            let e = Calibration::load(&p).unwrap_err().to_string();
            assert!(
                e.contains(needle) && e.contains("calib.toml"),
                "{text:?} -> {e}"
            );
        }
    }

    #[test]
    fn rotation_about_z_is_accepted() {
        let (s, c) = (0.6f64, 0.8f64);
        let r = RigidToml {
            rotation: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
            translation_m: [1.0, 2.0, 3.0],
        };
        let iso = r.to_iso().unwrap();
        let p = iso * crate::math::Point3::new(1.0, 0.0, 0.0);
        assert!((p - crate::math::Point3::new(1.8, 2.6, 3.0)).norm() < 1e-6);
    }
}
