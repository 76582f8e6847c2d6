//! Any labelled marker set: labels no set knows are attached to the body, a subject's marker
//! placement is calibrated, and labels that map to nothing give an error naming them.

use std::path::Path;

use complete4d::body::BodyModel;
use complete4d::body::markers::MarkerSet;
use complete4d::body::surface::closest_point;
use complete4d::capture::marker_cycles::cycles_from_markers;
use complete4d::fit::{FitOptions, SegmentFit, fit_segment};
use complete4d::math::Vec3;
use complete4d::subject::{
    CALIBRATION_PASSES, CALIBRATION_PLACEMENT, SubjectJob, calibrate, calibrate_segment,
};
use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob, run_with_truth};
use complete4d::warnings::Warnings;
use complete4d::{Capture, CaptureOptions};

use predicates::prelude::*;

use crate::common::{bin, fixture, markers_only};

/// The sample capture copied to `dir` with `extra` appended to its calib.toml (the `[mocap]`
/// table is its last).
fn sample_with(dir: &Path, extra: &str) {
    let src = fixture("sample_capture");
    for f in ["markers.c3d", "segments.toml"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    let calib = std::fs::read_to_string(src.join("calib.toml")).unwrap();
    std::fs::write(dir.join("calib.toml"), format!("{calib}{extra}\n")).unwrap();
}

fn fit_first(dir: &Path, opts: &FitOptions) -> Result<SegmentFit, complete4d::Error> {
    let cap = Capture::load(dir, &CaptureOptions::default())?;
    let device = complete4d::backend::autodiff_device();
    let (decoder, _) = complete4d::decoder::load::shipped(&device).unwrap();
    let model = BodyModel::shipped().unwrap();
    fit_segment(
        &cap,
        &cap.segments[0],
        opts,
        &decoder,
        &model,
        &mut Warnings::new(),
    )
}

/// Rest positions under `beta` of `labels` in `set`.
fn rest_of(set: &MarkerSet, labels: &[&str], beta: &[f32; 8], model: &BodyModel) -> Vec<Vec3> {
    let (rest, _) = model.rest(beta);
    let all = set.rest_positions(&rest);
    labels
        .iter()
        .map(|l| Vec3::from(all[set.index_of(l).unwrap()]))
        .collect()
}

#[test]
fn unknown_labels_are_attached_near_their_truth() {
    // The sample's LKNE and RANK renamed to labels no set or dictionary knows.
    let dir = tempfile::tempdir().unwrap();
    sample_with(
        dir.path(),
        "label_map = { LKNE = \"WAND7\", RANK = \"CLUSTER_B2\" }",
    );
    let fit = fit_first(dir.path(), &markers_only()).unwrap();
    let set = fit.marker_set.as_ref().unwrap();
    let model = BodyModel::shipped().unwrap();
    let q16 = MarkerSet::resolve("qualisys16", Path::new("."), model.num_vertices()).unwrap();
    let truth = rest_of(&q16, &["LKNE", "RANK"], &fit.beta, &model);
    let got = rest_of(set, &["WAND7", "CLUSTER_B2"], &fit.beta, &model);
    for (i, l) in ["WAND7", "CLUSTER_B2"].iter().enumerate() {
        let k = set.index_of(l).unwrap();
        assert!(
            fit.marker_sources[k].starts_with("attached"),
            "{l}: {}",
            fit.marker_sources[k]
        );
        let d = (got[i] - truth[i]).norm() * 1000.0;
        eprintln!(
            "{l}: attached {d:.1} mm from its truth ({})",
            fit.marker_sources[k]
        );
        assert!(d < 15.0, "{l}: {d:.1} mm from its truth");
    }
    // Switched off, they are ignored.
    let mut off = markers_only();
    off.markers.attach = false;
    let fit = fit_first(dir.path(), &off).unwrap();
    assert!(fit.marker_set.unwrap().index_of("WAND7").is_none());
}

#[test]
fn labels_that_map_to_nothing_give_an_error_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let names = [
        "HEAD", "C7", "STRN", "SACR", "LSHO", "RSHO", "LWRI", "RWRI", "LASI", "RASI", "LKNE",
        "RKNE", "LANK", "RANK", "LTOE", "RTOE",
    ];
    let map: Vec<String> = names
        .iter()
        .enumerate()
        .map(|(i, n)| format!("{n} = \"PT{i:02}\""))
        .collect();
    sample_with(dir.path(), &format!("label_map = {{ {} }}", map.join(", ")));
    // The calib names qualisys16; the renamed labels are in neither it nor the dictionary.
    let e = fit_first(dir.path(), &markers_only())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("PT00") && e.contains("PT15") && e.contains("dictionary"),
        "{e}"
    );
    bin()
        .args(["fit", "--no-scans", "-o"])
        .arg(dir.path().join("out"))
        .arg(dir.path())
        .assert()
        .failure()
        .stderr(predicates::str::contains("PT07"));
    assert!(!dir.path().join("out").join("cycle_01").exists());
}

