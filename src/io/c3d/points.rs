//! The points of a C3D file: labels (prefixes stripped, duplicates renamed, model outputs and
//! unlabelled points told apart), units, the samples of the data block, and the vendor fields.

use std::collections::BTreeMap;

use super::params::{Param, Params};
use super::{PointKind, Processor, Reader};
use crate::error::C3dError;
use crate::warnings::Warnings;

fn get<'a>(params: &'a Params, g: &str, n: &str) -> Option<&'a Param> {
    params.get(&(g.to_string(), n.to_string()))
}

/// A label without its subject prefix (`Male:RKNE` → `RKNE`).
pub(super) fn strip_prefix(label: &str) -> &str {
    let t = label.trim();
    match t.rfind(':') {
        Some(i) if i + 1 < t.len() => t[i + 1..].trim(),
        _ => t,
    }
}

/// A Plug-in Gait / BodyBuilder computed point: a segment axis point (`PELO`, `LFEA`, `RTIL`,
/// `HEDP`: segment code + origin/anterior/lateral/proximal) or a joint centre (`LHJC`, `RKJC`).
pub fn is_computed_point(label: &str) -> bool {
    const SIDED: [&str; 9] = ["FE", "TI", "FO", "TO", "CL", "HU", "RA", "HN", "FI"];
    const MID: [&str; 3] = ["PEL", "HED", "TRX"];
    const JOINTS: [&str; 7] = ["HJC", "KJC", "AJC", "SJC", "EJC", "WJC", "TJC"];
    let Some((body, axis)) = label.split_at_checked(label.len().saturating_sub(1)) else {
        return false;
    };
    fn unsided(b: &str) -> Option<&str> {
        b.strip_prefix('L').or_else(|| b.strip_prefix('R'))
    }
    let axis_point = matches!(axis, "O" | "A" | "L" | "P")
        && (MID.contains(&body) || unsided(body).is_some_and(|b| SIDED.contains(&b)));
    axis_point || unsided(label).is_some_and(|b| JOINTS.contains(&b))
}

/// Labels as stored, unique labels, and the kind of each of `num_points` points.
pub(super) fn labels(
    params: &Params,
    labels_raw: &[String],
    num_points: usize,
    src: &str,
    warnings: &mut Warnings,
) -> (Vec<String>, Vec<String>, Vec<PointKind>) {
    if labels_raw.len() < num_points {
        warnings.push(
            src,
            format!("POINT:LABELS has {} labels for {num_points} points; the rest are named *N and treated as unlabelled", labels_raw.len()),
        );
    }
    let model_groups = [
        "ANGLES",
        "FORCES",
        "MOMENTS",
        "POWERS",
        "SCALARS",
        "REACTIONS",
    ];
    let mut model_labels = std::collections::BTreeSet::new();
    for g in model_groups {
        if let Some(x) = get(params, "POINT", g) {
            for s in x.strings() {
                if !s.is_empty() {
                    model_labels.insert(strip_prefix(&s).to_string());
                }
            }
        }
    }
    // Plug-in Gait / BodyBuilder outputs stored as plain points: segment axes and joint centres,
    // when a file holds a set of them (three or more).
    let computed: Vec<bool> = (0..num_points)
        .map(|i| {
            labels_raw
                .get(i)
                .is_some_and(|l| is_computed_point(strip_prefix(l)))
        })
        .collect();
    let computed_set = computed.iter().filter(|c| **c).count() >= 3;
    let mut raw_labels = Vec::with_capacity(num_points);
    let mut labels = Vec::with_capacity(num_points);
    let mut kinds = Vec::with_capacity(num_points);
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut dups: BTreeMap<String, usize> = BTreeMap::new();
    for i in 0..num_points {
        let raw = labels_raw.get(i).cloned().unwrap_or_default();
        let stripped = strip_prefix(&raw).to_string();
        let (base, kind) = if stripped.is_empty() {
            (format!("*{i}"), PointKind::Unlabelled)
        } else if stripped.starts_with('*') {
            (stripped.clone(), PointKind::Unlabelled)
        } else if model_labels.contains(&stripped) || (computed_set && computed[i]) {
            (stripped.clone(), PointKind::ModelOutput)
        } else {
            (stripped.clone(), PointKind::Marker)
        };
        let count = seen.entry(base.clone()).or_insert(0);
        *count += 1;
        let unique = if *count == 1 {
            base.clone()
        } else {
            *dups.entry(base.clone()).or_insert(1) += 1;
            format!("{base}#{count}")
        };
        raw_labels.push(raw);
        labels.push(unique);
        kinds.push(kind);
    }
    if !dups.is_empty() {
        let list: Vec<String> = dups.iter().map(|(l, n)| format!("{l} x{n}")).collect();
        warnings.push(
            src,
            format!(
                "duplicate labels renamed LABEL#2, LABEL#3, ...: {}",
                list.join(", ")
            ),
        );
    }
    (raw_labels, labels, kinds)
}

/// `POINT:UNITS` as stored (or `mm (assumed)`) and the factor to metres.
pub(super) fn units(
    params: &Params,
    r: &Reader,
    src: &str,
    warnings: &mut Warnings,
) -> Result<(String, f64), C3dError> {
    let units_param = get(params, "POINT", "UNITS")
        .map(|x| x.strings().join(""))
        .map(|s| s.trim().to_string());
    Ok(match units_param.as_deref() {
        None | Some("") => {
            warnings.push(src, "no POINT:UNITS; millimetres assumed");
            ("mm (assumed)".to_string(), 1e-3)
        }
        Some(u) => match u.to_ascii_lowercase().as_str() {
            "mm" | "millimeters" | "millimetres" => (u.to_string(), 1e-3),
            "cm" | "centimeters" | "centimetres" => (u.to_string(), 1e-2),
            "m" | "meters" | "metres" => (u.to_string(), 1.0),
            _ => {
                return Err(r.err(
                    "POINT:UNITS",
                    format!("unknown units {u:?} (expected mm, cm or m)"),
                ));
            }
        },
    })
}

