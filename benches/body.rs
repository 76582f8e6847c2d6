//! The differentiable body model on 100 frames of the fitting model (6933 vertices): forward, and
//! forward + backward (gradients w.r.t. β, 6D rotations and translation), on both CPU backends.

use std::hint::black_box;

use burn::tensor::{Device, Tensor, TensorData};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

use complete4d::backend::Backend;
use complete4d::body::rotation::matrices_from_6d;
use complete4d::body::{BodyModel, BodyTensors};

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

criterion_group!(benches, bench_body);
criterion_main!(benches);
