//! `markers_filled.c3d`: the input C3D with its marker gaps filled by the body over the span the
//! body is fitted, every recorded sample and every other byte of the file as it was
//! ([`crate::io::c3d::patch_samples`]: filled samples carry residual word 0). What was filled,
//! by which rule, and what was left open and why, per label, is the [`FillReport`].

use std::collections::BTreeMap;

use serde::Serialize;

use super::blend::{Candidate, VALIDATIONS, conventional_candidates, validated_fill};
use super::body::{BodyFillOptions, fill_from_body};
use super::donor::Donor;
use super::{FillRule, Trajectories};
use crate::capture::Capture;
use crate::error::{C3dError, Error};
use crate::io::c3d::{PointKind, SampleEdit, patch_samples};

/// How a reader tells filled samples from recorded ones.
pub const CONVENTION: &str = "filled samples carry residual word 0 (camera mask 0, residual 0): valid points no camera measured; recorded samples keep their bytes";

/// A range of C3D frame numbers (inclusive).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FilledRange {
    /// First and last C3D frame number.
    pub frames: [u32; 2],
    /// The rule that filled it.
    pub rule: &'static str,
    /// A blend's fills: weight and validation error (mm) of each.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub blend: Vec<BlendShare>,
}

/// One fill's share of a blended gap.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlendShare {
    /// The fill.
    pub fill: &'static str,
    /// Its weight.
    pub weight: f64,
    /// Its mean error on the validation gaps (mm).
    pub validation_mm: f64,
}

/// A gap left open: C3D frame numbers (inclusive) and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OpenRange {
    /// First and last C3D frame number.
    pub frames: [u32; 2],
    /// Why it was not filled.
    pub reason: &'static str,
}

/// One label's fills and open gaps.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LabelFill {
    /// Filled ranges.
    pub filled: Vec<FilledRange>,
    /// Gaps left open.
    pub open: Vec<OpenRange>,
}

/// What `markers_filled.c3d` holds beyond the input.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FillReport {
    /// The file.
    pub file: &'static str,
    /// How filled samples are marked.
    pub convention: &'static str,
    /// The C3D frame numbers (inclusive) the body is fitted over.
    pub fitted_frames: [u32; 2],
    /// Samples filled.
    pub filled_samples: usize,
    /// Missing samples left open (the whole file).
    pub open_samples: usize,
    /// Per label with a gap.
    pub labels: BTreeMap<String, LabelFill>,
}

/// The filled file's bytes and its report.
#[derive(Debug, Clone)]
pub struct FilledC3d {
    /// `markers_filled.c3d`.
    pub bytes: Vec<u8>,
    /// What was filled and left open.
    pub report: FillReport,
}

/// Why a missing sample is not filled.
fn open_reason(
    cap_kind: PointKind,
    recorded_in_file: bool,
    used: bool,
    in_span: bool,
    has_donor: bool,
    recorded_in_span: bool,
    frame_has_marker: bool,
) -> &'static str {
    match () {
        _ if cap_kind == PointKind::ModelOutput => "a model output, not a marker",
        _ if cap_kind == PointKind::Unlabelled => "an unlabelled point",
        _ if !recorded_in_file => "never recorded: the file has no sample of it",
        _ if !used => "not a marker of the fit",
        _ if !in_span => "outside the frames the body is fitted over",
        _ if !has_donor => "no body point: the fit's marker set does not place it",
        _ if !recorded_in_span => {
            "never recorded over the fitted frames: its place on the body is not known"
        }
        _ if !frame_has_marker => "no marker is recorded at this frame",
        _ => "the body is not fitted at this frame",
    }
}

