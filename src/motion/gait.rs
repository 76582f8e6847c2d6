//! Parametric locomotion: periodic joint trajectories over the gait phase as truncated Fourier
//! series (Troje 2002), calibrated on real walking cycles, shaped by normative gait kinematics for
//! the other gaits, with the root moved by the feet so that the stance foot does not skate.
//!
//! **Template.** The walking template is the mean, over real cycles (CMU 02_01 and 131_01,
//! retargeted and cut by [`crate::motion::segment`]; those within
//! [`crate::motion::dataset::CALIBRATION_MAX_COST`] of the normative reference, which keeps the two
//! 02_01 cycles and leaves out the stylised 131_01 ones), of the Fourier series (order [`ORDER`]) of
//! every joint's local rotation vector over the phase (0 = left heel strike), with right-start
//! cycles mirrored and the result symmetrised (averaged with its mirror image half a cycle later).
//! The pelvis heading is removed from the template.
//!
//! **Controls.** Speed 0.4–4 m/s; direction forward, backward (the phase runs backwards), sideways
//! left/right (a frontal-plane stepping pattern); turning curvature (1/m, positive = left);
//! walking or running; arm style (free swing of any amplitude, carrying on the head, carrying in
//! both hands, holding a handrail on either side); trunk lean; left/right asymmetry; smooth
//! per-subject style noise (seeded).
//!
//! **Normative numbers used** (Perry & Burnfield 2010; Winter 2009; Novacheck 1998 for running):
//! walking stride length `S = 1.27 v^0.42 · leg/0.90 m` (1.42 m at 1.3 m/s, i.e. 110 steps/min),
//! stance 60 % of the cycle; joint excursions scale with speed as `0.6 + 0.31 v` around the mean
//! (1.0 at 1.3 m/s: hip about 40° range, knee swing peak about 60°); running cadence
//! `T = 0.72 − 0.03 (v − 3) s` per cycle, stance 38 % (a flight phase), knee flexion +35° in swing
//! and +15° in stance, hip excursion ×1.3, elbows flexed 80°, trunk leaning 8° forward.
//!
//! **Root.** The root moves so that the stance foot's lowest sole point (heel or ball) keeps its
//! place on the floor; in flight it keeps its horizontal velocity and follows a ballistic arc.
//! The floor is z = 0. Then [`crate::motion::feet::plant_feet`] plants the other stance foot and
//! lifts the swing foot by leg IK. Runs warp each leg's phase on its own (stance 38 %), so the
//! right leg lands half a cycle after the left.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::body::model::{BodyModel, NUM_JOINTS, Pose};
use crate::body::rotation::matrix_from_axis_angle;
use crate::math::{Mat3, Vec3};
use crate::motion::chi::{MAX_DURATION_S, MIN_DURATION_S};
use crate::motion::clip::{Motion, SolePoints, rot_z};
use crate::motion::feet::plant_feet;

use crate::motion::gait_arms::{ArmAxes, apply_arms};
pub use crate::motion::gait_params::{ArmStyle, Direction, GaitKind, GaitParams, random_params};
pub use crate::motion::gait_template::{GaitTemplate, ORDER, shipped_template};

pub(crate) fn wrap(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    (a + std::f32::consts::PI).rem_euclid(t) - std::f32::consts::PI
}

/// Smooth per-subject style: a constant offset and an amplitude factor per joint.
struct Style {
    offset: [Vec3; NUM_JOINTS],
    gain: [f32; NUM_JOINTS],
    phase_shift: f32,
}

impl Style {
    fn new(seed: u64, amount: f32) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_57E1);
        let mut unit = || rng.random::<f32>() * 2.0 - 1.0;
        let deg = amount * 6f32.to_radians();
        let offset = std::array::from_fn(|_| Vec3::new(unit(), unit(), unit()) * deg);
        let gain = std::array::from_fn(|_| 1.0 + 0.15 * amount * unit());
        Self {
            offset,
            gain,
            phase_shift: 0.02 * amount * unit(),
        }
    }
}

