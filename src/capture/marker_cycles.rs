//! Gait cycles cut from the markers alone, for calibration and evaluation: between consecutive
//! stance onsets of the left foot (the first left heel, ankle or metatarsal label the landmark
//! dictionary knows, else Biogesta's `CG`/`PG`: its horizontal speed falls under 0.3 m/s after
//! exceeding 0.8 m/s; a label with no sample gives way to the next), [`MIN_CYCLE_S`]–[`MAX_CYCLE_S`] apart and at most [`MERGED_RATIO`] times
//! the trial's median cycle (longer is two cycles with an onset missed). A set with no such label
//! (foot clusters, custom names) is cut at the stance onsets of its lowest marker, a foot marker
//! of either side, said in the log.

use crate::body::labels::lookup;
use crate::body::landmarks::Side;
use crate::capture::{Capture, MarkerTracks, Segment};
use crate::error::{CaptureError, Error};
use crate::math::Vec3;

/// Gait cycles are cut [`MIN_CYCLE_S`]–[`MAX_CYCLE_S`] long, as the whole-trial planner takes them:
/// up to just below the longest segment χ encodes. Measured:
/// docs/experiments/2026-12-fit-constants.md.
pub use crate::capture::cycles::{MAX_CYCLE_S, MIN_CYCLE_S};
/// A cycle longer than this many times the trial's median cycle is taken for two with an onset
/// missed, and skipped (a 1.1 s walker's merged pair is 2.2 s, inside [`MAX_CYCLE_S`]); the
/// planner's [`crate::capture::cycles::SPLIT_FACTOR`].
pub const MERGED_RATIO: f64 = crate::capture::cycles::SPLIT_FACTOR;

/// The left foot's marker column to cut gait cycles with: a left heel, ankle, fifth or second
/// metatarsal label (dictionary), else Biogesta's `CG`/`PG`; a label that holds no sample in any
/// frame (a heel marker a lab lists but never tracked) gives way to the next, said in the log.
fn left_foot_marker(m: &MarkerTracks, root: &std::path::Path) -> Option<usize> {
    let labels = &m.labels;
    let sampled = |j: usize| (0..m.data.num_frames).any(|f| m.position(f, j).is_some());
    let mut empty = Vec::new();
    let found = ["HEE", "ANK", "MT5", "TOE"]
        .iter()
        .find_map(|code| {
            labels.iter().enumerate().find_map(|(j, l)| {
                if !lookup(l).is_some_and(|(lm, s)| lm.code == *code && s == Side::Left) {
                    None
                } else if sampled(j) {
                    Some(j)
                } else {
                    empty.push(l.as_str());
                    None
                }
            })
        })
        .or_else(|| {
            ["CG", "PG"]
                .iter()
                .find_map(|l| labels.iter().position(|x| x == l).filter(|&j| sampled(j)))
        });
    if let (Some(j), false) = (found, empty.is_empty()) {
        tracing::warn!(
            "{}: {} {} no sample; gait cycles cut at the stance onsets of {}",
            root.display(),
            empty.join(", "),
            if empty.len() == 1 { "holds" } else { "hold" },
            labels[j]
        );
    }
    found
}

