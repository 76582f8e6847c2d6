//! Motion: the χ representation, BVH retargeting, gait-cycle segmentation, the parametric
//! locomotion generator and the training dataset.

pub mod chi;
pub mod clip;
pub mod dataset;
pub mod feet;
pub mod gait;
pub mod retarget;
pub mod segment;

pub use clip::Motion;
