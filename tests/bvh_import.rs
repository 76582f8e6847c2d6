//! BVH import for any humanoid skeleton: one generated snippet per naming convention (with the
//! convention's extra joints, missing joints and rig structure), units, axes, a joint map, an
//! unmappable skeleton and a Frame Time that contradicts the motion.

use std::fmt::Write as _;
use std::path::Path;

use complete4d::body::BodyModel;
use complete4d::body::model::JOINT_NAMES;
use complete4d::io::bvh::parse_bvh;
use complete4d::math::Mat3;
use complete4d::motion::retarget::{BvhImport, BvhUnits, retarget};

use crate::common::{bin, fixture};

/// One joint of a generated skeleton: name, parent, offset (cm, Y up, facing +Z, left +X), End
/// Site offset.
type J = (String, Option<usize>, [f32; 3], Option<[f32; 3]>);

/// A naming convention and rig structure.
struct Conv {
    name: &'static str,
    root: &'static str,
    /// A joint under the root that holds the legs (iClone `Pelvis`).
    leg_holder: Option<&'static str>,
    /// The legs hang off the first spine joint (3ds Max Biped).
    legs_on_spine: bool,
    spine: &'static [&'static str],
    neck: &'static [&'static str],
    head: &'static str,
    side: fn(bool, &str) -> String,
    hipjoint: Option<&'static str>,
    thigh: &'static str,
    knee: &'static str,
    ankle: &'static str,
    toe: Option<&'static str>,
    collar: Option<&'static str>,
    arm: &'static str,
    elbow: &'static str,
    wrist: &'static str,
    /// Joints hung under the wrist (fingers) and the thigh (twist bones): ignored.
    extras: &'static [&'static str],
}

fn skeleton(c: &Conv) -> Vec<J> {
    let mut j: Vec<J> = Vec::new();
    let add = |j: &mut Vec<J>, n: String, p: Option<usize>, o: [f32; 3], e: Option<[f32; 3]>| {
        j.push((n, p, o, e));
        j.len() - 1
    };
    let root = add(&mut j, c.root.to_string(), None, [0.0, 0.0, 0.0], None);
    let mut leg_parent = match c.leg_holder {
        Some(h) => add(&mut j, h.to_string(), Some(root), [0.0, 0.0, 0.0], None),
        None => root,
    };
    let mut top = if c.legs_on_spine { leg_parent } else { root };
    let seg = 50.0 / c.spine.len() as f32;
    for (k, s) in c.spine.iter().enumerate() {
        top = add(
            &mut j,
            s.to_string(),
            Some(top),
            [0.0, if k == 0 { 2.0 } else { seg }, 0.0],
            None,
        );
        if k == 0 && c.legs_on_spine {
            leg_parent = top;
        }
    }
    let chest = top;
    for (k, n) in c.neck.iter().enumerate() {
        top = add(
            &mut j,
            n.to_string(),
            Some(top),
            [0.0, if k == 0 { seg } else { 5.0 }, 0.0],
            None,
        );
    }
    add(
        &mut j,
        c.head.to_string(),
        Some(top),
        [0.0, 10.0, 0.0],
        Some([0.0, 20.0, 0.0]),
    );
    for left in [true, false] {
        let x = if left { 1.0 } else { -1.0 };
        let s = |p: &str| (c.side)(left, p);
        let mut p = leg_parent;
        let mut hip_off = [9.0 * x, -5.0, 0.0];
        if let Some(h) = c.hipjoint {
            p = add(&mut j, s(h), Some(p), [0.0, 0.0, 0.0], None);
            hip_off = [9.0 * x, -5.0, 0.0];
        }
        let thigh = add(&mut j, s(c.thigh), Some(p), hip_off, None);
        for e in c.extras.iter().filter(|e| e.contains("Twist")) {
            add(
                &mut j,
                s(e),
                Some(thigh),
                [0.0, -20.0, 0.0],
                Some([0.0, -5.0, 0.0]),
            );
        }
        let knee = add(&mut j, s(c.knee), Some(thigh), [0.0, -45.0, 0.0], None);
        let toe_at = [0.0, -6.0, 13.0];
        let ankle = add(
            &mut j,
            s(c.ankle),
            Some(knee),
            [0.0, -43.0, 0.0],
            c.toe.is_none().then_some(toe_at),
        );
        if let Some(t) = c.toe {
            add(&mut j, s(t), Some(ankle), toe_at, Some([0.0, 0.0, 6.0]));
        }
        let mut p = chest;
        if let Some(cl) = c.collar {
            p = add(&mut j, s(cl), Some(p), [3.0 * x, 0.0, 0.0], None);
        }
        let arm = add(&mut j, s(c.arm), Some(p), [14.0 * x, 0.0, 0.0], None);
        let elbow = add(&mut j, s(c.elbow), Some(arm), [28.0 * x, 0.0, 0.0], None);
        let wrist = add(&mut j, s(c.wrist), Some(elbow), [25.0 * x, 0.0, 0.0], None);
        for e in c.extras.iter().filter(|e| !e.contains("Twist")) {
            add(
                &mut j,
                s(e),
                Some(wrist),
                [8.0 * x, 0.0, 0.0],
                Some([3.0 * x, 0.0, 0.0]),
            );
        }
    }
    j
}

