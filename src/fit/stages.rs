//! The stage plan of a segment, coarse before fine, as data:
//!
//! - [`StageKind::Markers`] (when markers exist): markers only, one long run — they carry
//!   correspondences, so it lands in the right basin quickly;
//! - [`StageKind::Init`] (scans without markers): the start is far, so a cheap, long, wide-kernel
//!   dense stage (every 8th vertex, a few hundred points per scan) comes first;
//! - [`StageKind::Coarse`] and [`StageKind::Fine`] (with scans): every 4th vertex and at most
//!   1000 points per scan, then all vertices and at most 4000 points.
//!
//! The first stage of the plan is the one every start runs.

use std::sync::Arc;

use crate::body::model::BodyModel;
use crate::body::skin_grad::BodyPoints;
use crate::capture::resample::SlotData;
use crate::fit::FitOptions;
use crate::fit::chamfer::ScanSlot;
use crate::fit::data::scan_slots;
use crate::fit::driver::{LBFGS_MEMORY, RunPlan, TOL_COST};
use crate::motion::chi::NUM_SLOTS;

/// Which stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageKind {
    /// Markers only.
    Markers,
    /// Dense, wide kernel, sparse vertices (no markers to start from).
    Init,
    /// Dense, every 4th vertex.
    Coarse,
    /// Dense, all vertices.
    Fine,
}

impl StageKind {
    /// The name in logs and reports.
    pub fn name(self) -> &'static str {
        match self {
            StageKind::Markers => "markers",
            StageKind::Init => "init",
            StageKind::Coarse => "coarse",
            StageKind::Fine => "fine",
        }
    }

    /// Whether the dense term is on.
    pub fn dense(self) -> bool {
        !matches!(self, StageKind::Markers)
    }
}

/// One stage: its body vertices, its scans and how it is driven.
pub struct Stage {
    /// Which stage.
    pub kind: StageKind,
    /// The vertices the dense term uses.
    pub body: BodyPoints,
    /// Scans per slot at the stage's point budget (none in the markers stage).
    pub scans: Arc<Vec<Option<ScanSlot>>>,
    /// Rounds, iterations and robust scales.
    pub plan: RunPlan,
}

/// Vertex strides of the stages.
const MARKERS_VERTICES: usize = 8;
const INIT_STRIDE: usize = 8;
const COARSE_STRIDE: usize = 4;

/// The stages for a segment with scans (`dense`) and/or markers.
pub fn plan(
    model: &BodyModel,
    data: &SlotData,
    opts: &FitOptions,
    dense: bool,
    markers: bool,
) -> Vec<Stage> {
    let n = model.num_vertices();
    let every = |k: usize| -> Vec<usize> { (0..n).step_by(k).collect() };
    let r = opts.robust_m;
    let mut stages = Vec::new();
    if markers {
        let coarse = every(COARSE_STRIDE);
        stages.push(Stage {
            kind: StageKind::Markers,
            body: BodyPoints::vertices(model, Some(&coarse[..MARKERS_VERTICES.min(coarse.len())])),
            scans: Arc::new((0..NUM_SLOTS).map(|_| None).collect()),
            plan: RunPlan {
                rounds: 1,
                iters: opts.iters_markers,
                robust: (r, r),
                tol_cost: TOL_COST,
                stall: None,
                memory: LBFGS_MEMORY,
            },
        });
    }
    if dense && !markers {
        stages.push(Stage {
            kind: StageKind::Init,
            body: BodyPoints::vertices(model, Some(&every(INIT_STRIDE))),
            scans: Arc::new(scan_slots(data, Some(opts.init_points), opts.seed)),
            plan: RunPlan {
                rounds: opts.outer_init,
                iters: opts.iters_init,
                robust: (6.0 * r, 2.0 * r),
                tol_cost: TOL_COST,
                stall: None,
                memory: LBFGS_MEMORY,
            },
        });
    }
    if dense {
        stages.push(Stage {
            kind: StageKind::Coarse,
            body: BodyPoints::vertices(model, Some(&every(COARSE_STRIDE))),
            scans: Arc::new(scan_slots(data, Some(opts.coarse_points), opts.seed)),
            plan: RunPlan {
                rounds: opts.outer_coarse,
                iters: opts.iters_coarse,
                robust: (2.0 * r, r),
                tol_cost: TOL_COST,
                stall: None,
                memory: LBFGS_MEMORY,
            },
        });
        stages.push(Stage {
            kind: StageKind::Fine,
            body: BodyPoints::vertices(model, Some(&every(1))),
            scans: Arc::new(scan_slots(data, Some(opts.fine_points), opts.seed)),
            plan: RunPlan {
                rounds: opts.outer_fine,
                iters: opts.iters_fine,
                robust: (r, r),
                tol_cost: TOL_COST,
                stall: None,
                memory: LBFGS_MEMORY,
            },
        });
    }
    stages
}

