//! complete4d's own fill: the fitted body is the donor. A gap of a marker is filled with the
//! body's virtual marker moved by a residual (recorded − virtual) that meets the recorded samples
//! at both ends of the gap, so a fill starts and ends without a step:
//!
//! `fill(f) = v(f) + P(f) + e(f)`
//!
//! - `v(f)`: the marker's virtual trajectory on the fitted body;
//! - `P(f)`: the part correction, what the marker's body part's recorded markers say of the
//!   body's error at `f`: the rigid motion (three or more of them) or the mean shift (one or two)
//!   that takes their virtual markers onto their samples, applied to `v(f)`; zero where none of
//!   the part is recorded;
//! - `e(f)`: the marker's own remaining residual `x − v − P` carried across the gap from the
//!   recorded frames on both sides ([`Bridge`]: blended linearly between the two ends, or the
//!   cubic spline through the residuals on both sides, as the spline fill does with positions);
//!   a gap with one recorded end holds that end's value, fading over
//!   [`BodyFillOptions::end_fade_frames`]; a marker never recorded has none.
//!
//! Samples where the body is not fitted (no virtual marker) stay gaps.

use nalgebra::{Matrix3, Vector3};

use super::spline::{MIN_SIDE_FRAMES, spline_through};
use super::{FillRule, Trajectories, lerp3};

/// How a gap's residual is carried between its two recorded ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bridge {
    /// Blended linearly between the residuals of the frames bounding the gap.
    Linear,
    /// The cubic spline through the residuals within the gap's length on each side (at least
    /// [`MIN_SIDE_FRAMES`]); linear where a side has fewer than two.
    Spline,
}

/// Settings of the body fill.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyFillOptions {
    /// Use the part correction `P`.
    pub part_correction: bool,
    /// A one-sided gap's end residual fades to zero over this many frames (`None`: held).
    pub end_fade_frames: Option<f64>,
    /// How a gap's residual is carried across it.
    pub bridge: Bridge,
    /// Interior gaps of a capture's markers take the validated blend of this fill and the
    /// conventional ones ([`super::blend`]; used by [`super::filled_c3d::fill_markers`]).
    pub blend: bool,
}

impl Default for BodyFillOptions {
    fn default() -> Self {
        Self {
            part_correction: true,
            end_fade_frames: None,
            bridge: Bridge::Spline,
            blend: true,
        }
    }
}

/// The body fill's result: the trajectories with the gaps filled, and the rule of every filled
/// sample (`None` for recorded samples and gaps left open).
#[derive(Debug, Clone)]
pub struct BodyFill {
    /// Recorded samples as they were, gaps filled where the body is fitted.
    pub filled: Trajectories,
    /// Rule per sample, same layout.
    pub rules: Vec<Option<FillRule>>,
}

/// Fills the gaps of `recorded` with `virtual_markers` (the same frames and markers; a marker
/// or frame without a virtual position cannot be filled) as the donor; `parts[m]` is the body
/// part of marker `m` (markers of one part move together).
pub fn fill_from_body(
    recorded: &Trajectories,
    virtual_markers: &Trajectories,
    parts: &[Option<usize>],
    o: &BodyFillOptions,
) -> BodyFill {
    let (frames, n) = (recorded.frames, recorded.markers);
    let mut filled = recorded.clone();
    let mut rules = vec![None; frames * n];
    // The part correction of every marker at every frame (its recorded sample left out).
    let corrected = |f: usize, m: usize| -> Option<([f64; 3], bool)> {
        let v = virtual_markers.get(f, m)?;
        if !o.part_correction {
            return Some((v, false));
        }
        Some(match parts[m] {
            Some(part) => part_correction(recorded, virtual_markers, parts, part, m, f)
                .map_or((v, false), |c| (c.apply(v), true)),
            None => (v, false),
        })
    };
    for g in recorded.gaps() {
        let m = g.marker;
        let residual_at = |f: usize| -> Option<[f64; 3]> {
            let x = recorded.get(f, m)?;
            let (p, _) = corrected(f, m)?;
            Some([x[0] - p[0], x[1] - p[1], x[2] - p[2]])
        };
        let before = g
            .start
            .checked_sub(1)
            .and_then(|f| Some((f, residual_at(f)?)));
        let after = (g.end < frames)
            .then(|| Some((g.end, residual_at(g.end)?)))
            .flatten();
        let splined = match (o.bridge, before, after) {
            (Bridge::Spline, Some(_), Some(_)) => spline_residual(&residual_at, g, frames),
            _ => None,
        };
        for f in g.start..g.end {
            let Some((p, by_part)) = corrected(f, m) else {
                continue;
            };
            let fade = |d: usize| o.end_fade_frames.map_or(1.0, |k| (-(d as f64) / k).exp());
            let (e, rule) = match (before, after) {
                (Some((fb, rb)), Some((fa, ra))) => (
                    splined.as_ref().map_or_else(
                        || lerp3(rb, ra, (f - fb) as f64 / (fa - fb) as f64),
                        |s| s[f - g.start],
                    ),
                    FillRule::BodyBridge,
                ),
                (Some((fb, r)), None) => (r.map(|c| c * fade(f - fb)), FillRule::BodyEnd),
                (None, Some((fa, r))) => (r.map(|c| c * fade(fa - f)), FillRule::BodyEnd),
                (None, None) if by_part => ([0.0; 3], FillRule::BodyPart),
                (None, None) => ([0.0; 3], FillRule::Body),
            };
            filled.set(f, m, [p[0] + e[0], p[1] + e[1], p[2] + e[2]]);
            rules[f * n + m] = Some(rule);
        }
    }
    BodyFill { filled, rules }
}

