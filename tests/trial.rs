//! Whole-trial completion: gait events, the segment plan, stitching, and the files people open
//! (`trial.glb` through a glTF reader, `trial.bvh` through our BVH reader).

use std::path::Path;

use complete4d::body::BodyModel;
use complete4d::body::model::{JOINT_NAMES, PARENTS, Pose, forward_kinematics};
use complete4d::capture::cycles::plan;
use complete4d::capture::resample::DataSelection;
use complete4d::fit::FitOptions;
use complete4d::math::{Mat3, Vec3, na};
use complete4d::pipeline::{FitJob, run_fit_with};
use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob, run_with_truth};
use complete4d::{Capture, CaptureOptions};

use crate::common::fixture;

#[test]
fn detected_gait_events_agree_with_the_event_group_of_a_real_trial() {
    // Vicon's Foot Strike / Foot Off events of vicon_zerowire (100 Hz): every one found, within
    // 4 frames, median within 3 (measured 2.6 / 3.2 strikes, 1.3 / 2.8 offs).
    let a = complete4d::eval::events::compare(&fixture("c3d/vicon_zerowire.c3d")).unwrap();
    assert_eq!(a.reference, [5, 5]);
    assert_eq!(a.matched, a.reference, "{a:?}");
    for k in 0..2 {
        assert!(a.median_frames[k] <= 3.0, "{a:?}");
        assert!(a.max_frames[k] <= 4.0, "{a:?}");
    }
}

/// A 3.8 s simulated walk, markers every 10 ms, scans at 20 Hz with 300 points.
fn walk(out: &Path) -> complete4d::synth::SynthTruth {
    let mut rig = RigToml::default();
    rig.scanner.rate_hz = 20.0;
    rig.scanner.points_per_frame = 300;
    let job = SynthJob {
        motion: MotionSource::parse("gen:speed=1.2").unwrap(),
        body: SynthBody::Beta([0.3, -0.2, 0.1, 0.0, 0.0, 0.0, 0.1, 0.0]),
        rig,
        seed: 3,
        duration_s: 3.8,
        markers: true,
        truth_meshes: false,
        out: out.to_path_buf(),
    };
    run_with_truth(&job).unwrap().2
}

fn quat_matrix(q: [f32; 4]) -> Mat3 {
    let q = na::UnitQuaternion::from_quaternion(na::Quaternion::new(q[3], q[0], q[1], q[2]));
    *q.to_rotation_matrix().matrix()
}

