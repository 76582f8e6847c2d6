//! Finding the body model's joints in a skeleton (see [`crate::motion::bvh_map`]): limbs by
//! their names' side and part words, each below the one before, the pelvis where the legs meet,
//! the trunk split over the spine between the pelvis and the neck.

use std::path::Path;

use crate::body::model::{JOINT_NAMES, NUM_JOINTS};
use crate::error::BvhError;
use crate::io::bvh::Bvh;
use crate::motion::bvh_map::{JointOverrides, JointSource};
use crate::motion::bvh_names::{COLLAR_ALIASES, LIMB_ALIASES, Parsed, Side, parse};

/// A skeleton as the mapping reads it: each joint's name cut into side and part, and its depth.
pub(super) struct Tree<'a> {
    bvh: &'a Bvh,
    parsed: Vec<Parsed>,
    depth: Vec<usize>,
}

impl<'a> Tree<'a> {
    pub(super) fn new(bvh: &'a Bvh, names: &[String]) -> Self {
        let depth = (0..bvh.joints.len())
            .map(|i| std::iter::successors(bvh.joints[i].parent, |&p| bvh.joints[p].parent).count())
            .collect();
        Tree {
            bvh,
            parsed: names.iter().map(|n| parse(n)).collect(),
            depth,
        }
    }

    /// `i` and its ancestors, nearest first.
    fn ancestors(&self, i: usize) -> Vec<usize> {
        std::iter::successors(Some(i), |&p| self.bvh.joints[p].parent).collect()
    }

    fn is_below(&self, child: usize, anc: usize) -> bool {
        self.ancestors(child).contains(&anc)
    }

    /// The first joint (shallowest, then file order) of a side whose part is one of `words`,
    /// below `under` when given.
    fn find(&self, side: Side, words: &[&str], under: Option<usize>) -> Option<usize> {
        words.iter().find_map(|w| {
            (0..self.parsed.len())
                .filter(|&i| self.parsed[i].side == Some(side) && self.parsed[i].part == *w)
                .filter(|&i| under.is_none_or(|u| self.is_below(i, u) && i != u))
                .min_by_key(|&i| (self.depth[i], i))
        })
    }
}

/// The joints the overrides name.
pub(super) fn overridden(
    bvh: &Bvh,
    path: &Path,
    overrides: &JointOverrides,
) -> Result<[Option<usize>; NUM_JOINTS], BvhError> {
    let mut found: [Option<usize>; NUM_JOINTS] = [None; NUM_JOINTS];
    for (k, v) in overrides {
        let j = JOINT_NAMES.iter().position(|x| x == k).unwrap_or(0);
        let idx = bvh.index_of(v).ok_or_else(|| {
            BvhError::format(
                path,
                "HIERARCHY",
                format!("joint map: {k} = \"{v}\" but the file has no joint {v}"),
            )
        })?;
        found[j] = Some(idx);
    }
    Ok(found)
}

