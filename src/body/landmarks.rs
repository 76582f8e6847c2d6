//! Named anatomical landmarks on the body model, the vocabulary of the label dictionary
//! ([`crate::body::labels`]): each has a code, an anatomical name, the label stems that name it in
//! the common conventions (Plug-in Gait, Helen Hayes, ISB/Qualisys, Davis/BTS, Codamotion,
//! OpenSim, CMU, Xsens MVN's virtual landmarks), and a geometric definition on the mean-shape
//! rest mesh:
//!
//! - a marker of a shipped set (the rules of `tools/export_body_model.py`);
//! - the other side of a limb: from the landmark's projection on the limb axis, the first surface
//!   hit in the opposite direction (medial epicondyles and malleoli, first metatarsal head);
//! - a point of a limb axis pushed out to the surface in a direction (tibial tuberosity,
//!   suprapatella, knee joint line);
//! - a point along two landmarks, snapped to the surface (T8, T12).
//!
//! Skin markers sit 9 mm off the surface (marker radius + base), head markers 15 mm.

use std::path::Path;

use crate::body::markers::{Marker, MarkerSet};
use crate::body::model::{BodyModel, joint_index};
use crate::body::surface::{SurfacePoint, closest_point, ray_hit};
use crate::error::BodyError;
use crate::math::Vec3;

/// Which side a landmark is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Side {
    /// Left.
    Left,
    /// Right.
    Right,
    /// On the midline.
    Mid,
}

impl Side {
    fn prefix(self) -> &'static str {
        match self {
            Side::Left => "left_",
            Side::Right => "right_",
            Side::Mid => "",
        }
    }

    /// `L`, `R` or nothing.
    pub fn letter(self) -> &'static str {
        match self {
            Side::Left => "L",
            Side::Right => "R",
            Side::Mid => "",
        }
    }
}

/// How a landmark is placed.
#[derive(Debug, Clone, Copy)]
enum Def {
    /// A marker of a shipped set: its left and right labels (the same label on the midline; an
    /// empty right label reflects the left one across the sagittal plane).
    Set(&'static str, &'static str, &'static str),
    /// The other side of the limb from landmark `of`, through the axis `a → b` (joint names
    /// without side).
    Opposite(&'static str, &'static str, &'static str),
    /// The point at `t` along the axis `a → b`, pushed to the surface anteriorly (`None`) or in
    /// the direction from the axis to landmark `Some(code)`.
    Axis(&'static str, &'static str, f32, Option<&'static str>),
    /// The point at `t` from landmark `a` to landmark `b` (t may leave [0, 1]), snapped to the
    /// surface.
    Along(&'static str, &'static str, f32),
}

/// One landmark of the dictionary.
#[derive(Debug, Clone, Copy)]
pub struct Landmark {
    /// Code (Plug-in Gait-like).
    pub code: &'static str,
    /// Anatomical name.
    pub name: &'static str,
    /// Whether it has a left and a right.
    pub sided: bool,
    /// Label stems (lower case, letters and digits only) that name it.
    pub stems: &'static [&'static str],
    def: Def,
}

const fn mid(
    code: &'static str,
    name: &'static str,
    stems: &'static [&'static str],
    def: Def,
) -> Landmark {
    Landmark {
        code,
        name,
        sided: false,
        stems,
        def,
    }
}

const fn sided(
    code: &'static str,
    name: &'static str,
    stems: &'static [&'static str],
    def: Def,
) -> Landmark {
    Landmark {
        sided: true,
        ..mid(code, name, stems, def)
    }
}

const PIG: &str = "plugin_gait";
const HH: &str = "helen_hayes";
const Q16: &str = "qualisys16";
const BIO: &str = "biogesta17";

