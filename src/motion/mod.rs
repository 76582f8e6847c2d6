//! Motion: the χ representation, BVH retargeting, gait-cycle segmentation, the parametric
//! locomotion generator and the training dataset.

pub mod bvh_check;
mod bvh_find;
pub(crate) mod bvh_frame;
pub mod bvh_map;
mod bvh_names;
pub mod chi;
pub(crate) mod chi_pose;
pub mod clip;
pub mod dataset;
pub(crate) mod dataset_build;
mod dataset_stats;
pub mod feet;
pub mod gait;
mod gait_arms;
mod gait_params;
mod gait_template;
pub(crate) mod real_clips;
pub mod retarget;
pub mod segment;

pub use clip::Motion;
