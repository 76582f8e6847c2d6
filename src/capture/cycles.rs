//! Segments of a whole trial when none are given: consecutive gait cycles from the gait events
//! ([`super::events`]), overlapping a little, and the stretches that are not gait
//! (standing, starting, stopping, turning on the spot) as segments within the decoder's range.
//!
//! A cycle runs from one foot strike of the reference foot (the one with more strikes) to its
//! next, when the two are [`MIN_CYCLE_S`]–[`MAX_CYCLE_S`] apart; each segment is widened by
//! [`OVERLAP_S`] on both sides so that consecutive fits share frames to blend. What no cycle
//! covers is cut into equal parts of at most [`STRETCH_S`], each at least [`MIN_PART_S`] long.
//! Without markers, the trial is cut into such parts throughout (reported). With markers, the
//! plan spans the frames where the subject is in view ([`crate::capture::span`]); the rest is
//! left out and reported.

use serde::Serialize;

use crate::capture::Capture;
use crate::capture::Segment;
use crate::capture::events::{self, EventKind, EventSource, Foot, GaitEvent};
use crate::capture::span::{self, LeftOut};
use crate::motion::chi::{MAX_DURATION_S, MIN_DURATION_S};

/// Shortest gait cycle accepted (s).
pub const MIN_CYCLE_S: f64 = 0.6;
/// Longest gait cycle accepted (s); longer gaps between strikes are not gait. Slow gait (a 0.2
/// m/s walker's 2.3–2.6 s cycles) is kept up to the longest segment χ encodes (3 s) less the
/// strike-to-strike absorption at the trial's ends, as in [`crate::capture::marker_cycles`].
pub const MAX_CYCLE_S: f64 = 2.9;
/// Overlap added on each side of a segment (s).
pub const OVERLAP_S: f64 = 0.1;
/// A strike interval longer than this many median cycles is cut into cycles.
pub const SPLIT_FACTOR: f64 = 1.6;
/// Data before the first strike (after the last) up to this long (s) join that cycle.
pub const ABSORB_S: f64 = 0.1;
/// Data before the first cycle (after the last) up to this long (s) get a window of one median
/// cycle from the start (up to the end), overlapping that cycle: the decoder fits whole cycles
/// far better than fractions of one.
pub const EDGE_S: f64 = 0.6;
/// Longest part a non-gait stretch is cut into (s): on a simulated 1.5 s stop, parts of 1.15 s
/// fitted at 25 mm marker residual, parts of 1.38 s at 33 mm.
pub const STRETCH_S: f64 = 1.2;
/// Shortest part that is not a cycle (s), widened into its neighbours when shorter.
pub const MIN_PART_S: f64 = 1.0;

/// Why a segment is there.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentKind {
    /// A gait cycle between two foot strikes of `foot` (times in s).
    Cycle {
        /// Reference foot.
        foot: Foot,
        /// The two strikes.
        strikes: [f64; 2],
    },
    /// Time no cycle covers.
    Other,
}

/// One planned segment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannedSegment {
    /// The segment (with its overlap).
    pub segment: Segment,
    /// Why.
    pub kind: SegmentKind,
}

/// The segments of a trial and where they come from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentPlan {
    /// Capture-time range of the data (s).
    pub range_s: [f64; 2],
    /// Where the events come from (`None`: no events, fixed parts).
    pub source: Option<EventSource>,
    /// The gait events used.
    pub events: Vec<GaitEvent>,
    /// Segments in time order.
    pub segments: Vec<PlannedSegment>,
    /// Why events are missing or were not used, when so.
    pub notes: Vec<String>,
    /// Stretches of the data left out of the plan, with why (reported as warnings).
    pub left_out: Vec<LeftOut>,
}

impl SegmentPlan {
    /// The first strike of each planned gait cycle (s).
    pub fn cycle_starts(&self) -> Vec<f64> {
        self.segments
            .iter()
            .filter_map(|s| match s.kind {
                SegmentKind::Cycle { strikes, .. } => Some(strikes[0]),
                SegmentKind::Other => None,
            })
            .collect()
    }
}

