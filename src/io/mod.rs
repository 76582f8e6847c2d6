//! File formats in and out: PLY, C3D, scan folders, atomic writes.

pub mod atomic;
pub mod bvh;
pub mod c3d;
pub mod c3d_write;
pub(crate) mod params;
pub(crate) mod plot;
pub mod ply;
pub(crate) mod scans;
pub mod tensors;

pub use atomic::write_atomic;
pub use c3d::{MarkerData, read_c3d};
pub use ply::{PlyData, read_ply, write_mesh, write_ply};
