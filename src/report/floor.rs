//! The floor a segment's scans show ([`crate::fit::floor`], the one the fit keeps the body on),
//! and how the fitted body stands on it: the fitted mesh's lowest vertex above it per slot.
//! Nothing is estimated without scans.

use serde::Serialize;

use crate::fit::floor::{floor_height, height, up_axis};
use crate::fit::{Rendered, SegmentFit};

/// A lowest vertex further than this from the floor (m) is reported: the body goes through the
/// floor or floats above it.
pub(crate) const FLOOR_TOLERANCE_M: f64 = 0.03;

/// The floor of a segment and the fitted body's lowest vertex relative to it.
#[derive(Debug, Clone, Serialize)]
pub struct FloorReport {
    /// Height of the floor along the capture's up axis (m): the scans' lowest points
    /// ([`crate::fit::floor`]).
    pub height_m: f64,
    /// Slots whose scan set it.
    pub slots: usize,
    /// The fitted mesh's lowest vertex above the floor (mm), over the slots with a mesh: the
    /// lowest, the median and the highest (negative: through the floor).
    pub lowest_vertex_mm: [f64; 3],
    /// Slots whose lowest vertex is more than [`FLOOR_TOLERANCE_M`] from the floor.
    pub slots_off_floor: usize,
}

fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// The floor and the lowest vertices of a fitted segment; `None` without scans or meshes.
pub(crate) fn floor_report(fit: &SegmentFit, rendered: &Rendered) -> Option<FloorReport> {
    let up = up_axis(&fit.up);
    let (floor, slots) = floor_height(&fit.data.scans, &up)?;
    let mut lowest = lowest_above(&rendered.meshes, &up, floor);
    let off = lowest
        .iter()
        .filter(|d| d.abs() > FLOOR_TOLERANCE_M * 1000.0)
        .count();
    let mid = median(&mut lowest)?;
    Some(FloorReport {
        height_m: floor,
        slots,
        lowest_vertex_mm: [lowest[0], mid, lowest[lowest.len() - 1]],
        slots_off_floor: off,
    })
}

/// Each mesh's lowest vertex above `floor` along `up` (mm).
fn lowest_above(meshes: &[Vec<[f32; 3]>], up: &[f64; 3], floor: f64) -> Vec<f64> {
    meshes
        .iter()
        .filter_map(|v| {
            v.iter()
                .map(|p| height(p, up))
                .min_by(f64::total_cmp)
                .map(|h| (h - floor) * 1000.0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_body_is_measured_from_the_floor() {
        // Y up, the floor at 0.1: a body whose lowest vertex is 5 mm through it, one 50 mm above.
        let up = [0.0, 1.0, 0.0];
        let meshes = vec![
            vec![[0.0, 0.095, 0.0], [0.0, 1.0, 0.0]],
            vec![[0.0, 0.15, 0.0], [0.0, 1.2, 0.0]],
        ];
        let d = lowest_above(&meshes, &up, 0.1);
        assert!(
            (d[0] + 5.0).abs() < 1e-3 && (d[1] - 50.0).abs() < 1e-3,
            "{d:?}"
        );
    }
}
