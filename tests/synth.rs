//! The studio simulator: geometry of the scans, the markers, the files, determinism.

use std::collections::BTreeMap;
use std::path::Path;

use complete4d::body::TruthModel;
use complete4d::body::model::{forward_kinematics, skin};
use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob, run};
use complete4d::{Capture, CaptureOptions};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::common::bin;

fn job(out: &Path, noise_mm: f32, clutter: bool) -> SynthJob {
    let mut rig = RigToml::default();
    rig.scanner.depth_noise_mm = noise_mm;
    rig.scanner.points_per_frame = 2000;
    if !clutter {
        rig.scanner.outlier_rate = 0.0;
        rig.scanner.floor_clutter_rate = 0.0;
    }
    rig.mocap.dropout_rate = 0.1;
    rig.mocap.mean_gap_samples = 6.0;
    SynthJob {
        motion: MotionSource::parse("gen:speed=1.2").unwrap(),
        body: SynthBody::Phenotype(
            complete4d::body::Phenotype::parse("gender=0.3,age=0.8,height=0.5").unwrap(),
        ),
        rig,
        seed: 11,
        duration_s: 0.4,
        markers: true,
        truth_meshes: true,
        out: out.to_path_buf(),
    }
}

/// Distance from each point to the mesh (nearest over the triangles around its 6 nearest vertices),
/// and that triangle's outward normal.
fn surface_distances(
    points: &[[f32; 3]],
    verts: &[[f32; 3]],
    faces: &[[u32; 3]],
) -> Vec<(f32, [f32; 3], [f32; 3])> {
    let tree = ImmutableKdTree::new_from_slice(verts).unwrap();
    let mut around: Vec<Vec<usize>> = vec![Vec::new(); verts.len()];
    for (t, f) in faces.iter().enumerate() {
        for &v in f {
            around[v as usize].push(t);
        }
    }
    let v3 = |a: [f32; 3]| complete4d::math::Vec3::from(a);
    points
        .iter()
        .map(|p| {
            let p = v3(*p);
            let mut best = (f32::MAX, [0.0; 3], [0.0; 3]);
            for n in tree
                .query(&[p.x, p.y, p.z])
                .nearest_n::<SquaredEuclidean<f32>>(std::num::NonZero::new(6).unwrap())
                .execute()
            {
                for &t in &around[n.item as usize] {
                    let [a, b, c] = faces[t].map(|i| v3(verts[i as usize]));
                    let q = closest_on_triangle(p, a, b, c);
                    let d = (p - q).norm();
                    if d < best.0 {
                        let nrm = (b - a).cross(&(c - a)).normalize();
                        best = (d, [q.x, q.y, q.z], [nrm.x, nrm.y, nrm.z]);
                    }
                }
            }
            best
        })
        .collect()
}

