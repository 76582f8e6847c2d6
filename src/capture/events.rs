//! Gait events of a capture: foot strike and foot off of each foot, on the capture clock.
//!
//! Two sources, in this order:
//!
//! 1. the C3D file's `EVENT` group (Vicon `Foot Strike`/`Foot Off` with a `Left`/`Right` context,
//!    Qualisys-style `LHS`, `RHS`, `LTO`, `RTO`, `Heel Strike`/`Toe Off`);
//! 2. the foot markers of any labelled set, by the coordinate method gait labs use when no force
//!    plate marks the events (Zeni et al. 2008): along the local direction of travel, a foot
//!    strikes when its heel is furthest ahead of the pelvis and leaves the floor when its toe is
//!    furthest behind it. The heel is a heel marker (`LHEE`, `L_HEEL`, `L.Heel`, `LCAL`, `L_FCC`,
//!    …), else an ankle marker; the toe a toe or metatarsal marker, else the heel; the pelvis the
//!    mean of the pelvis markers present (ASIS, PSIS, sacrum), else of all markers. Only stretches
//!    where the pelvis moves faster than [`MIN_WALK_SPEED`] are searched.

use serde::Serialize;

use crate::capture::MarkerTracks;
use crate::io::c3d::C3dEvent;
use crate::math::Vec3;

/// The pelvis speed (m/s) under which no events are searched (standing, turning on the spot).
pub const MIN_WALK_SPEED: f64 = 0.15;

/// Half-width of the window (s) in which a heel-ahead maximum (toe-behind minimum) must be the
/// extreme value: about half a step.
pub const EXTREMUM_WINDOW_S: f64 = 0.3;
/// A foot strike is refined to where the heel's speed falls under this fraction of the walking
/// speed, within −0.1…+0.2 s of the heel-ahead maximum.
pub const STRIKE_SPEED: f64 = 0.2;
/// A foot off is refined to where the toe's speed rises over this fraction of the walking speed,
/// within −0.15…+0.2 s of the toe-behind minimum.
pub const OFF_SPEED: f64 = 0.7;

/// Gaps in a foot signal up to this long (s) are bridged linearly before events are searched.
pub const MAX_GAP_S: f64 = 0.2;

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

const HEELS: [&str; 6] = ["hee", "heel", "cal", "fcc", "calc", "calcaneus"];
const ANKLES: [&str; 8] = [
    "ank",
    "ankle",
    "lmal",
    "mall",
    "fal",
    "lma",
    "lmmal",
    "malleolus",
];
const TOES: [&str; 12] = [
    "toe", "mt2", "fm2", "met", "mt1", "fm1", "fmh", "mt", "toe2", "mt5", "fm5", "vmh",
];
const PELVIS: [&str; 11] = [
    "asi", "asis", "psi", "psis", "ias", "ips", "sacr", "sacrum", "vsac", "sac", "sacwand",
];

/// The first label of `names` (in that order) for a foot, as (point index, label).
fn find_side(tracks: &MarkerTracks, foot: Foot, names: &[&str]) -> Option<(usize, String)> {
    let keys: Vec<(usize, String)> = tracks
        .labels
        .iter()
        .enumerate()
        .filter(|(i, _)| tracks.used[*i])
        .map(|(i, l)| (i, norm(l)))
        .collect();
    names.iter().find_map(|n| {
        keys.iter().find_map(|(i, k)| {
            let (side, rest) = split_side(k);
            (side == Some(foot) && rest == *n).then(|| (*i, tracks.labels[*i].clone()))
        })
    })
}

fn pelvis_points(tracks: &MarkerTracks) -> Vec<usize> {
    tracks
        .labels
        .iter()
        .enumerate()
        .filter(|(i, l)| {
            let k = norm(l);
            let (_, rest) = split_side(&k);
            tracks.used[*i] && (PELVIS.contains(&k.as_str()) || PELVIS.contains(&rest))
        })
        .map(|(i, _)| i)
        .collect()
}

