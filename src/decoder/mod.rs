//! The motion decoder: the CVAE (model), its training (two phases with GradNorm), the PCA
//! baseline, weight files, evaluation and latent-space uses.

pub mod eval;
pub mod latent;
pub mod load;
pub mod model;
pub mod pca;
pub mod train;
mod train_config;
mod train_job;

pub use model::{Cvae, DecoderConfig};
