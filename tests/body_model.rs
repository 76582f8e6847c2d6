//! The body models against Anny itself (models/body/reference.safetensors, computed by the
//! exporter with Anny's own forward pass), within the errors the model card states
//! (models/body/export_stats.json), and the burn path against the plain-Rust path.

use std::path::Path;

use burn::tensor::{Tensor, TensorData};
use complete4d::body::fk_grad::{M3, Rigid, kinematics, skinning_transforms};
use complete4d::body::lbs::BodyTensors;
use complete4d::body::model::{NUM_BETAS, Pose};
use complete4d::body::skin_grad::skin;
use complete4d::body::{BodyModel, MarkerPoints, MarkerSet, Phenotype, ShapeBasis, TruthModel};
use complete4d::io::tensors::TensorFile;
use complete4d::math::Mat3;

struct Reference {
    phenotypes: Vec<f32>,
    betas: Vec<f32>,
    rotations: Vec<f32>,
    translations: Vec<f32>,
    rest_vertices: Vec<f32>,
    rest_joints: Vec<f32>,
    posed_vertices: Vec<f32>,
    posed_joints: Vec<f32>,
    n: usize,
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn reference() -> Reference {
    let path = root().join("models/body/reference.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let t = TensorFile::parse(&bytes, &path).unwrap();
    let n = t.shape("phenotypes").unwrap()[0];
    let v = 6933;
    Reference {
        phenotypes: t.f32s("phenotypes", &[n, 6]).unwrap(),
        betas: t.f32s("betas", &[n, 8]).unwrap(),
        rotations: t.f32s("local_rotations", &[n, 22, 3, 3]).unwrap(),
        translations: t.f32s("translations", &[n, 3]).unwrap(),
        rest_vertices: t.f32s("rest_vertices", &[n, v, 3]).unwrap(),
        rest_joints: t.f32s("rest_joints", &[n, 22, 3]).unwrap(),
        posed_vertices: t.f32s("posed_vertices", &[n, v, 3]).unwrap(),
        posed_joints: t.f32s("posed_joints", &[n, 22, 3]).unwrap(),
        n,
    }
}

fn stats() -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(root().join("models/body/export_stats.json")).unwrap(),
    )
    .unwrap()
}

impl Reference {
    fn phenotype(&self, i: usize) -> Phenotype {
        Phenotype::new(std::array::from_fn(|k| self.phenotypes[i * 6 + k] as f64)).unwrap()
    }

    fn pose(&self, i: usize) -> Pose {
        let r = &self.rotations[i * 198..(i + 1) * 198];
        Pose {
            rotations: std::array::from_fn(|j| Mat3::from_row_slice(&r[j * 9..j * 9 + 9])),
            translation: complete4d::math::Vec3::from_row_slice(
                &self.translations[i * 3..i * 3 + 3],
            ),
        }
    }

    fn slice<'a>(&self, data: &'a [f32], i: usize) -> &'a [f32] {
        let per = data.len() / self.n;
        &data[i * per..(i + 1) * per]
    }

    /// Number of adult cases (the exporter puts the uniform-prior cases last, a quarter of them).
    fn adults(&self) -> usize {
        self.n - self.n / 4
    }
}

fn errors_mm(a: &[[f32; 3]], b: &[f32]) -> (f64, f64) {
    let mut sum = 0.0;
    let mut max = 0.0f64;
    for (p, q) in a.iter().zip(b.chunks_exact(3)) {
        let d = (((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)) as f64)
            .sqrt()
            * 1000.0;
        sum += d;
        max = max.max(d);
    }
    (sum / a.len() as f64, max)
}

