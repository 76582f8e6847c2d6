//! `eval gaps`: seeded artificial gaps in real trials, filled by complete4d (the whole trial
//! fitted as `fit TRIAL.c3d` does it, the body as the donor: `markers_filled.c3d`) and, in the
//! same run, by the fills a lab would use instead: a cubic spline across the gap, the
//! Gløersen–Federolf intercorrelation fill (R2, published defaults) and a rigid-body fill from
//! three donors.
//!
//! Per trial and gap length, every third marker recorded at every frame of the span the trial's
//! plan fits (in file order) loses one run of frames at a seeded place, far enough inside the
//! span that a spline has samples on both sides. The error is the distance of the fill to the
//! recorded sample, mean over the gaps' samples (mm); the step is how much a fill's first and
//! last frames move from the recorded neighbours beyond what the marker itself moved there.

use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::gaps_fills::{
    body_fill, complete4d_donor, planned_frames, score, span_trajectories, variants, with_gaps,
};
pub use super::gaps_table::table;
use super::real::{RealTrial, lay_out_trial};
use crate::body::model::BodyModel;
use crate::capture::Capture;
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fill::Trajectories;
use crate::fill::blend::{VALIDATIONS, conventional_candidates, validated_fill};
use crate::fill::body::BodyFillOptions;
use crate::fill::pca::{PcaOptions, pca_fill};
use crate::fill::rigid::rigid_fill;
use crate::fill::spline::{MIN_SIDE_FRAMES, spline_fill};
use crate::fit::FitOptions;
use crate::io::c3d::PointKind;

/// The gap lengths of the evaluation (s).
pub const GAP_LENGTHS_S: [f64; 4] = [0.1, 0.25, 0.5, 1.0];

/// The fills compared, in table order.
pub const METHODS: [&str; 4] = ["complete4d", "spline", "gloersen_federolf", "rigid_body"];

/// One fill's result on one trial at one gap length.
#[derive(Debug, Clone, Serialize)]
pub struct MethodResult {
    /// Which fill.
    pub method: &'static str,
    /// Mean error over the gap samples it filled (mm).
    pub mean_mm: f64,
    /// Gap samples it filled.
    pub filled: usize,
    /// Gap samples.
    pub samples: usize,
    /// 95th percentile over the gap ends of the step beyond the marker's own motion (mm).
    pub step_excess_p95_mm: f64,
    /// Wall time (s): complete4d's includes fitting the trial.
    pub seconds: f64,
}

/// One gap length on one trial.
#[derive(Debug, Clone, Serialize)]
pub struct LengthResult {
    /// Gap length (s).
    pub length_s: f64,
    /// Gap length (frames).
    pub frames: usize,
    /// Gaps cut.
    pub gaps: usize,
    /// Each fill, in [`METHODS`] order.
    pub methods: Vec<MethodResult>,
    /// complete4d's mean error over the best conventional fill's.
    pub ratio_to_best: f64,
    /// Variants of complete4d's fill from the same fit (`body_alone`: the virtual marker).
    pub variants: Vec<MethodResult>,
    /// Why no gap of this length was cut, when none was.
    pub skipped: Option<String>,
}

/// One trial's results.
#[derive(Debug, Clone, Serialize)]
pub struct GapsResult {
    /// C3D file.
    pub file: String,
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// The C3D frame numbers (inclusive) of the span the trial's plan covers.
    pub span_frames: [u32; 2],
    /// Markers that get gaps.
    pub gapped_markers: Vec<String>,
    /// Per gap length.
    pub lengths: Vec<LengthResult>,
}

