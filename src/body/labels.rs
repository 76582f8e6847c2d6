//! Marker labels to body points, for any labelled set: a marker set given by name or file first,
//! else the shipped set that knows the most labels, then the landmark dictionary
//! ([`crate::body::landmarks`]) for the labels left. Labels are compared in lower case with
//! letters and digits only (`L.ASIS`, `l_asis`, `LASI`, `Left ASIS`, `ASIS_L` all read `asis`
//! on the left); a side is a leading or trailing `l`/`r`/`left`/`right`. What is left unknown
//! (wands, clusters, custom names) is for the fit to attach ([`crate::fit::attach`]); numbered
//! cluster labels are recognised by their segment ([`crate::body::clusters`]).

use std::path::Path;

use crate::body::clusters;
use crate::body::landmarks::{LANDMARKS, Landmark, Side, place};
use crate::body::markers::{Marker, MarkerSet, shipped_marker_sets};
use crate::body::model::{BodyModel, NUM_BETAS};
use crate::error::BodyError;

/// Where a marker's body point comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// A marker of a set (its name).
    Set(String),
    /// A dictionary landmark: its code and side.
    Dictionary(&'static str, Side),
    /// Attached by the fit to the body point nearest its trajectory.
    Attached(String),
    /// A cluster marker on its segment's provisional point, for a first fit only (its segment).
    Cluster(String),
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Set(s) => write!(f, "set {s}"),
            Source::Dictionary(c, s) => write!(f, "dictionary {}{c}", s.letter()),
            Source::Attached(how) => write!(f, "attached ({how})"),
            Source::Cluster(seg) => write!(f, "{seg} cluster (provisional)"),
        }
    }
}

/// The labels that map to body points, in the order given, and those that do not.
#[derive(Debug, Clone)]
pub struct LabelMatch {
    /// The markers of the mapped labels (label = the observed label).
    pub markers: Vec<Marker>,
    /// Index of each marker's label in the labels given.
    pub index: Vec<usize>,
    /// Where each marker comes from.
    pub sources: Vec<Source>,
    /// Labels no set or dictionary entry knows: (index, label).
    pub unknown: Vec<(usize, String)>,
    /// The set used for exact labels (given, or the best shipped one), if any.
    pub set_name: Option<String>,
    /// That set's subject shape, when it is a subject calibration.
    pub beta: Option<[f32; NUM_BETAS]>,
    /// That set's markers whose labels are not among the labels given.
    pub absent: Vec<Marker>,
}

/// A label in lower case, letters and digits only.
pub fn normalise(label: &str) -> String {
    label
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .map(|c| c.to_ascii_lowercase())
        .collect()
}

fn by_stem(stem: &str, sided: bool) -> Option<&'static Landmark> {
    LANDMARKS
        .iter()
        .find(|l| l.sided == sided && l.stems.contains(&stem))
}

/// A label without the `p` that Xsens MVN's C3D export puts before its virtual landmarks
/// (`pRightASI`, `pLeftKneeLatEpicondyle`, `pC7SpinalProcess`, `pIJ`): a lower-case `p` followed
/// by an upper-case letter.
pub fn without_xsens_prefix(label: &str) -> &str {
    match label.strip_prefix('p') {
        Some(rest) if rest.starts_with(|c: char| c.is_ascii_uppercase()) => rest,
        _ => label,
    }
}

/// The dictionary landmark and side a label names, if any.
pub fn lookup(label: &str) -> Option<(&'static Landmark, Side)> {
    let n = normalise(without_xsens_prefix(label));
    if let Some(l) = by_stem(&n, false) {
        return Some((l, Side::Mid));
    }
    const SIDES: [(&str, Side); 4] = [
        ("left", Side::Left),
        ("right", Side::Right),
        ("l", Side::Left),
        ("r", Side::Right),
    ];
    for (w, side) in SIDES {
        if let Some(rest) = n.strip_prefix(w)
            && let Some(l) = by_stem(rest, true)
        {
            return Some((l, side));
        }
    }
    for (w, side) in SIDES {
        if let Some(rest) = n.strip_suffix(w)
            && let Some(l) = by_stem(rest, true)
        {
            return Some((l, side));
        }
    }
    None
}

/// The shipped set with the most of `labels` (at least 3), ties to the first shipped.
fn best_shipped(labels: &[String], model: &BodyModel) -> Result<Option<MarkerSet>, BodyError> {
    let mut best: Option<(usize, MarkerSet)> = None;
    for name in shipped_marker_sets() {
        let s = MarkerSet::resolve(name, Path::new("."), model.num_vertices())?;
        let n = labels.iter().filter(|l| s.index_of(l).is_some()).count();
        if n >= 3 && best.as_ref().is_none_or(|(b, _)| n > *b) {
            best = Some((n, s));
        }
    }
    Ok(best.map(|(_, s)| s))
}