/// Plans the segments of a capture (see the module text).
///
/// # Errors
/// A message when the capture has no data in time.
pub fn plan(cap: &Capture) -> Result<SegmentPlan, String> {
    let (lo, hi) = cap
        .data_time_range_s()
        .ok_or("the scans and the markers do not overlap in time")?;
    let (lo, hi, left_out) = span::in_view(cap, lo, hi)?;
    if hi - lo < MIN_DURATION_S as f64 {
        return Ok(short_plan(lo, hi, left_out));
    }
    let mut notes = Vec::new();
    let mut found: Option<(Vec<GaitEvent>, EventSource)> = None;
    if let Some(m) = &cap.markers {
        let (ev, other) = events::from_c3d(&m.data.events, m.time_offset_s);
        if strikes_of_one_foot(&ev) >= 2 {
            found = Some((ev, EventSource::C3dEvents));
        } else if !m.data.events.is_empty() {
            notes.push(format!(
                "the C3D EVENT group holds {} events ({other} not foot events) but no two foot strikes of one foot; events are detected from the markers",
                m.data.events.len()
            ));
        }
        if found.is_none() {
            match events::detect(m, cap.calib.up) {
                Ok(x) => found = Some(x),
                Err(e) => notes.push(format!("no gait events from the markers: {e}")),
            }
        }
    }
    if found.is_none()
        && let Some(sc) = &cap.scans
    {
        match events::detect_from_scans(sc, cap.calib.up) {
            Ok(x) => found = Some(x),
            Err(e) => notes.push(format!("no gait events from the scans: {e}")),
        }
    }
    if found.is_none() {
        notes.push("no gait events: the trial is cut into equal parts".into());
    }
    let (events, source) = match found {
        Some((e, s)) => (e, Some(s)),
        None => (Vec::new(), None),
    };
    let events: Vec<GaitEvent> = events
        .into_iter()
        .filter(|e| (lo..=hi).contains(&e.time_s))
        .collect();
    let cycles = cycles_of(&events, &mut notes);
    if source.is_some() && cycles.is_empty() {
        notes.push(format!(
            "no two foot strikes of one foot {MIN_CYCLE_S}-{MAX_CYCLE_S} s apart: no gait cycles"
        ));
    }
    let segments = cover(lo, hi, &cycles)?;
    Ok(SegmentPlan {
        range_s: [lo, hi],
        source,
        events,
        segments,
        notes,
        left_out,
    })
}

/// The plan of data shorter than the decoder's shortest segment (one frame included): one
/// segment of that length centred on them; the slots outside the data are the prior's, and only
/// the data's own frames are written for the trial.
fn short_plan(lo: f64, hi: f64, left_out: Vec<LeftOut>) -> SegmentPlan {
    let half = MIN_DURATION_S as f64 / 2.0;
    let c = 0.5 * (lo + hi);
    let note = format!(
        "the data cover {:.3} s ({lo:.3}-{hi:.3} s{}), less than the decoder's shortest segment ({MIN_DURATION_S} s): one segment of {MIN_DURATION_S} s centred on them",
        (hi - lo).max(0.0),
        if left_out.is_empty() {
            ""
        } else {
            " with most markers in view"
        }
    );
    SegmentPlan {
        range_s: [lo, hi],
        source: None,
        events: Vec::new(),
        segments: vec![PlannedSegment {
            segment: Segment {
                name: "seg00_short".into(),
                start_s: c - half,
                end_s: c + half,
            },
            kind: SegmentKind::Other,
        }],
        notes: vec![note],
        left_out,
    }
}

fn strikes_of_one_foot(ev: &[GaitEvent]) -> usize {
    [Foot::Left, Foot::Right]
        .iter()
        .map(|f| {
            ev.iter()
                .filter(|e| e.foot == *f && e.kind == EventKind::FootStrike)
                .count()
        })
        .max()
        .unwrap_or(0)
}

/// Consecutive cycles of the foot with more strikes (left on a tie). An interval much longer
/// than the median cycle while the other foot kept striking once per cycle (a strike the
/// detection missed) is cut into equal cycles, and said so in `notes`.
fn cycles_of(events: &[GaitEvent], notes: &mut Vec<String>) -> Vec<(Foot, f64, f64)> {
    let strikes = |f: Foot| -> Vec<f64> {
        events
            .iter()
            .filter(|e| e.foot == f && e.kind == EventKind::FootStrike)
            .map(|e| e.time_s)
            .collect()
    };
    let (l, r) = (strikes(Foot::Left), strikes(Foot::Right));
    let (foot, s, other) = if r.len() > l.len() {
        (Foot::Right, r, l)
    } else {
        (Foot::Left, l, r)
    };
    let mut d: Vec<f64> = s
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| (MIN_CYCLE_S..=MAX_CYCLE_S).contains(d))
        .collect();
    d.sort_by(f64::total_cmp);
    let median = d.get(d.len() / 2).copied();
    let mut out = Vec::new();
    for w in s.windows(2) {
        let len = w[1] - w[0];
        // Walking on (not a stop) when the other foot struck once per cycle in between.
        let between = other.iter().filter(|&&t| t > w[0] && t < w[1]).count();
        let parts = match median {
            Some(m) if len > SPLIT_FACTOR * m && between >= (len / m).round() as usize => {
                (len / m).round() as usize
            }
            _ => 1,
        };
        let part = len / parts as f64;
        if !(MIN_CYCLE_S..=MAX_CYCLE_S).contains(&part) {
            continue;
        }
        // Much longer than the median cycle and not cut: a pause, or strikes of both feet
        // missed; not one cycle.
        if let Some(m) = median
            && parts == 1
            && len > SPLIT_FACTOR * m
        {
            notes.push(format!(
                "{foot:?} foot strikes at {:.3} and {:.3} s are {:.1} median cycles apart with no strike of the other foot between to cut them: not taken as a cycle",
                w[0],
                w[1],
                len / m
            ));
            continue;
        }
        if parts > 1 {
            notes.push(format!(
                "{foot:?} foot strikes at {:.3} and {:.3} s are {parts} median cycles apart (a strike was not detected): cut into {parts} cycles",
                w[0], w[1]
            ));
        }
        for k in 0..parts {
            out.push((foot, w[0] + k as f64 * part, w[0] + (k + 1) as f64 * part));
        }
    }
    out
}

