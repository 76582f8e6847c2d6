//! Starts of the first stage: for every alignment hypothesis, z = 0, the codes of 14 typical
//! gaits (walks at 0.8/1.4/2.0 m/s, backward, side steps, runs at 2.6/3.6 m/s, walks on a
//! handrail or carrying on the head or in front; without markers also their mirror images) and
//! a few prior samples, ranked by their initial cost. One start is run when the heading is known
//! (one alignment; three from markers at few slots); the eight best when there are several.
//! Measured on 8 dense-only test captures (10,000 points, 100 frames), mean
//! per-vertex error: 69.4 mm with 2 starts and no gait library; 43.7 mm with 4 starts and 8
//! swinging-arm gaits (53.2 mm keeping one best start per heading instead); 29.7 mm with the arm
//! styles added; 20.2 mm with 6 starts (34 s per fit against 24 s).

use std::sync::Arc;

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use crate::capture::align::Alignment;
use crate::decoder::latent::encode_mean;
use crate::decoder::model::Cvae;
use crate::error::Error;
use crate::fit::FitOptions;
use crate::fit::builder::ObjectiveBuilder;
use crate::fit::driver::{StageLog, run_rounds};
use crate::fit::layout::Layout;
use crate::fit::lbfgs::Memory;
use crate::fit::objective::EvalState;
use crate::fit::stages::Stage;
use crate::fit::weights::Weights;

/// The screening of the first stage's starts: after round `r` of each `(r, keep)`, only the `keep`
/// best continue; the last for the rest of the stage's rounds. Measured:
/// docs/experiments/2026-12-fit-constants.md.
const SCREENING: [(usize, usize); 2] = [(2, 3), (6, 1)];

/// Standard deviation of the prior samples tried as starts.
const SAMPLE_STD: f64 = 0.7;
/// Starts run when the heading is ambiguous. Measured: docs/experiments/2026-12-fit-constants.md.
const STARTS_AMBIGUOUS: usize = 8;
/// With several headings, the starts run hold at least this many of each heading's best, and as
/// many of each heading go on after the first screening step (four with two headings where the step
/// keeps three; the later steps keep the best whatever its heading). Measured:
/// docs/experiments/2026-12-fit-constants.md.
const PER_HEADING: usize = 2;

/// Starts run from markers observed at few slots (fewer than [`SPARSE_SLOTS`]), one heading.
/// Measured: docs/experiments/2026-12-fit-constants.md.
const STARTS_SPARSE_MARKERS: usize = 3;
/// Slots with data under which markers count as sparse (see `STARTS_SPARSE_MARKERS`).
pub const SPARSE_SLOTS: usize = 40;

/// How many of the ranked starts are run: eight when the heading is ambiguous, three from markers
/// at few slots (`sparse_markers`), else one.
pub fn starts_to_run(alignments: usize, sparse_markers: bool) -> usize {
    if alignments > 1 {
        STARTS_AMBIGUOUS
    } else if sparse_markers {
        STARTS_SPARSE_MARKERS
    } else {
        1
    }
}

/// The latent codes tried: zero, the gait library's (when the options ask; its mirror images only
/// when `mirrored`), the real starts' (when the options ask and `real`) and prior samples.
/// Measured: docs/experiments/2026-12-fit-constants.md.
///
/// # Errors
/// The shipped start library does not load.
pub fn start_codes(
    decoder: &Cvae,
    opts: &FitOptions,
    mirrored: bool,
    real: bool,
) -> Result<Vec<Vec<f64>>, Error> {
    let latent = decoder.config.latent;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed ^ 0x2A);
    let mut zs: Vec<Vec<f64>> = vec![vec![0.0; latent]];
    if opts.starts.library {
        let library = crate::fit::start_library::shipped()?;
        let real_starts: &[Vec<f32>] = if real {
            crate::fit::real_starts::shipped()?
        } else {
            &[]
        };
        let gaits = library
            .iter()
            .enumerate()
            .filter(|(i, _)| mirrored || !crate::fit::start_library::is_mirrored(*i))
            .map(|(_, chi)| chi);
        for chi in gaits.chain(real_starts) {
            let z = encode_mean(decoder, chi);
            zs.push(z.iter().map(|x| *x as f64).collect());
        }
    }
    for _ in 0..opts.starts.z_samples {
        zs.push(
            (0..latent)
                .map(|_| {
                    let n: f64 = StandardNormal.sample(&mut rng);
                    SAMPLE_STD * n
                })
                .collect(),
        );
    }
    Ok(zs)
}

/// A ranked start: its initial cost, its alignment and its parameter vector.
pub struct Start {
    /// Initial cost.
    pub cost: f64,
    /// Index of the alignment.
    pub alignment: usize,
    /// Index of the latent code in [`start_codes`]'s list.
    pub code: usize,
    /// Parameters (latent layout).
    pub params: Vec<f64>,
}

/// Every (alignment, code) pair scored by the first stage's objective, best first.
///
/// # Errors
/// An evaluation that fails.
pub fn rank_starts(
    builder: &ObjectiveBuilder,
    first: &Stage,
    alignments: &[Alignment],
    codes: &[Vec<f64>],
    weights: Weights,
    layout: Layout,
) -> Result<Vec<Start>, crate::fit::FitError> {
    let mut starts = Vec::new();
    for (ai, a) in alignments.iter().enumerate() {
        let obj = builder.objective(first, a, weights, layout);
        for (ci, z) in codes.iter().enumerate() {
            let mut p = layout.start(z);
            for (x, b) in p[layout.beta_range()].iter_mut().zip(builder.beta_mean) {
                *x = b;
            }
            let mut st = EvalState::refreshing();
            let (cost, _, _) = obj.evaluate(&p, &mut st)?;
            starts.push(Start {
                cost,
                alignment: ai,
                code: ci,
                params: p,
            });
        }
    }
    starts.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    Ok(starts)
}

