//! The differentiable body model on 100 frames of the fitting model (6933 vertices): forward, and
//! forward + backward (gradients w.r.t. β, 6D rotations and translation), on both CPU backends;
//! and the fit's plain-Rust skinning and its backward at the fine stage's size (all vertices at 60
//! frames, as many as a 1.2 s segment has scans at 50 fps).

use std::hint::black_box;

use burn::tensor::{Device, Tensor, TensorData};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

use complete4d::backend::Backend;
use complete4d::body::fk_grad::{M3, Rigid, kinematics, skinning_transforms};
use complete4d::body::rotation::matrices_from_6d;
use complete4d::body::skin_grad::{skin, skin_backward};
use complete4d::body::{BodyModel, BodyPoints, BodyTensors, NUM_JOINTS, ShapeBasis};

const FRAMES: usize = 100;

fn inputs(device: &Device) -> (Tensor<2>, Tensor<2>, Tensor<1>) {
    let six: Vec<f32> = (0..FRAMES * 22)
        .flat_map(|i| [1.0, 0.01 * (i % 7) as f32, 0.0, 0.0, 1.0, 0.02])
        .collect();
    let tr: Vec<f32> = (0..FRAMES * 3).map(|i| 0.001 * i as f32).collect();
    (
        Tensor::from_data(TensorData::new(six, [FRAMES * 22, 6]), device),
        Tensor::from_data(TensorData::new(tr, [FRAMES, 3]), device),
        Tensor::from_data(TensorData::new(vec![0.3f32; 8], [8]), device),
    )
}

fn bench_body(c: &mut Criterion) {
    let model = BodyModel::shipped().expect("model");
    let mut g = c.benchmark_group("body_100_frames");
    g.throughput(Throughput::Elements((FRAMES * model.num_vertices()) as u64));
    g.sample_size(20);
    for (name, backend) in [("ndarray", Backend::Ndarray), ("flex", Backend::Flex)] {
        let device = backend.device();
        let bt = BodyTensors::new(&model, &device);
        g.bench_function(format!("forward/{name}"), |b| {
            b.iter(|| {
                let (six, tr, beta) = inputs(&device);
                let rot = matrices_from_6d(six).reshape([FRAMES, 22, 3, 3]);
                let (v, _, _) = bt.forward(rot, tr, beta);
                black_box(v.into_data())
            })
        });
        let ad = device.clone().autodiff();
        let bt_ad = BodyTensors::new(&model, &ad);
        g.bench_function(format!("forward_backward/{name}"), |b| {
            b.iter(|| {
                let (six, tr, beta) = inputs(&ad);
                let (six, tr, beta) = (six.require_grad(), tr.require_grad(), beta.require_grad());
                let rot = matrices_from_6d(six.clone()).reshape([FRAMES, 22, 3, 3]);
                let (v, _, _) = bt_ad.forward(rot, tr.clone(), beta.clone());
                let grads = (v.clone() * v).sum().backward();
                black_box((six.grad(&grads), tr.grad(&grads), beta.grad(&grads)))
            })
        });
    }
    g.finish();
}

fn bench_skin(c: &mut Criterion) {
    const SCANS: usize = 60;
    let model = BodyModel::shipped().expect("model");
    let points = BodyPoints::vertices(&model, None);
    let beta = [0.3f32; 8];
    let rest_joints = ShapeBasis::joints(&model).shape(&beta);
    let local: Vec<M3> = (0..FRAMES * NUM_JOINTS)
        .map(|i| {
            let a = 0.02 * (i % 11) as f32;
            let (s, c) = a.sin_cos();
            [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]
        })
        .collect();
    let translation: Vec<[f32; 3]> = (0..FRAMES).map(|f| [0.01 * f as f32, 0.0, 0.9]).collect();
    let kin = kinematics(&rest_joints, &local, &translation);
    let transforms = skinning_transforms(&kin, &rest_joints, &Rigid::IDENTITY);
    let rest = points.shape.shape(&beta);
    let frames: Vec<usize> = (0..SCANS).map(|k| k * FRAMES / SCANS).collect();
    let grad: Vec<[f32; 3]> = (0..SCANS * rest.len())
        .map(|i| [0.001 * (i % 5) as f32, -0.002, 0.001])
        .collect();
    let mut g = c.benchmark_group("skin_60_frames");
    g.throughput(Throughput::Elements((SCANS * rest.len()) as u64));
    g.sample_size(20);
    g.bench_function("forward", |b| {
        b.iter(|| black_box(skin(&rest, &points.skin, &transforms, &frames)))
    });
    g.bench_function("backward", |b| {
        b.iter(|| {
            let mut d_a = vec![[0.0f32; 12]; transforms.len()];
            let d_rest = skin_backward(&rest, &points.skin, &transforms, &frames, &grad, &mut d_a);
            black_box((d_a, d_rest))
        })
    });
    g.finish();
}

criterion_group!(benches, bench_body, bench_skin);
criterion_main!(benches);