/// Where and how the samples are stored.
pub(super) struct SampleLayout {
    /// First byte of the data block.
    pub(super) start: usize,
    /// Bytes per frame (points and analog samples).
    pub(super) frame_bytes: usize,
    pub(super) num_frames: usize,
    pub(super) num_points: usize,
    pub(super) is_float: bool,
    /// Bytes per word (2 or 4).
    pub(super) word_size: usize,
    /// Integer scale factor.
    pub(super) scale: f64,
    /// To metres.
    pub(super) to_m: f64,
}

/// Positions (m) and presence of every sample, frame-major.
pub(super) fn samples(
    r: &Reader,
    p: Processor,
    l: &SampleLayout,
    src: &str,
    warnings: &mut Warnings,
) -> Result<(Vec<[f32; 3]>, Vec<bool>), C3dError> {
    let (num_frames, num_points) = (l.num_frames, l.num_points);
    let mut positions_m = vec![[0f32; 3]; num_frames * num_points];
    let mut valid = vec![false; num_frames * num_points];
    let mut zero_with_residual = 0usize;
    for f in 0..num_frames {
        let base = l.start + f * l.frame_bytes;
        for j in 0..num_points {
            let at = base + j * 4 * l.word_size;
            let (xyz, word) = if l.is_float {
                let v =
                    |k: usize| -> Result<f32, C3dError> { Ok(p.f32(r.get(at + 4 * k, "data")?)) };
                ([v(0)?, v(1)?, v(2)?], v(3)?)
            } else {
                let v = |k: usize| -> Result<f32, C3dError> {
                    Ok(p.i16(r.get(at + 2 * k, "data")?) as f32)
                };
                let s = l.scale as f32;
                ([v(0)? * s, v(1)? * s, v(2)? * s], v(3)?)
            };
            // The residual word is a 16-bit integer (stored as a float in float files; some
            // writers store 0xFFFF as 65535.0): negative means missing, its low byte is the residual.
            let word: i16 = if word.is_nan() || word < 0.0 {
                -1
            } else if word <= 65535.0 {
                word.round() as u16 as i16
            } else {
                0 // not a 16-bit word (seen: 1.7e38 from a Biogesta writer): positive, so valid
            };
            let residual_ok = word >= 0;
            // Exactly (0, 0, 0) is a gap: Qualisys writes gaps so (residual 0), and some writers
            // lose the negative residual of a gap but keep its zero coordinates.
            let zero_gap = xyz == [0.0, 0.0, 0.0];
            if zero_gap && residual_ok && word & 0xff != 0 {
                zero_with_residual += 1;
            }
            let finite = xyz.iter().all(|c| c.is_finite());
            let i = f * num_points + j;
            if residual_ok && !zero_gap && finite {
                let m = l.to_m as f32;
                positions_m[i] = [xyz[0] * m, xyz[1] * m, xyz[2] * m];
                valid[i] = true;
            }
        }
    }
    if zero_with_residual > 0 {
        warnings.push(
            src,
            format!("{zero_with_residual} samples at exactly (0, 0, 0) carry a non-negative residual; they are treated as gaps (a writer lost their gap flag)"),
        );
    }
    if !valid.iter().any(|v| *v) {
        return Err(r.err(
            "data",
            format!("every sample of all {num_points} points in {num_frames} frames is flagged missing (negative residual or 0,0,0): no usable marker data"),
        ));
    }
    Ok((positions_m, valid))
}

/// MANUFACTURER:COMPANY, MANUFACTURER:SOFTWARE with its version, SUBJECTS:NAMES.
pub(super) fn metadata(
    params: &Params,
    p: Processor,
) -> (Option<String>, Option<String>, Vec<String>) {
    let string_param = |g: &str, n: &str| {
        get(params, g, n)
            .map(|x| x.strings().join(" ").trim().to_string())
            .filter(|s| !s.is_empty())
    };
    let manufacturer = string_param("MANUFACTURER", "COMPANY");
    let software = string_param("MANUFACTURER", "SOFTWARE").map(|s| {
        let version = string_param("MANUFACTURER", "VERSION_LABEL").or_else(|| {
            get(params, "MANUFACTURER", "VERSION").map(|x| {
                if x.ty == -1 {
                    x.strings().join(" ")
                } else {
                    x.ints(p)
                        .iter()
                        .map(|v| v.to_string())
                        .collect::<Vec<_>>()
                        .join(".")
                }
            })
        });
        match version {
            Some(v) if !v.trim().is_empty() => format!("{s} {}", v.trim()),
            _ => s,
        }
    });
    let subjects = get(params, "SUBJECTS", "NAMES")
        .map(|x| x.strings())
        .unwrap_or_default()
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect();
    (manufacturer, software, subjects)
}

#[cfg(test)]
mod tests {
    #[test]
    fn segment_axes_and_joint_centres_are_computed_points() {
        for l in ["PELO", "LFEA", "RTIL", "HEDP", "LTOO", "LHJC", "RKJC"] {
            assert!(super::is_computed_point(l), "{l}");
        }
        for l in [
            "LASI", "RTOE", "LFHD", "LTIB", "RTIAP", "C7", "PELVIS", "L", "",
        ] {
            assert!(!super::is_computed_point(l), "{l}");
        }
    }
}
