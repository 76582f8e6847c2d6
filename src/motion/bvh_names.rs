//! BVH joint names: namespaces and rig prefixes removed, cut into words, the side word set apart,
//! the alias words of each limb joint, and a label for the naming convention.

/// Alias words of the limb joints, most specific first, as (body-model joint of the left side,
/// words). The right side is the next joint index.
pub(crate) const LIMB_ALIASES: [(usize, &[&str]); 7] = [
    (1, &["upleg", "upperleg", "thigh", "femur", "uleg", "hip"]),
    (
        4,
        &[
            "leg", "knee", "shin", "calf", "lowerleg", "loleg", "tibia", "lleg",
        ],
    ),
    (7, &["foot", "ankle"]),
    (10, &["toebase", "toe", "toes", "ball", "toe0"]),
    (18, &["forearm", "elbow", "lowerarm", "loarm", "radius"]),
    (20, &["wrist", "hand"]),
    (16, &["arm", "upperarm", "uparm", "shldr", "humerus"]),
];

/// Collar words; `shoulder` is the collar when another joint of that side is the upper arm and the
/// upper arm otherwise.
pub(crate) const COLLAR_ALIASES: [&str; 3] = ["collar", "clavicle", "clav"];

/// Words that may follow a glued side letter (`lhipjoint`, `rbuttock`) though they are no joint of
/// ours.
const OTHER_PARTS: [&str; 10] = [
    "hipjoint",
    "buttock",
    "thumb",
    "fingers",
    "fingerbase",
    "handindex1",
    "eye",
    "shoulder",
    "hand",
    "toe",
];

/// Known rig prefixes (lower case), removed from the front of names.
const RIG_PREFIXES: [&str; 6] = [
    "mixamorig",
    "cc_base_",
    "bip001 ",
    "bip01 ",
    "bip01_",
    "bip001_",
];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Side {
    Left,
    Right,
}

/// A name, normalised.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Parsed {
    pub(crate) side: Option<Side>,
    pub(crate) part: String,
}

/// Cuts a name into lower-case words at separators and camel-case boundaries.
fn words(name: &str) -> Vec<String> {
    let mut out = Vec::new();
    for chunk in name.split(|c: char| !c.is_ascii_alphanumeric()) {
        let chars: Vec<char> = chunk.chars().collect();
        let mut cur = String::new();
        for (i, &c) in chars.iter().enumerate() {
            let prev = i.checked_sub(1).map(|k| chars[k]);
            let next = chars.get(i + 1).copied();
            let boundary = match prev {
                Some(p) if c.is_ascii_uppercase() => {
                    p.is_ascii_lowercase()
                        || (p.is_ascii_uppercase() && next.is_some_and(|n| n.is_ascii_lowercase()))
                }
                _ => false,
            };
            if boundary && !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            cur.push(c.to_ascii_lowercase());
        }
        if !cur.is_empty() {
            out.push(cur);
        }
    }
    out
}

fn known_part(p: &str) -> bool {
    LIMB_ALIASES.iter().any(|(_, a)| a.contains(&p))
        || COLLAR_ALIASES.contains(&p)
        || OTHER_PARTS.contains(&p)
}

/// Side and part of a name (after prefix removal).
pub(crate) fn parse(name: &str) -> Parsed {
    let mut w = words(name);
    let side_of = |s: &str| match s {
        "l" | "left" => Some(Side::Left),
        "r" | "right" => Some(Side::Right),
        _ => None,
    };
    let mut side = None;
    if w.len() > 1 {
        if let Some(s) = side_of(&w[0]) {
            side = Some(s);
            w.remove(0);
        } else if let Some(s) = side_of(&w[w.len() - 1]) {
            side = Some(s);
            w.pop();
        }
    }
    if side.is_none() && !w.is_empty() {
        // A side glued to the front of the first word: `leftupleg`, `lfemur`.
        let first = w[0].clone();
        for (pre, s) in [
            ("left", Side::Left),
            ("right", Side::Right),
            ("l", Side::Left),
            ("r", Side::Right),
        ] {
            if let Some(rest) = first.strip_prefix(pre) {
                let whole: String = std::iter::once(rest.to_string())
                    .chain(w[1..].iter().cloned())
                    .collect();
                if !rest.is_empty() && (pre.len() > 1 || known_part(&whole)) {
                    side = Some(s);
                    w[0] = rest.to_string();
                    break;
                }
            }
        }
    }
    Parsed {
        side,
        part: w.concat(),
    }
}

