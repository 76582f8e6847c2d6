//! The vertical axis of a markers-only capture, read from the markers themselves: a C3D file
//! need not be Z-up (BTS and some Vicon and Motion Analysis labs write Y-up files), and without
//! scans nothing else in the capture says which way is up.
//!
//! An upright body is taller than it is wide or deep, also mid-stride: per frame, the extent of
//! the markers seen along each axis of the capture frame is taken, and the axis of the largest
//! median extent is the vertical when it is clearly the largest ([`MIN_RATIO`] × the next, at
//! least [`MIN_EXTENT_M`]). Its sign puts the markers above the floor: gait labs put the origin
//! on the floor, so the markers' median height must be clearly positive along the axis
//! ([`MIN_HEIGHT_M`]), else the detection gives nothing.

use crate::capture::MarkerTracks;
use crate::capture::calib::Axis;

/// The vertical's median extent over the next axis's, at least.
pub const MIN_RATIO: f32 = 1.3;
/// The vertical's median per-frame extent (m), at least (a pelvis-and-legs set spans ≈ 0.9 m).
pub const MIN_EXTENT_M: f32 = 0.5;
/// The markers' median position along the vertical (m), at least, for its sign.
pub const MIN_HEIGHT_M: f32 = 0.2;
/// Fewest markers seen in a frame for the frame to count.
const MIN_MARKERS: usize = 4;
/// A point that moves less than this over the whole file (m) is fixed to the lab …
const FIXED_M: f32 = 0.01;
/// … and left out when a marker moves more than this (m): a static trial keeps every point.
const MOVING_M: f32 = 0.2;
/// Frames looked at, at most (evenly spaced over the file).
const MAX_FRAMES: usize = 400;

/// What the markers say about the vertical.
#[derive(Debug, Clone, PartialEq)]
pub struct Vertical {
    /// The axis found.
    pub axis: Axis,
    /// Median per-frame extent of the markers along X, Y and Z (m).
    pub extent_m: [f32; 3],
    /// Median position of the markers along the axis found (m, positive).
    pub height_m: f32,
    /// Frames used.
    pub frames: usize,
}