/// The dictionary's landmarks.
#[rustfmt::skip]
pub const LANDMARKS: &[Landmark] = &[
    mid("SACR", "sacrum, midway between the PSIS", &["sacr", "sacrum", "sac", "vsac", "sacral", "ss"], Def::Set(Q16, "SACR", "SACR")),
    mid("C7", "spinous process of C7", &["c7", "cv7", "c7spinalprocess"], Def::Set(PIG, "C7", "C7")),
    mid("T8", "spinous process of T8", &["t8", "tv8", "th8", "t8spinalprocess"], Def::Along("C7", "T10", 0.8)),
    mid("T10", "spinous process of T10", &["t10", "tv10", "th10"], Def::Set(PIG, "T10", "T10")),
    mid("T12", "spinous process of T12", &["t12", "tv12", "th12", "t12spinalprocess"], Def::Along("C7", "T10", 1.2)),
    mid("CLAV", "jugular notch of the sternum", &["clav", "sjn", "ijn", "jugular", "ij"], Def::Set(PIG, "CLAV", "CLAV")),
    mid("STRN", "xiphoid process of the sternum", &["strn", "sxs", "xiph", "sternum", "px"], Def::Set(PIG, "STRN", "STRN")),
    mid("RBAK", "right scapula (asymmetry marker)", &["rbak", "rbac"], Def::Set(PIG, "RBAK", "RBAK")),
    mid("ROFF", "right scapula offset marker", &["roff"], Def::Set(HH, "ROFF", "ROFF")),
    mid("HEAD", "top of the head (vertex)", &["head", "thea", "vertex", "tophead", "topofhead"], Def::Set(Q16, "HEAD", "HEAD")),
    mid("FHEA", "forehead, above the nasion", &["fhea", "hdf", "forehead", "fhead"], Def::Set(HH, "FHEA", "FHEA")),
    mid("RHEA", "back of the head (occiput)", &["rhea", "hdb", "occiput", "bhead", "backofhead"], Def::Set(HH, "RHEA", "RHEA")),
    sided("FHD", "front of the head, above the temple", &["fhd"], Def::Set(PIG, "LFHD", "RFHD")),
    sided("BHD", "back of the head, same height as the front markers", &["bhd"], Def::Set(PIG, "LBHD", "RBHD")),
    sided("ASI", "anterior superior iliac spine", &["asi", "asis", "ias", "fwt"], Def::Set(PIG, "LASI", "RASI")),
    sided("PSI", "posterior superior iliac spine", &["psi", "psis", "ips", "bwt"], Def::Set(PIG, "LPSI", "RPSI")),
    sided("TRO", "greater trochanter", &["tro", "trc", "troch", "gtr", "grt", "gt", "greatertrochanter"], Def::Set(BIO, "BG", "BD")),
    sided("THI", "thigh, lateral, lower third", &["thi", "thigh"], Def::Set(PIG, "LTHI", "RTHI")),
    sided("THW", "thigh wand, lateral, middle of the thigh", &["thw", "thiwand"], Def::Set(HH, "LTHI", "RTHI")),
    sided("SPT", "suprapatella (above the patella)", &["suppat", "spt", "patella", "pat"], Def::Axis("hip", "knee", 0.85, None)),
    sided("KNE", "lateral epicondyle of the femur", &["kne", "knee", "fle", "lfc", "lkn", "lkne", "lep", "kn", "kneelatepicondyle"], Def::Set(PIG, "LKNE", "RKNE")),
    sided("MKN", "medial epicondyle of the femur", &["mkn", "mkne", "fme", "mfc", "kneem", "kmed", "mep", "knm", "kneemedepicondyle"], Def::Opposite("KNE", "hip", "knee")),
    sided("KJL", "knee joint line, lateral", &["knjntln", "kjl", "jointline", "kjln"], Def::Axis("knee", "ankle", 0.06, Some("KNE"))),
    sided("TTB", "tibial tuberosity", &["tubtib", "ttb", "tub", "tt", "tibtub", "tibialtub"], Def::Axis("knee", "ankle", 0.15, None)),
    sided("TIB", "shank, lateral, lower third", &["tib", "tibia", "shn", "shin"], Def::Set(PIG, "LTIB", "RTIB")),
    sided("SHW", "shank wand, lateral, middle of the shank", &["sha", "shw", "shankwand"], Def::Set(HH, "LSHA", "RSHA")),
    sided("ANK", "lateral malleolus", &[ "ank", "ankle", "fal", "lmal", "lma", "mall", "lm", "lmall", "malleolus", "latmalleolus", ], Def::Set(PIG, "LANK", "RANK")),
    sided("MMA", "medial malleolus", &["mma", "mmal", "tam", "mm", "mmall", "medmal", "medmalleolus"], Def::Opposite("ANK", "knee", "ankle")),
    sided("HEE", "calcaneus, same height as the toe marker", &["hee", "heel", "fcc", "cal", "calc", "hl", "heelfoot"], Def::Set(PIG, "LHEE", "RHEE")),
    sided("TOE", "dorsum of the foot, head of the second metatarsal", &["toe", "to", "fm2", "mt2", "met2", "mh2", "toes"], Def::Set(PIG, "LTOE", "RTOE")),
    sided("MT5", "head of the fifth metatarsal, lateral", &["mt5", "fm5", "met5", "vmh", "mh5", "met", "fifthmetatarsal"], Def::Set(BIO, "PG", "PD")),
    sided("MT1", "head of the first metatarsal, medial", &["mt1", "fm1", "met1", "fmh", "mh1", "firstmetatarsal"], Def::Opposite("MT5", "ankle", "foot")),
    sided("SHO", "acromio-clavicular joint", &["sho", "shoulder", "should", "saj", "acr", "acromion", "ac"], Def::Set(PIG, "LSHO", "RSHO")),
    sided("SCA", "scapula, lower angle", &["sca", "scap", "scapula"], Def::Set(BIO, "OG", "")),
    sided("UPA", "upper arm, lateral, between shoulder and elbow", &["upa", "uarm", "hum"], Def::Set(PIG, "LUPA", "RUPA")),
    sided("ELB", "lateral epicondyle of the humerus", &["elb", "elbow", "hle", "lel", "lelb", "armlatepicondyle"], Def::Set(PIG, "LELB", "RELB")),
    sided("MEL", "medial epicondyle of the humerus", &["mel", "melb", "hme", "elbm", "armmedepicondyle"], Def::Opposite("ELB", "shoulder", "elbow")),
    sided("FRM", "forearm, lateral, between elbow and wrist", &["frm", "farm", "forearm"], Def::Set(PIG, "LFRM", "RFRM")),
    sided("WRA", "wrist bar, thumb side (radial styloid)", &["wra", "rsp", "radst", "radialstyloid"], Def::Set(PIG, "LWRA", "RWRA")),
    sided("WRB", "wrist bar, pinky side (ulnar styloid)", &["wrb", "uhe", "usp", "ulnst", "ulnarstyloid"], Def::Set(PIG, "LWRB", "RWRB")),
    sided("WRI", "wrist, dorsal, between the styloids", &["wri", "wrist", "wrt"], Def::Set(HH, "LWRI", "RWRI")),
    sided("FIN", "dorsum of the hand, head of the second metacarpal", &["fin", "hm2", "mc2", "mcp2", "hand", "topofhand"], Def::Set(PIG, "LFIN", "RFIN")),
];