/// Removes a namespace (`ns:`, `a|b|`) and a known rig prefix (also `Character1_`-style: a word
/// followed by digits and `_` shared by most joints). Returns the names and what was removed.
pub(crate) fn strip_names(names: &[String]) -> (Vec<String>, Option<String>) {
    let mut removed: Option<String> = None;
    let out = names
        .iter()
        .map(|n| {
            let cut = n.rfind([':', '|']).map_or(0, |i| i + 1);
            let (ns, mut rest) = n.split_at(cut);
            if !ns.is_empty() {
                removed.get_or_insert_with(|| ns.to_string());
            }
            let lower = rest.to_ascii_lowercase();
            if let Some(p) = RIG_PREFIXES
                .iter()
                .find(|p| lower.starts_with(**p) && lower.len() > p.len())
            {
                removed.get_or_insert_with(|| rest[..p.len()].to_string());
                rest = &rest[p.len()..];
            } else if let Some(i) = character_prefix(rest) {
                removed.get_or_insert_with(|| rest[..i].to_string());
                rest = &rest[i..];
            }
            rest.trim_start_matches(['_', ' ', '-']).to_string()
        })
        .collect();
    (out, removed)
}

/// `Character1_Hips` → Some(11): a prefix `<letters><digits>_`.
fn character_prefix(name: &str) -> Option<usize> {
    let us = name.find('_')?;
    let head = &name[..us];
    let digits = head.trim_start_matches(|c: char| c.is_ascii_alphabetic());
    let letters = &head[..head.len() - digits.len()];
    (letters.len() >= 4
        && !digits.is_empty()
        && digits.chars().all(|c| c.is_ascii_digit())
        && letters.eq_ignore_ascii_case("character"))
    .then_some(us + 1)
}

/// A label for the naming convention (reports only).
pub(crate) fn convention_of(parsed_names: &[String], stripped: Option<&str>) -> String {
    let has = |n: &str| parsed_names.iter().any(|x| x == n);
    let prefix = stripped.unwrap_or("").to_ascii_lowercase();
    if prefix.starts_with("mixamorig") {
        "Mixamo".into()
    } else if prefix.starts_with("cc_base") {
        "iClone CC_Base".into()
    } else if prefix.starts_with("character") {
        "MotionBuilder HumanIK".into()
    } else if has("LeftUpLeg") {
        "MotionBuilder".into()
    } else if has("LeftHip") && has("LeftCollar") {
        "3dsMax".into()
    } else if has("lfemur") {
        "CMU ASF".into()
    } else if has("lThigh") || has("lShldr") {
        "Daz/Poser".into()
    } else if has("RightHip") || has("Abdomen") {
        "Daz/Poser (capitalised)".into()
    } else if has("UpperLeg_L") {
        "Bandai-Namco".into()
    } else if has("lhip") || has("lknee") {
        "lower-case CMU".into()
    } else {
        "generic".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_split_into_side_and_part() {
        let p = |n: &str| {
            let q = parse(n);
            (q.side, q.part)
        };
        use Side::*;
        assert_eq!(p("LeftUpLeg"), (Some(Left), "upleg".into()));
        assert_eq!(p("lThigh"), (Some(Left), "thigh".into()));
        assert_eq!(p("UpperLeg_R"), (Some(Right), "upperleg".into()));
        assert_eq!(p("lfemur"), (Some(Left), "femur".into()));
        assert_eq!(p("lefttoebase"), (Some(Left), "toebase".into()));
        assert_eq!(p("LHipJoint"), (Some(Left), "hipjoint".into()));
        assert_eq!(p("rbuttock"), (Some(Right), "buttock".into()));
        assert_eq!(p("L_Upperarm"), (Some(Left), "upperarm".into()));
        assert_eq!(p("lowerback"), (None, "lowerback".into()));
        assert_eq!(p("lowerneck"), (None, "lowerneck".into()));
        assert_eq!(p("RightHip"), (Some(Right), "hip".into()));
        assert_eq!(p("Hips"), (None, "hips".into()));
        assert_eq!(p("LeftHandIndex1"), (Some(Left), "handindex1".into()));
        assert_eq!(p("toe1-1.r"), (Some(Right), "toe11".into()));
    }

    #[test]
    fn prefixes_and_namespaces_are_removed() {
        let names: Vec<String> = [
            "mixamorig:Hips",
            "Character1_LeftUpLeg",
            "CC_Base_L_Thigh",
            "Bip01 L Thigh",
            "Spine",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let (out, removed) = strip_names(&names);
        assert_eq!(out, ["Hips", "LeftUpLeg", "L_Thigh", "L Thigh", "Spine"]);
        assert_eq!(removed.as_deref(), Some("mixamorig:"));
    }
}
