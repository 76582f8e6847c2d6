//! Every C3D file under fixtures/c3d (copies of the shared real-world files): the valid ones against
//! the numbers in their inspection record, the malformed ones against the clear-error rule.

use complete4d::io::c3d::{MarkerData, PointKind, read_c3d};

use crate::common::{bin, fixture};

struct Expect {
    file: &'static str,
    points: usize,
    rate_hz: f64,
    frames: usize,
    first_frame: u32,
    missing_pct: f64,
    vendor: Option<&'static str>,
}

const VALID: &[Expect] = &[
    Expect {
        file: "Walk1.c3d",
        points: 49,
        rate_hz: 60.0,
        frames: 151,
        first_frame: 1,
        missing_pct: 16.3,
        vendor: Some("Motion Analysis Corp."),
    },
    Expect {
        file: "vicon_zerowire.c3d",
        points: 55,
        rate_hz: 100.0,
        frames: 306,
        first_frame: 306,
        missing_pct: 27.7,
        vendor: Some("Vicon"),
    },
    Expect {
        file: "Walking_Hybrid_1_1.c3d",
        points: 25,
        rate_hz: 240.0,
        frames: 672,
        first_frame: 290,
        missing_pct: 23.2,
        vendor: None,
    },
    Expect {
        file: "gait-raw.c3d",
        points: 27,
        rate_hz: 50.0,
        frames: 142,
        first_frame: 1,
        missing_pct: 54.5,
        vendor: None,
    },
    Expect {
        file: "dec_int.c3d",
        points: 36,
        rate_hz: 50.0,
        frames: 89,
        first_frame: 1,
        missing_pct: 7.1,
        vendor: None,
    },
    Expect {
        file: "dec_real.c3d",
        points: 36,
        rate_hz: 50.0,
        frames: 89,
        first_frame: 1,
        missing_pct: 7.1,
        vendor: None,
    },
    Expect {
        file: "pc_int.c3d",
        points: 36,
        rate_hz: 50.0,
        frames: 89,
        first_frame: 1,
        missing_pct: 7.1,
        vendor: None,
    },
    Expect {
        file: "pc_real.c3d",
        points: 36,
        rate_hz: 50.0,
        frames: 89,
        first_frame: 1,
        missing_pct: 7.1,
        vendor: None,
    },
    Expect {
        file: "sgi_int.c3d",
        points: 36,
        rate_hz: 50.0,
        frames: 89,
        first_frame: 1,
        missing_pct: 7.1,
        vendor: None,
    },
    Expect {
        file: "sgi_real.c3d",
        points: 36,
        rate_hz: 50.0,
        frames: 89,
        first_frame: 1,
        missing_pct: 7.1,
        vendor: None,
    },
    Expect {
        file: "codamotion_gaitwands_19970212.c3d",
        points: 24,
        rate_hz: 200.0,
        frames: 512,
        first_frame: 1,
        missing_pct: 0.7,
        vendor: Some("File Import by Charnwood Dynamics Ltd."),
    },
    Expect {
        file: "admarche2.c3d",
        points: 17,
        rate_hz: 50.0,
        frames: 159,
        first_frame: 65,
        missing_pct: 2.0,
        vendor: Some("Biogesta"),
    },
    Expect {
        file: "IST_Gait_with_EMG.c3d",
        points: 24,
        rate_hz: 60.0,
        frames: 134,
        first_frame: 1,
        missing_pct: 0.7,
        vendor: None,
    },
    Expect {
        file: "Basketball_xsens.c3d",
        points: 64,
        rate_hz: 120.0,
        frames: 774,
        first_frame: 1,
        missing_pct: 0.0,
        vendor: Some("Xsens Technologies B.V."),
    },
    Expect {
        file: "cmu_85_02.c3d",
        points: 41,
        rate_hz: 120.0,
        frames: 810,
        first_frame: 1,
        missing_pct: 0.0,
        vendor: None,
    },
];

