//! The `EVENT` parameter group: events marked in the capture software (Vicon writes `Foot Strike`
//! and `Foot Off` with a `Left`/`Right` context; others write `LHS`, `RTO`, …).
//!
//! `EVENT:TIMES` holds `[minutes, seconds]` per event; the time is on the C3D clock, where sample
//! `k` of the file is at `(first_frame − 1 + k) / rate`.

use serde::Serialize;

use super::Processor;
use super::params::Params;
use crate::warnings::Warnings;

/// One event as stored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct C3dEvent {
    /// `EVENT:CONTEXTS` entry (`Left`, `Right`, `General`; empty when absent).
    pub context: String,
    /// `EVENT:LABELS` entry (`Foot Strike`, `Foot Off`, `LHS`, …).
    pub label: String,
    /// Time on the C3D clock (s).
    pub time_s: f64,
}

/// Reads `EVENT:TIMES`, `LABELS` and `CONTEXTS` (`USED` entries); events whose time is not finite
/// are skipped and reported. Sorted by time, then context and label.
pub(super) fn read_events(
    params: &Params,
    p: Processor,
    src: &str,
    warnings: &mut Warnings,
) -> Vec<C3dEvent> {
    let get = |n: &str| params.get(&("EVENT".to_string(), n.to_string()));
    let Some(times) = get("TIMES") else {
        return Vec::new();
    };
    let t = times.floats(p);
    let stored = t.len() / 2;
    let used = get("USED")
        .and_then(|u| u.ints(p).first().copied())
        .map(|u| u.max(0) as usize)
        .unwrap_or(stored);
    if used > stored {
        warnings.push(
            src,
            format!(
                "EVENT:USED is {used} but EVENT:TIMES holds {stored} events; {stored} are read"
            ),
        );
    }
    let n = used.min(stored);
    let labels = get("LABELS").map(|x| x.strings()).unwrap_or_default();
    let contexts = get("CONTEXTS").map(|x| x.strings()).unwrap_or_default();
    let mut out = Vec::with_capacity(n);
    let mut bad = 0usize;
    for i in 0..n {
        let time_s = t[2 * i] * 60.0 + t[2 * i + 1];
        if !time_s.is_finite() {
            bad += 1;
            continue;
        }
        out.push(C3dEvent {
            context: contexts.get(i).cloned().unwrap_or_default(),
            label: labels.get(i).cloned().unwrap_or_default(),
            time_s,
        });
    }
    if bad > 0 {
        warnings.push(
            src,
            format!("{bad} events of EVENT:TIMES are not finite and were skipped"),
        );
    }
    out.sort_by(|a, b| {
        a.time_s
            .total_cmp(&b.time_s)
            .then_with(|| a.context.cmp(&b.context))
            .then_with(|| a.label.cmp(&b.label))
    });
    out
}