#[test]
fn a_whole_trial_is_cut_stitched_and_written_as_files_people_open() {
    let dir = tempfile::tempdir().unwrap();
    let cap_dir = dir.path().join("capture");
    let truth = walk(&cap_dir);
    let truth_cycles = Capture::load(&cap_dir, &CaptureOptions::default())
        .unwrap()
        .segments;
    std::fs::remove_file(cap_dir.join("segments.toml")).unwrap();

    // The plan: gait cycles from the foot markers whose strikes match the truth cycles.
    let cap = Capture::load(&cap_dir, &CaptureOptions::default()).unwrap();
    let p = plan(&cap).unwrap();
    let starts = p.cycle_starts();
    assert!(starts.len() >= 2, "{p:?}");
    for c in &truth_cycles {
        if c.start_s > p.range_s[0] + 0.3 && c.end_s < p.range_s[1] - 0.3 {
            let near = starts
                .iter()
                .map(|s| (s - c.start_s).abs())
                .fold(f64::INFINITY, f64::min);
            // The truth cycles start at the left heel strike too.
            assert!(
                near < 0.06,
                "truth cycle at {} s: nearest {near} s",
                c.start_s
            );
        }
    }
    for w in p.segments.windows(2) {
        assert!(
            w[1].segment.start_s < w[0].segment.end_s,
            "segments overlap"
        );
    }

    // Fit (markers only, so the test stays short) and stitch.
    let out = dir.path().join("out");
    let job = FitJob {
        capture: cap_dir.clone(),
        out: out.clone(),
        segments: Vec::new(),
        options: FitOptions::default()
            .with_selection(DataSelection {
                scans: false,
                markers: true,
                ..Default::default()
            })
            .unwrap(),
        decoder: None,
        rate_hz: None,
    };
    let device = complete4d::backend::autodiff_device();
    let (decoder, _) = complete4d::decoder::load::shipped(&device).unwrap();
    let model = BodyModel::shipped().unwrap();
    let run = run_fit_with(&job, &decoder, &model, &|_, _, _| {}).unwrap();
    let outcomes = run.segments;
    assert!(run.trial.is_some());
    assert!(outcomes.iter().all(|o| o.error.is_none()), "{outcomes:?}");
    let trial = out.join("trial");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(trial.join("trial.json")).unwrap()).unwrap();

    // One mesh per scanner frame, named by its index, at the truth's place.
    let scans = cap.scans.as_ref().unwrap();
    let frames: Vec<_> = scans.frames.iter().collect();
    assert_eq!(report["frames"].as_u64(), Some(frames.len() as u64));
    let mut truth_poses = Vec::new();
    let mut errors = Vec::new();
    for f in &frames {
        let (m, _) = complete4d::io::ply::read_ply(
            &trial
                .join("meshes")
                .join(format!("frame_{:06}.ply", f.index)),
        )
        .unwrap();
        let t = truth.mesh_at(f.time_s);
        let e: f32 = m
            .points
            .iter()
            .zip(&t)
            .map(|(a, b)| (Vec3::from(*a) - Vec3::from(*b)).norm())
            .sum::<f32>()
            / t.len() as f32;
        errors.push(e);
        truth_poses.push(truth.motion.pose_at(f.time_s));
    }
    let worst = errors.iter().copied().fold(0.0f32, f32::max);
    eprintln!("stitched trial: worst frame {:.1} mm", worst * 1000.0);
    assert!(worst < 0.06, "worst frame {worst} m");

    // Where fits are joined no joint jumps further between frames than the truth's largest
    // frame-to-frame change; anywhere, not more than 5 % over it.
    let truth_joints = complete4d::trial::joint_positions(&truth.joints, &truth_poses);
    let (truth_jump, _) =
        complete4d::trial::largest_joint_jump(&complete4d::trial::joint_jumps(&truth_joints));
    let jump = report["largest_joint_jump_mm"].as_f64().unwrap() / 1000.0;
    let seam = report["largest_seam_jump_mm"].as_f64().unwrap() / 1000.0;
    eprintln!("largest joint jump {jump:.4} m, at seams {seam:.4} m, truth {truth_jump:.4} m");
    assert!(
        seam <= truth_jump,
        "seam jump {seam} m > truth {truth_jump} m"
    );
    assert!(
        jump <= 1.05 * truth_jump,
        "jump {jump} m > truth {truth_jump} m"
    );
    // The fastest joint (m/s) as the truth's within 15 %.
    let times: Vec<f64> = frames.iter().map(|f| f.time_s).collect();
    let (truth_fast, _, _) = complete4d::trial::fastest_joint(&truth_joints, &times).unwrap();
    let fast = report["fastest_joint_m_s"].as_f64().unwrap();
    let at = &report["fastest_joint_at"];
    eprintln!("fastest joint {fast:.2} m/s ({at}), truth {truth_fast:.2} m/s");
    assert!(
        (fast - truth_fast).abs() < 0.15 * truth_fast,
        "{fast} vs {truth_fast}"
    );
    assert!(
        at[0].as_str().is_some_and(|j| JOINT_NAMES.contains(&j)),
        "{at}"
    );

    // trial.glb through a glTF reader: one skinned mesh, one animation with a key per frame at
    // the frames' times; skinning its first keyframe reproduces the first mesh.
    let bytes = std::fs::read(trial.join("trial.glb")).unwrap();
    let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
    let blob = gltf.blob.as_deref().unwrap();
    let mesh = gltf.meshes().next().unwrap();
    let prim = mesh.primitives().next().unwrap();
    let reader = prim.reader(|_| Some(blob));
    let positions: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
    assert_eq!(positions.len(), model.num_vertices());
    let anim = gltf.animations().next().unwrap();
    let mut rotations: Vec<Vec<[f32; 4]>> = vec![Vec::new(); JOINT_NAMES.len()];
    let mut root_translation = Vec::new();
    let mut times = Vec::new();
    let joint_nodes: Vec<usize> = gltf
        .skins()
        .next()
        .unwrap()
        .joints()
        .map(|n| n.index())
        .collect();
    for ch in anim.channels() {
        let r = ch.reader(|_| Some(blob));
        times = r.read_inputs().unwrap().collect();
        let j = joint_nodes
            .iter()
            .position(|&n| n == ch.target().node().index())
            .unwrap();
        match r.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Rotations(q) => {
                rotations[j] = q.into_f32().collect();
            }
            gltf::animation::util::ReadOutputs::Translations(t) => {
                root_translation = t.collect();
            }
            _ => panic!("unexpected channel"),
        }
    }
    assert_eq!(times.len(), frames.len());
    for (t, f) in times.iter().zip(&frames) {
        assert!((*t as f64 - (f.time_s - frames[0].time_s)).abs() < 1e-4);
    }
    let beta: Vec<f32> = report["beta"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    let beta: [f32; 8] = beta.try_into().unwrap();
    let (_, rest_j) = model.rest(&beta);
    let pose = Pose {
        rotations: std::array::from_fn(|j| quat_matrix(rotations[j][0])),
        translation: Vec3::from(root_translation[0]) - Vec3::from(rest_j[0]),
    };
    let skel = forward_kinematics(&rest_j, &pose);
    let skinned = complete4d::body::model::skin(&positions, &model.weights, &skel);
    let (first, _) = complete4d::io::ply::read_ply(
        &trial
            .join("meshes")
            .join(format!("frame_{:06}.ply", frames[0].index)),
    )
    .unwrap();
    let d = skinned
        .iter()
        .zip(&first.points)
        .map(|(a, b)| (Vec3::from(*a) - Vec3::from(*b)).norm())
        .fold(0.0f32, f32::max);
    assert!(d < 1e-4, "glTF skinning differs from the mesh by {d} m");

    // trial.bvh through our reader: our joints' positions (cm, Y up) at every frame.
    let bvh = complete4d::io::bvh::read_bvh(&trial.join("trial.bvh")).unwrap();
    assert_eq!(bvh.num_frames(), frames.len());
    assert!((bvh.rate_hz() - 20.0).abs() < 1e-3);
    let up = complete4d::trial::to_y_up(Vec3::z());
    let names = complete4d::motion::retarget::MOTIONBUILDER_NAMES;
    for (k, f) in frames.iter().enumerate().step_by(7) {
        let (m, _) = complete4d::io::ply::read_ply(
            &trial
                .join("meshes")
                .join(format!("frame_{:06}.ply", f.index)),
        )
        .unwrap();
        let (_, pos) = bvh.global(k);
        // The pelvis and the feet against the mesh's own joints, recomputed from the glTF keys.
        let pose = Pose {
            rotations: std::array::from_fn(|j| quat_matrix(rotations[j][k])),
            translation: Vec3::from(root_translation[k]) - Vec3::from(rest_j[0]),
        };
        let skel = forward_kinematics(&rest_j, &pose);
        for (j, name) in names.iter().enumerate() {
            let b = bvh.index_of(name).unwrap();
            let p = up.transpose() * pos[b] / 100.0;
            assert!(
                (p - skel.joints[j]).norm() < 2e-3,
                "frame {k} joint {name}: {p:?} vs {:?}",
                skel.joints[j]
            );
        }
        assert_eq!(m.points.len(), model.num_vertices());
    }
    assert_eq!(PARENTS.len(), names.len());
}