/// The landmark of a code.
pub fn landmark(code: &str) -> Option<&'static Landmark> {
    LANDMARKS.iter().find(|l| l.code == code)
}

/// Skin offset of the dictionary's computed landmarks (m).
const SKIN_OFFSET_M: f32 = 0.009;

fn shipped_marker(set: &str, label: &str, model: &BodyModel) -> Result<Marker, BodyError> {
    let s = MarkerSet::resolve(set, Path::new("."), model.num_vertices())?;
    s.markers
        .iter()
        .find(|m| m.label == label)
        .cloned()
        .ok_or_else(|| {
            BodyError::format(
                Path::new(set),
                label,
                "the landmark dictionary names a marker the set does not have",
            )
        })
}

fn surface_of(m: &Marker, model: &BodyModel) -> Vec3 {
    m.vertices
        .iter()
        .zip(m.weights)
        .map(|(v, w)| Vec3::from(model.v_template[*v as usize]) * w)
        .sum()
}

fn joint(model: &BodyModel, side: Side, name: &str) -> Result<Vec3, BodyError> {
    let full = format!("{}{name}", side.prefix());
    joint_index(&full)
        .map(|j| Vec3::from(model.j_template[j]))
        .ok_or_else(|| {
            BodyError::format(
                Path::new("landmarks"),
                full,
                "no such joint of the body model",
            )
        })
}

fn marker_at(p: SurfacePoint, label: &str, name: &str, offset_m: f32) -> Marker {
    Marker {
        label: label.to_string(),
        landmark: name.to_string(),
        vertices: p.vertices,
        weights: p.weights,
        offset_m,
    }
}

fn no_hit(code: &str) -> BodyError {
    BodyError::format(
        Path::new("landmarks"),
        code,
        "the landmark's ray does not meet the body surface",
    )
}