#[test]
fn truth_model_reproduces_anny() {
    let r = reference();
    let truth = TruthModel::shipped().unwrap();
    let st = stats();
    let f16_max = st["truth_f16_uniform_max_mm"]
        .as_f64()
        .unwrap()
        .max(st["truth_f16_max_mm"].as_f64().unwrap());
    let toe_max = st["posed_exact_dense_max_mm"].as_f64().unwrap();
    for i in 0..r.n {
        let ph = r.phenotype(i);
        let (v, j) = truth.rest(&ph);
        let (_, vmax) = errors_mm(&v, r.slice(&r.rest_vertices, i));
        assert!(
            vmax <= f16_max * 1.05 + 0.02,
            "case {i}: rest vertices {vmax:.3} mm"
        );
        let (_, jmax) = errors_mm(&j, r.slice(&r.rest_joints, i));
        assert!(jmax < 0.05, "case {i}: rest joints {jmax:.4} mm");
        let (pv, skel) = truth.posed(&ph, &r.pose(i));
        let (_, pmax) = errors_mm(&pv, r.slice(&r.posed_vertices, i));
        assert!(
            pmax <= toe_max + f16_max + 0.05,
            "case {i}: posed vertices {pmax:.3} mm (merged toe joint bound {toe_max:.2})"
        );
        let joints: Vec<[f32; 3]> = skel.joints.iter().map(|p| [p.x, p.y, p.z]).collect();
        let (_, pj) = errors_mm(&joints, r.slice(&r.posed_joints, i));
        assert!(pj < 0.05, "case {i}: posed joints {pj:.4} mm");
    }
}

#[test]
fn fitting_model_is_within_the_model_card() {
    let r = reference();
    let m = BodyModel::shipped().unwrap();
    let st = stats();
    let (card_mean, card_max) = (
        st["posed_fit_adult_mean_mm"].as_f64().unwrap(),
        st["posed_fit_adult_max_mm"].as_f64().unwrap(),
    );
    let (mut sum, mut max) = (0.0, 0.0f64);
    for i in 0..r.adults() {
        let beta = m.beta_of_phenotype(&r.phenotype(i));
        for (k, b) in beta.iter().enumerate() {
            assert!(
                (b - r.betas[i * 8 + k]).abs() < 1e-3,
                "case {i}: beta {k} {b} vs {}",
                r.betas[i * 8 + k]
            );
        }
        let (v, _) = m.posed(&beta, &r.pose(i));
        let (mean, mx) = errors_mm(&v, r.slice(&r.posed_vertices, i));
        sum += mean;
        max = max.max(mx);
    }
    let mean = sum / r.adults() as f64;
    assert!(
        mean <= card_mean * 1.01 + 0.01,
        "mean {mean:.3} mm vs card {card_mean:.3}"
    );
    assert!(
        max <= card_max * 1.01 + 0.05,
        "max {max:.2} mm vs card {card_max:.2}"
    );
}

fn pose_tensors(
    pose: &Pose,
    frames: usize,
    device: &burn::tensor::Device,
) -> (Tensor<4>, Tensor<2>) {
    let rot: Vec<f32> = (0..frames)
        .flat_map(|_| {
            pose.rotations
                .iter()
                .flat_map(|r| r.transpose().as_slice().to_vec())
        })
        .collect();
    let tr: Vec<f32> = (0..frames)
        .flat_map(|_| pose.translation.as_slice().to_vec())
        .collect();
    (
        Tensor::from_data(TensorData::new(rot, [frames, 22, 3, 3]), device),
        Tensor::from_data(TensorData::new(tr, [frames, 3]), device),
    )
}

