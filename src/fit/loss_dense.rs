//! `L_dense`: the robust two-way Chamfer of [`crate::fit::chamfer`] between each slot's scan and
//! the model's vertices in the capture frame, averaged over the slots with a scan (m²). The
//! stage's vertices are skinned at those slots only; the per-vertex gradient is formed from the
//! nearest-neighbour pairs, which stay fixed during an L-BFGS run (a smooth objective for the line
//! search) and are recomputed between runs (an ICP-style outer loop), and goes back through the
//! skinning analytically. The slots are shared by as many threads as the current thread pool has
//! (the results are summed in slot order, so the value does not depend on the thread count).

use crate::body::skin_grad::{skin, skin_backward};
use crate::fit::FitError;
use crate::fit::chamfer::{Pairs, chamfer_with_pairs, pairs};
use crate::fit::objective::{BodyGrad, BodyTerm, EvalState, Objective, Posed, Terms};
use crate::motion::chi::NUM_SLOTS;

/// One slot's Chamfer: row, value, per-vertex gradient, refreshed pairs.
type SlotChamfer = (usize, f64, Vec<[f32; 3]>, Option<Pairs>);

/// The dense term.
pub(crate) struct Dense;

impl BodyTerm for Dense {
    fn add(
        &self,
        obj: &Objective,
        posed: &Posed,
        st: &mut EvalState,
        terms: &mut Terms,
        grad: &mut BodyGrad,
    ) -> Result<f64, FitError> {
        let scan_slots: Vec<usize> = (0..NUM_SLOTS)
            .filter(|&k| obj.scans.get(k).is_some_and(Option::is_some))
            .collect();
        if obj.weights.dense <= 0.0 || scan_slots.is_empty() || obj.body.is_empty() {
            return Ok(0.0);
        }
        let rest = obj.body.shape.shape(&posed.beta);
        let verts = skin(&rest, &obj.body.skin, &posed.transforms, &scan_slots);
        let n = obj.body.len();
        let t_ch = std::time::Instant::now();
        if st.pairs.len() != NUM_SLOTS {
            st.pairs = vec![None; NUM_SLOTS];
        }
        let refresh = obj.refresh_always || st.refresh_next;
        let robust = obj.robust_m.map(|c| st.robust_override.unwrap_or(c));
        st.refresh_next = false;
        let old = &st.pairs;
        let workers = rayon::current_num_threads().clamp(1, scan_slots.len());
        let results: Vec<Vec<SlotChamfer>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..workers)
                .map(|w| {
                    let rows: Vec<usize> = (0..scan_slots.len()).skip(w).step_by(workers).collect();
                    let (verts, scan_slots) = (&verts, &scan_slots);
                    s.spawn(move || {
                        let mut out = Vec::with_capacity(rows.len());
                        for r in rows {
                            let k = scan_slots[r];
                            let Some(scan) = obj.scans[k].as_ref() else {
                                continue;
                            };
                            let vs = &verts[r * n..(r + 1) * n];
                            let fresh = (refresh || old[k].is_none()).then(|| {
                                let mut p = pairs(scan, vs);
                                p.normals = obj.body.posed_normals(&posed.transforms, k);
                                p
                            });
                            let Some(pr) = fresh.as_ref().or(old[k].as_ref()) else {
                                continue;
                            };
                            let (val, g) = chamfer_with_pairs(scan, vs, pr, robust);
                            out.push((r, val, g, fresh));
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
        let ns = scan_slots.len() as f64;
        let scale = (obj.weights.dense / ns) as f32;
        let mut g_verts = vec![[0.0f32; 3]; scan_slots.len() * n];
        let mut dense = 0.0f64;
        let mut done = 0;
        let mut results: Vec<SlotChamfer> = results.into_iter().flatten().collect();
        results.sort_by_key(|r| r.0);
        for (r, val, g, fresh) in results {
            dense += val / ns;
            for (dst, gi) in g_verts[r * n..(r + 1) * n].iter_mut().zip(&g) {
                *dst = gi.map(|x| x * scale);
            }
            if let Some(p) = fresh {
                st.pairs[scan_slots[r]] = Some(p);
            }
            done += 1;
        }
        if done != scan_slots.len() {
            return Err(FitError::Worker("Chamfer (a slot without pairs)"));
        }
        st.chamfer_s += t_ch.elapsed().as_secs_f64();
        terms.dense = dense;
        let d_rest = skin_backward(
            &rest,
            &obj.body.skin,
            &posed.transforms,
            &scan_slots,
            &g_verts,
            &mut grad.transforms,
        );
        obj.body.shape.backward(&d_rest, &mut grad.beta);
        Ok(obj.weights.dense * dense)
    }
}
