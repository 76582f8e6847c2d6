//! The fills beside `eval real`'s (b) and (c): complete4d's data-consistent completion (the
//! fitted body as the donor, the observations kept: [`crate::fill::body`]) and the fill a lab
//! would use instead, on the same observations: a cubic spline through the observed slots (b),
//! a rigid-body fill and the Gløersen–Federolf fill from the calibration cycle's samples (c).

use crate::body::model::BodyModel;
use crate::capture::Capture;
use crate::capture::resample::{DataSelection, resample_segment};
use crate::error::Error;
use crate::fill::body::{BodyFillOptions, fill_from_body};
use crate::fill::pca::{PcaOptions, pca_fill};
use crate::fill::rigid::rigid_fill;
use crate::fill::spline::spline_through;
use crate::fill::virtual_markers::{FittedMarkers, fitted_markers};
use crate::fill::{Trajectories, dist3};
use crate::fit::SegmentFit;

/// (b) from the slots a `--frames K` fit observes: mean error (mm) at every recorded frame of
/// the segment of the body's virtual markers with the residual at the observed slots splined
/// across (complete4d), and of the cubic spline through the observed slots; `None` where the
/// fit places no marker.
///
/// # Errors
/// The segment cannot be resampled.
pub(crate) fn temporal_fills(
    fit: &SegmentFit,
    cap: &Capture,
    model: &BodyModel,
    k: usize,
) -> Result<Option<(f64, f64)>, Error> {
    let (Some(fm), Some(tracks)) = (fitted_markers(fit, cap, model), cap.markers.as_ref()) else {
        return Ok(None);
    };
    let sel = DataSelection {
        markers: true,
        frames: Some(k),
        ..Default::default()
    };
    let slots = resample_segment(cap, &fit.segment, &sel)?;
    let mocap_from_capture = cap.calib.capture_from_mocap.inverse();
    let data = &tracks.data;
    let first = (fm.first_frame - data.first_frame) as usize;
    let frame_times: Vec<f64> = (0..fm.frames).map(|i| tracks.time_s(first + i)).collect();
    let (mut ours, mut spline) = ((0.0, 0usize), (0.0, 0usize));
    for (j, label) in slots.marker_labels.iter().enumerate() {
        let Some(col) = tracks.labels.iter().position(|l| l == label) else {
            continue;
        };
        let Some(fcol) = fm.labels.iter().position(|l| data.index_of(l) == Some(col)) else {
            continue;
        };
        let (mut times, mut obs) = (Vec::new(), Vec::new());
        for (s, row) in slots.markers.iter().enumerate() {
            if let Some(p) = row.as_ref().and_then(|r| r[j]) {
                let q = mocap_from_capture.transform_point(&p.into());
                times.push(fit.segment.start_s + f64::from(slots.times_s[s]));
                obs.push([q.x, q.y, q.z].map(f64::from));
            }
        }
        let residuals: Vec<[f64; 3]> = times
            .iter()
            .zip(&obs)
            .map(|(&t, o)| {
                let v = virtual_at(&fm, fcol, (t - frame_times[0]) * data.rate_hz);
                std::array::from_fn(|c| o[c] - v[c])
            })
            .collect();
        let (Some(r), Some(x)) = (
            spline_through(&times, &residuals, &frame_times),
            spline_through(&times, &obs, &frame_times),
        ) else {
            continue;
        };
        for i in 0..fm.frames {
            let Some(truth) = data.position(first + i, col).map(|p| p.map(f64::from)) else {
                continue;
            };
            let v = virtual_at(&fm, fcol, i as f64);
            let fill = std::array::from_fn(|c| v[c] + r[i][c]);
            ours.0 += dist3(fill, truth) * 1000.0;
            ours.1 += 1;
            spline.0 += dist3(x[i], truth) * 1000.0;
            spline.1 += 1;
        }
    }
    let mean = |(s, n): (f64, usize)| if n > 0 { s / n as f64 } else { f64::NAN };
    Ok(Some((mean(ours), mean(spline))))
}

/// Marker `j` of `fm` at fractional frame `x` (from its first frame), linear between frames.
fn virtual_at(fm: &FittedMarkers, j: usize, x: f64) -> [f64; 3] {
    let n = fm.labels.len();
    let x = x.clamp(0.0, (fm.frames - 1) as f64);
    let i0 = x.floor() as usize;
    let i1 = (i0 + 1).min(fm.frames - 1);
    let u = x - i0 as f64;
    let (a, b) = (fm.positions_m[i0 * n + j], fm.positions_m[i1 * n + j]);
    std::array::from_fn(|c| f64::from(a[c]) + (f64::from(b[c]) - f64::from(a[c])) * u)
}

/// (c) mean errors (mm) of the `held` markers over the test fit's frames: complete4d's fill
/// (the test fit's virtual markers, moved as their body parts' recorded markers say), the
/// rigid-body fill and the Gløersen–Federolf fill, both with the held markers recorded over
/// the frames from `history_start_s` (the calibration cycle) up to the test segment.
pub(crate) fn held_out_fills(
    fit: &SegmentFit,
    cap: &Capture,
    model: &BodyModel,
    held: &[String],
    history_start_s: f64,
) -> Option<[f64; 3]> {
    let fm = fitted_markers(fit, cap, model)?;
    let tracks = cap.markers.as_ref()?;
    let data = &tracks.data;
    let first = (fm.first_frame - data.first_frame) as usize;
    let end = first + fm.frames;
    let start = (0..first)
        .find(|&f| tracks.time_s(f) >= history_start_s - 1e-9)
        .unwrap_or(first);
    let used: Vec<usize> = (0..data.num_points()).filter(|&m| tracks.used[m]).collect();
    let is_held = |m: usize| held.iter().any(|h| data.index_of(h) == Some(m));
    let mut window = Trajectories::empty(end - start, used.len());
    for f in start..end {
        for (c, &m) in used.iter().enumerate() {
            if f >= first && is_held(m) {
                continue;
            }
            if let Some(p) = data.position(f, m) {
                window.set(f - start, c, p.map(f64::from));
            }
        }
    }
    // complete4d: the test fit's frames only (its donor covers them).
    let recorded = window.window(first - start, end - start);
    let mut virt = Trajectories::empty(fm.frames, used.len());
    let mut parts = vec![None; used.len()];
    for (j, label) in fm.labels.iter().enumerate() {
        let Some(c) = data
            .index_of(label)
            .and_then(|m| used.iter().position(|&u| u == m))
        else {
            continue;
        };
        parts[c] = Some(fm.parts[j]);
        for i in 0..fm.frames {
            virt.set(i, c, fm.positions_m[i * fm.labels.len() + j].map(f64::from));
        }
    }
    let ours = fill_from_body(&recorded, &virt, &parts, &BodyFillOptions::default()).filled;
    let rigid = rigid_fill(&window);
    let pca = pca_fill(&window, &PcaOptions::default());
    let mut sums = [(0.0, 0usize); 3];
    for (c, &m) in used.iter().enumerate() {
        if !is_held(m) {
            continue;
        }
        for f in first..end {
            let Some(truth) = data.position(f, m).map(|p| p.map(f64::from)) else {
                continue;
            };
            let fills = [
                ours.get(f - first, c),
                rigid.get(f - start, c),
                pca.get(f - start, c),
            ];
            for (s, p) in sums.iter_mut().zip(fills) {
                if let Some(p) = p {
                    s.0 += dist3(p, truth) * 1000.0;
                    s.1 += 1;
                }
            }
        }
    }
    Some(sums.map(|(s, n)| if n > 0 { s / n as f64 } else { f64::NAN }))
}
