//! The `eval completion` tables: Table-1-style cells (means over segments), the wall-time split
//! and per stage, and the captures whose error is over twice their cell's median, with the
//! fitted heading against the truth's, which tells a fit turned the wrong way from one whose pose
//! or timing is wrong.

use std::collections::BTreeMap;

use crate::eval::completion::{CellResult, Config};

/// The Table-1-style summary (means over segments).
pub fn table(results: &[CellResult]) -> String {
    use std::fmt::Write as _;
    let mut by: BTreeMap<Config, Vec<&CellResult>> = BTreeMap::new();
    for r in results {
        by.entry(r.config).or_default().push(r);
    }
    let segments = results
        .iter()
        .map(|r| r.segment)
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let mean = |v: &[&CellResult], f: &dyn Fn(&CellResult) -> f64| {
        v.iter().map(|r| f(r)).sum::<f64>() / v.len().max(1) as f64
    };
    let mut s = format!(
        "completion error over {segments} simulated test segments (mm, mean over segments); cells: with markers / without\n"
    );
    for (title, f) in [
        (
            "per-vertex error",
            &(|r: &CellResult| r.vertex_mm) as &dyn Fn(&CellResult) -> f64,
        ),
        (
            "per-vertex error at the slots with data",
            &|r: &CellResult| r.observed_vertex_mm,
        ),
        ("Chamfer distance", &|r: &CellResult| r.chamfer_mm),
        ("fit wall time (s)", &|r: &CellResult| r.seconds),
    ] {
        let _ = writeln!(s, "\n{title}");
        let _ = writeln!(
            s,
            "{:>10} {:>17} {:>17} {:>17}",
            "points \\ frames", 5, 20, 100
        );
        for points in [0usize, 50, 1000, 10_000] {
            let mut row = format!("{points:>15}");
            for frames in [5usize, 20, 100] {
                let cell = |markers: bool| {
                    by.get(&Config {
                        points,
                        frames,
                        markers,
                    })
                    .map_or("—".to_string(), |v| format!("{:.1}", mean(v, f)))
                };
                let _ = write!(row, " {:>17}", format!("{} / {}", cell(true), cell(false)));
            }
            let _ = writeln!(s, "{row}");
        }
    }
    let _ = writeln!(
        s,
        "\nfit wall time split (s, mean over segments)\n{:>6} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>12}",
        "points", "frames", "markers", "total", "decoder", "body", "dense", "load+L-BFGS"
    );
    for (c, v) in &by {
        let total = mean(v, &|r| r.seconds);
        let decoder = mean(v, &|r| r.decoder_s);
        let body = mean(v, &|r| r.body_s);
        let dense = mean(v, &|r| r.dense_s);
        let _ = writeln!(
            s,
            "{:>6} {:>6} {:>8} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>12.2}",
            c.points,
            c.frames,
            if c.markers { "yes" } else { "no" },
            total,
            decoder,
            body,
            dense,
            total - decoder - body - dense
        );
    }
    let _ = writeln!(
        s,
        "\nfit wall time per stage (s, mean over segments; a first stage's starts summed)"
    );
    for (c, v) in &by {
        let mut names: Vec<String> = Vec::new();
        for r in v.iter() {
            for (n, _) in &r.stage_s {
                if !names.contains(n) {
                    names.push(n.clone());
                }
            }
        }
        let parts: Vec<String> = names
            .iter()
            .map(|n| {
                let t = mean(v, &|r| {
                    r.stage_s
                        .iter()
                        .find(|(m, _)| m == n)
                        .map_or(0.0, |(_, t)| *t)
                });
                format!("{n} {t:.2}")
            })
            .collect();
        let _ = writeln!(
            s,
            "{:>6} {:>6} {:>8}  {}",
            c.points,
            c.frames,
            if c.markers { "yes" } else { "no" },
            parts.join(", ")
        );
    }
    s
}

/// A fit turned more than this about the vertical from the truth is listed by [`outliers`]
/// (degrees): it faces backwards or sideways.
pub const TURNED_DEG: f64 = 90.0;

/// The captures whose per-vertex error is over twice their cell's median (cells of at least 3
/// captures), or that are fitted turned more than [`TURNED_DEG`] from the truth whatever the
/// median (when half a cell is turned round, the median is too), with the heading error: one
/// line each, or a line saying there are none.
pub fn outliers(results: &[CellResult]) -> String {
    use std::fmt::Write as _;
    let mut by: BTreeMap<Config, Vec<&CellResult>> = BTreeMap::new();
    for r in results {
        by.entry(r.config).or_default().push(r);
    }
    let mut s = format!(
        "\ncaptures over twice their cell's median per-vertex error or turned over {TURNED_DEG:.0}° (heading: the fit's turn from the truth)\n",
    );
    let mut any = false;
    for (c, v) in &by {
        if v.len() < 3 {
            continue;
        }
        let mut e: Vec<f64> = v.iter().map(|r| r.vertex_mm).collect();
        e.sort_by(f64::total_cmp);
        let median = e[e.len() / 2];
        for r in v
            .iter()
            .filter(|r| r.vertex_mm > 2.0 * median || r.heading_deg > TURNED_DEG)
        {
            any = true;
            let _ = writeln!(
                s,
                "{:>6} {:>6} {:>8}  segment {:>5}: {:.1} mm (median {:.1}), heading {:.0}°",
                c.points,
                c.frames,
                if c.markers { "yes" } else { "no" },
                r.segment,
                r.vertex_mm,
                median,
                r.heading_deg
            );
        }
    }
    if !any {
        s.push_str("  none\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(segment: usize, vertex_mm: f64, heading_deg: f64) -> CellResult {
        CellResult {
            config: Config {
                points: 10_000,
                frames: 100,
                markers: false,
            },
            segment,
            vertex_mm,
            observed_vertex_mm: vertex_mm,
            chamfer_mm: 0.0,
            seconds: 0.0,
            dense_s: 0.0,
            decoder_s: 0.0,
            body_s: 0.0,
            stage_s: Vec::new(),
            heading_deg,
        }
    }

    #[test]
    fn outliers_list_captures_over_twice_the_median_and_turned_ones() {
        // Half the cell turned round: the median is one of them, so only the heading flags them.
        let r = [
            result(37, 10.0, 0.2),
            result(42, 7.1, 0.2),
            result(64, 343.8, 177.6),
            result(68, 265.6, 155.2),
        ];
        let s = outliers(&r);
        assert!(
            s.contains("segment    64") && s.contains("segment    68"),
            "{s}"
        );
        assert!(!s.contains("segment    37") && !s.contains("none"), "{s}");
        let s = outliers(&[
            result(1, 10.0, 1.0),
            result(2, 11.0, 2.0),
            result(3, 30.0, 3.0),
        ]);
        assert!(
            s.contains("segment     3") && !s.contains("segment     1"),
            "{s}"
        );
        let s = outliers(&[
            result(1, 10.0, 1.0),
            result(2, 11.0, 2.0),
            result(3, 12.0, 3.0),
        ]);
        assert!(s.contains("none"), "{s}");
    }
}
