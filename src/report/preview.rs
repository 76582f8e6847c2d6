//! `trial/preview.png`: a filmstrip of the completed motion to look at first. Every Nth frame of
//! the stitched trial in the capture's two vertical axis planes (x–up and y–up): the mesh in
//! grey, the frame's scan points and markers over it coloured by their distance to the mesh
//! (green < 10 mm, yellow < 25 mm, orange < 50 mm, red beyond; markers sit 1–2 cm off the skin),
//! so one sees at a glance where and when the fit is off.

use std::path::Path;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::error::WriteError;
use crate::io::plot::{Panel, Series, line_charts};

/// One frame to draw.
#[derive(Debug, Clone)]
pub struct PreviewFrame {
    /// Frame index.
    pub index: i64,
    /// Capture time (s).
    pub time_s: f64,
    /// Mesh vertices (capture frame, m).
    pub mesh: Vec<[f32; 3]>,
    /// The frame's scan points.
    pub scan: Vec<[f32; 3]>,
    /// The frame's observed markers.
    pub markers: Vec<[f32; 3]>,
}

const BINS: [(f32, (u8, u8, u8), &str); 4] = [
    (0.010, (30, 160, 60), "< 10 mm"),
    (0.025, (220, 190, 20), "< 25 mm"),
    (0.050, (240, 120, 20), "< 50 mm"),
    (f32::INFINITY, (210, 30, 30), ">= 50 mm"),
];

/// Writes the filmstrip of `frames` (drawn in order) with `up` the capture's up axis index.
///
/// # Errors
/// [`WriteError`].
pub fn write_preview(path: &Path, frames: &[PreviewFrame], up: usize) -> Result<(), WriteError> {
    let horizontal: Vec<usize> = (0..3).filter(|&a| a != up).collect();
    let name = |a: usize| ["x", "y", "z"][a];
    let views = [
        (
            format!("{}-{}", name(horizontal[0]), name(up)),
            horizontal[0],
        ),
        (
            format!("{}-{}", name(horizontal[1]), name(up)),
            horizontal[1],
        ),
    ];
    let mut panels = Vec::new();
    for (view, a) in views {
        // One scale for every frame of a view: the frame's own centre, the largest extent.
        let half = frames
            .iter()
            .map(|f| {
                let (lo, hi) = extent(&f.mesh, a, up);
                ((hi.0 - lo.0).max(hi.1 - lo.1)) / 2.0 + 0.1
            })
            .fold(0.5f64, f64::max);
        for f in frames {
            let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&f.mesh).ok();
            let dist = |p: &[f32; 3]| -> f32 {
                tree.as_ref().map_or(f32::INFINITY, |t| {
                    t.query(p)
                        .nearest_one::<SquaredEuclidean<f32>>()
                        .execute()
                        .distance
                        .sqrt()
                })
            };
            let (lo, hi) = extent(&f.mesh, a, up);
            let c = ((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0);
            let mut series = vec![
                // Two white corner dots fix an equal-aspect square view.
                Series {
                    name: String::new(),
                    color: (255, 255, 255),
                    points: vec![(c.0 - half, c.1 - half), (c.0 + half, c.1 + half)],
                    dots: true,
                },
                Series {
                    name: String::new(),
                    color: (205, 205, 205),
                    points: f
                        .mesh
                        .iter()
                        .step_by(4)
                        .map(|p| (p[a] as f64, p[up] as f64))
                        .collect(),
                    dots: true,
                },
            ];
            let legend = panels.is_empty();
            for (what, pts) in [("scan", &f.scan), ("markers", &f.markers)] {
                let mut by_bin: Vec<Vec<(f64, f64)>> = vec![Vec::new(); BINS.len()];
                for p in pts.iter() {
                    let d = dist(p);
                    let b = BINS.iter().position(|(lim, _, _)| d < *lim).unwrap_or(3);
                    by_bin[b].push((p[a] as f64, p[up] as f64));
                }
                for (b, pts) in by_bin.into_iter().enumerate() {
                    if pts.is_empty() {
                        continue;
                    }
                    series.push(Series {
                        name: if legend {
                            format!("{what} {}", BINS[b].2)
                        } else {
                            String::new()
                        },
                        color: BINS[b].1,
                        points: pts,
                        dots: true,
                    });
                }
            }
            panels.push(Panel {
                title: format!("{view}: frame {} ({:.2} s)", f.index, f.time_s),
                x_label: "m".into(),
                y_label: "m".into(),
                series,
                log_y: false,
            });
        }
    }
    line_charts(path, &panels, frames.len().max(1), (300, 340))
}

fn extent(p: &[[f32; 3]], a: usize, b: usize) -> ((f64, f64), (f64, f64)) {
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for q in p {
        lo = (lo.0.min(q[a] as f64), lo.1.min(q[b] as f64));
        hi = (hi.0.max(q[a] as f64), hi.1.max(q[b] as f64));
    }
    if lo.0 > hi.0 {
        return ((0.0, 0.0), (1.0, 1.0));
    }
    (lo, hi)
}
