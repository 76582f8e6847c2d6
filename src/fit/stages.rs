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
    let r = opts.stages.robust_m;
    let mut stages = Vec::new();
    if markers {
        let coarse = every(COARSE_STRIDE);
        stages.push(Stage {
            kind: StageKind::Markers,
            body: BodyPoints::vertices(model, Some(&coarse[..MARKERS_VERTICES.min(coarse.len())])),
            scans: Arc::new((0..NUM_SLOTS).map(|_| None).collect()),
            plan: RunPlan {
                rounds: 1,
                iters: opts.stages.iters_markers,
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
            scans: Arc::new(scan_slots(data, Some(opts.stages.init_points), opts.seed)),
            plan: RunPlan {
                rounds: opts.stages.outer_init,
                iters: opts.stages.iters_init,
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
            scans: Arc::new(scan_slots(data, Some(opts.stages.coarse_points), opts.seed)),
            plan: RunPlan {
                rounds: opts.stages.outer_coarse,
                iters: opts.stages.iters_coarse,
                robust: (2.0 * r, r),
                tol_cost: TOL_COST,
                stall: None,
                memory: LBFGS_MEMORY,
            },
        });
        stages.push(Stage {
            kind: StageKind::Fine,
            body: BodyPoints::vertices(model, Some(&every(1))),
            scans: Arc::new(scan_slots(data, Some(opts.stages.fine_points), opts.seed)),
            plan: RunPlan {
                rounds: opts.stages.outer_fine,
                iters: opts.stages.iters_fine,
                robust: (r, r),
                tol_cost: TOL_COST,
                stall: None,
                memory: LBFGS_MEMORY,
            },
        });
    }
    stages
}
