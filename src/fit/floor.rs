//! The floor the scans show and the fit's floor terms. The floor is the height, along the
//! capture's up axis, of the lowest scan points: each slot's [`SLOT_LOW_POINT`]-th lowest point
//! (a few stray points below do not set it), and of those a low quantile over the slots, so that
//! a hop or a raised foot in most slots does not lift it. Floor points, where the scanner sees the
//! floor, set it as well as the soles do where it does not.
//!
//! A term keeps the body out of it, added to the dense term at each slot with a scan: the squared
//! depth of every vertex under the floor. (A contact term pulling the lowest vertex onto the
//! scan's lowest point where the scan touches the floor was tried and dropped: it drew the body
//! away from the scans; see docs/experiments/2026-12-floor.md.)

use crate::math::Mat3;

/// The rank of the point that sets a slot's low height (the 5th lowest, or 0.1 % of the points
/// where that is more).
const SLOT_LOW_POINT: usize = 5;
/// Share of a slot's points below its low point at most.
const SLOT_LOW_SHARE: f64 = 0.001;
/// Quantile over the slots of their low heights that is the floor.
const FLOOR_QUANTILE: f64 = 0.1;
/// Weight of the floor term relative to the dense term's mean squared distance: the mean over
/// the body's vertices of their squared depth under the floor counts this many times.
const FLOOR_WEIGHT: f32 = 50.0;

/// The capture's up axis of an up rotation given by rows (its third column).
pub(crate) fn up_axis(up: &[[f32; 3]; 3]) -> [f64; 3] {
    std::array::from_fn(|i| f64::from(up[i][2]))
}

/// Height of `p` along `up`.
pub(crate) fn height(p: &[f32; 3], up: &[f64; 3]) -> f64 {
    (0..3).map(|i| f64::from(p[i]) * up[i]).sum()
}

/// A slot's low height along `up` (see the module's comment); `None` for no points.
fn slot_low(points: &[[f32; 3]], up: &[f64; 3]) -> Option<f64> {
    if points.is_empty() {
        return None;
    }
    let mut h: Vec<f64> = points.iter().map(|p| height(p, up)).collect();
    let by_share = ((h.len() - 1) as f64 * SLOT_LOW_SHARE).round() as usize;
    let k = (SLOT_LOW_POINT - 1).max(by_share).min(h.len() - 1);
    Some(*h.select_nth_unstable_by(k, f64::total_cmp).1)
}

/// The floor's height along `up` from the slots' scans, and how many slots set it; `None`
/// without a point.
pub(crate) fn floor_height(scans: &[Option<Vec<[f32; 3]>>], up: &[f64; 3]) -> Option<(f64, usize)> {
    let mut lows: Vec<f64> = scans
        .iter()
        .flatten()
        .filter_map(|pts| slot_low(pts, up))
        .collect();
    if lows.is_empty() {
        return None;
    }
    let k = ((lows.len() - 1) as f64 * FLOOR_QUANTILE).round() as usize;
    let floor = *lows.select_nth_unstable_by(k, f64::total_cmp).1;
    Some((floor, lows.len()))
}

/// The floor as the fit uses it: the up axis (f32) and the floor's height.
#[derive(Debug, Clone)]
pub struct Floor {
    up: [f32; 3],
    height: f32,
}

impl Floor {
    /// The floor of `scans` (per slot, capture frame) along `up`; `None` without a point.
    pub fn from_scans(scans: &[Option<Vec<[f32; 3]>>], up: &Mat3) -> Option<Self> {
        let axis: [f64; 3] = std::array::from_fn(|i| f64::from(up[(i, 2)]));
        let (h, _) = floor_height(scans, &axis)?;
        Some(Self {
            up: axis.map(|x| x as f32),
            height: h as f32,
        })
    }