#[test]
fn inspect_lists_the_segments_fit_would_use_and_why() {
    let inspect = |extra: &[&str]| -> Vec<u8> {
        crate::common::bin()
            .args(["-q", "inspect"])
            .args(extra)
            .arg(fixture("c3d/vicon_zerowire.c3d"))
            .assert()
            .success()
            .get_output()
            .stdout
            .clone()
    };
    let text = String::from_utf8(inspect(&[])).unwrap();
    assert!(text.contains("from the C3D EVENT group"), "{text}");
    assert!(text.contains("gait cycle, left foot strikes at"), "{text}");
    let v: serde_json::Value = serde_json::from_slice(&inspect(&["--json"])).unwrap();
    assert_eq!(v["plan"]["source"]["source"], "c3d_events");
    assert!(v["plan"]["segments"].as_array().unwrap().len() >= 2);
}

#[test]
fn frames_where_the_subject_is_out_of_view_are_left_out_of_the_plan_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let cap_dir = dir.path().join("capture");
    walk(&cap_dir);
    std::fs::remove_file(cap_dir.join("segments.toml")).unwrap();
    let mut cap = Capture::load(&cap_dir, &CaptureOptions::default()).unwrap();
    let full = plan(&cap).unwrap();
    assert!(full.left_out.is_empty(), "{:?}", full.left_out);
    // The subject walks in at 0.4 s (no marker before) and out from 3.5 s, where only the
    // first third of the markers stays in view.
    let m = cap.markers.as_mut().unwrap();
    let n = m.labels.len();
    let (mut first_in, mut last_in) = (None, 0);
    for f in 0..m.data.num_frames {
        let t = m.time_s(f);
        for p in 0..n {
            if t < 0.4 || (t > 3.5 && p >= n / 3) {
                m.data.valid[f * n + p] = false;
            }
        }
        if (0.4..=3.5).contains(&t) {
            first_in.get_or_insert(f);
            last_in = f;
        }
    }
    let first_in = first_in.unwrap();
    let (t0, t1) = (m.time_s(first_in), m.time_s(last_in));
    let p = plan(&cap).unwrap();
    assert_eq!(p.range_s, [t0, t1], "{:?}", p.left_out);
    assert!(p.segments.iter().all(|s| s.segment.start_s >= t0 - 1e-9));
    assert!(p.segments.iter().all(|s| s.segment.end_s <= t1 + 1e-9));
    assert!(!p.cycle_starts().is_empty(), "{p:?}");
    assert_eq!(p.left_out.len(), 2, "{:?}", p.left_out);
    assert_eq!(p.left_out[0].range_s[1], t0);
    assert_eq!(p.left_out[1].range_s[0], t1);
    let frame = |f: usize| u64::from(cap.markers.as_ref().unwrap().data.first_frame) + f as u64;
    let before = &p.left_out[0].reason;
    assert!(
        before.contains(&format!("C3D frames {}-{} ", frame(0), frame(first_in - 1))),
        "{before}"
    );
    assert!(p.left_out[1].reason.contains("leaving"), "{:?}", p.left_out);

    // No frame holds a marker at all: a clear error, not an empty plan.
    let m = cap.markers.as_mut().unwrap();
    m.data.valid.iter_mut().for_each(|v| *v = false);
    let e = plan(&cap).unwrap_err();
    assert!(e.contains("no frame of the C3D holds a used marker"), "{e}");
}

