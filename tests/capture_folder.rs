//! Capture folders: calibration + scans + markers + segments, read and inspected end to end.

use std::path::Path;

use complete4d::io::ply::{PlyData, write_ply};
use complete4d::{Capture, CaptureOptions};

use crate::common::{bin, fixture};

/// A capture whose scans cover frames 70–79 at 50 fps (1.40–1.58 s) and whose markers are a
/// real C3D (admarche2: 159 frames at 50 Hz from frame 65, i.e. 1.28–4.44 s on its clock).
fn make_capture(dir: &Path, time_offset_s: f64, extra_calib: &str) {
    std::fs::create_dir_all(dir.join("scans")).unwrap();
    for i in 70..80 {
        let pts = (0..200)
            .map(|k| [-2.0 + 0.02 * k as f32, 0.0, 0.05 + 0.006 * k as f32])
            .collect();
        write_ply(
            &dir.join(format!("scans/frame_{i:05}.ply")),
            &PlyData {
                points: pts,
                ..Default::default()
            },
        )
        .unwrap();
    }
    std::fs::copy(fixture("c3d/admarche2.c3d"), dir.join("markers.c3d")).unwrap();
    std::fs::write(
        dir.join("calib.toml"),
        format!(
            "include = \"{}\"\n[mocap]\ncapture_from_mocap = {{ rotation = [[1,0,0],[0,1,0],[0,0,1]], translation_m = [0,0,0] }}\ntime_offset_s = {time_offset_s}\nmarker_set = \"simplified\"\n{extra_calib}",
            fixture("../calib/rig_example.toml").display()
        ),
    )
    .unwrap();
    std::fs::write(dir.join("segments.toml"), "[[segment]]\nname = \"a\"\nstart_s = 1.42\nend_s = 1.56\n[[segment]]\nname = \"late\"\nstart_s = 1.5\nend_s = 9.0\n").unwrap();
}

#[test]
fn capture_loads_in_one_frame_and_clock() {
    let d = tempfile::tempdir().unwrap();
    make_capture(d.path(), 0.0, "");
    let cap = Capture::load(
        d.path(),
        &CaptureOptions {
            max_points: Some(50),
            seed: 3,
            ..Default::default()
        },
    )
    .unwrap();
    let scans = cap.scans.as_ref().unwrap();
    assert_eq!(scans.frames.len(), 10);
    assert!(
        scans
            .frames
            .iter()
            .all(|f| f.points.len() == 50 && f.points_in_files == 200)
    );
    assert!((scans.frames[0].time_s - 1.4).abs() < 1e-9);
    let m = cap.markers.as_ref().unwrap();
    assert!((m.time_s(0) - 1.28).abs() < 1e-9);
    let (lo, hi) = cap.data_time_range_s().unwrap();
    assert!((lo - 1.4).abs() < 1e-9 && (hi - 1.58).abs() < 1e-9);
    assert_eq!(cap.segments.len(), 2);
}

#[test]
fn mocap_transform_and_offset_apply() {
    let d = tempfile::tempdir().unwrap();
    make_capture(d.path(), 0.0, "");
    let plain = Capture::load(d.path(), &CaptureOptions::default()).unwrap();
    let d2 = tempfile::tempdir().unwrap();
    make_capture(d2.path(), 0.5, "");
    // Rotate 90° about Z and shift: capture = R mocap + t.
    let calib = std::fs::read_to_string(d2.path().join("calib.toml"))
        .unwrap()
        .replace(
            "rotation = [[1,0,0],[0,1,0],[0,0,1]], translation_m = [0,0,0]",
            "rotation = [[0,-1,0],[1,0,0],[0,0,1]], translation_m = [1,2,3]",
        );
    std::fs::write(d2.path().join("calib.toml"), calib).unwrap();
    let moved = Capture::load(d2.path(), &CaptureOptions::default()).unwrap();
    let (a, b) = (plain.markers.unwrap(), moved.markers.unwrap());
    assert!((b.time_s(0) - a.time_s(0) - 0.5).abs() < 1e-9);
    let p = a.position(10, 0).unwrap();
    let q = b.position(10, 0).unwrap();
    assert!(
        (q[0] - (-p[1] + 1.0)).abs() < 1e-5
            && (q[1] - (p[0] + 2.0)).abs() < 1e-5
            && (q[2] - (p[2] + 3.0)).abs() < 1e-5
    );
}

#[test]
fn inspect_capture_json_reports_overlap_and_suspicious_things() {
    let d = tempfile::tempdir().unwrap();
    make_capture(d.path(), 0.0, "labels = [\"PD\", \"PG\", \"NOPE\"]\n");
    let out = bin()
        .args(["inspect", "--json"])
        .arg(d.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["kind"], "capture");
    assert_eq!(j["scans"]["frames"], 10);
    assert_eq!(j["scans"]["points_per_frame"]["median"], 200.0);
    assert_eq!(j["markers"]["count"], 17);
    assert_eq!(j["markers_used"], serde_json::json!(["PD", "PG"]));
    assert!((j["overlap_s"][0].as_f64().unwrap() - 1.4).abs() < 1e-9);
    let warnings = j["warnings"].to_string();
    assert!(warnings.contains("NOPE"), "{warnings}");
    assert!(warnings.contains("segment late"), "{warnings}");
    // A wrong time offset moves the markers out of the scans' span: reported.
    let d2 = tempfile::tempdir().unwrap();
    make_capture(d2.path(), 100.0, "");
    let out = bin()
        .args(["inspect", "--json"])
        .arg(d2.path())
        .output()
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(j["overlap_s"].is_null());
    assert!(j["warnings"].to_string().contains("do not overlap"));
    // The text summary prints too.
    let text = bin().arg("inspect").arg(d.path()).output().unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("scans    "));
}

#[test]
fn bad_captures_exit_2_with_the_file_named() {
    let d = tempfile::tempdir().unwrap();
    make_capture(d.path(), 0.0, "bogus_key = 1\n");
    let out = bin().arg("inspect").arg(d.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("calib.toml") && err.contains("bogus_key"),
        "{err}"
    );
    std::fs::remove_file(d.path().join("calib.toml")).unwrap();
    let out = bin().arg("inspect").arg(d.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no calib.toml"));
    let err = Capture::load(d.path(), &CaptureOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("no calib.toml"), "{err}");
    std::fs::write(d.path().join("calib.toml"), "[scanner]\nrate_hz = 50.0\n").unwrap();
    std::fs::write(
        d.path().join("scans/frame_00099.ply"),
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n",
    )
    .unwrap();
    let out = bin().arg("inspect").arg(d.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("frame_00099.ply"));
}
