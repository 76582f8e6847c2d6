//! The motion between the slots that carry data. The refinement leaves there the prior's motion
//! plus a smooth residual; where the prior does not know the motion (a dance through a gait
//! decoder) that is worse than an interpolation of the fitted slots. So the slots between two
//! slots with data take the cubic interpolation of the fitted χ through them plus α times the
//! prior's own departure from its interpolation through the same slots (a pattern fill with the
//! prior as the donor). α is chosen on the data: each interior slot with data is left out,
//! predicted from the others at each α of [`ALPHAS`], and scored by how far its scan points and
//! markers are from the body posed there; the α with the least error is used. α = 1 keeps the
//! prior's shape between the slots (gait seen at a few frames), α = 0 is the plain
//! interpolation (a motion the prior does not explain). Slots before the first and after the
//! last slot with data keep the refined χ.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::body::model::{BodyModel, SkinWeights, forward_kinematics, skin};
use crate::fit::SegmentFit;
use crate::math::Vec3;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS, decode_slot};

/// Values of χ the interpolation carries: all but the slot time (the last), which is the
/// prior's.
const MOTION_DIM: usize = CHI_DIM - 1;

/// The cubic Hermite interpolation at `x` of the samples (`xs` increasing, at least 2), with
/// tangents from the neighbouring differences (Catmull-Rom on even spacing; one-sided at the
/// ends).
fn hermite(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let n = xs.len();
    let i = xs.partition_point(|&t| t <= x).clamp(1, n - 1) - 1;
    let slope = |a: usize| (ys[a + 1] - ys[a]) / (xs[a + 1] - xs[a]);
    let tangent = |a: usize| match a {
        0 => slope(0),
        a if a == n - 1 => slope(n - 2),
        a => 0.5 * (slope(a - 1) + slope(a)),
    };
    let h = xs[i + 1] - xs[i];
    let t = (x - xs[i]) / h;
    let (t2, t3) = (t * t, t * t * t);
    (2.0 * t3 - 3.0 * t2 + 1.0) * ys[i]
        + (t3 - 2.0 * t2 + t) * h * tangent(i)
        + (-2.0 * t3 + 3.0 * t2) * ys[i + 1]
        + (t3 - t2) * h * tangent(i + 1)
}

/// Component `c` of χ at the slots `at`.
fn column(chi: &[f32], at: &[usize], c: usize) -> Vec<f64> {
    at.iter()
        .map(|&k| f64::from(chi[k * CHI_DIM + c]))
        .collect()
}

/// The prior's weights tried.
const ALPHAS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];
/// Interior slots with data needed to choose α.
const MIN_LEFT_OUT: usize = 3;
/// At most this many slots are left out, evenly spread.
const MAX_LEFT_OUT: usize = 24;
/// Scan points per left-out slot scored, evenly spread.
const SCORED_POINTS: usize = 400;

/// χ at the slots `at` given by the interpolation of `fitted` through `kept` (sorted) plus
/// `alpha` times the prior's departure from its own interpolation there.
fn fill(fitted: &[f32], prior: &[f32], kept: &[usize], at: &[usize], alpha: f64, out: &mut [f32]) {
    let xs: Vec<f64> = kept.iter().map(|&k| k as f64).collect();
    for c in 0..MOTION_DIM {
        let (ys, ps) = (column(fitted, kept, c), column(prior, kept, c));
        for &k in at {
            let x = k as f64;
            let departure = f64::from(prior[k * CHI_DIM + c]) - hermite(&xs, &ps, x);
            out[k * CHI_DIM + c] = (hermite(&xs, &ys, x) + alpha * departure) as f32;
        }
    }
}

/// The body of a fit, posed at one slot at a time: its rest mesh and joints, its markers' rest
/// positions, skin weights and joints, and each marker's column in the slot data.
struct SlotBody<'a> {
    fit: &'a SegmentFit,
    model: &'a BodyModel,
    rest: (Vec<[f32; 3]>, Vec<[f32; 3]>),
    markers: Option<MarkerRig>,
    columns: Vec<Option<usize>>,
}

/// Markers' rest positions, skin weights and the rest joints.
type MarkerRig = (Vec<[f32; 3]>, SkinWeights, Vec<[f32; 3]>);

