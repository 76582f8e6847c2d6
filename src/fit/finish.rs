//! A start's fit after its first stage: the marker placement, the later stages of the latent
//! code, the decoded motion and its refinement.

use std::sync::Arc;

use burn::tensor::{Tensor, TensorData};

use crate::capture::align::Alignment;
use crate::decoder::model::Cvae;
use crate::error::Error;
use crate::fit::builder::ObjectiveBuilder;
use crate::fit::driver::{StageLog, run_stage};
use crate::fit::ensemble::Member;
use crate::fit::objective::values;
use crate::fit::stages::{Stage, StageKind};
use crate::fit::weights::{Weights, balanced};
use crate::fit::{FitOptions, placement, refine};

/// What every start's finishing shares.
pub(crate) struct Finishing<'a> {
    pub builder: &'a ObjectiveBuilder,
    /// The stages; the first is the one the starts ran.
    pub stages: &'a [Stage],
    /// The stage the refinement runs at, when it runs.
    pub refine_stage: Option<&'a Stage>,
    pub opts: &'a FitOptions,
    pub have_markers: bool,
    /// Slots that carry data.
    pub filled_slots: usize,
    pub decoder: &'a Cvae,
}

impl Finishing<'_> {
    /// Finishes the start at `p` (first-stage parameters, alignment `a`), appending the runs'
    /// logs to `logs`.
    ///
    /// # Errors
    /// An evaluation or run that fails.
    pub fn finish(
        &self,
        a: &Alignment,
        mut p: Vec<f64>,
        logs: &mut Vec<StageLog>,
    ) -> Result<Member, Error> {
        let (builder, opts) = (self.builder, self.opts);
        let first = &self.stages[0];
        let placing = builder.placement_ratio.is_some()
            && builder.markers.as_ref().is_some_and(|m| !m.is_empty());
        let layout = builder.layout(placing);
        if placing {
            let (q, log) = placement::estimate_placement(
                builder,
                first,
                a,
                &p,
                opts.prior_z,
                opts.prior_beta,
            )?;
            p = q;
            logs.push(log);
        }
        let refining = self.refine_stage.is_some();
        // With markers and a refinement, the prior fit ends after the markers stage: the
        // refinement (markers first, then the scans) supersedes the dense stages of the latent
        // code, which move the fit little at 1.5 s per segment. Without markers it supersedes the
        // fine stage (16 real held-out cycles, dense only, 400 refinement iterations: 19.8 / 17.4
        // mm mean / median with it and without; 8 generated test captures 16.5 / 9.5 and 16.7 /
        // 9.5; 0.9 s per fit).
        for stage in self.stages.iter().skip(1) {
            if refining && (first.kind == StageKind::Markers || stage.kind == StageKind::Fine) {
                break;
            }
            let mut probe = builder.objective(stage, a, Weights::ZERO, layout);
            let w = balanced(
                &mut probe,
                &p,
                stage.kind.dense(),
                self.have_markers,
                opts.prior_z,
                opts.prior_beta,
            )?;
            let obj = Arc::new(builder.objective(stage, a, w, layout));
            let (q, log) = run_stage(obj, p, stage.plan, stage.kind.name())?;
            p = q;
            logs.push(log);
        }
        let device = self.decoder.basis().device();
        let v = layout.view(&p);
        let z: Vec<f32> = v.motion().iter().map(|x| *x as f32).collect();
        let mut beta = v.beta_f32();
        let zt = Tensor::<2>::from_data(TensorData::new(z.clone(), [1, z.len()]), &device);
        let bt = Tensor::<2>::from_data(TensorData::new(beta.to_vec(), [1, beta.len()]), &device);
        let mut chi = values(self.decoder.decode(zt, bt))?;
        let (mut dyaw, mut dt) = (v.dyaw(), v.dt());
        let mut marker_offsets = v.placement_f32();
        if let Some(stage) = self.refine_stage {
            let ropts = FitOptions {
                refine_basis: refine::basis_for(opts.refine_basis, self.filled_slots),
                ..opts.clone()
            };
            // With scans and markers, the markers first (an iteration costs a tenth), then the
            // scans from there, anchored at the markers' motion.
            if stage.kind.dense() && first.kind == StageKind::Markers {
                let (q, refined, free_layout, mut log) =
                    refine::refine(builder, first, a, layout, &p, &chi, &ropts)?;
                p = layout.assemble(layout.view(&p).motion(), &free_layout.view(&q));
                chi = refined;
                log.name = "refine (markers)".into();
                logs.push(log);
            }
            let (q, refined, free_layout, log) =
                refine::refine(builder, stage, a, layout, &p, &chi, &ropts)?;
            let r = free_layout.view(&q);
            chi = refined;
            beta = r.beta_f32();
            (dyaw, dt) = (r.dyaw(), r.dt());
            marker_offsets = r.placement_f32();
            logs.push(log);
        }
        let marker_ms = match logs.last() {
            Some(l) if self.have_markers => l.end.mocap,
            _ => f64::INFINITY,
        };
        Ok(Member {
            chi,
            beta,
            dyaw,
            dt,
            marker_offsets,
            z,
            marker_ms,
        })
    }
}
