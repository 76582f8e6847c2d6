//! Where a simulated or interpolated motion comes from: a BVH clip, a dataset segment, or the
//! parametric generator (`gen:…`), with its gait cycles.

use std::path::{Path, PathBuf};

use crate::body::model::BodyModel;
use crate::error::{ConfigError, Error};
use crate::motion::chi::decode;
use crate::motion::clip::Motion;
use crate::motion::dataset::Dataset;
use crate::motion::feet::clean_contacts;
use crate::motion::gait::{ArmStyle, Direction, GaitKind, GaitParams, generate, shipped_template};
use crate::motion::real_clips::gait_kind_of;
use crate::motion::retarget::{BvhImport, retarget};

/// Where the motion comes from.
#[derive(Debug, Clone)]
pub enum MotionSource {
    /// A BVH clip (retargeted as the import settings say; its first `duration_s` seconds).
    Bvh(PathBuf, BvhImport),
    /// A dataset segment.
    Segment(PathBuf, usize),
    /// The locomotion generator, with an optional pause.
    Generator(GaitParams, Option<Pause>),
}

/// A pause in a generated motion: it slows to a halt mid-stride over [`PAUSE_RAMP_S`] from
/// `at_s`, holds still for `duration_s`, and speeds up again over [`PAUSE_RAMP_S`] (a time warp of
/// the same motion, so the feet stay where they are).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pause {
    /// When it starts slowing down (s from the first frame).
    pub at_s: f64,
    /// How long it stands still (s).
    pub duration_s: f64,
}

/// Slowing down and speeding up (s).
pub const PAUSE_RAMP_S: f64 = 0.4;

impl Pause {
    /// The motion's own time at output time `t`.
    fn warp(&self, t: f64) -> f64 {
        let (a, r, d) = (self.at_s, PAUSE_RAMP_S, self.duration_s);
        if t < a {
            t
        } else if t < a + r {
            let u = t - a;
            a + u - u * u / (2.0 * r)
        } else if t < a + r + d {
            a + r / 2.0
        } else if t < a + 2.0 * r + d {
            let u = t - (a + r + d);
            a + r / 2.0 + u * u / (2.0 * r)
        } else {
            t - (r + d)
        }
    }

    /// `m` with the pause; gait cycles that overlap it are dropped, later ones delayed.
    fn apply(&self, m: &Motion, cycles: &[(f64, f64)]) -> (Motion, Vec<(f64, f64)>) {
        let extra = PAUSE_RAMP_S + self.duration_s;
        let n = m.len() + (extra * m.rate_hz).round() as usize;
        let poses: Vec<_> = (0..n)
            .map(|f| m.pose_at(self.warp(f as f64 / m.rate_hz)))
            .collect();
        let out = Motion {
            rate_hz: m.rate_hz,
            beta: m.beta,
            rotations: poses.iter().map(|p| p.rotations).collect(),
            translation: poses.iter().map(|p| p.translation).collect(),
        };
        let kept = cycles
            .iter()
            .filter_map(|&(a, b)| {
                if b <= self.at_s {
                    Some((a, b))
                } else if a >= self.at_s + PAUSE_RAMP_S {
                    Some((a + extra, b + extra))
                } else {
                    None
                }
            })
            .collect();
        (out, kept)
    }
}

