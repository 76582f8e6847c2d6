//! `dataset stats`: counts by type and split, duration and speed histograms, stance-foot skating.

use crate::motion::dataset::Dataset;

/// `dataset stats`: counts by type and split, duration and speed histograms, skating figures.
pub fn stats_text(d: &Dataset) -> String {
    use std::collections::BTreeMap;
    use std::fmt::Write as _;
    let mut s = String::new();
    let (train, test) = (d.split(false).len(), d.split(true).len());
    let _ = writeln!(s, "{} segments: {train} train, {test} test", d.len());
    let mut by: BTreeMap<String, (usize, usize, Vec<f64>, Vec<f64>)> = BTreeMap::new();
    for m in &d.meta {
        let real = m.is_real();
        let key = if real && m.subject > 0 {
            format!("{} (real, CMU subject {:02})", m.motion_type, m.subject)
        } else if real {
            format!("{} ({})", m.motion_type, m.source)
        } else {
            m.motion_type.clone()
        };
        let all = if real {
            "= all real"
        } else {
            "= all generated"
        };
        for k in [key, all.to_string()] {
            let e = by.entry(k).or_default();
            if m.test {
                e.1 += 1;
            } else {
                e.0 += 1;
            }
            e.2.push(m.skate_mm as f64);
            e.3.push(m.skate_5mm as f64);
        }
    }
    let _ = writeln!(
        s,
        "stance-foot skating, mm per cycle per foot (median / p95), contact band 15 mm and 5 mm"
    );
    let _ = writeln!(
        s,
        "{:<34} {:>6} {:>6} {:>16} {:>16}",
        "type", "train", "test", "skate 15mm", "skate 5mm"
    );
    let fig = |v: &[f64]| {
        if v.iter().any(|x| x.is_nan()) {
            return "—".to_string();
        }
        format!(
            "{:.1} / {:.1}",
            crate::math::median(v).unwrap_or(0.0),
            crate::math::quantile(v, 0.95).unwrap_or(0.0)
        )
    };
    for (k, (tr, te, sk, sk5)) in &by {
        let _ = writeln!(
            s,
            "{k:<34} {tr:>6} {te:>6} {:>16} {:>16}",
            fig(sk),
            fig(sk5)
        );
    }
    let hist = |vals: Vec<f32>, lo: f32, hi: f32, bins: usize, unit: &str| {
        let mut h = vec![0usize; bins];
        for v in &vals {
            let b = (((v - lo) / (hi - lo)) * bins as f32)
                .floor()
                .clamp(0.0, bins as f32 - 1.0) as usize;
            h[b] += 1;
        }
        let max = h.iter().copied().max().unwrap_or(1).max(1);
        let mut out = String::new();
        for (i, c) in h.iter().enumerate() {
            let a = lo + (hi - lo) * i as f32 / bins as f32;
            let _ = writeln!(out, "  {a:5.2}{unit} {c:>6} {}", "#".repeat(c * 50 / max));
        }
        out
    };
    let _ = writeln!(s, "duration (s):");
    s.push_str(&hist(
        d.meta.iter().map(|m| m.duration_s).collect(),
        0.0,
        3.0,
        12,
        "s",
    ));
    let _ = writeln!(s, "speed (m/s):");
    s.push_str(&hist(
        d.meta.iter().map(|m| m.speed_m_s).collect(),
        0.0,
        4.5,
        9,
        " ",
    ));
    s
}
