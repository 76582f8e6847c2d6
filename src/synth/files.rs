//! The simulated capture folder's text files: calib.toml, segments.toml and truth/truth.json.

use std::fmt::Write as _;
use std::path::Path;

use super::SynthJob;
use super::mocap::Mocap;
use crate::body::model::Pose;
use crate::body::phenotype::Phenotype;
use crate::body::rotation::axis_angle_from_matrix;
use crate::error::Error;
use crate::io::atomic::write_bytes_atomic;
use crate::motion::clip::Motion;

/// `calib.toml`: the scanner, and the mocap when markers are written.
pub(super) fn write_calib(job: &SynthJob) -> Result<(), Error> {
    let rig = &job.rig;
    let rate = rig.scanner.rate_hz;
    let offset = rig.mocap.time_offset_s;
    let r = rig.mocap.capture_from_mocap.rotation;
    let t = rig.mocap.capture_from_mocap.translation_m;
    let mut calib = format!(
        "# Written by complete4d synth (seed {}).\n[scanner]\nrate_hz = {rate}\nunits = \"m\"\nup_axis = \"+z\"\n",
        job.seed
    );
    if job.markers {
        let _ = write!(
            calib,
            "\n[mocap]\ncapture_from_mocap = {{ rotation = [[{}, {}, {}], [{}, {}, {}], [{}, {}, {}]], translation_m = [{}, {}, {}] }}\ntime_offset_s = {offset}\nmarker_set = \"{}\"\n",
            r[0][0],
            r[0][1],
            r[0][2],
            r[1][0],
            r[1][1],
            r[1][2],
            r[2][0],
            r[2][1],
            r[2][2],
            t[0],
            t[1],
            t[2],
            rig.mocap.marker_set
        );
    }
    write_bytes_atomic(&job.out.join("calib.toml"), calib.as_bytes())?;
    Ok(())
}

/// `segments.toml`: the motion's gait cycles inside the capture; returns how many.
pub(super) fn write_segments(
    path: &Path,
    cycles: &[(f64, f64)],
    duration: f64,
) -> Result<usize, Error> {
    let mut seg = String::from("# Gait cycles of the simulated motion, capture clock.\n");
    let mut nseg = 0;
    for &(a, b) in cycles {
        // A cycle that ends with the motion may end a rounding error after the capture (the
        // motion's length from its frame rate): it ends with the capture then.
        let b = if b > duration && b <= duration + 1e-6 {
            duration
        } else {
            b
        };
        if b <= duration && a >= 0.0 && b - a >= 0.3 {
            nseg += 1;
            let _ = write!(
                seg,
                "\n[[segment]]\nname = \"cycle_{nseg:02}\"\nstart_s = {a:.4}\nend_s = {b:.4}\n"
            );
        }
    }
    write_bytes_atomic(path, seg.as_bytes())?;
    Ok(nseg)
}

/// `truth/truth.json`: the body, the pose at every scanner frame and the truth markers.
pub(super) fn write_truth(
    job: &SynthJob,
    motion: &Motion,
    frames: usize,
    (beta, phenotype): ([f32; 8], Option<Phenotype>),
    mocap: &Mocap,
    cycles: &[(f64, f64)],
) -> Result<(), Error> {
    let rig = &job.rig;
    let rate = rig.scanner.rate_hz;
    let (set, first_k, truth_markers) = (&mocap.set, mocap.first_k, &mocap.truth_markers);
    let labels = set.labels();
    let poses: Vec<serde_json::Value> = (0..frames)
        .map(|f| {
            let p: Pose = motion.pose_at(f as f64 / rate);
            serde_json::json!({
                "time_s": f as f64 / rate,
                "translation_m": [p.translation.x, p.translation.y, p.translation.z],
                "axis_angle": p.rotations.iter().map(|r| { let a = axis_angle_from_matrix(r); [a.x, a.y, a.z] }).collect::<Vec<_>>(),
            })
        })
        .collect();
    let truth_doc = serde_json::json!({
        "body": if phenotype.is_some() { "truth model (Anny phenotype)" } else { "fitting model (beta)" },
        "phenotype": phenotype.map(|p| p.values),
        "phenotype_labels": crate::body::phenotype::PHENOTYPE_LABELS,
        "beta_fitting": beta,
        "seed": job.seed,
        "rig": rig,
        "scanner_frames": poses,
        "marker_set": set.name,
        "marker_labels": labels,
        "mocap_first_sample": first_k,
        "markers_truth_capture_m": truth_markers,
        "cycles_s": cycles,
    });
    let text = serde_json::to_string(&truth_doc).map_err(|e| Error::encode("truth.json", e))?;
    write_bytes_atomic(&job.out.join("truth/truth.json"), text.as_bytes())?;
    Ok(())
}