impl MotionSource {
    /// Parses `FILE.bvh`, `DATASET:INDEX` or `gen:key=value,…` (kind=walk|run,
    /// dir=forward|backward|side_left|side_right, speed=M/S, curvature=1/M,
    /// arms=swing|carry_head|carry_front|handrail_left|handrail_right, swing=AMPLITUDE,
    /// lean=DEG, style=0..1, subject=N, stop=AT_S:DURATION_S).
    ///
    /// # Errors
    /// A message naming what is wrong.
    pub fn parse(text: &str) -> Result<Self, String> {
        if let Some(rest) = text.strip_prefix("gen:").or((text == "gen").then_some("")) {
            let mut p = GaitParams::default();
            let mut pause = None;
            for kv in rest.split(',').map(str::trim).filter(|s| !s.is_empty()) {
                let (k, v) = kv
                    .split_once('=')
                    .ok_or_else(|| format!("generator option {kv:?} must be KEY=VALUE"))?;
                let num = || {
                    v.parse::<f32>()
                        .map_err(|_| format!("generator option {k}: bad number {v:?}"))
                };
                match k {
                    "kind" => {
                        p.kind = match v {
                            "walk" => GaitKind::Walk,
                            "run" => GaitKind::Run,
                            _ => return Err(format!("kind={v}: walk or run")),
                        }
                    }
                    "dir" => {
                        p.direction = match v {
                            "forward" => Direction::Forward,
                            "backward" => Direction::Backward,
                            "side_left" => Direction::SideLeft,
                            "side_right" => Direction::SideRight,
                            _ => {
                                return Err(format!(
                                    "dir={v}: forward, backward, side_left or side_right"
                                ));
                            }
                        }
                    }
                    "speed" => {
                        p.speed_m_s = num()?;
                        if !(0.2..=5.0).contains(&p.speed_m_s) {
                            return Err(format!("speed={v} m/s outside [0.2, 5]"));
                        }
                    }
                    "curvature" => p.curvature_per_m = num()?,
                    "swing" => p.arms = ArmStyle::Swing(num()?),
                    "arms" => {
                        p.arms = match v {
                            "swing" => ArmStyle::Swing(1.0),
                            "carry_head" => ArmStyle::CarryHead,
                            "carry_front" => ArmStyle::CarryFront,
                            "handrail_left" => ArmStyle::HandrailLeft,
                            "handrail_right" => ArmStyle::HandrailRight,
                            _ => {
                                return Err(format!(
                                    "arms={v}: swing, carry_head, carry_front, handrail_left or handrail_right"
                                ));
                            }
                        }
                    }
                    "lean" => p.trunk_lean_deg = num()?,
                    "style" => p.style = num()?,
                    "subject" => {
                        p.style_seed = v.parse().map_err(|_| format!("subject={v}: an integer"))?
                    }
                    "stop" => {
                        let bad = || format!("stop={v}: AT_S:DURATION_S, both ≥ 0 and finite");
                        let (a, d) = v.split_once(':').ok_or_else(bad)?;
                        let (a, d): (f64, f64) = (
                            a.trim().parse().map_err(|_| bad())?,
                            d.trim().parse().map_err(|_| bad())?,
                        );
                        if !(a.is_finite()
                            && d.is_finite()
                            && a >= 0.0
                            && (0.0..=60.0).contains(&d))
                        {
                            return Err(bad());
                        }
                        pause = Some(Pause {
                            at_s: a,
                            duration_s: d,
                        });
                    }
                    _ => return Err(format!("unknown generator option {k:?}")),
                }
            }
            return Ok(MotionSource::Generator(p, pause));
        }
        if text.to_ascii_lowercase().ends_with(".bvh") {
            return Ok(MotionSource::Bvh(PathBuf::from(text), BvhImport::default()));
        }
        if let Some((file, idx)) = text.rsplit_once(':')
            && let Ok(i) = idx.parse::<usize>()
        {
            return Ok(MotionSource::Segment(PathBuf::from(file), i));
        }
        Err(format!(
            "motion {text:?}: expected FILE.bvh, DATASET:INDEX or gen:key=value,…"
        ))
    }
}

impl MotionSource {
    /// The same source with BVH import settings (no effect on other sources).
    pub fn with_bvh_import(self, import: BvhImport) -> Self {
        match self {
            MotionSource::Bvh(p, _) => MotionSource::Bvh(p, import),
            other => other,
        }
    }
}

