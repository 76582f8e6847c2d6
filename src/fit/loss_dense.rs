//! `L_dense`: the robust two-way Chamfer of [`crate::fit::chamfer`] between each slot's scan and
//! the model's vertices in the capture frame, averaged over the slots with a scan (m²). It enters
//! the graph as `Σ v · ∂L_dense/∂v` with the per-vertex gradient formed from the nearest-neighbour
//! pairs, which stay fixed during an L-BFGS run (a smooth objective for the line search) and are
//! recomputed between runs (an ICP-style outer loop). The slots are shared by as many threads as
//! the current thread pool has (the results are summed in slot order, so the value does not
//! depend on the thread count).

use burn::tensor::{Tensor, TensorData};

use crate::body::lbs::BodyTensors;
use crate::fit::FitError;
use crate::fit::chamfer::{Pairs, chamfer_with_pairs, pairs};
use crate::fit::objective::{EvalState, Forward, LossTerm, Objective, Terms, values};
use crate::motion::chi::NUM_SLOTS;

/// One slot's Chamfer: slot, value, per-vertex gradient, refreshed pairs.
type SlotChamfer = (usize, f64, Vec<[f32; 3]>, Option<Pairs>);

/// The dense term.
pub(crate) struct Dense;

impl LossTerm for Dense {
    fn add(
        &self,
        obj: &Objective,
        f: &Forward,
        st: &mut EvalState,
        terms: &mut Terms,
    ) -> Result<Option<Tensor<1>>, FitError> {
        let scan_slots: Vec<usize> = (0..NUM_SLOTS)
            .filter(|&k| obj.scans.get(k).is_some_and(Option::is_some))
            .collect();
        if obj.weights.dense <= 0.0 || scan_slots.is_empty() {
            return Ok(None);
        }
        let v = f.to_capture(BodyTensors::skin(
            f.shaped.vertices.clone(),
            obj.body.weights(),
            &f.skel,
        ));
        let n = obj.body.num_vertices();
        let vals = values(v.clone())?;
        let t_ch = std::time::Instant::now();
        if st.pairs.len() != NUM_SLOTS {
            st.pairs = vec![None; NUM_SLOTS];
        }
        let refresh = obj.refresh_always || st.refresh_next;
        let robust = obj.robust_m.map(|c| st.robust_override.unwrap_or(c));
        st.refresh_next = false;
        let verts_of = |k: usize| -> Vec<[f32; 3]> {
            vals[k * n * 3..(k + 1) * n * 3]
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect()
        };
        let old = &st.pairs;
        let workers = rayon::current_num_threads().clamp(1, scan_slots.len());
        let results: Vec<Vec<SlotChamfer>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..workers)
                .map(|w| {
                    let slots: Vec<usize> = scan_slots
                        .iter()
                        .copied()
                        .skip(w)
                        .step_by(workers)
                        .collect();
                    let verts_of = &verts_of;
                    s.spawn(move || {
                        let mut out = Vec::with_capacity(slots.len());
                        for k in slots {
                            let Some(scan) = obj.scans[k].as_ref() else {
                                continue;
                            };
                            let verts = verts_of(k);
                            let fresh = (refresh || old[k].is_none()).then(|| pairs(scan, &verts));
                            let Some(pr) = fresh.as_ref().or(old[k].as_ref()) else {
                                continue;
                            };
                            let (val, g) = chamfer_with_pairs(scan, &verts, pr, robust);
                            out.push((k, val, g, fresh));
                        }
                        out
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().map_err(|_| FitError::Worker("Chamfer")))
                .collect::<Result<Vec<_>, _>>()
        })?;
        let ns = scan_slots.len() as f32;
        let mut grad = vec![0.0f32; NUM_SLOTS * n * 3];
        let mut dense = 0.0f64;
        let mut done = 0;
        let mut results: Vec<SlotChamfer> = results.into_iter().flatten().collect();
        results.sort_by_key(|r| r.0);
        for (k, val, g, fresh) in results {
            dense += val / ns as f64;
            for (i, gi) in g.iter().enumerate() {
                for a in 0..3 {
                    grad[(k * n + i) * 3 + a] = gi[a] / ns;
                }
            }
            if let Some(p) = fresh {
                st.pairs[k] = Some(p);
            }
            done += 1;
        }
        if done != scan_slots.len() {
            return Err(FitError::Worker("Chamfer (a slot without pairs)"));
        }
        st.chamfer_s += t_ch.elapsed().as_secs_f64();
        terms.dense = dense;
        let g = Tensor::<3>::from_data(TensorData::new(grad, [NUM_SLOTS, n, 3]), &obj.device);
        Ok(Some((v * g).sum().mul_scalar(obj.weights.dense as f32)))
    }
}