/// The used marker lowest on average along `up` among those observed in at least half the
/// frames: on a walking subject, a foot marker.
fn lowest_marker(m: &MarkerTracks, up: Vec3) -> Option<usize> {
    let n = m.data.num_frames;
    (0..m.labels.len())
        .filter(|&j| m.used[j])
        .filter_map(|j| {
            let z: Vec<f64> = (0..n)
                .filter_map(|f| m.position(f, j).map(|p| f64::from(Vec3::from(p).dot(&up))))
                .collect();
            (z.len() * 2 >= n && !z.is_empty()).then(|| (j, z.iter().sum::<f64>() / z.len() as f64))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(j, _)| j)
}

/// The spans between consecutive stance onsets [`MIN_CYCLE_S`]–[`MAX_CYCLE_S`] long, sorted into
/// cycles and merged pairs ([`select_cycles`]).
#[derive(Debug)]
struct CycleSelection {
    /// (start, end) of the cycles kept (s).
    kept: Vec<(f64, f64)>,
    /// Spans over [`MERGED_RATIO`] times the median: two cycles with an onset missed.
    merged: Vec<(f64, f64)>,
    /// Median length of the spans (s; 0 when none).
    median_s: f64,
}

/// The cycles between consecutive `onsets` (s, in time order).
fn select_cycles(onsets: &[f64]) -> CycleSelection {
    let spans: Vec<(f64, f64)> = onsets
        .windows(2)
        .map(|w| (w[0], w[1]))
        .filter(|(a, b)| (MIN_CYCLE_S..MAX_CYCLE_S).contains(&(b - a)))
        .collect();
    let mut lengths: Vec<f64> = spans.iter().map(|(a, b)| b - a).collect();
    lengths.sort_by(f64::total_cmp);
    let median = lengths.get(lengths.len() / 2).copied().unwrap_or(0.0);
    let (kept, merged) = spans
        .into_iter()
        .partition(|(a, b)| b - a <= MERGED_RATIO * median);
    CycleSelection {
        kept,
        merged,
        median_s: median,
    }
}

/// Cuts the left-foot gait cycles from the markers: between consecutive stance onsets
/// [`MIN_CYCLE_S`]–[`MAX_CYCLE_S`] apart and at most [`MERGED_RATIO`] times the median cycle, in
/// time order.
///
/// # Errors
/// No foot marker, or no two stance onsets [`MIN_CYCLE_S`]–[`MAX_CYCLE_S`] apart.
pub fn cycles_from_markers(cap: &Capture) -> Result<Vec<Segment>, Error> {
    let m = cap
        .markers
        .as_ref()
        .ok_or_else(|| CaptureError::format(&cap.root, "", "no markers"))?;
    let j = match left_foot_marker(m, &cap.root) {
        Some(j) => j,
        None => {
            let j = lowest_marker(m, cap.calib.up).ok_or_else(|| {
                CaptureError::format(
                    &cap.root,
                    "",
                    "no left foot marker (heel, ankle or metatarsal label) to cut gait cycles, and no marker observed in half the frames",
                )
            })?;
            tracing::warn!(
                "{}: no left heel, ankle or metatarsal label; gait cycles cut at the stance onsets of the lowest marker, {}",
                cap.root.display(),
                m.labels[j]
            );
            j
        }
    };
    let n = m.data.num_frames;
    let dt = 1.0 / m.data.rate_hz;
    let half = ((0.04 / dt).round() as usize).max(1);
    let speed: Vec<Option<f64>> = (0..n)
        .map(|f| {
            let (a, b) = (f.checked_sub(half)?, (f + half < n).then_some(f + half)?);
            let (p, q) = (m.position(a, j)?, m.position(b, j)?);
            let d = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt() as f64;
            Some(d / ((b - a) as f64 * dt))
        })
        .collect();
    let mut onsets = Vec::new();
    let mut moving = false;
    for (f, s) in speed.iter().enumerate() {
        match s {
            Some(v) if *v > 0.8 => moving = true,
            Some(v) if *v < 0.3 && moving => {
                onsets.push(m.time_s(f));
                moving = false;
            }
            _ => {}
        }
    }
    let CycleSelection {
        kept,
        merged,
        median_s: median,
    } = select_cycles(&onsets);
    if !merged.is_empty() {
        let at: Vec<String> = merged
            .iter()
            .map(|(a, b)| format!("{a:.2}-{b:.2} s"))
            .collect();
        tracing::warn!(
            "{}: skipped as two gait cycles with a stance onset of {} missed (over {MERGED_RATIO} times the median cycle, {median:.2} s): {}",
            cap.root.display(),
            m.labels[j],
            at.join(", ")
        );
    }
    let cycles: Vec<Segment> = kept
        .iter()
        .enumerate()
        .map(|(i, (a, b))| {
            Segment::new(format!("cycle{}", i + 1), *a, *b)
                .map_err(|e| CaptureError::format(&cap.root, "gait cycle", e).into())
        })
        .collect::<Result<_, Error>>()?;
    if cycles.is_empty() {
        return Err(CaptureError::format(
            &cap.root,
            "",
            format!(
                "no two stance onsets of {} {MIN_CYCLE_S}-{MAX_CYCLE_S} s apart (found {}{})",
                m.labels[j],
                onsets.len(),
                if onsets.is_empty() {
                    String::new()
                } else {
                    let at: Vec<String> = onsets.iter().map(|t| format!("{t:.2}")).collect();
                    format!(" at {} s", at.join(", "))
                }
            ),
        )
        .into());
    }
    Ok(cycles)
}

/// Cuts one left-foot gait cycle from the markers (the first of [`cycles_from_markers`]).
///
/// # Errors
/// As [`cycles_from_markers`].
pub fn cycle_from_markers(cap: &Capture) -> Result<Segment, Error> {
    Ok(cycles_from_markers(cap)?.remove(0))
}

#[cfg(test)]
mod tests {
    use super::select_cycles;

    #[test]
    fn a_missed_onset_is_skipped_and_slow_cycles_are_kept() {
        // A 1.1 s walker with the onset at 3.3 s missed: the 2.2 s span is two cycles.
        let c = select_cycles(&[0.0, 1.1, 2.2, 4.4, 5.5]);
        assert_eq!(c.kept, vec![(0.0, 1.1), (1.1, 2.2), (4.4, 5.5)]);
        assert_eq!(c.merged, vec![(2.2, 4.4)]);
        assert!((c.median_s - 1.1).abs() < 1e-9);
        // Slow gait: 2.5 s cycles are cycles; a 3.2 s span and a 0.3 s one are none.
        let c = select_cycles(&[0.0, 2.5, 5.0, 8.2, 8.5]);
        assert_eq!(c.kept, vec![(0.0, 2.5), (2.5, 5.0)]);
        assert!(c.merged.is_empty());
    }
}