/// Runs the evaluation on one trial in the folder `work`, fitting with `base` (markers only);
/// `seed` places the gaps.
///
/// # Errors
/// Unreadable C3D, a trial that cannot be planned, no marker recorded over the whole span.
pub fn run_trial(
    trial: &RealTrial,
    decoder: &Cvae,
    work: &Path,
    base: &FitOptions,
    lengths_s: &[f64],
    seed: u64,
) -> Result<GapsResult, Error> {
    let model = BodyModel::shipped()?;
    let (_, file, cap) = lay_out_trial(trial, work)?;
    let mut base = base.clone();
    base.selection.scans = false;
    base.markers.set = trial.marker_set.clone();
    let tracks = cap
        .markers
        .as_ref()
        .ok_or_else(|| CaptureError::format(&cap.root, "", "no markers"))?;
    let data = &tracks.data;
    let (lo, hi) = planned_frames(&cap)?;
    let candidates: Vec<usize> = (0..data.num_points())
        .filter(|&m| tracks.used[m] && data.kinds[m] == PointKind::Marker)
        .filter(|&m| (lo..hi).all(|f| data.position(f, m).is_some()))
        .collect();
    let gapped: Vec<usize> = candidates.iter().copied().step_by(3).collect();
    if gapped.is_empty() {
        return Err(CaptureError::format(
            &cap.root,
            "",
            "no marker is recorded at every frame of the planned span",
        )
        .into());
    }
    // The conventional fills see the used markers over the span.
    let used: Vec<usize> = (0..data.num_points()).filter(|&m| tracks.used[m]).collect();
    let span = Span {
        lo,
        hi,
        used: &used,
    };
    let mut lengths = Vec::new();
    for (li, &length_s) in lengths_s.iter().enumerate() {
        let len = ((length_s * data.rate_hz).round() as usize).max(1);
        let rng_seed = seed.wrapping_add(li as u64);
        lengths.push(match place_gaps(&gapped, lo, hi, len, rng_seed) {
            Ok(gaps) => {
                let mut r = fill_length(&cap, &span, &gaps, &base, decoder, &model)?;
                r.length_s = length_s;
                r
            }
            Err(why) => LengthResult {
                length_s,
                frames: len,
                gaps: 0,
                methods: Vec::new(),
                ratio_to_best: f64::NAN,
                variants: Vec::new(),
                skipped: Some(why),
            },
        });
    }
    Ok(GapsResult {
        file,
        rate_hz: data.rate_hz,
        span_frames: [
            data.first_frame + lo as u32,
            data.first_frame + hi as u32 - 1,
        ],
        gapped_markers: gapped.iter().map(|&m| data.labels[m].clone()).collect(),
        lengths,
    })
}

/// The span the gaps are cut in: file frames `[lo, hi)` and the used points.
struct Span<'a> {
    lo: usize,
    hi: usize,
    used: &'a [usize],
}