    /// The floor term over one slot's vertices `verts` (capture frame): [`FLOOR_WEIGHT`] times
    /// the mean over them of their squared depth under the floor; its gradient times `scale` is
    /// added to `grad`. Returns the unscaled value.
    pub(crate) fn add_slot(&self, verts: &[[f32; 3]], scale: f32, grad: &mut [[f32; 3]]) -> f64 {
        if verts.is_empty() {
            return 0.0;
        }
        let up = self.up;
        let per_vertex = FLOOR_WEIGHT / verts.len() as f32;
        let mut value = 0.0f64;
        for (p, g) in verts.iter().zip(grad.iter_mut()) {
            let depth = self.height - (p[0] * up[0] + p[1] * up[1] + p[2] * up[2]);
            if depth > 0.0 {
                value += f64::from(per_vertex * depth * depth);
                let d = -2.0 * per_vertex * depth * scale;
                (0..3).for_each(|c| g[c] += d * up[c]);
            }
        }
        value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Y up: `n` floor points at `floor`, a body above it, `stray` points far below.
    fn slot(floor: f32, n: usize, stray: usize) -> Vec<[f32; 3]> {
        let mut p: Vec<[f32; 3]> = (0..n)
            .map(|i| [i as f32 * 0.01, floor, 0.0])
            .chain((0..400).map(|i| [0.0, floor + 0.05 + i as f32 * 0.004, 0.0]))
            .collect();
        p.extend((0..stray).map(|_| [0.0, -2.0, 0.0]));
        p
    }

    #[test]
    fn the_floor_is_the_scans_lowest_points_past_stray_ones_and_raised_feet() {
        let up = [0.0, 1.0, 0.0];
        // Seven slots on a floor at 0.1 (one of them with three stray points below), three in
        // the air (a hop: their lowest points 0.2 m up), one without a scan.
        let mut scans: Vec<Option<Vec<[f32; 3]>>> =
            (0..7).map(|_| Some(slot(0.1, 30, 0))).collect();
        scans[2] = Some(slot(0.1, 30, 3));
        scans.extend((0..3).map(|_| Some(slot(0.2, 0, 0))));
        scans.push(None);
        let (floor, slots) = floor_height(&scans, &up).unwrap();
        assert_eq!(slots, 10);
        assert!((floor - 0.1).abs() < 1e-6, "floor at {floor}");
        assert_eq!(floor_height(&[None, Some(Vec::new())], &up), None);
    }

    #[test]
    fn the_floor_term_pushes_a_sunk_body_up_and_leaves_the_rest() {
        // Z up (the identity up rotation), the floor at 0.
        let on = (0..20).map(|i| [i as f32 * 0.01, 0.0, 0.0]);
        let body = (0..200).map(|i| [0.0, 0.0, 0.1 + i as f32 * 0.01]);
        let scan: Vec<[f32; 3]> = on.chain(body).collect();
        let floor = Floor::from_scans(&[Some(scan)], &Mat3::identity()).unwrap();
        assert!(floor.height.abs() < 1e-6, "{floor:?}");
        // A vertex 20 mm through the floor: positive cost, its gradient pushes it up (descent
        // raises it), and the vertex above the floor gets none.
        let sunk = |z: f32| vec![[0.0, 0.0, z], [0.0, 0.0, 0.5]];
        let mut g = vec![[0.0f32; 3]; 2];
        let v = floor.add_slot(&sunk(-0.02), 1.0, &mut g);
        assert!(v > 0.0 && g[0][2] < 0.0 && g[1] == [0.0; 3], "{v} {g:?}");
        // A finite-difference check of the gradient.
        let f = |z: f32| floor.add_slot(&sunk(z), 1.0, &mut [[0.0f32; 3]; 2]);
        let fd = (f(-0.0199) - f(-0.0201)) / 0.0002;
        assert!(
            (fd - f64::from(g[0][2])).abs() < 1e-2 * fd.abs(),
            "{fd} vs {}",
            g[0][2]
        );
        // Standing on it or above it: no cost.
        let mut g = vec![[0.0f32; 3]; 2];
        assert_eq!(floor.add_slot(&sunk(0.01), 1.0, &mut g), 0.0);
        assert_eq!(g, vec![[0.0f32; 3]; 2]);
    }
}