impl<'a> SlotBody<'a> {
    fn new(fit: &'a SegmentFit, model: &'a BodyModel) -> Self {
        let markers = fit
            .marker_set
            .as_ref()
            .map(|set| fit.marker_rig(model, set, &fit.marker_offsets));
        let columns = fit.marker_set.as_ref().map_or_else(Vec::new, |set| {
            set.markers
                .iter()
                .map(|m| fit.data.marker_labels.iter().position(|l| l == &m.label))
                .collect()
        });
        Self {
            fit,
            model,
            rest: model.rest(&fit.beta),
            markers,
            columns,
        }
    }

    /// How far slot `k`'s data is from the body with χ `chi` at that slot (m): the median
    /// distance of its scan points to the vertices plus the mean distance of its markers.
    fn slot_error(&self, chi: &[f32], k: usize) -> f64 {
        let fit = self.fit;
        let pose = decode_slot(&chi[k * CHI_DIM..(k + 1) * CHI_DIM]);
        let (r, t) = fit.rigid();
        let to_capture = |p: &[f32; 3]| -> [f32; 3] {
            let q = r * Vec3::from(*p) + t;
            [q.x, q.y, q.z]
        };
        let mut err = 0.0;
        if let Some(scan) = fit.data.scans[k].as_ref().filter(|s| !s.is_empty()) {
            let skel = forward_kinematics(&self.rest.1, &pose);
            let verts: Vec<[f32; 3]> = skin(&self.rest.0, &self.model.weights, &skel)
                .iter()
                .map(to_capture)
                .collect();
            if let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(&verts) {
                let step = scan.len().div_ceil(SCORED_POINTS).max(1);
                let d: Vec<f64> = scan
                    .iter()
                    .step_by(step)
                    .map(|p| {
                        let n = tree
                            .query(p)
                            .nearest_one::<SquaredEuclidean<f32>>()
                            .execute();
                        f64::from(n.distance).sqrt()
                    })
                    .collect();
                err += crate::math::median(&d).unwrap_or(0.0);
            }
        }
        if let (Some(row), Some((rest, w, j))) = (fit.data.markers[k].as_ref(), &self.markers) {
            let pts = skin(rest, w, &forward_kinematics(j, &pose));
            let (mut sum, mut n) = (0.0, 0usize);
            for (col, p) in self.columns.iter().zip(&pts) {
                if let Some(o) = col.and_then(|c| row.get(c).copied().flatten()) {
                    let q = to_capture(p);
                    sum += f64::from((0..3).map(|a| (q[a] - o[a]).powi(2)).sum::<f32>().sqrt());
                    n += 1;
                }
            }
            if n > 0 {
                err += sum / n as f64;
            }
        }
        err
    }
}

/// The α whose predictions of the left-out slots are nearest their data.
fn choose_alpha(
    fit: &SegmentFit,
    model: &BodyModel,
    prior: &[f32],
    filled: &[usize],
) -> Option<f64> {
    let interior = filled.len().saturating_sub(2);
    if interior < MIN_LEFT_OUT {
        return None;
    }
    let body = SlotBody::new(fit, model);
    let count = interior.min(MAX_LEFT_OUT);
    let mut totals = [0.0f64; ALPHAS.len()];
    let mut chi = fit.chi.clone();
    for i in (0..count).map(|i| 1 + i * interior / count) {
        let mut kept = filled.to_vec();
        let out = kept.remove(i);
        for (alpha, total) in ALPHAS.iter().zip(&mut totals) {
            fill(&fit.chi, prior, &kept, &[out], *alpha, &mut chi);
            *total += body.slot_error(&chi, out);
        }
    }
    // The first α of the least total (ties: the smaller α).
    let best = (0..ALPHAS.len()).fold(0, |b, a| if totals[a] < totals[b] { a } else { b });
    Some(ALPHAS[best])
}