/// The cubic spline through the residuals on both sides of an interior gap, at its frames;
/// `None` where a side has fewer than two.
fn spline_residual(
    residual_at: &dyn Fn(usize) -> Option<[f64; 3]>,
    g: super::Gap,
    frames: usize,
) -> Option<Vec<[f64; 3]>> {
    let side = g.len().max(MIN_SIDE_FRAMES);
    let before: Vec<usize> = (g.start.saturating_sub(side)..g.start).collect();
    let after: Vec<usize> = (g.end..(g.end + side).min(frames)).collect();
    let (mut times, mut values, mut counts) = (Vec::new(), Vec::new(), [0usize; 2]);
    for (s, range) in [before, after].iter().enumerate() {
        for &f in range {
            if let Some(r) = residual_at(f) {
                times.push(f as f64);
                values.push(r);
                counts[s] += 1;
            }
        }
    }
    if counts.iter().any(|&c| c < 2) {
        return None;
    }
    let at: Vec<f64> = (g.start..g.end).map(|f| f as f64).collect();
    spline_through(&times, &values, &at)
}

/// A rigid correction `x ↦ R (x − c) + c + t`.
struct Correction {
    rotation: Matrix3<f64>,
    centre: Vector3<f64>,
    shift: Vector3<f64>,
}

impl Correction {
    fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.rotation * (Vector3::from(p) - self.centre) + self.centre + self.shift;
        [q.x, q.y, q.z]
    }
}

