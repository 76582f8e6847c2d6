//! Structure-aware fuzzing of the readers: PLY, C3D, BVH and the calibration TOML. Each input is
//! a valid file (generated, or a shipped fixture) with corruptions applied: truncation, byte
//! flips, header counts replaced by huge or negative numbers, declared types changed, tokens
//! dropped or replaced. Input `i` of a reader is a pure function of (seed, reader, i), so a
//! failure reproduces with `--start i --count 1`.
//!
//! Checked for every input: no panic (caught and counted), no allocation beyond
//! `16 × input size + 1 MiB` (the process aborts on one: the allocator has that limit during each
//! parse, and the last progress line names the range), and the slowest input's time (a hang
//! would show there).
//!
//! ```text
//! cargo run --release --example fuzz_readers -- [--count N] [--seed S] [--start I] [--reader ply|c3d|bvh|toml]
//! cargo run --release --example fuzz_readers -- --reader R --start I --dump FILE   # one input
//! ```

use std::alloc::System;
use std::path::Path;
use std::time::{Duration, Instant};

use cap::Cap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use complete4d::io::c3d_write::{C3dMarkers, encode_c3d};
use complete4d::io::ply::{PlyData, encode_ply, encode_ply_ascii};

#[global_allocator]
static ALLOC: Cap<System> = Cap::new(System, usize::MAX);

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures");

/// What a reader did with one input.
#[derive(Default)]
struct Tally {
    ok: u64,
    err: u64,
    panics: u64,
    slowest: Duration,
    slowest_at: u64,
    first_panic: Option<u64>,
}

fn mutate_bytes(rng: &mut ChaCha8Rng, mut b: Vec<u8>, hot: usize) -> Vec<u8> {
    // One input in five keeps its valid structure (the accepting paths are exercised too).
    let n = rng.random_range(0..=4);
    for _ in 0..n {
        if b.is_empty() {
            break;
        }
        match rng.random_range(0..6) {
            0 => {
                let at = rng.random_range(0..b.len());
                b.truncate(at);
            }
            1 | 2 => {
                // Flip bytes, mostly in the structural part (header, parameters).
                let span = hot.min(b.len()).max(1);
                let at = if rng.random_bool(0.8) {
                    rng.random_range(0..span)
                } else {
                    rng.random_range(0..b.len())
                };
                b[at] = rng.random();
            }
            3 => {
                let at = rng.random_range(0..b.len());
                let junk: Vec<u8> = (0..rng.random_range(1..16)).map(|_| rng.random()).collect();
                b.splice(at..at, junk);
            }
            4 if b.len() >= 2 => {
                // A 16-bit word set to an extreme value (counts, offsets, dimensions).
                let span = hot.min(b.len()).max(2);
                let at = rng.random_range(0..span - 1);
                let v: u16 = *[0u16, 1, 0x7FFF, 0x8000, 0xFFFF]
                    .get(rng.random_range(0..5))
                    .unwrap_or(&0);
                b[at..at + 2].copy_from_slice(&v.to_le_bytes());
            }
            _ => {
                let at = rng.random_range(0..b.len());
                let len = rng.random_range(0..(b.len() - at).min(64) + 1);
                b.drain(at..at + len);
            }
        }
    }
    b
}

fn mutate_text(rng: &mut ChaCha8Rng, text: &str) -> String {
    let mut toks: Vec<String> = text
        .split_inclusive(|c: char| c.is_whitespace())
        .map(str::to_string)
        .collect();
    let n = rng.random_range(0..=4);
    for _ in 0..n {
        if toks.is_empty() {
            break;
        }
        let at = rng.random_range(0..toks.len());
        let ws: String = toks[at]
            .chars()
            .rev()
            .take_while(|c| c.is_whitespace())
            .collect();
        let repl = [
            "",
            "nan",
            "inf",
            "-1",
            "99999999999",
            "4294967296",
            "1e39",
            "-0",
            "abc",
            "{",
            "}",
            "[",
            "]",
            "=",
            "\"",
            "CHANNELS",
            "JOINT",
            "End",
            "Frames:",
            "0",
        ];
        match rng.random_range(0..4) {
            0 => {
                toks.remove(at);
            }
            1 => toks[at] = format!("{}{ws}", repl[rng.random_range(0..repl.len())]),
            2 => {
                let t = toks[at].clone();
                toks.insert(at, t);
            }
            _ => {
                let keep = rng.random_range(0..=toks.len());
                toks.truncate(keep);
            }
        }
    }
    toks.concat()
}

