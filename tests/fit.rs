//! Completion (`fit`): recovery of a simulated truth, bad inputs, interrupted runs.

use std::path::Path;

use predicates::prelude::PredicateBooleanExt;

use complete4d::body::BodyModel;
use complete4d::capture::resample::DataSelection;
use complete4d::eval::completion::errors_vs_truth;
use complete4d::fit::{FitOptions, fit_segment};
use complete4d::io::c3d_write::{C3dMarkers, write_c3d};
use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob, run_with_truth};
use complete4d::warnings::Warnings;
use complete4d::{Capture, CaptureOptions};

use crate::common::{bin, fixture, markers_only};

/// A short simulated capture like the shipped sample: 13 scans at 10 fps, 300 points each.
fn simulated(out: &Path, seed: u64) -> complete4d::synth::SynthTruth {
    let mut rig = RigToml::default();
    rig.scanner.rate_hz = 10.0;
    rig.scanner.points_per_frame = 300;
    simulated_with(out, seed, rig)
}

/// A 1.2 s walk of one body, simulated with `rig`.
fn simulated_with(out: &Path, seed: u64, rig: RigToml) -> complete4d::synth::SynthTruth {
    let job = SynthJob {
        motion: MotionSource::parse("gen:speed=1.3").unwrap(),
        body: SynthBody::Beta([0.4, -0.3, 0.2, 0.0, 0.1, 0.0, -0.2, 0.0]),
        rig,
        seed,
        duration_s: 1.2,
        markers: true,
        truth_meshes: false,
        out: out.to_path_buf(),
    };
    run_with_truth(&job).unwrap().2
}

#[test]
fn a_fit_recovers_the_simulated_truth() {
    let dir = tempfile::tempdir().unwrap();
    let truth = simulated(dir.path(), 5);
    let cap = Capture::load(dir.path(), &CaptureOptions::default()).unwrap();
    let seg = cap.segments[0].clone();
    let device = complete4d::backend::autodiff_device();
    let (decoder, _) = complete4d::decoder::load::shipped(&device).unwrap();
    let model = BodyModel::shipped().unwrap();
    let mut w = Warnings::new();
    // Dense + markers, and markers only.
    let both = fit_segment(&cap, &seg, &FitOptions::default(), &decoder, &model, &mut w).unwrap();
    let (v_both, c_both, _) = errors_vs_truth(&both, &both.render(&model), &truth);
    let mk = fit_segment(&cap, &seg, &markers_only(), &decoder, &model, &mut w).unwrap();
    let (v_mk, _, _) = errors_vs_truth(&mk, &mk.render(&model), &truth);
    eprintln!(
        "dense+markers: vertex {v_both:.1} mm, chamfer {c_both:.1} mm; markers only: vertex {v_mk:.1} mm"
    );
    // Measured: 4.1 mm, 3.9 mm and 2.5 mm (placement on); the bounds leave room for other
    // platforms' rounding.
    assert!(
        v_both < 12.0,
        "dense+markers per-vertex error {v_both:.1} mm"
    );
    assert!(c_both < 10.0, "dense+markers Chamfer {c_both:.1} mm");
    assert!(v_mk < 12.0, "markers-only per-vertex error {v_mk:.1} mm");
    // A fit far off the data would not pass: the zero-motion decode is much worse.
    let mut zero = both.clone();
    zero.chi = complete4d::decoder::latent::decode_batch(&decoder, &[(vec![0.0; 64], [0.0; 8])])[0]
        .chi
        .clone();
    zero.beta = [0.0; 8];
    let (v_zero, _, _) = errors_vs_truth(&zero, &zero.render(&model), &truth);
    assert!(
        v_zero > v_both + 10.0,
        "z = 0 gives {v_zero:.1} mm, the fit {v_both:.1} mm"
    );
}