fn median(v: &mut [f32]) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// The vertical of `m` (capture frame), when the markers say it clearly.
pub fn detect_vertical(m: &MarkerTracks) -> Option<Vertical> {
    let n = m.labels.len();
    let frames = m.data.num_frames;
    let step = frames.div_ceil(MAX_FRAMES).max(1);
    // Each point's largest range over the file along an axis; fixed points (a lab frame's axes
    // exported as points) are left out when something moves.
    let range: Vec<f32> = (0..n)
        .map(|j| {
            if !m.used[j] {
                return 0.0;
            }
            let mut lo = [f32::MAX; 3];
            let mut hi = [f32::MIN; 3];
            for p in (0..frames).filter_map(|f| m.position(f, j)) {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f32::max)
        })
        .collect();
    let moving = range.iter().any(|r| *r > MOVING_M);
    let counts = |j: usize| m.used[j] && (!moving || range[j] >= FIXED_M);
    let mut ext: [Vec<f32>; 3] = Default::default();
    let mut centre: [Vec<f32>; 3] = Default::default();
    for f in (0..frames).step_by(step) {
        let pts: Vec<[f32; 3]> = (0..n)
            .filter(|&j| counts(j))
            .filter_map(|j| m.position(f, j))
            .collect();
        if pts.len() < MIN_MARKERS {
            continue;
        }
        for a in 0..3 {
            let mut c: Vec<f32> = pts.iter().map(|p| p[a]).collect();
            let lo = c.iter().copied().fold(f32::MAX, f32::min);
            let hi = c.iter().copied().fold(f32::MIN, f32::max);
            ext[a].push(hi - lo);
            centre[a].push(median(&mut c));
        }
    }
    let used = ext[0].len();
    if used == 0 {
        return None;
    }
    let extent_m: [f32; 3] = std::array::from_fn(|a| median(&mut ext[a]));
    let mut order = [0usize, 1, 2];
    order.sort_by(|a, b| extent_m[*b].total_cmp(&extent_m[*a]));
    let (best, next) = (order[0], order[1]);
    if extent_m[best] < MIN_EXTENT_M || extent_m[best] < MIN_RATIO * extent_m[next] {
        return None;
    }
    let h = median(&mut centre[best]);
    if h.abs() < MIN_HEIGHT_M {
        return None;
    }
    let axis = match (best, h > 0.0) {
        (0, true) => Axis::PosX,
        (0, false) => Axis::NegX,
        (1, true) => Axis::PosY,
        (1, false) => Axis::NegY,
        (_, true) => Axis::PosZ,
        (_, false) => Axis::NegZ,
    };
    Some(Vertical {
        axis,
        extent_m,
        height_m: h.abs(),
        frames: used,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::c3d::parse_c3d;
    use crate::io::c3d_write::{C3dMarkers, encode_c3d};

    /// A walker's markers (head, shoulders, pelvis, knees, feet at their heights, 0.15 m either
    /// side) going 1 m/s along x for 2 s at 50 Hz, Z up, then mapped by `to_frame`; `fixed`
    /// adds points that never move (a lab frame exported as points).
    fn walker(to_frame: impl Fn([f32; 3]) -> [f32; 3], fixed: &[[f32; 3]]) -> MarkerTracks {
        let body: [(f32, f32); 9] = [
            (1.70, 0.0),
            (1.45, 0.15),
            (1.45, -0.15),
            (0.95, 0.12),
            (0.95, -0.12),
            (0.50, 0.10),
            (0.50, -0.10),
            (0.05, 0.10),
            (0.05, -0.10),
        ];
        let frames = 100;
        let n = body.len() + fixed.len();
        let labels: Vec<String> = (0..n).map(|i| format!("M{i}")).collect();
        let mut positions = Vec::new();
        for f in 0..frames {
            let x = f as f32 * 0.02;
            for (k, (h, side)) in body.iter().enumerate() {
                // Feet and knees swing ±0.3 m about the pelvis, in opposition.
                let swing = if k >= 5 {
                    0.3 * (f as f32 * 0.2).sin() * side.signum()
                } else {
                    0.0
                };
                positions.push(to_frame([x + swing, *side, *h]));
            }
            positions.extend(fixed.iter().copied());
        }
        let valid = vec![true; positions.len()];
        let bytes = encode_c3d(&C3dMarkers {
            labels: &labels,
            positions_m: &positions,
            valid: &valid,
            rate_hz: 50.0,
            first_frame: 1,
            company: "test",
            software: "test",
        })
        .expect("encode");
        let data = parse_c3d(&bytes, std::path::Path::new("mem.c3d")).expect("parse");
        MarkerTracks {
            labels: data.labels.clone(),
            used: vec![true; n],
            positions_m: data.positions_m.clone(),
            time_offset_s: 0.0,
            data,
        }
    }

    #[test]
    fn the_vertical_is_the_axis_the_body_stands_along_with_the_floor_below() {
        let z = detect_vertical(&walker(|p| p, &[])).expect("z up");
        assert_eq!(z.axis, Axis::PosZ);
        assert!((z.extent_m[2] - 1.65).abs() < 0.01, "{z:?}");
        // Y up (a BTS-style file): height along y, the walker's left along −z.
        let y = detect_vertical(&walker(|[x, l, h]| [x, h, -l], &[])).expect("y up");
        assert_eq!(y.axis, Axis::PosY);
        // Upside down: the floor above the markers.
        let down = detect_vertical(&walker(|[x, l, h]| [x, -l, -h], &[])).expect("z down");
        assert_eq!(down.axis, Axis::NegZ);
    }

    #[test]
    fn points_fixed_to_the_lab_do_not_count_and_an_unclear_vertical_gives_nothing() {
        // The lab's axes as points 0.15 m from an origin 1.5 m behind the walker's path: with
        // them the per-frame extent along x would be the largest.
        let behind = |[x, l, h]: [f32; 3]| [x + 1.5, l, h];
        let fixed = [[0.15, 0.0, 0.0], [0.0, 0.15, 0.0], [0.0, 0.0, 0.15]];
        let v = detect_vertical(&walker(behind, &fixed)).expect("z up");
        assert_eq!(v.axis, Axis::PosZ, "{v:?}");
        // A body as wide as it is tall (1.5 m from side to side): no clear vertical.
        assert!(detect_vertical(&walker(|[x, l, h]| [x, 5.0 * l, h], &[])).is_none());
        // Shorter than a pelvis-and-legs set (0.41 m): no vertical either.
        assert!(detect_vertical(&walker(|[x, l, h]| [x, l / 4.0, h / 4.0], &[])).is_none());
        // Standing on the origin's level: a median height under 0.2 m gives no sign.
        assert!(detect_vertical(&walker(|[x, l, h]| [x, l, h - 0.9], &[])).is_none());
    }
}