/// A simulated 1.2 s walk (seed 3, β (0.3, −0.2, 0.1, 0, …)) whose markers are `set`, written
/// as `name`.toml and named in the rig: (its folder's holder, the capture folder, the truth).
fn walk_with_set(
    set: &MarkerSet,
    name: &str,
) -> (
    tempfile::TempDir,
    std::path::PathBuf,
    complete4d::synth::SynthTruth,
) {
    let dir = tempfile::tempdir().unwrap();
    let set_path = dir.path().join(format!("{name}.toml"));
    std::fs::write(&set_path, set.to_toml(name).unwrap()).unwrap();
    let mut rig = RigToml::default();
    rig.mocap.marker_set = set_path.display().to_string();
    let cap_dir = dir.path().join("cap");
    let job = SynthJob {
        motion: MotionSource::parse("gen:speed=1.2").unwrap(),
        body: SynthBody::Beta([0.3, -0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]),
        rig,
        seed: 3,
        duration_s: 1.2,
        markers: true,
        truth_meshes: false,
        out: cap_dir.clone(),
    };
    let (_, _, truth) = run_with_truth(&job).unwrap();
    (dir, cap_dir, truth)
}

/// A simulated capture (1.2 s) of a subject whose knee, ankle, shoulder and toe markers sit 25–45
/// mm from where `set` puts them and whose right knee marker is on an 80 mm wand: (its folder's
/// holder, the capture folder, the set's rule, the subject's true placement).
fn moved_subject_capture(
    set: &str,
    model: &BodyModel,
) -> (tempfile::TempDir, std::path::PathBuf, MarkerSet, MarkerSet) {
    let rule = MarkerSet::resolve(set, Path::new("."), model.num_vertices()).unwrap();
    let rest = &model.v_template;
    let mut truth = rule.clone();
    let moves: [(&str, [f32; 3]); 4] = [
        ("LKNE", [0.0, -0.03, 0.02]),
        ("RANK", [0.0, 0.025, 0.0]),
        ("LSHO", [0.0, 0.03, -0.02]),
        ("RTOE", [0.0, -0.01, 0.04]),
    ];
    let at_rest = rule.rest_positions(rest);
    for (l, d) in moves {
        let i = rule.index_of(l).unwrap();
        let p = Vec3::from(at_rest[i]) + Vec3::from(d);
        let s = closest_point(rest, &model.faces, &p, |_| true).unwrap();
        truth.markers[i].vertices = s.vertices;
        truth.markers[i].weights = s.weights;
    }
    let rk = rule.index_of("RKNE").unwrap();
    truth.markers[rk].offset_m = 0.08;
    let (dir, cap_dir, _) = walk_with_set(&truth, "subject_truth");
    (dir, cap_dir, rule, truth)
}

/// Calibrates the subject of [`moved_subject_capture`] with `passes` calibration passes on its
/// first gait cycle; per label: (from the rule, from the calibration) in mm, both against the
/// truth under the fitted shape.
fn calibrate_moved_subject(set: &str, passes: usize) -> Vec<(String, f32, f32)> {
    let model = BodyModel::shipped().unwrap();
    let (_dir, cap_dir, rule, truth) = moved_subject_capture(set, &model);
    // The capture's calib names the truth set: calibrate from the rule set instead.
    let mut opts = markers_only();
    opts.markers.set = Some(set.into());
    opts.placement.weight = Some(CALIBRATION_PLACEMENT);
    let cap = Capture::load(&cap_dir, &CaptureOptions::default()).unwrap();
    let device = complete4d::backend::autodiff_device();
    let (decoder, _) = complete4d::decoder::load::shipped(&device).unwrap();
    let c = calibrate_segment(
        &cap,
        &cap.segments[0],
        &opts,
        passes,
        &decoder,
        &model,
        &mut Warnings::new(),
    )
    .unwrap();
    let cal = c.set.unwrap();
    let beta = c.fit.beta;
    let labels: Vec<&str> = rule.markers.iter().map(|m| m.label.as_str()).collect();
    let (t, r, c) = (
        rest_of(&truth, &labels, &beta, &model),
        rest_of(&rule, &labels, &beta, &model),
        rest_of(&cal, &labels, &beta, &model),
    );
    labels
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let (er, ec) = ((r[i] - t[i]).norm() * 1000.0, (c[i] - t[i]).norm() * 1000.0);
            eprintln!("{set} {l}: rule {er:.1} mm, calibrated {ec:.1} mm from the truth");
            (l.to_string(), er, ec)
        })
        .collect()
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

