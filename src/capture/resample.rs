//! A segment's data on the 100 time slots (slot k of a segment of duration T at τ_k = k·T/99).
//!
//! Scans: a dense capture (a frame period of at most 2.5 slot spacings, e.g. 50 fps for a 1.2 s
//! cycle) fills every slot with its nearest frame (frames duplicate when there are fewer than 100,
//! as in the seed) as long as that frame is within half a scanner period of the slot; a sparser
//! capture (or `frames`) leaves slots empty, and each frame fills only the slot nearest to it. Markers: each filled slot (or every slot, for markers-only data) takes, per
//! marker, the linear interpolation of the two samples around the slot time when both exist
//! (the nearest one within half a mocap period otherwise; across a gap of at most
//! [`MAX_MARKER_GAP_S`], the samples on both sides of it).

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand::seq::index::sample;

use crate::capture::{Capture, MarkerTracks, Segment};
use crate::error::{CaptureError, Error};
use crate::motion::chi::NUM_SLOTS;

/// Which data a fit uses.
#[derive(Debug, Clone, Default)]
pub struct DataSelection {
    /// Use the scans.
    pub scans: bool,
    /// Use the markers.
    pub markers: bool,
    /// Keep only this many uniformly spaced frames (low frame rate).
    pub frames: Option<usize>,
    /// Keep at most this many points per scan (seeded).
    pub points_per_scan: Option<usize>,
    /// Observe only the first seconds of the segment.
    pub observe_first_s: Option<f64>,
    /// Seed of the point subsampling.
    pub seed: u64,
}

/// A segment's observations on the slots, in the capture frame (m).
#[derive(Debug, Clone)]
pub struct SlotData {
    /// Segment.
    pub segment: Segment,
    /// Slot times from the segment start (s).
    pub times_s: Vec<f32>,
    /// Scan points per slot (`None`: no scan).
    pub scans: Vec<Option<Vec<[f32; 3]>>>,
    /// Marker labels (the rig's markers used).
    pub marker_labels: Vec<String>,
    /// Marker positions per slot and marker (`None`: missing), when markers are used.
    pub markers: Vec<Option<Vec<Option<[f32; 3]>>>>,
    /// Scanner frame index per slot (for reports).
    pub scan_frame_of_slot: Vec<Option<i64>>,
    /// Time of each slot's scan from the segment start (s): a scan lies up to half a scanner
    /// period (dense capture) or half a slot (sparse frames) from its slot's time.
    pub scan_time_s: Vec<Option<f64>>,
}

impl SlotData {
    /// Slots that carry any data.
    pub fn filled(&self) -> Vec<usize> {
        (0..NUM_SLOTS)
            .filter(|&k| {
                self.scans[k].is_some()
                    || self.markers[k]
                        .as_ref()
                        .is_some_and(|m| m.iter().any(|x| x.is_some()))
            })
            .collect()
    }

    /// Number of valid marker observations.
    pub fn marker_count(&self) -> usize {
        self.markers
            .iter()
            .flatten()
            .map(|m| m.iter().filter(|x| x.is_some()).count())
            .sum()
    }

    /// Number of scan points.
    pub fn point_count(&self) -> usize {
        self.scans.iter().flatten().map(|s| s.len()).sum()
    }

    /// Where each slot's scan lies in time between slots: `(j, α)` when the scan was taken a
    /// fraction α (0–1] of the way from the slot's time to its neighbour j's, so that the model
    /// is compared with it at `(1 − α)·slot + α·j`; `None` for a slot without a scan or one taken
    /// at the slot's own time.
    pub fn scan_blend(&self) -> Vec<Option<(usize, f32)>> {
        (0..NUM_SLOTS)
            .map(|k| {
                let t = self.scan_time_s.get(k).copied().flatten()?;
                let off = t - self.times_s[k] as f64;
                let j = if off > 0.0 {
                    (k + 1 < NUM_SLOTS).then_some(k + 1)?
                } else {
                    k.checked_sub(1)?
                };
                let span = (self.times_s[j] as f64 - self.times_s[k] as f64).abs();
                let alpha = (off.abs() / span.max(1e-9)).min(1.0) as f32;
                (alpha > 1e-3).then_some((j, alpha))
            })
            .collect()
    }
}

/// A gap in a marker's samples up to this long (s) is bridged linearly at the slots inside it:
/// a slot left without its marker lags behind its neighbours in the per-slot refinement (a
/// 20 ms wrist gap made a 217 mm jump between two slots).
pub const MAX_MARKER_GAP_S: f64 = 0.1;