/// Legs, arms, collars and the head by name, each limb joint below the one before.
pub(super) fn find_limbs(t: &Tree, found: &mut [Option<usize>; NUM_JOINTS]) {
    let find = |side: Side, words: &[&str], under: Option<usize>| t.find(side, words, under);
    let parsed = &t.parsed;
    for (side, off) in [(Side::Left, 0usize), (Side::Right, 1)] {
        let hip = found[1 + off].or_else(|| find(side, LIMB_ALIASES[0].1, None));
        found[1 + off] = hip;
        let knee =
            found[4 + off].or_else(|| hip.and_then(|h| find(side, LIMB_ALIASES[1].1, Some(h))));
        found[4 + off] = knee;
        let ankle =
            found[7 + off].or_else(|| knee.and_then(|k| find(side, LIMB_ALIASES[2].1, Some(k))));
        found[7 + off] = ankle;
        found[10 + off] =
            found[10 + off].or_else(|| ankle.and_then(|a| find(side, LIMB_ALIASES[3].1, Some(a))));
        // Arms: `shoulder` is the upper arm unless another word names it.
        let arm_words: &[&str] = LIMB_ALIASES[6].1;
        let arm = found[16 + off]
            .or_else(|| find(side, arm_words, None).or_else(|| find(side, &["shoulder"], None)));
        found[16 + off] = arm;
        found[13 + off] = found[13 + off].or_else(|| {
            let shoulder_is_arm = arm.is_some_and(|a| parsed[a].part == "shoulder");
            let words: Vec<&str> = COLLAR_ALIASES
                .iter()
                .copied()
                .chain((!shoulder_is_arm).then_some("shoulder"))
                .collect();
            find(side, &words, None).filter(|&c| arm.is_none_or(|a| t.is_below(a, c) && a != c))
        });
        let elbow =
            found[18 + off].or_else(|| arm.and_then(|a| find(side, LIMB_ALIASES[4].1, Some(a))));
        found[18 + off] = elbow;
        found[20 + off] =
            found[20 + off].or_else(|| elbow.and_then(|e| find(side, LIMB_ALIASES[5].1, Some(e))));
    }
    found[15] = found[15].or_else(|| {
        (0..parsed.len())
            .filter(|&i| parsed[i].side.is_none() && parsed[i].part == "head")
            .min_by_key(|&i| (t.depth[i], i))
    });
}

/// The pelvis where the override does not say: where the legs meet, or a pelvis-named joint above.
pub(super) fn find_pelvis(t: &Tree, found: &mut [Option<usize>; NUM_JOINTS]) {
    let parsed = &t.parsed;
    if found[0].is_none()
        && let (Some(l), Some(r)) = (found[1], found[2])
    {
        let al = t.ancestors(l);
        let meet = t.ancestors(r).into_iter().skip(1).find(|a| al.contains(a));
        // Rigs that hang the legs off the first spine joint (3ds Max Biped) have the pelvis
        // above it.
        let pelvis_word = |i: &usize| {
            parsed[*i].side.is_none()
                && ["pelvis", "hips", "hip"].contains(&parsed[*i].part.as_str())
        };
        found[0] = meet.map(|m| {
            if pelvis_word(&m) {
                m
            } else {
                t.ancestors(m).into_iter().find(pelvis_word).unwrap_or(m)
            }
        });
    }
}

/// What cannot be made up must be there.
pub(super) fn check_found(
    found: &[Option<usize>; NUM_JOINTS],
    raw: &[String],
    path: &Path,
) -> Result<(), BvhError> {
    const NEEDED: [usize; 14] = [0, 1, 2, 4, 5, 7, 8, 15, 16, 17, 18, 19, 20, 21];
    let missing: Vec<&str> = NEEDED
        .iter()
        .filter(|&&j| found[j].is_none())
        .map(|&j| JOINT_NAMES[j])
        .collect();
    if !missing.is_empty() {
        let tried = missing
            .iter()
            .map(|m| format!("{m} ({})", aliases_of(m)))
            .collect::<Vec<_>>()
            .join("; ");
        return Err(BvhError::format(
            path,
            "HIERARCHY",
            format!(
                "cannot map the body joints {} (names tried, with a side word l/left/r/right: {tried}); the file's joints: {}; give a --joint-map",
                missing.join(", "),
                raw.join(" ")
            ),
        ));
    }
    Ok(())
}

