//! The rigid-body fill of a capture program: three donor markers recorded through the gap — the
//! three whose distance to the gapped marker varies least over the trial — carry the marker as if
//! the four were one rigid body. Its coordinates in the donors' frame are taken at the recorded
//! frames that bound the gap and blended linearly across it (held at a gap's recorded end only).

use super::{Trajectories, dist3, lerp3};

/// Donors closer to a line than this (m, the triangle's smallest height) do not span a frame.
const MIN_SPREAD_M: f64 = 0.01;

/// A frame spanned by three points: origin and orthonormal axes.
struct Frame {
    origin: [f64; 3],
    axes: [[f64; 3]; 3],
}

impl Frame {
    fn from_points(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> Option<Self> {
        let sub = |p: [f64; 3], q: [f64; 3]| [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        let cross = |u: [f64; 3], v: [f64; 3]| {
            [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ]
        };
        let norm = |u: [f64; 3]| (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        let (ab, ac) = (sub(b, a), sub(c, a));
        let area2 = norm(cross(ab, ac));
        let longest = norm(ab).max(norm(ac)).max(dist3(b, c));
        if longest <= 0.0 || area2 / longest < MIN_SPREAD_M {
            return None;
        }
        let e1 = ab.map(|v| v / norm(ab));
        let n = cross(ab, ac);
        let e3 = n.map(|v| v / norm(n));
        let e2 = cross(e3, e1);
        Some(Self {
            origin: a,
            axes: [e1, e2, e3],
        })
    }

    fn local(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [
            p[0] - self.origin[0],
            p[1] - self.origin[1],
            p[2] - self.origin[2],
        ];
        self.axes.map(|e| e[0] * d[0] + e[1] * d[1] + e[2] * d[2])
    }

    fn global(&self, l: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|c| {
            self.origin[c] + (0..3).map(|k| self.axes[k][c] * l[k]).sum::<f64>()
        })
    }
}

/// Standard deviation of the distance between two markers over the frames both are recorded
/// (`None` under three such frames).
fn distance_spread(t: &Trajectories, m: usize, k: usize) -> Option<f64> {
    let d: Vec<f64> = (0..t.frames)
        .filter_map(|f| Some(dist3(t.get(f, m)?, t.get(f, k)?)))
        .collect();
    if d.len() < 3 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    Some((d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt())
}

/// Fills every gap of `t` that three donors span, the donors chosen per gap. Gaps without such
/// donors, or without a frame where the marker and its donors are all recorded, stay gaps.
pub fn rigid_fill(t: &Trajectories) -> Trajectories {
    rigid_fill_markers(t, &(0..t.markers).collect::<Vec<_>>())
}

/// [`rigid_fill`] of the gaps of `markers` only.
pub fn rigid_fill_markers(t: &Trajectories, markers: &[usize]) -> Trajectories {
    let mut out = t.clone();
    let spreads: Vec<Vec<Option<f64>>> = (0..t.markers)
        .map(|m| {
            (0..t.markers)
                .map(|k| {
                    (k != m && markers.contains(&m))
                        .then(|| distance_spread(t, m, k))
                        .flatten()
                })
                .collect()
        })
        .collect();
    for g in t.gaps().into_iter().filter(|g| markers.contains(&g.marker)) {
        let m = g.marker;
        let mut candidates: Vec<(f64, usize)> = (0..t.markers)
            .filter(|&k| (g.start..g.end).all(|f| t.get(f, k).is_some()))
            .filter_map(|k| spreads[m][k].map(|s| (s, k)))
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let Some(donors) = spanning_triple(t, &candidates, g.start, g.end) else {
            continue;
        };
        let frame_at = |f: usize| -> Option<Frame> {
            Frame::from_points(
                t.get(f, donors[0])?,
                t.get(f, donors[1])?,
                t.get(f, donors[2])?,
            )
        };
        let reference = |f: usize| Some((f, frame_at(f)?.local(t.get(f, m)?)));
        let before = (0..g.start).rev().find_map(reference);
        let after = (g.end..t.frames).find_map(reference);
        for f in g.start..g.end {
            let local = match (before, after) {
                (Some((fb, lb)), Some((fa, la))) => {
                    lerp3(lb, la, (f - fb) as f64 / (fa - fb) as f64)
                }
                (Some((_, l)), None) | (None, Some((_, l))) => l,
                (None, None) => break,
            };
            if let Some(fr) = frame_at(f) {
                out.set(f, m, fr.global(local));
            }
        }
    }
    out
}

/// The first three candidates (in order) that span a frame at the gap's first frame.
fn spanning_triple(
    t: &Trajectories,
    candidates: &[(f64, usize)],
    start: usize,
    end: usize,
) -> Option<[usize; 3]> {
    let at = |k: usize| t.get(start.min(end.saturating_sub(1)), k);
    let c: Vec<usize> = candidates.iter().map(|c| c.1).collect();
    for a in 0..c.len() {
        for b in a + 1..c.len() {
            for d in b + 1..c.len() {
                if Frame::from_points(at(c[a])?, at(c[b])?, at(c[d])?).is_some() {
                    return Some([c[a], c[b], c[d]]);
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rigid_cluster_is_filled_exactly_and_the_varying_marker_is_not_a_donor() {
        let local = [
            [0.0, 0.0, 0.0],
            [0.1, 0.0, 0.0],
            [0.0, 0.12, 0.0],
            [0.0, 0.0, 0.09],
            [0.05, 0.05, 0.05],
        ];
        let mut t = Trajectories::empty(100, 6);
        for f in 0..100 {
            let a = f as f64 * 0.03;
            let (s, c) = a.sin_cos();
            let at = |p: [f64; 3]| {
                [
                    0.5 * a + c * p[0] - s * p[2],
                    p[1],
                    1.0 + s * p[0] + c * p[2],
                ]
            };
            for (m, p) in local.iter().enumerate() {
                t.set(f, m, at(*p));
            }
            // A marker sliding on its own: its distances change, so it is never chosen.
            t.set(f, 5, at([0.2 * (f as f64 * 0.2).sin(), 0.3, 0.0]));
        }
        let truth = t.clone();
        for f in 40..70 {
            t.clear(f, 4);
        }
        let filled = rigid_fill(&t);
        for f in 40..70 {
            let e = dist3(
                filled.get(f, 4).expect("filled"),
                truth.get(f, 4).expect("truth"),
            );
            assert!(e < 1e-9, "frame {f}: {e}");
        }
    }

    #[test]
    fn collinear_donors_fill_nothing() {
        let mut t = Trajectories::empty(20, 4);
        for f in 0..20 {
            for m in 0..3 {
                t.set(f, m, [m as f64 * 0.1, 0.0, f as f64 * 0.01]);
            }
            t.set(f, 3, [0.0, 0.1, f as f64 * 0.01]);
        }
        for f in 5..10 {
            t.clear(f, 3);
        }
        assert_eq!(rigid_fill(&t), t);
    }
}
