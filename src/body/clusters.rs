//! Marker clusters: rigid plates or triads of three to five markers on one body segment (CAST-style
//! thigh and shank plates, foot triads, a pelvis or trunk plate, arm clusters), labelled by the
//! segment and a number (`RTH1`…`RTH4`, `L_SHANK_2`, `PV3`, `LFT1`). No rule says where on the
//! segment a lab puts them, so the fit attaches them ([`crate::fit::attach`]) after a first fit on
//! the labels a set or the dictionary knows. A trial whose known labels are too few for that first
//! fit ([`MIN_KNOWN`]; a plates-only protocol has none) gets each cluster marker placed
//! provisionally on its segment — the middle of the thigh or shank, laterally; the instep; the
//! sacrum; the back at T12 — for the first fit only: there the markers of a cluster pull their
//! segment's point toward their centroid, and the attachment then places every one of them on its
//! own.

use std::path::Path;

use crate::body::landmarks::Side;
use crate::body::markers::Marker;
use crate::body::model::{BodyModel, joint_index};
use crate::body::surface::ray_hit;
use crate::error::BodyError;
use crate::math::Vec3;

/// Fewest labels a set or the dictionary must know for the first fit to use them alone; with
/// fewer, cluster markers are placed provisionally on their segments as well.
pub const MIN_KNOWN: usize = 6;
/// Fewest segments (a side's thigh and the other side's thigh are two) the provisional cluster
/// markers must cover to be used.
pub const MIN_SEGMENTS: usize = 3;
/// Height of a provisional cluster point off the skin (m): the centroid of a plate on its base.
pub const PLATE_OFFSET_M: f32 = 0.03;

/// Which way from the segment's axis its cluster sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Toward {
    /// Away from the midline, across the limb's axis.
    Lateral,
    /// Up (the rest pose's +Z), across the axis.
    Up,
    /// Backwards (the rest pose's +Y).
    Back,
}

/// A body segment that carries clusters.
#[derive(Debug, Clone, Copy)]
pub struct ClusterSegment {
    /// Name (documentation and reports).
    pub name: &'static str,
    /// Whether it has a left and a right.
    pub sided: bool,
    /// Label stems (lower case, letters only) naming it, followed by the cluster marker's number.
    pub stems: &'static [&'static str],
    /// The joints (without side) whose axis carries the point, and how far along it.
    axis: (&'static str, &'static str, f32),
    toward: Toward,
}

/// The segments of the cluster dictionary.
#[rustfmt::skip]
pub const SEGMENTS: &[ClusterSegment] = &[
    ClusterSegment { name: "pelvis", sided: false, stems: &["pv", "pel", "pelv", "pelvis", "pelvic"], axis: ("pelvis", "pelvis", 0.0), toward: Toward::Back },
    ClusterSegment { name: "trunk", sided: false, stems: &["tr", "trunk", "thx", "thorax"], axis: ("spine2", "spine2", 0.0), toward: Toward::Back },
    ClusterSegment { name: "thigh", sided: true, stems: &["th", "thi", "thigh", "fem", "femur"], axis: ("hip", "knee", 0.5), toward: Toward::Lateral },
    ClusterSegment { name: "shank", sided: true, stems: &["sk", "sh", "shk", "shank", "tb", "tib", "tibia", "shn", "leg"], axis: ("knee", "ankle", 0.5), toward: Toward::Lateral },
    ClusterSegment { name: "foot", sided: true, stems: &["ft", "foot", "fo", "ff"], axis: ("ankle", "foot", 0.5), toward: Toward::Up },
    ClusterSegment { name: "upper arm", sided: true, stems: &["ua", "ar", "uarm", "upperarm", "arm", "hum"], axis: ("shoulder", "elbow", 0.5), toward: Toward::Lateral },
    ClusterSegment { name: "forearm", sided: true, stems: &["fa", "farm", "forearm", "fore"], axis: ("elbow", "wrist", 0.5), toward: Toward::Lateral },
];

/// The segment and side a cluster marker's label names (its normalised form: lower case, letters
/// and digits only, see [`crate::body::labels::normalise`]), if any: a stem followed by a number,
/// with a side before or after (`rth1`, `leftshank2`, `th3l`) where the segment is sided.
pub fn parse(normalised: &str) -> Option<(&'static ClusterSegment, Side)> {
    let numbered = |s: &str| -> Option<String> {
        let stem = s.trim_end_matches(|c: char| c.is_ascii_digit());
        (stem.len() < s.len() && !stem.is_empty()).then(|| stem.to_string())
    };
    let find = |stem: &str, sided: bool| {
        SEGMENTS
            .iter()
            .find(|g| g.sided == sided && g.stems.contains(&stem))
    };
    if let Some(g) = numbered(normalised).and_then(|s| find(&s, false)) {
        return Some((g, Side::Mid));
    }
    const SIDES: [(&str, Side); 4] = [
        ("left", Side::Left),
        ("right", Side::Right),
        ("l", Side::Left),
        ("r", Side::Right),
    ];
    // A side on a midline segment (`RPV1`: a lab's pelvis plate named after a side) is dropped.
    let sided = |rest: &str, side: Side| {
        let stem = numbered(rest)?;
        find(&stem, true)
            .map(|g| (g, side))
            .or_else(|| find(&stem, false).map(|g| (g, Side::Mid)))
    };
    for (w, side) in SIDES {
        if let Some(g) = normalised.strip_prefix(w).and_then(|r| sided(r, side)) {
            return Some(g);
        }
    }
    for (w, side) in SIDES {
        if let Some(g) = normalised.strip_suffix(w).and_then(|r| sided(r, side)) {
            return Some(g);
        }
    }
    None
}