/// Segments over `[lo, hi]`: the cycles with their overlap, and equal parts elsewhere.
fn cover(lo: f64, hi: f64, cycles: &[(Foot, f64, f64)]) -> Result<Vec<PlannedSegment>, String> {
    let mut pieces: Vec<(f64, f64, SegmentKind)> = Vec::new();
    let mut periods: Vec<f64> = cycles.iter().map(|c| c.2 - c.1).collect();
    periods.sort_by(f64::total_cmp);
    let period = periods.get(periods.len() / 2).copied();
    let eps = 0.5 / 100.0;
    let mut t = lo;
    for (i, &(foot, sa, sb)) in cycles.iter().enumerate() {
        // A sliver before the first strike (after the last) joins the cycle.
        let a = if i == 0 && sa - lo <= ABSORB_S {
            lo
        } else {
            sa
        };
        let last = i + 1 == cycles.len();
        let b = if last && hi - sb <= ABSORB_S { hi } else { sb };
        if a - t > eps {
            match period {
                // A short start: one cycle-long window from the start (phase-shifted gait).
                Some(p) if i == 0 && a - lo <= EDGE_S => {
                    pieces.push((lo, (lo + p).min(hi), SegmentKind::Other));
                }
                _ => stretch(t, a, &mut pieces),
            }
        }
        pieces.push((
            a,
            b,
            SegmentKind::Cycle {
                foot,
                strikes: [sa, sb],
            },
        ));
        t = b;
    }
    if hi - t > eps {
        match period {
            // A short end: one cycle-long window up to the end.
            Some(p) if hi - t <= EDGE_S => pieces.push(((hi - p).max(lo), hi, SegmentKind::Other)),
            _ => stretch(t, hi, &mut pieces),
        }
    }
    let max = MAX_DURATION_S as f64;
    let min = MIN_DURATION_S as f64;
    pieces
        .into_iter()
        .enumerate()
        .map(|(i, (a, b, kind))| {
            let mut s = (a - OVERLAP_S).max(lo);
            let mut e = (b + OVERLAP_S).min(hi);
            if e - s > max {
                // A cycle near the decoder's longest: the overlap goes first.
                let extra = (e - s - max) / 2.0;
                s += extra;
                e -= extra;
            }
            // A part that is not a cycle spans at least MIN_PART_S (the decoder fits whole
            // cycles, not fractions), reaching into its neighbours, which outrank it.
            let min = if kind == SegmentKind::Other {
                MIN_PART_S.max(min)
            } else {
                min
            };
            if e - s < min {
                let c = 0.5 * (s + e);
                s = (c - min / 2.0).max(lo);
                e = (s + min).min(hi);
                s = (e - min).max(lo);
            }
            let name = match kind {
                SegmentKind::Cycle { .. } => format!("seg{i:02}_cycle"),
                SegmentKind::Other => format!("seg{i:02}_other"),
            };
            Ok(PlannedSegment {
                segment: Segment::new(name, s, e)?,
                kind,
            })
        })
        .collect()
}

