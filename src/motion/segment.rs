//! Gait-cycle segmentation (seed §4.1): single leg cycles are found by comparing the hip flexion
//! curves of candidate subsequences with a left-start and a right-start reference cycle by dynamic
//! time warping (DTW); candidates below a threshold are kept, best first, without overlap, and
//! segments shorter than 0.3 s or longer than 3 s are pruned.
//!
//! The reference is a normative adult hip flexion curve over one cycle starting at heel strike
//! (Winter 2009; Perry 2010): about +28° at initial contact, maximal extension of about −10° near
//! 45 % of the cycle, maximal flexion of about +30° near 93 %. The right-start reference is the
//! same with the legs swapped. Curves are compared after removing their mean and dividing by
//! their spread, so slow and fast walks match alike.

use crate::body::model::BodyModel;
use crate::motion::chi::{MAX_DURATION_S, MIN_DURATION_S};
use crate::motion::clip::{Motion, sagittal_angles};

/// Which leg starts a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Lead {
    /// Left heel strike to left heel strike.
    Left,
    /// Right heel strike to right heel strike.
    Right,
}

/// A found cycle.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Cycle {
    /// First frame.
    pub start: usize,
    /// Last frame (inclusive).
    pub end: usize,
    /// Leading leg.
    pub lead: Lead,
    /// DTW cost (normalised; lower is better).
    pub cost: f32,
}

/// Segmentation settings.
#[derive(Debug, Clone, Copy)]
pub struct SegmentOptions {
    /// Keep candidates whose cost is below this.
    pub threshold: f32,
    /// Samples each candidate and the reference are resampled to.
    pub samples: usize,
    /// DTW band (fraction of the length).
    pub band: f32,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        Self {
            threshold: 0.25,
            samples: 32,
            band: 0.15,
        }
    }
}

/// The reference hip flexion (degrees) of the leading leg at phase φ ∈ [0, 1).
pub fn reference_hip_flexion(phase: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    10.0 + 20.0 * (tau * (phase + 0.07)).cos() + 1.5 * (2.0 * tau * phase).sin()
}

fn normalise(x: &mut [[f32; 2]]) {
    let n = x.len() as f32;
    let mean = [
        x.iter().map(|p| p[0]).sum::<f32>() / n,
        x.iter().map(|p| p[1]).sum::<f32>() / n,
    ];
    let var = x
        .iter()
        .map(|p| (p[0] - mean[0]).powi(2) + (p[1] - mean[1]).powi(2))
        .sum::<f32>()
        / (2.0 * n);
    let sd = var.sqrt().max(4.0);
    for p in x.iter_mut() {
        p[0] = (p[0] - mean[0]) / sd;
        p[1] = (p[1] - mean[1]) / sd;
    }
}

fn resample(signal: &[[f32; 2]], start: usize, end: usize, n: usize) -> Vec<[f32; 2]> {
    (0..n)
        .map(|k| {
            let x = start as f32 + (end - start) as f32 * k as f32 / (n - 1) as f32;
            let i = (x.floor() as usize).min(signal.len() - 1);
            let j = (i + 1).min(signal.len() - 1);
            let t = x - i as f32;
            [
                signal[i][0] * (1.0 - t) + signal[j][0] * t,
                signal[i][1] * (1.0 - t) + signal[j][1] * t,
            ]
        })
        .collect()
}

/// DTW cost with a Sakoe–Chiba band, averaged over the path length; endpoints are matched.
pub fn dtw(a: &[[f32; 2]], b: &[[f32; 2]], band: usize) -> f32 {
    let (n, m) = (a.len(), b.len());
    let inf = f32::INFINITY;
    let mut d = vec![inf; (n + 1) * (m + 1)];
    let mut len = vec![0u32; (n + 1) * (m + 1)];
    let at = |i: usize, j: usize| i * (m + 1) + j;
    d[0] = 0.0;
    for i in 1..=n {
        let lo = i.saturating_sub(band).max(1);
        let hi = (i + band).min(m);
        for j in lo..=hi {
            let c = (a[i - 1][0] - b[j - 1][0]).powi(2) + (a[i - 1][1] - b[j - 1][1]).powi(2);
            let (mut best, mut bl) = (d[at(i - 1, j - 1)], len[at(i - 1, j - 1)]);
            if d[at(i - 1, j)] < best {
                best = d[at(i - 1, j)];
                bl = len[at(i - 1, j)];
            }
            if d[at(i, j - 1)] < best {
                best = d[at(i, j - 1)];
                bl = len[at(i, j - 1)];
            }
            d[at(i, j)] = best + c;
            len[at(i, j)] = bl + 1;
        }
    }
    let l = len[at(n, m)].max(1);
    d[at(n, m)] / l as f32
}