/// A rotation vector from angles in degrees.
pub(crate) fn rv(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x.to_radians(), y.to_radians(), z.to_radians())
}

/// Cycle duration (s) for the controls and a leg length (m).
pub fn cycle_duration_s(p: &GaitParams, leg_m: f32) -> f32 {
    let v = p.speed_m_s.clamp(0.2, 6.0);
    let t = match (p.kind, p.direction) {
        (GaitKind::Run, _) => 0.72 - 0.03 * (v - 3.0),
        (GaitKind::Walk, Direction::SideLeft | Direction::SideRight) => 0.9 * (0.6 / v).powf(0.5),
        (GaitKind::Walk, _) => 1.27 * v.powf(0.42) * (leg_m / 0.90) / v,
    };
    (t * p.cadence_factor).clamp(MIN_DURATION_S, MAX_DURATION_S)
}

/// A generated clip: several cycles, the floor at z = 0, starting at a lead heel strike.
#[derive(Debug, Clone)]
pub struct Generated {
    /// The motion.
    pub motion: Motion,
    /// Cycle duration (s).
    pub cycle_s: f32,
    /// Samples per cycle.
    pub samples_per_cycle: usize,
}

/// Generates `cycles` gait cycles for one body; the step amplitude is adjusted (twice) so that the
/// speed that the feet produce matches the requested one.
pub fn generate(
    template: &GaitTemplate,
    model: &BodyModel,
    beta: [f32; 8],
    p: &GaitParams,
    cycles: usize,
) -> Generated {
    let mut gain = 1.0f32;
    let mut g = generate_with_gain(template, model, beta, p, cycles, gain);
    for _ in 0..2 {
        let v = realized_speed(&g.motion, model);
        if v < 1e-3 {
            break;
        }
        gain = (gain * (p.speed_m_s / v)).clamp(0.4, 1.8);
        g = generate_with_gain(template, model, beta, p, cycles, gain);
    }
    g
}

/// Mean horizontal root speed of a motion (m/s).
pub fn realized_speed(m: &Motion, model: &BodyModel) -> f32 {
    let sk = m.skeletons(model);
    let d = sk[m.len() - 1].joints[0] - sk[0].joints[0];
    (d.x * d.x + d.y * d.y).sqrt() / m.duration_s().max(1e-6) as f32
}