/// A start under screening.
struct Screened {
    /// Its cost after the rounds done (the initial cost before).
    cost: f64,
    /// Its place in the ranking.
    rank: usize,
    /// Index of the alignment.
    alignment: usize,
    /// Index of the latent code.
    code: usize,
    /// Parameters after the rounds done.
    params: Vec<f64>,
    /// Rounds of the first stage run.
    rounds_done: usize,
    /// The L-BFGS memory its last round left.
    memory: Memory,
}

/// Runs the first stage from the best `count` ranked starts (with `PER_HEADING`'s quota of
/// each heading), screening them: after each `(round, keep)` of `SCREENING` only the `keep`
/// best (lowest cost; after the first step at least the quota of each heading) go on, the last of them
/// for the rest of the stage's rounds (a single start runs the whole stage). Returns the best
/// result's cost, alignment index and parameters, or `None` without starts; the runs' logs are
/// appended to `logs`.
///
/// # Errors
/// An evaluation that fails.
#[allow(clippy::too_many_arguments)]
pub fn run_starts(
    builder: &ObjectiveBuilder,
    first: &Stage,
    alignments: &[Alignment],
    starts: Vec<Start>,
    count: usize,
    weights: Weights,
    layout: Layout,
    logs: &mut Vec<StageLog>,
) -> Result<Option<(f64, usize, Vec<f64>)>, crate::fit::FitError> {
    let rounds = first.plan.rounds.max(1);
    let objective = |a: usize| Arc::new(builder.objective(first, &alignments[a], weights, layout));
    let starts = pick(starts, count, PER_HEADING, |s| s.alignment);
    let mut live: Vec<Screened> = starts
        .into_iter()
        .enumerate()
        .map(|(rank, s)| Screened {
            cost: s.cost,
            rank,
            alignment: s.alignment,
            code: s.code,
            params: s.params,
            rounds_done: 0,
            memory: Memory::default(),
        })
        .collect();
    let single = live.len() <= 1;
    let steps = SCREENING
        .iter()
        .copied()
        .filter(|_| !single)
        .chain(std::iter::once((rounds, 1)));
    for (step, (until, keep)) in steps.enumerate() {
        let until = until.min(rounds);
        for c in &mut live {
            if c.rounds_done >= until {
                continue;
            }
            let name = if c.rounds_done == 0 {
                format!("{} (start {})", first.kind.name(), c.rank + 1)
            } else {
                format!("{} (start {}, continued)", first.kind.name(), c.rank + 1)
            };
            let (q, log) = run_rounds(
                objective(c.alignment),
                std::mem::take(&mut c.params),
                first.plan,
                c.rounds_done..until,
                &name,
                &mut c.memory,
            )?;
            tracing::debug!(
                "{name}: heading {:.0}°, code {}, cost {:.4e} → {:.4e} after {until} rounds",
                alignments[c.alignment].yaw.to_degrees(),
                c.code,
                c.cost,
                log.end.total
            );
            c.cost = log.end.total;
            c.params = q;
            c.rounds_done = until;
            logs.push(log);
        }
        // Best first; equal costs keep the ranking's order.
        live.sort_by(|a, b| a.cost.total_cmp(&b.cost).then(a.rank.cmp(&b.rank)));
        let per_heading = if step == 0 { PER_HEADING } else { 0 };
        let headings = live
            .iter()
            .map(|c| c.alignment)
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        let keep = keep.max(per_heading * headings).max(1);
        live = pick(live, keep, per_heading, |c| c.alignment);
    }
    Ok(live
        .into_iter()
        .next()
        .map(|c| (c.cost, c.alignment, c.params)))
}

/// The first `keep` of `items` (best first), holding at least `per` of each `group`'s best where
/// it has them: those first, then the rest by order; the result keeps the items' order.
fn pick<T>(items: Vec<T>, keep: usize, per: usize, group: impl Fn(&T) -> usize) -> Vec<T> {
    let mut taken = vec![false; items.len()];
    let mut per_group: std::collections::BTreeMap<usize, usize> = Default::default();
    let mut n = 0;
    for (i, it) in items.iter().enumerate() {
        let c = per_group.entry(group(it)).or_default();
        if *c < per && n < keep {
            *c += 1;
            taken[i] = true;
            n += 1;
        }
    }
    for t in taken.iter_mut() {
        if n >= keep {
            break;
        }
        if !*t {
            *t = true;
            n += 1;
        }
    }
    items
        .into_iter()
        .zip(taken)
        .filter_map(|(it, t)| t.then_some(it))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pick_holds_the_best_of_each_group_then_the_best_by_order() {
        // Items best first, with their group: five of group 0, then two of group 1.
        let items = [
            (0, 'a'),
            (0, 'b'),
            (0, 'c'),
            (0, 'd'),
            (0, 'e'),
            (1, 'f'),
            (1, 'g'),
        ];
        let names = |v: Vec<(usize, char)>| v.into_iter().map(|x| x.1).collect::<String>();
        assert_eq!(names(pick(items.to_vec(), 4, 0, |x| x.0)), "abcd");
        assert_eq!(names(pick(items.to_vec(), 4, 1, |x| x.0)), "abcf");
        assert_eq!(names(pick(items.to_vec(), 4, 2, |x| x.0)), "abfg");
        assert_eq!(names(pick(items.to_vec(), 1, 2, |x| x.0)), "a");
        assert_eq!(names(pick(items.to_vec(), 9, 2, |x| x.0)), "abcdefg");
    }
}
