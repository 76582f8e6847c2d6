//! Very sparse frames: the fit is finished from several starts and their results averaged.
//!
//! From a handful of frames what the data leaves open is the motion between them. Starts that
//! follow the frames about equally well part there, and their mean lies nearer the truth than
//! any one of them: on the 16 real held-out test cycles (CMU 07 and 09), from 5 frames, mean
//! per-vertex error 24.0 → 22.1 mm with 10,000 points and markers, 25.6 → 24.3 with markers only
//! (the best start alone against the mean of 8 within [`ENSEMBLE_RATIO`]); from 20 frames it
//! gave nothing (9.7 → 9.6 mm) for 5× the time, hence only under [`ENSEMBLE_SLOTS`].

use crate::body::model::NUM_BETAS;

/// The ensemble runs when fewer slots than this carry data and the fit starts from markers.
pub const ENSEMBLE_SLOTS: usize = 10;
/// Starts finished (the whole first stage, the placement and the refinement each).
pub const ENSEMBLE_STARTS: usize = 8;
/// Members whose marker mean squared residual is over this many times the best member's are
/// left out of the mean (6 real cycles from 5 frames, 10,000 points + markers: every one of 8
/// starts averaged 25.5 mm, within 2× 20.7, within 1.5× 21.0; the best 3, 4 or 6 starts 22.1,
/// 21.8, 21.2; the best one 22.9).
pub const ENSEMBLE_RATIO: f64 = 2.0;

/// One finished start.
#[derive(Debug, Clone)]
pub struct Member {
    /// Motion `[100 × 124]`.
    pub chi: Vec<f32>,
    /// Shape.
    pub beta: [f32; NUM_BETAS],
    /// Heading correction (rad).
    pub dyaw: f64,
    /// Translation correction (m).
    pub dt: [f64; 3],
    /// Marker placement displacements (empty when not estimated).
    pub marker_offsets: Vec<[f32; 3]>,
    /// The latent code of its prior fit.
    pub z: Vec<f32>,
    /// Marker mean squared residual at its end (m²; infinite without markers).
    pub marker_ms: f64,
}

/// The mean of the members whose marker residual is within [`ENSEMBLE_RATIO`] of the best's
/// (χ, β, the rigid correction and the placement averaged; the first member's latent code), and
/// how many went into it. `None` without members.
pub fn combine(members: Vec<Member>) -> Option<(Member, usize)> {
    let best = members
        .iter()
        .map(|m| m.marker_ms)
        .fold(f64::INFINITY, f64::min);
    let kept: Vec<Member> = if best.is_finite() {
        members
            .into_iter()
            .filter(|m| m.marker_ms <= ENSEMBLE_RATIO * best)
            .collect()
    } else {
        members.into_iter().take(1).collect()
    };
    let n = kept.len();
    let mut mean = kept.first()?.clone();
    if n == 1 {
        return Some((mean, 1));
    }
    let w = 1.0 / n as f32;
    mean.chi.iter_mut().for_each(|x| *x = 0.0);
    mean.beta = [0.0; NUM_BETAS];
    mean.dyaw = 0.0;
    mean.dt = [0.0; 3];
    mean.marker_offsets.iter_mut().for_each(|x| *x = [0.0; 3]);
    mean.marker_ms = kept.iter().map(|m| m.marker_ms).sum::<f64>() / n as f64;
    for m in &kept {
        for (a, b) in mean.chi.iter_mut().zip(&m.chi) {
            *a += w * b;
        }
        for (a, b) in mean.beta.iter_mut().zip(&m.beta) {
            *a += w * b;
        }
        mean.dyaw += m.dyaw / n as f64;
        for k in 0..3 {
            mean.dt[k] += m.dt[k] / n as f64;
        }
        for (a, b) in mean.marker_offsets.iter_mut().zip(&m.marker_offsets) {
            for k in 0..3 {
                a[k] += w * b[k];
            }
        }
    }
    Some((mean, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn member(x: f32, marker_ms: f64) -> Member {
        Member {
            chi: vec![x; 4],
            beta: [x; NUM_BETAS],
            dyaw: x as f64,
            dt: [x as f64; 3],
            marker_offsets: vec![[x; 3]; 2],
            z: vec![x],
            marker_ms,
        }
    }

    #[test]
    fn members_far_off_the_best_are_left_out_of_the_mean() {
        let (m, n) = combine(vec![
            member(1.0, 2e-5),
            member(3.0, 1e-5),
            member(100.0, 5e-5),
        ])
        .expect("members");
        assert_eq!(n, 2, "the third is 5× the best's residual");
        assert!(m.chi.iter().all(|x| (x - 2.0).abs() < 1e-6), "{:?}", m.chi);
        assert!((m.dyaw - 2.0).abs() < 1e-9 && (m.dt[2] - 2.0).abs() < 1e-9);
        assert!((m.beta[7] - 2.0).abs() < 1e-6 && (m.marker_offsets[1][0] - 2.0).abs() < 1e-6);
        assert_eq!(m.z, vec![1.0], "the first member's code");
        let (one, n) = combine(vec![member(4.0, 1e-5)]).expect("one");
        assert_eq!((one.chi[0], n), (4.0, 1));
        assert!(combine(Vec::new()).is_none());
    }
}
