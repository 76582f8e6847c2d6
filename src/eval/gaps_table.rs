//! `eval gaps`'s table: per trial and gap length each fill's mean error, and the medians over the
//! trials.

use super::gaps::{GapsResult, LengthResult, MethodResult};
use super::real::RealTrial;

/// The results as a table: mean error per fill (mm), coverage where a fill left gaps open, the
/// ratio to the best conventional fill, and per gap length the medians over the trials.
pub fn table(rows: &[(RealTrial, Result<GapsResult, String>)]) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "{:<40} {:>6} {:>5} {:>11} {:>9} {:>9} {:>9} {:>7} {:>9} {:>8}\n",
        "trial",
        "gap s",
        "gaps",
        "complete4d",
        "spline",
        "G-F",
        "rigid",
        "ratio",
        "step p95",
        "ours s"
    );
    let cell = |r: &MethodResult| {
        if r.filled < r.samples {
            format!("{:.1}*", r.mean_mm)
        } else {
            format!("{:.1}", r.mean_mm)
        }
    };
    for (t, r) in rows {
        match r {
            Ok(r) => {
                for l in &r.lengths {
                    let m = &l.methods;
                    if let Some(why) = &l.skipped {
                        let _ = writeln!(s, "{:<40} {:>6.2} skipped: {why}", t.name(), l.length_s);
                        continue;
                    }
                    let _ = writeln!(
                        s,
                        "{:<40} {:>6.2} {:>5} {:>11} {:>9} {:>9} {:>9} {:>7.2} {:>9.2} {:>8.1}",
                        t.name(),
                        l.length_s,
                        l.gaps,
                        cell(&m[0]),
                        cell(&m[1]),
                        cell(&m[2]),
                        cell(&m[3]),
                        l.ratio_to_best,
                        m[0].step_excess_p95_mm,
                        m[0].seconds
                    );
                }
            }
            Err(e) => {
                let _ = writeln!(s, "{:<40} failed: {e}", t.name());
            }
        }
    }
    let ok: Vec<&GapsResult> = rows.iter().filter_map(|(_, r)| r.as_ref().ok()).collect();
    let mut lengths: Vec<f64> = ok
        .iter()
        .flat_map(|r| r.lengths.iter().map(|l| l.length_s))
        .collect();
    lengths.sort_by(f64::total_cmp);
    lengths.dedup();
    let _ = writeln!(
        s,
        "medians over trials (* = some gap samples left open; mean over those filled):"
    );
    for len in lengths {
        let of: Vec<&LengthResult> = ok
            .iter()
            .flat_map(|r| {
                r.lengths
                    .iter()
                    .filter(move |l| l.length_s == len && l.skipped.is_none())
            })
            .collect();
        let med = |f: &dyn Fn(&LengthResult) -> f64| {
            let v: Vec<f64> = of.iter().map(|l| f(l)).filter(|x| x.is_finite()).collect();
            crate::math::median(&v).unwrap_or(f64::NAN)
        };
        let _ = writeln!(
            s,
            "  {len:.2} s over {} trials: complete4d {:.1} mm, spline {:.1}, G-F {:.1}, rigid {:.1}; ratio to the best {:.2}; step p95 {:.2} mm",
            of.len(),
            med(&|l| l.methods[0].mean_mm),
            med(&|l| l.methods[1].mean_mm),
            med(&|l| l.methods[2].mean_mm),
            med(&|l| l.methods[3].mean_mm),
            med(&|l| l.ratio_to_best),
            med(&|l| l.methods[0].step_excess_p95_mm),
        );
        let names: Vec<&str> = of.first().map_or(Vec::new(), |l| {
            l.variants.iter().map(|v| v.method).collect()
        });
        let parts: Vec<String> = names
            .iter()
            .enumerate()
            .map(|(i, n)| {
                format!(
                    "{n} {:.1}",
                    med(&|l| l.variants.get(i).map_or(f64::NAN, |v| v.mean_mm))
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "         variants of complete4d (same fits): {}",
            parts.join(", ")
        );
    }
    s
}
