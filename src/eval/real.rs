//! `eval real`: markers-only completion of real gait trials (a C3D file and its marker set). One
//! gait cycle is cut from the left foot's stance onsets (the first marker of LHEE, LANK, CG, PG
//! with its horizontal speed falling under 0.3 m/s); every fourth label of the set is held out of
//! the fit; the residual of the markers used and the error of the held-out ones are reported (mm).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::body::markers::MarkerSet;
use crate::body::model::BodyModel;
use crate::capture::{Capture, CaptureOptions, Segment};
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fit::{FitOptions, fit_segment};
use crate::io::atomic::write_bytes_atomic;
use crate::motion::chi::NUM_SLOTS;
use crate::warnings::Warnings;

/// One trial's result.
#[derive(Debug, Clone, Serialize)]
pub struct RealResult {
    /// C3D file.
    pub file: String,
    /// Marker set.
    pub marker_set: String,
    /// Segment cut (capture clock).
    pub segment: [f64; 2],
    /// Markers used by the fit.
    pub used: usize,
    /// Markers held out.
    pub held_out: usize,
    /// Mean residual of the used markers (mm).
    pub used_residual_mm: f64,
    /// Mean error of the held-out markers (mm).
    pub held_out_error_mm: f64,
    /// Fit wall time (s).
    pub seconds: f64,
}

/// Cuts one left-foot gait cycle from the markers: between two stance onsets.
///
/// # Errors
/// No foot marker, or no two stance onsets 0.6–2 s apart.
pub fn cycle_from_markers(cap: &Capture) -> Result<Segment, Error> {
    let m = cap
        .markers
        .as_ref()
        .ok_or_else(|| CaptureError::format(&cap.root, "", "no markers"))?;
    let j = ["LHEE", "LANK", "CG", "PG"]
        .iter()
        .find_map(|l| m.labels.iter().position(|x| x == l))
        .ok_or_else(|| {
            CaptureError::format(
                &cap.root,
                "",
                "no left foot marker (LHEE, LANK, CG or PG) to cut a gait cycle",
            )
        })?;
    let n = m.data.num_frames;
    let dt = 1.0 / m.data.rate_hz;
    let half = ((0.04 / dt).round() as usize).max(1);
    let speed: Vec<Option<f64>> = (0..n)
        .map(|f| {
            let (a, b) = (f.checked_sub(half)?, (f + half < n).then_some(f + half)?);
            let (p, q) = (m.position(a, j)?, m.position(b, j)?);
            let d = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt() as f64;
            Some(d / ((b - a) as f64 * dt))
        })
        .collect();
    let mut onsets = Vec::new();
    let mut moving = false;
    for (f, s) in speed.iter().enumerate() {
        match s {
            Some(v) if *v > 0.8 => moving = true,
            Some(v) if *v < 0.3 && moving => {
                onsets.push(m.time_s(f));
                moving = false;
            }
            _ => {}
        }
    }
    for w in onsets.windows(2) {
        let d = w[1] - w[0];
        if (0.6..2.0).contains(&d) {
            return Segment::new("cycle", w[0], w[1])
                .map_err(|e| CaptureError::format(&cap.root, "gait cycle", e).into());
        }
    }
    Err(CaptureError::format(
        &cap.root,
        "",
        format!(
            "no two left-foot stance onsets 0.6-2 s apart (found {})",
            onsets.len()
        ),
    )
    .into())
}

/// Where a trial's C3D comes from.
#[derive(Debug, Clone)]
pub enum TrialSource {
    /// A file on disk.
    File(PathBuf),
    /// A file embedded in the binary: its name and bytes.
    Embedded(&'static str, &'static [u8]),
}

/// A real trial and the marker set its labels follow.
#[derive(Debug, Clone)]
pub struct RealTrial {
    /// The C3D file.
    pub source: TrialSource,
    /// Marker set name or TOML path.
    pub marker_set: String,
}

