//! `eval completion`: for test-split segments of a dataset, simulate a studio capture (the truth
//! model's body, 24 cameras, 50 fps, 10,000 points per scan, the 16-marker set at 100 Hz), then
//! fit it under every configuration of the grid — points per scan M ∈ {0 (markers only), 50, 1000,
//! 10000} × frames ∈ {5, 20, 100}, with and without markers — and compare the 100 completed meshes
//! with the truth meshes at the slot times: mean per-vertex error (the meshes share their
//! topology) and mean Chamfer distance (unsquared, both directions), in mm.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::body::model::BodyModel;
use crate::body::phenotype::Phenotype;
use crate::capture::resample::DataSelection;
use crate::capture::{Capture, CaptureOptions};
use crate::decoder::model::Cvae;
use crate::error::Error;
use crate::fit::chamfer::chamfer_distance_m;
use crate::fit::{FitOptions, Rendered, SegmentFit, fit_segment};
use crate::motion::chi::NUM_SLOTS;
use crate::motion::dataset::Dataset;
use crate::synth::clothing::ClothingSimToml;
use crate::synth::rig::MocapSimToml;
use crate::synth::{MotionSource, RigToml, SynthBody, SynthJob, run_with_truth};
use crate::warnings::Warnings;

/// How much wider a simulated skirt's hem is than its waist (m).
const SKIRT_FLARE_M: f32 = 0.1;

/// One grid cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct Config {
    /// Points per scan (0 = no scans).
    pub points: usize,
    /// Frames kept (100 = all slots).
    pub frames: usize,
    /// Markers used.
    pub markers: bool,
}

/// Errors of one fit.
#[derive(Debug, Clone, Serialize)]
pub struct CellResult {
    /// Configuration.
    pub config: Config,
    /// Segment index in the dataset.
    pub segment: usize,
    /// Mean per-vertex error (mm).
    pub vertex_mm: f64,
    /// Mean per-vertex error over the slots that carried data (mm): against `vertex_mm`, what the
    /// fit misses where it saw the body and what it interpolates between.
    pub observed_vertex_mm: f64,
    /// Mean Chamfer distance (mm).
    pub chamfer_mm: f64,
    /// Fit wall time (s).
    pub seconds: f64,
    /// Of which the dense term: skinning at the scan slots, nearest neighbours, Chamfer and the
    /// skinning's backward (s).
    pub dense_s: f64,
    /// Of which the decoder side in burn: decoder, time term, priors and their backward (s).
    pub decoder_s: f64,
    /// Of which the rest of the body side: shape, kinematics, the marker term's skinning and
    /// their backward (s).
    pub body_s: f64,
    /// Wall time per stage (s; the starts of the first stage summed), in the fit's order.
    pub stage_s: Vec<(String, f64)>,
    /// How far the fitted body is turned about the vertical from the truth: the median over the
    /// slots of the angle that best turns the truth mesh onto the fitted one, both centred
    /// (degrees, 0–180; near 180 is a fit facing backwards).
    pub heading_deg: f64,
}

/// Stage wall times summed by stage name (a first stage's starts together), in the fit's order.
fn stage_times(stages: &[crate::fit::driver::StageLog]) -> Vec<(String, f64)> {
    let mut out: Vec<(String, f64)> = Vec::new();
    for s in stages {
        let name = s.name.split(" (").next().unwrap_or(&s.name).to_string();
        match out.iter_mut().find(|(n, _)| *n == name) {
            Some((_, t)) => *t += s.seconds,
            None => out.push((name, s.seconds)),
        }
    }
    out
}

/// The seed's grid.
pub fn full_grid() -> Vec<Config> {
    let mut g = Vec::new();
    for points in [0usize, 50, 1000, 10_000] {
        for frames in [5usize, 20, 100] {
            for markers in [true, false] {
                if points == 0 && !markers {
                    continue;
                }
                g.push(Config {
                    points,
                    frames,
                    markers,
                });
            }
        }
    }
    g
}

/// A grid of cells: `full` (the seed's), `quick` (100 frames, markers only and 10,000 points), or
/// cells `POINTS:FRAMES:m|n` separated by commas (`m`: with markers, `n`: without).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grid(pub Vec<Config>);

