//! The shipped decoder (64 + 8 → 100 × 124): forward, and forward + backward (gradients w.r.t.
//! z and β, as the fit needs them), for one (z, β) and for a batch of 16.

use std::hint::black_box;

use burn::tensor::{Device, Tensor, TensorData};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

use complete4d::decoder::load::shipped;

fn inputs(batch: usize, device: &Device) -> (Tensor<2>, Tensor<2>) {
    let z: Vec<f32> = (0..batch * 64).map(|i| ((i as f32) * 0.37).sin()).collect();
    let b: Vec<f32> = (0..batch * 8).map(|i| 0.1 * (i % 8) as f32 - 0.3).collect();
    (
        Tensor::from_data(TensorData::new(z, [batch, 64]), device),
        Tensor::from_data(TensorData::new(b, [batch, 8]), device),
    )
}

fn bench_decoder(c: &mut Criterion) {
    let mut g = c.benchmark_group("decoder");
    g.sample_size(30);
    let plain = complete4d::backend::device();
    let ad = complete4d::backend::autodiff_device();
    let (dec, _) = shipped(&plain).expect("decoder");
    let (dec_ad, _) = shipped(&ad).expect("decoder");
    for batch in [1usize, 16] {
        g.throughput(Throughput::Elements(batch as u64));
        g.bench_function(format!("forward/batch_{batch}"), |b| {
            b.iter(|| {
                let (z, beta) = inputs(batch, &plain);
                black_box(dec.decode(z, beta).into_data())
            })
        });
        g.bench_function(format!("forward_backward/batch_{batch}"), |b| {
            b.iter(|| {
                let (z, beta) = inputs(batch, &ad);
                let (z, beta) = (z.require_grad(), beta.require_grad());
                let chi = dec_ad.decode(z.clone(), beta.clone());
                let grads = (chi.clone() * chi).sum().backward();
                black_box((z.grad(&grads), beta.grad(&grads)))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_decoder);
criterion_main!(benches);