/// Each body joint's source: the found joints, the trunk split over the spine between the pelvis
/// and the neck, made-up collars and toes.
pub(super) fn sources_of(
    t: &Tree,
    found: &[Option<usize>; NUM_JOINTS],
    overrides: &JointOverrides,
) -> [JointSource; NUM_JOINTS] {
    let parsed = &t.parsed;
    let bvh = t.bvh;
    let j = |k: usize| found[k].unwrap_or(0);
    let pelvis = j(0);
    let head = j(15);
    // The trunk: from below where the pelvis and the head's chain meet, up to the head.
    let head_chain = t.ancestors(head);
    let meet = t
        .ancestors(pelvis)
        .into_iter()
        .find(|a| head_chain.contains(a))
        .unwrap_or(pelvis);
    let mut chain: Vec<usize> = head_chain
        .iter()
        .copied()
        .take_while(|&a| a != meet)
        .skip(1)
        .collect();
    chain.reverse();
    let neck_at = found[12]
        .and_then(|nk| chain.iter().position(|&c| c == nk))
        .or_else(|| chain.iter().position(|&c| parsed[c].part.contains("neck")));
    let spine: Vec<usize> = chain[..neck_at.unwrap_or(chain.len())].to_vec();
    let joint = |index: usize| JointSource::Joint { index };
    let between = |a: usize, b: usize, t: f32, rot_t: f32| JointSource::Between { a, b, t, rot_t };
    let mut sources = [joint(0); NUM_JOINTS];
    for k in [0, 1, 2, 4, 5, 7, 8, 15, 16, 17, 18, 19, 20, 21] {
        sources[k] = joint(j(k));
    }
    let neck = match neck_at {
        Some(i) => joint(chain[i]),
        None => between(*spine.last().unwrap_or(&pelvis), head, 0.5, 0.0),
    };
    sources[12] = neck;
    let overridden = |k: usize| overrides.contains_key(JOINT_NAMES[k]);
    let top = match neck {
        JointSource::Joint { index } => index,
        _ => head,
    };
    let spine_sources: [JointSource; 3] = match spine.len() {
        0 => [
            between(pelvis, top, 0.25, 0.25),
            between(pelvis, top, 0.5, 0.5),
            between(pelvis, top, 0.75, 0.75),
        ],
        1 => [
            between(pelvis, spine[0], 0.5, 0.5),
            joint(spine[0]),
            between(spine[0], top, 0.5, 0.5),
        ],
        2 => [
            joint(spine[0]),
            between(spine[0], spine[1], 0.5, 0.5),
            joint(spine[1]),
        ],
        k => [joint(spine[0]), joint(spine[k / 2]), joint(spine[k - 1])],
    };
    for (slot, s) in [3usize, 6, 9].into_iter().zip(spine_sources) {
        sources[slot] = match found[slot] {
            Some(i) if overridden(slot) => joint(i),
            _ => s,
        };
    }
    for off in 0..2 {
        let arm = j(16 + off);
        sources[13 + off] = match found[13 + off] {
            Some(c) => joint(c),
            None => {
                let parent = bvh.joints[arm].parent.unwrap_or(arm);
                between(parent, arm, 0.5, 0.0)
            }
        };
        sources[10 + off] = match found[10 + off] {
            Some(t) => joint(t),
            None => JointSource::Tip { of: j(7 + off) },
        };
    }
    sources
}

/// Limb chains must hang off each other.
pub(super) fn check_chains(
    t: &Tree,
    found: &[Option<usize>; NUM_JOINTS],
    raw: &[String],
    path: &Path,
) -> Result<(), BvhError> {
    let j = |k: usize| found[k].unwrap_or(0);
    for (child, parent) in [
        (4, 1),
        (7, 4),
        (5, 2),
        (8, 5),
        (18, 16),
        (20, 18),
        (19, 17),
        (21, 19),
    ] {
        if !t.is_below(j(child), j(parent)) || j(child) == j(parent) {
            return Err(BvhError::format(
                path,
                "HIERARCHY",
                format!(
                    "{} ({}) is not below {} ({}) in the hierarchy; give a --joint-map",
                    JOINT_NAMES[child],
                    raw[j(child)],
                    JOINT_NAMES[parent],
                    raw[j(parent)]
                ),
            ));
        }
    }
    Ok(())
}

/// The names tried for a body-model joint (for error messages).
fn aliases_of(joint: &str) -> String {
    let j = JOINT_NAMES.iter().position(|x| *x == joint).unwrap_or(0);
    let base = if joint.starts_with("right_") {
        j - 1
    } else {
        j
    };
    match base {
        0 => "where the two hips meet".into(),
        15 => "head".into(),
        _ => LIMB_ALIASES
            .iter()
            .find(|(k, _)| *k == base)
            .map(|(_, w)| w.join("/"))
            .unwrap_or_default(),
    }
}
