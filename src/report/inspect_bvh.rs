//! `inspect FILE.bvh`: how a BVH file imports — the joint mapping (which joints were made up), the
//! reference pose, axes, units and clock — and what the import kept (speed, foot contact).

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::body::model::{BodyModel, JOINT_NAMES};
use crate::error::Error;
use crate::io::bvh::read_bvh;
use crate::motion::bvh_check::ClipCheck;
use crate::motion::retarget::{BvhImport, retarget};

/// One body-model joint and where it comes from.
#[derive(Debug, Clone, Serialize)]
pub struct MappedJoint {
    /// Body-model joint.
    pub joint: String,
    /// The file joint (or `a..b@t` between two joints, `tip(a)` the end of a bone).
    pub source: String,
    /// Made up from other joints.
    pub made_up: bool,
}

/// Summary of a BVH import.
#[derive(Debug, Clone, Serialize)]
pub struct BvhSummary {
    /// The file.
    pub file: String,
    /// Joints in the hierarchy.
    pub joints: usize,
    /// Naming convention recognised.
    pub convention: String,
    /// Prefix or namespace removed from the names.
    pub stripped_prefix: Option<String>,
    /// `rest pose` or `frame N` (0-based).
    pub reference_pose: String,
    /// The file's up axis.
    pub up: String,
    /// Metres per file unit.
    pub unit_m: f32,
    /// Skeleton height (m).
    pub height_m: f32,
    /// Body-model / source leg length.
    pub leg_ratio: f32,
    /// Rate declared by the Frame Time (Hz).
    pub declared_rate_hz: f64,
    /// Mapping, in body-model joint order.
    pub mapping: Vec<MappedJoint>,
    /// Speed, stride and foot contact, source vs retargeted.
    pub check: ClipCheck,
}

/// Imports a BVH file and summarises it.
///
/// # Errors
/// The file cannot be read or its skeleton cannot be imported.
pub fn inspect_bvh(path: &Path, opts: &BvhImport) -> Result<(BvhSummary, Vec<String>), Error> {
    let model = BodyModel::shipped()?;
    let bvh = read_bvh(path)?;
    let r = retarget(&bvh, path, &model, opts)?;
    let check = ClipCheck::of(&bvh, &r, &model);
    let names = r.map.describe(&bvh);
    let mapping = JOINT_NAMES
        .iter()
        .enumerate()
        .map(|(j, n)| MappedJoint {
            joint: (*n).to_string(),
            source: names[j].clone(),
            made_up: r.map.is_made_up(j),
        })
        .collect();
    Ok((
        BvhSummary {
            file: path.display().to_string(),
            joints: bvh.joints.len(),
            convention: r.family.clone(),
            stripped_prefix: r.map.stripped.clone(),
            reference_pose: r
                .reference_frame
                .map_or_else(|| "rest pose".to_string(), |f| format!("frame {f}")),
            up: r.up.clone(),
            unit_m: r.unit_m,
            height_m: r.source_height_m,
            leg_ratio: r.leg_ratio,
            declared_rate_hz: r.declared_rate_hz,
            mapping,
            check,
        },
        r.notes.into_iter().chain(r.warnings).collect(),
    ))
}

impl BvhSummary {
    /// Human summary.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let c = &self.check;
        let _ = writeln!(out, "bvh      {}", self.file);
        let _ = writeln!(
            out,
            "  {} joints, {} convention{}; reference {}; up {}; {} m per unit, {:.2} m tall",
            self.joints,
            self.convention,
            self.stripped_prefix
                .as_ref()
                .map_or(String::new(), |p| format!(" (prefix {p:?} removed)")),
            self.reference_pose,
            self.up,
            self.unit_m,
            self.height_m
        );
        let _ = writeln!(
            out,
            "  {} frames at {} Hz (declared {} Hz); stride {}; {} gait cycles",
            c.frames,
            c.rate_hz,
            self.declared_rate_hz,
            c.stride_s
                .map_or("none found".to_string(), |s| format!("{s:.2} s")),
            c.cycles
        );
        let _ = writeln!(
            out,
            "  speed {:.2} m/s = {:.2} legs/s (source {:.2} m/s = {:.2} legs/s; leg ratio {:.3})",
            c.speed_m_s, c.speed_legs_s, c.source_speed_m_s, c.source_speed_legs_s, self.leg_ratio
        );
        let _ = writeln!(
            out,
            "  stance-foot travel {:.1} mm per stride (source {:.1})",
            c.skate_mm, c.source_skate_mm
        );
        let _ = writeln!(
            out,
            "  lowest vertex height std {:.1} mm ({:.1} after the simulator's contact clean-up)",
            c.lowest_std_mm, c.cleaned_lowest_std_mm
        );
        for m in &self.mapping {
            let _ = writeln!(
                out,
                "  {:<15} {}{}",
                m.joint,
                m.source,
                if m.made_up { "  (made up)" } else { "" }
            );
        }
        out
    }
}