/// Detects foot strikes and foot offs from the markers (see the module text); `up` is the
/// capture's up axis.
///
/// # Errors
/// A message when neither foot has a heel or ankle marker.
pub fn detect(tracks: &MarkerTracks, up: Vec3) -> Result<(Vec<GaitEvent>, EventSource), String> {
    let feet = [Foot::Left, Foot::Right];
    let heel: Vec<Option<(usize, String)>> = feet
        .iter()
        .map(|&f| find_side(tracks, f, &HEELS).or_else(|| find_side(tracks, f, &ANKLES)))
        .collect();
    if heel.iter().all(Option::is_none) {
        return Err(format!(
            "no heel or ankle marker on either foot (looked for L/R + {} or {})",
            HEELS.join("/"),
            ANKLES.join("/")
        ));
    }
    let toe: Vec<Option<(usize, String)>> =
        feet.iter().map(|&f| find_side(tracks, f, &TOES)).collect();
    let pelvis = pelvis_points(tracks);
    let n = tracks.data.num_frames;
    let rate = tracks.data.rate_hz;
    let up = up.normalize();
    let horizontal = |p: Vec3| p - up * up.dot(&p);
    let all: Vec<usize> = (0..tracks.labels.len())
        .filter(|&i| tracks.used[i])
        .collect();
    let centre_pts = if pelvis.is_empty() { &all } else { &pelvis };
    let centre: Vec<Option<Vec3>> = (0..n)
        .map(|f| {
            let ps: Vec<Vec3> = centre_pts
                .iter()
                .filter_map(|&i| tracks.position(f, i).map(Vec3::from))
                .collect();
            // A pelvis estimate from a changing subset jumps; ask for all but one.
            (!ps.is_empty() && ps.len() + 1 >= centre_pts.len().min(4))
                .then(|| ps.iter().sum::<Vec3>() / ps.len() as f32)
        })
        .collect();
    let centre = smooth(&centre, (0.03 * rate).round() as usize);
    // Direction of travel: the pelvis' horizontal velocity over ±0.15 s.
    let w = ((0.15 * rate).round() as usize).max(1);
    // One-sided near the ends of the data (at least half the span).
    let span = |f: usize| -> Option<(Vec3, Vec3, usize)> {
        let (a, b) = (f.saturating_sub(w), (f + w).min(n.saturating_sub(1)));
        (b >= a + w).then_some(())?;
        Some((centre[a]?, centre[b]?, b - a))
    };
    let dir: Vec<Option<Vec3>> = (0..n)
        .map(|f| {
            let (a, b, k) = span(f)?;
            let v = horizontal(b - a) / (k as f32 / rate as f32);
            (f64::from(v.norm()) > MIN_WALK_SPEED).then(|| v.normalize())
        })
        .collect();
    let mut events = Vec::new();
    let min_gap = (EXTREMUM_WINDOW_S * rate).round() as usize;
    let pelvis_speed = |f: usize| -> f64 {
        span(f).map_or(0.0, |(a, b, k)| {
            f64::from(horizontal(b - a).norm()) / (k as f64 / rate)
        })
    };
    for (s, &foot) in feet.iter().enumerate() {
        let along = |pt: Option<usize>| -> Vec<Option<f64>> {
            (0..n)
                .map(|f| {
                    let p = Vec3::from(tracks.position(f, pt?)?);
                    let d = dir[f]?;
                    Some(f64::from(horizontal(p - centre[f]?).dot(&d)))
                })
                .collect()
        };
        let Some((h, _)) = &heel[s] else { continue };
        let max_gap = (MAX_GAP_S * rate).round() as usize;
        let sm = (0.02 * rate).round() as usize;
        let heel_sig = smooth_scalar(&fill_gaps(&along(Some(*h)), max_gap), sm);
        let toe_pt = toe[s].as_ref().map_or(*h, |t| t.0);
        let toe_sig = smooth_scalar(&fill_gaps(&along(Some(toe_pt)), max_gap), sm);
        let heel_speed = speed(tracks, *h, rate);
        let toe_speed = speed(tracks, toe_pt, rate);
        for f in extrema(&heel_sig, min_gap, true) {
            let v = STRIKE_SPEED * pelvis_speed(f);
            let window = (f as f64 - 0.1 * rate, f as f64 + 0.2 * rate);
            let at = crossing(&heel_speed, window, v, false)
                .unwrap_or_else(|| refine_time(&heel_sig, f, true));
            events.push(GaitEvent {
                foot,
                kind: EventKind::FootStrike,
                time_s: tracks.time_s(0) + at / rate,
            });
        }
        for f in extrema(&toe_sig, min_gap, false) {
            let v = OFF_SPEED * pelvis_speed(f);
            let window = (f as f64 - 0.15 * rate, f as f64 + 0.2 * rate);
            let at = crossing(&toe_speed, window, v, true)
                .unwrap_or_else(|| refine_time(&toe_sig, f, false));
            events.push(GaitEvent {
                foot,
                kind: EventKind::FootOff,
                time_s: tracks.time_s(0) + at / rate,
            });
        }
    }
    sort(&mut events);
    let label = |x: &Option<(usize, String)>| x.as_ref().map(|(_, l)| l.clone());
    let source = EventSource::Markers {
        heel: [label(&heel[0]), label(&heel[1])],
        toe: [label(&toe[0]), label(&toe[1])],
        pelvis: pelvis.iter().map(|&i| tracks.labels[i].clone()).collect(),
    };
    Ok((events, source))
}

