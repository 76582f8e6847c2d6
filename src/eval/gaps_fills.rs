//! The fills `eval gaps` compares, on a capture with gaps cut in: complete4d's (the trial fitted
//! as `fit` does it, the body as the donor), its variants from the same fits, and the
//! conventional ones; and the score of a fill inside the gaps.

use std::collections::BTreeMap;

use super::gaps::MethodResult;
use crate::body::model::BodyModel;
use crate::capture::Capture;
use crate::capture::cycles;
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fill::body::{BodyFillOptions, Bridge};
use crate::fill::donor::{Donor, trial_donor};
use crate::fill::filled_c3d::fill_markers;
use crate::fill::{Trajectories, dist3};
use crate::fit::{FitOptions, fit_segment};
use crate::warnings::Warnings;

/// The span the capture's plan covers, as file frames `[lo, hi)`.
pub(super) fn planned_frames(cap: &Capture) -> Result<(usize, usize), Error> {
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
pub(super) fn with_gaps(cap: &Capture, cut: &[(usize, usize)]) -> Capture {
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
pub(super) fn variants() -> Vec<(&'static str, Option<BodyFillOptions>)> {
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
pub(super) type FillMap = BTreeMap<(usize, usize), [f64; 3]>;

/// The body fill of `cap` from `donor` with options `o` (`None`: the virtual markers alone at
/// the missing samples).
pub(super) fn body_fill(cap: &Capture, donor: &Donor, o: Option<&BodyFillOptions>) -> FillMap {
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
pub(super) fn complete4d_donor(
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
pub(super) fn score(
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

/// The `used` points of the capture's C3D over file frames `[lo, hi)`, in the file's frame.
pub(super) fn span_trajectories(
    cap: &Capture,
    used: &[usize],
    lo: usize,
    hi: usize,
) -> Trajectories {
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