#[test]
fn calibration_recovers_markers_placed_off_the_rule() {
    // Plug-in Gait (39 markers): the first pass's outliers relaxed, two passes recover every
    // moved marker to 5 mm and keep the others where they are (measured: moved median 1.8 mm,
    // worst 4.4, the others' median 1.6; without the relaxation 4.6 / 10.1 (the wand) / 3.6).
    let pg = calibrate_moved_subject("plugin_gait", CALIBRATION_PASSES);
    let moved: Vec<&(String, f32, f32)> = pg.iter().filter(|m| m.1 > 10.0).collect();
    assert_eq!(moved.len(), 5, "{moved:?}");
    let moved_median = median(moved.iter().map(|m| m.2).collect());
    let moved_worst = moved.iter().map(|m| m.2).fold(0.0, f32::max);
    let still_median = median(pg.iter().filter(|m| m.1 <= 10.0).map(|m| m.2).collect());
    eprintln!(
        "plugin_gait: moved markers median {moved_median:.1} mm, worst {moved_worst:.1} mm (rule 15–71 mm); others median {still_median:.1} mm"
    );
    assert!(moved_median <= 5.0, "moved median {moved_median} mm");
    assert!(moved_worst <= 5.0, "moved worst {moved_worst} mm");
    assert!(
        still_median <= 5.0,
        "other markers median {still_median} mm"
    );
    // qualisys16: one marker on most segments, so a marker's move along the surface is nearly a
    // joint-angle offset; still far nearer than the rule.
    let q16 = calibrate_moved_subject("qualisys16", CALIBRATION_PASSES);
    let worst = |k: fn(&(String, f32, f32)) -> f32| {
        q16.iter().filter(|m| m.1 > 20.0).map(k).fold(0.0, f32::max)
    };
    let (rule, cal) = (worst(|m| m.1), worst(|m| m.2));
    eprintln!("qualisys16: moved markers: rule up to {rule:.1} mm, calibrated up to {cal:.1} mm");
    assert!(rule > 20.0);
    assert!(
        cal < 0.4 * rule,
        "calibration did not recover the moved markers"
    );
}

#[test]
fn a_subject_file_says_which_markers_the_calibration_moved() {
    // The whole `subject` path (`calibrate`) on the simulated subject: the five markers placed off
    // the rule are the five it moved most, the wand's (70 mm off the rule) the most of all.
    let model = BodyModel::shipped().unwrap();
    let (_dir, cap_dir, _, _) = moved_subject_capture("plugin_gait", &model);
    let job = SubjectJob {
        captures: vec![cap_dir],
        segments: Vec::new(),
        cycles: 1,
        options: {
            let mut o = markers_only();
            o.markers.set = Some("plugin_gait".into());
            o
        },
        placement: CALIBRATION_PLACEMENT,
        name: "moved".into(),
        passes: CALIBRATION_PASSES,
    };
    let device = complete4d::backend::autodiff_device();
    let (decoder, _) = complete4d::decoder::load::shipped(&device).unwrap();
    let set = calibrate(&job, &decoder, &model, &mut Warnings::new()).unwrap();
    let moved = &set.calibration.as_ref().unwrap().moved_mm;
    assert_eq!(moved.len(), set.markers.len());
    let mut order: Vec<(&String, &f64)> = moved.iter().collect();
    order.sort_by(|a, b| b.1.total_cmp(a.1));
    eprintln!("moved most: {:?}", &order[..7]);
    assert_eq!(order[0].0, "RKNE");
    assert!(*order[0].1 > 40.0, "{order:?}");
    let mut top: Vec<&str> = order[..5].iter().map(|(l, _)| l.as_str()).collect();
    top.sort();
    assert_eq!(top, ["LKNE", "LSHO", "RANK", "RKNE", "RTOE"], "{order:?}");
    // The wand is among the first pass's outliers, and the record says so.
    let relaxed = &set.calibration.as_ref().unwrap().relaxed;
    eprintln!("relaxed: {relaxed:?}");
    assert!(relaxed.iter().any(|l| l == "RKNE"), "{relaxed:?}");
}