/// `left`, `right` or nothing, and the segment's name.
pub fn describe(seg: &ClusterSegment, side: Side) -> String {
    match side {
        Side::Left => format!("left {}", seg.name),
        Side::Right => format!("right {}", seg.name),
        Side::Mid => seg.name.to_string(),
    }
}

fn joint(model: &BodyModel, side: Side, name: &str) -> Result<Vec3, BodyError> {
    let full = match side {
        Side::Left => format!("left_{name}"),
        Side::Right => format!("right_{name}"),
        Side::Mid => name.to_string(),
    };
    joint_index(&full)
        .map(|j| Vec3::from(model.j_template[j]))
        .ok_or_else(|| BodyError::format(Path::new("clusters"), full, "no such joint"))
}

/// The provisional marker of a cluster marker labelled `label` on `seg` (`side`): the segment's
/// point on the mean-shape rest mesh, [`PLATE_OFFSET_M`] off the skin.
///
/// # Errors
/// A segment whose ray misses the surface (a bug in the table).
pub fn provisional(
    seg: &ClusterSegment,
    side: Side,
    label: &str,
    model: &BodyModel,
) -> Result<Marker, BodyError> {
    let (a, b, t) = seg.axis;
    let (ja, jb) = (joint(model, side, a)?, joint(model, side, b)?);
    let origin = ja + (jb - ja) * t;
    let nominal = match seg.toward {
        Toward::Back => Vec3::y(),
        Toward::Up => Vec3::z(),
        Toward::Lateral => {
            // Away from the midline: the side's hip from the pelvis, along X.
            let hip = joint(model, side, "hip")?;
            let pelvis = joint(model, Side::Mid, "pelvis")?;
            Vec3::x() * (hip.x - pelvis.x).signum()
        }
    };
    let axis = jb - ja;
    let dir = if axis.norm() > 0.0 {
        let u = axis.normalize();
        nominal - u * nominal.dot(&u)
    } else {
        nominal
    };
    let s = ray_hit(&model.v_template, &model.faces, &origin, &dir).ok_or_else(|| {
        BodyError::format(
            Path::new("clusters"),
            seg.name,
            "the segment's ray does not meet the body surface",
        )
    })?;
    Ok(Marker {
        label: label.to_string(),
        landmark: format!("{} cluster (provisional)", describe(seg, side)),
        vertices: s.vertices,
        weights: s.weights,
        offset_m: PLATE_OFFSET_M,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::labels::normalise;

    #[test]
    fn cluster_labels_name_their_segment_and_side() {
        for (label, seg, side) in [
            ("RTH1", "thigh", Side::Right),
            ("LTH4", "thigh", Side::Left),
            ("L_SHANK_2", "shank", Side::Left),
            ("RSK3", "shank", Side::Right),
            ("LTB1", "shank", Side::Left),
            ("RFT2", "foot", Side::Right),
            ("PV1", "pelvis", Side::Mid),
            ("pv4", "pelvis", Side::Mid),
            ("TR2", "trunk", Side::Mid),
            ("Right_Thigh_3", "thigh", Side::Right),
            ("TH2_L", "thigh", Side::Left),
            ("RUA1", "upper arm", Side::Right),
            ("LAR2", "upper arm", Side::Left),
            ("RFA3", "forearm", Side::Right),
            ("RPV2", "pelvis", Side::Mid),
        ] {
            let (g, s) = parse(&normalise(label)).unwrap_or_else(|| panic!("{label}: no cluster"));
            assert_eq!((g.name, s), (seg, side), "{label}");
        }
        // Not clusters: no number, a thoracic vertebra (no side), a numbered anatomical label.
        for label in [
            "LTHI",
            "RTIB",
            "TH8",
            "T10",
            "RASI1",
            "Marker56",
            "r knee 1",
            "L.Sac.Wand",
        ] {
            assert!(parse(&normalise(label)).is_none(), "{label}");
        }
    }

    #[test]
    fn provisional_points_sit_on_their_segment_on_the_right_side() {
        let model = BodyModel::shipped().unwrap();
        let j = |n: &str| Vec3::from(model.j_template[joint_index(n).unwrap()]);
        for seg in SEGMENTS {
            let sides: &[Side] = if seg.sided {
                &[Side::Left, Side::Right]
            } else {
                &[Side::Mid]
            };
            for &side in sides {
                let m = provisional(seg, side, "X", &model).unwrap();
                let p = m.rest_position(&model.v_template);
                let (a, b, t) = seg.axis;
                let name = |n: &str| match side {
                    Side::Left => format!("left_{n}"),
                    Side::Right => format!("right_{n}"),
                    Side::Mid => n.to_string(),
                };
                let o = j(&name(a)) + (j(&name(b)) - j(&name(a))) * t;
                // Near the segment (a limb's radius plus the plate), and laterally on the limbs.
                let d = (p - o).norm();
                assert!((0.03..0.2).contains(&d), "{} {side:?}: {d:.3} m", seg.name);
                if seg.toward == Toward::Lateral {
                    let out = (j(&name("hip")).x - j("pelvis").x).signum();
                    assert!((p.x - o.x) * out > 0.02, "{} {side:?} lateral", seg.name);
                }
            }
        }
    }
}
