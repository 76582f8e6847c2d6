//! The body model: Anny-derived fitting and truth models, forward kinematics and skinning (plain
//! Rust with analytic gradients for the fit, and differentiable burn for training), rotations, phenotypes, marker sets, the landmark dictionary, marker clusters.

pub(crate) mod clusters;
pub mod fk_grad;
pub mod job;
pub(crate) mod labels;
pub(crate) mod landmarks;
pub mod lbs;
pub(crate) mod marker_points;
pub mod markers;
pub mod model;
pub(crate) mod phenotype;
pub mod rotation;
pub mod skin_grad;
pub mod surface;
pub(crate) mod truth;

pub use lbs::BodyTensors;
pub use marker_points::MarkerPoints;
pub use markers::MarkerSet;
pub use model::{BodyModel, JOINT_NAMES, NUM_BETAS, NUM_JOINTS, Pose};
pub use phenotype::Phenotype;
pub use skin_grad::{BodyPoints, ShapeBasis};
pub use truth::TruthModel;

/// Parses a shape of the fitting model: 8 comma-separated coefficients (β ~ N(0, I)), each finite
/// and within ±10.
///
/// # Errors
/// [`crate::Error::Usage`] naming the bad number or the wrong count.
pub fn parse_beta(b: &str) -> Result<[f32; NUM_BETAS], crate::Error> {
    use crate::Error;
    let v: Vec<f32> = b
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f32>()
                .map_err(|_| Error::Usage(format!("shape: bad number {x:?}")))
        })
        .collect::<Result<_, _>>()?;
    let beta: [f32; NUM_BETAS] = v.as_slice().try_into().map_err(|_| {
        Error::Usage(format!(
            "a shape needs {NUM_BETAS} numbers, got {}",
            v.len()
        ))
    })?;
    if beta.iter().any(|x| !x.is_finite() || x.abs() > 10.0) {
        return Err(Error::Usage(
            "shape values must be finite and within ±10 (β ~ N(0, I))".into(),
        ));
    }
    Ok(beta)
}