#[test]
fn a_subject_file_is_written_reused_and_refused_with_too_few_markers() {
    let dir = tempfile::tempdir().unwrap();
    let subject = dir.path().join("anna.toml");
    bin()
        .args(["-q", "subject"])
        .arg(fixture("sample_capture"))
        .arg("-o")
        .arg(&subject)
        .assert()
        .success()
        .stdout(predicates::str::contains(
            "16 markers from 1 segments (2 passes)",
        ));
    let model = BodyModel::shipped().unwrap();
    let set = MarkerSet::resolve(
        &subject.display().to_string(),
        Path::new("."),
        model.num_vertices(),
    )
    .unwrap();
    let beta = set.beta.expect("the subject's shape");
    let cal = set.calibration.as_ref().unwrap();
    assert_eq!(cal.segments.len(), 1);
    assert_eq!(cal.passes, CALIBRATION_PASSES);
    assert_eq!(cal.residual_mm.len(), 16);
    assert!(
        cal.residual_mm.values().all(|r| *r < 20.0),
        "{:?}",
        cal.residual_mm
    );
    // Reused: the fit starts from the subject's β and its prior pulls there.
    let mut opts = markers_only();
    opts.markers.set = Some(subject.display().to_string());
    let fit = fit_first(&fixture("sample_capture"), &opts).unwrap();
    let d: f32 = fit
        .beta
        .iter()
        .zip(beta)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f32>()
        .sqrt();
    eprintln!("β moved {d:.3} from the subject's");
    assert!(d < 0.1, "β moved {d} from the subject's");
    bin()
        .args(["-q", "fit", "--no-scans", "--subject"])
        .arg(&subject)
        .arg(fixture("sample_capture"))
        .arg("-o")
        .arg(dir.path().join("fit"))
        .assert()
        .success();
    // A relative path is the working folder's, not the capture's.
    bin()
        .current_dir(dir.path())
        .args([
            "-q",
            "fit",
            "--no-scans",
            "--subject",
            "anna.toml",
            "-o",
            "rel",
        ])
        .arg(fixture("sample_capture"))
        .assert()
        .success();
    assert!(dir.path().join("rel/cycle_01/markers_fitted.c3d").is_file());
    // A marker set without β is not a subject file.
    bin()
        .args(["fit", "--subject"])
        .arg(fixture("../models/body/markers/qualisys16.toml"))
        .arg(fixture("sample_capture"))
        .arg("-o")
        .arg(dir.path().join("no"))
        .assert()
        .code(2)
        .stderr(predicates::str::contains("not a subject file"));
    // Three usable markers: refused, saying so.
    let few = tempfile::tempdir().unwrap();
    let names = [
        "HEAD", "C7", "STRN", "SACR", "LSHO", "RSHO", "LWRI", "RWRI", "LASI", "RASI", "LKNE",
        "RKNE", "LANK",
    ];
    let map: Vec<String> = names
        .iter()
        .enumerate()
        .map(|(i, n)| format!("{n} = \"PT{i:02}\""))
        .collect();
    sample_with(few.path(), &format!("label_map = {{ {} }}", map.join(", ")));
    bin()
        .args(["subject", "--no-attach"])
        .arg(few.path())
        .arg("-o")
        .arg(few.path().join("s.toml"))
        .assert()
        .code(2)
        .stderr(
            predicates::str::contains("3 usable markers")
                .and(predicates::str::contains("at least 4")),
        );
    assert!(!few.path().join("s.toml").exists());
}

