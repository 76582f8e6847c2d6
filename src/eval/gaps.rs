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

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::real::{RealTrial, lay_out_trial};
use crate::body::model::BodyModel;
use crate::capture::Capture;
use crate::capture::cycles;
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fill::blend::{Candidate, VALIDATIONS, validated_fill};
use crate::fill::body::{BodyFillOptions, Bridge};
use crate::fill::donor::{Donor, trial_donor};
use crate::fill::filled_c3d::fill_markers;
use crate::fill::pca::{PcaOptions, pca_fill, pca_fill_markers};
use crate::fill::rigid::rigid_fill;
use crate::fill::rigid::rigid_fill_markers;
use crate::fill::spline::spline_fill_markers;
use crate::fill::spline::{MIN_SIDE_FRAMES, spline_fill};
use crate::fill::{Trajectories, dist3};
use crate::fit::{FitOptions, fit_segment};
use crate::io::c3d::PointKind;
use crate::warnings::Warnings;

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

/// The span the capture's plan covers, as file frames `[lo, hi)`.
fn planned_frames(cap: &Capture) -> Result<(usize, usize), Error> {
    let plan = cycles::plan(cap)
        .map_err(|e| CaptureError::format(&cap.root, "", format!("planning the trial: {e}")))?;
    let tracks = cap
        .markers
        .as_ref()
        .ok_or_else(|| CaptureError::format(&cap.root, "", "no markers"))?;
    let lo_s = plan
        .segments
        .iter()
        .map(|s| s.segment.start_s)
        .fold(f64::INFINITY, f64::min);
    let hi_s = plan
        .segments
        .iter()
        .map(|s| s.segment.end_s)
        .fold(f64::NEG_INFINITY, f64::max);
    let inside: Vec<usize> = (0..tracks.data.num_frames)
        .filter(|&f| (lo_s - 1e-9..=hi_s + 1e-9).contains(&tracks.time_s(f)))
        .collect();
    match (inside.first(), inside.last()) {
        (Some(&a), Some(&b)) => Ok((a, b + 1)),
        _ => Err(CaptureError::format(&cap.root, "", "the plan covers no C3D frame").into()),
    }
}

/// The capture with the samples `cut` (file frame, point) marked missing.
fn with_gaps(cap: &Capture, cut: &[(usize, usize)]) -> Capture {
    let mut out = cap.clone();
    if let Some(t) = out.markers.as_mut() {
        let n = t.data.num_points();
        for &(f, m) in cut {
            let i = f * n + m;
            t.data.valid[i] = false;
            t.data.positions_m[i] = [0.0; 3];
            t.positions_m[i] = [0.0; 3];
        }
    }
    out
}

/// Variants of complete4d's fill measured beside it (from the same fit): the name and the
/// body fill's options; `None` is the body's virtual marker alone.
fn variants() -> Vec<(&'static str, Option<BodyFillOptions>)> {
    let d = BodyFillOptions {
        blend: false,
        ..BodyFillOptions::default()
    };
    vec![
        ("body_fill", Some(d)),
        (
            "linear_bridge",
            Some(BodyFillOptions {
                bridge: Bridge::Linear,
                ..d
            }),
        ),
        (
            "no_part",
            Some(BodyFillOptions {
                part_correction: false,
                ..d
            }),
        ),
        ("body_alone", None),
    ]
}

/// A fill as file frame and point → position (m, the file's frame).
type FillMap = BTreeMap<(usize, usize), [f64; 3]>;

/// The body fill of `cap` from `donor` with options `o` (`None`: the virtual markers alone at
/// the missing samples).
fn body_fill(cap: &Capture, donor: &Donor, o: Option<&BodyFillOptions>) -> FillMap {
    let mut out = BTreeMap::new();
    match o {
        Some(o) => {
            if let Some(fill) = fill_markers(cap, donor, o) {
                for e in fill.edits {
                    if let Some(p) = e.position_m {
                        out.insert((e.frame, e.point), p);
                    }
                }
            }
        }
        None => {
            let t = &donor.positions;
            for f in 0..t.frames {
                for m in 0..t.markers {
                    if let Some(p) = t.get(f, m) {
                        out.insert((donor.first + f, m), p);
                    }
                }
            }
        }
    }
    out
}

/// complete4d's donor for a capture as `fit` makes it for a whole trial.
fn complete4d_donor(
    cap: &Capture,
    base: &FitOptions,
    decoder: &Cvae,
    model: &BodyModel,
) -> Result<Option<Donor>, Error> {
    let plan = cycles::plan(cap)
        .map_err(|e| CaptureError::format(&cap.root, "", format!("planning the trial: {e}")))?;
    let mut w = Warnings::new();
    let mut fits = Vec::new();
    for p in &plan.segments {
        match fit_segment(cap, &p.segment, base, decoder, model, &mut w) {
            Ok(f) => fits.push(f),
            Err(e) => tracing::warn!("{}: segment {}: {e}", cap.root.display(), p.segment.name),
        }
    }
    let refs: Vec<_> = fits.iter().collect();
    let weighted = crate::trial::priorities(&plan, &refs);
    Ok(trial_donor(cap, &weighted, model))
}

