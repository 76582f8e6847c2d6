//! The donor of the body fill over a whole trial: each fit's virtual markers on the C3D's frames,
//! joined where fits overlap the way the trial's motion is stitched (a whole gait cycle owns its
//! frames over an edge window, and fits of equal priority hand over along their ramps).

use crate::body::model::BodyModel;
use crate::capture::Capture;
use crate::fit::SegmentFit;

use super::Trajectories;
use super::virtual_markers::fitted_markers;

/// The distance to a fit's end (s) over which its weight falls to zero: the trial stitching's
/// ramp (`trial::stitch::BLEND_S`), so the donor hands over where the motion does.
pub const HANDOVER_S: f64 = 0.1;

/// The body's virtual markers for the file's points on the file's frames `[first, first +
/// frames)`; a point or frame the fits do not give is missing.
#[derive(Debug, Clone)]
pub struct Donor {
    /// First file frame (0-based).
    pub first: usize,
    /// Virtual positions (m, the file's frame), frames × the file's points.
    pub positions: Trajectories,
    /// The body part of each file point that a fit places.
    pub parts: Vec<Option<usize>>,
}

/// A fit covering a frame: its priority, start (s), ramp weight and positions per file point.
type Covering = (f64, f64, f64, Vec<Option<[f64; 3]>>);

/// The donor of `fits` (each with its priority in (0, 1]); `None` when the capture has no
/// markers or no fit gives a virtual marker of a file point.
pub fn trial_donor(cap: &Capture, fits: &[(&SegmentFit, f64)], model: &BodyModel) -> Option<Donor> {
    let data = &cap.markers.as_ref()?.data;
    let tracks = cap.markers.as_ref()?;
    let n = data.num_points();
    let mut per_fit = Vec::new();
    let mut parts = vec![None; n];
    for &(fit, priority) in fits {
        let Some(fm) = fitted_markers(fit, cap, model) else {
            continue;
        };
        let first = (fm.first_frame - data.first_frame) as usize;
        let cols: Vec<Option<usize>> = fm.labels.iter().map(|l| data.index_of(l)).collect();
        for (j, c) in cols.iter().enumerate() {
            if let Some(c) = c {
                parts[*c].get_or_insert(fm.parts[j]);
            }
        }
        per_fit.push((fit, priority.clamp(1e-3, 1.0), first, fm, cols));
    }
    let lo = per_fit.iter().map(|p| p.2).min()?;
    let hi = per_fit.iter().map(|p| p.2 + p.3.frames).max()?;
    let mut positions = Trajectories::empty(hi - lo, n);
    for f in lo..hi {
        let t = tracks.time_s(f);
        // (priority, ramp, positions) of the fits covering this frame, lowest priority first.
        let mut covering: Vec<Covering> = per_fit
            .iter()
            .filter(|p| f >= p.2 && f < p.2 + p.3.frames)
            .map(|(fit, priority, first, fm, cols)| {
                let s = &fit.segment;
                let ramp = ((t - s.start_s).min(s.end_s - t) / HANDOVER_S).clamp(1e-6, 1.0);
                let k = f - first;
                let mut row = vec![None; n];
                for (j, c) in cols.iter().enumerate() {
                    if let Some(c) = c {
                        let p = fm.positions_m[k * fm.labels.len() + j];
                        row[*c] = Some(p.map(f64::from));
                    }
                }
                (*priority, s.start_s, ramp, row)
            })
            .collect();
        covering.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        for m in 0..n {
            if let Some(p) = blend_point(&covering, m) {
                positions.set(f - lo, m, p);
            }
        }
    }
    Some(Donor {
        first: lo,
        positions,
        parts,
    })
}

/// Point `m` joined over the covering fits (sorted by priority): equal priorities averaged by
/// their ramps, a higher priority taking over from the lower ones along its ramp.
fn blend_point(covering: &[Covering], m: usize) -> Option<[f64; 3]> {
    let mut out: Option<[f64; 3]> = None;
    let mut k = 0;
    while k < covering.len() {
        let priority = covering[k].0;
        let (mut acc, mut wsum, mut ramp) = ([0.0; 3], 0.0, 0.0f64);
        while k < covering.len() && covering[k].0 == priority {
            let (_, _, w, row) = &covering[k];
            if let Some(p) = row[m] {
                for c in 0..3 {
                    acc[c] += w * p[c];
                }
                wsum += w;
                ramp = ramp.max(*w);
            }
            k += 1;
        }
        if wsum > 0.0 {
            let group = acc.map(|v| v / wsum);
            out = Some(match out {
                None => group,
                Some(low) => super::lerp3(low, group, ramp),
            });
        }
    }
    out
}