fn marker_at(m: &MarkerTracks, j: usize, t: f64) -> Option<[f32; 3]> {
    let n = m.data.num_frames;
    if n == 0 {
        return None;
    }
    let x = (t - m.time_s(0)) * m.data.rate_hz;
    let i = x.floor();
    if i < -0.5 || i > n as f64 - 0.5 {
        return None;
    }
    let i0 = (i.max(0.0) as usize).min(n - 1);
    let i1 = (i0 + 1).min(n - 1);
    let f = (x - i0 as f64).clamp(0.0, 1.0) as f32;
    let lerp = |a: [f32; 3], b: [f32; 3], f: f32| {
        [
            a[0] + (b[0] - a[0]) * f,
            a[1] + (b[1] - a[1]) * f,
            a[2] + (b[2] - a[2]) * f,
        ]
    };
    match (m.position(i0, j), m.position(i1, j)) {
        (Some(a), Some(b)) => Some(lerp(a, b, f)),
        (Some(a), None) if f <= 0.5 => Some(a),
        (None, Some(b)) if f >= 0.5 => Some(b),
        _ => {
            // Inside a gap: the samples on both sides, when the gap is short.
            let reach = (MAX_MARKER_GAP_S * m.data.rate_hz).floor() as usize + 1;
            let lo = (0..=i0.min(reach))
                .map(|k| i0 - k)
                .find(|&k| m.position(k, j).is_some())?;
            let hi = (i1..n.min(i1 + reach + 1)).find(|&k| m.position(k, j).is_some())?;
            if hi <= lo || (hi - lo) as f64 > MAX_MARKER_GAP_S * m.data.rate_hz + 1.0 {
                return None;
            }
            let (a, b) = (m.position(lo, j)?, m.position(hi, j)?);
            Some(lerp(
                a,
                b,
                ((x - lo as f64) / (hi - lo) as f64).clamp(0.0, 1.0) as f32,
            ))
        }
    }
}

/// Puts a segment's data on the slots.
///
/// # Errors
/// A segment outside the data or without any observation, naming the segment.
pub fn resample_segment(
    cap: &Capture,
    seg: &Segment,
    sel: &DataSelection,
) -> Result<SlotData, Error> {
    let place = format!("segment {}", seg.name);
    let dur = seg.duration_s();
    if !(0.3..=3.0).contains(&dur) {
        return Err(CaptureError::format(
            &cap.root,
            place,
            format!("lasts {dur:.3} s; segments must last 0.3-3 s (one gait cycle)"),
        )
        .into());
    }
    let times: Vec<f32> = (0..NUM_SLOTS)
        .map(|k| (k as f64 * dur / (NUM_SLOTS - 1) as f64) as f32)
        .collect();
    let observe_until = sel
        .observe_first_s
        .map_or(f64::INFINITY, |s| seg.start_s + s);
    let mut allowed = allowed_slots(seg, sel, &times, observe_until);
    let mut scans = vec![None; NUM_SLOTS];
    let mut scan_frame_of_slot = vec![None; NUM_SLOTS];
    let mut scan_time_s = vec![None; NUM_SLOTS];
    if let (true, Some(s)) = (sel.scans, &cap.scans) {
        let slots = SlotClock {
            seg,
            times: &times,
            observe_until,
        };
        for (k, (pts, index, time_s)) in scan_slots(s, &slots, sel, &mut allowed) {
            scans[k] = Some(pts);
            scan_frame_of_slot[k] = Some(index);
            scan_time_s[k] = Some(time_s);
        }
    }
    let (markers, marker_labels) = match (sel.markers, &cap.markers) {
        (true, Some(m)) => marker_slots(m, seg, &times, &allowed),
        _ => (vec![None; NUM_SLOTS], Vec::new()),
    };
    let data = SlotData {
        segment: seg.clone(),
        times_s: times,
        scans,
        marker_labels,
        markers,
        scan_frame_of_slot,
        scan_time_s,
    };
    check_data(&data, cap, sel, place)?;
    Ok(data)
}

/// One slot's scan: its points, the frame's index and its time in the segment (s).
type SlotScan = (Vec<[f32; 3]>, i64, f64);

/// One slot's markers, in the used labels' order (`None`: not recorded there).
type SlotMarkers = Vec<Option<[f32; 3]>>;

/// A segment's slots on the capture clock, and the end of what may be observed.
struct SlotClock<'a> {
    seg: &'a Segment,
    times: &'a [f32],
    observe_until: f64,
}