/// One gap of `len` frames per marker of `gapped` at a seeded place, with room on each side for
/// the spline; `Err` says why a gap does not fit in `[lo, hi)`.
fn place_gaps(
    gapped: &[usize],
    lo: usize,
    hi: usize,
    len: usize,
    seed: u64,
) -> Result<Vec<(usize, usize, usize)>, String> {
    let margin = len.max(MIN_SIDE_FRAMES) + 1;
    if hi < lo + 2 * margin + len {
        return Err(format!(
            "a gap of {len} frames with {margin} recorded frames on each side does not fit in the span of {} frames",
            hi - lo
        ));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    Ok(gapped
        .iter()
        .map(|&m| {
            let a = rng.random_range(lo + margin..=hi - margin - len);
            (m, a, a + len)
        })
        .collect())
}

/// Cuts `gaps` (marker, first frame, end) into the capture, fits it as `fit` does, and scores
/// complete4d's fill, its variants and the conventional fills inside the gaps.
///
/// # Errors
/// A fit that fails for a reason other than its data.
fn fill_length(
    cap: &Capture,
    span: &Span<'_>,
    gaps: &[(usize, usize, usize)],
    base: &FitOptions,
    decoder: &Cvae,
    model: &BodyModel,
) -> Result<LengthResult, Error> {
    let cut: Vec<(usize, usize)> = gaps
        .iter()
        .flat_map(|&(m, a, b)| (a..b).map(move |f| (f, m)))
        .collect();
    let gapped_cap = with_gaps(cap, &cut);
    let t0 = Instant::now();
    let donor = complete4d_donor(&gapped_cap, base, decoder, model)?;
    let ours = donor
        .as_ref()
        .map(|d| body_fill(&gapped_cap, d, Some(&BodyFillOptions::default())))
        .unwrap_or_default();
    let ours_s = t0.elapsed().as_secs_f64();
    let window = span_trajectories(&gapped_cap, span.used, span.lo, span.hi);
    let column = |m: usize| span.used.iter().position(|&u| u == m);
    let from_window = |filled: &Trajectories, f: usize, m: usize| {
        column(m).and_then(|c| filled.get(f - span.lo, c))
    };
    let mut variant_results: Vec<MethodResult> = variants()
        .into_iter()
        .map(|(name, o)| {
            let t0 = Instant::now();
            let map = donor
                .as_ref()
                .map(|d| body_fill(&gapped_cap, d, o.as_ref()))
                .unwrap_or_default();
            let secs = t0.elapsed().as_secs_f64();
            score(name, gaps, cap, &|f, m| map.get(&(f, m)).copied(), secs)
        })
        .collect();
    if donor.is_some() {
        // The blend without the body: what the body adds to it.
        let t0 = Instant::now();
        let without_body =
            validated_fill(&window, &conventional_candidates(), false, VALIDATIONS).0;
        let secs = t0.elapsed().as_secs_f64();
        variant_results.push(score(
            "blend_without_body",
            gaps,
            cap,
            &|f, m| from_window(&without_body, f, m),
            secs,
        ));
    }
    let mut methods = vec![score(
        METHODS[0],
        gaps,
        cap,
        &|f, m| ours.get(&(f, m)).copied(),
        ours_s,
    )];
    type Fill = fn(&Trajectories) -> Trajectories;
    let fills: [(&'static str, Fill); 3] = [
        (METHODS[1], spline_fill),
        (METHODS[2], |t| pca_fill(t, &PcaOptions::default())),
        (METHODS[3], rigid_fill),
    ];
    for (name, fill) in fills {
        let t0 = Instant::now();
        let filled = fill(&window);
        let secs = t0.elapsed().as_secs_f64();
        methods.push(score(
            name,
            gaps,
            cap,
            &|f, m| from_window(&filled, f, m),
            secs,
        ));
    }
    let best = methods[1..]
        .iter()
        .map(|r| r.mean_mm)
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    Ok(LengthResult {
        length_s: f64::NAN,
        frames: gaps.first().map_or(0, |g| g.2 - g.1),
        gaps: gaps.len(),
        ratio_to_best: methods[0].mean_mm / best,
        methods,
        variants: variant_results,
        skipped: None,
    })
}

/// Runs every trial in `work/<name>/`; a trial that fails is reported in its row.
pub fn run_all(
    trials: &[RealTrial],
    decoder: &Cvae,
    work: &Path,
    base: &FitOptions,
    lengths_s: &[f64],
    seed: u64,
    progress: &dyn Fn(usize, usize, &str),
) -> Vec<(RealTrial, Result<GapsResult, String>)> {
    trials
        .iter()
        .enumerate()
        .map(|(i, t)| {
            progress(i, trials.len(), &t.name());
            let r =
                run_trial(t, decoder, &work.join(t.name()), base, lengths_s, seed).map_err(|e| {
                    tracing::error!("{}: {e:#}", t.name());
                    e.to_string()
                });
            (t.clone(), r)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gap_longer_than_the_span_is_reported_not_cut() {
        let why = place_gaps(&[0, 3], 10, 60, 100, 1).expect_err("does not fit");
        assert!(
            why.contains("100 frames") && why.contains("50 frames"),
            "{why}"
        );
        let gaps = place_gaps(&[0, 3], 0, 200, 20, 1).expect("fits");
        assert_eq!(gaps.len(), 2);
        for (m, a, b) in gaps {
            assert!([0, 3].contains(&m) && b - a == 20);
            // Room for the spline's samples on both sides.
            assert!(a >= 21 && b + 21 <= 200, "{a}..{b}");
        }
        assert_eq!(
            place_gaps(&[0, 3], 0, 200, 20, 1),
            place_gaps(&[0, 3], 0, 200, 20, 1)
        );
    }
}
