//! Fills combined by self-validation: for each gap, every candidate fill's error on this marker
//! at this gap length is measured by cutting gaps of the same length into the marker's own
//! recorded samples away from the gap and filling them the same way; the gap is then filled with
//! the candidates' fills weighted by 1 / error². Which fill is best differs from trial to trial
//! and marker to marker (a cluster favours the rigid body, a lone foot marker the PCA), and
//! fills with different errors average to a smaller one.

use super::spline::MIN_SIDE_FRAMES;
use super::{Gap, Trajectories, dist3};

/// A candidate fill: fills the gaps of one marker of the trajectories it is given.
pub struct Candidate<'a> {
    /// Name, for reports.
    pub name: &'static str,
    /// The fill of marker `m`'s gaps.
    pub fill: Box<dyn Fn(&Trajectories, usize) -> Trajectories + 'a>,
}

/// Validation gaps cut per gap.
pub const VALIDATIONS: usize = 6;

/// How a gap was filled: each candidate's validation error (mm; `None`: it could not fill the
/// validation gaps or this one) and weight.
#[derive(Debug, Clone, PartialEq)]
pub struct GapBlend {
    /// The gap.
    pub gap: Gap,
    /// Per candidate, in the order given: validation error (mm) and weight.
    pub weights: Vec<(Option<f64>, f64)>,
}

