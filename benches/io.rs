//! Reading throughput: a 10k-point binary PLY scan and a long C3D (10 minutes of 60 markers at
//! 200 Hz, written in the setup with our writer).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};

use complete4d::io::c3d::read_c3d;
use complete4d::io::c3d_write::{C3dMarkers, write_c3d};
use complete4d::io::ply::{PlyData, read_ply, write_ply};

fn bench_io(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");

    let n = 10_000;
    let cloud = PlyData {
        points: (0..n)
            .map(|i| [(i % 100) as f32 * 0.01, (i / 100) as f32 * 0.01, 1.0])
            .collect(),
        normals: Some(vec![[0.0, 0.0, 1.0]; n]),
        ..Default::default()
    };
    let ply = dir.path().join("scan.ply");
    write_ply(&ply, &cloud).expect("write ply");
    let mut g = c.benchmark_group("read");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("ply_binary_10k_points", |b| {
        b.iter(|| black_box(read_ply(&ply).expect("read")))
    });

    let (markers, rate, seconds) = (60usize, 200.0f32, 600usize);
    let frames = rate as usize * seconds;
    let labels: Vec<String> = (0..markers).map(|j| format!("M{j:02}")).collect();
    let positions: Vec<[f32; 3]> = (0..frames * markers)
        .map(|i| {
            let (f, j) = (i / markers, i % markers);
            [j as f32 * 0.02, (f as f32 / rate).sin(), 1.0]
        })
        .collect();
    let valid: Vec<bool> = (0..frames * markers).map(|i| i % 97 != 0).collect();
    let c3d = dir.path().join("long.c3d");
    let m = C3dMarkers {
        labels: &labels,
        positions_m: &positions,
        valid: &valid,
        rate_hz: rate,
        first_frame: 1,
        company: "complete4d",
        software: "bench",
    };
    write_c3d(&c3d, &m).expect("write c3d");
    assert_eq!(read_c3d(&c3d).expect("read back").num_frames, frames);
    g.throughput(Throughput::Elements((frames * markers) as u64));
    g.sample_size(10);
    g.bench_function("c3d_10min_60markers_200hz", |b| {
        b.iter(|| black_box(read_c3d(&c3d).expect("read")))
    });
    g.finish();
}

criterion_group!(benches, bench_io);
criterion_main!(benches);
