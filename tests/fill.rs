//! Gap filling: `markers_filled.c3d` of a whole trial keeps every recorded sample and every other
//! byte of the input, fills gaps without a step where the body is fitted, and reports what it
//! leaves open; the C3D patch keeps a real file's analog channels, force platforms and events.

use std::path::Path;

use complete4d::body::BodyModel;
use complete4d::capture::resample::DataSelection;
use complete4d::fit::FitOptions;
use complete4d::io::c3d::{SampleEdit, parse_c3d, patch_samples, read_c3d};
use complete4d::pipeline::{FitJob, run_fit_with};
use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob, run_with_truth};

use crate::common::fixture;

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>().sqrt()
}

/// A 2.6 s simulated walk with markers (100 Hz) and no scans worth fitting.
fn walk(out: &Path) {
    let mut rig = RigToml::default();
    rig.scanner.rate_hz = 5.0;
    rig.scanner.points_per_frame = 50;
    let job = SynthJob {
        motion: MotionSource::parse("gen:speed=1.2").unwrap(),
        body: SynthBody::Beta([0.2, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        rig,
        seed: 5,
        duration_s: 2.6,
        markers: true,
        truth_meshes: false,
        out: out.to_path_buf(),
    };
    run_with_truth(&job).unwrap();
}

#[test]
fn a_whole_trial_gets_its_c3d_back_with_the_gaps_filled_and_the_rest_as_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let cap_dir = dir.path().join("capture");
    walk(&cap_dir);
    std::fs::remove_file(cap_dir.join("segments.toml")).unwrap();
    let c3d = cap_dir.join("markers.c3d");
    let original = read_c3d(&c3d).unwrap();
    let n = original.num_points();
    let frames = original.num_frames;
    assert!(frames > 200 && n >= 8, "{frames} frames, {n} points");
    // Gaps: an interior one of 0.25 s, one at the trial's start, a marker never recorded, and a
    // stretch of 5 frames where no marker is recorded.
    let (interior, start_gap, never) = (0usize, 3usize, 5usize);
    let stretch = 150..155;
    let mut cut = Vec::new();
    cut.extend((100..125).map(|f| (f, interior)));
    cut.extend((0..15).map(|f| (f, start_gap)));
    cut.extend((0..frames).map(|f| (f, never)));
    for f in stretch.clone() {
        cut.extend((0..n).map(|m| (f, m)));
    }
    cut.sort();
    cut.dedup();
    let edits: Vec<SampleEdit> = cut
        .iter()
        .map(|&(frame, point)| SampleEdit {
            frame,
            point,
            position_m: None,
        })
        .collect();
    let bytes = std::fs::read(&c3d).unwrap();
    let gapped_bytes = patch_samples(&bytes, &original, &edits).unwrap();
    std::fs::write(&c3d, &gapped_bytes).unwrap();
    let gapped = read_c3d(&c3d).unwrap();
    for &(f, m) in &cut {
        assert!(gapped.position(f, m).is_none());
    }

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
    run_fit_with(&job, &decoder, &model, &|_, _, _| {}).unwrap();
    let path = out.join("trial/markers_filled.c3d");
    let filled_bytes = std::fs::read(&path).unwrap();
    let filled = parse_c3d(&filled_bytes, &path).unwrap();

    // Same file but for the filled samples: header, parameters, analog data, every recorded
    // sample byte for byte.
    assert_eq!(filled_bytes.len(), gapped_bytes.len());
    let l = &gapped.storage_layout;
    let differs: Vec<usize> = (0..filled_bytes.len())
        .filter(|&i| filled_bytes[i] != gapped_bytes[i])
        .collect();
    assert!(!differs.is_empty(), "nothing was filled");
    for &i in &differs {
        assert!(i >= l.start, "byte {i} before the point data changed");
        let (f, rest) = ((i - l.start) / l.frame_bytes, (i - l.start) % l.frame_bytes);
        let per_point = l.frame_bytes / n;
        let m = rest / per_point;
        assert!(
            gapped.position(f, m).is_none(),
            "recorded sample frame {f} point {m} changed"
        );
    }
    assert_eq!(filled.labels, gapped.labels);
    assert_eq!(filled.first_frame, gapped.first_frame);

    // The interior gap is filled near the truth, and meets the data without a step.
    let truth = |f: usize, m: usize| original.position(f, m).unwrap();
    let got = |f: usize, m: usize| filled.position(f, m).expect("filled");
    let mean_mm = (100..125)
        .map(|f| dist(got(f, interior), truth(f, interior)))
        .sum::<f32>()
        / 25.0
        * 1000.0;
    assert!(
        mean_mm < 10.0,
        "interior gap: mean {mean_mm} mm from the truth"
    );
    // The step into and out of the gap is no larger than the marker's own frame-to-frame motion
    // next to it (the simulated markers carry noise).
    let motion = |f: usize| dist(truth(f, interior), truth(f + 1, interior));
    for (inside, outside, around) in [(100, 99, 94..99), (124, 125, 125..130)] {
        let step = dist(got(inside, interior), truth(outside, interior));
        let own = around.map(motion).fold(0.0, f32::max);
        assert!(
            step <= own + 0.001,
            "frame {inside}: a step of {step} m where the marker moves up to {own} m"
        );
    }
    // The gap at the start is filled from its recorded end.
    assert!((0..15).all(|f| filled.position(f, start_gap).is_some()));

    // What was not filled is reported, per label.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("trial/trial.json")).unwrap())
            .unwrap();
    let fill = &report["markers_filled"];
    assert_eq!(fill["file"], "markers_filled.c3d");
    let never_label = &gapped.labels[never];
    let open = fill["labels"][never_label]["open"].as_array().unwrap();
    assert!(
        open.iter()
            .any(|o| o["reason"].as_str().unwrap().contains("never recorded")),
        "{open:?}"
    );
    assert!((0..frames).all(|f| filled.position(f, never).is_none()));
    for f in stretch.clone() {
        for m in 0..n {
            assert!(
                filled.position(f, m).is_none(),
                "frame {f} point {m} filled where no marker is recorded"
            );
        }
    }
    let number = gapped.first_frame + stretch.start as u32;
    let interior_label = &gapped.labels[interior];
    let open_interior = fill["labels"][interior_label]["open"].as_array().unwrap();
    assert!(
        open_interior
            .iter()
            .any(|o| o["frames"][0].as_u64() <= Some(number as u64)
                && o["frames"][1].as_u64() >= Some(number as u64)),
        "{open_interior:?}"
    );
    let filled_ranges = fill["labels"][interior_label]["filled"].as_array().unwrap();
    let cut_start = u64::from(gapped.first_frame) + 100;
    let ours: Vec<_> = filled_ranges
        .iter()
        .filter(|r| r["frames"][0].as_u64() == Some(cut_start))
        .collect();
    assert_eq!(ours.len(), 1, "{filled_ranges:?}");
    assert_eq!(ours[0]["frames"][1].as_u64(), Some(cut_start + 24));
    assert_eq!(ours[0]["rule"], "blend", "{filled_ranges:?}");
    let weights: f64 = ours[0]["blend"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["weight"].as_f64().unwrap())
        .sum();
    assert!((weights - 1.0).abs() < 1e-9, "{filled_ranges:?}");
}

#[test]
fn patching_a_real_trial_keeps_its_analog_channels_force_platforms_and_events() {
    let path = fixture("c3d/Walk1.c3d");
    let data = read_c3d(&path).unwrap();
    let n = data.num_points();
    // Fill the first missing samples of the file (or move recorded ones where it has none).
    let mut edits = Vec::new();
    for f in 0..data.num_frames {
        for m in 0..n {
            if edits.len() < 50 && data.position(f, m).is_none() {
                edits.push(SampleEdit {
                    frame: f,
                    point: m,
                    position_m: Some([0.5, 0.25, 1.0]),
                });
            }
        }
    }
    if edits.is_empty() {
        edits.push(SampleEdit {
            frame: 1,
            point: 0,
            position_m: Some([0.5, 0.25, 1.0]),
        });
    }
    let bytes = std::fs::read(&path).unwrap();
    let out = patch_samples(&bytes, &data, &edits).unwrap();
    // Only the edited samples' bytes change: header, parameters and analog samples are kept.
    let l = &data.storage_layout;
    let per_point = if l.is_float { 16 } else { 8 };
    assert_eq!(out.len(), bytes.len());
    for i in (0..out.len()).filter(|&i| out[i] != bytes[i]) {
        let k = i
            .checked_sub(l.start)
            .expect("a byte before the data changed");
        let (f, within) = (k / l.frame_bytes, k % l.frame_bytes);
        assert!(within < n * per_point, "byte {i}: analog data changed");
        let m = within / per_point;
        assert!(
            edits.iter().any(|e| e.frame == f && e.point == m),
            "byte {i}: frame {f} point {m} changed but was not edited"
        );
    }
    let back = parse_c3d(&out, &path).unwrap();
    for e in &edits {
        let p = back.position(e.frame, e.point).unwrap();
        assert!(dist(p, [0.5, 0.25, 1.0]) < 1e-3, "{p:?}");
    }
    assert!(!data.events.is_empty(), "the fixture has events");
    assert_eq!(back.events, data.events);
    // c3dio reads the analog channels, the force platforms and the events unchanged.
    let dir = tempfile::tempdir().unwrap();
    let written = dir.path().join("patched.c3d");
    std::fs::write(&written, &out).unwrap();
    let a = c3dio::C3d::load_path(path.clone()).unwrap();
    let b = c3dio::C3d::load_path(written.clone()).unwrap();
    assert_eq!(format!("{:?}", a.analog), format!("{:?}", b.analog));
    assert_eq!(format!("{:?}", a.forces), format!("{:?}", b.forces));
    assert_eq!(format!("{:?}", a.events), format!("{:?}", b.events));
    assert_eq!(a.points.labels, b.points.labels);
}