#[test]
fn the_default_placement_follows_a_subjects_own_marker_placement() {
    // A simulated subject whose markers sit 15 mm per tangent axis from where the set puts them,
    // fitted from its markers with the default placement estimate and with the set as placed.
    let dir = tempfile::tempdir().unwrap();
    let mut rig = RigToml::default();
    rig.mocap.placement_error_mm = 15.0;
    let truth = simulated_with(dir.path(), 7, rig);
    let cap = Capture::load(
        dir.path(),
        &CaptureOptions {
            skip_scans: true,
            ..Default::default()
        },
    )
    .unwrap();
    let seg = cap.segments[0].clone();
    let device = complete4d::backend::autodiff_device();
    let (decoder, _) = complete4d::decoder::load::shipped(&device).unwrap();
    let model = BodyModel::shipped().unwrap();
    let mut w = Warnings::new();
    let placed = markers_only();
    assert_eq!(
        placed.placement.weight,
        Some(complete4d::fit::FIT_PLACEMENT)
    );
    let as_set = placed.clone().with_placement(0.0).unwrap();
    let error = |o: &FitOptions, w: &mut Warnings| {
        let f = fit_segment(&cap, &seg, o, &decoder, &model, w).unwrap();
        errors_vs_truth(&f, &f.render(&model), &truth).0
    };
    let (v_placed, v_set) = (error(&placed, &mut w), error(&as_set, &mut w));
    eprintln!(
        "per-vertex error: placement estimated {v_placed:.1} mm, set as placed {v_set:.1} mm"
    );
    assert!(
        v_placed < 0.85 * v_set,
        "placement {v_placed:.1} mm, without {v_set:.1} mm"
    );
}

#[test]
fn fit_writes_the_report_folders_and_the_run_is_deterministic() {
    let out = tempfile::tempdir().unwrap();
    let run = |o: &Path| {
        bin()
            .args(["-q", "fit"])
            .arg(fixture("sample_capture"))
            .args(["--no-scans", "-o"])
            .arg(o)
            .assert()
            .success();
    };
    run(out.path());
    let seg = out.path().join("cycle_01");
    let meshes = std::fs::read_dir(seg.join("meshes")).unwrap().count();
    assert_eq!(meshes, 100);
    for f in ["params.npz", "report.json", "fit.png"] {
        assert!(seg.join(f).is_file(), "{f}");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(seg.join("report.json")).unwrap()).unwrap();
    let per_marker = report["marker_residuals_mm"].as_object().unwrap();
    assert_eq!(per_marker.len(), 16, "qualisys16 markers");
    assert!(
        report["fit"]["stages"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["iterations"].as_u64().is_some())
    );
    assert!(report.get("floor").is_none(), "no scans, no floor");
    let again = tempfile::tempdir().unwrap();
    run(again.path());
    let a = std::fs::read(seg.join("params.npz")).unwrap();
    let b = std::fs::read(again.path().join("cycle_01/params.npz")).unwrap();
    assert_eq!(a, b, "same inputs, same parameters");
}

fn capture_with(dir: &Path, calib: &str) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("calib.toml"), calib).unwrap();
}

