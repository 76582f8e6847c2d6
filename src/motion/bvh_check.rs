//! What a BVH import kept: the stride period (and whether the declared Frame Time fits it), the
//! walking speed and the foot contact, in the source and in the retargeted motion.

use serde::Serialize;

use crate::body::model::BodyModel;
use crate::io::bvh::Bvh;
use crate::math::{Vec3, median};
use crate::motion::clip::{Motion, leg_length, rest_leg_length};
use crate::motion::feet::{clean_contacts, lowest_vertex_heights};
use crate::motion::gait::realized_speed;
use crate::motion::real_clips::gait_kind_of;
use crate::motion::retarget::Retargeted;
use crate::motion::segment::{SegmentOptions, find_cycles, hip_signals};

/// Stride periods outside this range (s) are not locomotion at the declared rate.
pub const STRIDE_RANGE_S: (f64, f64) = (0.5, 2.4);

/// Frame rates BVH files are written at (Hz).
const COMMON_RATES: [f64; 11] = [
    24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 100.0, 120.0, 150.0, 200.0, 240.0,
];

/// The period (frames) of a signal and the autocorrelation there: the first peak after the first
/// dip below zero, when it reaches 0.3 and the signal holds two periods.
pub fn period_frames(sig: &[f32]) -> Option<(f64, f64)> {
    let n = sig.len();
    if n < 8 {
        return None;
    }
    let mean = sig.iter().sum::<f32>() / n as f32;
    let s: Vec<f64> = sig.iter().map(|v| (v - mean) as f64).collect();
    let var = s.iter().map(|v| v * v).sum::<f64>() / n as f64;
    if var.is_nan() || var <= 1e-12 {
        return None;
    }
    let r = |lag: usize| {
        let m = n - lag;
        s[..m]
            .iter()
            .zip(&s[lag..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / m as f64
            / var
    };
    let max_lag = n / 2;
    let mut dipped = false;
    let mut prev = (r(1), r(2));
    for lag in 3..=max_lag {
        let cur = r(lag);
        if prev.0 < 0.0 || prev.1 < 0.0 {
            dipped = true;
        }
        if dipped && prev.1 >= prev.0 && prev.1 > cur && prev.1 >= 0.3 {
            // Parabola through the three values around the peak.
            let (a, b, c) = (prev.0, prev.1, cur);
            let den = a - 2.0 * b + c;
            let off = if den.abs() > 1e-12 {
                0.5 * (a - c) / den
            } else {
                0.0
            };
            return Some(((lag - 1) as f64 + off, b));
        }
        prev = (prev.1, cur);
    }
    None
}

/// The stride period of a retargeted motion (s) and how periodic it is (the autocorrelation at
/// that lag, 1 for a perfectly repeating gait), from the two hips' flexion.
pub fn stride(motion: &Motion, model: &BodyModel) -> Option<(f64, f64)> {
    let sig: Vec<f32> = hip_signals(motion, model)
        .iter()
        .map(|h| h[0] - h[1])
        .collect();
    period_frames(&sig).map(|(p, r)| (p / motion.rate_hz, r))
}

/// Autocorrelation a gait needs before its period is held against the declared rate.
const CLEARLY_PERIODIC: f64 = 0.6;

/// The rate (Hz) that makes a stride of `period_frames` last about 1.1 s, snapped to a common rate
/// within 15 %.
pub fn plausible_rate(period_frames: f64) -> f64 {
    let r = period_frames / 1.1;
    COMMON_RATES
        .iter()
        .copied()
        .min_by(|a, b| (a / r).ln().abs().total_cmp(&(b / r).ln().abs()))
        .filter(|c| (c / r).ln().abs() < 0.15_f64.ln_1p())
        .unwrap_or(r.round())
}

/// Doubts about a retargeted clip's clock and scale: a clearly periodic gait whose stride period no
/// locomotion has at the declared rate while no gait cycle is found there (`rate_given`: the
/// rate was overridden, so it is not doubted), or a root that moves implausibly few or many leg lengths per stride (the
/// root translation and the OFFSETs in different units).
pub fn doubts(
    motion: &Motion,
    model: &BodyModel,
    frame_time_s: f64,
    rate_given: bool,
) -> Vec<String> {
    let mut out = Vec::new();
    let Some((stride, periodicity)) = stride(motion, model) else {
        return out;
    };
    let (lo, hi) = STRIDE_RANGE_S;
    let cycles = find_cycles(motion, model, &SegmentOptions::default()).len();
    if !rate_given && !(lo..=hi).contains(&stride) && cycles == 0 && periodicity >= CLEARLY_PERIODIC
    {
        let suggested = plausible_rate(stride * motion.rate_hz);
        out.push(format!(
            "Frame Time {frame_time_s:.6} s ({:.0} Hz) makes a stride {stride:.2} s long (locomotion: {lo}–{hi} s) and no gait cycle is found; the motion looks like {suggested:.0} Hz: give --bvh-rate {suggested:.0} if so",
            motion.rate_hz
        ));
    }
    let leg = rest_leg_length(model, &motion.beta);
    let legs_per_stride = realized_speed(motion, model) as f64 * stride / leg.max(1e-6) as f64;
    if (lo..=hi).contains(&stride)
        && !(0.3..=6.0).contains(&legs_per_stride)
        && legs_per_stride > 0.0
    {
        out.push(format!(
            "the root moves {legs_per_stride:.2} leg lengths per {stride:.2} s stride (walking about 1–2, running 2–4): unless the clip turns on the spot or walks in place, its root translation and its OFFSETs are in different units"
        ));
    }
    out
}

/// What an import kept, per clip.
#[derive(Debug, Clone, Serialize)]
pub struct ClipCheck {
    /// Frames.
    pub frames: usize,
    /// Rate used (Hz).
    pub rate_hz: f64,
    /// Stride period at that rate (s), when the motion is periodic.
    pub stride_s: Option<f64>,
    /// Gait cycles found.
    pub cycles: usize,
    /// Source root speed over the clip (m/s, horizontal, net).
    pub source_speed_m_s: f32,
    /// Retargeted root speed (m/s).
    pub speed_m_s: f32,
    /// Source speed in leg lengths per second.
    pub source_speed_legs_s: f32,
    /// Retargeted speed in leg lengths per second.
    pub speed_legs_s: f32,
    /// Foot skating of the source: horizontal travel of the lower foot's lowest joint (ankle or
    /// toe), mm per stride (per second without a stride).
    pub source_skate_mm: f32,
    /// The same for the retargeted motion's ankle and toe joints.
    pub skate_mm: f32,
    /// Standard deviation over the clip of the body's lowest vertex height (mm), as retargeted.
    pub lowest_std_mm: f32,
    /// The same after the contact clean-up the simulator applies ([`clean_contacts`]).
    pub cleaned_lowest_std_mm: f32,
}

/// Horizontal travel of the lower foot's lowest point (m): at each step between two frames, the
/// foot (ankle and toe points) that is lower at both frames, its point lowest at the first. A
/// planted foot does not move; a skating one does. Floors that drift in height along a clip do not
/// matter.
fn stance_travel(feet: &[[Vec3; 4]]) -> f32 {
    let low = |p: &[Vec3; 4], f: usize| {
        if p[2 * f].z <= p[2 * f + 1].z {
            2 * f
        } else {
            2 * f + 1
        }
    };
    let mut total = 0.0;
    for w in feet.windows(2) {
        let lower = |p: &[Vec3; 4]| usize::from(p[low(p, 1)].z < p[low(p, 0)].z);
        let (f0, f1) = (lower(&w[0]), lower(&w[1]));
        if f0 != f1 {
            continue;
        }
        let k = low(&w[0], f0);
        total += ((w[1][k].x - w[0][k].x).powi(2) + (w[1][k].y - w[0][k].y).powi(2)).sqrt();
    }
    total
}

/// Standard deviation of the lowest vertex height (mm) over a motion, at about 30 Hz.
fn lowest_std_mm(model: &BodyModel, m: &Motion) -> f32 {
    let step = (m.rate_hz / 30.0).round().max(1.0) as usize;
    let h: Vec<f64> = lowest_vertex_heights(model, m, step)
        .iter()
        .map(|&z| z as f64)
        .collect();
    let mean = h.iter().sum::<f64>() / h.len().max(1) as f64;
    let var = h.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / h.len().max(1) as f64;
    (1000.0 * var.sqrt()) as f32
}

impl ClipCheck {
    /// Measures a retargeted clip against its source.
    pub fn of(bvh: &Bvh, r: &Retargeted, model: &BodyModel) -> Self {
        let m = &r.motion;
        let frames = m.len();
        let rate = m.rate_hz;
        let dur = (frames.saturating_sub(1)) as f64 / rate;
        let stride = stride(m, model).map(|s| s.0);
        let cycles = find_cycles(m, model, &SegmentOptions::default()).len();
        // Source joints in body axes, metres.
        let (c, u) = (r.axes, r.unit_m);
        let src: Vec<[Vec3; 22]> = (r.first_frame..bvh.num_frames())
            .map(|f| {
                let (rot, pos) = bvh.global(f);
                r.map.positions(bvh, &rot, &pos).map(|p| c * p * u)
            })
            .collect();
        let sk = m.skeletons(model);
        let horiz = |a: Vec3, b: Vec3| ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt();
        let per_s = |d: f32| if dur > 0.0 { d / dur as f32 } else { 0.0 };
        let source_speed = per_s(horiz(src[0][0], src[frames - 1][0]));
        let speed = per_s(horiz(sk[0].joints[0], sk[frames - 1].joints[0]));
        let src_leg = median(&src.iter().map(|p| leg_length(p) as f64).collect::<Vec<_>>())
            .unwrap_or(1.0) as f32;
        let model_leg = leg_length(&sk[0].joints);
        let units = |travel: f32| {
            let strides = stride.map_or(dur, |s| dur / s).max(1e-6) as f32;
            1000.0 * travel / strides
        };
        let feet = |pts: &dyn Fn(usize, usize) -> Vec3| -> Vec<[Vec3; 4]> {
            (0..frames)
                .map(|f| [7, 10, 8, 11].map(|j| pts(f, j)))
                .collect()
        };
        let source_feet = feet(&|f, j| src[f][j]);
        let model_feet = feet(&|f, j| sk[f].joints[j]);
        Self {
            frames,
            rate_hz: rate,
            stride_s: stride,
            cycles,
            source_speed_m_s: source_speed,
            speed_m_s: speed,
            source_speed_legs_s: source_speed / src_leg.max(1e-6),
            speed_legs_s: speed / model_leg.max(1e-6),
            source_skate_mm: units(stance_travel(&source_feet)),
            skate_mm: units(stance_travel(&model_feet)),
            lowest_std_mm: lowest_std_mm(model, m),
            cleaned_lowest_std_mm: {
                let mut cleaned = m.clone();
                clean_contacts(model, &mut cleaned, gait_kind_of(m, model) == "run");
                lowest_std_mm(model, &cleaned)
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn period_of_a_sine_is_found() {
        let sig: Vec<f32> = (0..600)
            .map(|i| (i as f32 * std::f32::consts::TAU / 132.0).sin())
            .collect();
        let (p, r) = period_frames(&sig).unwrap();
        assert!(r > 0.95, "{r}");
        assert!((p - 132.0).abs() < 1.3, "{p} (within 1 %)");
        assert_eq!(plausible_rate(132.0), 120.0);
        assert!(period_frames(&[0.0; 100]).is_none());
    }
}
