//! The motion decoder: the CVAE (model), its training (two phases with GradNorm, a real-weighted third), the PCA
//! baseline, weight files, evaluation and latent-space uses.

pub mod eval;
pub mod latent;
pub mod load;
pub mod model;
pub(crate) mod pca;
pub mod train;
mod train_config;
mod train_job;
mod train_state;
mod train_step;

pub use model::{Cvae, DecoderConfig};
