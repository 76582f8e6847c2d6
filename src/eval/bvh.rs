//! `eval bvh`: how a set of BVH files imports — convention, units, clock, and whether the speed
//! (in leg lengths per second) and the stance-foot travel survive the retargeting — one row per
//! file, failures included.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::report::inspect_bvh::BvhSummary;

/// One file's row: its summary and doubts, or why it failed.
pub type BvhRow = (PathBuf, Result<(BvhSummary, Vec<String>), String>);

/// The table.
pub fn table(rows: &[BvhRow]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<42} {:<24} {:>4} {:>9} {:>6} {:>6} {:>7} {:>6} {:>13} {:>13} {:>11} {:>5}",
        "file",
        "convention",
        "ref",
        "unit_m",
        "rate",
        "stride",
        "frames",
        "cycles",
        "speed legs/s",
        "stance mm",
        "lowest std",
        "made"
    );
    let _ = writeln!(
        out,
        "{:<42} {:<24} {:>4} {:>9} {:>6} {:>6} {:>7} {:>6} {:>13} {:>13} {:>11} {:>5}",
        "", "", "", "", "Hz", "s", "", "", "src → out", "src → out", "mm → clean", "up"
    );
    let mut failed = 0;
    let mut doubted = 0;
    for (path, r) in rows {
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        match r {
            Ok((s, doubts)) => {
                let c = &s.check;
                let made = s.mapping.iter().filter(|m| m.made_up).count();
                let _ = writeln!(
                    out,
                    "{:<42} {:<24} {:>4} {:>9.6} {:>6.1} {:>6} {:>7} {:>6} {:>6.2}→{:<6.2} {:>6.0}→{:<6.0} {:>5.1}→{:<5.1} {:>5}{}",
                    name,
                    s.convention,
                    if s.reference_pose == "rest pose" {
                        "rest"
                    } else {
                        "fr"
                    },
                    s.unit_m,
                    c.rate_hz,
                    c.stride_s.map_or("-".to_string(), |v| format!("{v:.2}")),
                    c.frames,
                    c.cycles,
                    c.source_speed_legs_s,
                    c.speed_legs_s,
                    c.source_skate_mm,
                    c.skate_mm,
                    c.lowest_std_mm,
                    c.cleaned_lowest_std_mm,
                    made,
                    if doubts.is_empty() { "" } else { "  (!)" }
                );
                doubted += usize::from(!doubts.is_empty());
            }
            Err(e) => {
                failed += 1;
                let _ = writeln!(out, "{name:<42} FAILED: {e}");
            }
        }
    }
    let _ = writeln!(
        out,
        "{} files: {} imported, {} failed, {} with notes or doubts (below)",
        rows.len(),
        rows.len() - failed,
        failed,
        doubted
    );
    for (path, r) in rows {
        if let Ok((_, doubts)) = r {
            for d in doubts {
                let _ = writeln!(out, "  (!) {}: {d}", path.display());
            }
        }
    }
    out
}
