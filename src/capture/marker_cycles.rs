//! Gait cycles cut from the markers alone, for calibration and evaluation: between consecutive
//! stance onsets of the left foot (the first left heel, ankle or metatarsal label the landmark
//! dictionary knows, else Biogesta's `CG`/`PG`: its horizontal speed falls under 0.3 m/s after
//! exceeding 0.8 m/s), 0.6–2 s apart. A set with no such label (foot clusters, custom names) is
//! cut at the stance onsets of its lowest marker, a foot marker of either side, said in the log.

use crate::body::labels::lookup;
use crate::body::landmarks::Side;
use crate::capture::{Capture, MarkerTracks, Segment};
use crate::error::{CaptureError, Error};
use crate::math::Vec3;

/// The left foot's marker column to cut gait cycles with: a left heel, ankle, fifth or second
/// metatarsal label (dictionary), else Biogesta's `CG`/`PG`.
fn left_foot_marker(labels: &[String]) -> Option<usize> {
    for code in ["HEE", "ANK", "MT5", "TOE"] {
        if let Some(j) = labels
            .iter()
            .position(|l| lookup(l).is_some_and(|(lm, s)| lm.code == code && s == Side::Left))
        {
            return Some(j);
        }
    }
    ["CG", "PG"]
        .iter()
        .find_map(|l| labels.iter().position(|x| x == l))
}

/// The marker lowest on average along `up` among those observed in at least half the frames: on
/// a walking subject, a foot marker.
fn lowest_marker(m: &MarkerTracks, up: Vec3) -> Option<usize> {
    let n = m.data.num_frames;
    (0..m.labels.len())
        .filter_map(|j| {
            let z: Vec<f64> = (0..n)
                .filter_map(|f| m.position(f, j).map(|p| f64::from(Vec3::from(p).dot(&up))))
                .collect();
            (z.len() * 2 >= n && !z.is_empty()).then(|| (j, z.iter().sum::<f64>() / z.len() as f64))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(j, _)| j)
}

/// Cuts the left-foot gait cycles from the markers: between consecutive stance onsets 0.6–2 s
/// apart, in time order.
///
/// # Errors
/// No left foot marker, or no two stance onsets 0.6–2 s apart.
pub fn cycles_from_markers(cap: &Capture) -> Result<Vec<Segment>, Error> {
    let m = cap
        .markers
        .as_ref()
        .ok_or_else(|| CaptureError::format(&cap.root, "", "no markers"))?;
    let j = match left_foot_marker(&m.labels) {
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
    let cycles: Vec<Segment> = onsets
        .windows(2)
        .filter(|w| (0.6..2.0).contains(&(w[1] - w[0])))
        .enumerate()
        .map(|(i, w)| {
            Segment::new(format!("cycle{}", i + 1), w[0], w[1])
                .map_err(|e| CaptureError::format(&cap.root, "gait cycle", e).into())
        })
        .collect::<Result<_, Error>>()?;
    if cycles.is_empty() {
        return Err(CaptureError::format(
            &cap.root,
            "",
            format!(
                "no two stance onsets of {} 0.6-2 s apart (found {}{})",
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
