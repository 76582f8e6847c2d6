//! Gait events from the foot markers of any labelled set (see the module above).

use super::signal::{crossing, extrema, fill_gaps, refine_time, smooth, smooth_scalar};
use super::{EventKind, EventSource, Foot, GaitEvent, norm, sort, split_side};
use crate::body::clusters;
use crate::body::labels::without_xsens_prefix;
use crate::body::landmarks::Side;
use crate::capture::MarkerTracks;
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

const HEELS: [&str; 7] = ["hee", "heel", "cal", "fcc", "calc", "calcaneus", "heelfoot"];
const ANKLES: [&str; 9] = [
    "ank",
    "ankle",
    "lmal",
    "mall",
    "fal",
    "lma",
    "lmmal",
    "malleolus",
    "latmalleolus",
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
        .map(|(i, l)| (i, norm(without_xsens_prefix(l))))
        .collect();
    names.iter().find_map(|n| {
        keys.iter().find_map(|(i, k)| {
            let (side, rest) = split_side(k);
            (side == Some(foot) && rest == *n).then(|| (*i, tracks.labels[*i].clone()))
        })
    })
}

/// A foot's cluster marker (`RFT1`, `L_FOOT_2`, …; [`crate::body::clusters`]) of the lowest
/// label, as (point index, label): the foot signal of a plates-only set.
fn foot_cluster(tracks: &MarkerTracks, foot: Foot) -> Option<(usize, String)> {
    let side = match foot {
        Foot::Left => Side::Left,
        Foot::Right => Side::Right,
    };
    tracks
        .labels
        .iter()
        .enumerate()
        .filter(|(i, l)| {
            tracks.used[*i]
                && clusters::parse(&norm(l)).is_some_and(|(g, s)| g.name == "foot" && s == side)
        })
        .min_by(|a, b| a.1.cmp(b.1))
        .map(|(i, l)| (i, l.clone()))
}

fn pelvis_points(tracks: &MarkerTracks) -> Vec<usize> {
    tracks
        .labels
        .iter()
        .enumerate()
        .filter(|(i, l)| {
            let k = norm(without_xsens_prefix(l));
            let (_, rest) = split_side(&k);
            let plate = clusters::parse(&k).is_some_and(|(g, _)| g.name == "pelvis");
            tracks.used[*i] && (PELVIS.contains(&k.as_str()) || PELVIS.contains(&rest) || plate)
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
        .map(|&f| {
            find_side(tracks, f, &HEELS)
                .or_else(|| find_side(tracks, f, &ANKLES))
                .or_else(|| foot_cluster(tracks, f))
        })
        .collect();
    if heel.iter().all(Option::is_none) {
        return Err(format!(
            "no heel, ankle or foot-cluster marker on either foot (looked for L/R + {} or {}, or a numbered foot cluster such as RFT1)",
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
    let centre = pelvis_centre(tracks, &pelvis);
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
        // (kind, position signal, speed, its threshold, search window around the extremum).
        let searches = [
            (
                EventKind::FootStrike,
                &heel_sig,
                &heel_speed,
                STRIKE_SPEED,
                (0.1, 0.2),
            ),
            (
                EventKind::FootOff,
                &toe_sig,
                &toe_speed,
                OFF_SPEED,
                (0.15, 0.2),
            ),
        ];
        for (kind, sig, spd, level, (before, after)) in searches {
            let strike = kind == EventKind::FootStrike;
            for f in extrema(sig, min_gap, strike) {
                let window = (f as f64 - before * rate, f as f64 + after * rate);
                // A strike: the heel's speed falls under the level; an off: the toe's rises over.
                let at = crossing(spd, window, level * pelvis_speed(f), !strike)
                    .unwrap_or_else(|| refine_time(sig, f, strike));
                events.push(GaitEvent {
                    foot,
                    kind,
                    time_s: tracks.time_s(0) + at / rate,
                });
            }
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

/// The pelvis markers' centre at each frame (all markers' where no pelvis marker is known), where
/// all but one of them are seen: an estimate from a changing subset jumps.
fn pelvis_centre(tracks: &MarkerTracks, pelvis: &[usize]) -> Vec<Option<Vec3>> {
    let n = tracks.data.num_frames;
    let all: Vec<usize> = (0..tracks.labels.len())
        .filter(|&i| tracks.used[i])
        .collect();
    let centre_pts = if pelvis.is_empty() { &all[..] } else { pelvis };
    (0..n)
        .map(|f| {
            let ps: Vec<Vec3> = centre_pts
                .iter()
                .filter_map(|&i| tracks.position(f, i).map(Vec3::from))
                .collect();
            (!ps.is_empty() && ps.len() + 1 >= centre_pts.len().min(4))
                .then(|| ps.iter().sum::<Vec3>() / ps.len() as f32)
        })
        .collect()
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
