//! Foot strikes from the scans alone, for captures without markers.
//!
//! The points within [`FOOT_BAND_M`] of the floor (the 0.5th percentile of all heights) are the
//! feet. Along the direction of travel of the cloud's centroid, the spread of those points (95th
//! minus 5th percentile) is largest in double support, just after the leading foot strikes: each
//! maximum of the spread is a strike of the foot whose low points lead (left or right of the
//! direction of travel by their mean lateral offset). No foot offs are found this way.

use super::signal::{extrema, smooth, smooth_scalar};
use super::{EventKind, EventSource, Foot, GaitEvent, MIN_WALK_SPEED, sort};
use crate::io::scans::ScanSequence;
use crate::math::Vec3;

/// Height above the floor (m) of the points taken as feet.
pub const FOOT_BAND_M: f32 = 0.12;
/// Smallest spread of the feet (m) at a strike.
pub const MIN_SPREAD_M: f64 = 0.2;

fn percentile(v: &mut [f32], q: f64) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[((v.len() - 1) as f64 * q).round() as usize])
}

/// Foot strikes from the scans (see the module text); `up` is the capture's up axis.
///
/// # Errors
/// A message when the scans are too few or too sparse near the floor.
pub fn detect_from_scans(
    scans: &ScanSequence,
    up: Vec3,
) -> Result<(Vec<GaitEvent>, EventSource), String> {
    let up = up.normalize();
    let n = scans.frames.len();
    if n < 10 {
        return Err(format!("{n} scan frames are too few to find steps"));
    }
    let mut heights: Vec<f32> = scans
        .frames
        .iter()
        .flat_map(|f| f.points.iter().step_by(7).map(|p| Vec3::from(*p).dot(&up)))
        .collect();
    let floor = percentile(&mut heights, 0.005).ok_or("the scans hold no points")?;
    let horizontal = |p: Vec3| p - up * up.dot(&p);
    let centre: Vec<Option<Vec3>> = scans
        .frames
        .iter()
        .map(|f| {
            (!f.points.is_empty()).then(|| {
                horizontal(
                    f.points.iter().map(|p| Vec3::from(*p)).sum::<Vec3>() / f.points.len() as f32,
                )
            })
        })
        .collect();
    let rate = scans.rate_hz;
    let centre = smooth(&centre, (0.05 * rate).round() as usize);
    let w = ((0.15 * rate).round() as usize).max(1);
    let mut spread = vec![None; n];
    let mut side = vec![0.0f64; n];
    for f in 0..n {
        let (a, b) = (f.saturating_sub(w), (f + w).min(n - 1));
        let (Some(ca), Some(cb), Some(c)) = (centre[a], centre[b], centre[f]) else {
            continue;
        };
        let dt = (scans.frames[b].time_s - scans.frames[a].time_s).max(1e-6);
        let v = (cb - ca) / dt as f32;
        if f64::from(v.norm()) <= MIN_WALK_SPEED || b < a + w {
            continue;
        }
        let d = v.normalize();
        let lateral = up.cross(&d);
        let low: Vec<Vec3> = scans.frames[f]
            .points
            .iter()
            .map(|p| Vec3::from(*p))
            .filter(|p| p.dot(&up) - floor < FOOT_BAND_M)
            .collect();
        if low.len() < 8 {
            continue;
        }
        let mut along: Vec<f32> = low.iter().map(|p| (horizontal(*p) - c).dot(&d)).collect();
        let (Some(lo), Some(hi)) = (percentile(&mut along, 0.05), percentile(&mut along, 0.95))
        else {
            continue;
        };
        spread[f] = Some(f64::from(hi - lo));
        // The lateral offset of the leading quarter of the low points.
        let cut = lo + 0.75 * (hi - lo);
        let lead: Vec<f32> = low
            .iter()
            .filter(|p| (horizontal(**p) - c).dot(&d) >= cut)
            .map(|p| (horizontal(*p) - c).dot(&lateral))
            .collect();
        if !lead.is_empty() {
            side[f] = f64::from(lead.iter().sum::<f32>() / lead.len() as f32);
        }
    }
    let spread = smooth_scalar(&spread, (0.03 * rate).round() as usize);
    let gap = ((0.25 * rate).round() as usize).max(2);
    let mut events: Vec<GaitEvent> = extrema(&spread, gap, true)
        .into_iter()
        .filter(|&f| spread[f].is_some_and(|s| s >= MIN_SPREAD_M))
        .map(|f| GaitEvent {
            foot: if side[f] >= 0.0 {
                Foot::Left
            } else {
                Foot::Right
            },
            kind: EventKind::FootStrike,
            time_s: scans.frames[f].time_s,
        })
        .collect();
    sort(&mut events);
    Ok((
        events,
        EventSource::Scans {
            floor_m: f64::from(floor),
        },
    ))
}