/// `x` with runs of missing values of at most `max_len` between two present ones filled linearly.
fn fill_gaps(x: &[Option<f64>], max_len: usize) -> Vec<Option<f64>> {
    let mut out = x.to_vec();
    let mut last: Option<usize> = None;
    for i in 0..x.len() {
        if let Some(b) = x[i] {
            if let Some(l) = last
                && i - l > 1
                && i - l - 1 <= max_len
                && let Some(a) = x[l]
            {
                for k in l + 1..i {
                    let u = (k - l) as f64 / (i - l) as f64;
                    out[k] = Some(a + (b - a) * u);
                }
            }
            last = Some(i);
        }
    }
    out
}

/// Speed of a marker (m/s) by central differences over ±10 ms (at least one frame).
fn speed(tracks: &MarkerTracks, point: usize, rate: f64) -> Vec<Option<f64>> {
    let n = tracks.data.num_frames;
    let h = ((0.01 * rate).round() as usize).max(1);
    (0..n)
        .map(|f| {
            let a = Vec3::from(tracks.position(f.checked_sub(h)?, point)?);
            let b = Vec3::from(tracks.position((f + h < n).then_some(f + h)?, point)?);
            Some(f64::from((b - a).norm()) / ((2 * h) as f64 / rate))
        })
        .collect()
}

/// The first sub-frame position in `window` (frames) where `x` crosses `level` upward (`rising`)
/// or downward, interpolated linearly.
fn crossing(x: &[Option<f64>], window: (f64, f64), level: f64, rising: bool) -> Option<f64> {
    if !(level > 0.0) {
        return None;
    }
    let lo = window.0.max(1.0).floor() as usize;
    let hi = (window.1.ceil() as usize).min(x.len().saturating_sub(1));
    (lo..=hi).find_map(|g| {
        let (a, b) = (x[g - 1]?, x[g]?);
        let crossed = if rising {
            a <= level && b > level
        } else {
            a >= level && b < level
        };
        crossed.then(|| (g - 1) as f64 + (a - level) / (a - b))
    })
}

/// Centred moving average over ±`half` frames of the present values (a frame stays missing when
/// it is missing).
fn smooth(x: &[Option<Vec3>], half: usize) -> Vec<Option<Vec3>> {
    (0..x.len())
        .map(|f| {
            x[f]?;
            let lo = f.saturating_sub(half);
            let hi = (f + half).min(x.len() - 1);
            let v: Vec<Vec3> = x[lo..=hi].iter().flatten().copied().collect();
            Some(v.iter().sum::<Vec3>() / v.len() as f32)
        })
        .collect()
}

