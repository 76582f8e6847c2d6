//! Which joint of a BVH skeleton drives each of the body model's 22 joints.
//!
//! Names are matched, not fixed per family: a name loses its namespace (`mixamorig:`, `Take1|`)
//! and a known rig prefix (`Character1_`, `CC_Base_`, `Bip01 `, `mixamorig`), is cut into words
//! (separators and camel case: `LeftUpLeg` → left, up, leg; `lThigh` → l, thigh; `UpperLeg_L` →
//! upper, leg, l; `lfemur` → l, femur), and its side word (`l`, `left`, `r`, `right`, first or last)
//! is set apart. What is left (`upleg`, `thigh`, `femur`, …) is looked up in one alias list per
//! limb joint. The trunk is found from the hierarchy instead of names: the pelvis is the joint
//! where the two legs meet, the spine and neck are the joints on the way from there to the head
//! (the neck is the first whose name says neck); a pelvis-named joint above that meeting joint is
//! the pelvis instead (rigs that hang the legs off the first spine joint). Missing joints are made
//! up where a body always has them: a spine of one or two joints is split (a point between two joints that turns part of
//! the way from one to the other), a missing collar sits halfway between the chest and the upper
//! arm and turns with the chest, a missing toe is the foot's End Site (or the middle of the foot's
//! children) and turns with the foot. A joint-map (`--joint-map FILE.toml`, `[joints]
//! left_hip = "Bip01_L_Thigh"`, keys from [`JOINT_NAMES`]) overrides any of it.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::body::model::{JOINT_NAMES, NUM_JOINTS};
use crate::error::BvhError;
use crate::io::bvh::Bvh;
use crate::math::{Mat3, Vec3};
use crate::motion::bvh_find::{
    Tree, check_chains, check_found, find_limbs, find_pelvis, overridden, sources_of,
};
use crate::motion::bvh_names::{convention_of, strip_names};
use crate::motion::clip::slerp;

/// Where one body-model joint comes from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JointSource {
    /// A joint of the file.
    Joint {
        /// Index in the file's hierarchy.
        index: usize,
    },
    /// A point `t` of the way from joint `a` to joint `b`, turning `rot_t` of the way from `a`'s
    /// rotation to `b`'s.
    Between {
        /// From.
        a: usize,
        /// To.
        b: usize,
        /// Position along the way (0: at `a`).
        t: f32,
        /// Rotation along the way (0: `a`'s).
        rot_t: f32,
    },
    /// The end of a joint's bone (its End Site, else the middle of its children), turning with it.
    Tip {
        /// The joint.
        of: usize,
    },
}

/// The mapping of a skeleton.
#[derive(Debug, Clone, Serialize)]
pub struct JointMap {
    /// Source of each body-model joint.
    pub sources: [JointSource; NUM_JOINTS],
    /// The naming convention recognised (a label for reports).
    pub convention: String,
    /// Prefix or namespace removed from the names, when one was.
    pub stripped: Option<String>,
}

/// Joint-map overrides: body-model joint name → source joint name.
pub type JointOverrides = BTreeMap<String, String>;

/// Reads a joint-map TOML (`[joints]` table of body-model joint → file joint name).
///
/// # Errors
/// An unreadable file, bad TOML, or a key that is no body-model joint.
pub fn read_joint_map(path: &Path) -> Result<JointOverrides, BvhError> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        joints: BTreeMap<String, String>,
    }
    let text = std::fs::read_to_string(path).map_err(|e| BvhError::io(path, e))?;
    let f: File = toml::from_str(&text).map_err(|e| BvhError::format(path, "", e.to_string()))?;
    for k in f.joints.keys() {
        if !JOINT_NAMES.contains(&k.as_str()) {
            return Err(BvhError::format(
                path,
                format!("joints.{k}"),
                format!(
                    "no such body-model joint; the joints are {}",
                    JOINT_NAMES.join(", ")
                ),
            ));
        }
    }
    Ok(f.joints)
}

/// Maps a skeleton's joints to the body model's.
///
/// # Errors
/// A [`BvhError`] naming the body-model joints that could not be found, the names tried and the
/// file's joints; an override naming a joint the file lacks.
pub fn map_joints(
    bvh: &Bvh,
    path: &Path,
    overrides: &JointOverrides,
) -> Result<JointMap, BvhError> {
    let raw: Vec<String> = bvh.joints.iter().map(|j| j.name.clone()).collect();
    let (names, stripped) = strip_names(&raw);
    let tree = Tree::new(bvh, &names);
    let mut found = overridden(bvh, path, overrides)?;
    find_limbs(&tree, &mut found);
    find_pelvis(&tree, &mut found);
    check_found(&found, &raw, path)?;
    let sources = sources_of(&tree, &found, overrides);
    check_chains(&tree, &found, &raw, path)?;
    Ok(JointMap {
        sources,
        convention: convention_of(&raw, stripped.as_deref()),
        stripped,
    })
}

impl JointMap {
    /// The file joint names behind each body-model joint, as text (`Joint`, `a..b@t`, `tip(a)`).
    pub fn describe(&self, bvh: &Bvh) -> [String; NUM_JOINTS] {
        let name = |i: usize| bvh.joints[i].name.clone();
        self.sources.map(|s| match s {
            JointSource::Joint { index } => name(index),
            JointSource::Between { a, b, t, .. } => format!("{}..{}@{t:.2}", name(a), name(b)),
            JointSource::Tip { of } => format!("tip({})", name(of)),
        })
    }

    /// Whether a body-model joint is made up (not a joint of the file).
    pub fn is_made_up(&self, j: usize) -> bool {
        !matches!(self.sources[j], JointSource::Joint { .. })
    }

    /// Positions of the body-model joints from the file's joint positions and rotations (any
    /// frame; file units and axes).
    pub fn positions(&self, bvh: &Bvh, rot: &[Mat3], pos: &[Vec3]) -> [Vec3; NUM_JOINTS] {
        self.sources.map(|s| match s {
            JointSource::Joint { index } => pos[index],
            JointSource::Between { a, b, t, .. } => pos[a] + (pos[b] - pos[a]) * t,
            JointSource::Tip { of } => tip(bvh, of, rot, pos),
        })
    }

    /// Global rotations of the body-model joints from the file's.
    pub fn rotations(&self, rot: &[Mat3]) -> [Mat3; NUM_JOINTS] {
        self.sources.map(|s| match s {
            JointSource::Joint { index } | JointSource::Tip { of: index } => rot[index],
            JointSource::Between { a, b, rot_t, .. } => {
                if rot_t == 0.0 {
                    rot[a]
                } else {
                    slerp(&rot[a], &rot[b], rot_t)
                }
            }
        })
    }
}

/// The end of a joint's bone: its End Site, else the mean of its children, else the joint.
fn tip(bvh: &Bvh, of: usize, rot: &[Mat3], pos: &[Vec3]) -> Vec3 {
    if let Some(e) = bvh.joints[of].end_site {
        return pos[of] + rot[of] * e;
    }
    let kids: Vec<Vec3> = (0..bvh.joints.len())
        .filter(|&i| bvh.joints[i].parent == Some(of))
        .map(|i| pos[i])
        .collect();
    if kids.is_empty() {
        pos[of]
    } else {
        kids.iter().sum::<Vec3>() / kids.len() as f32
    }
}
