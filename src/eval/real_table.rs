//! `eval real`'s tables: per trial (a), (b), (c) as fitted, then complete4d's data-consistent
//! completion beside the fills a lab would use, with the medians over the trials.

use super::real::{RealResult, RealTrial};

/// The results as a table, with the medians over the trials that ran.
pub fn table(rows: &[(RealTrial, Result<RealResult, String>)]) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "{:<40} {:<12} {:>6} {:>6} {:>5} {:>8} {:>5} {:>9} {:>9} {:>8} {:>7} {:>7} {:>7}\n",
        "trial",
        "labels via",
        "labels",
        "used",
        "att.",
        "(a) mm",
        "held",
        "(c) rule",
        "(c) cal.",
        "test mm",
        "(b) 20",
        "(b) 5",
        "time s"
    );
    for (t, r) in rows {
        let _ = match r {
            Ok(r) => writeln!(
                s,
                "{:<40} {:<12} {:>6} {:>6} {:>5} {:>8.1} {:>5} {:>9.1} {:>9.1} {:>8.1} {:>7.1} {:>7.1} {:>7.1}{}",
                t.name(),
                r.marker_set,
                r.labels,
                r.used,
                r.attached,
                r.calibration_residual_mm,
                r.held_out,
                r.held_out_rule_mm,
                r.held_out_calibrated_mm,
                r.test_residual_mm,
                r.temporal_20_mm,
                r.temporal_5_mm,
                r.seconds,
                if r.test_is_other_cycle {
                    ""
                } else {
                    "  (one cycle: tested on it)"
                }
            ),
            Err(e) => writeln!(s, "{:<40} failed: {e}", t.name()),
        };
    }
    let ok: Vec<&RealResult> = rows.iter().filter_map(|(_, r)| r.as_ref().ok()).collect();
    let med = |f: &dyn Fn(&RealResult) -> f64| {
        let v: Vec<f64> = ok.iter().map(|r| f(r)).filter(|x| x.is_finite()).collect();
        crate::math::median(&v).unwrap_or(f64::NAN)
    };
    let _ = writeln!(
        s,
        "median over {} trials: (a) {:.1} mm, (c) rule {:.1} mm, (c) calibrated {:.1} mm, (b) 20 slots {:.1} mm, 5 slots {:.1} mm",
        ok.len(),
        med(&|r| r.calibration_residual_mm),
        med(&|r| r.held_out_rule_mm),
        med(&|r| r.held_out_calibrated_mm),
        med(&|r| r.temporal_20_mm),
        med(&|r| r.temporal_5_mm)
    );
    s.push_str(&fills_table(&ok));
    s
}

/// The data-consistent completion beside the fills a lab would use, per trial, and the medians
/// of the per-trial ratios.
fn fills_table(ok: &[&RealResult]) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "\n{:<40} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        "observed kept", "(b)20 ours", "spline", "(b)5 ours", "spline", "(c) ours", "rigid", "G-F"
    );
    for r in ok {
        let _ = writeln!(
            s,
            "{:<40} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            r.file,
            r.temporal_20_fill_mm,
            r.temporal_20_spline_mm,
            r.temporal_5_fill_mm,
            r.temporal_5_spline_mm,
            r.held_out_fill_mm,
            r.held_out_rigid_mm,
            r.held_out_gf_mm
        );
    }
    let ratio = |f: &dyn Fn(&RealResult) -> f64| {
        let v: Vec<f64> = ok.iter().map(|r| f(r)).filter(|x| x.is_finite()).collect();
        crate::math::median(&v).unwrap_or(f64::NAN)
    };
    let _ = writeln!(
        s,
        "median of per-trial ratios: (b)20 ours/spline {:.2}, (b)5 ours/spline {:.2}, (c) ours/rigid {:.2}, (c) ours/G-F {:.2}; (b)20 as fitted/spline {:.2}, (b)5 {:.2}, (c) {:.2}",
        ratio(&|r| r.temporal_20_fill_mm / r.temporal_20_spline_mm),
        ratio(&|r| r.temporal_5_fill_mm / r.temporal_5_spline_mm),
        ratio(&|r| r.held_out_fill_mm / r.held_out_rigid_mm),
        ratio(&|r| r.held_out_fill_mm / r.held_out_gf_mm),
        ratio(&|r| r.temporal_20_mm / r.temporal_20_spline_mm),
        ratio(&|r| r.temporal_5_mm / r.temporal_5_spline_mm),
        ratio(&|r| r.held_out_calibrated_mm / r.held_out_rigid_mm),
    );
    s
}
