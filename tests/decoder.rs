//! The motion decoder: weight files, training, the shipped weights.

use burn::tensor::{Tensor, TensorData};
use complete4d::body::BodyModel;
use complete4d::decoder::load::{ReferenceOutput, load, reference_output, save, shipped};
use complete4d::decoder::model::{Cvae, DecoderConfig};
use complete4d::decoder::train::{TrainConfig, read_checkpoint, train};
use complete4d::motion::chi::{CHI_DIM, NUM_SLOTS};
use complete4d::motion::dataset::{BuildOptions, build};

use crate::common::fixture;

fn small() -> DecoderConfig {
    DecoderConfig {
        latent: 16,
        hidden: [32, 24],
        basis: 8,
    }
}

fn decode(m: &Cvae, seed: f32) -> Vec<f32> {
    let device = m.basis().device();
    let l = m.config.latent;
    let z: Vec<f32> = (0..l).map(|i| ((i as f32 + seed) * 0.37).sin()).collect();
    let b: Vec<f32> = (0..8).map(|i| 0.1 * i as f32 - 0.3).collect();
    m.decode(
        Tensor::from_data(TensorData::new(z, [1, l]), &device),
        Tensor::from_data(TensorData::new(b, [1, 8]), &device),
    )
    .into_data()
    .try_to_vec::<f32>()
    .unwrap()
}

#[test]
fn forward_shapes_hold() {
    let device = complete4d::backend::autodiff_device();
    let m = Cvae::new(&small(), &device);
    let out = decode(&m, 0.0);
    assert_eq!(out.len(), NUM_SLOTS * CHI_DIM);
    let chi = Tensor::<3>::from_data(
        TensorData::new(out.repeat(3), [3, NUM_SLOTS, CHI_DIM]),
        &device,
    );
    let (mu, logvar) = m.encode(chi);
    assert_eq!(mu.dims(), [3, 16]);
    assert_eq!(logvar.dims(), [3, 16]);
}

#[test]
fn save_load_round_trip_is_bit_exact() {
    let device = complete4d::backend::autodiff_device();
    let m = Cvae::new(&small(), &device);
    let dir = tempfile::tempdir().unwrap();
    save(&m, serde_json::json!({"note": "test"}), dir.path()).unwrap();
    let (back, card) = load(dir.path(), &device).unwrap();
    assert_eq!(card.config, small());
    for s in [0.0, 1.5, -3.0] {
        let (a, b) = (decode(&m, s), decode(&back, s));
        assert!(
            a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "decoded outputs differ"
        );
    }
    // Saving the loaded model gives the same bytes.
    let dir2 = tempfile::tempdir().unwrap();
    save(&back, serde_json::json!({"note": "test"}), dir2.path()).unwrap();
    let bytes = |d: &std::path::Path| std::fs::read(d.join("decoder.safetensors")).unwrap();
    assert_eq!(bytes(dir.path()), bytes(dir2.path()));
}

#[test]
fn loading_another_architecture_fails_clearly() {
    let device = complete4d::backend::autodiff_device();
    let m = Cvae::new(&small(), &device);
    let dir = tempfile::tempdir().unwrap();
    save(&m, serde_json::json!({}), dir.path()).unwrap();
    let card = dir.path().join("decoder.json");
    let text = std::fs::read_to_string(&card).unwrap();
    std::fs::write(&card, text.replacen("32", "48", 1)).unwrap();
    let e = load(dir.path(), &device).unwrap_err().to_string();
    assert!(e.contains("does not match the architecture"), "{e}");
    assert!(e.contains("decoder.safetensors"), "{e}");
    // A card for another χ representation.
    std::fs::write(
        &card,
        text.replace("\"num_slots\": 100", "\"num_slots\": 50"),
    )
    .unwrap();
    let e = load(dir.path(), &device).unwrap_err().to_string();
    assert!(e.contains("χ constants"), "{e}");
    // No weights at all.
    std::fs::remove_file(dir.path().join("decoder.safetensors")).unwrap();
    let e = load(dir.path(), &device).unwrap_err().to_string();
    assert!(e.contains("decoder.safetensors"), "{e}");
}

