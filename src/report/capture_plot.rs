//! A picture of one frame of a capture from three views (front, side, top): scan points in the
//! colour of their camera, the truth mesh (when the capture has `truth/meshes/`), markers.

use std::path::Path;

use crate::capture::{Capture, CaptureOptions};
use crate::error::{CaptureError, Error};
use crate::io::plot::{Panel, Series, line_charts};
use crate::io::ply::read_ply;

/// Writes the picture of scanner frame `frame`.
///
/// # Errors
/// Unreadable capture, frame out of range, write failures.
pub fn plot_frame(capture: &Path, frame: usize, out: &Path) -> Result<(), Error> {
    let cap = Capture::load(capture, &CaptureOptions::default())?;
    let scans = cap
        .scans
        .as_ref()
        .ok_or_else(|| CaptureError::format(capture, "", "no scans to draw"))?;
    let f = scans
        .frames
        .get(frame)
        .ok_or_else(|| CaptureError::format(capture, "", format!("frame {frame} out of range")))?;
    let ply = scans.dir.join(format!("frame_{:05}.ply", f.index));
    let colors = read_ply(&ply).ok().and_then(|(d, _)| d.colors);
    let mesh = capture.join(format!("truth/meshes/frame_{:05}.ply", f.index));
    let mesh = read_ply(&mesh).ok().map(|(d, _)| d.points);
    let markers: Vec<[f32; 3]> = cap
        .markers
        .as_ref()
        .map(|m| {
            let k = (0..m.data.num_frames)
                .min_by(|a, b| {
                    (m.time_s(*a) - f.time_s)
                        .abs()
                        .total_cmp(&(m.time_s(*b) - f.time_s).abs())
                })
                .unwrap_or(0);
            (0..m.labels.len())
                .filter_map(|j| m.position(k, j))
                .collect()
        })
        .unwrap_or_default();
    let views = [
        ("front (x, z)", 0usize, 2usize),
        ("side (y, z)", 1, 2),
        ("top (x, y)", 0, 1),
    ];
    let mut panels = Vec::new();
    for (title, a, b) in views {
        let mut series = Vec::new();
        if let Some(v) = &mesh {
            series.push(Series {
                name: "truth mesh".into(),
                color: (200, 200, 200),
                points: v
                    .iter()
                    .step_by(3)
                    .map(|p| (p[a] as f64, p[b] as f64))
                    .collect(),
                dots: true,
            });
        }
        // Group points by colour (camera) so each camera gets one series.
        let mut by_color: std::collections::BTreeMap<[u8; 3], Vec<(f64, f64)>> =
            std::collections::BTreeMap::new();
        for (i, p) in f.points.iter().enumerate() {
            let c = colors
                .as_ref()
                .and_then(|c| c.get(i).copied())
                .unwrap_or([30, 90, 200]);
            by_color
                .entry(c)
                .or_default()
                .push((p[a] as f64, p[b] as f64));
        }
        for (c, pts) in by_color {
            series.push(Series {
                name: String::new(),
                color: (c[0], c[1], c[2]),
                points: pts,
                dots: true,
            });
        }
        series.push(Series {
            name: "markers".into(),
            color: (0, 0, 0),
            points: markers.iter().map(|p| (p[a] as f64, p[b] as f64)).collect(),
            dots: true,
        });
        panels.push(Panel {
            title: format!("frame {} at {:.2} s, {title}", f.index, f.time_s),
            x_label: "m".into(),
            y_label: "m".into(),
            series,
            log_y: false,
        });
    }
    line_charts(out, &panels, 3, (460, 460))?;
    Ok(())
}