fn ply_input(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let nv = rng.random_range(0..60);
    let points: Vec<[f32; 3]> = (0..nv)
        .map(|_| [rng.random(), rng.random(), rng.random()])
        .collect();
    let faces: Vec<[u32; 3]> = if nv >= 3 && rng.random_bool(0.5) {
        (0..rng.random_range(0..20))
            .map(|_| [0, 1, rng.random_range(0..nv as u32)])
            .collect()
    } else {
        Vec::new()
    };
    let data = PlyData {
        normals: rng.random_bool(0.3).then(|| vec![[0.0, 0.0, 1.0]; nv]),
        points,
        faces,
        ..Default::default()
    };
    let bytes = if rng.random_bool(0.4) {
        encode_ply_ascii(&data)
    } else {
        encode_ply(&data)
    };
    // Header-level changes that keep the structure: another format, other declared types,
    // another count.
    let Some(end) = bytes.windows(10).position(|w| w == b"end_header") else {
        return bytes;
    };
    let (head, body) = bytes.split_at(end);
    let mut head = String::from_utf8_lossy(head).into_owned();
    if rng.random_bool(0.3) {
        head = head.replace("binary_little_endian", "binary_big_endian");
    }
    if rng.random_bool(0.3) {
        let ty = [
            "char", "uchar", "short", "ushort", "int", "uint", "double", "int8", "float64",
        ];
        head = head.replacen("float", ty[rng.random_range(0..ty.len())], 1);
    }
    if rng.random_bool(0.3) {
        let c = ["0", "1", "-1", "4000000000", "18446744073709551615", "x"];
        head = head.replacen(
            &format!("vertex {nv}"),
            &format!("vertex {}", c[rng.random_range(0..c.len())]),
            1,
        );
    }
    if rng.random_bool(0.2) {
        head = head.replace("uchar int", "int int");
    }
    let mut out = head.into_bytes();
    out.extend_from_slice(body);
    let hot = end + 11;
    mutate_bytes(rng, out, hot)
}

fn c3d_input(rng: &mut ChaCha8Rng, real: &[Vec<u8>]) -> Vec<u8> {
    let base = if !real.is_empty() && rng.random_bool(0.05) {
        real[rng.random_range(0..real.len())].clone()
    } else {
        let nm = rng.random_range(1..12);
        let nf = rng.random_range(1..40);
        let labels: Vec<String> = (0..nm).map(|j| format!("M{j}")).collect();
        let pos: Vec<[f32; 3]> = (0..nm * nf)
            .map(|_| [rng.random(), rng.random(), rng.random()])
            .collect();
        let valid: Vec<bool> = (0..nm * nf).map(|_| rng.random_bool(0.9)).collect();
        encode_c3d(&C3dMarkers {
            labels: &labels,
            positions_m: &pos,
            valid: &valid,
            rate_hz: 100.0,
            first_frame: 1,
            company: "fuzz",
            software: "fuzz",
        })
        .unwrap_or_default()
    };
    // The header and parameter section are the first blocks.
    let hot = (base.first().copied().unwrap_or(2) as usize * 512).clamp(512, 8192);
    mutate_bytes(rng, base, hot)
}