/// `markers_filled.c3d` of a capture whose markers the body `donor` covers.
///
/// # Errors
/// The input C3D cannot be read again, or a filled position does not fit its integer scale.
pub fn filled_c3d(cap: &Capture, donor: &Donor) -> Result<Option<FilledC3d>, Error> {
    let fill = fill_markers(cap, donor, &BodyFillOptions::default());
    let (Some(tracks), Some(fill)) = (cap.markers.as_ref(), fill) else {
        return Ok(None);
    };
    let data = &tracks.data;
    let bytes = std::fs::read(&data.path).map_err(|e| C3dError::io(&data.path, e))?;
    let bytes = patch_samples(&bytes, data, &fill.edits)?;
    Ok(Some(FilledC3d {
        bytes,
        report: fill.report,
    }))
}

/// The samples the body fills in a capture's C3D, and the report.
#[derive(Debug, Clone)]
pub struct MarkerFill {
    /// The filled samples (file frame, point, position in the file's frame).
    pub edits: Vec<SampleEdit>,
    /// What was filled and left open.
    pub report: FillReport,
}

/// The body fill of a capture's markers over the frames `donor` covers: recorded samples are
/// kept; markers never recorded there and frames where no marker is recorded are not filled.
pub fn fill_markers(cap: &Capture, donor: &Donor, o: &BodyFillOptions) -> Option<MarkerFill> {
    let tracks = cap.markers.as_ref()?;
    let data = &tracks.data;
    let (n, lo, frames) = (data.num_points(), donor.first, donor.positions.frames);
    let mut recorded = Trajectories::empty(frames, n);
    for f in 0..frames {
        for m in 0..n {
            if let Some(p) = data.position(lo + f, m) {
                recorded.set(f, m, p.map(f64::from));
            }
        }
    }
    // Markers never recorded in the span, and frames where no marker is, are not filled.
    let fillable: Vec<bool> = (0..n)
        .map(|m| tracks.used[m] && (0..frames).any(|f| recorded.get(f, m).is_some()))
        .collect();
    let frame_has_marker: Vec<bool> = (0..frames)
        .map(|f| (0..n).any(|m| tracks.used[m] && recorded.get(f, m).is_some()))
        .collect();
    let mut virt = donor.positions.clone();
    for f in 0..frames {
        for m in 0..n {
            if !fillable[m] || !frame_has_marker[f] {
                virt.clear(f, m);
            }
        }
    }
    let mut body = fill_from_body(&recorded, &virt, &donor.parts, o);
    let shares = if o.blend {
        blend_interior_gaps(
            &recorded,
            &virt,
            donor,
            tracks,
            &frame_has_marker,
            &mut body,
        )
    } else {
        BTreeMap::new()
    };
    let mut edits = Vec::new();
    let mut labels: BTreeMap<String, LabelFill> = BTreeMap::new();
    let number = |f: usize| data.first_frame + f as u32;
    let mut open_samples = 0;
    let recorded_in_file: Vec<bool> = (0..n)
        .map(|m| (0..data.num_frames).any(|f| data.valid[f * n + m]))
        .collect();
    for m in 0..n {
        let mut runs: Vec<(usize, Result<FillRule, &'static str>)> = Vec::new();
        for f in 0..data.num_frames {
            if data.valid[f * n + m] {
                continue;
            }
            let inside = f >= lo && f < lo + frames;
            let rule = inside.then(|| body.rules[(f - lo) * n + m]).flatten();
            let outcome = match rule {
                Some(r) => {
                    let p = body.filled.get(f - lo, m).unwrap_or_default();
                    edits.push(SampleEdit {
                        frame: f,
                        point: m,
                        position_m: Some(p),
                    });
                    Ok(r)
                }
                None => {
                    open_samples += 1;
                    Err(open_reason(
                        data.kinds[m],
                        recorded_in_file[m],
                        tracks.used[m],
                        inside,
                        (0..frames).any(|k| donor.positions.get(k, m).is_some()),
                        fillable[m],
                        inside && frame_has_marker[f - lo],
                    ))
                }
            };
            runs.push((f, outcome));
        }
        if runs.is_empty() {
            continue;
        }
        let entry = labels.entry(data.labels[m].clone()).or_default();
        for (a, b, outcome) in group_runs(&runs) {
            match outcome {
                Ok(r) => entry.filled.push(FilledRange {
                    frames: [number(a), number(b)],
                    rule: r.name(),
                    blend: a
                        .checked_sub(lo)
                        .and_then(|k| shares.get(&(m, k)))
                        .cloned()
                        .unwrap_or_default(),
                }),
                Err(reason) => entry.open.push(OpenRange {
                    frames: [number(a), number(b)],
                    reason,
                }),
            }
        }
    }
    Some(MarkerFill {
        report: FillReport {
            file: "markers_filled.c3d",
            convention: CONVENTION,
            fitted_frames: [number(lo), number(lo + frames.saturating_sub(1))],
            filled_samples: edits.len(),
            open_samples,
            labels,
        },
        edits,
    })
}

/// The interior gaps of the used markers filled by the validated blend of the body fill (in
/// `body`) and the conventional fills, over the span's used markers; gaps that hold a frame
/// where no marker is recorded keep the body's rule. Returns the shares of each blended gap by
/// (point, first frame in the span).
fn blend_interior_gaps(
    recorded: &Trajectories,
    virt: &Trajectories,
    donor: &Donor,
    tracks: &crate::capture::MarkerTracks,
    frame_has_marker: &[bool],
    body: &mut super::body::BodyFill,
) -> BTreeMap<(usize, usize), Vec<BlendShare>> {
    let n = recorded.markers;
    let used: Vec<usize> = (0..n).filter(|&m| tracks.used[m]).collect();
    let select = |t: &Trajectories| {
        let mut out = Trajectories::empty(t.frames, used.len());
        for f in 0..t.frames {
            for (c, &m) in used.iter().enumerate() {
                if let Some(p) = t.get(f, m) {
                    out.set(f, c, p);
                }
            }
        }
        out
    };
    let (window, virt_used) = (select(recorded), select(virt));
    let parts: Vec<Option<usize>> = used.iter().map(|&m| donor.parts[m]).collect();
    let candidates = blend_candidates(&virt_used, &parts);
    let (blended, gaps) = validated_fill(&window, &candidates, false, VALIDATIONS);
    let mut shares = BTreeMap::new();
    for gb in gaps {
        let (g, m) = (gb.gap, used[gb.gap.marker]);
        if (g.start..g.end).any(|f| !frame_has_marker[f]) {
            continue;
        }
        for f in g.start..g.end {
            if let Some(p) = blended.get(f, gb.gap.marker) {
                body.filled.set(f, m, p);
                body.rules[f * n + m] = Some(FillRule::Blend);
            }
        }
        let list = candidates
            .iter()
            .zip(&gb.weights)
            .filter(|(_, (_, w))| *w > 0.0)
            .map(|(c, (e, w))| BlendShare {
                fill: c.name,
                weight: *w,
                validation_mm: e.unwrap_or(f64::NAN),
            })
            .collect();
        shares.insert((m, g.start), list);
    }
    shares
}

/// The fills the blend weighs: the conventional ones and the body's (on `virt`, the body's
/// virtual markers), in the order a gap too long to validate takes the first that fills it
/// (Gløersen–Federolf fills 1 s gaps best in `eval gaps`).
fn blend_candidates<'a>(virt: &'a Trajectories, parts: &'a [Option<usize>]) -> Vec<Candidate<'a>> {
    let mut c = conventional_candidates();
    c.insert(
        2,
        Candidate {
            name: "body",
            fill: Box::new(move |t: &Trajectories, _| {
                fill_from_body(t, virt, parts, &BodyFillOptions::default()).filled
            }),
        },
    );
    c
}

/// Consecutive frames with the same outcome, as inclusive ranges.
fn group_runs<T: PartialEq + Copy>(runs: &[(usize, T)]) -> Vec<(usize, usize, T)> {
    let mut out: Vec<(usize, usize, T)> = Vec::new();
    for &(f, o) in runs {
        match out.last_mut() {
            Some(last) if last.1 + 1 == f && last.2 == o => last.1 = f,
            _ => out.push((f, f, o)),
        }
    }
    out
}
