//! Initial alignment of a segment to the canonical frame (seed §6.1): the canonical frame has the
//! floor at z = 0, the root at the origin of the ground plane and facing −Y at the first slot.
//! `capture_from_canonical` is `p_c = U (R_z(yaw) p + t)`, with `U` the fixed rotation that takes
//! +Z to the rig's up axis. The estimate comes from the pelvis markers when there are some (their
//! centre; the heading from the left-right ASIS axis), else from the scans' or markers' centroid
//! and the direction of travel; when the heading is not known from anatomy, several hypotheses are
//! returned (along the travel and against it; eight compass headings for a body that stays in
//! place), and the fit keeps the one that explains the data best.

use crate::capture::resample::SlotData;
use crate::math::{Mat3, Vec3, na};

/// One initial alignment.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Alignment {
    /// Heading (radians) about the canonical vertical.
    pub yaw: f32,
    /// Translation (m) after the yaw, before `up`.
    pub translation: [f32; 3],
}

/// Pelvis marker labels of the shipped marker sets.
const PELVIS: [&str; 10] = [
    "LASI", "RASI", "LPSI", "RPSI", "SACR", "VSAC", "SS", "BD", "BG", "L.ASIS",
];

/// The rotation that takes +Z to `up`.
pub fn up_rotation(up: Vec3) -> Mat3 {
    na::Rotation3::rotation_between(&Vec3::z(), &up).map_or_else(
        || *na::Rotation3::from_axis_angle(&Vec3::x_axis(), std::f32::consts::PI).matrix(),
        |r| *r.matrix(),
    )
}

fn mean(points: &[[f32; 3]]) -> Option<Vec3> {
    if points.is_empty() {
        return None;
    }
    let s = points.iter().fold(Vec3::zeros(), |a, p| a + Vec3::from(*p));
    Some(s / points.len() as f32)
}

fn centre(data: &SlotData, k: usize, pelvis_only: bool) -> Option<Vec3> {
    let mut pts = Vec::new();
    if let Some(m) = &data.markers[k] {
        for (j, o) in m.iter().enumerate() {
            if let Some(p) = o
                && (!pelvis_only || PELVIS.contains(&data.marker_labels[j].as_str()))
            {
                pts.push(*p);
            }
        }
    }
    if pts.is_empty()
        && !pelvis_only
        && let Some(s) = &data.scans[k]
    {
        // Above-knee points approximate the trunk better than the whole cloud.
        let lo = s.iter().map(|p| p[2]).fold(f32::MAX, f32::min);
        pts.extend(s.iter().filter(|p| p[2] > lo + 0.7).copied());
        if pts.is_empty() {
            pts.extend(s.iter().copied());
        }
    }
    mean(&pts)
}

/// Candidate initial alignments, best guess first. `up` is the rig's up axis.
pub fn initial_alignments(data: &SlotData, up: Vec3) -> Vec<Alignment> {
    let u = up_rotation(up);
    let to_zup = |p: Vec3| u.transpose() * p;
    let filled = data.filled();
    let (first, last) = (filled[0], filled[filled.len() - 1]);
    let pelvis = centre(data, first, true).zip(centre(data, last, true));
    let (p0, p1) = pelvis
        .or_else(|| centre(data, first, false).zip(centre(data, last, false)))
        .unwrap_or((Vec3::zeros(), Vec3::zeros()));
    let (p0, p1) = (to_zup(p0), to_zup(p1));
    // Heading from the ASIS axis when both ASIS markers are seen.
    let asis = |k: usize| -> Option<Vec3> {
        let m = data.markers[k].as_ref()?;
        let idx = |l: &str| data.marker_labels.iter().position(|x| x == l);
        let (l, r) = (m[idx("LASI")?]?, m[idx("RASI")?]?);
        Some(to_zup(Vec3::from(l) - Vec3::from(r)))
    };
    let travel = p1 - p0;
    let travel_yaw = travel.x.atan2(-travel.y);
    let yaws: Vec<f32> = match asis(first) {
        Some(left) if left.norm() > 0.05 => {
            // Left axis (+X at rest) rotated by yaw: (cos, sin).
            vec![left.y.atan2(left.x)]
        }
        _ => {
            let moving = (travel.x * travel.x + travel.y * travel.y).sqrt() > 0.15;
            let base = if moving { travel_yaw } else { 0.0 };
            // Moving: facing the travel or its opposite; a body that travels sideways is a
            // side-step code of the start library at one of these two.
            let steps: &[f32] = if moving {
                &[0.0, std::f32::consts::PI]
            } else {
                const Q: f32 = std::f32::consts::FRAC_PI_4;
                &[0.0, Q, 2.0 * Q, 3.0 * Q, 4.0 * Q, -3.0 * Q, -2.0 * Q, -Q]
            };
            steps.iter().map(|s| base + s).collect()
        }
    };
    yaws.into_iter()
        .map(|yaw| Alignment {
            yaw,
            translation: [p0.x, p0.y, 0.0],
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn up_rotation_maps_z() {
        for up in [Vec3::z(), Vec3::y(), -Vec3::y(), -Vec3::z(), Vec3::x()] {
            assert!((up_rotation(up) * Vec3::z() - up).norm() < 1e-6);
        }
    }
}