/// Scores one fill on the cut gaps: `fill(frame, point)` is the filled position.
fn score(
    method: &'static str,
    gaps: &[(usize, usize, usize)],
    cap: &Capture,
    fill: &dyn Fn(usize, usize) -> Option<[f64; 3]>,
    seconds: f64,
) -> MethodResult {
    let data = &cap.markers.as_ref().map(|t| &t.data);
    let truth = |f: usize, m: usize| -> [f64; 3] {
        data.and_then(|d| d.position(f, m))
            .unwrap_or_default()
            .map(f64::from)
    };
    let (mut sum, mut filled, mut samples) = (0.0, 0usize, 0usize);
    let mut excess = Vec::new();
    for &(m, a, b) in gaps {
        for f in a..b {
            samples += 1;
            if let Some(p) = fill(f, m) {
                sum += dist3(p, truth(f, m)) * 1000.0;
                filled += 1;
            }
        }
        for (inside, outside) in [(a, a - 1), (b - 1, b)] {
            if let Some(p) = fill(inside, m) {
                let step = dist3(p, truth(outside, m));
                let motion = dist3(truth(inside, m), truth(outside, m));
                excess.push((step - motion).max(0.0) * 1000.0);
            }
        }
    }
    MethodResult {
        method,
        mean_mm: if filled > 0 {
            sum / filled as f64
        } else {
            f64::NAN
        },
        filled,
        samples,
        step_excess_p95_mm: crate::math::quantile(&excess, 0.95).unwrap_or(f64::NAN),
        seconds,
    }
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
    base.marker_set = trial.marker_set.clone();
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
    let mut lengths = Vec::new();
    for (li, &length_s) in lengths_s.iter().enumerate() {
        let len = ((length_s * data.rate_hz).round() as usize).max(1);
        let margin = len.max(MIN_SIDE_FRAMES) + 1;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_add(li as u64));
        let mut gaps = Vec::new();
        for &m in &gapped {
            if hi < lo + 2 * margin + len {
                continue;
            }
            let a = rng.random_range(lo + margin..=hi - margin - len);
            gaps.push((m, a, a + len));
        }
        if gaps.is_empty() {
            lengths.push(LengthResult {
                length_s,
                frames: len,
                gaps: 0,
                methods: Vec::new(),
                ratio_to_best: f64::NAN,
                variants: Vec::new(),
                skipped: Some(format!(
                    "a gap of {len} frames with {margin} recorded frames on each side does not fit in the span of {} frames",
                    hi - lo
                )),
            });
            continue;
        }
        let cut: Vec<(usize, usize)> = gaps
            .iter()
            .flat_map(|&(m, a, b)| (a..b).map(move |f| (f, m)))
            .collect();
        let gapped_cap = with_gaps(&cap, &cut);
        let t0 = Instant::now();
        let donor = complete4d_donor(&gapped_cap, &base, decoder, &model)?;
        let ours = donor
            .as_ref()
            .map(|d| body_fill(&gapped_cap, d, Some(&BodyFillOptions::default())));
        let ours = ours.unwrap_or_default();
        let ours_s = t0.elapsed().as_secs_f64();
        let window = span_trajectories(&gapped_cap, &used, lo, hi);
        let column = |m: usize| used.iter().position(|&u| u == m);
        let mut variant_results: Vec<MethodResult> = variants()
            .into_iter()
            .map(|(name, o)| {
                let t0 = Instant::now();
                let map = donor
                    .as_ref()
                    .map(|d| body_fill(&gapped_cap, d, o.as_ref()))
                    .unwrap_or_default();
                let secs = t0.elapsed().as_secs_f64();
                score(name, &gaps, &cap, &|f, m| map.get(&(f, m)).copied(), secs)
            })
            .collect();
        if donor.is_some() {
            // The blend without the body: what the body adds to it.
            let t0 = Instant::now();
            let without_body =
                validated_fill(&window, &conventional_candidates(), false, VALIDATIONS).0;
            let secs = t0.elapsed().as_secs_f64();
            for (name, filled) in [("blend_without_body", without_body)] {
                variant_results.push(score(
                    name,
                    &gaps,
                    &cap,
                    &|f, m| column(m).and_then(|c| filled.get(f - lo, c)),
                    secs,
                ));
            }
        }
        let mut methods = vec![score(
            METHODS[0],
            &gaps,
            &cap,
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
                &gaps,
                &cap,
                &|f, m| column(m).and_then(|c| filled.get(f - lo, c)),
                secs,
            ));
        }
        let best = methods[1..]
            .iter()
            .map(|r| r.mean_mm)
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
        lengths.push(LengthResult {
            length_s,
            frames: len,
            gaps: gaps.len(),
            ratio_to_best: methods[0].mean_mm / best,
            methods,
            variants: variant_results,
            skipped: None,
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

/// The conventional fills as candidates of the validated blend.
fn conventional_candidates() -> Vec<Candidate<'static>> {
    vec![
        Candidate {
            name: "gloersen_federolf",
            fill: Box::new(|t: &Trajectories, m| pca_fill_markers(t, &[m], &PcaOptions::default())),
        },
        Candidate {
            name: "rigid_body",
            fill: Box::new(|t: &Trajectories, m| rigid_fill_markers(t, &[m])),
        },
        Candidate {
            name: "spline",
            fill: Box::new(|t: &Trajectories, m| spline_fill_markers(t, &[m])),
        },
    ]
}

/// The `used` points of the capture's C3D over file frames `[lo, hi)`, in the file's frame.
fn span_trajectories(cap: &Capture, used: &[usize], lo: usize, hi: usize) -> Trajectories {
    let mut t = Trajectories::empty(hi - lo, used.len());
    if let Some(d) = cap.markers.as_ref().map(|m| &m.data) {
        for f in lo..hi {
            for (c, &m) in used.iter().enumerate() {
                if let Some(p) = d.position(f, m) {
                    t.set(f - lo, c, p.map(f64::from));
                }
            }
        }
    }
    t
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

/// The results as a table: mean error per fill (mm), coverage where a fill left gaps open, the
/// ratio to the best conventional fill, and per gap length the medians over the trials.
pub fn table(rows: &[(RealTrial, Result<GapsResult, String>)]) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "{:<40} {:>6} {:>5} {:>11} {:>9} {:>9} {:>9} {:>7} {:>9} {:>8}\n",
        "trial",
        "gap s",
        "gaps",
        "complete4d",
        "spline",
        "G-F",
        "rigid",
        "ratio",
        "step p95",
        "ours s"
    );
    let cell = |r: &MethodResult| {
        if r.filled < r.samples {
            format!("{:.1}*", r.mean_mm)
        } else {
            format!("{:.1}", r.mean_mm)
        }
    };
    for (t, r) in rows {
        match r {
            Ok(r) => {
                for l in &r.lengths {
                    let m = &l.methods;
                    if let Some(why) = &l.skipped {
                        let _ = writeln!(s, "{:<40} {:>6.2} skipped: {why}", t.name(), l.length_s);
                        continue;
                    }
                    let _ = writeln!(
                        s,
                        "{:<40} {:>6.2} {:>5} {:>11} {:>9} {:>9} {:>9} {:>7.2} {:>9.2} {:>8.1}",
                        t.name(),
                        l.length_s,
                        l.gaps,
                        cell(&m[0]),
                        cell(&m[1]),
                        cell(&m[2]),
                        cell(&m[3]),
                        l.ratio_to_best,
                        m[0].step_excess_p95_mm,
                        m[0].seconds
                    );
                }
            }
            Err(e) => {
                let _ = writeln!(s, "{:<40} failed: {e}", t.name());
            }
        }
    }
    let ok: Vec<&GapsResult> = rows.iter().filter_map(|(_, r)| r.as_ref().ok()).collect();
    let mut lengths: Vec<f64> = ok
        .iter()
        .flat_map(|r| r.lengths.iter().map(|l| l.length_s))
        .collect();
    lengths.sort_by(f64::total_cmp);
    lengths.dedup();
    let _ = writeln!(
        s,
        "medians over trials (* = some gap samples left open; mean over those filled):"
    );
    for len in lengths {
        let of: Vec<&LengthResult> = ok
            .iter()
            .flat_map(|r| {
                r.lengths
                    .iter()
                    .filter(move |l| l.length_s == len && l.skipped.is_none())
            })
            .collect();
        let med = |f: &dyn Fn(&LengthResult) -> f64| {
            let v: Vec<f64> = of.iter().map(|l| f(l)).filter(|x| x.is_finite()).collect();
            crate::math::median(&v).unwrap_or(f64::NAN)
        };
        let _ = writeln!(
            s,
            "  {len:.2} s over {} trials: complete4d {:.1} mm, spline {:.1}, G-F {:.1}, rigid {:.1}; ratio to the best {:.2}; step p95 {:.2} mm",
            of.len(),
            med(&|l| l.methods[0].mean_mm),
            med(&|l| l.methods[1].mean_mm),
            med(&|l| l.methods[2].mean_mm),
            med(&|l| l.methods[3].mean_mm),
            med(&|l| l.ratio_to_best),
            med(&|l| l.methods[0].step_excess_p95_mm),
        );
        let names: Vec<&str> = of.first().map_or(Vec::new(), |l| {
            l.variants.iter().map(|v| v.method).collect()
        });
        let parts: Vec<String> = names
            .iter()
            .enumerate()
            .map(|(i, n)| {
                format!(
                    "{n} {:.1}",
                    med(&|l| l.variants.get(i).map_or(f64::NAN, |v| v.mean_mm))
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "         variants of complete4d (same fits): {}",
            parts.join(", ")
        );
    }
    s
}
