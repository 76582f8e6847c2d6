//! The controls of the locomotion generator: gait, direction, speed, curvature, arm style and
//! style, and their random draw over the training distribution.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Walking or running.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GaitKind {
    /// Walking (double support, no flight).
    Walk,
    /// Running or jogging (flight phase).
    Run,
}

/// Direction of travel relative to the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Facing the direction of travel.
    Forward,
    /// Walking backwards.
    Backward,
    /// Sidestepping to the left.
    SideLeft,
    /// Sidestepping to the right.
    SideRight,
}

/// What the arms do.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmStyle {
    /// Free swing, amplitude factor (1 = the template's).
    Swing(f32),
    /// Both hands holding an object on the head.
    CarryHead,
    /// Both hands holding an object in front of the body.
    CarryFront,
    /// Left hand on a handrail.
    HandrailLeft,
    /// Right hand on a handrail.
    HandrailRight,
}

/// Generator controls.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaitParams {
    /// Walking or running.
    pub kind: GaitKind,
    /// Direction of travel.
    pub direction: Direction,
    /// Speed (m/s), 0.4–4.
    pub speed_m_s: f32,
    /// Path curvature (1/m), positive turns left.
    pub curvature_per_m: f32,
    /// Arms.
    pub arms: ArmStyle,
    /// Forward trunk lean (degrees).
    pub trunk_lean_deg: f32,
    /// Left/right amplitude asymmetry (0 = symmetric, 0.3 = left 30 % larger).
    pub asymmetry: f32,
    /// Amount of per-subject style noise (0–1).
    pub style: f32,
    /// Seed of the style noise.
    pub style_seed: u64,
    /// Cycle-duration factor on the speed–cadence relation (1 = normative).
    pub cadence_factor: f32,
}

impl Default for GaitParams {
    fn default() -> Self {
        Self {
            kind: GaitKind::Walk,
            direction: Direction::Forward,
            speed_m_s: 1.3,
            curvature_per_m: 0.0,
            arms: ArmStyle::Swing(1.0),
            trunk_lean_deg: 0.0,
            asymmetry: 0.0,
            style: 0.0,
            style_seed: 0,
            cadence_factor: 1.0,
        }
    }
}

/// Random controls covering the training distribution.
pub fn random_params(rng: &mut ChaCha8Rng) -> GaitParams {
    let u = |rng: &mut ChaCha8Rng, a: f32, b: f32| a + (b - a) * rng.random::<f32>();
    let pick = rng.random::<f32>();
    let (kind, direction, speed) = if pick < 0.45 {
        (GaitKind::Walk, Direction::Forward, u(rng, 0.4, 2.2))
    } else if pick < 0.55 {
        (GaitKind::Walk, Direction::Backward, u(rng, 0.4, 1.4))
    } else if pick < 0.65 {
        (
            GaitKind::Walk,
            if rng.random::<bool>() {
                Direction::SideLeft
            } else {
                Direction::SideRight
            },
            u(rng, 0.3, 1.0),
        )
    } else {
        (GaitKind::Run, Direction::Forward, u(rng, 2.0, 4.0))
    };
    let curvature = if rng.random::<f32>() < 0.35 {
        u(rng, -0.6, 0.6)
    } else {
        0.0
    };
    let a = rng.random::<f32>();
    let arms = if a < 0.7 {
        ArmStyle::Swing(u(rng, 0.2, 1.6))
    } else if a < 0.78 {
        ArmStyle::CarryHead
    } else if a < 0.88 {
        ArmStyle::CarryFront
    } else if a < 0.94 {
        ArmStyle::HandrailLeft
    } else {
        ArmStyle::HandrailRight
    };
    GaitParams {
        kind,
        direction,
        speed_m_s: speed,
        curvature_per_m: curvature,
        arms,
        trunk_lean_deg: u(rng, -4.0, 10.0),
        asymmetry: u(rng, -0.15, 0.15),
        style: u(rng, 0.0, 1.0),
        style_seed: rng.random(),
        cadence_factor: u(rng, 0.85, 1.15),
    }
}
