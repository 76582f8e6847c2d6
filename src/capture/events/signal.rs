//! Signal helpers of the event detection: gap bridging, smoothing, extrema, crossings.

use crate::math::Vec3;

/// `x` with runs of missing values of at most `max_len` between two present ones filled linearly.
pub(super) fn fill_gaps(x: &[Option<f64>], max_len: usize) -> Vec<Option<f64>> {
    let mut out = x.to_vec();
    let mut last: Option<usize> = None;
    for i in 0..x.len() {
        if let Some(b) = x[i] {
            if let Some(l) = last
                && i - l > 1
                && i - l - 1 <= max_len
                && let Some(a) = x[l]
            {
                for k in l + 1..i {
                    let u = (k - l) as f64 / (i - l) as f64;
                    out[k] = Some(a + (b - a) * u);
                }
            }
            last = Some(i);
        }
    }
    out
}

/// The first sub-frame position in `window` (frames) where `x` crosses `level` upward (`rising`)
/// or downward, interpolated linearly.
pub(super) fn crossing(
    x: &[Option<f64>],
    window: (f64, f64),
    level: f64,
    rising: bool,
) -> Option<f64> {
    if level.is_nan() || level <= 0.0 {
        return None;
    }
    let lo = window.0.max(1.0).floor() as usize;
    let hi = (window.1.ceil() as usize).min(x.len().saturating_sub(1));
    (lo..=hi).find_map(|g| {
        let (a, b) = (x[g - 1]?, x[g]?);
        let crossed = if rising {
            a <= level && b > level
        } else {
            a >= level && b < level
        };
        crossed.then(|| (g - 1) as f64 + (a - level) / (a - b))
    })
}

/// Centred moving average over ±`half` frames of the present values (a frame stays missing when
/// it is missing).
pub(super) fn smooth(x: &[Option<Vec3>], half: usize) -> Vec<Option<Vec3>> {
    (0..x.len())
        .map(|f| {
            x[f]?;
            let lo = f.saturating_sub(half);
            let hi = (f + half).min(x.len() - 1);
            let v: Vec<Vec3> = x[lo..=hi].iter().flatten().copied().collect();
            Some(v.iter().sum::<Vec3>() / v.len() as f32)
        })
        .collect()
}

pub(super) fn smooth_scalar(x: &[Option<f64>], half: usize) -> Vec<Option<f64>> {
    (0..x.len())
        .map(|f| {
            x[f]?;
            let lo = f.saturating_sub(half);
            let hi = (f + half).min(x.len() - 1);
            let v: Vec<f64> = x[lo..=hi].iter().flatten().copied().collect();
            Some(v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect()
}

/// Frames where `x` is the largest (`max`) or smallest value within ±`gap` frames (the window
/// cut at the ends of the data), observed throughout the window, a strict extremum of its ±2
/// neighbours, ahead of the pelvis for maxima (> 0) and behind it for minima (< 0).
pub(super) fn extrema(x: &[Option<f64>], gap: usize, max: bool) -> Vec<usize> {
    let sign = if max { 1.0 } else { -1.0 };
    let mut out = Vec::new();
    for f in 2..x.len().saturating_sub(2) {
        let Some(v) = x[f] else { continue };
        let v = v * sign;
        if v <= 0.0 {
            continue;
        }
        let window = &x[f.saturating_sub(gap)..=(f + gap).min(x.len() - 1)];
        // The whole window observed, so a gap never makes a false extremum.
        if window.iter().any(Option::is_none) {
            continue;
        }
        let best = window
            .iter()
            .flatten()
            .map(|w| w * sign)
            .fold(f64::NEG_INFINITY, f64::max);
        let strict = [f - 2, f - 1, f + 1, f + 2]
            .iter()
            .all(|&g| x[g].is_some_and(|w| w * sign < v));
        if v >= best && strict && out.last().is_none_or(|&l: &usize| f - l > gap) {
            out.push(f);
        }
    }
    out
}

/// Sub-frame position of an extremum by a parabola through its neighbours (frames from the
/// first sample).
pub(super) fn refine_time(x: &[Option<f64>], f: usize, max: bool) -> f64 {
    let (Some(a), Some(b), Some(c)) = (
        f.checked_sub(1).and_then(|i| x[i]),
        x[f],
        x.get(f + 1).copied().flatten(),
    ) else {
        return f as f64;
    };
    let den = a - 2.0 * b + c;
    let ok = if max { den < 0.0 } else { den > 0.0 };
    if !ok {
        return f as f64;
    }
    f as f64 + (0.5 * (a - c) / den).clamp(-0.5, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_gaps_are_bridged_and_long_ones_kept() {
        let x = [
            Some(0.0),
            None,
            None,
            Some(3.0),
            None,
            None,
            None,
            Some(0.0),
        ];
        let y = fill_gaps(&x, 2);
        assert_eq!(y[1], Some(1.0));
        assert_eq!(y[2], Some(2.0));
        assert_eq!(y[5], None);
    }

    #[test]
    fn extrema_need_a_whole_window_and_a_sign() {
        // sin peaks at 12.2 + 50 k.
        let x: Vec<Option<f64>> = (0..200)
            .map(|i| Some(((i as f64 + 0.3) * std::f64::consts::TAU / 50.0).sin()))
            .collect();
        let m = extrema(&x, 10, true);
        assert_eq!(m, vec![12, 62, 112, 162]);
        let mut y = x.clone();
        y[60] = None;
        assert_eq!(extrema(&y, 10, true), vec![12, 112, 162]);
        // A window cut by the end of the data still counts; a slope at the very start does not.
        let z: Vec<Option<f64>> = (0..30)
            .map(|i| Some(1.0 - (i as f64 - 4.0).powi(2) / 100.0))
            .collect();
        assert_eq!(extrema(&z, 10, true), vec![4]);
        let down: Vec<Option<f64>> = (0..30).map(|i| Some(1.0 - i as f64 / 30.0)).collect();
        assert!(extrema(&down, 10, true).is_empty());
        assert!((refine_time(&x, 12, true) - 12.2).abs() < 0.05);
    }
}
