//! The cubic-spline fill a capture program offers: an interpolating cubic spline ("not-a-knot"
//! ends, so a cubic trajectory is reproduced exactly) through the recorded samples on both sides
//! of a gap, evaluated inside it.

use nalgebra::{DMatrix, DVector};

use super::Trajectories;

/// Recorded samples taken on each side of a gap: as many frames as the gap is long, at least
/// this many.
pub const MIN_SIDE_FRAMES: usize = 3;

/// The interpolating cubic spline through `(times[i], values[i])` (increasing times) at `at`:
/// not-a-knot ends from 4 samples, the parabola through 3, the line through 2; `None` with fewer
/// samples or times that do not increase.
pub fn spline_through(times: &[f64], values: &[[f64; 3]], at: &[f64]) -> Option<Vec<[f64; 3]>> {
    let n = times.len();
    if n < 2 || values.len() != n || times.windows(2).any(|w| w[1] <= w[0]) {
        return None;
    }
    let second = second_derivatives(times, values)?;
    Some(
        at.iter()
            .map(|&t| {
                let i = times[..n - 1]
                    .partition_point(|&x| x <= t)
                    .saturating_sub(1)
                    .min(n - 2);
                let h = times[i + 1] - times[i];
                let (a, b) = (times[i + 1] - t, t - times[i]);
                std::array::from_fn(|c| {
                    let (m0, m1) = (second[(i, c)], second[(i + 1, c)]);
                    m0 * a.powi(3) / (6.0 * h)
                        + m1 * b.powi(3) / (6.0 * h)
                        + (values[i][c] / h - m0 * h / 6.0) * a
                        + (values[i + 1][c] / h - m1 * h / 6.0) * b
                })
            })
            .collect(),
    )
}

/// The spline's second derivative at every sample (n × 3).
fn second_derivatives(t: &[f64], y: &[[f64; 3]]) -> Option<DMatrix<f64>> {
    let n = t.len();
    if n == 2 {
        return Some(DMatrix::zeros(2, 3));
    }
    if n == 3 {
        // The parabola: one constant second derivative.
        let d = |i: usize, c: usize| (y[i + 1][c] - y[i][c]) / (t[i + 1] - t[i]);
        return Some(DMatrix::from_fn(3, 3, |_, c| {
            2.0 * (d(1, c) - d(0, c)) / (t[2] - t[0])
        }));
    }
    let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut rhs = DMatrix::<f64>::zeros(n, 3);
    // Not-a-knot: the third derivative is continuous at the second and the last-but-one sample.
    a[(0, 0)] = h[1];
    a[(0, 1)] = -(h[0] + h[1]);
    a[(0, 2)] = h[0];
    a[(n - 1, n - 3)] = h[n - 2];
    a[(n - 1, n - 2)] = -(h[n - 3] + h[n - 2]);
    a[(n - 1, n - 1)] = h[n - 3];
    for i in 1..n - 1 {
        a[(i, i - 1)] = h[i - 1];
        a[(i, i)] = 2.0 * (h[i - 1] + h[i]);
        a[(i, i + 1)] = h[i];
        for c in 0..3 {
            rhs[(i, c)] =
                6.0 * ((y[i + 1][c] - y[i][c]) / h[i] - (y[i][c] - y[i - 1][c]) / h[i - 1]);
        }
    }
    let lu = a.lu();
    let mut out = DMatrix::zeros(n, 3);
    for c in 0..3 {
        let col: DVector<f64> = lu.solve(&rhs.column(c).into_owned())?;
        out.set_column(c, &col);
    }
    Some(out)
}

/// Every gap bounded on both sides by at least two recorded samples, filled by the spline
/// through the recorded samples within the gap's length (at least [`MIN_SIDE_FRAMES`]) on each
/// side. Returns the filled trajectories; gaps it cannot bridge stay gaps.
pub fn spline_fill(t: &Trajectories) -> Trajectories {
    spline_fill_markers(t, &(0..t.markers).collect::<Vec<_>>())
}

/// [`spline_fill`] of the gaps of `markers` only.
pub fn spline_fill_markers(t: &Trajectories, markers: &[usize]) -> Trajectories {
    let mut out = t.clone();
    for g in t.gaps().into_iter().filter(|g| markers.contains(&g.marker)) {
        if !g.interior(t.frames) {
            continue;
        }
        let side = g.len().max(MIN_SIDE_FRAMES);
        let before = g.start.saturating_sub(side)..g.start;
        let after = g.end..(g.end + side).min(t.frames);
        let (mut times, mut values) = (Vec::new(), Vec::new());
        for f in before.clone().chain(after.clone()) {
            if let Some(p) = t.get(f, g.marker) {
                times.push(f as f64);
                values.push(p);
            }
        }
        let count = |r: std::ops::Range<usize>| r.filter(|&f| t.get(f, g.marker).is_some()).count();
        if count(before) < 2 || count(after) < 2 {
            continue;
        }
        let at: Vec<f64> = (g.start..g.end).map(|f| f as f64).collect();
        if let Some(filled) = spline_through(&times, &values, &at) {
            for (f, p) in (g.start..g.end).zip(filled) {
                out.set(f, g.marker, p);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cubic(t: f64) -> [f64; 3] {
        [
            0.5 + 0.1 * t - 0.02 * t * t + 0.001 * t.powi(3),
            -0.3 * t,
            1.0 + 0.004 * t * t,
        ]
    }

    #[test]
    fn a_cubic_trajectory_is_filled_exactly() {
        let mut t = Trajectories::empty(40, 1);
        for f in (0..40).filter(|f| !(15..24).contains(f)) {
            t.set(f, 0, cubic(f as f64));
        }
        let filled = spline_fill(&t);
        for f in 15..24 {
            let p = filled.get(f, 0).expect("filled");
            let e = super::super::dist3(p, cubic(f as f64));
            assert!(e < 1e-9, "frame {f}: {e}");
        }
        for f in (0..40).filter(|f| !(15..24).contains(f)) {
            assert_eq!(filled.get(f, 0), t.get(f, 0));
        }
    }

    #[test]
    fn gaps_at_the_ends_or_without_two_samples_a_side_stay_gaps() {
        let mut t = Trajectories::empty(20, 1);
        for f in [3, 4, 5, 6, 10, 15, 16] {
            t.set(f, 0, cubic(f as f64));
        }
        let filled = spline_fill(&t);
        assert!(filled.get(0, 0).is_none() && filled.get(19, 0).is_none());
        // 7..10 has one sample after it within reach (10), 11..15 one before it (10).
        assert!(filled.get(8, 0).is_none() && filled.get(12, 0).is_none());
        t.set(9, 0, cubic(9.0));
        // 7..9 now has 4, 5, 6 before and 9, 10 after.
        assert!(spline_fill(&t).get(8, 0).is_some());
    }

    #[test]
    fn few_samples_give_the_line_and_the_parabola() {
        let at = [0.5];
        let line = spline_through(&[0.0, 1.0], &[[0.0; 3], [2.0; 3]], &at).expect("line");
        assert!((line[0][0] - 1.0).abs() < 1e-12);
        let par = spline_through(&[0.0, 1.0, 2.0], &[[0.0; 3], [1.0; 3], [4.0; 3]], &at)
            .expect("parabola");
        assert!((par[0][1] - 0.25).abs() < 1e-12);
        assert!(spline_through(&[0.0, 0.0], &[[0.0; 3], [1.0; 3]], &at).is_none());
    }
}