/// Most slots whose scans the refinement fits when markers are fitted too: the markers carry the
/// motion at every slot, and the scans of neighbouring slots (about 90 per second) say nearly
/// the same, while a refinement iteration costs in proportion to the slots with scans. On the
/// first 6 real held-out test cycles (10,000 points and markers, 100 frames) the scans of every
/// slot for at most 200 iterations gave 11.9 mm per-vertex error (refinement 2.2 s), of every
/// slot for 400 iterations 10.8 (3.4 s), of 20 slots for 1200 10.5 (3.0 s), of 34 slots 9.7
/// (4.6 s); the 10 other cycles 270–279 12.4 → 11.6 mm (2.1 → 2.7 s) with 20. Without markers
/// the scans of fewer slots lose the motion between them (34 slots: 12.2 → 15.0 mm).
pub const REFINE_SCAN_SLOTS_WITH_MARKERS: usize = 20;

/// `stage` with the scans of at most `max_slots` of its slots with scans, evenly spread over them
/// (every ⌈n / max⌉-th from the first), rebuilt from `data` as the stage's own (the same seeded
/// subsample per slot, at most `points` points); `None` when it has no more than `max_slots`.
pub fn thinned(
    stage: &Stage,
    data: &SlotData,
    points: usize,
    seed: u64,
    max_slots: usize,
) -> Option<Stage> {
    let filled: Vec<usize> = (0..NUM_SLOTS)
        .filter(|&k| stage.scans.get(k).is_some_and(Option::is_some))
        .collect();
    if filled.len() <= max_slots {
        return None;
    }
    let step = filled.len().div_ceil(max_slots.max(1));
    let keep: Vec<bool> = (0..NUM_SLOTS)
        .map(|k| filled.iter().step_by(step).any(|&f| f == k))
        .collect();
    let scans = scan_slots(data, Some(points), seed)
        .into_iter()
        .zip(keep)
        .map(|(s, keep)| s.filter(|_| keep))
        .collect();
    Some(Stage {
        kind: stage.kind,
        body: stage.body.clone(),
        scans: Arc::new(scans),
        plan: stage.plan,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::Segment;

    fn data(slots: impl Fn(usize) -> bool) -> SlotData {
        SlotData {
            segment: Segment {
                name: "s".into(),
                start_s: 0.0,
                end_s: 1.0,
            },
            times_s: (0..NUM_SLOTS).map(|k| k as f32 / 99.0).collect(),
            scans: (0..NUM_SLOTS)
                .map(|k| {
                    slots(k).then(|| {
                        (0..50)
                            .map(|i| [k as f32, i as f32 * 0.01, 0.5])
                            .collect::<Vec<_>>()
                    })
                })
                .collect(),
            marker_labels: Vec::new(),
            markers: vec![None; NUM_SLOTS],
            scan_frame_of_slot: vec![None; NUM_SLOTS],
        }
    }

    fn stage(d: &SlotData) -> Stage {
        Stage {
            kind: StageKind::Coarse,
            body: BodyPoints::default(),
            scans: Arc::new(scan_slots(d, Some(20), 7)),
            plan: RunPlan {
                rounds: 1,
                iters: 1,
                robust: (0.05, 0.05),
                tol_cost: TOL_COST,
                stall: None,
                memory: LBFGS_MEMORY,
            },
        }
    }

    #[test]
    fn a_thinned_stage_keeps_evenly_spread_slots_with_the_same_scans() {
        let d = data(|_| true);
        let s = stage(&d);
        let t = thinned(&s, &d, 20, 7, 20).expect("100 slots are more than 20");
        let kept: Vec<usize> = (0..NUM_SLOTS).filter(|&k| t.scans[k].is_some()).collect();
        assert_eq!(kept, (0..NUM_SLOTS).step_by(5).collect::<Vec<_>>());
        for k in kept {
            let (a, b) = (t.scans[k].as_ref().unwrap(), s.scans[k].as_ref().unwrap());
            assert_eq!(a.points, b.points, "slot {k}");
        }
        // Every third of 60 filled slots: 20 of them; 20 or fewer are left as they are.
        let d = data(|k| k % 5 != 0 && k % 5 != 2);
        let t = thinned(&stage(&d), &d, 20, 7, 20).unwrap();
        assert_eq!(t.scans.iter().filter(|s| s.is_some()).count(), 20);
        let d = data(|k| k % 5 == 0);
        assert!(thinned(&stage(&d), &d, 20, 7, 20).is_none());
    }
}
