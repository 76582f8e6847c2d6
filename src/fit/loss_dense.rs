//! `L_dense`: the robust two-way Chamfer of [`crate::fit::chamfer`] between each slot's scan and
//! the model's vertices in the capture frame, averaged over the slots with a scan (m²). The
//! stage's vertices are skinned at those slots only; the per-vertex gradient is formed from the
//! nearest-neighbour pairs, which stay fixed during an L-BFGS run (a smooth objective for the line
//! search) and are recomputed between runs (an ICP-style outer loop), and goes back through the
//! skinning analytically.
//!
//! The floor term ([`crate::fit::floor`]) rides on the same pass: it needs the slot's vertices
//! too, and weighs with the dense term.
//!
//! A scan is compared with the model at its own time: a scanner frame lies up to half a scanner
//! period from the slot it fills (10 ms at 50 fps, about a slot), so the slot's transforms are
//! blended with its neighbour's at the frame's time ([`Objective::scan_blend`]) and the gradient
//! is shared between the two.
//!
//! Each slot's pass is fused — skin, Chamfer, and the skinning's backward — so that the slot's
//! vertices and their gradient stay in cache; the slots go over the thread pool in fixed groups
//! and the groups' sums are added in slot order (the value and gradient do not depend on the
//! thread count).

use rayon::prelude::*;

use crate::body::model::NUM_JOINTS;
use crate::body::skin_grad::{Affine, skin_frame, skin_frame_backward};
use crate::fit::FitError;
use crate::fit::chamfer::{Pairs, chamfer_with_pairs, pairs};
use crate::fit::objective::{BodyGrad, BodyTerm, EvalState, Objective, Posed, Terms};
use crate::motion::chi::NUM_SLOTS;

/// Scan slots per group of the fused pass.
const GROUP: usize = 4;

/// One slot's result: slot, Chamfer value, floor term's value, gradient of the transforms it was
/// skinned with, refreshed pairs.
type SlotOut = (usize, f64, f64, [Affine; NUM_JOINTS], Option<Pairs>);

/// The transforms at which slot `k`'s scan is compared: the slot's own, or blended linearly
/// with its neighbour's at the scan's time (slots are ≈ 10 ms apart: the blend of two nearby
/// rotations stays within rounding of a rotation).
fn scan_transforms(posed: &Posed, k: usize, blend: Option<(usize, f32)>) -> [Affine; NUM_JOINTS] {
    let at = |s: usize| &posed.transforms[s * NUM_JOINTS..(s + 1) * NUM_JOINTS];
    let own = at(k);
    match blend {
        None => std::array::from_fn(|j| own[j]),
        Some((n, alpha)) => {
            let other = at(n);
            std::array::from_fn(|j| {
                std::array::from_fn(|c| (1.0 - alpha) * own[j][c] + alpha * other[j][c])
            })
        }
    }
}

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
        let n = obj.body.len();
        let t_dense = std::time::Instant::now();
        if st.pairs.len() != NUM_SLOTS {
            st.pairs = vec![None; NUM_SLOTS];
        }
        let refresh = obj.refresh_always || st.refresh_next;
        let robust = obj.robust_m.map(|c| st.robust_override.unwrap_or(c));
        st.refresh_next = false;
        let old = &st.pairs;
        let scale = (obj.weights.dense / scan_slots.len() as f64) as f32;
        let groups: Vec<(Vec<SlotOut>, Vec<[f32; 3]>)> = scan_slots
            .par_chunks(GROUP)
            .map(|slots| {
                let mut verts = vec![[0.0f32; 3]; n];
                let mut d_rest = vec![[0.0f32; 3]; n];
                let mut out = Vec::with_capacity(slots.len());
                for &k in slots {
                    let Some(scan) = obj.scans[k].as_ref() else {
                        continue;
                    };
                    let blended = scan_transforms(posed, k, obj.blend_of(k));
                    let a = &blended[..];
                    skin_frame(&rest, &obj.body.skin, a, &mut verts);
                    // The pairs' normals are the slot's own (they only orient the point-to-plane
                    // distance; a slot apart they differ by a few degrees at most).
                    let fresh = (refresh || old[k].is_none()).then(|| {
                        let mut p = pairs(scan, &verts);
                        p.normals = obj.body.posed_normals(&posed.transforms, k);
                        p
                    });
                    let Some(pr) = fresh.as_ref().or(old[k].as_ref()) else {
                        continue;
                    };
                    let (val, mut g) = chamfer_with_pairs(scan, &verts, pr, robust);
                    g.iter_mut().for_each(|x| *x = x.map(|c| c * scale));
                    let on_floor = obj
                        .floor
                        .as_ref()
                        .map_or(0.0, |f| f.add_slot(&verts, scale, &mut g));
                    let mut d_a = [[0.0f32; 12]; NUM_JOINTS];
                    skin_frame_backward(&rest, &obj.body.skin, a, 0..n, &g, &mut d_a, &mut d_rest);
                    out.push((k, val, on_floor, d_a, fresh));
                }
                (out, d_rest)
            })
            .collect();
        let ns = scan_slots.len() as f64;
        let mut dense = 0.0f64;
        let mut floor = 0.0f64;
        let mut done = 0;
        let mut d_rest = vec![[0.0f32; 3]; n];
        for (slots, dr) in groups {
            for (k, val, on_floor, d_a, fresh) in slots {
                dense += val / ns;
                floor += on_floor / ns;
                // The blend's backward: (1 − α) of the gradient to the slot, α to its neighbour.
                let (n, alpha) = obj.blend_of(k).unwrap_or((k, 0.0));
                let shares = [(k, 1.0 - alpha), (n, alpha)];
                for (s, share) in shares.into_iter().filter(|(_, w)| *w != 0.0) {
                    for (dst, src) in grad.transforms[s * NUM_JOINTS..(s + 1) * NUM_JOINTS]
                        .iter_mut()
                        .zip(&d_a)
                    {
                        (0..12).for_each(|c| dst[c] += share * src[c]);
                    }
                }
                if let Some(p) = fresh {
                    st.pairs[k] = Some(p);
                }
                done += 1;
            }
            for (a, b) in d_rest.iter_mut().zip(&dr) {
                (0..3).for_each(|c| a[c] += b[c]);
            }
        }
        if done != scan_slots.len() {
            return Err(FitError::Worker("Chamfer (a slot without pairs)"));
        }
        st.dense_s += t_dense.elapsed().as_secs_f64();
        terms.dense = dense;
        terms.floor = floor;
        obj.body.shape.backward(&d_rest, &mut grad.beta);
        Ok(obj.weights.dense * (dense + floor))
    }
}