#[test]
fn markers_fitted_fills_the_labels_of_the_set_the_input_lacks() {
    let dir = tempfile::tempdir().unwrap();
    sample_with(dir.path(), "");
    let mut opts = markers_only();
    opts.markers.exclude = vec!["RTOE".into()];
    let fit = fit_first(dir.path(), &opts).unwrap();
    assert!(fit.marker_set.as_ref().unwrap().index_of("RTOE").is_none());
    let cap = Capture::load(dir.path(), &CaptureOptions::default()).unwrap();
    let model = BodyModel::shipped().unwrap();
    let fm = complete4d::report::markers_fitted::fitted_markers(&fit, &cap, &model).unwrap();
    assert_eq!(fm.labels.len(), 16);
    assert!(fm.labels.iter().any(|l| l == "RTOE"));
}

#[test]
fn eval_real_runs_from_a_relative_work_folder_and_calibration_helps_held_out_markers() {
    // The benchmark's test fits name their marker sets by path under the work folder; a relative
    // work folder once made every trial fail.
    let dir = tempfile::tempdir().unwrap();
    bin()
        .current_dir(dir.path())
        .args([
            "-q",
            "eval",
            "real",
            "--work",
            "work",
            "--json",
            "real.json",
            "--trial",
        ])
        .arg(fixture("c3d/admarche2.c3d"))
        .assert()
        .success();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("real.json")).unwrap())
            .unwrap();
    let row = &json[0];
    let num = |k: &str| {
        row[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} missing in {row}"))
    };
    let (a, rule, cal) = (
        num("calibration_residual_mm"),
        num("held_out_rule_mm"),
        num("held_out_calibrated_mm"),
    );
    assert!(a < 15.0, "calibration residual {a} mm");
    assert!(
        cal < rule,
        "held-out markers: rule {rule} mm, calibrated {cal} mm"
    );
}

/// A simulated walk (`motion`, `duration_s`, the default rig: qualisys16) in `dir`: its folder.
fn simulated_walk(dir: &Path, motion: &str, duration_s: f64) -> std::path::PathBuf {
    let cap_dir = dir.join("walk");
    let job = SynthJob {
        motion: MotionSource::parse(motion).unwrap(),
        body: SynthBody::Beta([0.0; 8]),
        rig: RigToml::default(),
        seed: 2,
        duration_s,
        markers: true,
        truth_meshes: false,
        out: cap_dir.clone(),
    };
    run_with_truth(&job).unwrap();
    cap_dir
}

/// A capture folder loaded without its scans.
fn markers_of(cap_dir: &Path) -> Capture {
    let only_markers = CaptureOptions {
        skip_scans: true,
        ..Default::default()
    };
    Capture::load(cap_dir, &only_markers).unwrap()
}

#[test]
fn gait_cycles_are_cut_without_foot_labels() {
    // A simulated walk (3.5 s, qualisys16) cut into gait cycles from its left ankle; with the
    // ankle and toe markers renamed to labels no dictionary knows, the cycles come from the lowest
    // marker instead: as many, of the same length within 0.1 s.
    let dir = tempfile::tempdir().unwrap();
    let cap_dir = simulated_walk(dir.path(), "gen:speed=1.3", 3.5);
    let known = cycles_from_markers(&markers_of(&cap_dir)).unwrap();
    let calib = cap_dir.join("calib.toml");
    let text = std::fs::read_to_string(&calib).unwrap();
    std::fs::write(
        &calib,
        format!(
            "{text}label_map = {{ LANK = \"FOOT_L1\", RANK = \"FOOT_R1\", LTOE = \"FOOT_L2\", RTOE = \"FOOT_R2\" }}\n"
        ),
    )
    .unwrap();
    let cap = markers_of(&cap_dir);
    let labels = &cap.markers.as_ref().unwrap().labels;
    assert!(labels.iter().any(|l| l == "FOOT_L1") && !labels.iter().any(|l| l == "LANK"));
    let renamed = cycles_from_markers(&cap).unwrap();
    let len = |c: &[complete4d::capture::Segment]| -> Vec<f64> {
        c.iter().map(|s| s.end_s - s.start_s).collect()
    };
    eprintln!("cycles: {:?} → {:?}", len(&known), len(&renamed));
    assert!(!known.is_empty());
    assert_eq!(known.len(), renamed.len());
    for (a, b) in len(&known).iter().zip(len(&renamed)) {
        assert!((a - b).abs() < 0.1, "{a} vs {b}");
    }
}