/// BVH text: the skeleton (offsets mapped by `axes`, scaled by `scale`), three frames: rest,
/// the joint named `bend` turned 30° about X, and the root moved.
fn bvh_text(
    j: &[J],
    scale: f32,
    axes: fn([f32; 3]) -> [f32; 3],
    bend: &str,
    frame_time: f32,
) -> String {
    let mut t = String::from("HIERARCHY\n");
    fn write(
        t: &mut String,
        j: &[J],
        i: usize,
        depth: usize,
        scale: f32,
        axes: fn([f32; 3]) -> [f32; 3],
    ) {
        let ind = "  ".repeat(depth);
        let o = axes(j[i].2).map(|v| v * scale);
        let kw = if depth == 0 { "ROOT" } else { "JOINT" };
        let _ = writeln!(
            t,
            "{ind}{kw} {}\n{ind}{{\n{ind}  OFFSET {} {} {}",
            j[i].0, o[0], o[1], o[2]
        );
        let ch = if depth == 0 {
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        } else {
            "CHANNELS 3 Zrotation Xrotation Yrotation"
        };
        let _ = writeln!(t, "{ind}  {ch}");
        for k in 0..j.len() {
            if j[k].1 == Some(i) {
                write(t, j, k, depth + 1, scale, axes);
            }
        }
        if let Some(e) = j[i].3 {
            let e = axes(e).map(|v| v * scale);
            let _ = writeln!(
                t,
                "{ind}  End Site\n{ind}  {{\n{ind}    OFFSET {} {} {}\n{ind}  }}",
                e[0], e[1], e[2]
            );
        }
        let _ = writeln!(t, "{ind}}}");
    }
    write(&mut t, j, 0, 0, scale, axes);
    let _ = writeln!(t, "MOTION\nFrames: 3\nFrame Time: {frame_time}");
    let hip = axes([0.0, 95.0, 0.0]).map(|v| v * scale);
    let step = axes([0.0, 95.0, 10.0]).map(|v| v * scale);
    for f in 0..3 {
        let mut row: Vec<f32> = Vec::new();
        let mut visit = vec![0usize];
        // Channel order is the file's (depth first).
        fn order(j: &[J], i: usize, out: &mut Vec<usize>) {
            out.push(i);
            for k in 0..j.len() {
                if j[k].1 == Some(i) {
                    order(j, k, out);
                }
            }
        }
        visit.clear();
        order(j, 0, &mut visit);
        for &i in &visit {
            if i == 0 {
                row.extend(if f == 2 { step } else { hip });
            }
            // Zrotation Xrotation Yrotation; the bend is about the file's X axis, which `axes`
            // leaves as X.
            row.extend([0.0, if f >= 1 && j[i].0 == bend { 30.0 } else { 0.0 }, 0.0]);
        }
        let _ = writeln!(
            t,
            "{}",
            row.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    t
}

fn angle_deg(a: &Mat3, b: &Mat3) -> f32 {
    let r = a.transpose() * b;
    (((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0))
        .acos()
        .to_degrees()
}

fn y_up(v: [f32; 3]) -> [f32; 3] {
    v
}

fn z_up(v: [f32; 3]) -> [f32; 3] {
    // Y up, facing +Z → Z up, facing −Y (X kept).
    [v[0], -v[2], v[1]]
}

fn conventions() -> Vec<Conv> {
    vec![
        Conv {
            name: "MotionBuilder (CMU)",
            root: "Hips",
            leg_holder: None,
            legs_on_spine: false,
            spine: &["LowerBack", "Spine", "Spine1"],
            neck: &["Neck", "Neck1"],
            head: "Head",
            side: |l, p| format!("{}{p}", if l { "Left" } else { "Right" }),
            hipjoint: None,
            thigh: "UpLeg",
            knee: "Leg",
            ankle: "Foot",
            toe: Some("ToeBase"),
            collar: Some("Shoulder"),
            arm: "Arm",
            elbow: "ForeArm",
            wrist: "Hand",
            extras: &["HandIndex1", "FingerBase"],
        },
        Conv {
            name: "3dsMax (cgspeed)",
            root: "Hips",
            leg_holder: None,
            legs_on_spine: false,
            spine: &["lowerback", "Chest", "Chest2"],
            neck: &["lowerneck", "Neck"],
            head: "Head",
            side: |l, p| format!("{}{p}", if l { "Left" } else { "Right" }),
            hipjoint: None,
            thigh: "Hip",
            knee: "Knee",
            ankle: "Ankle",
            toe: Some("Toe"),
            collar: Some("Collar"),
            arm: "Shoulder",
            elbow: "Elbow",
            wrist: "Wrist",
            extras: &["Fingers"],
        },
        Conv {
            name: "Daz (cgspeed), no toes",
            root: "hip",
            leg_holder: None,
            legs_on_spine: false,
            spine: &["abdomen", "chest"],
            neck: &["neck"],
            head: "head",
            side: |l, p| format!("{}{p}", if l { "l" } else { "r" }),
            hipjoint: Some("Buttock"),
            thigh: "Thigh",
            knee: "Shin",
            ankle: "Foot",
            toe: None,
            collar: Some("Collar"),
            arm: "Shldr",
            elbow: "ForeArm",
            wrist: "Hand",
            extras: &["Thumb1", "Index1"],
        },
        Conv {
            name: "Daz/Poser capitalised, no toes, no collars",
            root: "Hip",
            leg_holder: None,
            legs_on_spine: false,
            spine: &["Abdomen", "Chest"],
            neck: &["Neck"],
            head: "Head",
            side: |l, p| format!("{}{p}", if l { "Left" } else { "Right" }),
            hipjoint: None,
            thigh: "Hip",
            knee: "Knee",
            ankle: "Ankle",
            toe: None,
            collar: None,
            arm: "Shoulder",
            elbow: "Elbow",
            wrist: "Wrist",
            extras: &[],
        },
        Conv {
            name: "raw CMU ASF",
            root: "root",
            leg_holder: None,
            legs_on_spine: false,
            spine: &["lowerback", "upperback", "thorax"],
            neck: &["lowerneck", "upperneck"],
            head: "head",
            side: |l, p| format!("{}{p}", if l { "l" } else { "r" }),
            hipjoint: Some("hipjoint"),
            thigh: "femur",
            knee: "tibia",
            ankle: "foot",
            toe: Some("toes"),
            collar: Some("clavicle"),
            arm: "humerus",
            elbow: "radius",
            wrist: "wrist",
            extras: &["hand", "fingers", "thumb"],
        },
        Conv {
            name: "iClone CC_Base",
            root: "CC_Base_Hip",
            leg_holder: Some("CC_Base_Pelvis"),
            legs_on_spine: false,
            spine: &["CC_Base_Waist", "CC_Base_Spine01", "CC_Base_Spine02"],
            neck: &["CC_Base_NeckTwist01", "CC_Base_NeckTwist02"],
            head: "CC_Base_Head",
            side: |l, p| format!("CC_Base_{}_{p}", if l { "L" } else { "R" }),
            hipjoint: None,
            thigh: "Thigh",
            knee: "Calf",
            ankle: "Foot",
            toe: Some("ToeBase"),
            collar: Some("Clavicle"),
            arm: "Upperarm",
            elbow: "Forearm",
            wrist: "Hand",
            extras: &["ThighTwist01", "Mid1", "Thumb1"],
        },
        Conv {
            name: "Mixamo",
            root: "mixamorig:Hips",
            leg_holder: None,
            legs_on_spine: false,
            spine: &["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"],
            neck: &["mixamorig:Neck"],
            head: "mixamorig:Head",
            side: |l, p| format!("mixamorig:{}{p}", if l { "Left" } else { "Right" }),
            hipjoint: None,
            thigh: "UpLeg",
            knee: "Leg",
            ankle: "Foot",
            toe: Some("ToeBase"),
            collar: Some("Shoulder"),
            arm: "Arm",
            elbow: "ForeArm",
            wrist: "Hand",
            extras: &["HandThumb1", "HandIndex1"],
        },
        Conv {
            name: "MotionBuilder HumanIK",
            root: "Character1_Hips",
            leg_holder: None,
            legs_on_spine: false,
            spine: &["Character1_Spine", "Character1_Spine1"],
            neck: &["Character1_Neck"],
            head: "Character1_Head",
            side: |l, p| format!("Character1_{}{p}", if l { "Left" } else { "Right" }),
            hipjoint: None,
            thigh: "UpLeg",
            knee: "Leg",
            ankle: "Foot",
            toe: Some("ToeBase"),
            collar: Some("Shoulder"),
            arm: "Arm",
            elbow: "ForeArm",
            wrist: "Hand",
            extras: &[],
        },
        Conv {
            name: "Bandai-Namco",
            root: "joint_Root",
            leg_holder: Some("Hips"),
            legs_on_spine: false,
            spine: &["Spine", "Chest"],
            neck: &["Neck"],
            head: "Head",
            side: |l, p| format!("{p}_{}", if l { "L" } else { "R" }),
            hipjoint: None,
            thigh: "UpperLeg",
            knee: "LowerLeg",
            ankle: "Foot",
            toe: Some("Toes"),
            collar: Some("Shoulder"),
            arm: "UpperArm",
            elbow: "LowerArm",
            wrist: "Hand",
            extras: &[],
        },
        Conv {
            name: "3ds Max Biped",
            root: "Bip01",
            leg_holder: Some("Bip01 Pelvis"),
            legs_on_spine: true,
            spine: &["Bip01 Spine", "Bip01 Spine1", "Bip01 Spine2"],
            neck: &["Bip01 Neck"],
            head: "Bip01 Head",
            side: |l, p| format!("Bip01 {} {p}", if l { "L" } else { "R" }),
            hipjoint: None,
            thigh: "Thigh",
            knee: "Calf",
            ankle: "Foot",
            toe: Some("Toe0"),
            collar: Some("Clavicle"),
            arm: "UpperArm",
            elbow: "Forearm",
            wrist: "Hand",
            extras: &["Finger0"],
        },
    ]
}

#[test]
fn every_convention_maps_its_joints_and_bends_the_right_knee() {
    let model = BodyModel::shipped().unwrap();
    for c in conventions() {
        let j = skeleton(&c);
        let bend = (c.side)(true, c.knee);
        // Bandai's root is the floor point; the body hangs from Hips.
        let text = bvh_text(&j, 1.0, y_up, &bend, 1.0 / 120.0);
        let path = Path::new("snippet.bvh");
        let bvh = parse_bvh(&text, path).unwrap_or_else(|e| panic!("{}: {e}", c.name));
        let r = retarget(&bvh, path, &model, &BvhImport::default())
            .unwrap_or_else(|e| panic!("{}: {e}", c.name));
        let got = r.map.describe(&bvh);
        let at = |n: &str| got[JOINT_NAMES.iter().position(|x| *x == n).unwrap()].clone();
        let s = |p: &str| (c.side)(true, p);
        let pelvis = match (c.leg_holder, c.legs_on_spine) {
            (Some(h), _) => h.to_string(),
            (None, _) => c.root.to_string(),
        };
        assert_eq!(at("pelvis"), pelvis, "{}", c.name);
        assert_eq!(at("left_hip"), s(c.thigh), "{}", c.name);
        assert_eq!(at("right_knee"), (c.side)(false, c.knee), "{}", c.name);
        assert_eq!(at("left_ankle"), s(c.ankle), "{}", c.name);
        let toe = c.toe.map_or_else(|| format!("tip({})", s(c.ankle)), s);
        assert_eq!(at("left_foot"), toe, "{}", c.name);
        assert_eq!(at("left_shoulder"), s(c.arm), "{}", c.name);
        assert_eq!(at("left_elbow"), s(c.elbow), "{}", c.name);
        assert_eq!(at("left_wrist"), s(c.wrist), "{}", c.name);
        assert_eq!(at("head"), c.head, "{}", c.name);
        assert_eq!(at("neck"), c.neck[0], "{}", c.name);
        let collar = c.collar.map_or_else(
            || format!("{}..{}@0.50", c.spine[c.spine.len() - 1], s(c.arm)),
            s,
        );
        assert_eq!(at("left_collar"), collar, "{}", c.name);
        assert_eq!(at("spine1"), c.spine[0], "{}", c.name);
        assert_eq!(at("spine3"), c.spine[c.spine.len() - 1], "{}", c.name);
        if c.spine.len() == 2 {
            assert!(
                r.map.is_made_up(6),
                "{}: spine2 made up between the two",
                c.name
            );
        }
        // The file's left knee bends 30° at frame 1; the model's left knee follows, the right one
        // stays.
        let rot = &r.motion.rotations;
        let left = angle_deg(&rot[0][4], &rot[1][4]);
        let right = angle_deg(&rot[0][5], &rot[1][5]);
        assert!(
            (left - 30.0).abs() < 0.5 && right < 0.5,
            "{}: knees {left} {right}",
            c.name
        );
        assert_eq!(r.unit_m, 0.01, "{}: centimetres from the height", c.name);
        assert!(r.warnings.is_empty(), "{}: {:?}", c.name, r.warnings);
    }
}

#[test]
fn units_and_up_axis_come_from_the_skeleton() {
    let model = BodyModel::shipped().unwrap();
    let c = &conventions()[0];
    let j = skeleton(c);
    let path = Path::new("snippet.bvh");
    let reference = {
        let bvh = parse_bvh(&bvh_text(&j, 1.0, y_up, "LeftLeg", 0.01), path).unwrap();
        retarget(&bvh, path, &model, &BvhImport::default()).unwrap()
    };
    // (scale, axes, expected metres per unit, expected up)
    type Case = (f32, fn([f32; 3]) -> [f32; 3], f32, &'static str);
    let cases: [Case; 4] = [
        (0.01, y_up, 1.0, "+Y"),
        (10.0, y_up, 0.001, "+Y"),
        (1.0 / 2.54, y_up, 0.0254, "+Y"),
        (1.0, z_up, 0.01, "+Z"),
    ];
    for (scale, axes, unit, up) in cases {
        let bvh = parse_bvh(&bvh_text(&j, scale, axes, "LeftLeg", 0.01), path).unwrap();
        let r = retarget(&bvh, path, &model, &BvhImport::default()).unwrap();
        assert!(
            (r.unit_m - unit).abs() < 1e-6,
            "scale {scale}: {} m per unit",
            r.unit_m
        );
        assert_eq!(r.up, up);
        // The same motion whatever the units and axes.
        for f in 0..3 {
            for k in 0..22 {
                assert!(
                    angle_deg(&r.motion.rotations[f][k], &reference.motion.rotations[f][k]) < 0.2,
                    "scale {scale} up {up}: frame {f} joint {k}: {}°",
                    angle_deg(&r.motion.rotations[f][k], &reference.motion.rotations[f][k])
                );
            }
            assert!((r.motion.translation[f] - reference.motion.translation[f]).norm() < 1e-3);
        }
    }
    // Given units win.
    let bvh = parse_bvh(&bvh_text(&j, 1.0, y_up, "LeftLeg", 0.01), path).unwrap();
    let opts = BvhImport {
        units: BvhUnits::Scale(0.02),
        ..Default::default()
    };
    assert_eq!(retarget(&bvh, path, &model, &opts).unwrap().unit_m, 0.02);
}

#[test]
fn an_unmappable_skeleton_names_the_missing_joints_and_a_joint_map_imports_it() {
    let model = BodyModel::shipped().unwrap();
    let mut j = skeleton(&conventions()[0]);
    // Anonymous bones for the legs and arms.
    let anon = ["UpLeg", "Leg", "Foot", "ToeBase", "Arm", "ForeArm", "Hand"];
    let mut renamed = Vec::new();
    for (i, b) in j.iter_mut().enumerate() {
        if anon
            .iter()
            .any(|a| b.0 == format!("Left{a}") || b.0 == format!("Right{a}"))
        {
            renamed.push((b.0.clone(), format!("Bone{i:03}")));
            b.0 = format!("Bone{i:03}");
        }
    }
    let knee = renamed.iter().find(|r| r.0 == "LeftLeg").unwrap().1.clone();
    let text = bvh_text(&j, 1.0, y_up, &knee, 0.01);
    let path = Path::new("anonymous.bvh");
    let bvh = parse_bvh(&text, path).unwrap();
    let e = retarget(&bvh, path, &model, &BvhImport::default())
        .unwrap_err()
        .to_string();
    for needle in [
        "anonymous.bvh",
        "left_hip",
        "right_wrist",
        "upleg/upperleg/thigh",
        "Bone0",
        "--joint-map",
    ] {
        assert!(e.contains(needle), "{needle} missing in: {e}");
    }
    // The binary: a clear error, exit 2, and the joint map that fixes it.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("anonymous.bvh");
    std::fs::write(&file, &text).unwrap();
    bin()
        .args(["inspect", file.to_str().unwrap()])
        .assert()
        .code(2)
        .stderr(predicates::str::contains("cannot map the body joints"));
    let ours = |n: &str| match n {
        "LeftUpLeg" => "left_hip",
        "RightUpLeg" => "right_hip",
        "LeftLeg" => "left_knee",
        "RightLeg" => "right_knee",
        "LeftFoot" => "left_ankle",
        "RightFoot" => "right_ankle",
        "LeftToeBase" => "left_foot",
        "RightToeBase" => "right_foot",
        "LeftArm" => "left_shoulder",
        "RightArm" => "right_shoulder",
        "LeftForeArm" => "left_elbow",
        "RightForeArm" => "right_elbow",
        "LeftHand" => "left_wrist",
        _ => "right_wrist",
    };
    let mut toml = String::from("[joints]\n");
    for (old, new) in &renamed {
        let _ = writeln!(toml, "{} = \"{new}\"", ours(old));
    }
    let map = dir.path().join("map.toml");
    std::fs::write(&map, &toml).unwrap();
    let out = bin()
        .args([
            "inspect",
            file.to_str().unwrap(),
            "--joint-map",
            map.to_str().unwrap(),
            "--json",
        ])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["kind"], "bvh");
    let mapping = v["mapping"].as_array().unwrap();
    assert_eq!(mapping[4]["joint"], "left_knee");
    assert_eq!(mapping[4]["source"], knee.as_str());
    // A joint map naming a joint the file lacks.
    std::fs::write(&map, "[joints]\nleft_knee = \"NoSuchBone\"\n").unwrap();
    bin()
        .args([
            "inspect",
            file.to_str().unwrap(),
            "--joint-map",
            map.to_str().unwrap(),
        ])
        .assert()
        .code(2)
        .stderr(predicates::str::contains("NoSuchBone"));
}

#[test]
fn a_frame_time_that_contradicts_the_motion_is_reported_and_can_be_overridden() {
    let model = BodyModel::shipped().unwrap();
    let p = fixture("bvh/02_01.bvh");
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("Frame Time: 0.008333", "Frame Time: 0.04");
    let bvh = parse_bvh(&text, &p).unwrap();
    let r = retarget(&bvh, &p, &model, &BvhImport::default()).unwrap();
    assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
    assert!(
        r.warnings[0].contains("--bvh-rate 120"),
        "{}",
        r.warnings[0]
    );
    let opts = BvhImport {
        rate_hz: Some(120.0),
        ..Default::default()
    };
    let fixed = retarget(&bvh, &p, &model, &opts).unwrap();
    assert!(fixed.warnings.is_empty());
    assert_eq!(fixed.motion.rate_hz, 120.0);
    // As declared, the real file has nothing to doubt.
    let real = retarget(
        &parse_bvh(&std::fs::read_to_string(&p).unwrap(), &p).unwrap(),
        &p,
        &model,
        &BvhImport::default(),
    )
    .unwrap();
    assert!(real.warnings.is_empty(), "{:?}", real.warnings);
}

#[test]
fn inspect_reports_speed_and_stance_foot_travel_of_a_real_clip() {
    let out = bin()
        .args([
            "inspect",
            fixture("bvh/02_01.bvh").to_str().unwrap(),
            "--json",
        ])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["convention"], "MotionBuilder");
    let c = &v["check"];
    let (src, ours) = (
        c["source_speed_legs_s"].as_f64().unwrap(),
        c["speed_legs_s"].as_f64().unwrap(),
    );
    assert!(
        (src - ours).abs() < 0.02 * src,
        "speed in leg lengths per second kept: {src} vs {ours}"
    );
    let stride = c["stride_s"].as_f64().unwrap();
    assert!((1.0..1.2).contains(&stride), "stride {stride} s");
    assert!(c["source_skate_mm"].as_f64().unwrap() > 0.0 && c["skate_mm"].as_f64().unwrap() > 0.0);
}

#[test]
fn real_clips_of_other_conventions_import() {
    let model = BodyModel::shipped().unwrap();
    // file, convention, made-up joints, stride (s) range
    let cases = [
        (
            "bvh/cmu_daz_07_01.bvh",
            "Daz/Poser",
            vec!["spine2", "left_foot", "right_foot"],
            Some((1.0, 1.12)),
        ),
        (
            "bvh/mass_walk.bvh",
            "MotionBuilder HumanIK",
            vec!["spine2"],
            None,
        ),
    ];
    for (f, convention, made_up, stride) in cases {
        let p = fixture(f);
        let bvh = complete4d::io::bvh::read_bvh(&p).unwrap();
        let r = retarget(&bvh, &p, &model, &BvhImport::default()).unwrap();
        assert_eq!(r.family, convention, "{f}");
        let got: Vec<&str> = (0..22)
            .filter(|&j| r.map.is_made_up(j))
            .map(|j| JOINT_NAMES[j])
            .collect();
        assert_eq!(got, made_up, "{f}");
        assert_eq!(r.unit_m, 0.01, "{f}");
        let c = complete4d::motion::bvh_check::ClipCheck::of(&bvh, &r, &model);
        assert!(
            (c.speed_legs_s - c.source_speed_legs_s).abs() < 0.02 * c.source_speed_legs_s,
            "{f}: speed in leg lengths per second {} vs source {}",
            c.speed_legs_s,
            c.source_speed_legs_s
        );
        assert!(c.speed_m_s > 1.0, "{f}: a walk ({} m/s)", c.speed_m_s);
        if let Some((lo, hi)) = stride {
            let s = c.stride_s.unwrap();
            assert!((lo..hi).contains(&s), "{f}: stride {s} s");
            assert!(c.cycles >= 1, "{f}: gait cycles found");
        }
        assert!(r.warnings.is_empty(), "{f}: {:?}", r.warnings);
    }
}