fn bvh_input(rng: &mut ChaCha8Rng, real: &str) -> String {
    if rng.random_bool(0.01) {
        // A real clip, cut to its first 120 lines of motion.
        let cut: String = real
            .split_inclusive('\n')
            .take(rng.random_range(50..300))
            .collect();
        return mutate_text(rng, &cut);
    }
    let joints = rng.random_range(1..12);
    let mut s = String::from("HIERARCHY\n");
    let mut channels = 0;
    let mut depth = 0;
    for j in 0..joints {
        let head = if j == 0 { "ROOT" } else { "JOINT" };
        s.push_str(&format!(
            "{head} j{j}\n{{\nOFFSET {:.2} {:.2} {:.2}\n",
            rng.random::<f32>(),
            rng.random::<f32>(),
            rng.random::<f32>()
        ));
        if j == 0 {
            s.push_str("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
            channels += 6;
        } else {
            s.push_str("CHANNELS 3 Zrotation Xrotation Yrotation\n");
            channels += 3;
        }
        depth += 1;
        if rng.random_bool(0.3) || j + 1 == joints {
            s.push_str("End Site\n{\nOFFSET 0 0 1\n}\n");
            let close = rng.random_range(1..=depth);
            for _ in 0..close {
                s.push_str("}\n");
            }
            depth -= close;
            if depth == 0 && j + 1 < joints {
                break;
            }
        }
    }
    for _ in 0..depth {
        s.push_str("}\n");
    }
    let frames = rng.random_range(1..20);
    s.push_str(&format!("MOTION\nFrames: {frames}\nFrame Time: 0.008333\n"));
    for _ in 0..frames {
        let row: Vec<String> = (0..channels)
            .map(|_| format!("{:.3}", rng.random_range(-180.0f32..180.0)))
            .collect();
        s.push_str(&row.join(" "));
        s.push('\n');
    }
    mutate_text(rng, &s)
}

fn toml_input(rng: &mut ChaCha8Rng) -> String {
    let num = |rng: &mut ChaCha8Rng| -> String {
        match rng.random_range(0..8) {
            0 => "nan".into(),
            1 => "-inf".into(),
            2 => "1e308".into(),
            3 => "-5.0".into(),
            4 => "\"x\"".into(),
            _ => format!("{:.3}", rng.random_range(-2.0f64..2.0)),
        }
    };
    let mat = |rng: &mut ChaCha8Rng| -> String {
        let rows: Vec<String> = (0..rng.random_range(2..=4))
            .map(|_| {
                let r: Vec<String> = (0..3).map(|_| num(rng)).collect();
                format!("[{}]", r.join(", "))
            })
            .collect();
        format!("[{}]", rows.join(", "))
    };
    let mut s = String::new();
    if rng.random_bool(0.7) {
        s.push_str(&format!(
            "[scanner]\nrate_hz = {}\nunits = \"{}\"\nup_axis = \"{}\"\n",
            num(rng),
            ["m", "mm", "cm", "inch"][rng.random_range(0..4)],
            ["+z", "-y", "+x", "z"][rng.random_range(0..4)]
        ));
        if rng.random_bool(0.4) {
            s.push_str(&format!(
                "[scanner.views.cam1.capture_from_view]\nrotation = {}\ntranslation_m = [{}, {}, {}]\n",
                mat(rng),
                num(rng),
                num(rng),
                num(rng)
            ));
        }
    }
    if rng.random_bool(0.7) {
        s.push_str(&format!(
            "[mocap]\ntime_offset_s = {}\nmarker_set = \"qualisys16\"\nlabels = [\"LASI\", \"RASI\"]\n[mocap.label_map]\n\"L.ASIS\" = \"LASI\"\n[mocap.capture_from_mocap]\nrotation = {}\ntranslation_m = [{}, {}, {}]\n",
            num(rng),
            mat(rng),
            num(rng),
            num(rng),
            num(rng)
        ));
    }
    mutate_text(rng, &s)
}

fn run<F: Fn(u64) -> (usize, Box<dyn FnOnce() -> bool>)>(
    name: &str,
    start: u64,
    count: u64,
    make: F,
) -> Tally {
    let mut t = Tally::default();
    let t0 = Instant::now();
    for i in start..start + count {
        if (i - start).is_multiple_of(100_000) {
            eprintln!("{name}: input {i} ({:.0} s)", t0.elapsed().as_secs_f64());
        }
        let Ok((size, parse)) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| make(i)))
        else {
            eprintln!("{name}: the generator itself failed at input {i} (a bug of this harness)");
            std::process::exit(3);
        };
        let base = ALLOC.allocated();
        let _ = ALLOC.set_limit(base + 16 * size + (1 << 20));
        let t1 = Instant::now();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(parse));
        let dt = t1.elapsed();
        let _ = ALLOC.set_limit(usize::MAX);
        if dt > t.slowest {
            t.slowest = dt;
            t.slowest_at = i;
        }
        match r {
            Ok(true) => t.ok += 1,
            Ok(false) => t.err += 1,
            Err(_) => {
                t.panics += 1;
                t.first_panic.get_or_insert(i);
            }
        }
    }
    t
}