#[test]
fn a_foot_label_without_samples_gives_way_to_the_next() {
    // A lab lists a left-foot marker it never tracked (gait-raw.c3d's LHEE): the simulated walk's
    // LANK emptied in every frame, the cycles come from LTOE: as many, of the same length within
    // 0.1 s (the empty LANK used to give "no two stance onsets of LANK (found 0)").
    let dir = tempfile::tempdir().unwrap();
    let cap_dir = simulated_walk(dir.path(), "gen:speed=1.3", 3.5);
    let known = cycles_from_markers(&markers_of(&cap_dir)).unwrap();
    let mut cap = markers_of(&cap_dir);
    let m = cap.markers.as_mut().unwrap();
    let n = m.labels.len();
    let j = m.labels.iter().position(|l| l == "LANK").unwrap();
    for f in 0..m.data.num_frames {
        m.data.valid[f * n + j] = false;
    }
    assert!(m.labels.iter().any(|l| l == "LTOE"));
    let cut = cycles_from_markers(&cap).unwrap();
    assert_eq!(known.len(), cut.len(), "{known:?} vs {cut:?}");
    for (a, b) in known.iter().zip(&cut) {
        let (da, db) = (a.end_s - a.start_s, b.end_s - b.start_s);
        assert!((da - db).abs() < 0.1, "{da} vs {db}");
    }
}

#[test]
fn slow_gait_cycles_are_cut_from_the_markers() {
    // A simulated 0.4 m/s walk: cycles over 2 s (2.13 s; the cutter once stopped at 2 s), all
    // found, each within 0.05 s of the simulation's own cycle.
    let dir = tempfile::tempdir().unwrap();
    let cap_dir = simulated_walk(dir.path(), "gen:speed=0.4", 7.0);
    let cap = markers_of(&cap_dir);
    let cut = cycles_from_markers(&cap).unwrap();
    let truth: Vec<f64> = cap.segments.iter().map(|s| s.end_s - s.start_s).collect();
    let got: Vec<f64> = cut.iter().map(|s| s.end_s - s.start_s).collect();
    eprintln!("simulated cycles {truth:?}, cut {got:?}");
    assert!(truth.iter().all(|d| *d > 2.0), "{truth:?}");
    assert!(cut.len() + 1 >= truth.len(), "{got:?} vs {truth:?}");
    for d in &got {
        assert!((d - truth[0]).abs() < 0.05, "{got:?} vs {truth:?}");
    }
}

/// A plates-only marker set (CAST-style): a pelvis plate (PV1–4) on the sacrum, a thigh plate
/// (TH1–4) anterolateral at mid-thigh, a shank plate (SK1–4) anterolateral at mid-shank and a
/// foot triad (FT1–3) on the instep, each marker on the surface point nearest its corner of the
/// plate and 20–35 mm off the skin: 26 markers whose labels no set or dictionary maps.
fn plate_set(model: &BodyModel) -> MarkerSet {
    use complete4d::body::markers::Marker;
    use complete4d::body::model::joint_index;
    use complete4d::body::surface::ray_hit;
    let j = |n: &str| Vec3::from(model.j_template[joint_index(n).unwrap()]);
    let pelvis = j("pelvis");
    let mut markers = Vec::new();
    let mut plate =
        |label: &str, centre: Vec3, u: Vec3, v: Vec3, corners: &[(f32, f32)], h: f32| {
            for (i, (a, b)) in corners.iter().enumerate() {
                let p = centre + u * *a + v * *b;
                let s = closest_point(&model.v_template, &model.faces, &p, |_| true).unwrap();
                markers.push(Marker {
                    label: format!("{label}{}", i + 1),
                    landmark: format!("{label} plate"),
                    vertices: s.vertices,
                    weights: s.weights,
                    offset_m: h,
                });
            }
        };
    let square = [(-0.03, -0.03), (-0.03, 0.03), (0.03, 0.03), (0.03, -0.03)];
    let back = ray_hit(&model.v_template, &model.faces, &pelvis, &Vec3::y()).unwrap();
    plate("PV", back.point, Vec3::x(), Vec3::z(), &square, 0.03);
    for (side, name) in [("L", "left"), ("R", "right")] {
        let (hip, knee, ankle, foot) = (
            j(&format!("{name}_hip")),
            j(&format!("{name}_knee")),
            j(&format!("{name}_ankle")),
            j(&format!("{name}_foot")),
        );
        let out = Vec3::x() * (hip.x - pelvis.x).signum();
        // Lateral turned 30° to the front (−Y), across the limb's axis.
        let front = (out * 0.866 - Vec3::y() * 0.5).normalize();
        for (seg, a, b, t, h) in [
            ("TH", hip, knee, 0.55, 0.035),
            ("SK", knee, ankle, 0.45, 0.03),
        ] {
            let axis = (b - a).normalize();
            let dir = (front - axis * front.dot(&axis)).normalize();
            let s = ray_hit(&model.v_template, &model.faces, &(a + (b - a) * t), &dir).unwrap();
            plate(
                &format!("{side}{seg}"),
                s.point,
                axis,
                axis.cross(&dir),
                &square,
                h,
            );
        }
        let axis = (foot - ankle).normalize();
        let up = (Vec3::z() - axis * axis.z).normalize();
        let s = ray_hit(
            &model.v_template,
            &model.faces,
            &(ankle + (foot - ankle) * 0.4),
            &up,
        )
        .unwrap();
        let triad = [(-0.025, -0.015), (-0.025, 0.015), (0.025, 0.0)];
        plate(
            &format!("{side}FT"),
            s.point,
            axis,
            axis.cross(&up),
            &triad,
            0.02,
        );
    }
    MarkerSet::new("plates", "a plates-only protocol", markers)
}

