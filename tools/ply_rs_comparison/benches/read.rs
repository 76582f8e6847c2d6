//! complete4d's PLY reader against ply-rs on the 10k-point binary scan of complete4d's io bench.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};

use complete4d::io::ply::{PlyData, read_ply, write_ply};

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join("ply_rs_comparison");
    std::fs::create_dir_all(&dir).expect("dir");
    let n = 10_000;
    let cloud = PlyData {
        points: (0..n)
            .map(|i| [(i % 100) as f32 * 0.01, (i / 100) as f32 * 0.01, 1.0])
            .collect(),
        normals: Some(vec![[0.0, 0.0, 1.0]; n]),
        ..Default::default()
    };
    let ply = dir.join("scan.ply");
    write_ply(&ply, &cloud).expect("write ply");
    let bytes = std::fs::read(&ply).expect("read");
    let theirs = ply_rs_comparison::read_vertices(&mut &bytes[..]).expect("ply-rs");
    assert_eq!(theirs.len(), n);
    assert_eq!(theirs[123].p, cloud.points[123]);
    let mut g = c.benchmark_group("ply_binary_10k_points");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("complete4d", |b| b.iter(|| black_box(read_ply(&ply).expect("read"))));
    g.bench_function("ply-rs typed", |b| {
        b.iter(|| {
            let bytes = std::fs::read(&ply).expect("read");
            black_box(ply_rs_comparison::read_vertices(&mut &bytes[..]).expect("ply-rs"))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