#[test]
fn burn_forward_matches_plain_rust() {
    let r = reference();
    let m = BodyModel::shipped().unwrap();
    let device = complete4d::backend::device();
    let bt = BodyTensors::new(&m, &device);
    let set = MarkerSet::resolve("plugin_gait", Path::new("."), m.num_vertices()).unwrap();
    let mp = MarkerPoints::new(&set, &m);
    let joints = ShapeBasis::joints(&m);
    for i in [0usize, 7] {
        let beta = m.beta_of_phenotype(&r.phenotype(i));
        let pose = r.pose(i);
        let (cpu, skel) = m.posed(&beta, &pose);
        let (rot, tr) = pose_tensors(&pose, 2, &device);
        let b = Tensor::<1>::from_data(TensorData::new(beta.to_vec(), [NUM_BETAS]), &device);
        let (v, _, _shaped) = bt.forward(rot, tr, b);
        let v = v.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(v.len(), 2 * m.num_vertices() * 3);
        let (_, worst) = errors_mm(&cpu, &v[m.num_vertices() * 3..]);
        assert!(worst < 0.01, "case {i}: burn vs cpu {worst} mm");
        // The fit's marker points (plain Rust, analytic gradients) against the marker set's.
        let rest_joints = joints.shape(&beta);
        let local: Vec<M3> = pose
            .rotations
            .iter()
            .map(|r| std::array::from_fn(|c| r[(c / 3, c % 3)]))
            .collect();
        let t = pose.translation;
        let kin = kinematics(&rest_joints, &local, &[[t.x, t.y, t.z]]);
        let a = skinning_transforms(&kin, &rest_joints, &Rigid::IDENTITY);
        let markers: Vec<f32> = skin(&mp.rest(&beta, None), &mp.skin, &a, &[0]).concat();
        let (rest, _) = m.rest(&beta);
        let cpu_markers = set.posed_positions(&rest, &m.weights, &skel);
        let (_, wm) = errors_mm(&cpu_markers, &markers);
        assert!(wm < 0.01, "fit's marker points vs the marker set's {wm} mm");
    }
}

#[test]
fn gradients_match_finite_differences() {
    // Loss = Σ c·v over a vertex subset, for fixed random c; gradients w.r.t. β, 6D rotations and translation.
    let m = BodyModel::shipped().unwrap();
    let device = complete4d::backend::device().autodiff();
    let subset: Vec<usize> = (0..m.num_vertices()).step_by(37).collect();
    let bt = BodyTensors::with_vertices(&m, Some(&subset), &device);
    let frames = 2;
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5) as f32
    };
    let coef: Vec<f32> = (0..frames * subset.len() * 3).map(|_| rnd()).collect();
    let six: Vec<f32> = (0..frames * 22)
        .flat_map(|_| [1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
        .collect::<Vec<_>>()
        .iter()
        .map(|x| x + 0.3 * rnd())
        .collect();
    let beta: Vec<f32> = (0..8).map(|_| 2.0 * rnd()).collect();
    let tr: Vec<f32> = (0..frames * 3).map(|_| rnd()).collect();
    let loss_of = |six: &[f32], beta: &[f32], tr: &[f32], grad: bool| {
        let s = Tensor::<2>::from_data(TensorData::new(six.to_vec(), [frames * 22, 6]), &device);
        let b = Tensor::<1>::from_data(TensorData::new(beta.to_vec(), [8]), &device);
        let t = Tensor::<2>::from_data(TensorData::new(tr.to_vec(), [frames, 3]), &device);
        let (s, b, t) = if grad {
            (s.require_grad(), b.require_grad(), t.require_grad())
        } else {
            (s, b, t)
        };
        let rot =
            complete4d::body::rotation::matrices_from_6d(s.clone()).reshape([frames, 22, 3, 3]);
        let (v, _, _) = bt.forward(rot, t.clone(), b.clone());
        let c = Tensor::<3>::from_data(
            TensorData::new(coef.clone(), [frames, subset.len(), 3]),
            &device,
        );
        let loss = (v * c).sum();
        (loss, s, b, t)
    };
    let (loss, s, b, t) = loss_of(&six, &beta, &tr, true);
    let grads = loss.backward();
    let gs = s
        .grad(&grads)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let gb = b
        .grad(&grads)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let gt = t
        .grad(&grads)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let value = |six: &[f32], beta: &[f32], tr: &[f32]| {
        loss_of(six, beta, tr, false)
            .0
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()[0] as f64
    };
    let eps = 1e-2f32;
    let check = |name: &str, analytic: f32, plus: f64, minus: f64| {
        let fd = (plus - minus) / (2.0 * eps as f64);
        let tol = 0.02 * fd.abs().max(analytic.abs() as f64) + 2e-2;
        assert!(
            (analytic as f64 - fd).abs() <= tol,
            "{name}: autodiff {analytic} vs finite difference {fd}"
        );
    };
    for k in 0..8 {
        let (mut p, mut q) = (beta.clone(), beta.clone());
        p[k] += eps;
        q[k] -= eps;
        check(
            &format!("beta {k}"),
            gb[k],
            value(&six, &p, &tr),
            value(&six, &q, &tr),
        );
    }
    for k in [0usize, 5, 6 * 4 + 2, 6 * 16 + 3, 6 * 22 + 1, 6 * 43 + 5] {
        let (mut p, mut q) = (six.clone(), six.clone());
        p[k] += eps;
        q[k] -= eps;
        check(
            &format!("6d {k}"),
            gs[k],
            value(&p, &beta, &tr),
            value(&q, &beta, &tr),
        );
    }
    for k in 0..6 {
        let (mut p, mut q) = (tr.clone(), tr.clone());
        p[k] += eps;
        q[k] -= eps;
        check(
            &format!("translation {k}"),
            gt[k],
            value(&six, &beta, &p),
            value(&six, &beta, &q),
        );
    }
}

#[test]
fn batched_shapes_match_single_forward() {
    let m = BodyModel::shipped().unwrap();
    let device = complete4d::backend::device();
    let subset: Vec<usize> = (0..m.num_vertices()).step_by(11).collect();
    let bt = BodyTensors::with_vertices(&m, Some(&subset), &device);
    let r = reference();
    let (frames, n) = (3usize, 2usize);
    let betas: Vec<[f32; 8]> = (0..n)
        .map(|i| m.beta_of_phenotype(&r.phenotype(i)))
        .collect();
    let mut rots = Vec::new();
    let mut trs = Vec::new();
    for i in 0..n {
        let (rot, tr) = pose_tensors(&r.pose(i), frames, &device);
        rots.push(rot);
        trs.push(tr);
    }
    let beta = Tensor::<2>::from_data(TensorData::new(betas.concat(), [n, 8]), &device);
    let batched = bt
        .forward_batch(
            Tensor::cat(rots.clone(), 0),
            Tensor::cat(trs.clone(), 0),
            beta,
            frames,
        )
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    for i in 0..n {
        let b = Tensor::<1>::from_data(TensorData::new(betas[i].to_vec(), [8]), &device);
        let (v, _, _) = bt.forward(rots[i].clone(), trs[i].clone(), b);
        let v = v.into_data().try_to_vec::<f32>().unwrap();
        let per = frames * subset.len() * 3;
        let worst = v
            .iter()
            .zip(&batched[i * per..(i + 1) * per])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "sequence {i}: {worst}");
    }
}