/// Which slots may carry data: all, or `--frames K` spread evenly, up to `observe_first_s`.
fn allowed_slots(
    seg: &Segment,
    sel: &DataSelection,
    times: &[f32],
    observe_until: f64,
) -> Vec<bool> {
    let allowed: Vec<bool> = match sel.frames {
        Some(k) if k < NUM_SLOTS => {
            let k = k.max(1);
            let mut a = vec![false; NUM_SLOTS];
            for i in 0..k {
                let slot = if k == 1 {
                    0
                } else {
                    (i as f64 * (NUM_SLOTS - 1) as f64 / (k - 1) as f64).round() as usize
                };
                a[slot] = true;
            }
            a
        }
        _ => vec![true; NUM_SLOTS],
    };
    allowed
        .iter()
        .enumerate()
        .map(|(k, a)| *a && seg.start_s + (times[k] as f64) <= observe_until + 1e-9)
        .collect()
}

/// The scan frame of each slot that takes one (points subsampled to `points_per_scan`): its
/// points, frame index and time in the segment. With `--frames K`, `allowed` becomes the slots
/// the K frames land on.
fn scan_slots(
    s: &crate::io::scans::ScanSequence,
    slots: &SlotClock,
    sel: &DataSelection,
    allowed: &mut Vec<bool>,
) -> Vec<(usize, SlotScan)> {
    let SlotClock {
        seg,
        times,
        observe_until,
    } = *slots;
    let dur = seg.duration_s();
    let mut out = Vec::new();
    let half = 0.5 / s.rate_hz;
    // Dense capture (at most about one empty slot between frames): every slot takes its
    // nearest frame; sparser captures: each frame only fills its nearest slot.
    let slot_spacing = dur / (NUM_SLOTS - 1) as f64;
    let dense = 1.0 / s.rate_hz <= 2.5 * slot_spacing && sel.frames.is_none();
    let frames: Vec<&crate::io::scans::ScanFrame> = s
        .frames
        .iter()
        .filter(|f| {
            f.time_s >= seg.start_s - half && f.time_s <= seg.end_s + half && !f.points.is_empty()
        })
        .collect();
    // Each slot takes its nearest frame within half a scanner period (dense capture); each frame
    // also fills its nearest slot (sparse capture).
    let mut chosen: BTreeMap<usize, usize> = BTreeMap::new();
    for k in (0..NUM_SLOTS).filter(|_| dense) {
        let t = seg.start_s + times[k] as f64;
        if let Some((fi, f)) = frames
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1.time_s - t).abs().total_cmp(&(b.1.time_s - t).abs()))
            && (f.time_s - t).abs() <= half + 1e-9
        {
            chosen.insert(k, fi);
        }
    }
    let slot_of = |t: f64| {
        let k = (((t - seg.start_s) / dur) * (NUM_SLOTS - 1) as f64).round();
        (0.0..NUM_SLOTS as f64).contains(&k).then_some(k as usize)
    };
    if sel.frames.is_some() {
        // K frames: the frame nearest to each of the K uniformly spaced slots, placed at the
        // slot nearest to its own time; the markers then use the same slots.
        let mut kept = vec![false; NUM_SLOTS];
        for k in (0..NUM_SLOTS).filter(|&k| allowed[k]) {
            let t = seg.start_s + times[k] as f64;
            let nearest = frames
                .iter()
                .enumerate()
                .min_by(|a, b| (a.1.time_s - t).abs().total_cmp(&(b.1.time_s - t).abs()));
            if let Some((fi, f)) = nearest
                && let Some(k2) = slot_of(f.time_s)
            {
                chosen.entry(k2).or_insert(fi);
                kept[k2] = seg.start_s + (times[k2] as f64) <= observe_until + 1e-9;
            }
        }
        if !frames.is_empty() {
            *allowed = kept;
        }
    } else {
        for (fi, f) in frames.iter().enumerate() {
            if let Some(k) = slot_of(f.time_s) {
                chosen.entry(k).or_insert(fi);
            }
        }
    }
    for (k, fi) in chosen {
        if !allowed[k] {
            continue;
        }
        let f = frames[fi];
        let mut pts = f.points.clone();
        if let Some(m) = sel.points_per_scan.filter(|&m| pts.len() > m) {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                sel.seed ^ (k as u64) << 16 ^ f.index as u64,
            );
            let mut keep = sample(&mut rng, pts.len(), m).into_vec();
            keep.sort_unstable();
            pts = keep.iter().map(|&i| pts[i]).collect();
        }
        out.push((k, (pts, f.index, f.time_s - seg.start_s)));
    }
    out
}

/// The used markers at each allowed slot's time (slots with none recorded stay empty), and
/// their labels.
fn marker_slots(
    m: &MarkerTracks,
    seg: &Segment,
    times: &[f32],
    allowed: &[bool],
) -> (Vec<Option<SlotMarkers>>, Vec<String>) {
    let mut markers = vec![None; NUM_SLOTS];
    let used: Vec<usize> = (0..m.labels.len()).filter(|&j| m.used[j]).collect();
    let marker_labels: Vec<String> = used.iter().map(|&j| m.labels[j].clone()).collect();
    for k in 0..NUM_SLOTS {
        if !allowed[k] {
            continue;
        }
        let t = seg.start_s + times[k] as f64;
        let obs: Vec<Option<[f32; 3]>> = used.iter().map(|&j| marker_at(m, j, t)).collect();
        if obs.iter().any(|o| o.is_some()) {
            markers[k] = Some(obs);
        }
    }
    (markers, marker_labels)
}

