//! Gait events of a capture: foot strike and foot off of each foot, on the capture clock.
//!
//! Three sources, in this order:
//!
//! 1. the C3D file's `EVENT` group (Vicon `Foot Strike`/`Foot Off` with a `Left`/`Right` context,
//!    Qualisys-style `LHS`, `RHS`, `LTO`, `RTO`, `Heel Strike`/`Toe Off`);
//! 2. the foot markers of any labelled set, by the coordinate method gait labs use when no force
//!    plate marks the events (Zeni et al. 2008): along the local direction of travel, a foot
//!    strikes when its heel is furthest ahead of the pelvis and leaves the floor when its toe is
//!    furthest behind it. The heel is a heel marker (`LHEE`, `L_HEEL`, `L.Heel`, `LCAL`, `L_FCC`,
//!    …), else an ankle marker; the toe a toe or metatarsal marker, else the heel; the pelvis the
//!    mean of the pelvis markers present (ASIS, PSIS, sacrum), else of all markers. Only stretches
//!    where the pelvis moves faster than [`MIN_WALK_SPEED`] are searched (`markers.rs`);
//! 3. the scans alone (`scans.rs`): the points near the floor are the feet; the feet are furthest
//!    apart along the direction of travel when the leading foot strikes.

mod markers;
mod scans;
mod signal;

use serde::Serialize;

use crate::io::c3d::C3dEvent;
pub use markers::{MIN_WALK_SPEED, detect};
pub use scans::detect_from_scans;

/// Which foot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Foot {
    /// Left.
    Left,
    /// Right.
    Right,
}

/// What happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// Initial contact (heel strike).
    FootStrike,
    /// Toe off.
    FootOff,
}

/// One gait event.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GaitEvent {
    /// Foot.
    pub foot: Foot,
    /// Kind.
    pub kind: EventKind,
    /// Capture time (s).
    pub time_s: f64,
}

/// Where a list of events comes from.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "source")]
pub enum EventSource {
    /// The C3D file's EVENT group.
    C3dEvents,
    /// Detected from these foot markers.
    Markers {
        /// Heel (or ankle) label per foot (left, right).
        heel: [Option<String>; 2],
        /// Toe label per foot.
        toe: [Option<String>; 2],
        /// Pelvis labels averaged (empty: all markers).
        pelvis: Vec<String>,
    },
    /// Detected from the scans' points near the floor.
    Scans {
        /// Floor height (m along the up axis).
        floor_m: f64,
    },
}

/// Gait events of a C3D `EVENT` group, moved to the capture clock (`offset_s` added); events
/// that are not foot events (general, unknown labels) are left out and counted in the second
/// value.
pub fn from_c3d(events: &[C3dEvent], offset_s: f64) -> (Vec<GaitEvent>, usize) {
    let mut out = Vec::new();
    let mut other = 0;
    for e in events {
        match classify(&e.context, &e.label) {
            Some((foot, kind)) => out.push(GaitEvent {
                foot,
                kind,
                time_s: e.time_s + offset_s,
            }),
            None => other += 1,
        }
    }
    sort(&mut out);
    (out, other)
}

fn classify(context: &str, label: &str) -> Option<(Foot, EventKind)> {
    let l = norm(label);
    let c = norm(context);
    let (side_from_label, rest) = split_side(&l);
    let foot = match c.as_str() {
        "left" | "l" => Some(Foot::Left),
        "right" | "r" => Some(Foot::Right),
        _ => side_from_label,
    }?;
    let body = if side_from_label.is_some() {
        rest
    } else {
        l.as_str()
    };
    let kind = match body {
        "footstrike" | "heelstrike" | "hs" | "fs" | "ic" | "initialcontact" | "footcontact" => {
            EventKind::FootStrike
        }
        "footoff" | "toeoff" | "to" | "fo" => EventKind::FootOff,
        _ => return None,
    };
    Some((foot, kind))
}

/// Lowercase ASCII letters and digits only (`L_HEEL`, `L.Heel`, `l heel` → `lheel`).
fn norm(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .map(|c| c.to_ascii_lowercase())
        .collect()
}

/// A side prefix (`left…`, `l…`, `right…`, `r…`) and the rest.
fn split_side(s: &str) -> (Option<Foot>, &str) {
    for (p, f) in [
        ("left", Foot::Left),
        ("right", Foot::Right),
        ("l", Foot::Left),
        ("r", Foot::Right),
    ] {
        if let Some(rest) = s.strip_prefix(p)
            && !rest.is_empty()
        {
            return (Some(f), rest);
        }
    }
    (None, s)
}

fn sort(events: &mut [GaitEvent]) {
    events.sort_by(|a, b| {
        a.time_s
            .total_cmp(&b.time_s)
            .then(a.foot.cmp(&b.foot))
            .then(a.kind.cmp(&b.kind))
    });
}

/// Agreement of detected events with reference ones: for each reference event, the nearest
/// detected event of the same foot and kind within `tolerance_s`; returns the matched
/// differences (detected − reference, s) and the number of reference events left unmatched.
pub fn agreement(
    reference: &[GaitEvent],
    detected: &[GaitEvent],
    tolerance_s: f64,
) -> (Vec<f64>, usize) {
    let mut diffs = Vec::new();
    let mut missed = 0;
    for r in reference {
        let best = detected
            .iter()
            .filter(|d| d.foot == r.foot && d.kind == r.kind)
            .map(|d| d.time_s - r.time_s)
            .min_by(|a, b| a.abs().total_cmp(&b.abs()));
        match best {
            Some(d) if d.abs() <= tolerance_s => diffs.push(d),
            _ => missed += 1,
        }
    }
    (diffs, missed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_labels_of_the_common_conventions() {
        let c = |ctx: &str, l: &str| classify(ctx, l);
        assert_eq!(
            c("Left", "Foot Strike"),
            Some((Foot::Left, EventKind::FootStrike))
        );
        assert_eq!(
            c("Right", "Foot Off"),
            Some((Foot::Right, EventKind::FootOff))
        );
        assert_eq!(c("", "RHS"), Some((Foot::Right, EventKind::FootStrike)));
        assert_eq!(c("", "LTO"), Some((Foot::Left, EventKind::FootOff)));
        assert_eq!(
            c("", "Left Heel Strike"),
            Some((Foot::Left, EventKind::FootStrike))
        );
        assert_eq!(c("General", "Event"), None);
        assert_eq!(c("Left", "Max knee"), None);
    }
}