/// Replaces the refined χ of `fit` at the slots between its first and last slot with data
/// that carry none (see the module's comment); `prior` is the prior's χ before the refinement.
/// Returns α, or `None` (χ unchanged) when there is nothing between the slots or too little to
/// choose α on.
pub(crate) fn between_slots(fit: &mut SegmentFit, prior: &[f32], model: &BodyModel) -> Option<f64> {
    if fit.chi.len() != NUM_SLOTS * CHI_DIM || prior.len() != fit.chi.len() {
        return None;
    }
    let filled: Vec<usize> = (0..NUM_SLOTS)
        .filter(|&k| fit.data.scans[k].is_some() || fit.data.markers[k].is_some())
        .collect();
    let (first, last) = (*filled.first()?, *filled.last()?);
    let gaps: Vec<usize> = (first..=last)
        .filter(|k| filled.binary_search(k).is_err())
        .collect();
    if gaps.is_empty() {
        return None;
    }
    let alpha = choose_alpha(fit, model, prior, &filled)?;
    let mut chi = fit.chi.clone();
    fill(&fit.chi, prior, &filled, &gaps, alpha, &mut chi);
    fit.chi = chi;
    Some(alpha)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// χ with every motion component `f(slot, component)`, the slot time 0.5.
    fn chi_of(f: impl Fn(f64, usize) -> f64) -> Vec<f32> {
        (0..NUM_SLOTS * CHI_DIM)
            .map(|i| {
                let (k, c) = (i / CHI_DIM, i % CHI_DIM);
                if c == MOTION_DIM {
                    0.5
                } else {
                    f(k as f64, c) as f32
                }
            })
            .collect()
    }

    #[test]
    fn hermite_is_exact_at_the_samples_and_on_a_line() {
        let xs = [0.0, 2.0, 3.0, 7.0];
        let ys: Vec<f64> = xs.iter().map(|x| 1.0 - 0.5 * x).collect();
        for x in [0.0, 0.7, 2.0, 2.5, 5.0, 7.0] {
            assert!(
                (hermite(&xs, &ys, x) - (1.0 - 0.5 * x)).abs() < 1e-12,
                "{x}"
            );
        }
        let ys = [3.0, -1.0, 4.0, 0.5];
        for (x, y) in xs.iter().zip(ys) {
            assert!((hermite(&xs, &ys, *x) - y).abs() < 1e-12);
        }
    }

    #[test]
    fn the_prior_s_shape_is_kept_at_alpha_one_and_left_at_alpha_zero() {
        // A motion with a fast wiggle that slots every 10 do not resolve, fitted exactly there.
        let truth = |k: f64, c: usize| (k * 0.05 + c as f64).sin() + 0.3 * (k * 0.9).sin();
        let kept: Vec<usize> = (0..NUM_SLOTS).step_by(10).collect();
        let gaps: Vec<usize> = (0..=90).filter(|k| k % 10 != 0).collect();
        let want = chi_of(truth);
        let err = |chi: &[f32]| -> f64 {
            gaps.iter()
                .flat_map(|&k| (0..MOTION_DIM).map(move |c| k * CHI_DIM + c))
                .map(|i| f64::from((chi[i] - want[i]).abs()))
                .fold(0.0, f64::max)
        };
        // A prior with the right motion, off as a whole by a constant: at α = 1 the slots
        // between take its shape and meet the fitted slots (the truth, to rounding).
        let good = chi_of(|k, c| truth(k, c) + 0.05);
        let mut chi = want.clone();
        fill(&want, &good, &kept, &gaps, 1.0, &mut chi);
        assert!(err(&chi) < 1e-4, "{}", err(&chi));
        // At α = 0 the interpolation alone: the wiggle between the slots is lost (its
        // peak-to-peak 0.6 at most off), the slow part kept.
        fill(&want, &good, &kept, &gaps, 0.0, &mut chi);
        let e0 = err(&chi);
        assert!(e0 > 0.1 && e0 < 0.6, "{e0}");
        // The fitted slots, those past the last one and the slot times are not written.
        let mut chi = vec![7.0f32; NUM_SLOTS * CHI_DIM];
        fill(&want, &good, &kept, &gaps, 0.5, &mut chi);
        for k in kept.iter().copied().chain(91..NUM_SLOTS) {
            assert!(
                chi[k * CHI_DIM..(k + 1) * CHI_DIM]
                    .iter()
                    .all(|v| *v == 7.0)
            );
        }
        assert!(gaps.iter().all(|k| chi[k * CHI_DIM + MOTION_DIM] == 7.0));
    }
}