/// Some data in the segment (one slot is enough: a single frame is fitted).
fn check_data(
    data: &SlotData,
    cap: &Capture,
    sel: &DataSelection,
    place: String,
) -> Result<(), Error> {
    let seg = &data.segment;
    if data.point_count() == 0 && data.marker_count() == 0 {
        let why = match (
            sel.scans && cap.scans.is_some(),
            sel.markers && cap.markers.is_some(),
        ) {
            (false, false) => {
                "no data is selected (scans and markers both off or absent)".to_string()
            }
            _ => format!(
                "no observation falls inside [{:.3}, {:.3}] s",
                seg.start_s, seg.end_s
            ),
        };
        return Err(CaptureError::format(&cap.root, place, why).into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::c3d::parse_c3d;
    use crate::io::c3d_write::{C3dMarkers, encode_c3d};

    /// One marker moving along x at 1 m/s, 100 Hz, with the samples in `gaps` missing.
    fn tracks(gaps: std::ops::Range<usize>) -> MarkerTracks {
        let n = 40;
        let labels = vec!["RWRI".to_string()];
        let positions: Vec<[f32; 3]> = (0..n).map(|f| [f as f32 * 0.01, 0.0, 1.0]).collect();
        let valid: Vec<bool> = (0..n).map(|f| !gaps.contains(&f)).collect();
        let bytes = encode_c3d(&C3dMarkers {
            labels: &labels,
            positions_m: &positions,
            valid: &valid,
            rate_hz: 100.0,
            first_frame: 1,
            company: "test",
            software: "test",
        })
        .expect("encode");
        let data = parse_c3d(&bytes, std::path::Path::new("mem.c3d")).expect("parse");
        let positions_m = data.positions_m.clone();
        MarkerTracks {
            labels: data.labels.clone(),
            used: vec![true],
            positions_m,
            time_offset_s: 0.0,
            data,
        }
    }

    #[test]
    fn short_marker_gaps_are_bridged_and_long_ones_left_open() {
        // Samples 10 and 11 missing: a slot at 0.105 s lies between 9 and 12.
        let m = tracks(10..12);
        let p = marker_at(&m, 0, 0.105).expect("bridged");
        assert!((p[0] - 0.105).abs() < 1e-4, "{p:?}");
        // 15 samples missing (0.15 s): no observation inside.
        let m = tracks(10..25);
        assert!(marker_at(&m, 0, 0.175).is_none());
        // Next to a present sample the nearest one is used.
        assert!(marker_at(&m, 0, 0.092).is_some());
    }

    /// Slot data of a 0.99 s segment (slots 10 ms apart) with scans at the given times.
    fn with_scans(scans: &[(usize, f64)]) -> SlotData {
        let mut scan_time_s = vec![None; NUM_SLOTS];
        for &(k, t) in scans {
            scan_time_s[k] = Some(t);
        }
        SlotData {
            segment: Segment {
                name: "s".into(),
                start_s: 0.0,
                end_s: 0.99,
            },
            times_s: (0..NUM_SLOTS).map(|k| k as f32 * 0.01).collect(),
            scans: scan_time_s
                .iter()
                .map(|t| t.map(|_| vec![[0.0; 3]]))
                .collect(),
            marker_labels: Vec::new(),
            markers: vec![None; NUM_SLOTS],
            scan_frame_of_slot: vec![None; NUM_SLOTS],
            scan_time_s,
        }
    }

    #[test]
    fn a_scan_between_slots_is_placed_between_them() {
        let d = with_scans(&[(0, 0.0), (10, 0.104), (20, 0.197), (50, 0.5), (99, 0.993)]);
        let b = d.scan_blend();
        assert_eq!(b[0], None, "at its slot's time");
        let (j, a) = b[10].expect("after slot 10");
        assert_eq!(j, 11);
        assert!((a - 0.4).abs() < 1e-3, "{a}");
        let (j, a) = b[20].expect("before slot 20");
        assert_eq!(j, 19);
        assert!((a - 0.3).abs() < 1e-3, "{a}");
        assert_eq!(b[50], None);
        // Past the last slot there is no neighbour: the slot's own time.
        assert_eq!(b[99], None);
        assert_eq!(b.iter().filter(|x| x.is_some()).count(), 2);
    }
}