fn closest_on_triangle(
    p: complete4d::math::Vec3,
    a: complete4d::math::Vec3,
    b: complete4d::math::Vec3,
    c: complete4d::math::Vec3,
) -> complete4d::math::Vec3 {
    // Ericson, Real-Time Collision Detection, 5.1.5.
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[test]
fn scan_points_lie_on_the_truth_surface_and_face_a_camera() {
    let d = tempfile::tempdir().unwrap();
    let j = job(d.path(), 0.0, false);
    run(&j).unwrap();
    let truth = TruthModel::shipped().unwrap();
    let cams = j.rig.cameras();
    for f in [0usize, 10, 20] {
        let (scan, _) =
            complete4d::io::ply::read_ply(&d.path().join(format!("scans/frame_{f:05}.ply")))
                .unwrap();
        let (mesh, _) =
            complete4d::io::ply::read_ply(&d.path().join(format!("truth/meshes/frame_{f:05}.ply")))
                .unwrap();
        assert_eq!(scan.points.len(), 2000);
        let ds = surface_distances(&scan.points, &mesh.points, &truth.faces);
        let worst = ds.iter().map(|x| x.0).fold(0.0, f32::max);
        assert!(
            worst < 2e-4,
            "frame {f}: a noiseless point is {worst} m off the surface"
        );
        for (dist, q, n) in &ds {
            let _ = dist;
            let faces_one = cams.iter().any(|c| {
                (c.center.coords - complete4d::math::Vec3::from(*q))
                    .dot(&complete4d::math::Vec3::from(*n))
                    > 0.0
            });
            assert!(
                faces_one,
                "a point on a surface facing away from every camera"
            );
        }
    }
    // With depth noise the distances follow it.
    let d2 = tempfile::tempdir().unwrap();
    let j2 = job(d2.path(), 3.0, false);
    run(&j2).unwrap();
    let (scan, _) =
        complete4d::io::ply::read_ply(&d2.path().join("scans/frame_00010.ply")).unwrap();
    let (mesh, _) =
        complete4d::io::ply::read_ply(&d2.path().join("truth/meshes/frame_00010.ply")).unwrap();
    let mut dist: Vec<f32> = surface_distances(&scan.points, &mesh.points, &truth.faces)
        .iter()
        .map(|x| x.0)
        .collect();
    dist.sort_by(f32::total_cmp);
    let median = dist[dist.len() / 2];
    let p99 = dist[dist.len() * 99 / 100];
    assert!(
        (0.0012..0.0035).contains(&median),
        "median distance {median} for σ = 3 mm"
    );
    assert!(p99 < 0.012, "p99 {p99}");
}

#[test]
fn a_skirt_hides_the_legs_from_the_scanner_and_the_truth_stays_the_body() {
    let d = tempfile::tempdir().unwrap();
    let mut j = job(d.path(), 0.0, false);
    j.rig.clothing.skirt_length_m = 0.5;
    j.rig.clothing.skirt_flare_m = 0.1;
    run(&j).unwrap();
    let truth = TruthModel::shipped().unwrap();
    let (scan, _) = complete4d::io::ply::read_ply(&d.path().join("scans/frame_00010.ply")).unwrap();
    let (mesh, _) =
        complete4d::io::ply::read_ply(&d.path().join("truth/meshes/frame_00010.ply")).unwrap();
    let ds = surface_distances(&scan.points, &mesh.points, &truth.faces);
    let far: Vec<f32> = scan
        .points
        .iter()
        .zip(&ds)
        .filter(|(_, d)| d.0 > 0.04)
        .map(|(p, _)| p[2])
        .collect();
    // The cloth stands off the body: a good share of the points, all between the knees and the
    // waist (the truth body's pelvis is near 1 m up).
    let share = far.len() as f32 / scan.points.len() as f32;
    assert!(share > 0.15, "{share} of the points off the body");
    assert!(far.iter().all(|z| (0.3..1.2).contains(z)), "{far:?}");
    // The rest is the body as before, to the noiseless scanner's rounding.
    let near = ds.iter().filter(|d| d.0 < 2e-4).count();
    assert!(near + far.len() >= scan.points.len() * 95 / 100);
    // Out of range: a clear error naming the field.
    let bad = "[clothing]\nskirt_length_m = 3.0\n";
    let path = d.path().join("rig.toml");
    std::fs::write(&path, bad).unwrap();
    let e = RigToml::load(&path).unwrap_err().to_string();
    assert!(e.contains("clothing.skirt_length_m"), "{e}");
}

#[test]
fn markers_are_truth_plus_offset_with_the_configured_gaps() {
    let d = tempfile::tempdir().unwrap();
    let j = job(d.path(), 2.0, true);
    run(&j).unwrap();
    let cap = Capture::load(d.path(), &CaptureOptions::default()).unwrap();
    let m = cap.markers.unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("truth/truth.json")).unwrap())
            .unwrap();
    let t = truth["markers_truth_capture_m"].as_array().unwrap();
    let n = m.labels.len();
    assert_eq!(n, 16);
    assert_eq!(t.len(), m.data.num_frames * n);
    let mut worst = 0.0f32;
    for f in 0..m.data.num_frames {
        for k in 0..n {
            if let Some(p) = m.position(f, k) {
                let q = &t[f * n + k];
                let e = (0..3)
                    .map(|a| (p[a] - q[a].as_f64().unwrap() as f32).powi(2))
                    .sum::<f32>()
                    .sqrt();
                worst = worst.max(e);
            }
        }
    }
    assert!(
        worst < 0.006,
        "marker error {worst} m for 1 mm jitter (calibration and clock applied)"
    );
    let missing = m.data.missing_fraction();
    assert!(
        (0.03..0.2).contains(&missing),
        "missing {missing} for a configured 10 %"
    );
    // The marker clock: the first sample is 12.5 ms before the capture start minus one period.
    assert!((m.time_s(0) - (-0.0025)).abs() < 1e-6, "{}", m.time_s(0));
}

