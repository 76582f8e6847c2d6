//! `batch`: resumable, shardable runs over a manifest; a broken entry does not stop the others.

use std::path::Path;

use predicates::prelude::PredicateBooleanExt;

use crate::common::{bin, fixture};

fn manifest(dir: &Path) -> std::path::PathBuf {
    let cap = fixture("sample_capture");
    let m = dir.join("day.toml");
    std::fs::write(
        &m,
        format!(
            "[defaults]\nno_scans = true\nrefine = 0\n\n\
             [[entry]]\ncapture = \"{c}\"\nname = \"a\"\nsegments = [\"0:1.1\"]\n\n\
             [[entry]]\ncapture = \"missing_capture\"\nname = \"broken\"\n\n\
             [[entry]]\ncapture = \"{c}\"\nname = \"b\"\nsegments = [\"0.05:1.15\"]\n",
            c = cap.display()
        ),
    )
    .unwrap();
    m
}

/// Every file under `dir` with its bytes, sorted (timings in report.json files removed).
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let rel = p.strip_prefix(dir).unwrap().display().to_string();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let bytes = std::fs::read(&p).unwrap();
            let bytes = if name.ends_with(".json") {
                let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                strip_times(&mut v);
                serde_json::to_vec(&v).unwrap()
            } else {
                bytes
            };
            out.push((rel, bytes));
        }
    }
    out.sort();
    out
}

fn strip_times(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| {
                !(k.contains("seconds")
                    || k.ends_with("_s") && k.contains("chamfer")
                    || k == "model_s"
                    || k == "decoder_s")
            });
            m.values_mut().for_each(strip_times);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_times),
        _ => {}
    }
}

#[test]
fn a_batch_resumes_shards_and_reports_failures() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path());
    let out = dir.path().join("out");
    bin()
        .args(["-q", "batch"])
        .arg(&m)
        .args(["--jobs", "2", "--threads", "1", "-o"])
        .arg(&out)
        .assert()
        .code(1)
        .stdout(
            predicates::str::contains("FAILED").and(predicates::str::contains("missing_capture")),
        )
        .stderr(predicates::str::contains("1 of 3 entries failed"));
    for e in ["a", "b"] {
        assert!(out.join(e).join("batch_entry.json").is_file(), "{e}");
        assert_eq!(
            std::fs::read_dir(out.join(e).join("seg_01/meshes"))
                .unwrap()
                .count(),
            100
        );
    }
    assert!(!out.join("broken").exists());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("batch_summary.json")).unwrap()).unwrap();
    let status: Vec<&str> = summary["entries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["status"].as_str().unwrap())
        .collect();
    assert_eq!(status, ["done", "failed", "done"]);

    // A rerun touches nothing finished.
    let mesh = out.join("a/seg_01/meshes/slot_050.ply");
    let before = (
        std::fs::metadata(&mesh).unwrap().modified().unwrap(),
        contents(&out.join("a")),
    );
    bin()
        .args(["-q", "batch"])
        .arg(&m)
        .arg("-o")
        .arg(&out)
        .assert()
        .code(1)
        .stdout(predicates::str::contains("already done"));
    let after = (
        std::fs::metadata(&mesh).unwrap().modified().unwrap(),
        contents(&out.join("a")),
    );
    assert_eq!(before, after);

    // Two shards one after the other give the same outputs as one run with two jobs.
    let sharded = dir.path().join("sharded");
    for s in ["1/2", "2/2"] {
        let a = bin()
            .args(["-q", "batch"])
            .arg(&m)
            .args(["--threads", "1", "--shard", s, "-o"])
            .arg(&sharded)
            .assert();
        // Shard 2/2 holds the broken entry (round robin: a, broken, b → 1, 2, 1).
        if s == "2/2" {
            a.code(1);
        } else {
            a.success();
        }
    }
    assert!(sharded.join("batch_summary.shard-1-of-2.json").is_file());
    for e in ["a", "b"] {
        assert_eq!(contents(&out.join(e)), contents(&sharded.join(e)), "{e}");
    }
}
