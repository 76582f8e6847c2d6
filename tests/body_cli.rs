//! `complete4d body` end to end.

use complete4d::io::ply::read_ply;

use crate::common::bin;

#[test]
fn writes_mesh_joints_and_markers() {
    let d = tempfile::tempdir().unwrap();
    let (mesh, joints) = (d.path().join("b.ply"), d.path().join("b.json"));
    let pose = d.path().join("pose.json");
    std::fs::write(
        &pose,
        r#"{"translation_m": [0.5, 0, 0], "axis_angle": {"left_knee": [1.2, 0, 0]}}"#,
    )
    .unwrap();
    let out = bin()
        .args([
            "body",
            "--phenotype",
            "gender=0.2,age=0.8,height=0.4",
            "--markers",
            "plugin_gait",
            "--pose",
        ])
        .arg(&pose)
        .arg("-o")
        .arg(&mesh)
        .arg("--joints-out")
        .arg(&joints)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("stature"));
    let (ply, _) = read_ply(&mesh).unwrap();
    assert_eq!((ply.points.len(), ply.faces.len()), (6933, 13862));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&joints).unwrap()).unwrap();
    assert_eq!(j["joints"].as_array().unwrap().len(), 22);
    assert_eq!(j["joints"][4]["name"], "left_knee");
    assert_eq!(j["joints"][4]["parent"], "left_hip");
    assert_eq!(j["markers"].as_array().unwrap().len(), 39);
    let stature = j["stature_m"].as_f64().unwrap();
    assert!((1.4..2.1).contains(&stature), "{stature}");
    // The knee flexion moves the left ankle backwards (+Y) relative to the knee; the right leg stays straight.
    let p = |i: usize, k: usize| j["joints"][i]["position_m"][k].as_f64().unwrap();
    assert!(p(7, 1) - p(4, 1) > 0.2, "left ankle behind the knee");
    assert!(
        (p(8, 1) - p(5, 1)).abs() < 0.1,
        "right ankle under the knee"
    );
    assert!((p(0, 0) - 0.5).abs() < 0.05, "root translated");
}

#[test]
fn bad_arguments_exit_2() {
    let d = tempfile::tempdir().unwrap();
    let mesh = d.path().join("b.ply");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--beta", "1,2,3"], "8 numbers"),
        (vec!["--phenotype", "heigth=0.5"], "unknown phenotype"),
        (vec!["--phenotype", "age=2"], "age=2"),
        (
            vec!["--markers", "nosuchset", "--joints-out", "j.json"],
            "nosuchset",
        ),
        (vec!["--markers", "qualisys16"], "--joints-out"),
    ];
    for (args, needle) in cases {
        let out = bin()
            .arg("body")
            .args(&args)
            .arg("-o")
            .arg(&mesh)
            .current_dir(d.path())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
