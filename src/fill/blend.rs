//! Fills combined by self-validation: for each gap, every candidate fill's error on this marker
//! at this gap length is measured by cutting gaps of the same length into the marker's own
//! recorded samples away from the gap and filling them the same way; the gap is then filled with
//! the candidates' fills weighted by 1 / error⁴, each moved to meet the data at the gap's ends
//! ([`fill_meeting`]). Which fill is best differs from trial to trial
//! and marker to marker (a cluster favours the rigid body, a lone foot marker the PCA), and
//! fills with different errors average to a smaller one.

use super::pca::{PcaOptions, pca_fill_markers};
use super::rigid::rigid_fill_markers;
use super::spline::{MIN_SIDE_FRAMES, spline_fill_markers};
use super::{Gap, Trajectories, dist3};

/// A fill of one marker's gaps: the trajectories and the marker → the trajectories filled.
pub type MarkerFill<'a> = Box<dyn Fn(&Trajectories, usize) -> Trajectories + 'a>;

/// A candidate fill: fills the gaps of one marker of the trajectories it is given.
pub struct Candidate<'a> {
    /// Name, for reports.
    pub name: &'static str,
    /// The fill of marker `m`'s gaps.
    pub fill: MarkerFill<'a>,
}

/// A validation: the places cut and each candidate's summed error (mm).
type Validation = (usize, Vec<Option<f64>>);

/// A candidate weighs 1 / error^WEIGHT_POWER: sharper than inverse variance, since the
/// validation errors are measured (`eval gaps` on the tuning trials: 2 and 8 both worse than 4,
/// docs/experiments/2026-12-25-gap-filling.md).
const WEIGHT_POWER: i32 = 4;

/// The conventional fills as candidates, in the order a gap too long to validate tries them:
/// Gløersen–Federolf, rigid body, spline.
pub fn conventional_candidates() -> Vec<Candidate<'static>> {
    vec![
        Candidate {
            name: "gloersen_federolf",
            fill: Box::new(|t: &Trajectories, m| pca_fill_markers(t, &[m], &PcaOptions::default())),
        },
        Candidate {
            name: "rigid_body",
            fill: Box::new(|t: &Trajectories, m| rigid_fill_markers(t, &[m])),
        },
        Candidate {
            name: "spline",
            fill: Box::new(|t: &Trajectories, m| spline_fill_markers(t, &[m])),
        },
    ]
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
/// the weighted mean. A gap with no validation place (the marker recorded a gap's length and its
/// margins away from the gap) takes the first candidate that fills it, in the order given.
pub fn validated_fill(
    t: &Trajectories,
    candidates: &[Candidate<'_>],
    best_only: bool,
    validations: usize,
) -> (Trajectories, Vec<GapBlend>) {
    let mut out = t.clone();
    let mut blends = Vec::new();
    let mut by_marker: Vec<Vec<Option<Trajectories>>> = vec![Vec::new(); t.markers];
    let mut validated: std::collections::BTreeMap<(usize, usize), Validation> =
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
        let fallback = places == 0;
        // Each candidate's fill of the gap itself, once per marker.
        if by_marker[m].is_empty() {
            by_marker[m] = candidates
                .iter()
                .map(|c| Some(fill_meeting(c, t, m)))
                .collect();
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
                    .filter(|_| covers(c) && !fallback)
                    .map(|e| (e / places as f64).max(1e-3))
            })
            .collect();
        let mut weights: Vec<f64> = errs
            .iter()
            .map(|e| e.map_or(0.0, |e| 1.0 / e.powi(WEIGHT_POWER)))
            .collect();
        if fallback {
            // No room to validate: the first candidate that fills the gap.
            if let Some(c) = (0..candidates.len()).find(|&c| covers(c)) {
                weights[c] = 1.0;
            }
        }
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
        for (f, p) in (g.start..g.end).zip(mixed) {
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

/// Candidate `cand`'s fill of marker `m` moved to meet the data: the marker's gaps widened by
/// one recorded frame on each side are filled, the fill's offsets from the recorded samples at
/// those two frames are blended linearly across the gap and taken off, so every fill (a PCA
/// fill, a rigid one, the body's) continues the data at both ends without a step; a gap side
/// whose widened frame the fill leaves open keeps its fill as it is.
fn fill_meeting(cand: &Candidate<'_>, t: &Trajectories, m: usize) -> Trajectories {
    let gaps: Vec<Gap> = t.gaps().into_iter().filter(|g| g.marker == m).collect();
    let mut wide = t.clone();
    for g in &gaps {
        if g.start > 0 {
            wide.clear(g.start - 1, m);
        }
        if g.end < t.frames {
            wide.clear(g.end, m);
        }
    }
    let filled = (cand.fill)(&wide, m);
    let mut out = t.clone();
    for g in gaps {
        let offset = |f: Option<usize>| -> [f64; 3] {
            f.and_then(|f| Some((t.get(f, m)?, filled.get(f, m)?)))
                .map_or([0.0; 3], |(x, p)| std::array::from_fn(|c| x[c] - p[c]))
        };
        let before = offset(g.start.checked_sub(1));
        let after = offset(Some(g.end).filter(|&e| e < t.frames));
        for f in g.start..g.end {
            let Some(p) = filled.get(f, m) else { continue };
            let u = (f + 1 - g.start) as f64 / (g.len() + 1) as f64;
            out.set(
                f,
                m,
                std::array::from_fn(|c| p[c] + before[c] * (1.0 - u) + after[c] * u),
            );
        }
    }
    out
}

/// Cuts validation gaps of `g`'s length into its marker's recorded samples and fills them with
/// every candidate: the number of places and each candidate's summed mean error (mm; `None`
/// where it left a validation sample open).
fn validate(
    t: &Trajectories,
    g: Gap,
    candidates: &[Candidate<'_>],
    validations: usize,
) -> Validation {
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
            let filled = fill_meeting(cand, &cut, m);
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

    /// A candidate that is exact on the truth, and one that wobbles by 10 mm (an error that
    /// meeting the data at the ends does not take off): the blend takes the exact one.
    #[test]
    fn the_candidate_that_validates_better_dominates() {
        let truth = |f: usize| [f as f64 * 0.01, (f as f64 * 0.02).sin(), 1.0];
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
                    o.set(f, m, [p[0] + 0.01 * (0.5 * f as f64).sin(), p[1], p[2]]);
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
        assert!(w[0].0.expect("validated") > 2.0, "{w:?}");
        assert!(w[1].1 > 0.999, "{w:?}");
        for f in 100..110 {
            assert!(dist3(filled.get(f, 0).expect("filled"), truth(f)) < 1e-4);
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