/// Maps `labels` to body points: `set` (given by name or file) first, else the best shipped set;
/// then the dictionary. A landmark named by two labels is used for the first only (the second is
/// left unknown).
///
/// # Errors
/// A dictionary landmark that does not resolve on the model (a bug in the dictionary).
pub fn match_labels(
    labels: &[String],
    set: Option<MarkerSet>,
    model: &BodyModel,
) -> Result<LabelMatch, BodyError> {
    let set = match set {
        Some(s) => Some(s),
        None => best_shipped(labels, model)?,
    };
    let mut out = LabelMatch {
        markers: Vec::new(),
        index: Vec::new(),
        sources: Vec::new(),
        unknown: Vec::new(),
        set_name: set.as_ref().map(|s| s.name.clone()),
        beta: set.as_ref().and_then(|s| s.beta),
        absent: Vec::new(),
    };
    let mut taken: Vec<(&'static str, Side)> = Vec::new();
    for (i, l) in labels.iter().enumerate() {
        if let Some(s) = &set
            && let Some(m) = s.markers.iter().find(|m| &m.label == l)
        {
            out.markers.push(m.clone());
            out.index.push(i);
            out.sources.push(Source::Set(s.name.clone()));
            continue;
        }
        match lookup(l) {
            Some((lm, side)) if !taken.contains(&(lm.code, side)) => {
                taken.push((lm.code, side));
                out.markers.push(place(lm, side, l, model)?);
                out.index.push(i);
                out.sources.push(Source::Dictionary(lm.code, side));
            }
            _ => out.unknown.push((i, l.clone())),
        }
    }
    // The set's markers the labels lack, unless another label named their landmark.
    out.absent = set
        .as_ref()
        .map(|s| {
            s.markers
                .iter()
                .filter(|m| {
                    !labels.contains(&m.label)
                        && lookup(&m.label).is_none_or(|(lm, sd)| !taken.contains(&(lm.code, sd)))
                })
                .cloned()
                .collect()
        })
        .unwrap_or_default();
    Ok(out)
}

/// How each label maps, for `inspect`: `(label, where)` in label order, where is `set NAME`,
/// `dictionary CODE (anatomical name)` or `attached by the fit`.
///
/// # Errors
/// As [`match_labels`].
pub fn describe(
    labels: &[String],
    set: Option<MarkerSet>,
    model: &BodyModel,
) -> Result<Vec<(String, String)>, BodyError> {
    let m = match_labels(labels, set, model)?;
    let mut rows: Vec<(usize, String, String)> = m
        .index
        .iter()
        .zip(&m.sources)
        .zip(&m.markers)
        .map(|((i, s), k)| {
            let how = match s {
                Source::Dictionary(..) => format!("{s} ({})", k.landmark),
                other => other.to_string(),
            };
            (*i, k.label.clone(), how)
        })
        .chain(m.unknown.iter().map(|(i, l)| {
            let how = match clusters::parse(&normalise(l)) {
                Some((seg, side)) => format!(
                    "attached by the fit ({} cluster)",
                    clusters::describe(seg, side)
                ),
                None => "attached by the fit".to_string(),
            };
            (*i, l.clone(), how)
        }))
        .collect();
    rows.sort_by_key(|r| r.0);
    Ok(rows.into_iter().map(|r| (r.1, r.2)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_of_many_conventions_name_the_same_landmarks() {
        for (label, code, side) in [
            ("LASI", "ASI", Side::Left),
            ("L_ASIS", "ASI", Side::Left),
            ("r_asis", "ASI", Side::Right),
            ("R.ASIS", "ASI", Side::Right),
            ("ASIS_R", "ASI", Side::Right),
            ("Left ASIS", "ASI", Side::Left),
            ("IAS_L", "ASI", Side::Left),
            ("r mall", "ANK", Side::Right),
            ("RLMAL", "ANK", Side::Right),
            ("RMMAL", "MMA", Side::Right),
            ("L_TAM", "MMA", Side::Left),
            ("LMKN", "MKN", Side::Left),
            ("R_FME", "MKN", Side::Right),
            ("RLFC", "KNE", Side::Right),
            ("L.Knee", "KNE", Side::Left),
            ("R_MT_1", "MT1", Side::Right),
            ("LFMH", "MT1", Side::Left),
            ("RVMH", "MT5", Side::Right),
            ("r met", "MT5", Side::Right),
            ("RCAL", "HEE", Side::Right),
            ("L_FCC", "HEE", Side::Left),
            ("r_tubtib", "TTB", Side::Right),
            ("l_suppat", "SPT", Side::Left),
            ("r_shoulder", "SHO", Side::Right),
            ("L_SAJ", "SHO", Side::Left),
            ("L.TO", "TOE", Side::Left),
            ("RTRC", "TRO", Side::Right),
            ("LGRT", "TRO", Side::Left),
            ("SACRUM", "SACR", Side::Mid),
            ("VSAC", "SACR", Side::Mid),
            ("th12", "T12", Side::Mid),
            ("CV7", "C7", Side::Mid),
            ("RHEA", "RHEA", Side::Mid),
            ("SXS", "STRN", Side::Mid),
            ("LFWT", "ASI", Side::Left),
            ("RBWT", "PSI", Side::Right),
            ("LSHN", "TIB", Side::Left),
            ("RBAC", "RBAK", Side::Mid),
            // Xsens MVN's virtual landmarks.
            ("pRightASI", "ASI", Side::Right),
            ("pLeftKneeLatEpicondyle", "KNE", Side::Left),
            ("pRightKneeMedEpicondyle", "MKN", Side::Right),
            ("pLeftLatMalleolus", "ANK", Side::Left),
            ("pRightMedMalleolus", "MMA", Side::Right),
            ("pLeftHeelFoot", "HEE", Side::Left),
            ("pRightFirstMetatarsal", "MT1", Side::Right),
            ("pLeftFifthMetatarsal", "MT5", Side::Left),
            ("pRightToe", "TOE", Side::Right),
            ("pLeftTibialTub", "TTB", Side::Left),
            ("pRightGreaterTrochanter", "TRO", Side::Right),
            ("pLeftAcromion", "SHO", Side::Left),
            ("pRightArmLatEpicondyle", "ELB", Side::Right),
            ("pLeftArmMedEpicondyle", "MEL", Side::Left),
            ("pRightUlnarStyloid", "WRB", Side::Right),
            ("pLeftRadialStyloid", "WRA", Side::Left),
            ("pRightTopOfHand", "FIN", Side::Right),
            ("pSacrum", "SACR", Side::Mid),
            ("pC7SpinalProcess", "C7", Side::Mid),
            ("pT8SpinalProcess", "T8", Side::Mid),
            ("pT12SpinalProcess", "T12", Side::Mid),
            ("pIJ", "CLAV", Side::Mid),
            ("pPX", "STRN", Side::Mid),
            ("pTopOfHead", "HEAD", Side::Mid),
            ("pBackOfHead", "RHEA", Side::Mid),
        ] {
            let (lm, s) = lookup(label).unwrap_or_else(|| panic!("{label} not found"));
            assert_eq!((lm.code, s), (code, side), "{label}");
        }
        // The CMU 41-marker set, every label.
        let cmu41 = "LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAC LSHO LUPA LELB LFRM LWRA LWRB LFIN \
                     RSHO RUPA RELB RFRM RWRA RWRB RFIN LFWT RFWT LBWT RBWT LTHI LKNE LSHN LANK \
                     LHEE LTOE LMT5 RTHI RKNE RSHN RANK RHEE RTOE RMT5";
        let labels: Vec<&str> = cmu41.split_whitespace().collect();
        assert_eq!(labels.len(), 41);
        let unknown: Vec<&&str> = labels.iter().filter(|l| lookup(l).is_none()).collect();
        assert!(unknown.is_empty(), "CMU 41 labels unknown: {unknown:?}");
        for unknown in [
            "R_THIGH_1",
            "LTH1",
            "L.Sac.Wand",
            "r knee 1",
            "Marker56",
            "LTHAP",
            "PV1",
            "RASI1",
            // Xsens points with no landmark here (joint centre, iliac crest, ear, pivot).
            "pHipOrigin",
            "pRightCSI",
            "pLeftAuricularis",
            "pRightPivotFoot",
            "pasi",
        ] {
            assert!(lookup(unknown).is_none(), "{unknown} should be unknown");
        }
    }

    #[test]
    fn the_best_shipped_set_goes_first_and_the_dictionary_takes_the_rest() {
        let model = BodyModel::shipped().unwrap();
        let labels: Vec<String> = [
            "LASI",
            "RASI",
            "LKNE",
            "RKNE",
            "LANK",
            "RANK",
            "LSHA",
            "RMKN",
            "R_THIGH_1",
            "LTHI",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let m = match_labels(&labels, None, &model).unwrap();
        // Helen Hayes knows LSHA (and the wand LTHI), so it wins over Plug-in Gait.
        assert_eq!(m.set_name.as_deref(), Some("helen_hayes"));
        let lthi = m.markers.iter().find(|k| k.label == "LTHI").unwrap();
        assert!(lthi.offset_m > 0.05, "the Helen Hayes thigh wand");
        let i = m.markers.iter().position(|k| k.label == "RMKN").unwrap();
        assert_eq!(m.sources[i], Source::Dictionary("MKN", Side::Right));
        assert_eq!(m.unknown, vec![(8, "R_THIGH_1".to_string())]);
        // A given set wins: Plug-in Gait's LTHI is on the skin.
        let pig = MarkerSet::resolve("plugin_gait", Path::new("."), model.num_vertices()).unwrap();
        let m = match_labels(&labels, Some(pig), &model).unwrap();
        let lthi = m.markers.iter().find(|k| k.label == "LTHI").unwrap();
        assert!(lthi.offset_m < 0.02);
        // Two labels of one landmark: the second stays unknown.
        let dup: Vec<String> = ["r_asis", "RASIS"].iter().map(|s| s.to_string()).collect();
        let m = match_labels(&dup, None, &model).unwrap();
        assert_eq!((m.markers.len(), m.unknown.len()), (1, 1));
    }
}