fn generate_with_gain(
    template: &GaitTemplate,
    model: &BodyModel,
    beta: [f32; 8],
    p: &GaitParams,
    cycles: usize,
    gain: f32,
) -> Generated {
    let (_, rest_j) = model.rest(&beta);
    let jv = |i: usize| Vec3::from(rest_j[i]);
    let leg = (jv(1) - jv(4)).norm()
        + (jv(4) - jv(7)).norm()
        + (jv(7)
            - Vec3::new(
                jv(7).x,
                jv(7).y,
                model
                    .v_template
                    .iter()
                    .map(|v| v[2])
                    .fold(f32::MAX, f32::min),
            ))
        .norm();
    let cycle_s = cycle_duration_s(p, leg);
    let spc = 120usize;
    let total = cycles * spc + 1;
    let dt = cycle_s / spc as f32;
    let style = Style::new(p.style_seed, p.style);
    let axes = ArmAxes::of(model, &beta);
    let run = p.kind == GaitKind::Run;
    let side = matches!(p.direction, Direction::SideLeft | Direction::SideRight);
    let v = p.speed_m_s;
    let amp_walk = (0.6 + 0.31 * v.min(2.5)).clamp(0.5, 1.4) * gain;
    let duty = if run {
        0.38
    } else if side {
        0.55
    } else {
        0.6
    };
    let mut rotations = Vec::with_capacity(total);
    let mut stance = Vec::with_capacity(total);
    let mut heading = 0.0f32;
    for s in 0..total {
        let t = s as f32 * dt;
        let raw_phase = (t / cycle_s + style.phase_shift).rem_euclid(1.0);
        let phase = if p.direction == Direction::Backward {
            (1.0 - raw_phase).rem_euclid(1.0)
        } else {
            raw_phase
        };
        // Running: stance compressed to 38 % by warping the walking phase.
        let warp = |ph: f32| {
            if run {
                if ph < duty {
                    ph * 0.6 / duty
                } else {
                    0.6 + (ph - duty) * 0.4 / (1.0 - duty)
                }
            } else {
                ph
            }
        };
        // Each leg runs on its own warped phase (the right leg is half a cycle behind the left);
        // the trunk and arms keep the unwarped phase.
        let right_phase = (phase + 0.5) % 1.0;
        let mut r: [Vec3; NUM_JOINTS] = std::array::from_fn(|j| {
            let ph = match j {
                1 | 4 | 7 | 10 => warp(phase),
                2 | 5 | 8 | 11 => (warp(right_phase) + 0.5) % 1.0,
                _ => phase,
            };
            let mean = template.mean(j);
            let dev = template.rotvec(j, ph) - mean;
            let leg_gain = match j {
                1 | 4 | 7 | 10 | 13 | 16 | 18 | 20 => 1.0 + p.asymmetry,
                2 | 5 | 8 | 11 | 14 | 17 | 19 | 21 => 1.0 - p.asymmetry,
                _ => 1.0,
            };
            let amp = if run { 1.3 * amp_walk } else { amp_walk };
            mean + dev * amp * leg_gain * style.gain[j] + style.offset[j]
        });
        if run {
            for (knee, ph) in [(4usize, phase), (5usize, (phase + 0.5) % 1.0)] {
                let swing = if ph >= duty {
                    ((ph - duty) / (1.0 - duty) * std::f32::consts::PI).sin()
                } else {
                    0.0
                };
                let stance_bend = if ph < duty {
                    (ph / duty * std::f32::consts::PI).sin()
                } else {
                    0.0
                };
                r[knee] += rv(35.0 * swing + 15.0 * stance_bend, 0.0, 0.0);
            }
            for e in [18usize, 19] {
                let k = if e == 18 { 0 } else { 1 };
                r[e] += axes.elbow[k] * 50f32.to_radians();
            }
        }
        if side {
            // Frontal-plane stepping. The leading leg abducts during its swing and comes back under
            // the body during its stance (moving the body sideways); the trailing leg drifts into
            // abduction during its stance and closes in during its swing.
            let left_leads = p.direction == Direction::SideLeft;
            let amp = (10.0 + 14.0 * v.min(1.2)).to_radians() * gain;
            let rise = |x: f32| 0.5 - 0.5 * (std::f32::consts::PI * x).cos();
            for (hip, knee, ph, sign) in [
                (1usize, 4usize, phase, -1.0f32),
                (2, 5, (phase + 0.5) % 1.0, 1.0),
            ] {
                let lead = (hip == 1) == left_leads;
                let in_swing = ph >= duty;
                let x = if in_swing {
                    (ph - duty) / (1.0 - duty)
                } else {
                    ph / duty
                };
                let abd = match (lead, in_swing) {
                    (true, true) => rise(x),
                    (true, false) => 1.0 - rise(x),
                    (false, false) => rise(x),
                    (false, true) => 1.0 - rise(x),
                };
                r[hip] =
                    template.mean(hip) + Vec3::new(0.0, sign * amp * abd, 0.0) + style.offset[hip];
                let bend = if in_swing {
                    (x * std::f32::consts::PI).sin()
                } else {
                    0.0
                };
                r[knee] = template.mean(knee)
                    + Vec3::new(25f32.to_radians() * bend, 0.0, 0.0)
                    + style.offset[knee];
                for ank in [7usize, 8] {
                    r[ank] = template.mean(ank) + style.offset[ank];
                }
            }
            r[0] = template.mean(0) + style.offset[0];
        }
        let lean = if run { 8.0 } else { 0.0 } + p.trunk_lean_deg;
        for sp in [3usize, 6, 9] {
            r[sp] += rv(lean / 3.0, 0.0, 0.0);
        }
        apply_arms(&mut r, p.arms, template, &axes);
        let mut rot: [Mat3; NUM_JOINTS] = r.map(|x| matrix_from_axis_angle(&x));
        // Heading: side steps face forward while moving sideways; turning rotates the heading.
        heading += p.curvature_per_m * v * dt;
        rot[0] = rot_z(heading) * rot[0];
        rot[10] = Mat3::identity();
        rot[11] = Mat3::identity();
        rotations.push(rot);
        let left_ph = phase;
        let right_ph = (phase + 0.5) % 1.0;
        stance.push([
            left_ph < duty || left_ph > 0.995,
            right_ph < duty || right_ph > 0.995,
        ]);
    }
    // Root by foot contact.
    let soles = SolePoints::of(model);
    let mut motion = Motion {
        rate_hz: spc as f64 / cycle_s as f64,
        beta,
        rotations,
        translation: vec![Vec3::zeros(); total],
    };
    let rel = soles.track(model, &motion); // sole points with zero translation
    let mut pos = Vec3::zeros();
    let mut vel = Vec3::zeros();
    let mut trans = vec![Vec3::zeros(); total];
    let low = |s: usize, f: usize| rel[s][2 * f].z.min(rel[s][2 * f + 1].z);
    // Which foot carries the body. Runs and side steps: the foot in its stance phase (known by
    // construction; the one that landed last in double support; none in flight). Walks: the lower
    // foot, switching when the other is 5 mm lower.
    let mut anchors: Vec<Option<usize>> = vec![None; total];
    let mut current = if low(0, 0) <= low(0, 1) { 0 } else { 1 };
    let mut touched = [0usize; 2];
    for s in 0..total {
        if run || side {
            for f in 0..2 {
                if stance[s][f] && (s == 0 || !stance[s - 1][f]) {
                    touched[f] = s;
                }
            }
            anchors[s] = match stance[s] {
                [true, true] => Some(if touched[0] >= touched[1] { 0 } else { 1 }),
                [true, false] => Some(0),
                [false, true] => Some(1),
                [false, false] => None,
            };
        } else {
            // Walks: the foot in its stance phase, the one that landed last in double support,
            // unless it is clearly (1 cm) above the other foot.
            for f in 0..2 {
                if stance[s][f] && (s == 0 || !stance[s - 1][f]) {
                    touched[f] = s;
                }
            }
            let pick = match stance[s] {
                [true, true] => {
                    if touched[0] >= touched[1] {
                        0
                    } else {
                        1
                    }
                }
                [true, false] => 0,
                [false, true] => 1,
                [false, false] => current,
            };
            current = if low(s, pick) > low(s, 1 - pick) + 0.01 {
                1 - pick
            } else {
                pick
            };
            anchors[s] = Some(current);
        }
    }
    for s in 1..total {
        match anchors[s].filter(|_| anchors[s - 1].is_some()) {
            Some(f) => {
                let k = if rel[s - 1][2 * f].z <= rel[s - 1][2 * f + 1].z {
                    2 * f
                } else {
                    2 * f + 1
                };
                let d = rel[s][k] - rel[s - 1][k];
                let step = Vec3::new(-d.x, -d.y, 0.0);
                vel = step / dt;
                pos += step;
            }
            None => pos += Vec3::new(vel.x, vel.y, 0.0) * dt,
        }
        trans[s] = pos;
    }
    // Vertical: the lowest sole point of the stance feet on the floor; ballistic arcs in flight.
    let mut z = vec![f32::NAN; total];
    for s in 0..total {
        if let Some(f) = anchors[s] {
            z[s] = -low(s, f);
        }
    }
    fill_flight(&mut z, dt);
    for s in 0..total {
        motion.translation[s] = Vec3::new(trans[s].x, trans[s].y, z[s]);
    }
    let clearance_m = if run { 0.06 } else { 0.025 };
    plant_feet(model, &mut motion, &stance, clearance_m);
    Generated {
        motion,
        cycle_s,
        samples_per_cycle: spc,
    }
}