fn rng_for(seed: u64, reader: u64, i: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ (reader << 56) ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|k| args.get(k + 1))
            .cloned()
    };
    let count: u64 = arg("--count")
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let seed: u64 = arg("--seed").and_then(|v| v.parse().ok()).unwrap_or(1);
    let start: u64 = arg("--start").and_then(|v| v.parse().ok()).unwrap_or(0);
    let only = arg("--reader");
    std::panic::set_hook(Box::new(|_| {}));
    let real_c3d: Vec<Vec<u8>> = [
        "admarche2.c3d",
        "Walk1.c3d",
        "gait-raw.c3d",
        "malformed/kyowadengyo.c3d",
        "malformed/Dance.c3d",
    ]
    .iter()
    .filter_map(|f| std::fs::read(Path::new(FIXTURES).join("c3d").join(f)).ok())
    .collect();
    let real_bvh =
        std::fs::read_to_string(Path::new(FIXTURES).join("bvh/02_01.bvh")).unwrap_or_default();
    let path = Path::new("fuzz");
    if let Some(out) = arg("--dump") {
        // Writes input `--start` of `--reader` to a file, for a closer look.
        let rng = |r| rng_for(seed, r, start);
        let bytes = match only.as_deref() {
            Some("c3d") => c3d_input(&mut rng(2), &real_c3d),
            Some("bvh") => bvh_input(&mut rng(3), &real_bvh).into_bytes(),
            Some("toml") => toml_input(&mut rng(4)).into_bytes(),
            _ => ply_input(&mut rng(1)),
        };
        if let Err(e) = std::fs::write(&out, bytes) {
            eprintln!("{out}: {e}");
            std::process::exit(2);
        }
        return;
    }
    let mut rows = Vec::new();
    let want = |r: &str| only.as_deref().is_none_or(|o| o == r);
    if want("ply") {
        rows.push((
            "ply",
            run("ply", start, count, |i| {
                let b = ply_input(&mut rng_for(seed, 1, i));
                (
                    b.len(),
                    Box::new(move || complete4d::io::ply::parse_ply(&b, path).is_ok()),
                )
            }),
        ));
    }
    if want("c3d") {
        rows.push((
            "c3d",
            run("c3d", start, count, |i| {
                let b = c3d_input(&mut rng_for(seed, 2, i), &real_c3d);
                (
                    b.len(),
                    Box::new(move || complete4d::io::c3d::parse_c3d(&b, path).is_ok()),
                )
            }),
        ));
    }
    if want("bvh") {
        rows.push((
            "bvh",
            run("bvh", start, count, |i| {
                let t = bvh_input(&mut rng_for(seed, 3, i), &real_bvh);
                (
                    t.len(),
                    Box::new(move || complete4d::io::bvh::parse_bvh(&t, path).is_ok()),
                )
            }),
        ));
    }
    if want("toml") {
        rows.push((
            "toml",
            run("toml", start, count, |i| {
                let t = toml_input(&mut rng_for(seed, 4, i));
                (
                    t.len(),
                    Box::new(move || {
                        toml::from_str::<complete4d::capture::calib::CalibToml>(&t)
                            .ok()
                            .is_some_and(|raw| {
                                complete4d::capture::calib::Calibration::from_toml(path, raw)
                                    .is_ok()
                            })
                    }),
                )
            }),
        ));
    }
    println!(
        "{:<6} {:>10} {:>10} {:>10} {:>8} {:>12} {:>10}",
        "reader", "inputs", "accepted", "rejected", "panics", "slowest ms", "at input"
    );
    let mut bad = false;
    for (name, t) in rows {
        println!(
            "{:<6} {:>10} {:>10} {:>10} {:>8} {:>12.3} {:>10}",
            name,
            t.ok + t.err + t.panics,
            t.ok,
            t.err,
            t.panics,
            t.slowest.as_secs_f64() * 1e3,
            t.slowest_at
        );
        if let Some(i) = t.first_panic {
            println!(
                "  first panic at input {i}: rerun with --reader {name} --start {i} --count 1"
            );
            bad = true;
        }
    }
    if bad {
        std::process::exit(1);
    }
}