fn read(name: &str) -> MarkerData {
    read_c3d(&fixture(&format!("c3d/{name}"))).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn valid_files_match_their_inspection_numbers() {
    for e in VALID {
        let m = read(e.file);
        assert_eq!(m.num_points(), e.points, "{}", e.file);
        assert_eq!(m.rate_hz, e.rate_hz, "{}", e.file);
        assert_eq!(m.num_frames, e.frames, "{}", e.file);
        assert_eq!(m.first_frame, e.first_frame, "{}", e.file);
        let pct = 100.0 * m.missing_fraction();
        assert!(
            (pct - e.missing_pct).abs() < 0.06,
            "{}: missing {pct:.2} % vs {}",
            e.file,
            e.missing_pct
        );
        assert_eq!(m.manufacturer.as_deref(), e.vendor, "{}", e.file);
        // Metres: every valid sample within a 30 m room.
        for (p, v) in m.positions_m.iter().zip(&m.valid) {
            if *v {
                assert!(
                    p.iter().all(|c| c.is_finite() && c.abs() < 30.0),
                    "{}: {p:?}",
                    e.file
                );
            } else {
                assert_eq!(
                    *p, [0.0; 3],
                    "{}: a missing sample is never a coordinate",
                    e.file
                );
            }
        }
    }
}

#[test]
fn label_quirks() {
    let v = read("vicon_zerowire.c3d");
    assert_eq!(
        v.kinds
            .iter()
            .filter(|k| **k == PointKind::Unlabelled)
            .count(),
        16
    );
    assert_eq!(v.software.as_deref(), Some("Vicon Nexus 1.6.1.57351"));
    assert!(
        (v.time_s(0) - 3.05).abs() < 1e-9,
        "first frame 306 at 100 Hz is 3.05 s"
    );
    let w = read("Walk1.c3d");
    assert!(w.labels.contains(&"RKNE#2".to_string()) && w.labels.contains(&"VMID#3".to_string()));
    assert!(w.warnings.contains("duplicate labels"));
    let unique: std::collections::BTreeSet<_> = w.labels.iter().collect();
    assert_eq!(unique.len(), w.labels.len());
    let c = read("cmu_85_02.c3d");
    assert!(c.labels.iter().all(|l| !l.contains(':')) && c.labels.contains(&"LFWT".to_string()));
    assert_eq!(c.raw_labels[0], "Male:LFWT");
    let s = read("dec_int.c3d");
    assert_eq!(
        s.labels[0], "RFT1",
        "only the first POINT:USED of the 75 stored labels are used"
    );
    assert_eq!(read("IST_Gait_with_EMG.c3d").units, "m");
}

#[test]
fn six_encodings_of_one_trial_agree() {
    let reference = read("pc_real.c3d");
    let scale_m = 2.811_818_8e-4_f32;
    for name in [
        "dec_int.c3d",
        "dec_real.c3d",
        "pc_int.c3d",
        "sgi_int.c3d",
        "sgi_real.c3d",
    ] {
        let m = read(name);
        assert_eq!(m.labels, reference.labels, "{name}");
        assert_eq!(m.valid, reference.valid, "{name}: same gaps");
        let tol = if name.contains("int") {
            scale_m + 1e-6
        } else {
            1e-6
        };
        let worst = m
            .positions_m
            .iter()
            .zip(&reference.positions_m)
            .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs()))
            .fold(0.0f32, f32::max);
        assert!(worst <= tol, "{name}: max difference {worst} m > {tol}");
    }
}

#[test]
fn c3dio_reads_the_same_coordinates() {
    // c3dio is the second source of truth for the coordinates of the files it can read.
    for e in VALID {
        let path = fixture(&format!("c3d/{}", e.file));
        let Ok(other) = c3dio::C3d::load_path(path.clone()) else {
            continue;
        };
        let ours = read(e.file);
        let to_m = if ours.units == "m" { 1.0 } else { 1e-3 };
        let n = ours.num_points();
        assert_eq!(other.points.rows(), ours.num_frames, "{}", e.file);
        let mut compared = 0usize;
        for f in 0..ours.num_frames {
            for j in 0..n {
                if let Some(p) = ours.position(f, j) {
                    let q = other.points[f][j].point;
                    for k in 0..3 {
                        assert!(
                            (p[k] - q[k] * to_m).abs() < 1e-5,
                            "{} frame {f} point {j}: {p:?} vs {q:?}",
                            e.file
                        );
                    }
                    compared += 1;
                }
            }
        }
        assert!(compared > 0, "{}", e.file);
    }
}

