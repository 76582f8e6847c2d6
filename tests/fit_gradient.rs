//! The whole objective's gradient against central finite differences, every term on: dense
//! (robust Chamfer with its pairs fixed), markers with placement offsets, time, the priors, the
//! rigid correction; and the refinement's free χ with its smoothness and anchor. Directional
//! derivatives along random directions per parameter block, 3 % tolerance (the cost is f32).

use std::sync::Arc;

use rand::{Rng, SeedableRng};

use complete4d::body::markers::MarkerSet;
use complete4d::body::{BodyModel, BodyPoints, MarkerPoints, ShapeBasis};
use complete4d::fit::chamfer::ScanSlot;
use complete4d::fit::data::MarkerObs;
use complete4d::fit::floor::Floor;
use complete4d::fit::layout::Layout;
use complete4d::fit::objective::{EvalState, Objective};
use complete4d::fit::weights::Weights;
use complete4d::fit::{FreeChi, RELAXED_PLACEMENT};
use complete4d::math::Mat3;
use complete4d::motion::chi::{CHI_DIM, NUM_SLOTS};

fn objective(layout: Layout, free: Option<FreeChi>) -> Objective {
    let device = complete4d::backend::autodiff_device();
    let model = BodyModel::shipped().unwrap();
    let decoder = complete4d::decoder::load::shipped(&device).unwrap().0;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let subset: Vec<usize> = (0..model.num_vertices()).step_by(37).collect();
    let body = BodyPoints::vertices(&model, Some(&subset));
    let set = MarkerSet::resolve(
        "qualisys16",
        std::path::Path::new("."),
        model.num_vertices(),
    )
    .unwrap();
    let markers = MarkerPoints::new(&set, &model);
    let m = markers.len();
    // Scans on a few slots: points in a body-sized box around the origin.
    let points: Vec<Option<Vec<[f32; 3]>>> = (0..NUM_SLOTS)
        .map(|k| {
            (k % 20 == 3).then(|| {
                (0..150)
                    .map(|_| {
                        [
                            rng.random_range(-0.3..0.3),
                            rng.random_range(-0.3..0.3),
                            rng.random_range(0.0..1.8),
                        ]
                    })
                    .collect()
            })
        })
        .collect();
    // The floor they show (their lowest points, ≈ 5 cm up): the body's feet go through it, so
    // the floor term is on.
    let floor = Floor::from_scans(&points, &Mat3::identity()).map(Arc::new);
    let scans: Vec<Option<ScanSlot>> = points.into_iter().map(|p| p.map(ScanSlot::new)).collect();
    let obs: Vec<[f32; 3]> = (0..NUM_SLOTS * m)
        .map(|_| {
            [
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                rng.random_range(0.1..1.6),
            ]
        })
        .collect();
    let mask: Vec<bool> = (0..NUM_SLOTS * m).map(|i| i % 7 != 0).collect();
    Objective {
        device: device.clone(),
        decoder,
        layout,
        body,
        joints: ShapeBasis::joints(&model),
        markers: Some(markers),
        scans: Arc::new(scans),
        floor,
        marker_obs: Some(MarkerObs::from_parts(obs, mask, m)),
        times_s: (0..NUM_SLOTS).map(|k| k as f32 * 1.1 / 99.0).collect(),
        // Scans taken between slots: at slot 3 its own time, the others towards a neighbour.
        scan_blend: (0..NUM_SLOTS)
            .map(|k| match k {
                23 => Some((24, 0.4)),
                43 => Some((42, 0.25)),
                63 | 83 => Some((k + 1, 0.5)),
                _ => None,
            })
            .collect(),
        up: Mat3::identity(),
        yaw0: 0.3,
        t0: [0.1, -0.2, 0.0],
        beta_mean: [0.1, 0.0, -0.2, 0.0, 0.0, 0.3, 0.0, 0.0],
        weights: Weights {
            dense: 1.0,
            mocap: 1.0,
            time: 1.0,
            prior_z: 0.01,
            prior_beta: 0.01,
        },
        robust_m: Some(0.1),
        refresh_always: false,
        free,
        placement: Some(0.5),
        placement_scale_m: Some(0.02),
        // Every third marker relaxed, as a calibration's outliers are.
        placement_weights: (0..m)
            .map(|i| if i % 3 == 0 { RELAXED_PLACEMENT } else { 1.0 })
            .collect(),
    }
}

