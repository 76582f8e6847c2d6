//! The human summary of [`Inspection`], as `complete4d inspect` prints it.

use std::fmt::Write as _;

use crate::report::inspect::{Inspection, MarkerSummary, ScanSummary};
use crate::warnings::Warning;

fn fmt_markers(out: &mut String, m: &MarkerSummary) {
    let _ = writeln!(out, "markers  {}", m.file);
    let who = [m.vendor.clone(), m.software.clone()]
        .into_iter()
        .flatten()
        .collect::<Vec<_>>()
        .join(" / ");
    if !who.is_empty() {
        let _ = writeln!(out, "  written by   {who}");
    }
    let _ = writeln!(out, "  encoding     {}, units {}", m.encoding, m.units);
    let _ = writeln!(
        out,
        "  points       {} ({} markers, {} unlabelled, {} model outputs)",
        m.count, m.markers, m.unlabelled, m.model_outputs
    );
    let _ = writeln!(
        out,
        "  frames       {} at {} Hz from frame {} ({:.3} s)",
        m.frames, m.rate_hz, m.first_frame, m.duration_s
    );
    let _ = writeln!(
        out,
        "  missing      {:.1} % of samples",
        100.0 * m.missing_fraction
    );
    let mut worst: Vec<(&String, &f64)> = m
        .missing_by_label
        .iter()
        .filter(|(_, v)| **v > 0.0)
        .collect();
    worst.sort_by(|a, b| b.1.total_cmp(a.1).then(a.0.cmp(b.0)));
    if !worst.is_empty() {
        let list: Vec<String> = worst
            .iter()
            .take(8)
            .map(|(l, v)| format!("{l} {:.0}%", 100.0 * **v))
            .collect();
        let _ = writeln!(out, "  most missing {}", list.join(", "));
    }
    let _ = writeln!(out, "  labels       {}", m.labels.join(" "));
}

fn fmt_scans(out: &mut String, s: &ScanSummary) {
    let _ = writeln!(out, "scans    {}", s.folder);
    if !s.views.is_empty() {
        let _ = writeln!(
            out,
            "  views        {} ({})",
            s.views.len(),
            s.views.join(", ")
        );
    }
    let _ = writeln!(
        out,
        "  frames       {} (indices {}-{}) at {} Hz, {:.3} s from {:.3} s",
        s.frames, s.index_range[0], s.index_range[1], s.rate_hz, s.duration_s, s.time_range_s[0]
    );
    let p = &s.points_per_frame;
    let _ = writeln!(
        out,
        "  points/frame min {} / median {} / max {}",
        p.min, p.median, p.max
    );
    if let Some(b) = s.bbox_m {
        let _ = writeln!(
            out,
            "  bounding box [{:.3}, {:.3}, {:.3}] – [{:.3}, {:.3}, {:.3}] m",
            b.min[0], b.min[1], b.min[2], b.max[0], b.max[1], b.max[2]
        );
    }
}

fn fmt_warnings(out: &mut String, w: &[Warning]) {
    if w.is_empty() {
        let _ = writeln!(out, "no warnings");
    } else {
        let _ = writeln!(out, "{} warnings:", w.len());
        for x in w {
            let _ = writeln!(out, "  - {}: {}", x.source, x.message);
        }
    }
}