#[test]
fn a_tiny_training_run_lowers_the_loss() {
    let model = BodyModel::shipped().unwrap();
    let opts = BuildOptions {
        count: 40,
        seed: 3,
        calibration_bvh: vec![complete4d::motion::dataset::BvhSource::File(fixture(
            "bvh/02_01.bvh",
        ))],
        real_bvh: Vec::new(),
        test_subjects: Vec::new(),
        real_copies: 2,
        threads: 2,
    };
    let (data, _, _) = build(&model, &opts, &|_| {}).unwrap();
    let cfg = TrainConfig {
        model: small(),
        epochs_phase1: 12,
        epochs_phase2: 1,
        batch_phase1: 8,
        batch_phase2: 8,
        mesh_vertex_stride: 50,
        checkpoint_every: 100,
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let (_, state) = train(&data, &cfg, dir.path(), None, &|_, _, _, _| {}).unwrap();
    let p1: Vec<_> = state.history.iter().filter(|e| e.phase == 1).collect();
    assert_eq!(p1.len(), 12);
    let (first, last) = (&p1[0].losses, &p1[p1.len() - 1].losses);
    // Pose and translation reconstruction both fall.
    assert!(last[0] < 0.8 * first[0], "pose {first:?} -> {last:?}");
    assert!(last[1] < first[1], "translation {first:?} -> {last:?}");
    let p2: Vec<_> = state.history.iter().filter(|e| e.phase == 2).collect();
    assert_eq!(p2.len(), 1);
    assert!(p2[0].losses.iter().all(|x| x.is_finite()));
    assert!(
        state
            .history
            .iter()
            .all(|e| e.weights.iter().all(|w| w.is_finite() && *w > 0.0))
    );
}

#[test]
fn phase_three_trains_on_real_cycles_and_resumes_as_the_same_run() {
    // A dataset with real training cycles (02_01 in 2 copies) among generated ones.
    let model = BodyModel::shipped().unwrap();
    let opts = BuildOptions {
        count: 24,
        seed: 5,
        calibration_bvh: Vec::new(),
        real_bvh: vec![complete4d::motion::dataset::BvhSource::File(fixture(
            "bvh/02_01.bvh",
        ))],
        test_subjects: Vec::new(),
        real_copies: 2,
        threads: 2,
    };
    let (data, _, _) = build(&model, &opts, &|_| {}).unwrap();
    assert!(data.split(false).iter().any(|&i| data.meta[i].is_real()));
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("tiny.safetensors");
    data.save(&dataset).unwrap();
    let config = dir.path().join("train.toml");
    std::fs::write(
        &config,
        "epochs_phase1 = 3\nepochs_phase2 = 1\nepochs_phase3 = 2\nbatch_phase1 = 8\n\
         batch_phase2 = 8\nmesh_vertex_stride = 50\ncheckpoint_every = 1\n\
         [model]\nlatent = 16\nhidden = [32, 24]\nbasis = 8\n",
    )
    .unwrap();
    // Each run in its own process: the sampling noise comes from the backend's process-wide
    // generator, which the other tests of this binary draw from too.
    let run_train = |args: &[&std::ffi::OsStr]| {
        crate::common::bin()
            .arg("train")
            .arg("-q")
            .arg("--dataset")
            .arg(&dataset)
            .args(args)
            .assert()
            .success();
    };
    let (straight, resumed) = (dir.path().join("straight"), dir.path().join("resumed"));
    run_train(&[
        "--config".as_ref(),
        config.as_os_str(),
        "-o".as_ref(),
        straight.as_os_str(),
    ]);
    let p2 = straight.join("checkpoints/checkpoint_phase2");
    run_train(&[
        "--resume".as_ref(),
        p2.as_os_str(),
        "-o".as_ref(),
        resumed.as_os_str(),
    ]);
    let device = complete4d::backend::autodiff_device();
    let (_, s1, _) =
        read_checkpoint(&straight.join("checkpoints/checkpoint_phase3"), &device).unwrap();
    let last2 = s1.history.iter().rfind(|e| e.phase == 2).unwrap();
    let p3: Vec<_> = s1.history.iter().filter(|e| e.phase == 3).collect();
    assert_eq!(p3.len(), 2);
    // Phase 3 keeps phase 2's final task weights.
    assert!(p3.iter().all(|e| e.weights == last2.weights), "{p3:?}");
    assert!(p3.iter().all(|e| e.losses.iter().all(|x| x.is_finite())));
    // Resumed from phase 2's last checkpoint, phase 3 gives the same weight file.
    let bytes = |d: &std::path::Path| std::fs::read(d.join("decoder.safetensors")).unwrap();
    assert!(
        bytes(&straight) == bytes(&resumed),
        "straight and resumed phase 3 differ"
    );
    // And it moved the weights.
    let (end2, _) = load(&p2, &device).unwrap();
    let (end3, _) = load(&straight, &device).unwrap();
    let (a, b) = (decode(&end2, 0.5), decode(&end3, 0.5));
    let moved = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(
        moved > 1e-4,
        "phase 3 left the weights as phase 2 ended ({moved})"
    );
    // Without real training cycles phase 3 is refused.
    let generated = BuildOptions {
        real_bvh: Vec::new(),
        ..opts
    };
    let (gdata, _, _) = build(&model, &generated, &|_| {}).unwrap();
    let cfg = TrainConfig {
        model: small(),
        epochs_phase3: 1,
        ..Default::default()
    };
    let e = train(&gdata, &cfg, dir.path(), None, &|_, _, _, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("real training segments"), "{e}");
}

#[test]
fn the_shipped_weights_reproduce_their_reference_output() {
    let device = complete4d::backend::autodiff_device();
    let (m, card) = shipped(&device).unwrap();
    assert_eq!(card.config, DecoderConfig::default());
    let stored: ReferenceOutput =
        serde_json::from_str(complete4d::decoder::load::SHIPPED_REFERENCE).unwrap();
    let now = reference_output(&m).unwrap();
    assert_eq!(now.z, stored.z);
    assert_eq!(now.chi.len(), stored.chi.len());
    let worst = now
        .chi
        .iter()
        .zip(&stored.chi)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "largest difference {worst}");
    // The output is a motion: finite, and not constant.
    assert!(now.chi.iter().all(|x| x.is_finite()));
    assert!(now.chi.iter().any(|x| (x - now.chi[0]).abs() > 1e-3));
}

#[test]
fn a_decoder_with_another_latent_size_fits() {
    // An untrained decoder with a 32-dimensional latent code: the fit sizes its parameter vector
    // from the decoder (it used to assume 64 and panic inside burn).
    let device = complete4d::backend::autodiff_device();
    let cfg = DecoderConfig {
        latent: 32,
        hidden: [32, 24],
        basis: 8,
    };
    let m = Cvae::new(&cfg, &device);
    let dir = tempfile::tempdir().unwrap();
    save(&m, serde_json::json!({"note": "latent 32"}), dir.path()).unwrap();
    let out = tempfile::tempdir().unwrap();
    crate::common::bin()
        .args(["-q", "fit"])
        .arg(fixture("sample_capture"))
        .args(["--no-scans", "--refine", "20", "--decoder"])
        .arg(dir.path())
        .arg("-o")
        .arg(out.path())
        .assert()
        .success();
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("cycle_01/report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["fit"]["z"].as_array().unwrap().len(), 32);
}