impl std::str::FromStr for Grid {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self, Error> {
        match s {
            "full" => return Ok(Grid(full_grid())),
            "quick" => {
                return Ok(Grid(
                    full_grid()
                        .into_iter()
                        .filter(|c| c.frames == 100 && (c.points == 0 || c.points == 10_000))
                        .collect(),
                ));
            }
            _ => {}
        }
        let cells = s
            .split(',')
            .map(|c| {
                let bad = || {
                    Error::Usage(format!(
                        "grid cell {c:?} is not POINTS:FRAMES:m|n (or full, quick); FRAMES is 2-100"
                    ))
                };
                let f: Vec<&str> = c.trim().split(':').collect();
                match f.as_slice() {
                    [p, fr, m] if *m == "m" || *m == "n" => {
                        let config = Config {
                            points: p.parse().map_err(|_| bad())?,
                            frames: fr
                                .parse::<usize>()
                                .ok()
                                .filter(|k| (2..=100).contains(k))
                                .ok_or_else(bad)?,
                            markers: *m == "m",
                        };
                        if config.points == 0 && !config.markers {
                            return Err(Error::Usage(format!(
                                "grid cell {c:?}: no points and no markers leave nothing to fit"
                            )));
                        }
                        Ok(config)
                    }
                    _ => Err(bad()),
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Grid(cells))
    }
}

/// Errors of a fit against the truth meshes at the slot times: mean per-vertex error, mean
/// Chamfer distance and mean per-vertex error over the slots that carried data (mm).
pub fn errors_vs_truth(
    fit: &SegmentFit,
    rendered: &Rendered,
    truth: &crate::synth::SynthTruth,
) -> (f64, f64, f64) {
    let meshes = &rendered.meshes;
    let (mut v_sum, mut c_sum) = (0.0f64, 0.0f64);
    let (mut o_sum, mut o_n) = (0.0f64, 0usize);
    for k in 0..NUM_SLOTS {
        let t = fit.segment.start_s + fit.times_s[k] as f64;
        let truth_mesh = truth.mesh_at(t);
        let d: f64 = meshes[k]
            .iter()
            .zip(&truth_mesh)
            .map(|(a, b)| {
                (((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)) as f64)
                    .sqrt()
            })
            .sum::<f64>()
            / truth_mesh.len() as f64;
        v_sum += d;
        if fit.data.scans[k].is_some() || fit.data.markers[k].is_some() {
            o_sum += d;
            o_n += 1;
        }
        c_sum += chamfer_distance_m(&meshes[k], &truth_mesh);
    }
    (
        1000.0 * v_sum / NUM_SLOTS as f64,
        1000.0 * c_sum / NUM_SLOTS as f64,
        1000.0 * o_sum / o_n.max(1) as f64,
    )
}

/// The angle (degrees, 0–180) about the vertical (+z, the simulated capture's up) that best turns
/// `truth` onto `fit`, both centred in the horizontal plane (least squares).
pub fn heading_between_deg(fit: &[[f32; 3]], truth: &[[f32; 3]]) -> f64 {
    let n = fit.len().min(truth.len()).max(1) as f64;
    let centre = |m: &[[f32; 3]]| {
        let (x, y) = m.iter().fold((0.0f64, 0.0f64), |(x, y), p| {
            (x + p[0] as f64, y + p[1] as f64)
        });
        (x / n, y / n)
    };
    let (fc, tc) = (centre(fit), centre(truth));
    let (mut cross, mut dot) = (0.0f64, 0.0f64);
    for (a, b) in fit.iter().zip(truth) {
        let (ax, ay) = (a[0] as f64 - fc.0, a[1] as f64 - fc.1);
        let (bx, by) = (b[0] as f64 - tc.0, b[1] as f64 - tc.1);
        cross += bx * ay - by * ax;
        dot += bx * ax + by * ay;
    }
    cross.atan2(dot).to_degrees().abs()
}

/// The median over the slots of [`heading_between_deg`] between the fit and the truth.
pub fn heading_vs_truth_deg(
    fit: &SegmentFit,
    rendered: &Rendered,
    truth: &crate::synth::SynthTruth,
) -> f64 {
    let mut a: Vec<f64> = (0..NUM_SLOTS)
        .map(|k| {
            let t = fit.segment.start_s + fit.times_s[k] as f64;
            heading_between_deg(&rendered.meshes[k], &truth.mesh_at(t))
        })
        .collect();
    a.sort_by(f64::total_cmp);
    a[a.len() / 2]
}

/// The test segments an evaluation takes: the first `count` of the test split of `dataset` whose
/// origin is `origin` (only those listed in `only`, when it is not empty).
#[derive(Debug, Clone, Copy)]
pub struct TestSet<'a> {
    /// The dataset file.
    pub dataset: &'a Path,
    /// How many segments.
    pub count: usize,
    /// Real, generated or all.
    pub origin: crate::motion::dataset::Origin,
    /// The simulated subjects' own marker placement (mm per tangent axis; 0: on the set).
    pub placement_error_mm: f32,
    /// Length of the simulated subjects' skirt (m; 0: none).
    pub skirt_m: f32,
    /// Dataset indices to run of those (empty: all); each keeps its seed and subject.
    pub only: &'a [usize],
    /// Keep the simulated captures under the work folder.
    pub keep: bool,
}

/// Runs the evaluation on the test segments of `set`, fitting with `base` (its data
/// selection replaced by each grid cell's).
///
/// # Errors
/// Dataset, synthesis or fit failures.
pub fn run(
    set: &TestSet,
    grid: &[Config],
    decoder: &Cvae,
    work: &Path,
    base: &FitOptions,
    progress: &dyn Fn(usize, usize),
) -> Result<Vec<CellResult>, Error> {
    let (dataset, count) = (set.dataset, set.count);
    let d = Dataset::load(dataset)?;
    let test = d.test_of(set.origin, dataset)?;
    let test = &test[..count.min(test.len())];
    if let Some(missing) = set.only.iter().find(|i| !test.contains(i)) {
        return Err(crate::error::CaptureError::format(
            dataset,
            "test split",
            format!(
                "segment {missing} is not among the first {} test segments of this origin ({})",
                test.len(),
                test.iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )
        .into());
    }
    let model = BodyModel::shipped()?;
    let mut out = Vec::new();
    let runs = |idx: &usize| set.only.is_empty() || set.only.contains(idx);
    let total = test.iter().filter(|i| runs(i)).count() * grid.len();
    let mut done = 0;
    let seed = base.seed;
    for (n, &idx) in test.iter().enumerate() {
        if !runs(&idx) {
            continue;
        }
        let cap_dir: PathBuf = work.join(format!("segment_{idx:05}"));
        let job = SynthJob {
            motion: MotionSource::Segment(dataset.to_path_buf(), idx),
            body: SynthBody::Phenotype(Phenotype::random_adult((seed + n as u64) ^ 0xE7A1)),
            rig: RigToml {
                mocap: MocapSimToml {
                    placement_error_mm: set.placement_error_mm,
                    ..Default::default()
                },
                clothing: ClothingSimToml {
                    skirt_length_m: set.skirt_m,
                    skirt_flare_m: SKIRT_FLARE_M,
                },
                ..Default::default()
            },
            seed: seed + n as u64,
            duration_s: d.meta[idx].duration_s as f64,
            markers: true,
            truth_meshes: false,
            out: cap_dir.clone(),
        };
        let (_, _, truth) = run_with_truth(&job)?;
        let cap = Capture::load(&cap_dir, &CaptureOptions::default())?;
        let seg = cap.segments.first().cloned().ok_or_else(|| {
            crate::error::CaptureError::format(
                &cap_dir,
                "segments.toml",
                "the simulated capture has no segment",
            )
        })?;
        for cfg in grid {
            let selection = DataSelection {
                scans: cfg.points > 0,
                markers: cfg.markers,
                frames: (cfg.frames < NUM_SLOTS).then_some(cfg.frames),
                points_per_scan: (cfg.points > 0).then_some(cfg.points),
                observe_first_s: None,
                seed,
            };
            let opts = FitOptions {
                selection,
                ..base.clone()
            };
            let mut w = Warnings::new();
            let t0 = std::time::Instant::now();
            let fit = fit_segment(&cap, &seg, &opts, decoder, &model, &mut w)?;
            let seconds = t0.elapsed().as_secs_f64();
            let rendered = fit.render(&model);
            let (vertex_mm, chamfer_mm, observed_vertex_mm) =
                errors_vs_truth(&fit, &rendered, &truth);
            out.push(CellResult {
                config: *cfg,
                segment: idx,
                vertex_mm,
                observed_vertex_mm,
                chamfer_mm,
                seconds,
                dense_s: fit.stages.iter().map(|s| s.dense_s).sum(),
                decoder_s: fit.stages.iter().map(|s| s.decoder_s).sum(),
                body_s: fit
                    .stages
                    .iter()
                    .map(|s| s.model_s - s.dense_s - s.decoder_s)
                    .sum(),
                stage_s: stage_times(&fit.stages),
                heading_deg: heading_vs_truth_deg(&fit, &rendered, &truth),
            });
            done += 1;
            progress(done, total);
        }
        if !set.keep {
            let _ = std::fs::remove_dir_all(&cap_dir);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_parse_and_bad_cells_are_refused() {
        assert_eq!("full".parse::<Grid>().unwrap().0.len(), 21);
        assert_eq!("quick".parse::<Grid>().unwrap().0.len(), 3);
        let g: Grid = "50:5:m, 10000:100:n".parse().unwrap();
        assert_eq!(
            g.0,
            vec![
                Config {
                    points: 50,
                    frames: 5,
                    markers: true
                },
                Config {
                    points: 10_000,
                    frames: 100,
                    markers: false
                }
            ]
        );
        for bad in ["50:1:m", "50:5", "x:5:m", "0:5:n", "50:5:q"] {
            assert!(bad.parse::<Grid>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_heading_between_two_meshes_is_the_turn_about_the_vertical() {
        let truth: Vec<[f32; 3]> = (0..50)
            .map(|i| {
                let t = i as f32 * 0.7;
                [
                    0.3 * t.cos() + 0.1 * (i % 3) as f32,
                    0.2 * t.sin(),
                    0.02 * i as f32,
                ]
            })
            .collect();
        for deg in [0.0f32, 30.0, -75.0, 179.0] {
            let (s, c) = deg.to_radians().sin_cos();
            let fit: Vec<[f32; 3]> = truth
                .iter()
                .map(|p| [c * p[0] - s * p[1] + 2.0, s * p[0] + c * p[1] - 1.0, p[2]])
                .collect();
            let got = heading_between_deg(&fit, &truth);
            assert!((got - deg.abs() as f64).abs() < 0.01, "{deg}: {got}");
        }
    }
}