impl RealTrial {
    /// The trial's name (file stem).
    pub fn name(&self) -> String {
        let p = match &self.source {
            TrialSource::File(p) => p.as_path(),
            TrialSource::Embedded(n, _) => Path::new(n),
        };
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Parses `C3D=SET` (a file and its marker set).
    ///
    /// # Errors
    /// A value without `=`, or an empty side.
    pub fn parse(spec: &str) -> Result<Self, Error> {
        match spec.split_once('=') {
            Some((f, s)) if !f.is_empty() && !s.is_empty() => Ok(Self {
                source: TrialSource::File(PathBuf::from(f)),
                marker_set: s.to_string(),
            }),
            _ => Err(Error::Usage(format!(
                "trial {spec:?}: expected FILE.c3d=MARKER_SET"
            ))),
        }
    }
}

/// The real gait trials shipped with complete4d (embedded from `fixtures/c3d/`; terms in
/// fixtures/README.md): Walk1 (Motion Analysis, Helen Hayes), vicon_zerowire (Vicon Nexus,
/// Plug-in Gait), admarche2 (Biogesta, 17 markers).
pub fn shipped_trials() -> Vec<RealTrial> {
    let t = |name: &'static str, bytes: &'static [u8], set: &str| RealTrial {
        source: TrialSource::Embedded(name, bytes),
        marker_set: set.to_string(),
    };
    vec![
        t(
            "Walk1.c3d",
            include_bytes!("../../fixtures/c3d/Walk1.c3d"),
            "helen_hayes",
        ),
        t(
            "vicon_zerowire.c3d",
            include_bytes!("../../fixtures/c3d/vicon_zerowire.c3d"),
            "plugin_gait",
        ),
        t(
            "admarche2.c3d",
            include_bytes!("../../fixtures/c3d/admarche2.c3d"),
            "biogesta17",
        ),
    ]
}

/// Runs the evaluation on one trial in the folder `work` (a capture folder is laid out there),
/// fitting with `base` (markers only).
///
/// # Errors
/// Unreadable C3D, no cycle found, fit failures.
pub fn run_trial(
    trial: &RealTrial,
    decoder: &Cvae,
    work: &Path,
    base: &FitOptions,
) -> Result<RealResult, Error> {
    let set_name = trial.marker_set.as_str();
    let model = BodyModel::shipped()?;
    let set = MarkerSet::resolve(set_name, Path::new("."), model.num_vertices())?;
    std::fs::create_dir_all(work).map_err(|source| crate::error::WriteError {
        path: work.to_path_buf(),
        source,
    })?;
    let (c3d_name, bytes) = match &trial.source {
        TrialSource::File(p) => (
            p.display().to_string(),
            std::fs::read(p).map_err(|e| crate::error::C3dError::io(p, e))?,
        ),
        TrialSource::Embedded(n, b) => (format!("{n} (embedded)"), b.to_vec()),
    };
    write_bytes_atomic(&work.join("markers.c3d"), &bytes)?;
    let calib = format!("[mocap]\nmarker_set = \"{set_name}\"\n");
    write_bytes_atomic(&work.join("calib.toml"), calib.as_bytes())?;
    let cap = Capture::load(work, &CaptureOptions::default())?;
    let seg = cycle_from_markers(&cap)?;
    let present: Vec<String> = set
        .labels()
        .into_iter()
        .filter(|l| cap.markers.as_ref().is_some_and(|m| m.labels.contains(l)))
        .collect();
    let held: Vec<String> = present
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 4 == 3)
        .map(|(_, l)| l.clone())
        .collect();
    let mut opts = base.clone();
    opts.selection.scans = false;
    opts.marker_set = Some(set_name.to_string());
    opts.exclude_markers = held.clone();
    let mut w = Warnings::new();
    let t0 = std::time::Instant::now();
    let fit = fit_segment(&cap, &seg, &opts, decoder, &model, &mut w)?;
    let seconds = t0.elapsed().as_secs_f64();
    let rendered = crate::fit::Rendered {
        meshes: Vec::new(),
        markers: fit.render_markers(&model),
    };
    let (_, used_mean, _) = crate::report::fit::residuals(&fit, &rendered);
    // Held-out markers: the model's points of those labels against the observations.
    let held_set = MarkerSet {
        name: set.name.clone(),
        description: String::new(),
        markers: set
            .markers
            .iter()
            .filter(|m| held.contains(&m.label))
            .cloned()
            .collect(),
    };
    let pos = fit.marker_points(&model, &held_set, &[]);
    let Some(mk) = cap.markers.as_ref() else {
        return Err(CaptureError::format(&cap.root, "", "no markers").into());
    };
    let (mut s, mut cnt) = (0.0f64, 0usize);
    for k in 0..NUM_SLOTS {
        let t = seg.start_s + fit.times_s[k] as f64;
        let f = ((t - mk.time_s(0)) * mk.data.rate_hz).round();
        if f < 0.0 {
            continue;
        }
        for (i, m) in held_set.markers.iter().enumerate() {
            if let Some(j) = mk.labels.iter().position(|l| l == &m.label)
                && let Some(o) = mk.position(f as usize, j)
            {
                let p = pos[k][i];
                s += (((o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2) + (o[2] - p[2]).powi(2))
                    as f64)
                    .sqrt()
                    * 1000.0;
                cnt += 1;
            }
        }
    }
    Ok(RealResult {
        file: c3d_name,
        marker_set: set_name.to_string(),
        segment: [seg.start_s, seg.end_s],
        used: fit.markers_used.len(),
        held_out: held.len(),
        used_residual_mm: used_mean.unwrap_or(f64::NAN),
        held_out_error_mm: if cnt > 0 { s / cnt as f64 } else { f64::NAN },
        seconds,
    })
}

/// Runs every trial in `work/<name>/`; a trial that fails is reported in its row.
pub fn run_all(
    trials: &[RealTrial],
    decoder: &Cvae,
    work: &Path,
    base: &FitOptions,
    progress: &dyn Fn(usize, usize, &str),
) -> Vec<(RealTrial, Result<RealResult, String>)> {
    trials
        .iter()
        .enumerate()
        .map(|(i, t)| {
            progress(i, trials.len(), &t.name());
            let r = run_trial(t, decoder, &work.join(t.name()), base).map_err(|e| {
                tracing::error!("{}: {e:#}", t.name());
                e.to_string()
            });
            (t.clone(), r)
        })
        .collect()
}

/// The results as a table.
pub fn table(rows: &[(RealTrial, Result<RealResult, String>)]) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "{:<34} {:<12} {:>15} {:>6} {:>9} {:>14} {:>16} {:>7}\n",
        "trial",
        "marker set",
        "cycle (s)",
        "used",
        "held out",
        "residual mm",
        "held-out err mm",
        "time s"
    );
    for (t, r) in rows {
        let _ = match r {
            Ok(r) => writeln!(
                s,
                "{:<34} {:<12} {:>15} {:>6} {:>9} {:>14.1} {:>16.1} {:>7.2}",
                t.name(),
                t.marker_set,
                format!("{:.2}-{:.2}", r.segment[0], r.segment[1]),
                r.used,
                r.held_out,
                r.used_residual_mm,
                r.held_out_error_mm,
                r.seconds
            ),
            Err(e) => writeln!(s, "{:<34} {:<12} failed: {e}", t.name(), t.marker_set),
        };
    }
    s
}