/// What the part's other recorded markers say of the body's error at frame `f`: the least-squares
/// rigid motion from their virtual to their recorded positions (three or more), the mean shift
/// (one or two), `None` when none is recorded.
fn part_correction(
    recorded: &Trajectories,
    virtual_markers: &Trajectories,
    parts: &[Option<usize>],
    part: usize,
    skip: usize,
    f: usize,
) -> Option<Correction> {
    let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = (0..recorded.markers)
        .filter(|&k| k != skip && parts[k] == Some(part))
        .filter_map(|k| {
            Some((
                Vector3::from(virtual_markers.get(f, k)?),
                Vector3::from(recorded.get(f, k)?),
            ))
        })
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let count = pairs.len() as f64;
    let cv = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / count;
    let cx = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / count;
    let mut rotation = Matrix3::identity();
    if pairs.len() >= 3 {
        let h: Matrix3<f64> = pairs
            .iter()
            .map(|(v, x)| (v - cv) * (x - cx).transpose())
            .sum();
        let svd = h.svd(true, true);
        if let (Some(u), Some(vt)) = (svd.u, svd.v_t) {
            let mut d = Matrix3::identity();
            d[(2, 2)] = (vt.transpose() * u.transpose()).determinant().signum();
            let r = vt.transpose() * d * u.transpose();
            if r.iter().all(|x| x.is_finite()) {
                rotation = r;
            }
        }
    }
    Some(Correction {
        rotation,
        centre: cv,
        shift: cx - cv,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three markers of one part on a moving body; the virtual markers are the truth shifted
    /// by a slowly changing error, plus a fixed placement offset for marker 0.
    fn scene(frames: usize) -> (Trajectories, Trajectories) {
        let mut truth = Trajectories::empty(frames, 4);
        let mut virt = Trajectories::empty(frames, 4);
        for f in 0..frames {
            let t = f as f64 / 100.0;
            let base = [t, 0.1 * (3.0 * t).sin(), 1.0];
            let err = [0.01 * (2.0 * t).sin(), 0.005, -0.004 * t];
            for (m, o) in [
                [0.0, 0.0, 0.0],
                [0.1, 0.0, 0.0],
                [0.0, 0.1, 0.0],
                [0.0, 0.0, 0.3],
            ]
            .iter()
            .enumerate()
            {
                let x = [base[0] + o[0], base[1] + o[1], base[2] + o[2]];
                truth.set(f, m, x);
                let placement = if m == 0 { 0.008 } else { 0.0 };
                virt.set(
                    f,
                    m,
                    [x[0] - err[0] - placement, x[1] - err[1], x[2] - err[2]],
                );
            }
        }
        (truth, virt)
    }

    #[test]
    fn recorded_samples_stay_and_fills_meet_them_without_a_step() {
        let (truth, virt) = scene(200);
        let mut rec = truth.clone();
        for f in 50..120 {
            rec.clear(f, 0);
        }
        let parts = [Some(1), Some(1), Some(1), Some(2)];
        let out = fill_from_body(&rec, &virt, &parts, &BodyFillOptions::default());
        for f in (0..50).chain(120..200) {
            assert_eq!(out.filled.get(f, 0), rec.get(f, 0));
            assert_eq!(out.rules[f * 4], None);
        }
        for f in 50..120 {
            let e = super::super::dist3(
                out.filled.get(f, 0).expect("filled"),
                truth.get(f, 0).expect("t"),
            );
            // The part's two other markers carry the shift: the fill is exact.
            assert!(e < 1e-9, "frame {f}: {e}");
            assert_eq!(out.rules[f * 4], Some(FillRule::BodyBridge));
        }
    }

    #[test]
    fn without_the_part_a_bridge_is_the_body_plus_the_blended_residual() {
        let (truth, virt) = scene(100);
        let mut rec = truth.clone();
        for f in 30..60 {
            rec.clear(f, 3);
        }
        let parts = [Some(1), Some(1), Some(1), Some(2)];
        let out = fill_from_body(&rec, &virt, &parts, &BodyFillOptions::default());
        // Marker 3 has no part companion: v + lerp(r(29), r(60)); the error is the residual's
        // departure from the line, far below the body's own 10 mm error.
        let worst = (30..60)
            .map(|f| {
                super::super::dist3(
                    out.filled.get(f, 3).expect("f"),
                    truth.get(f, 3).expect("t"),
                )
            })
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "{worst}");
        let step_in = super::super::dist3(
            out.filled.get(30, 3).expect("f"),
            rec.get(29, 3).expect("r"),
        );
        let motion =
            super::super::dist3(truth.get(30, 3).expect("t"), truth.get(29, 3).expect("t"));
        assert!((step_in - motion).abs() < 1e-4, "{step_in} vs {motion}");
    }

    #[test]
    fn a_marker_never_recorded_takes_the_part_correction_and_unfitted_frames_stay_gaps() {
        let (truth, mut virt) = scene(60);
        let mut rec = truth.clone();
        for f in 0..60 {
            rec.clear(f, 1);
        }
        for f in 0..10 {
            virt.clear(f, 1);
        }
        let parts = [Some(1), Some(1), Some(1), None];
        let out = fill_from_body(&rec, &virt, &parts, &BodyFillOptions::default());
        for f in 0..10 {
            assert!(out.filled.get(f, 1).is_none());
        }
        for f in 10..60 {
            assert_eq!(out.rules[f * 4 + 1], Some(FillRule::BodyPart));
            // Markers 0 and 2 move it; marker 0's placement offset leaks in by half (4 mm).
            let e = super::super::dist3(
                out.filled.get(f, 1).expect("f"),
                truth.get(f, 1).expect("t"),
            );
            assert!(e < 0.0081, "{e}");
        }
    }
}
