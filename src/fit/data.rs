//! The data of one segment as the objective consumes it: the marker set matched to the observed
//! labels, the observed markers as `[100, M, 3]` tensors with their validity mask (capture frame,
//! m), and the scans per slot, subsampled (seeded) to a stage's point budget.

use rand::SeedableRng;
use rand::seq::index::sample;

use crate::body::markers::{Marker, MarkerSet};
use crate::body::model::BodyModel;
use crate::capture::Capture;
use crate::capture::resample::SlotData;
use crate::error::Error;
use crate::fit::FitOptions;
use crate::fit::chamfer::ScanSlot;
use crate::motion::chi::NUM_SLOTS;
use crate::warnings::Warnings;

/// The marker set restricted to the observed labels it knows, in observation order, and for each
/// of its markers the index of the observed label.
#[derive(Debug, Clone)]
pub struct MatchedMarkers {
    /// The restricted set.
    pub set: MarkerSet,
    /// `obs_index[i]`: column of marker `i` in the slot data.
    pub obs_index: Vec<usize>,
}

/// Matches the observed labels against the marker set of the options (else the calibration's,
/// else `qualisys16`). Labels the set does not know and labels excluded by the options are
/// reported; `None` when no marker can be used.
///
/// # Errors
/// A marker set that does not load.
pub fn match_markers(
    data: &SlotData,
    cap: &Capture,
    opts: &FitOptions,
    model: &BodyModel,
    warnings: &mut Warnings,
) -> Result<Option<MatchedMarkers>, Error> {
    if data.marker_count() == 0 {
        return Ok(None);
    }
    let name = opts
        .marker_set
        .clone()
        .or_else(|| cap.calib.marker_set().map(str::to_string))
        .unwrap_or_else(|| "qualisys16".into());
    let base = cap.calib.path.parent().unwrap_or(std::path::Path::new("."));
    let set = MarkerSet::resolve(&name, base, model.num_vertices())?;
    let mut markers: Vec<Marker> = Vec::new();
    let mut obs_index = Vec::new();
    let mut unknown = Vec::new();
    for (j, l) in data.marker_labels.iter().enumerate() {
        if opts.exclude_markers.contains(l) {
            continue;
        }
        match set.markers.iter().find(|m| &m.label == l) {
            Some(m) => {
                markers.push(m.clone());
                obs_index.push(j);
            }
            None => unknown.push(l.clone()),
        }
    }
    let source = format!("segment {}", data.segment.name);
    if !unknown.is_empty() {
        warnings.push(
            source.clone(),
            format!(
                "{} labels are not in marker set {}: {} (ignored)",
                unknown.len(),
                set.name,
                unknown.join(", ")
            ),
        );
    }
    if markers.is_empty() {
        warnings.push(
            source,
            format!(
                "no observed label is in marker set {}: markers are not used",
                set.name
            ),
        );
        return Ok(None);
    }
    Ok(Some(MatchedMarkers {
        set: MarkerSet {
            name: set.name,
            description: set.description,
            markers,
        },
        obs_index,
    }))
}

/// Observed markers on the slots: positions `[100, M]` (capture frame, m), validity `[100, M]`
/// and the number of valid samples.
#[derive(Debug, Clone)]
pub struct MarkerObs {
    /// Positions (zero where missing), slot-major.
    pub positions: Vec<[f32; 3]>,
    /// True where observed.
    pub mask: Vec<bool>,
    /// Markers per slot (`M`).
    pub markers: usize,
    /// Number of observed samples.
    pub count: f32,
    /// The slots with at least one observed marker, in order.
    pub slots: Vec<usize>,
}

impl MarkerObs {
    /// The observations of the matched markers.
    pub fn new(data: &SlotData, matched: &MatchedMarkers) -> Self {
        let m = matched.obs_index.len();
        let mut positions = vec![[0.0f32; 3]; NUM_SLOTS * m];
        let mut mask = vec![false; NUM_SLOTS * m];
        for (k, row) in data.markers.iter().enumerate().take(NUM_SLOTS) {
            let Some(row) = row else { continue };
            for (i, &j) in matched.obs_index.iter().enumerate() {
                if let Some(p) = row.get(j).copied().flatten() {
                    positions[k * m + i] = p;
                    mask[k * m + i] = true;
                }
            }
        }
        Self::from_parts(positions, mask, m)
    }

    /// Observations from slot-major positions and validity of `markers` markers.
    pub fn from_parts(positions: Vec<[f32; 3]>, mask: Vec<bool>, markers: usize) -> Self {
        let count = mask.iter().filter(|x| **x).count() as f32;
        let slots = if markers == 0 {
            Vec::new()
        } else {
            mask.chunks_exact(markers)
                .enumerate()
                .filter(|(_, row)| row.iter().any(|x| *x))
                .map(|(k, _)| k)
                .collect()
        };
        Self {
            positions,
            mask,
            markers,
            count,
            slots,
        }
    }
}

/// The scans per slot with at most `cap_points` points each (a seeded subsample per slot); empty
/// slots are `None`.
pub fn scan_slots(data: &SlotData, cap_points: Option<usize>, seed: u64) -> Vec<Option<ScanSlot>> {
    data.scans
        .iter()
        .enumerate()
        .map(|(k, s)| {
            s.as_ref().filter(|p| !p.is_empty()).map(|pts| {
                let pts = match cap_points.filter(|&c| pts.len() > c) {
                    Some(c) => {
                        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                            seed ^ ((k as u64 + 1) * 0x9E37),
                        );
                        let mut keep = sample(&mut rng, pts.len(), c).into_vec();
                        keep.sort_unstable();
                        keep.iter().map(|&i| pts[i]).collect()
                    }
                    None => pts.clone(),
                };
                ScanSlot::new(pts)
            })
        })
        .collect()
}
