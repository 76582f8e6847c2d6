//! PNG line charts (plotters, bitmap backend, the bundled DejaVu Sans font), written atomically.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use crate::error::WriteError;
use crate::io::atomic::temp_path;

/// One curve.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry (empty: no legend entry).
    pub name: String,
    /// RGB colour.
    pub color: (u8, u8, u8),
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Draw with markers instead of a line.
    pub dots: bool,
}

/// One chart in a row of charts.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Title.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
    /// Logarithmic y axis.
    pub log_y: bool,
}

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

fn range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let pts = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        if panel.log_y && y <= 0.0 {
            continue;
        }
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-12 {
        y1 = y0 + 1.0;
    }
    let pad = if panel.log_y { 0.0 } else { 0.05 * (y1 - y0) };
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// A tick label that fits the axis: powers of ten for large or small magnitudes (`1e7`), else
/// at most three decimals without trailing zeros.
fn short_number(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e4).contains(&a) {
        return format!("{v:.0e}");
    }
    let t = format!("{v:.3}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" { "0".into() } else { t.to_string() }
}

/// Draws panels side by side (`columns` per row) into a PNG.
///
/// # Errors
/// [`WriteError`] when drawing or writing fails.
pub fn line_charts(
    path: &Path,
    panels: &[Panel],
    columns: usize,
    panel_size: (u32, u32),
) -> Result<(), WriteError> {
    register_font();
    let werr = |m: String| WriteError {
        path: path.to_path_buf(),
        source: std::io::Error::other(m),
    };
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|source| WriteError {
            path: path.to_path_buf(),
            source,
        })?;
    }
    let cols = columns.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let size = (panel_size.0 * cols as u32, panel_size.1 * rows as u32);
    let tmp = temp_path(path).with_extension("partial.png");
    let result = (|| -> Result<(), String> {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas) {
            let ((x0, x1), (y0, y1)) = range(panel);
            let mut builder = ChartBuilder::on(&area);
            builder
                .caption(&panel.title, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(64);
            macro_rules! draw {
                ($chart:expr) => {{
                    let mut chart = $chart;
                    chart
                        .configure_mesh()
                        .x_desc(panel.x_label.as_str())
                        .y_desc(panel.y_label.as_str())
                        .y_label_formatter(&|v: &f64| short_number(*v))
                        .label_style(("sans-serif", 12))
                        .draw()
                        .map_err(|e| e.to_string())?;
                    let mut any_legend = false;
                    for s in &panel.series {
                        let c = RGBColor(s.color.0, s.color.1, s.color.2);
                        let pts: Vec<(f64, f64)> = s
                            .points
                            .iter()
                            .copied()
                            .filter(|p| {
                                p.0.is_finite() && p.1.is_finite() && (!panel.log_y || p.1 > 0.0)
                            })
                            .collect();
                        if s.dots {
                            let anno = chart
                                .draw_series(pts.iter().map(|p| Circle::new(*p, 2, c.filled())))
                                .map_err(|e| e.to_string())?;
                            if !s.name.is_empty() {
                                any_legend = true;
                                anno.label(s.name.as_str())
                                    .legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
                            }
                        } else {
                            let anno = chart
                                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                                .map_err(|e| e.to_string())?;
                            if !s.name.is_empty() {
                                any_legend = true;
                                anno.label(s.name.as_str()).legend(move |(x, y)| {
                                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                                });
                            }
                        }
                    }
                    if any_legend {
                        chart
                            .configure_series_labels()
                            .background_style(WHITE.mix(0.8))
                            .border_style(BLACK)
                            .label_font(("sans-serif", 11))
                            .draw()
                            .map_err(|e| e.to_string())?;
                    }
                }};
            }
            if panel.log_y {
                draw!(
                    builder
                        .build_cartesian_2d(x0..x1, (y0.max(1e-9)..y1).log_scale())
                        .map_err(|e| e.to_string())?
                );
            } else {
                draw!(
                    builder
                        .build_cartesian_2d(x0..x1, y0..y1)
                        .map_err(|e| e.to_string())?
                );
            }
        }
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    })();
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|source| WriteError {
            path: path.to_path_buf(),
            source,
        }),
        Err(m) => {
            let _ = std::fs::remove_file(&tmp);
            Err(werr(m))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::short_number;

    #[test]
    fn tick_labels_stay_short() {
        assert_eq!(short_number(1e7), "1e7");
        assert_eq!(short_number(0.001), "1e-3");
        assert_eq!(short_number(12.5), "12.5");
        assert_eq!(short_number(100.0), "100");
        assert_eq!(short_number(-0.0), "0");
    }
}