fn smooth_scalar(x: &[Option<f64>], half: usize) -> Vec<Option<f64>> {
    (0..x.len())
        .map(|f| {
            x[f]?;
            let lo = f.saturating_sub(half);
            let hi = (f + half).min(x.len() - 1);
            let v: Vec<f64> = x[lo..=hi].iter().flatten().copied().collect();
            Some(v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect()
}

/// Frames where `x` is the largest (`max`) or smallest value within ±`gap` frames (the window
/// cut at the ends of the data), observed throughout the window, a strict extremum of its ±2
/// neighbours, ahead of the pelvis for maxima (> 0) and behind it for minima (< 0).
fn extrema(x: &[Option<f64>], gap: usize, max: bool) -> Vec<usize> {
    let sign = if max { 1.0 } else { -1.0 };
    let mut out = Vec::new();
    for f in 2..x.len().saturating_sub(2) {
        let Some(v) = x[f] else { continue };
        let v = v * sign;
        if v <= 0.0 {
            continue;
        }
        let window = &x[f.saturating_sub(gap)..=(f + gap).min(x.len() - 1)];
        // The whole window observed, so a gap never makes a false extremum.
        if window.iter().any(Option::is_none) {
            continue;
        }
        let best = window
            .iter()
            .flatten()
            .map(|w| w * sign)
            .fold(f64::NEG_INFINITY, f64::max);
        let strict = [f - 2, f - 1, f + 1, f + 2]
            .iter()
            .all(|&g| x[g].is_some_and(|w| w * sign < v));
        if v >= best && strict && out.last().is_none_or(|&l: &usize| f - l > gap) {
            out.push(f);
        }
    }
    out
}

/// Sub-frame position of an extremum by a parabola through its neighbours (frames from the
/// first sample).
fn refine_time(x: &[Option<f64>], f: usize, max: bool) -> f64 {
    let (Some(a), Some(b), Some(c)) = (
        f.checked_sub(1).and_then(|i| x[i]),
        x[f],
        x.get(f + 1).copied().flatten(),
    ) else {
        return f as f64;
    };
    let den = a - 2.0 * b + c;
    let ok = if max { den < 0.0 } else { den > 0.0 };
    if !ok {
        return f as f64;
    }
    f as f64 + (0.5 * (a - c) / den).clamp(-0.5, 0.5)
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

    #[test]
    fn short_gaps_are_bridged_and_long_ones_kept() {
        let x = [
            Some(0.0),
            None,
            None,
            Some(3.0),
            None,
            None,
            None,
            Some(0.0),
        ];
        let y = fill_gaps(&x, 2);
        assert_eq!(y[1], Some(1.0));
        assert_eq!(y[2], Some(2.0));
        assert_eq!(y[5], None);
    }

    #[test]
    fn extrema_need_a_whole_window_and_a_sign() {
        // sin peaks at 12.2 + 50 k.
        let x: Vec<Option<f64>> = (0..200)
            .map(|i| Some(((i as f64 + 0.3) * std::f64::consts::TAU / 50.0).sin()))
            .collect();
        let m = extrema(&x, 10, true);
        assert_eq!(m, vec![12, 62, 112, 162]);
        let mut y = x.clone();
        y[60] = None;
        assert_eq!(extrema(&y, 10, true), vec![12, 112, 162]);
        // A window cut by the end of the data still counts; a slope at the very start does not.
        let z: Vec<Option<f64>> = (0..30)
            .map(|i| Some(1.0 - (i as f64 - 4.0).powi(2) / 100.0))
            .collect();
        assert_eq!(extrema(&z, 10, true), vec![4]);
        let down: Vec<Option<f64>> = (0..30).map(|i| Some(1.0 - i as f64 / 30.0)).collect();
        assert!(extrema(&down, 10, true).is_empty());
        assert!((refine_time(&x, 12, true) - 12.2).abs() < 0.05);
    }
}
