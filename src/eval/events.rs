//! `eval events`: gait events detected from the markers against the events a C3D file's
//! `EVENT` group holds (marked by the lab's software or by hand), per file: how many were found
//! and how far off they are, in frames of the file.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::capture::events::{self, EventKind, GaitEvent};
use crate::capture::{Capture, CaptureOptions};
use crate::error::Error;

/// Matching window (s): a detected event further than this from a reference one does not count.
pub const TOLERANCE_S: f64 = 0.15;

/// One file's agreement.
#[derive(Debug, Clone, Serialize)]
pub struct EventAgreement {
    /// The file.
    pub file: PathBuf,
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// Reference foot strikes / foot offs in the file.
    pub reference: [usize; 2],
    /// Of those, matched within [`TOLERANCE_S`].
    pub matched: [usize; 2],
    /// Median and largest |detected − reference| of the matched ones (frames).
    pub median_frames: [f64; 2],
    /// Largest (frames).
    pub max_frames: [f64; 2],
    /// Mean signed difference (frames; positive: detected later).
    pub bias_frames: [f64; 2],
}

/// Compares the detected events of one C3D file with its `EVENT` group.
///
/// # Errors
/// An unreadable file; a file without foot events in its EVENT group; no foot markers.
pub fn compare(path: &Path) -> Result<EventAgreement, Error> {
    let cap = Capture::load(path, &CaptureOptions::default())?;
    let m = cap
        .markers
        .as_ref()
        .ok_or_else(|| crate::error::CaptureError::format(path, "", "no markers"))?;
    let (reference, _) = events::from_c3d(&m.data.events, m.time_offset_s);
    if reference.is_empty() {
        return Err(crate::error::CaptureError::format(
            path,
            "EVENT",
            "no foot strike or foot off events to compare with",
        )
        .into());
    }
    let (detected, _) = events::detect(m, cap.calib.up)
        .map_err(|e| crate::error::CaptureError::format(path, "", e))?;
    let rate = m.data.rate_hz;
    let stats = |kind: EventKind| {
        let r: Vec<GaitEvent> = reference
            .iter()
            .filter(|e| e.kind == kind)
            .copied()
            .collect();
        let (d, _) = events::agreement(&r, &detected, TOLERANCE_S);
        let mut a: Vec<f64> = d.iter().map(|x| (x * rate).abs()).collect();
        a.sort_by(f64::total_cmp);
        let med = if a.is_empty() {
            f64::NAN
        } else {
            a[a.len() / 2]
        };
        let max = a.last().copied().unwrap_or(f64::NAN);
        let bias = if d.is_empty() {
            f64::NAN
        } else {
            d.iter().sum::<f64>() * rate / d.len() as f64
        };
        (r.len(), d.len(), med, max, bias)
    };
    let s = stats(EventKind::FootStrike);
    let o = stats(EventKind::FootOff);
    Ok(EventAgreement {
        file: path.to_path_buf(),
        rate_hz: rate,
        reference: [s.0, o.0],
        matched: [s.1, o.1],
        median_frames: [s.2, o.2],
        max_frames: [s.3, o.3],
        bias_frames: [s.4, o.4],
    })
}

/// The table of [`compare`] results.
pub fn table(rows: &[(PathBuf, Result<EventAgreement, String>)]) -> String {
    use std::fmt::Write as _;
    let mut s = String::from(
        "file                                          rate   strikes found  med   max  bias |  offs found  med   max  bias (frames)\n",
    );
    for (p, r) in rows {
        let name = p.file_name().map_or(p.display().to_string(), |n| {
            n.to_string_lossy().into_owned()
        });
        match r {
            Ok(a) => {
                let _ = writeln!(
                    s,
                    "{name:<45} {:>5.0}  {:>3}/{:<3}      {:>4.1} {:>5.1} {:>+5.1} | {:>3}/{:<3}   {:>4.1} {:>5.1} {:>+5.1}",
                    a.rate_hz,
                    a.matched[0],
                    a.reference[0],
                    a.median_frames[0],
                    a.max_frames[0],
                    a.bias_frames[0],
                    a.matched[1],
                    a.reference[1],
                    a.median_frames[1],
                    a.max_frames[1],
                    a.bias_frames[1]
                );
            }
            Err(e) => {
                let _ = writeln!(s, "{name:<45} skipped: {e}");
            }
        }
    }
    s
}
