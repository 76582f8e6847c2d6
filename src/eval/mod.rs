//! Evaluations that run the whole pipeline: completion of simulated captures of held-out test
//! motions against their ground truth (the seed's Table 1 grid), and markers-only completion of
//! real gait trials with held-out markers, and gap filling of real trials beside the fills a lab
//! would use.

pub mod bvh;
pub mod completion;
pub mod completion_table;
pub mod events;
pub mod gaps;
mod gaps_fills;
mod gaps_table;
pub mod real;
mod real_fills;
mod real_table;
pub mod trial;
