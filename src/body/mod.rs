//! The body model: Anny-derived fitting and truth models, forward kinematics and skinning (plain
//! Rust and differentiable burn), rotations, phenotypes, marker sets.

pub mod job;
pub mod lbs;
pub mod markers;
pub mod model;
pub mod phenotype;
pub mod rotation;
pub mod truth;

pub use lbs::{BodyTensors, MarkerTensors};
pub use markers::MarkerSet;
pub use model::{BodyModel, JOINT_NAMES, NUM_BETAS, NUM_JOINTS, Pose};
pub use phenotype::Phenotype;
pub use truth::TruthModel;