/// Malformed files: an error naming the file and what is wrong, or a read with a warning.
#[test]
fn malformed_files_fail_clearly_or_warn() {
    let cases: &[(&str, Result<&str, &str>)] = &[
        ("Empty.c3d", Err("file is empty")),
        ("bad_parameter_section.c3d", Err("parameter LABELS")),
        ("badParameterOffset.c3d", Err("offset 10 to the next entry")),
        ("MACsample.c3d", Err("disagrees with POINT:SCALE")),
        ("basketball_simi.c3d", Err("flagged missing")),
        (
            "phasespace_sample.c3d",
            Ok("the header's 40 points are read"),
        ),
        ("Dance.c3d", Ok("POINT:DATA_START 0")),
        ("kyowadengyo.c3d", Ok("POINT:USED says 12; 11 is used")),
        ("mocap36.c3d", Ok("no description length byte")),
        ("short-copy_c3dio_rewrite.c3d", Ok("lost their gap flag")),
        ("sample21.c3d", Ok("duplicate labels")),
    ];
    for (name, want) in cases {
        let path = fixture(&format!("c3d/malformed/{name}"));
        match (read_c3d(&path), want) {
            (Err(e), Err(needle)) => {
                let msg = e.to_string();
                assert!(msg.contains(name) && msg.contains(needle), "{name}: {msg}");
            }
            (Ok(m), Ok(needle)) => {
                assert!(m.warnings.contains(needle), "{name}: {:?}", m.warnings);
                assert!(
                    m.num_frames > 0 && m.valid.iter().any(|v| *v),
                    "{name}: never a silent empty result"
                );
            }
            (got, _) => panic!("{name}: unexpected {:?}", got.map(|m| m.num_frames)),
        }
    }
    // The data behind the malformed-but-usable files is right, not just present.
    let p = read_c3d(&fixture("c3d/malformed/phasespace_sample.c3d")).unwrap();
    assert_eq!((p.num_points(), p.num_frames, p.rate_hz), (40, 701, 30.0));
    let k = read_c3d(&fixture("c3d/malformed/kyowadengyo.c3d")).unwrap();
    assert_eq!((k.num_points(), k.num_frames, k.first_frame), (11, 152, 33));
    let sc = read_c3d(&fixture("c3d/malformed/short-copy_c3dio_rewrite.c3d")).unwrap();
    let w = read("Walk1.c3d");
    assert_eq!(
        sc.valid, w.valid,
        "the rewrite's lost gap flags are recovered from its zero coordinates"
    );
}

#[test]
fn cli_inspect_c3d() {
    let out = bin()
        .args(["inspect", "--json"])
        .arg(fixture("c3d/vicon_zerowire.c3d"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["kind"], "markers");
    assert_eq!(j["count"], 55);
    assert_eq!(j["unlabelled"], 16);
    assert_eq!(j["rate_hz"], 100.0);
    assert_eq!(j["first_frame"], 306);
    assert_eq!(j["vendor"], "Vicon");
    assert!(j["missing_by_label"]["LASI"].is_number());
    let text = bin()
        .arg("inspect")
        .arg(fixture("c3d/Walk1.c3d"))
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("151 at 60 Hz"));
    let bad = bin()
        .arg("inspect")
        .arg(fixture("c3d/malformed/Empty.c3d"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("Empty.c3d: file is empty"));
    let missing = bin()
        .args(["inspect", "no/such/file.c3d"])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
}

#[test]
fn labels_with_no_sample_are_reported_once_at_load_and_not_used() {
    // Walk1 holds empty second copies of four labels and four virtual points never filled.
    let cap = complete4d::Capture::load(
        &fixture("c3d/Walk1.c3d"),
        &complete4d::CaptureOptions::default(),
    )
    .unwrap();
    assert!(
        cap.warnings.contains(
            "8 labels hold no sample in any frame and are ignored: RKNE#2, RANK#2, LKNE#2, LANK#2, VRKN, VLKN, VRAN, VLAN"
        ),
        "{:?}",
        cap.warnings
    );
    let m = cap.markers.as_ref().unwrap();
    let n = m.labels.len();
    for (p, l) in m.labels.iter().enumerate() {
        let seen = (0..m.data.num_frames).any(|f| m.data.valid[f * n + p]);
        if !seen {
            assert!(!m.used[p], "{l} has no sample but is used");
        }
    }
    assert!(m.used[m.labels.iter().position(|l| l == "RKNE").unwrap()]);
}