/// Hip flexion (degrees) of both legs per frame: `[left, right]`.
pub fn hip_signals(motion: &Motion, model: &BodyModel) -> Vec<[f32; 2]> {
    motion
        .skeletons(model)
        .iter()
        .map(|s| {
            let a = sagittal_angles(s);
            [a[0][0], a[1][0]]
        })
        .collect()
}

/// Finds gait cycles in a motion, sorted by start frame.
pub fn find_cycles(motion: &Motion, model: &BodyModel, opts: &SegmentOptions) -> Vec<Cycle> {
    let sig = hip_signals(motion, model);
    find_cycles_in(&sig, motion.rate_hz, opts)
}

/// Finds gait cycles in hip flexion signals sampled at `rate_hz`.
pub fn find_cycles_in(sig: &[[f32; 2]], rate_hz: f64, opts: &SegmentOptions) -> Vec<Cycle> {
    let n = opts.samples.max(8);
    let mut refl: Vec<[f32; 2]> = (0..n)
        .map(|k| {
            let ph = k as f32 / (n - 1) as f32;
            [
                reference_hip_flexion(ph),
                reference_hip_flexion((ph + 0.5) % 1.0),
            ]
        })
        .collect();
    normalise(&mut refl);
    let refr: Vec<[f32; 2]> = refl.iter().map(|p| [p[1], p[0]]).collect();
    let band = ((opts.band * n as f32).round() as usize).max(1);
    let min_len = (MIN_DURATION_S as f64 * rate_hz).ceil() as usize;
    let max_len = (MAX_DURATION_S as f64 * rate_hz).floor() as usize;
    let step = ((rate_hz / 60.0).round() as usize).max(1);
    let mut cands: Vec<Cycle> = Vec::new();
    let mut start = 0;
    while start + min_len < sig.len() {
        let mut len = min_len;
        while len <= max_len && start + len < sig.len() {
            let mut c = resample(sig, start, start + len, n);
            normalise(&mut c);
            for (lead, r) in [(Lead::Left, &refl), (Lead::Right, &refr)] {
                let cost = dtw(&c, r, band);
                if cost < opts.threshold {
                    cands.push(Cycle {
                        start,
                        end: start + len,
                        lead,
                        cost,
                    });
                }
            }
            len += step;
        }
        start += step;
    }
    cands.sort_by(|a, b| a.cost.total_cmp(&b.cost).then(a.start.cmp(&b.start)));
    let mut chosen: Vec<Cycle> = Vec::new();
    for c in cands {
        if chosen
            .iter()
            .all(|o| c.end <= o.start + 1 || c.start + 1 >= o.end)
        {
            chosen.push(c);
        }
    }
    chosen.sort_by_key(|c| c.start);
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_hip_curves_cut_into_cycles() {
        // Four cycles of 1.1 s at 100 Hz, starting at left heel strike: four cycles are cut (DTW lets
        // the ends move by a frame or two).
        let rate = 100.0;
        let sig: Vec<[f32; 2]> = (0..440)
            .map(|i| {
                let ph = (i as f32 / 110.0) % 1.0;
                [
                    1.2 * reference_hip_flexion(ph) + 3.0,
                    1.2 * reference_hip_flexion((ph + 0.5) % 1.0) + 3.0,
                ]
            })
            .collect();
        let cycles = find_cycles_in(&sig, rate, &SegmentOptions::default());
        assert_eq!(cycles.len(), 4, "{cycles:?}");
        for c in &cycles {
            let d = (c.end - c.start) as f64 / rate;
            assert!((d - 1.1).abs() < 0.06, "{c:?}");
        }
        assert!(dtw(&[[0.0, 0.0]; 5], &[[0.0, 0.0]; 5], 2) == 0.0);
        // Noise is not a gait.
        let noise: Vec<[f32; 2]> = (0..400)
            .map(|i| [((i * 7919) % 13) as f32, ((i * 104_729) % 11) as f32])
            .collect();
        assert!(find_cycles_in(&noise, rate, &SegmentOptions::default()).is_empty());
    }
}
