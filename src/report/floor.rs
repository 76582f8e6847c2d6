//! The floor a segment's scans show, and how the fitted body stands on it: the floor's height
//! along the capture's up axis, from the lowest scan points of each slot (a low percentile, so
//! that a stray point does not set it), and the fitted mesh's lowest vertex above it per slot.
//! Nothing is estimated without scans.

use serde::Serialize;

use crate::fit::{Rendered, SegmentFit};

/// Share of a slot's scan points below its lowest-point height (outliers under the floor).
const LOW_PERCENTILE: f64 = 0.005;

/// A lowest vertex further than this from the floor (m) is reported: the body goes through the
/// floor or floats above it.
pub(crate) const FLOOR_TOLERANCE_M: f64 = 0.03;

/// The floor of a segment and the fitted body's lowest vertex relative to it.
#[derive(Debug, Clone, Serialize)]
pub struct FloorReport {
    /// Height of the floor along the capture's up axis (m): the median over the slots with a scan
    /// of their lowest points.
    pub height_m: f64,
    /// Slots whose scan set it.
    pub slots: usize,
    /// The fitted mesh's lowest vertex above the floor (mm), over the slots with a mesh: the
    /// lowest, the median and the highest (negative: through the floor).
    pub lowest_vertex_mm: [f64; 3],
    /// Slots whose lowest vertex is more than [`FLOOR_TOLERANCE_M`] from the floor.
    pub slots_off_floor: usize,
}

/// The capture's up axis of a fit (the third column of its up rotation).
fn up_of(fit: &SegmentFit) -> [f64; 3] {
    std::array::from_fn(|i| f64::from(fit.up[i][2]))
}

fn height(p: &[f32; 3], up: &[f64; 3]) -> f64 {
    (0..3).map(|i| f64::from(p[i]) * up[i]).sum()
}

fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// The floor and the lowest vertices of a fitted segment; `None` without scans or meshes.
pub(crate) fn floor_report(fit: &SegmentFit, rendered: &Rendered) -> Option<FloorReport> {
    let up = up_of(fit);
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

/// The floor's height along `up`: the median over the slots with points of their lowest points
/// (a low percentile), and how many slots set it.
fn floor_height(scans: &[Option<Vec<[f32; 3]>>], up: &[f64; 3]) -> Option<(f64, usize)> {
    let mut lows: Vec<f64> = scans
        .iter()
        .flatten()
        .filter(|pts| !pts.is_empty())
        .map(|pts| {
            let mut h: Vec<f64> = pts.iter().map(|p| height(p, up)).collect();
            let k = ((h.len() - 1) as f64 * LOW_PERCENTILE).round() as usize;
            *h.select_nth_unstable_by(k, f64::total_cmp).1
        })
        .collect();
    let slots = lows.len();
    Some((median(&mut lows)?, slots))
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
    fn the_floor_is_the_scans_lowest_points_and_the_body_is_measured_from_it() {
        // Y up: each slot has points on a floor at y = 0.1 and on a body above it, and one stray
        // point far below; one slot has no scan.
        let up = [0.0, 1.0, 0.0];
        let slot = |k: usize| -> Vec<[f32; 3]> {
            let mut p: Vec<[f32; 3]> = (0..400)
                .map(|i| {
                    [
                        i as f32 * 0.01,
                        0.1 + (i % 200) as f32 * 0.01,
                        k as f32 * 0.01,
                    ]
                })
                .collect();
            p.push([0.0, -2.0, 0.0]);
            p
        };
        let scans = vec![Some(slot(0)), None, Some(slot(2)), Some(slot(3))];
        let (floor, slots) = floor_height(&scans, &up).unwrap();
        assert_eq!(slots, 3);
        assert!((floor - 0.1).abs() < 1e-6, "floor at {floor}");
        // A body whose lowest vertex is 5 mm through the floor, one 50 mm above it.
        let meshes = vec![
            vec![[0.0, 0.095, 0.0], [0.0, 1.0, 0.0]],
            vec![[0.0, 0.15, 0.0], [0.0, 1.2, 0.0]],
        ];
        let d = lowest_above(&meshes, &up, floor);
        assert!(
            (d[0] + 5.0).abs() < 1e-3 && (d[1] - 50.0).abs() < 1e-3,
            "{d:?}"
        );
        assert_eq!(floor_height(&[None, Some(Vec::new())], &up), None);
    }
}
