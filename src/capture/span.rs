//! Where the subject is in view in a marker trial: the frames from the first to the last that
//! hold at least [`MIN_VISIBLE`] of the most markers any frame holds. A whole-trial plan spans
//! them ([`super::cycles::plan`]); the frames before and after are left out and reported.

use serde::Serialize;

use crate::capture::{Capture, MarkerTracks};

/// A whole trial is planned from the first to the last frame holding at least this fraction of
/// the most markers seen at once: before and after, the subject is entering or leaving the
/// volume. On opensim_walking2 (38 markers, seen from 0.82 s one by one) a segment fitted on
/// 0.82-1.19 s swung a foot at 12 m/s where only the thigh and head markers were in view; a
/// C3D recorded past the subject (newwalk: markers over 1.10-3.25 s of 5.98 s) failed the empty
/// segments and `fit` exited with an error.
pub const MIN_VISIBLE: f64 = 0.5;

/// Time of a trial the plan leaves out.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeftOut {
    /// Capture time (s).
    pub range_s: [f64; 2],
    /// Why.
    pub reason: String,
}

/// The frames of a marker trial where the subject is in view (see
/// [`MarkerTracks::observed_span`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObservedSpan {
    /// First frame (index into the file's frames).
    pub first: usize,
    /// Last frame.
    pub last: usize,
    /// The most used markers one frame holds.
    pub peak: usize,
    /// The markers a frame must hold to be in the span.
    pub needed: usize,
}

impl MarkerTracks {
    /// How many used markers each frame holds.
    pub fn visible_counts(&self) -> Vec<usize> {
        let n = self.labels.len();
        (0..self.data.num_frames)
            .map(|f| {
                (0..n)
                    .filter(|&p| self.used[p] && self.data.valid[f * n + p])
                    .count()
            })
            .collect()
    }

    /// The frames from the first to the last that hold at least `fraction` of the most used
    /// markers any frame holds (at least one); `None` when no frame holds a used marker.
    pub fn observed_span(&self, fraction: f64) -> Option<ObservedSpan> {
        let counts = self.visible_counts();
        let peak = counts.iter().copied().max().filter(|&p| p > 0)?;
        let needed = ((fraction * peak as f64).ceil() as usize).clamp(1, peak);
        let first = counts.iter().position(|&c| c >= needed)?;
        let last = counts.iter().rposition(|&c| c >= needed)?;
        Some(ObservedSpan {
            first,
            last,
            peak,
            needed,
        })
    }
}

/// `[lo, hi]` (capture time, s) narrowed to the frames where the subject is in view, and what it
/// leaves out (nothing without markers).
///
/// # Errors
/// Markers with no used marker in any frame.
pub fn in_view(cap: &Capture, lo: f64, hi: f64) -> Result<(f64, f64, Vec<LeftOut>), String> {
    let mut left_out = Vec::new();
    if let Some(m) = &cap.markers {
        let Some(span) = m.observed_span(MIN_VISIBLE) else {
            let hint = if cap.scans.is_some() {
                " (--no-markers fits the scans alone)"
            } else {
                ""
            };
            return Err(format!("no frame of the C3D holds a used marker{hint}"));
        };
        let (a, b) = (m.time_s(span.first), m.time_s(span.last));
        let frame = |f: usize| u64::from(m.data.first_frame) + f as u64;
        let why = |side: &str, f0: usize, f1: usize| {
            format!(
                "C3D frames {}-{} hold fewer than {} of the {} markers seen at once (the subject {side} the volume?): not fitted (`--segment START:END` fits a span)",
                frame(f0),
                frame(f1),
                span.needed,
                span.peak
            )
        };
        if a > lo + 1e-9 {
            left_out.push(LeftOut {
                range_s: [lo, a.min(hi)],
                reason: why("entering", 0, span.first.saturating_sub(1)),
            });
        }
        if b < hi - 1e-9 {
            left_out.push(LeftOut {
                range_s: [b.max(lo), hi],
                reason: why("leaving", span.last + 1, m.data.num_frames - 1),
            });
        }
        return Ok((lo.max(a), hi.min(b), left_out));
    }
    Ok((lo, hi, left_out))
}