/// A scans-only capture of the sample's scans `frames` (10 Hz), without its markers.
fn scans_only(dir: &Path, frames: std::ops::Range<usize>) {
    std::fs::create_dir_all(dir.join("scans")).unwrap();
    for i in frames {
        let name = format!("scans/frame_{i:05}.ply");
        std::fs::copy(fixture("sample_capture").join(&name), dir.join(&name)).unwrap();
    }
    std::fs::write(
        dir.join("calib.toml"),
        "[scanner]\nrate_hz = 10\nunits = \"m\"\nup_axis = \"+z\"\n",
    )
    .unwrap();
}

#[test]
fn a_capture_shorter_than_a_segment_down_to_one_frame_is_fitted_and_its_frames_written() {
    for (frames, n) in [(4..7, 3usize), (5..6, 1)] {
        let dir = tempfile::tempdir().unwrap();
        scans_only(dir.path(), frames);
        let out = dir.path().join("out");
        crate::common::bin()
            .args(["-q", "fit"])
            .arg(dir.path())
            .args(["--refine", "50", "-o"])
            .arg(&out)
            .assert()
            .success();
        let trial: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("trial/trial.json")).unwrap()).unwrap();
        assert_eq!(trial["frames"].as_u64(), Some(n as u64), "{n} frames");
        let notes = trial["plan"]["notes"].to_string();
        assert!(
            notes.contains("less than the decoder's shortest segment"),
            "{notes}"
        );
        let meshes = std::fs::read_dir(out.join("trial/meshes")).unwrap().count();
        assert_eq!(meshes, n);
        // The body follows the scans it was given.
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("seg00_short/report.json")).unwrap())
                .unwrap();
        let res = report["scan_residuals"].as_array().unwrap();
        assert_eq!(res.len(), n);
        for r in res {
            let median = r["median_mm"].as_f64().unwrap();
            assert!(median < 25.0, "scan→mesh median {median} mm of {n} frames");
        }
    }
}