#[test]
fn a_plates_only_trial_is_fitted_with_every_plate_marker_attached() {
    // A simulated walk (1.2 s) with only the plates of `plate_set` and no marker set named: no
    // label is known, the first fit places each plate marker on its segment and every one of
    // them is then attached to the body on its own.
    let model = BodyModel::shipped().unwrap();
    let truth = plate_set(&model);
    let (_dir, cap_dir, sim) = walk_with_set(&truth, "plates");
    let known = fit_first(&cap_dir, &markers_only()).unwrap();
    let v_known =
        complete4d::eval::completion::errors_vs_truth(&known, &known.render(&model), &sim).0;
    let calib = cap_dir.join("calib.toml");
    let text = std::fs::read_to_string(&calib).unwrap();
    let unnamed: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with("marker_set"))
        .collect();
    std::fs::write(&calib, unnamed.join("\n")).unwrap();
    let fit = fit_first(&cap_dir, &markers_only()).unwrap();
    let set = fit.marker_set.as_ref().unwrap();
    let labels: Vec<&str> = truth.markers.iter().map(|m| m.label.as_str()).collect();
    let mut d: Vec<f32> = Vec::new();
    let (got, want) = (
        rest_of(set, &labels, &fit.beta, &model),
        rest_of(&truth, &labels, &fit.beta, &model),
    );
    for (i, l) in labels.iter().enumerate() {
        let k = set
            .index_of(l)
            .unwrap_or_else(|| panic!("{l} not attached"));
        assert!(
            fit.marker_sources[k].starts_with("attached"),
            "{l}: {}",
            fit.marker_sources[k]
        );
        let e = (got[i] - want[i]).norm() * 1000.0;
        eprintln!("{l}: {e:.1} mm from its truth ({})", fit.marker_sources[k]);
        d.push(e);
    }
    let rendered = fit.render(&model);
    let (_, mean) = complete4d::report::fit::residuals(&fit, &rendered);
    let mean = mean.unwrap();
    let worst = d.iter().copied().fold(0.0, f32::max);
    let v = complete4d::eval::completion::errors_vs_truth(&fit, &rendered, &sim).0;
    let med = median(d.clone());
    eprintln!(
        "plates: median {med:.1} mm, worst {worst:.1} mm from the truth; marker residual {mean:.1} mm; \
         vertex error {v:.1} mm (with the true placement given: {v_known:.1} mm)"
    );
    // Measured: residual 3.0 mm; the markers 37.7 / 57.5 mm from their truth and the body 40.3 mm
    // from it (11.3 with the true placement): the plates sit 30° in front of where the first fit
    // puts them, and nothing in plates alone tells where a segment's anatomy is under its plate.
    assert!(mean < 5.0, "marker residual {mean:.1} mm");
    assert!(
        med < 45.0 && worst < 70.0,
        "plates {med:.1} / {worst:.1} mm from their truth"
    );
    assert!(v < 50.0, "vertex error {v:.1} mm");
}