/// `[a, b]` in equal parts of at most [`STRETCH_S`] (up to [`OVERLAP_S`] more for one part).
fn stretch(a: f64, b: f64, out: &mut Vec<(f64, f64, SegmentKind)>) {
    let k = ((b - a - OVERLAP_S) / STRETCH_S).ceil().max(1.0) as usize;
    let d = (b - a) / k as f64;
    for i in 0..k {
        out.push((a + i as f64 * d, a + (i + 1) as f64 * d, SegmentKind::Other));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strike(foot: Foot, t: f64) -> GaitEvent {
        GaitEvent {
            foot,
            kind: EventKind::FootStrike,
            time_s: t,
        }
    }

    #[test]
    fn cycles_cover_the_trial_with_overlap_and_the_rest_in_parts() {
        let ev = vec![
            strike(Foot::Left, 1.0),
            strike(Foot::Right, 1.55),
            strike(Foot::Left, 2.1),
            strike(Foot::Left, 3.2),
            // A stop: the next strike is 3 s later.
            strike(Foot::Left, 6.2),
            strike(Foot::Left, 7.3),
        ];
        let mut notes = Vec::new();
        let c = cycles_of(&ev, &mut notes);
        assert_eq!(c.len(), 3);
        assert!(notes.is_empty());
        let segs = cover(0.0, 8.0, &c).expect("plan");
        // Every time is inside a segment; consecutive segments overlap or touch.
        for w in segs.windows(2) {
            assert!(w[1].segment.start_s <= w[0].segment.end_s + 1e-9);
        }
        assert_eq!(segs[0].segment.start_s, 0.0);
        assert_eq!(segs.last().map(|s| s.segment.end_s), Some(8.0));
        for s in &segs {
            let d = s.segment.duration_s();
            assert!((0.3 - 1e-9..=3.0 + 1e-9).contains(&d), "{d}");
        }
        let cycles = segs
            .iter()
            .filter(|s| matches!(s.kind, SegmentKind::Cycle { .. }))
            .count();
        assert_eq!(cycles, 3);
        // The 3 s stop (3.2..6.2) is cut into parts of at most 1.2 s.
        let stop: Vec<_> = segs
            .iter()
            .filter(|s| s.kind == SegmentKind::Other && s.segment.start_s > 3.0)
            .filter(|s| s.segment.end_s < 6.5)
            .collect();
        assert_eq!(stop.len(), 3);
        // 0.7 s after the last strike: a part of its own, widened to 1 s into the cycle.
        let last = segs.last().expect("segments");
        assert_eq!(last.kind, SegmentKind::Other);
        assert!((last.segment.start_s - 7.0).abs() < 1e-9, "{last:?}");
        assert!((last.segment.duration_s() - MIN_PART_S).abs() < 1e-9);
        // 0.4 s after it: a window of one cycle (1.1 s) up to the end, plus the overlap.
        let segs = cover(0.0, 7.7, &c).expect("plan");
        let last = segs.last().expect("segments");
        assert_eq!(last.kind, SegmentKind::Other);
        assert!((last.segment.start_s - 6.5).abs() < 1e-9, "{last:?}");
        assert_eq!(last.segment.end_s, 7.7);
    }

    #[test]
    fn a_missed_strike_splits_a_double_cycle() {
        let mut ev: Vec<GaitEvent> = [0.5, 1.6, 3.8, 4.9]
            .iter()
            .map(|&t| strike(Foot::Left, t))
            .collect();
        ev.extend(
            [1.05, 2.15, 3.25, 4.35]
                .iter()
                .map(|&t| strike(Foot::Right, t)),
        );
        let mut notes = Vec::new();
        let c = cycles_of(&ev, &mut notes);
        assert_eq!(c.len(), 4, "{c:?}");
        assert!((c[1].2 - 2.7).abs() < 1e-9 && (c[2].1 - 2.7).abs() < 1e-9);
        assert_eq!(notes.len(), 1);
    }

    #[test]
    fn slow_cycles_are_kept_and_a_pause_is_not_a_cycle() {
        // A 0.2 m/s walker: 2.4–2.6 s cycles are gait.
        let ev: Vec<GaitEvent> = [1.0, 3.6, 6.0]
            .iter()
            .map(|&t| strike(Foot::Right, t))
            .chain([2.3, 4.8].iter().map(|&t| strike(Foot::Left, t)))
            .collect();
        let mut notes = Vec::new();
        assert_eq!(cycles_of(&ev, &mut notes).len(), 2, "{notes:?}");
        // A 1.1 s walker pausing 2.6 s between two strikes of one foot, the other foot still:
        // within the length limit, but not a cycle.
        let ev: Vec<GaitEvent> = [0.5, 1.6, 2.7, 5.3, 6.4]
            .iter()
            .map(|&t| strike(Foot::Left, t))
            .chain([1.05, 2.15, 5.85].iter().map(|&t| strike(Foot::Right, t)))
            .collect();
        let mut notes = Vec::new();
        let c = cycles_of(&ev, &mut notes);
        assert_eq!(c.len(), 3, "{c:?}");
        assert!(c.iter().all(|x| x.2 - x.1 < 1.2));
        assert!(
            notes.len() == 1 && notes[0].contains("not taken as a cycle"),
            "{notes:?}"
        );
    }
}