#[test]
fn bad_inputs_give_clear_errors() {
    let out = tempfile::tempdir().unwrap();
    // An empty segment.
    bin()
        .args(["fit"])
        .arg(fixture("sample_capture"))
        .args(["--segment", "0.5:0.5", "-o"])
        .arg(out.path())
        .assert()
        .code(2)
        .stderr(predicates::str::contains("must be after start_s 0.5"));
    // A segment outside the data: that segment fails, the others are written.
    bin()
        .args(["-q", "fit"])
        .arg(fixture("sample_capture"))
        .args([
            "--no-scans",
            "--segment",
            "30:31",
            "--segment",
            "0:1.1",
            "-o",
        ])
        .arg(out.path())
        .assert()
        .code(1)
        .stderr(
            predicates::str::contains("seg_01")
                .and(predicates::str::contains("1 of 2 segments failed")),
        );
    assert!(!out.path().join("seg_01").exists());
    assert!(out.path().join("seg_02/report.json").is_file());

    // No data at all: a calibration and nothing else.
    let empty = tempfile::tempdir().unwrap();
    capture_with(empty.path(), "[scanner]\nrate_hz = 50.0\n");
    bin()
        .args(["fit"])
        .arg(empty.path())
        .args(["--segment", "0:1", "-o"])
        .arg(out.path().join("empty"))
        .assert()
        .failure()
        .stderr(predicates::str::contains(
            "holds neither scans/ nor markers.c3d",
        ));

    // Markers all missing.
    let gone = tempfile::tempdir().unwrap();
    capture_with(
        gone.path(),
        "[scanner]\nrate_hz = 50.0\n[mocap]\nmarker_set = \"qualisys16\"\n",
    );
    let labels: Vec<String> = ["LFHD", "RFHD", "LASI", "RASI"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let frames = 100;
    write_c3d(
        &gone.path().join("markers.c3d"),
        &C3dMarkers {
            labels: &labels,
            positions_m: &vec![[0.0; 3]; frames * labels.len()],
            valid: &vec![false; frames * labels.len()],
            rate_hz: 100.0,
            first_frame: 1,
            company: "test",
            software: "test",
        },
    )
    .unwrap();
    bin()
        .args(["fit"])
        .arg(gone.path())
        .args(["--segment", "0:0.9", "-o"])
        .arg(out.path().join("gone"))
        .assert()
        .failure()
        .stderr(
            predicates::str::contains("markers.c3d")
                .and(predicates::str::contains("no usable marker data")),
        );

    // NaN points: dropped and reported; a scan of NaN only leaves no data.
    let nan = tempfile::tempdir().unwrap();
    capture_with(nan.path(), "[scanner]\nrate_hz = 10.0\n");
    std::fs::create_dir_all(nan.path().join("scans")).unwrap();
    for k in 0..10 {
        let body = "nan nan nan\n".repeat(20);
        let ply = format!(
            "ply\nformat ascii 1.0\nelement vertex 20\nproperty float x\nproperty float y\nproperty float z\nend_header\n{body}"
        );
        std::fs::write(nan.path().join(format!("scans/frame_{k:05}.ply")), ply).unwrap();
    }
    bin()
        .args(["fit"])
        .arg(nan.path())
        .args(["--segment", "0:0.9", "-o"])
        .arg(out.path().join("nan"))
        .assert()
        .failure()
        .stderr(
            predicates::str::contains("non-finite coordinates dropped")
                .and(predicates::str::contains("no observation falls inside")),
        );
}

#[test]
fn an_interrupted_run_leaves_no_partial_segment() {
    // Deterministic stand-ins for an interruption: the hidden folder a killed run leaves
    // behind, and a second segment whose folder cannot be put in place (a file holds its name),
    // so that its write fails at the very last step.
    let out = tempfile::tempdir().unwrap();
    let stale = out.path().join(".seg_01.partial/meshes");
    std::fs::create_dir_all(&stale).unwrap();
    std::fs::write(stale.join("slot_000.ply"), b"half a mesh").unwrap();
    std::fs::write(out.path().join("seg_02"), b"not a folder").unwrap();
    let run = || {
        let mut c = bin();
        c.args(["-q", "fit"])
            .arg(fixture("sample_capture"))
            .args([
                "--no-scans",
                "--segment",
                "0:1.1",
                "--segment",
                "0.05:1.15",
                "-o",
            ])
            .arg(out.path());
        c
    };
    run().assert().code(1).stderr(
        predicates::str::contains("seg_02")
            .and(predicates::str::contains("1 of 2 segments failed")),
    );
    let names = |dir: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    // The complete segment is there whole, the stale and the failed partial folders are gone,
    // and the file in the way was not touched.
    assert_eq!(names(out.path()), ["report.json", "seg_01", "seg_02"]);
    assert_eq!(names(&out.path().join("seg_01/meshes")).len(), 100);
    assert!(out.path().join("seg_01/report.json").is_file());
    assert_eq!(
        std::fs::read(out.path().join("seg_02")).unwrap(),
        b"not a folder"
    );
    // A rerun with the way clear completes both.
    std::fs::remove_file(out.path().join("seg_02")).unwrap();
    run().assert().success();
    assert_eq!(names(out.path()), ["report.json", "seg_01", "seg_02"]);
    assert_eq!(names(&out.path().join("seg_02/meshes")).len(), 100);
}

#[test]
fn a_low_frame_rate_selection_keeps_that_many_slots() {
    use complete4d::capture::resample::resample_segment;
    let dir = tempfile::tempdir().unwrap();
    simulated(dir.path(), 2);
    let cap = Capture::load(dir.path(), &CaptureOptions::default()).unwrap();
    let seg = cap.segments[0].clone();
    for k in [2usize, 5, 8] {
        let sel = DataSelection {
            scans: true,
            markers: true,
            frames: Some(k),
            ..Default::default()
        };
        let d = resample_segment(&cap, &seg, &sel).unwrap();
        let scan_slots: Vec<usize> = (0..100).filter(|&i| d.scans[i].is_some()).collect();
        let marker_slots: Vec<usize> = (0..100).filter(|&i| d.markers[i].is_some()).collect();
        assert_eq!(scan_slots.len(), k, "{k} frames: {scan_slots:?}");
        assert_eq!(
            marker_slots, scan_slots,
            "markers use the kept frames' slots"
        );
        assert_eq!(scan_slots[0], 0);
    }
    // Without a selection the 10 fps scans fill about one slot in eight.
    let d = resample_segment(
        &cap,
        &seg,
        &DataSelection {
            scans: true,
            markers: false,
            ..Default::default()
        },
    )
    .unwrap();
    let n = d.scans.iter().filter(|s| s.is_some()).count();
    assert!((10..=14).contains(&n), "{n} slots");
}

#[test]
fn eval_completion_reruns_one_test_segment_as_in_the_whole_run() {
    let d = tempfile::tempdir().unwrap();
    let set = d.path().join("d.safetensors");
    bin()
        .args([
            "-q", "dataset", "build", "--count", "80", "--seed", "3", "-o",
        ])
        .arg(&set)
        .assert()
        .success();
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("d.safetensors.json")).unwrap(),
    )
    .unwrap();
    let segments = meta["segments"].as_array().unwrap();
    let test: Vec<usize> = (0..segments.len())
        .filter(|&i| segments[i]["test"].as_bool() == Some(true))
        .collect();
    let train = (0..segments.len()).find(|i| !test.contains(i)).unwrap();
    assert!(test.len() >= 2, "{test:?}");
    let run = |extra: &[String], json: &Path| {
        bin()
            .args(["-q", "eval", "completion", "--dataset"])
            .arg(&set)
            .args([
                "--count", "2", "--grid", "0:20:m", "--refine", "0", "--work",
            ])
            .arg(d.path().join("work"))
            .arg("--json")
            .arg(json)
            .args(extra)
            .assert()
    };
    let rows = |json: &Path| -> Vec<serde_json::Value> {
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap()
    };
    let all = d.path().join("all.json");
    run(&[], &all).success();
    let one = d.path().join("one.json");
    let second = test[1].to_string();
    run(&["--segment".into(), second.clone(), "--keep".into()], &one).success();
    let (all, one) = (rows(&all), rows(&one));
    assert_eq!(all.len(), 2);
    assert_eq!(one.len(), 1);
    // The same capture and seed as the second segment of the whole run: the same error.
    assert_eq!(one[0]["segment"], all[1]["segment"]);
    assert_eq!(one[0]["vertex_mm"], all[1]["vertex_mm"]);
    let observed = one[0]["observed_vertex_mm"].as_f64().unwrap();
    assert!(observed > 0.0 && observed.is_finite(), "{observed}");
    let kept = d
        .path()
        .join("work")
        .join(format!("segment_{:05}", test[1]));
    assert!(
        kept.join("calib.toml").is_file(),
        "{} not kept",
        kept.display()
    );
    // A segment outside the evaluated test segments is refused, naming it.
    run(
        &["--segment".into(), train.to_string()],
        &d.path().join("no.json"),
    )
    .failure()
    .stderr(predicates::str::contains(format!("segment {train}")));
}

#[test]
fn the_report_gives_the_floor_the_scans_show_and_the_body_above_it() {
    // The simulated scanner puts floor clutter at z = 0 under the subject.
    let out = tempfile::tempdir().unwrap();
    bin()
        .args(["-q", "fit"])
        .arg(fixture("sample_capture"))
        .args(["--refine", "50", "-o"])
        .arg(out.path())
        .assert()
        .success();
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("cycle_01/report.json")).unwrap())
            .unwrap();
    let floor = &report["floor"];
    let h = floor["height_m"].as_f64().unwrap();
    assert!(h.abs() < 0.005, "floor at {h} m, the simulated one at 0");
    assert!(floor["slots"].as_u64().unwrap() > 0);
    let low: Vec<f64> = floor["lowest_vertex_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(low[0] <= low[1] && low[1] <= low[2], "{low:?}");
    // The floor term keeps the body out of the floor: its lowest vertex within 30 mm of it in
    // every slot (the sample's default fit without the term: 29 mm through it at worst).
    assert!(
        low[0] > -30.0 && low[2] < 30.0,
        "lowest vertex {low:?} mm from the floor"
    );
}