fn fill_flight(z: &mut [f32], dt: f32) {
    let g = 9.81f32;
    let n = z.len();
    let mut i = 0;
    while i < n {
        if z[i].is_nan() {
            let start = i;
            while i < n && z[i].is_nan() {
                i += 1;
            }
            let (a, b) = (start.checked_sub(1), (i < n).then_some(i));
            let za = a.map(|k| z[k]);
            let zb = b.map(|k| z[k]);
            let t_len = (i - start + 1) as f32 * dt;
            for k in start..i {
                let t = (k - start + 1) as f32 * dt;
                let lin = match (za, zb) {
                    (Some(x), Some(y)) => x + (y - x) * t / t_len,
                    (Some(x), None) | (None, Some(x)) => x,
                    (None, None) => 0.0,
                };
                z[k] = lin + 0.5 * g * t * (t_len - t);
            }
        } else {
            i += 1;
        }
    }
}

/// Stance-foot skating: for each foot, the horizontal distance its heel and ball points travel
/// while they are in contact (within `contact_m` of the floor at two consecutive frames), per
/// cycle of `cycle_s`, in mm.
pub fn skate_mm_per_cycle(motion: &Motion, model: &BodyModel, contact_m: f32, cycle_s: f64) -> f32 {
    let pts = SolePoints::of(model).track(model, motion);
    let floor = {
        let mut lows: Vec<f32> = pts
            .iter()
            .map(|p| p.iter().map(|q| q.z).fold(f32::MAX, f32::min))
            .collect();
        lows.sort_by(f32::total_cmp);
        lows[lows.len() / 10]
    };
    let mut dist = 0.0f32;
    for w in pts.windows(2) {
        for k in 0..4 {
            if w[0][k].z < floor + contact_m && w[1][k].z < floor + contact_m {
                let d = w[1][k] - w[0][k];
                dist += (d.x * d.x + d.y * d.y).sqrt();
            }
        }
    }
    let cycles = (motion.duration_s() / cycle_s).max(1e-6) as f32;
    // Two feet: report per foot.
    1000.0 * dist / cycles / 2.0
}

/// A pose from the template at a phase (for plots and tests).
pub fn template_pose(template: &GaitTemplate, phase: f32) -> Pose {
    Pose {
        rotations: std::array::from_fn(|j| matrix_from_axis_angle(&template.rotvec(j, phase))),
        translation: Vec3::zeros(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flight_arcs_are_ballistic() {
        let mut z = vec![1.0, f32::NAN, f32::NAN, f32::NAN, 1.0];
        fill_flight(&mut z, 0.1);
        assert!(z[2] > z[1] && z[1] > 1.0 && (z[1] - z[3]).abs() < 1e-6);
    }

    #[test]
    fn cycle_durations_follow_the_cadence_relation() {
        let p = GaitParams::default();
        let t = cycle_duration_s(&p, 0.9);
        assert!((t - 1.09).abs() < 0.03, "{t}");
        let slow = cycle_duration_s(
            &GaitParams {
                speed_m_s: 0.4,
                ..p
            },
            0.9,
        );
        let run = cycle_duration_s(
            &GaitParams {
                kind: GaitKind::Run,
                speed_m_s: 4.0,
                ..p
            },
            0.9,
        );
        assert!(slow > 1.8 && (MIN_DURATION_S..0.75).contains(&run));
    }
}
