//! The data of one segment as the objective consumes it: the marker set matched to the observed
//! labels, the observed markers as `[100, M, 3]` tensors with their validity mask (capture frame,
//! m), and the scans per slot, subsampled (seeded) to a stage's point budget.

use rand::SeedableRng;
use rand::seq::index::sample;

use crate::body::clusters;
use crate::body::labels::{Source, match_labels, normalise};
use crate::body::markers::{Marker, MarkerSet};
use crate::body::model::BodyModel;
use crate::capture::Capture;
use crate::capture::resample::SlotData;
use crate::error::Error;
use crate::fit::FitOptions;
use crate::fit::chamfer::ScanSlot;
use crate::motion::chi::NUM_SLOTS;
use crate::warnings::Warnings;

/// The observed labels that map to body points, in observation order, and for each of them the
/// column of the observed label; the labels left for [`crate::fit::attach`].
#[derive(Debug, Clone)]
pub struct MatchedMarkers {
    /// The markers of the mapped labels.
    pub set: MarkerSet,
    /// `obs_index[i]`: column of marker `i` in the slot data.
    pub obs_index: Vec<usize>,
    /// Where each marker comes from (set, dictionary, attached).
    pub sources: Vec<Source>,
    /// Columns of the labels no set or dictionary knows.
    pub unknown: Vec<usize>,
    /// The set's markers whose labels the data lacks (or the options exclude): written to
    /// `markers_fitted.c3d` too.
    pub absent: Vec<Marker>,
    /// Cluster markers among the unknown labels on their segments' provisional points, for the
    /// first fit when too few labels are known ([`crate::body::clusters`]); empty otherwise.
    pub provisional: Vec<(usize, Marker, Source)>,
}

impl MatchedMarkers {
    /// The markers with `more` added (column, marker, source), in column order.
    pub fn with(&self, more: &[(usize, Marker, Source)]) -> Self {
        let mut rows: Vec<(usize, Marker, Source)> = self
            .obs_index
            .iter()
            .zip(&self.set.markers)
            .zip(&self.sources)
            .map(|((c, m), s)| (*c, m.clone(), s.clone()))
            .chain(more.iter().cloned())
            .collect();
        rows.sort_by_key(|r| r.0);
        let added: Vec<usize> = more.iter().map(|r| r.0).collect();
        Self {
            set: MarkerSet {
                markers: rows.iter().map(|r| r.1.clone()).collect(),
                ..self.set.clone()
            },
            obs_index: rows.iter().map(|r| r.0).collect(),
            sources: rows.into_iter().map(|r| r.2).collect(),
            unknown: self
                .unknown
                .iter()
                .copied()
                .filter(|c| !added.contains(c))
                .collect(),
            absent: self.absent.clone(),
            provisional: Vec::new(),
        }
    }

    /// The markers the first fit uses: these with the provisional cluster markers.
    pub fn first_fit(&self) -> Self {
        self.with(&self.provisional)
    }
}

/// Maps the observed labels to body points ([`crate::body::labels::match_labels`]) with the
/// options' marker set, else the calibration's, else the shipped set that knows the most labels;
/// the landmark dictionary takes the labels the set does not know. Labels excluded by the options
/// are left out; what maps where is logged, unknown labels are reported when they will not be
/// attached. `None` when no label maps to the body.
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
        .markers
        .set
        .clone()
        .or_else(|| cap.calib.marker_set().map(str::to_string));
    let base = cap.calib.path.parent().unwrap_or(std::path::Path::new("."));
    let set = match &opts.markers.given {
        Some(given) => Some(MarkerSet::clone(given)),
        None => name
            .map(|n| MarkerSet::resolve(&n, base, model.num_vertices()))
            .transpose()?,
    };
    let columns: Vec<usize> = (0..data.marker_labels.len())
        .filter(|&j| !opts.markers.exclude.contains(&data.marker_labels[j]))
        .collect();
    let labels: Vec<String> = columns
        .iter()
        .map(|&j| data.marker_labels[j].clone())
        .collect();
    let m = match_labels(&labels, set, model)?;
    let source = format!("segment {}", data.segment.name);
    let set_name = m.set_name.clone().unwrap_or_else(|| "dictionary".into());
    let dict: Vec<String> = m
        .markers
        .iter()
        .zip(&m.sources)
        .filter(|(_, s)| matches!(s, Source::Dictionary(..)))
        .map(|(k, s)| format!("{} ({s})", k.label))
        .collect();
    if !dict.is_empty() {
        tracing::info!(
            "{source}: {} labels from the landmark dictionary: {}",
            dict.len(),
            dict.join(", ")
        );
    }
    let unknown: Vec<usize> = m.unknown.iter().map(|(i, _)| columns[*i]).collect();
    let provisional = if opts.markers.attach && m.markers.len() < clusters::MIN_KNOWN {
        provisional_clusters(&unknown, data, model)?
    } else {
        Vec::new()
    };
    if !provisional.is_empty() {
        let list: Vec<String> = provisional
            .iter()
            .map(|(_, k, s)| format!("{} ({s})", k.label))
            .collect();
        tracing::info!(
            "{source}: {} labels known, too few to fit first; the first fit places cluster markers on their segments: {}",
            m.markers.len(),
            list.join(", ")
        );
    }
    if !unknown.is_empty()
        && (!opts.markers.attach || (m.markers.is_empty() && provisional.is_empty()))
    {
        let names: Vec<&str> = unknown
            .iter()
            .map(|&j| data.marker_labels[j].as_str())
            .collect();
        let why = if m.markers.is_empty() {
            "and no known label to attach them after"
        } else {
            "(attachment is off)"
        };
        warnings.push(
            source.clone(),
            format!(
                "{} labels are in neither marker set {set_name} nor the landmark dictionary {why}: {} (ignored)",
                names.len(),
                names.join(", ")
            ),
        );
    }
    if m.markers.is_empty() && provisional.is_empty() {
        return Ok(None);
    }
    Ok(Some(MatchedMarkers {
        set: MarkerSet {
            name: set_name,
            description: String::new(),
            beta: m.beta,
            calibration: None,
            markers: m.markers,
        },
        obs_index: m.index.iter().map(|&i| columns[i]).collect(),
        sources: m.sources,
        unknown: if opts.markers.attach {
            unknown
        } else {
            Vec::new()
        },
        absent: m.absent,
        provisional,
    }))
}

/// The cluster markers among the labels of `columns`, each on its segment's provisional point,
/// when they cover at least [`clusters::MIN_SEGMENTS`] segments; else none.
///
/// # Errors
/// A segment whose point does not resolve on the model (a bug in the cluster table).
fn provisional_clusters(
    columns: &[usize],
    data: &SlotData,
    model: &BodyModel,
) -> Result<Vec<(usize, Marker, Source)>, Error> {
    let mut out = Vec::new();
    let mut segments: Vec<String> = Vec::new();
    for &c in columns {
        let label = &data.marker_labels[c];
        let Some((seg, side)) = clusters::parse(&normalise(label)) else {
            continue;
        };
        let what = clusters::describe(seg, side);
        out.push((
            c,
            clusters::provisional(seg, side, label, model)?,
            Source::Cluster(what.clone()),
        ));
        if !segments.contains(&what) {
            segments.push(what);
        }
    }
    if segments.len() < clusters::MIN_SEGMENTS {
        out.clear();
    }
    Ok(out)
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