impl Inspection {
    /// A human-readable summary.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        match self {
            Inspection::Capture {
                summary: c,
                warnings,
            } => {
                let _ = writeln!(out, "capture  {}", c.capture);
                let _ = match c.scanner_rate_hz {
                    Some(r) => writeln!(out, "  calibration  {} (scanner {r} Hz)", c.calibration),
                    None => writeln!(out, "  calibration  {} (no scanner)", c.calibration),
                };
                if let Some(s) = &c.scans {
                    fmt_scans(&mut out, s);
                }
                if let Some(m) = &c.markers {
                    fmt_markers(&mut out, m);
                    let _ = writeln!(out, "  used by rig  {} markers", c.markers_used.len());
                }
                match c.overlap_s {
                    Some([a, b]) => {
                        let _ = writeln!(out, "data span    {a:.3} – {b:.3} s (capture clock)");
                    }
                    None => {
                        let _ =
                            writeln!(out, "data span    none (scans and markers do not overlap)");
                    }
                }
                for s in &c.segments {
                    let _ = writeln!(
                        out,
                        "segment      {} {:.3} – {:.3} s",
                        s.name, s.start_s, s.end_s
                    );
                }
                if let Some(p) = &c.plan {
                    fmt_plan(&mut out, p);
                }
                fmt_warnings(&mut out, warnings);
            }
            Inspection::Markers {
                summary,
                plan,
                label_map,
                warnings,
            } => {
                fmt_markers(&mut out, summary);
                if !label_map.is_empty() {
                    let _ = writeln!(
                        out,
                        "  labels → body (marker set, landmark dictionary, or attached by the fit)"
                    );
                    for (l, how) in label_map {
                        let _ = writeln!(out, "    {l:<14} {how}");
                    }
                }
                if let Some(p) = plan {
                    fmt_plan(&mut out, p);
                }
                fmt_warnings(&mut out, warnings);
            }
            Inspection::Bvh { summary, warnings } => {
                out.push_str(&summary.to_text());
                fmt_warnings(&mut out, warnings);
            }
            Inspection::Scans { summary, warnings } => {
                fmt_scans(&mut out, summary);
                fmt_warnings(&mut out, warnings);
            }
            Inspection::Ply {
                summary: p,
                warnings,
            } => {
                let _ = writeln!(out, "ply      {} ({})", p.file, p.format);
                let _ = writeln!(
                    out,
                    "  points {}  faces {}  attributes [{}]",
                    p.points,
                    p.faces,
                    p.attributes.join(", ")
                );
                if let Some(b) = p.bbox {
                    let _ = writeln!(
                        out,
                        "  bounding box [{:.3}, {:.3}, {:.3}] – [{:.3}, {:.3}, {:.3}]",
                        b.min[0], b.min[1], b.min[2], b.max[0], b.max[1], b.max[2]
                    );
                }
                if !p.skipped.is_empty() {
                    let _ = writeln!(out, "  skipped {}", p.skipped.join(", "));
                }
                fmt_warnings(&mut out, warnings);
            }
        }
        out
    }
}

/// The segments `fit` would use without segments.toml, and why.
fn fmt_plan(out: &mut String, p: &crate::capture::cycles::SegmentPlan) {
    use crate::capture::cycles::SegmentKind;
    use crate::capture::events::{EventKind, EventSource};
    let source = match &p.source {
        Some(EventSource::C3dEvents) => "the C3D EVENT group".to_string(),
        Some(EventSource::Markers { heel, toe, pelvis }) => {
            let l = |x: &Option<String>| x.clone().unwrap_or_else(|| "-".into());
            format!(
                "the markers (heel {}/{}, toe {}/{}, pelvis {})",
                l(&heel[0]),
                l(&heel[1]),
                l(&toe[0]),
                l(&toe[1]),
                if pelvis.is_empty() {
                    "all markers".into()
                } else {
                    pelvis.join(" ")
                }
            )
        }
        Some(EventSource::Scans { floor_m }) => {
            format!("the scans (feet: points within 12 cm of the floor at {floor_m:.3} m)")
        }
        None => "none".to_string(),
    };
    let strikes = p
        .events
        .iter()
        .filter(|e| e.kind == EventKind::FootStrike)
        .count();
    let _ = writeln!(
        out,
        "trial plan   {} segments over {:.3} – {:.3} s; {} foot strikes, {} foot offs from {source}",
        p.segments.len(),
        p.range_s[0],
        p.range_s[1],
        strikes,
        p.events.len() - strikes
    );
    for n in &p.notes {
        let _ = writeln!(out, "  note       {n}");
    }
    for l in &p.left_out {
        let _ = writeln!(
            out,
            "  left out   {:.3} – {:.3} s: {}",
            l.range_s[0], l.range_s[1], l.reason
        );
    }
    for s in &p.segments {
        let why = match &s.kind {
            SegmentKind::Cycle { foot, strikes } => format!(
                "gait cycle, {foot:?} foot strikes at {:.3} and {:.3} s",
                strikes[0], strikes[1]
            )
            .to_lowercase(),
            SegmentKind::Other => "not gait (no cycle covers it)".to_string(),
        };
        let _ = writeln!(
            out,
            "  segment    {} {:.3} – {:.3} s  {why}",
            s.segment.name, s.segment.start_s, s.segment.end_s
        );
    }
}