#[test]
fn a_placement_error_moves_the_markers_and_none_keeps_them() {
    // The same capture three times: on the set, on the set again, and with a 15 mm placement
    // error; the truth markers (capture frame) compared frame by frame.
    let markers = |placement_mm: f32| {
        let d = tempfile::tempdir().unwrap();
        let mut j = job(d.path(), 2.0, false);
        j.truth_meshes = false;
        j.rig.scanner.points_per_frame = 200;
        j.rig.mocap.placement_error_mm = placement_mm;
        run(&j).unwrap();
        let truth: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.path().join("truth/truth.json")).unwrap(),
        )
        .unwrap();
        truth["markers_truth_capture_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| std::array::from_fn(|a| p[a].as_f64().unwrap()))
            .collect::<Vec<[f64; 3]>>()
    };
    let (a, b, c) = (markers(0.0), markers(0.0), markers(15.0));
    assert_eq!(a, b);
    assert_eq!(a.len(), c.len());
    let d: Vec<f64> = a
        .iter()
        .zip(&c)
        .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>().sqrt())
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    assert!(
        (0.010..0.030).contains(&mean),
        "mean marker displacement {mean} m"
    );
    // A placement error out of range is refused, naming the field.
    let d = tempfile::tempdir().unwrap();
    let mut j = job(d.path(), 2.0, false);
    j.rig.mocap.placement_error_mm = 150.0;
    let e = run(&j).unwrap_err().to_string();
    assert!(e.contains("mocap.placement_error_mm"), "{e}");
}

#[test]
fn same_seed_same_bytes_and_inspect_reports_the_rig() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for d in [&a, &b] {
        bin()
            .args([
                "-q",
                "synth",
                "--motion",
                "gen:speed=1.0,arms=carry_front",
                "--seed",
                "5",
                "--duration",
                "0.3",
                "--points",
                "500",
                "-o",
            ])
            .arg(d.path())
            .assert()
            .success();
    }
    let files = |d: &Path| -> BTreeMap<String, Vec<u8>> {
        walk(d)
            .into_iter()
            .map(|p| {
                (
                    p.strip_prefix(d).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                )
            })
            .collect()
    };
    let (fa, fb) = (files(a.path()), files(b.path()));
    assert!(fa.len() > 20);
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(
            fb[k] == *v,
            "{k} differs between two runs with the same seed"
        );
    }
    let out = bin()
        .args(["inspect", "--json"])
        .arg(a.path())
        .output()
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["scans"]["frames"], 16);
    assert_eq!(j["scans"]["rate_hz"], 50.0);
    assert_eq!(j["scans"]["points_per_frame"]["max"], 500);
    assert_eq!(j["markers"]["count"], 16);
    assert_eq!(j["markers"]["rate_hz"], 100.0);
    let other = bin()
        .args([
            "-q",
            "synth",
            "--seed",
            "6",
            "--duration",
            "0.3",
            "--points",
            "500",
            "-o",
        ])
        .arg(b.path().join("other"))
        .output()
        .unwrap();
    assert!(other.status.success());
    assert_ne!(
        std::fs::read(a.path().join("scans/frame_00003.ply")).unwrap(),
        std::fs::read(b.path().join("other/scans/frame_00003.ply")).unwrap()
    );
    let bad = bin()
        .args(["synth", "--motion", "gen:speed=9", "-o"])
        .arg(b.path().join("bad"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

fn walk(d: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

#[test]
fn the_embedded_sample_is_a_capture_from_the_simulator() {
    let cap = Capture::load(
        &crate::common::fixture("sample_capture"),
        &CaptureOptions::default(),
    )
    .unwrap();
    assert_eq!(cap.scans.as_ref().unwrap().frames.len(), 13);
    assert_eq!(cap.segments.len(), 1);
    assert!(cap.warnings.is_empty(), "{:?}", cap.warnings);
    // Its truth reproduces: the truth mesh of a frame from truth.json matches the scan points.
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(crate::common::fixture("sample_capture/truth/truth.json"))
            .unwrap(),
    )
    .unwrap();
    let ph: Vec<f64> = truth["phenotype"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let model = TruthModel::shipped().unwrap();
    let (rest, j) = model.rest(&complete4d::body::Phenotype::new(ph.try_into().unwrap()).unwrap());
    let fr = &truth["scanner_frames"][6];
    let pose = complete4d::body::Pose {
        rotations: std::array::from_fn(|k| {
            let a = &fr["axis_angle"][k];
            complete4d::body::rotation::matrix_from_axis_angle(&complete4d::math::Vec3::new(
                a[0].as_f64().unwrap() as f32,
                a[1].as_f64().unwrap() as f32,
                a[2].as_f64().unwrap() as f32,
            ))
        }),
        translation: complete4d::math::Vec3::new(
            fr["translation_m"][0].as_f64().unwrap() as f32,
            fr["translation_m"][1].as_f64().unwrap() as f32,
            fr["translation_m"][2].as_f64().unwrap() as f32,
        ),
    };
    let verts = skin(&rest, &model.weights, &forward_kinematics(&j, &pose));
    let scan = &cap.scans.as_ref().unwrap().frames[6].points;
    let ds = surface_distances(scan, &verts, &model.faces);
    let near = ds.iter().filter(|x| x.0 < 0.01).count();
    assert!(
        near as f64 > 0.95 * scan.len() as f64,
        "{near}/{} points within 1 cm of the truth surface",
        scan.len()
    );
}