/// The validated combination of `candidates` over the interior gaps of `t` (the others are left
/// as they are); `best_only` takes the candidate with the smallest validation error instead of
/// the weighted mean. Gaps with no validation place (the marker recorded a gap's length and its
/// margins away from the gap) are left as gaps.
pub fn validated_fill(
    t: &Trajectories,
    candidates: &[Candidate<'_>],
    best_only: bool,
    validations: usize,
) -> (Trajectories, Vec<GapBlend>) {
    let mut out = t.clone();
    let mut blends = Vec::new();
    let mut by_marker: Vec<Vec<Option<Trajectories>>> = vec![Vec::new(); t.markers];
    let mut validated: std::collections::BTreeMap<(usize, usize), (usize, Vec<Option<f64>>)> =
        std::collections::BTreeMap::new();
    for g in t.gaps() {
        if !g.interior(t.frames) {
            continue;
        }
        let m = g.marker;
        // Gaps of a marker whose lengths share a power of two share the validation of the
        // first of them: many short gaps cost one validation.
        let bucket = (m, g.len().next_power_of_two());
        let (places, errors) = match validated.get(&bucket) {
            Some(v) => v.clone(),
            None => {
                let v = validate(t, g, candidates, validations);
                validated.insert(bucket, v.clone());
                v
            }
        };
        if places == 0 {
            continue;
        }
        // Each candidate's fill of the gap itself, once per marker.
        if by_marker[m].is_empty() {
            by_marker[m] = candidates.iter().map(|c| Some((c.fill)(t, m))).collect();
        }
        let fills = &by_marker[m];
        let covers = |c: usize| {
            fills[c]
                .as_ref()
                .is_some_and(|t| (g.start..g.end).all(|f| t.get(f, m).is_some()))
        };
        let errs: Vec<Option<f64>> = (0..candidates.len())
            .map(|c| {
                errors[c]
                    .filter(|_| covers(c))
                    .map(|e| (e / places as f64).max(1e-3))
            })
            .collect();
        let mut weights: Vec<f64> = errs
            .iter()
            .map(|e| e.map_or(0.0, |e| 1.0 / (e * e)))
            .collect();
        if best_only {
            let best = (0..weights.len()).max_by(|&a, &b| weights[a].total_cmp(&weights[b]));
            for (c, w) in weights.iter_mut().enumerate() {
                *w = if Some(c) == best && *w > 0.0 {
                    1.0
                } else {
                    0.0
                };
            }
        }
        let total: f64 = weights.iter().sum();
        if total <= 0.0 {
            continue;
        }
        let mixed: Vec<[f64; 3]> = (g.start..g.end)
            .map(|f| {
                let mut p = [0.0; 3];
                for (c, w) in weights.iter().enumerate() {
                    if *w > 0.0
                        && let Some(q) = fills[c].as_ref().and_then(|t| t.get(f, m))
                    {
                        for k in 0..3 {
                            p[k] += w / total * q[k];
                        }
                    }
                }
                p
            })
            .collect();
        for (f, p) in (g.start..g.end).zip(meet_the_data(t, g, mixed)) {
            out.set(f, m, p);
        }
        blends.push(GapBlend {
            gap: g,
            weights: errs
                .into_iter()
                .zip(weights.iter().map(|w| w / total))
                .collect(),
        });
    }
    (out, blends)
}

/// `fill` of the interior gap `g` moved so that its first and last samples continue the recorded
/// samples beyond them at their own velocity (one frame extrapolated; the sample itself where a
/// second one is missing), the offsets blended linearly across the gap: a fill that is not
/// continuous with the data at its ends (a PCA fill, a mean of fills) meets it without a step.
fn meet_the_data(t: &Trajectories, g: Gap, mut fill: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
    let m = g.marker;
    let continued = |edge: usize, next: Option<usize>| -> Option<[f64; 3]> {
        let a = t.get(edge, m)?;
        Some(match next.and_then(|k| t.get(k, m)) {
            Some(b) => std::array::from_fn(|c| 2.0 * a[c] - b[c]),
            None => a,
        })
    };
    let (Some(start), Some(end)) = (
        continued(g.start - 1, g.start.checked_sub(2)),
        continued(g.end, Some(g.end + 1).filter(|&k| k < t.frames)),
    ) else {
        return fill;
    };
    let last = fill.len() - 1;
    let off_start: [f64; 3] = std::array::from_fn(|c| start[c] - fill[0][c]);
    let off_end: [f64; 3] = std::array::from_fn(|c| end[c] - fill[last][c]);
    for (i, p) in fill.iter_mut().enumerate() {
        let u = if last == 0 {
            0.5
        } else {
            i as f64 / last as f64
        };
        for c in 0..3 {
            p[c] += off_start[c] * (1.0 - u) + off_end[c] * u;
        }
    }
    fill
}

/// Cuts validation gaps of `g`'s length into its marker's recorded samples and fills them with
/// every candidate: the number of places and each candidate's summed mean error (mm; `None`
/// where it left a validation sample open).
fn validate(
    t: &Trajectories,
    g: Gap,
    candidates: &[Candidate<'_>],
    validations: usize,
) -> (usize, Vec<Option<f64>>) {
    let m = g.marker;
    let places = validation_places(t, g, validations);
    let mut errors: Vec<Option<f64>> = vec![Some(0.0); candidates.len()];
    for &s in &places {
        let mut cut = t.clone();
        for f in s..s + g.len() {
            cut.clear(f, m);
        }
        for (c, cand) in candidates.iter().enumerate() {
            let Some(sum) = errors[c] else { continue };
            let filled = (cand.fill)(&cut, m);
            let e: Option<f64> = (s..s + g.len())
                .map(|f| Some(dist3(filled.get(f, m)?, t.get(f, m)?)))
                .sum();
            errors[c] = e.map(|e| sum + e * 1000.0 / g.len() as f64);
        }
    }
    (places.len(), errors)
}

/// Up to [`VALIDATIONS`] first frames of validation gaps for `g`: the marker recorded over the
/// validation gap and [`MIN_SIDE_FRAMES`] + 1 frames on both sides, clear of `g` by as much;
/// nearest to the gap first, not overlapping each other.
fn validation_places(t: &Trajectories, g: Gap, count: usize) -> Vec<usize> {
    let (len, m) = (g.len(), g.marker);
    let margin = MIN_SIDE_FRAMES + 1;
    if t.frames < len + 2 * margin {
        return Vec::new();
    }
    let recorded: Vec<bool> = (0..t.frames).map(|f| t.get(f, m).is_some()).collect();
    // Runs of recorded frames: prefix sums for "all recorded over [a, b)".
    let mut prefix = vec![0usize; t.frames + 1];
    for f in 0..t.frames {
        prefix[f + 1] = prefix[f] + usize::from(recorded[f]);
    }
    let all = |a: usize, b: usize| prefix[b] - prefix[a] == b - a;
    let mut ok: Vec<usize> = (margin..=t.frames - len - margin)
        .filter(|&s| all(s - margin, s + len + margin))
        .filter(|&s| s + len + margin <= g.start.saturating_sub(margin) || s >= g.end + 2 * margin)
        .collect();
    if ok.is_empty() {
        return ok;
    }
    // Nearest to the gap first: the motion there is most like the gap's.
    ok.sort_by_key(|&s| (s as i64 - g.start as i64).unsigned_abs());
    let mut picked: Vec<usize> = Vec::new();
    for &s in &ok {
        if picked.len() == count {
            break;
        }
        // Validation gaps do not overlap each other.
        if picked
            .iter()
            .all(|&p| s + len + margin <= p || p + len + margin <= s)
        {
            picked.push(s);
        }
    }
    picked
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A candidate that is exact on the truth, and one that is 10 mm off: the blend weighs the
    /// exact one by 1e4 times more.
    #[test]
    fn the_candidate_that_validates_better_dominates() {
        let truth = |f: usize| [f as f64 * 0.01, (f as f64 * 0.1).sin(), 1.0];
        let mut t = Trajectories::empty(200, 1);
        for f in (0..200).filter(|f| !(100..110).contains(f)) {
            t.set(f, 0, truth(f));
        }
        let exact = |x: &Trajectories, m: usize| {
            let mut o = x.clone();
            for f in 0..x.frames {
                if o.get(f, m).is_none() {
                    o.set(f, m, truth(f));
                }
            }
            o
        };
        let off = |x: &Trajectories, m: usize| {
            let mut o = x.clone();
            for f in 0..x.frames {
                if o.get(f, m).is_none() {
                    let p = truth(f);
                    o.set(f, m, [p[0] + 0.01, p[1], p[2]]);
                }
            }
            o
        };
        let cands = [
            Candidate {
                name: "off",
                fill: Box::new(off),
            },
            Candidate {
                name: "exact",
                fill: Box::new(exact),
            },
        ];
        let (filled, blends) = validated_fill(&t, &cands, false, VALIDATIONS);
        assert_eq!(blends.len(), 1);
        let w = &blends[0].weights;
        assert!((w[0].0.expect("validated") - 10.0).abs() < 1e-6, "{w:?}");
        assert!(w[1].1 > 0.999, "{w:?}");
        for f in 100..110 {
            assert!(dist3(filled.get(f, 0).expect("filled"), truth(f)) < 1e-5);
        }
        // Recorded samples as they were.
        for f in (0..200).filter(|f| !(100..110).contains(f)) {
            assert_eq!(filled.get(f, 0), t.get(f, 0));
        }
    }

    #[test]
    fn validation_places_keep_clear_of_the_gap_and_of_other_gaps() {
        let mut t = Trajectories::empty(100, 1);
        for f in 0..100 {
            t.set(f, 0, [0.0; 3]);
        }
        for f in (40..45).chain(80..82) {
            t.clear(f, 0);
        }
        let g = Gap {
            marker: 0,
            start: 40,
            end: 45,
        };
        let places = validation_places(&t, g, VALIDATIONS);
        assert_eq!(places.len(), VALIDATIONS);
        for s in places {
            assert!(s + 5 + 4 <= 36 || s >= 45 + 8, "{s}");
            assert!((s - 4..s + 9).all(|f| t.get(f, 0).is_some()), "{s}");
        }
    }
}