/// The motion of a source and its gait cycles (start, end in seconds from its first frame).
///
/// # Errors
/// Unreadable BVH or dataset, a dataset index out of range.
pub fn source_motion(
    source: &MotionSource,
    model: &BodyModel,
    beta: [f32; 8],
) -> Result<(Motion, Vec<(f64, f64)>), Error> {
    match source {
        MotionSource::Generator(p, pause) => {
            let template = shipped_template()?;
            let g = generate(&template, model, beta, p, 12);
            // Skip the first cycle (the start of the contact simulation); cycles follow.
            let start = g.samples_per_cycle;
            let m = g.motion.slice(start, g.motion.len());
            let cycles = (0..10)
                .map(|k| {
                    (
                        k as f64 * g.cycle_s as f64,
                        (k + 1) as f64 * g.cycle_s as f64,
                    )
                })
                .collect::<Vec<_>>();
            Ok(match pause {
                Some(pause) => pause.apply(&m, &cycles),
                None => (m, cycles),
            })
        }
        MotionSource::Bvh(p, import) => {
            let bvh = crate::io::bvh::read_bvh(p)?;
            let mut r = retarget(&bvh, p, model, import)?;
            for w in &r.warnings {
                tracing::warn!("{}: {w}", p.display());
            }
            r.motion.beta = beta;
            // A captured clip's feet slide, float and sink on another skeleton.
            let run = gait_kind_of(&r.motion, model) == "run";
            clean_contacts(model, &mut r.motion, run);
            let cycles = crate::motion::segment::find_cycles(&r.motion, model, &Default::default())
                .iter()
                .map(|c| {
                    (
                        c.start as f64 / r.motion.rate_hz,
                        c.end as f64 / r.motion.rate_hz,
                    )
                })
                .collect();
            Ok((r.motion, cycles))
        }
        MotionSource::Segment(p, i) => {
            let d = dataset_holding(p, *i)?;
            let slots = decode(d.chi_of(*i));
            let dur = slots.duration_s() as f64;
            Ok((slots.to_motion(beta), vec![(0.0, dur)]))
        }
    }
}

/// One segment of a source as χ (`NUM_SLOTS × CHI_DIM`) in the canonical frame: a dataset
/// segment as stored, else the source's second gait cycle (its first when it has one only; the
/// generator's cycles are whole strides).
///
/// # Errors
/// As [`source_motion`]; a BVH without a gait cycle.
pub fn segment_chi(
    source: &MotionSource,
    model: &BodyModel,
    beta: [f32; 8],
    what: &str,
) -> Result<Vec<f32>, Error> {
    if let MotionSource::Segment(p, i) = source {
        return Ok(dataset_holding(p, *i)?.chi_of(*i).to_vec());
    }
    let (motion, cycles) = source_motion(source, model, beta)?;
    let (a, b) = cycles
        .get(1)
        .or(cycles.first())
        .copied()
        .ok_or_else(|| Error::Usage(format!("{what}: no gait cycle found in the motion")))?;
    Ok(crate::motion::chi::encode(
        &crate::motion::chi::resample_canonical(&motion, model, a, b),
    ))
}

/// The dataset at `p`, checked to hold segment `i`.
fn dataset_holding(p: &Path, i: usize) -> Result<Dataset, Error> {
    let d = Dataset::load(p)?;
    if i >= d.len() {
        return Err(ConfigError::format(
            p,
            "",
            format!("segment {i} out of range ({} segments)", d.len()),
        )
        .into());
    }
    Ok(d)
}

/// One end of an interpolation (`DATASET:INDEX`, a BVH file or `gen:…`) as χ and its body shape:
/// a dataset segment keeps its own β, other sources take `beta`.
///
/// # Errors
/// An unparsable source, an unreadable dataset or clip, an index out of range, a clip without a
/// gait cycle.
pub fn motion_endpoint(
    text: &str,
    model: &BodyModel,
    beta: [f32; 8],
) -> Result<(Vec<f32>, [f32; 8]), Error> {
    let src = MotionSource::parse(text).map_err(|e| Error::Usage(format!("{text}: {e}")))?;
    let b = match &src {
        MotionSource::Segment(p, i) => {
            let d = dataset_holding(p, *i)?;
            d.beta_of(*i)
        }
        _ => beta,
    };
    Ok((segment_chi(&src, model, b, text)?, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pause_is_a_continuous_time_warp() {
        let p = Pause {
            at_s: 2.0,
            duration_s: 1.0,
        };
        let dt = 1e-3;
        let mut t = 0.0;
        while t < 6.0 {
            let rate = (p.warp(t + dt) - p.warp(t)) / dt;
            assert!((-1e-9..=1.0 + 1e-6).contains(&rate), "{t}: {rate}");
            t += dt;
        }
        assert_eq!(p.warp(1.0), 1.0);
        assert!((p.warp(2.6) - 2.2).abs() < 1e-12);
        assert!((p.warp(5.0) - (5.0 - 1.4)).abs() < 1e-12);
        assert!(MotionSource::parse("gen:stop=4:1.5").is_ok());
        assert!(MotionSource::parse("gen:stop=4").is_err());
    }
}
