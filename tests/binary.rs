//! The binary as a user meets it: from any folder, exit codes, pipes, markers-only captures.

use std::io::Read;
use std::path::Path;
use std::process::Stdio;

use predicates::prelude::PredicateBooleanExt;

use crate::common::{bin, fixture};

#[test]
fn a_closed_pipe_is_not_an_error() {
    let exe = assert_cmd::cargo::cargo_bin("complete4d");
    let mut child = std::process::Command::new(exe)
        .args(["inspect", "--json"])
        .arg(fixture("sample_capture"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read one byte, then close the pipe (as `| head -c 1` does).
    let mut out = child.stdout.take().unwrap();
    let mut one = [0u8; 1];
    out.read_exact(&mut one).unwrap();
    drop(out);
    let status = child.wait().unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_eq!(one[0], b'{');
    assert!(status.success(), "{status:?}: {err}");
    assert!(!err.contains("error"), "{err}");
}

#[test]
fn a_bad_training_config_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("train.toml");
    for (text, needle) in [
        ("epochs_phase1 = 3\nbogus = 1\n", "bogus"),
        ("lr_phase1 = -1.0\n", "lr_phase1"),
    ] {
        std::fs::write(&cfg, text).unwrap();
        bin()
            .args(["train", "--dataset", "none.safetensors", "--config"])
            .arg(&cfg)
            .args(["-o"])
            .arg(dir.path().join("out"))
            .assert()
            .code(2)
            .stderr(predicates::str::contains("train.toml").and(predicates::str::contains(needle)));
    }
}

#[test]
fn dataset_build_works_from_any_folder() {
    let cwd = tempfile::tempdir().unwrap();
    bin()
        .current_dir(cwd.path())
        .args([
            "-q",
            "dataset",
            "build",
            "--count",
            "40",
            "--seed",
            "3",
            "-o",
            "d.safetensors",
        ])
        .assert()
        .success()
        .stdout(predicates::str::contains("40 segments"));
    assert!(cwd.path().join("d.safetensors").is_file());
    assert!(cwd.path().join("d.safetensors.json").is_file());
}

#[test]
fn a_markers_only_capture_needs_no_scanner_table() {
    let cap = tempfile::tempdir().unwrap();
    std::fs::copy(
        fixture("sample_capture/markers.c3d"),
        cap.path().join("markers.c3d"),
    )
    .unwrap();
    let calib = std::fs::read_to_string(fixture("sample_capture/calib.toml")).unwrap();
    // The sample's calibration without its [scanner] table.
    let mut kept = String::new();
    let mut in_scanner = false;
    for line in calib.lines() {
        if line.starts_with('[') {
            in_scanner = line.starts_with("[scanner");
        }
        if !in_scanner {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    assert!(!kept.contains("[scanner"));
    std::fs::write(cap.path().join("calib.toml"), &kept).unwrap();
    std::fs::copy(
        fixture("sample_capture/segments.toml"),
        cap.path().join("segments.toml"),
    )
    .unwrap();
    bin()
        .arg("inspect")
        .arg(cap.path())
        .assert()
        .success()
        .stdout(predicates::str::contains("no scanner"));
    let out = tempfile::tempdir().unwrap();
    bin()
        .args(["-q", "fit"])
        .arg(cap.path())
        .arg("-o")
        .arg(out.path())
        .assert()
        .success();
    // With a scans/ folder the table is needed, and the error says so.
    std::fs::create_dir_all(cap.path().join("scans")).unwrap();
    bin()
        .arg("inspect")
        .arg(cap.path())
        .assert()
        .code(2)
        .stderr(predicates::str::contains("[scanner]"));
}

#[test]
fn a_bare_c3d_file_is_a_markers_only_capture() {
    let out = tempfile::tempdir().unwrap();
    bin()
        .args(["-q", "fit"])
        .arg(fixture("sample_capture/markers.c3d"))
        .args(["--refine", "0", "--segment", "0.2:1.3", "-o"])
        .arg(out.path())
        .assert()
        .success();
    assert_eq!(
        std::fs::read_dir(out.path().join("seg_01/meshes"))
            .unwrap()
            .count(),
        100
    );
    // Without segments it is a whole trial: one mesh per mocap frame, numbered as in the C3D.
    bin()
        .args(["-q", "fit"])
        .arg(fixture("sample_capture/markers.c3d"))
        .args(["--refine", "0", "-o"])
        .arg(out.path().join("whole"))
        .assert()
        .success();
    let data = complete4d::io::c3d::read_c3d(&fixture("sample_capture/markers.c3d")).unwrap();
    let trial = out.path().join("whole/trial");
    let meshes: Vec<String> = std::fs::read_dir(trial.join("meshes"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(meshes.len(), data.num_frames);
    let first = format!("frame_{:06}.ply", data.first_frame);
    assert!(meshes.contains(&first), "{first} missing");
    for f in [
        "params.npz",
        "trial.glb",
        "trial.bvh",
        "preview.png",
        "trial.json",
    ] {
        assert!(trial.join(f).is_file(), "{f}");
    }
}

#[test]
fn a_y_up_c3d_file_is_fitted_standing_up() {
    // The sample's markers turned to Y up (height along y, the mocap frame's y along −z), as
    // BTS and some other labs write them: the capture frame is taken as Y-up from the markers,
    // said in a warning, and the fit follows the markers as it does in the Z-up file.
    let dir = tempfile::tempdir().unwrap();
    let data = complete4d::io::c3d::read_c3d(&fixture("sample_capture/markers.c3d")).unwrap();
    let turned: Vec<[f32; 3]> = data
        .positions_m
        .iter()
        .map(|p| [p[0], p[2], -p[1]])
        .collect();
    let y_up = dir.path().join("y_up.c3d");
    complete4d::io::c3d_write::write_c3d(
        &y_up,
        &complete4d::io::c3d_write::C3dMarkers {
            labels: &data.labels,
            positions_m: &turned,
            valid: &data.valid,
            rate_hz: data.rate_hz as f32,
            first_frame: data.first_frame as u16,
            company: "test",
            software: "test",
        },
    )
    .unwrap();
    bin()
        .arg("inspect")
        .arg(&y_up)
        .assert()
        .success()
        .stdout(predicates::str::contains("the markers stand along +y"));
    let residual = |c3d: &Path, name: &str| -> (f64, Vec<f64>) {
        let out = dir.path().join(name);
        bin()
            .args(["-q", "fit"])
            .arg(c3d)
            .args(["--segment", "0.2:1.3", "-o"])
            .arg(&out)
            .assert()
            .success();
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("seg_01/report.json")).unwrap())
                .unwrap();
        // The fit's up rotation takes the model's +z to the capture's up: its third column.
        let up = (0..3)
            .map(|i| r["fit"]["up"][i][2].as_f64().unwrap())
            .collect();
        (r["marker_residual_mean_mm"].as_f64().unwrap(), up)
    };
    let (z, z_axis) = residual(&fixture("sample_capture/markers.c3d"), "z");
    let (y, y_axis) = residual(&y_up, "y");
    assert!((z_axis[2] - 1.0).abs() < 1e-6, "{z_axis:?}");
    assert!((y_axis[1] - 1.0).abs() < 1e-6, "{y_axis:?}");
    eprintln!("marker residual: Z-up file {z:.1} mm, Y-up file {y:.1} mm");
    assert!((y - z).abs() < 1.5, "Z-up {z} mm, Y-up {y} mm");
    // Said in the calibration instead, the vertical is not looked for.
    let cap = dir.path().join("cap");
    std::fs::create_dir_all(&cap).unwrap();
    std::fs::copy(&y_up, cap.join("markers.c3d")).unwrap();
    std::fs::write(cap.join("calib.toml"), "[mocap]\nup_axis = \"+y\"\n").unwrap();
    bin()
        .arg("inspect")
        .arg(&cap)
        .assert()
        .success()
        .stdout(predicates::str::contains("stand along").not());
}

#[test]
fn a_bad_fit_option_names_its_flag() {
    let out = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (vec!["--frames", "1"], "--frames"),
        (vec!["--no-scans", "--no-markers"], "nothing to fit"),
        (vec!["--prior-z=-1"], "must be a finite non-negative number"),
        (vec!["--placement-scale", "0"], "--placement-scale"),
    ] {
        bin()
            .arg("fit")
            .arg(fixture("sample_capture"))
            .args(&args)
            .arg("-o")
            .arg(out.path())
            .assert()
            .code(2)
            .stderr(predicates::str::contains(needle));
    }
}

#[test]
fn markers_fitted_c3d_fills_the_markers_at_the_input_frames() {
    let out = tempfile::tempdir().unwrap();
    let input = fixture("sample_capture/markers.c3d");
    bin()
        .args(["-q", "fit"])
        .arg(&input)
        .args(["--segment", "0.2:1.3", "-o"])
        .arg(out.path())
        .assert()
        .success();
    let written = out.path().join("seg_01/markers_fitted.c3d");
    let data = complete4d::io::c3d::read_c3d(&input).unwrap();
    let fitted = complete4d::io::c3d::read_c3d(&written).unwrap();
    // The input's frames inside the segment, at its rate and frame numbers.
    let inside: Vec<usize> = (0..data.num_frames)
        .filter(|&f| (0.2 - 1e-9..=1.3 + 1e-9).contains(&data.time_s(f)))
        .collect();
    assert_eq!(fitted.num_frames, inside.len());
    assert_eq!(fitted.first_frame, data.first_frame + inside[0] as u32);
    assert_eq!(fitted.rate_hz, data.rate_hz);
    // Every marker of the set the fit used (all 16 labels of the file), no gaps.
    let mut want = data.labels.clone();
    want.sort();
    let mut got = fitted.labels.clone();
    got.sort();
    assert_eq!(got, want);
    assert!(
        fitted.valid.iter().all(|v| *v),
        "a gap in markers_fitted.c3d"
    );
    // Near the observed markers where the input has them.
    let mut d: Vec<f32> = Vec::new();
    for (k, &f) in inside.iter().enumerate() {
        for (j, label) in fitted.labels.iter().enumerate() {
            let i = data.index_of(label).unwrap();
            if let (Some(p), Some(q)) = (data.position(f, i), fitted.position(k, j)) {
                d.push((0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f32>().sqrt());
            }
        }
    }
    d.sort_by(f32::total_cmp);
    let median_mm = 1000.0 * d[d.len() / 2];
    assert!(
        median_mm < 20.0,
        "median distance to the input {median_mm} mm"
    );
    // c3dio reads the same labels, rate, first frame and frame count.
    let other = c3dio::C3d::load_path(written).unwrap();
    assert_eq!(other.points.labels, fitted.labels);
    assert_eq!(other.points.rows(), fitted.num_frames);
    assert_eq!(other.points.frame_rate, data.rate_hz as f32);
    assert_eq!(other.points.first_frame as u32, fitted.first_frame);
}

#[test]
fn a_missing_capture_or_marker_set_is_refused_before_any_fit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    bin()
        .args(["fit"])
        .arg(dir.path().join("nowhere.c3d"))
        .arg("-o")
        .arg(&out)
        .assert()
        .code(2)
        .stderr(predicates::str::contains(
            "nowhere.c3d: no such file or folder",
        ));
    // A marker set that is neither shipped nor a file: one usage error, not one per segment.
    bin()
        .args(["fit"])
        .arg(fixture("c3d/admarche2.c3d"))
        .args(["--marker-set", "no_such_set.toml", "-o"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(
            predicates::str::contains("--marker-set: no_such_set.toml: not a shipped marker set")
                .and(predicates::str::contains("seg01").not()),
        );
    assert!(!out.exists());
}

#[test]
fn an_unreadable_file_names_its_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere.ply");
    let out = bin().arg("inspect").arg(&missing).assert().code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(stderr.contains("nowhere.ply"), "{stderr}");
    assert_eq!(stderr.matches("(os error 2)").count(), 1, "{stderr}");
}

#[test]
fn shell_completions_and_the_man_page_come_from_the_cli() {
    let out = bin().args(["completions", "bash"]).assert().success();
    let script = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(
        script.contains("complete4d") && script.contains("markers"),
        "{script:.200}"
    );
    let out = bin().arg("man").assert().success();
    let page = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(page.contains(".TH") && page.contains("fit"), "{page:.200}");
    let dir = tempfile::tempdir().unwrap();
    bin()
        .args(["man", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    assert!(dir.path().join("complete4d.1").is_file());
    assert!(dir.path().join("complete4d-fit.1").is_file());
    bin().args(["completions", "nosuchshell"]).assert().code(2);
}