/// Directional derivatives along random directions restricted to each block, against central
/// differences (pairs fixed after the first evaluation).
fn check(obj: &Objective, p0: &[f64], blocks: &[(&str, std::ops::Range<usize>, f64)]) {
    let mut st = EvalState::refreshing();
    let (c0, g, terms) = obj.evaluate(p0, &mut st).unwrap();
    assert!(c0.is_finite());
    for (name, v) in [
        ("dense", terms.dense),
        ("floor", terms.floor),
        ("mocap", terms.mocap),
        ("time", terms.time),
        ("beta2", terms.beta2),
        ("placement", terms.placement),
    ] {
        assert!(v > 0.0, "term {name} is off: {terms:?}");
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for (name, range, h) in blocks {
        for _ in 0..2 {
            let mut dir = vec![0.0f64; p0.len()];
            for i in range.clone() {
                dir[i] = rng.random_range(-1.0..1.0);
            }
            let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt();
            dir.iter_mut().for_each(|x| *x /= norm);
            let at = |s: f64| -> Vec<f64> { p0.iter().zip(&dir).map(|(p, d)| p + s * d).collect() };
            let (cp, _, _) = obj.evaluate(&at(*h), &mut st).unwrap();
            let (cm, _, _) = obj.evaluate(&at(-*h), &mut st).unwrap();
            let fd = (cp - cm) / (2.0 * h);
            let an: f64 = g.iter().zip(&dir).map(|(a, b)| a * b).sum();
            let tol = 0.03 * an.abs().max(fd.abs()) + 1e-4;
            assert!(
                (fd - an).abs() <= tol,
                "{name}: finite difference {fd:.6e} vs gradient {an:.6e}"
            );
        }
    }
}

#[test]
fn latent_objective_gradient_matches_finite_differences() {
    let base = Layout::latent(64);
    let probe = objective(base, None);
    let layout = base.with_placement(probe.markers.as_ref().unwrap().len());
    let obj = objective(layout, None);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let p0: Vec<f64> = (0..layout.len())
        .map(|i| {
            if layout.placement_range().contains(&i) {
                rng.random_range(-0.02..0.02)
            } else {
                rng.random_range(-0.3..0.3)
            }
        })
        .collect();
    check(
        &obj,
        &p0,
        &[
            // The decoder is a ReLU network, piecewise linear in (z, β): the step stays small so
            // that few units change sign. β enters the body model too; its gradient is checked
            // in the refinement layout, where no decoder is in the way.
            ("z", layout.motion_range(), 1e-3),
            ("rigid", layout.rigid_range(), 1e-3),
            ("placement", layout.placement_range(), 1e-3),
        ],
    );
}

#[test]
fn refinement_objective_gradient_matches_finite_differences() {
    let base = Layout::latent(64);
    let probe = objective(base, None);
    let layout = base
        .with_placement(probe.markers.as_ref().unwrap().len())
        .refining(0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let anchor: Vec<f32> = (0..NUM_SLOTS * CHI_DIM)
        .map(|_| rng.random_range(-0.1..0.1))
        .collect();
    let device = complete4d::backend::autodiff_device();
    let obj = objective(layout, Some(FreeChi::new(&anchor, 0, 10.0, 0.1, &device)));
    let mut p0: Vec<f64> = (0..layout.len())
        .map(|_| rng.random_range(-0.02..0.02))
        .collect();
    for (p, a) in p0.iter_mut().zip(&anchor) {
        *p += *a as f64;
    }
    // χ's time channel near the slot times (normalised by the maximum duration).
    let mut st = EvalState::refreshing();
    let (_, _, terms) = obj.evaluate(&p0, &mut st).unwrap();
    assert!(terms.smooth > 0.0, "{terms:?}");
    check(
        &obj,
        &p0,
        &[
            // A unit step over 12,400 values moves each by ~3e-4: the cost is computed in f32, so
            // smaller steps drown in its rounding.
            ("chi", layout.motion_range(), 3e-2),
            ("beta", layout.beta_range(), 1e-2),
            ("rigid", layout.rigid_range(), 1e-3),
            ("placement", layout.placement_range(), 1e-3),
        ],
    );
}

#[test]
fn residual_refinement_objective_gradient_matches_finite_differences() {
    let base = Layout::latent(64);
    let probe = objective(base, None);
    let k = 6;
    let layout = base
        .with_placement(probe.markers.as_ref().unwrap().len())
        .refining(k);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    // χ₀: the decoded mean motion, so that the residual starts from a plausible body.
    let device = complete4d::backend::autodiff_device();
    let decoder = complete4d::decoder::load::shipped(&device).unwrap().0;
    let z = burn::tensor::Tensor::<2>::zeros([1, 64], &device);
    let b = burn::tensor::Tensor::<2>::zeros([1, 8], &device);
    let anchor: Vec<f32> = decoder.decode(z, b).into_data().try_to_vec().unwrap();
    let obj = objective(layout, Some(FreeChi::new(&anchor, k, 10.0, 0.1, &device)));
    let p0: Vec<f64> = (0..layout.len())
        .map(|_| rng.random_range(-0.01..0.01))
        .collect();
    let mut st = EvalState::refreshing();
    let (_, _, terms) = obj.evaluate(&p0, &mut st).unwrap();
    assert!(terms.smooth > 0.0, "{terms:?}");
    check(
        &obj,
        &p0,
        &[
            ("coefficients", layout.motion_range(), 1e-3),
            ("beta", layout.beta_range(), 1e-2),
            ("rigid", layout.rigid_range(), 1e-3),
            ("placement", layout.placement_range(), 1e-3),
        ],
    );
}

/// The dense term alone, with scans taken between slots: the gradient of the χ values of a
/// blended scan's neighbour slot (which only the blend reaches) against central differences.
#[test]
fn a_scan_between_slots_pulls_on_both_slots() {
    let base = Layout::latent(64);
    let layout = base.refining(0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let anchor: Vec<f32> = (0..NUM_SLOTS * CHI_DIM)
        .map(|_| rng.random_range(-0.1..0.1))
        .collect();
    let device = complete4d::backend::autodiff_device();
    let mut obj = objective(layout, Some(FreeChi::new(&anchor, 0, 0.0, 0.0, &device)));
    obj.weights = Weights {
        dense: 1.0,
        ..Weights::ZERO
    };
    obj.placement = None;
    let mut p0: Vec<f64> = (0..layout.len())
        .map(|_| rng.random_range(-0.02..0.02))
        .collect();
    for (p, a) in p0.iter_mut().zip(&anchor) {
        *p += *a as f64;
    }
    let mut st = EvalState::refreshing();
    let (c0, g, terms) = obj.evaluate(&p0, &mut st).unwrap();
    assert!(c0 > 0.0 && terms.dense > 0.0, "{terms:?}");
    let motion = layout.motion_range();
    // Slot 24 has no scan of its own: its pull comes from slot 23's scan (α = 0.4) only.
    for (slot, expect_pull) in [(24usize, true), (42, true), (50, false)] {
        let range = motion.start + slot * CHI_DIM..motion.start + (slot + 1) * CHI_DIM - 1;
        let norm: f64 = g[range.clone()].iter().map(|x| x * x).sum::<f64>().sqrt();
        assert_eq!(norm > 1e-9, expect_pull, "slot {slot}: |∂L/∂χ| = {norm:e}");
        if !expect_pull {
            continue;
        }
        let mut dir = vec![0.0f64; p0.len()];
        for i in range {
            dir[i] = g[i] / norm;
        }
        let h = 1e-2;
        let at = |s: f64| -> Vec<f64> { p0.iter().zip(&dir).map(|(p, d)| p + s * d).collect() };
        let (cp, _, _) = obj.evaluate(&at(h), &mut st).unwrap();
        let (cm, _, _) = obj.evaluate(&at(-h), &mut st).unwrap();
        let fd = (cp - cm) / (2.0 * h);
        assert!(
            (fd - norm).abs() <= 0.03 * norm.max(fd.abs()) + 1e-7,
            "slot {slot}: finite difference {fd:.6e} vs gradient {norm:.6e}"
        );
    }
}
