//! Evaluations that run the whole pipeline: completion of simulated captures of held-out test
//! motions against their ground truth (the seed's Table 1 grid), and markers-only completion of
//! real gait trials with held-out markers.

pub mod bvh;
pub mod completion;
pub mod completion_table;
pub mod events;
pub mod real;
pub mod trial;