/// Regression: the ASIS and scapula rules of the marker-set exporter were bound through one
/// late-bound variable, so both sides got the right-hand offset (LASI sat 20 mm medial of the
/// mirror of RASI; biogesta17's left scapula marker OG sat medial).
#[test]
fn left_and_right_markers_are_placed_by_their_own_side_rule() {
    let model = BodyModel::shipped().unwrap();
    let (rest, _) = model.rest(&[0.0; NUM_BETAS]);
    let at = |set: &MarkerSet, label: &str| -> [f32; 3] {
        let i = set
            .index_of(label)
            .unwrap_or_else(|| panic!("{} has no {label}", set.name));
        set.rest_positions(&rest)[i]
    };
    for name in ["qualisys16", "plugin_gait", "helen_hayes"] {
        let set = MarkerSet::resolve(name, Path::new("."), model.num_vertices()).unwrap();
        let (l, r) = (at(&set, "LASI"), at(&set, "RASI"));
        // The subject's left is +X; the mean shape is left-right symmetric to a few mm.
        assert!(l[0] > 0.08 && r[0] < -0.08, "{name}: LASI {l:?} RASI {r:?}");
        assert!(
            (l[0] + r[0]).abs() < 0.006
                && (l[1] - r[1]).abs() < 0.006
                && (l[2] - r[2]).abs() < 0.006,
            "{name}: LASI {l:?} is not the mirror of RASI {r:?}"
        );
    }
    // The left scapula marker sits on the left shoulder blade, on the back.
    let bio = MarkerSet::resolve("biogesta17", Path::new("."), model.num_vertices()).unwrap();
    let og = at(&bio, "OG");
    assert!(og[0] > 0.05, "OG {og:?} is not on the left shoulder blade");
    assert!(
        og[1] > 0.0,
        "OG {og:?} is not on the back (the subject faces -Y)"
    );
}