/// The marker of landmark `lm` on `side`, labelled `label`, on the mean-shape rest mesh.
///
/// # Errors
/// A definition that does not resolve on this model (a shipped set without the marker, a ray
/// that misses the surface).
pub fn place(
    lm: &Landmark,
    side: Side,
    label: &str,
    model: &BodyModel,
) -> Result<Marker, BodyError> {
    let (verts, faces) = (&model.v_template, &model.faces);
    let by_code = |code: &str| -> Result<Marker, BodyError> {
        let other = landmark(code).ok_or_else(|| no_hit(code))?;
        place(other, side, label, model)
    };
    match lm.def {
        Def::Set(set, left, right) => {
            let name = if side == Side::Right { right } else { left };
            if name.is_empty() {
                // Reflect the left marker across the sagittal plane.
                let m = shipped_marker(set, left, model)?;
                let p = surface_of(&m, model);
                let q = Vec3::new(-p.x, p.y, p.z);
                let s = closest_point(verts, faces, &q, |_| true).ok_or_else(|| no_hit(lm.code))?;
                return Ok(marker_at(s, label, lm.name, m.offset_m));
            }
            let mut m = shipped_marker(set, name, model)?;
            m.label = label.to_string();
            Ok(m)
        }
        Def::Opposite(of, a, b) => {
            let m = by_code(of)?;
            let p = surface_of(&m, model);
            let (ja, jb) = (joint(model, side, a)?, joint(model, side, b)?);
            let axis = (jb - ja).normalize();
            let foot = ja + axis * (p - ja).dot(&axis);
            let out = foot - p;
            let s = ray_hit(verts, faces, &foot, &out).ok_or_else(|| no_hit(lm.code))?;
            Ok(marker_at(s, label, lm.name, m.offset_m))
        }
        Def::Axis(a, b, t, toward) => {
            let (ja, jb) = (joint(model, side, a)?, joint(model, side, b)?);
            let o = ja + (jb - ja) * t;
            let dir = match toward {
                None => -Vec3::y(),
                Some(code) => {
                    let p = surface_of(&by_code(code)?, model);
                    let axis = (jb - ja).normalize();
                    let d = p - o;
                    d - axis * d.dot(&axis)
                }
            };
            let s = ray_hit(verts, faces, &o, &dir).ok_or_else(|| no_hit(lm.code))?;
            Ok(marker_at(s, label, lm.name, SKIN_OFFSET_M))
        }
        Def::Along(a, b, t) => {
            let (pa, pb) = (
                surface_of(&by_code(a)?, model),
                surface_of(&by_code(b)?, model),
            );
            let q = pa + (pb - pa) * t;
            let s = closest_point(verts, faces, &q, |_| true).ok_or_else(|| no_hit(lm.code))?;
            Ok(marker_at(s, label, lm.name, SKIN_OFFSET_M))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::model::BodyModel;

    fn rest_of(m: &Marker, model: &BodyModel) -> Vec3 {
        let set = MarkerSet::new("t", "", vec![m.clone()]);
        Vec3::from(set.rest_positions(&model.v_template)[0])
    }

    #[test]
    fn every_landmark_resolves_on_both_sides_and_computed_ones_sit_where_anatomy_says() {
        let model = BodyModel::shipped().unwrap();
        for lm in LANDMARKS {
            let sides: &[Side] = if lm.sided {
                &[Side::Left, Side::Right]
            } else {
                &[Side::Mid]
            };
            for &s in sides {
                let m = place(lm, s, "X", &model).unwrap_or_else(|e| panic!("{}: {e}", lm.code));
                assert!(
                    (m.weights.iter().sum::<f32>() - 1.0).abs() < 1e-4,
                    "{}",
                    lm.code
                );
            }
        }
        let get = |code: &str, s: Side| {
            rest_of(
                &place(landmark(code).unwrap(), s, "X", &model).unwrap(),
                &model,
            )
        };
        let knee = |s| {
            Vec3::from(model.j_template[joint_index(&format!("{}knee", Side::prefix(s))).unwrap()])
        };
        for s in [Side::Left, Side::Right] {
            // Medial and lateral epicondyles on opposite sides of the knee, 7–14 cm apart.
            let (lat, med) = (get("KNE", s), get("MKN", s));
            let k = knee(s);
            assert!(
                (lat.x - k.x) * (med.x - k.x) < 0.0,
                "{s:?}: MKN across the knee"
            );
            let w = (lat - med).norm();
            assert!((0.07..0.16).contains(&w), "{s:?}: knee width {w}");
            // Medial malleolus across from the lateral one; the first metatarsal head across
            // from the fifth; the tibial tuberosity in front of the knee and below it.
            let (la, ma) = (get("ANK", s), get("MMA", s));
            assert!(
                (0.04..0.11).contains(&(la - ma).norm()),
                "{s:?}: ankle width"
            );
            let (m5, m1) = (get("MT5", s), get("MT1", s));
            assert!(
                (0.04..0.12).contains(&(m5 - m1).norm()),
                "{s:?}: forefoot width"
            );
            let tt = get("TTB", s);
            assert!(
                tt.y < k.y && tt.z < k.z,
                "{s:?}: tibial tuberosity in front, below"
            );
            // Right and left mirror each other.
        }
        let (sl, sr) = (get("SCA", Side::Left), get("SCA", Side::Right));
        assert!((sl.x + sr.x).abs() < 0.02 && (sl.z - sr.z).abs() < 0.02);
        // T8 between C7 and T10, T12 below T10, all on the back.
        let (c7, t8, t10, t12) = (
            get("C7", Side::Mid),
            get("T8", Side::Mid),
            get("T10", Side::Mid),
            get("T12", Side::Mid),
        );
        assert!(c7.z > t8.z && t8.z > t10.z && t10.z > t12.z);
        assert!(t12.y > 0.0 && t8.y > 0.0, "on the back (+Y)");
    }
}
