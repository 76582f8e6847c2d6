//! The parameter vector of one L-BFGS run, typed. Every run optimises
//!
//! ```text
//! [ motion (latent z, or the refinement's free χ or χ residual) | β (8) | δyaw, δt (4) | placement (3 M) ]
//! ```
//!
//! where the latent size comes from the decoder's configuration, χ is `100 × 124` and the marker
//! placement block (one rest-frame displacement per marker, m) is present only while the
//! placement is estimated. No other code slices the vector by offsets.

use std::ops::Range;

use crate::body::model::NUM_BETAS;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};

/// Size of the rigid correction: δyaw (rad) and δt (m, 3).
pub const RIGID_LEN: usize = 4;

/// What the motion block holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// The decoder's latent code, of this size.
    Latent(usize),
    /// χ itself, `NUM_SLOTS × CHI_DIM` values (the per-slot refinement).
    FreeChi,
    /// A residual added to the prior fit's χ, in the first `K` DCT cosines over the slots:
    /// `K × CHI_DIM` coefficients (the basis refinement).
    Residual(usize),
}

/// The layout of one parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// The motion block.
    pub motion: Motion,
    /// Markers whose placement is estimated (0: none).
    pub placed_markers: usize,
}

impl Layout {
    /// A latent-code layout for a decoder with `latent` dimensions.
    pub fn latent(latent: usize) -> Self {
        Self {
            motion: Motion::Latent(latent),
            placed_markers: 0,
        }
    }

    /// The same layout with (or without, for 0) `m` placement displacements.
    pub fn with_placement(self, m: usize) -> Self {
        Self {
            placed_markers: m,
            ..self
        }
    }

    /// The refinement layout (χ free, or a residual in `basis` cosines when not 0) with the same
    /// placement block.
    pub fn refining(self, basis: usize) -> Self {
        Self {
            motion: if basis == 0 {
                Motion::FreeChi
            } else {
                Motion::Residual(basis)
            },
            ..self
        }
    }

    /// Length of the motion block.
    pub fn motion_len(&self) -> usize {
        match self.motion {
            Motion::Latent(n) => n,
            Motion::FreeChi => NUM_SLOTS * CHI_DIM,
            Motion::Residual(k) => k * CHI_DIM,
        }
    }

    /// Range of the motion block.
    pub fn motion_range(&self) -> Range<usize> {
        0..self.motion_len()
    }

    /// Range of β.
    pub fn beta_range(&self) -> Range<usize> {
        let s = self.motion_len();
        s..s + NUM_BETAS
    }

    /// Range of the rigid correction (δyaw, δt).
    pub fn rigid_range(&self) -> Range<usize> {
        let s = self.beta_range().end;
        s..s + RIGID_LEN
    }

    /// Range of the placement block.
    pub fn placement_range(&self) -> Range<usize> {
        let s = self.rigid_range().end;
        s..s + 3 * self.placed_markers
    }

    /// Total length.
    pub fn len(&self) -> usize {
        self.placement_range().end
    }

    /// Never empty (β and the rigid correction are always there).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// A vector of this layout from its parts.
    pub fn assemble(&self, motion: &[f64], rest: &Params<'_>) -> Vec<f64> {
        debug_assert_eq!(motion.len(), self.motion_len());
        let mut p = Vec::with_capacity(self.len());
        p.extend_from_slice(motion);
        p.extend_from_slice(rest.beta());
        p.extend_from_slice(rest.rigid());
        let placed = rest.placement();
        if self.placed_markers > 0 {
            if placed.len() == 3 * self.placed_markers {
                p.extend_from_slice(placed);
            } else {
                p.extend(std::iter::repeat_n(0.0, 3 * self.placed_markers));
            }
        }
        p
    }

    /// A start: this motion, β = 0, no rigid correction, no displacement.
    pub fn start(&self, motion: &[f64]) -> Vec<f64> {
        let mut p = vec![0.0; self.len()];
        p[self.motion_range()].copy_from_slice(motion);
        p
    }

    /// Typed views of `p`.
    pub fn view<'a>(&self, p: &'a [f64]) -> Params<'a> {
        debug_assert_eq!(p.len(), self.len());
        Params { layout: *self, p }
    }
}

/// Typed read access to a parameter vector.
#[derive(Debug, Clone, Copy)]
pub struct Params<'a> {
    layout: Layout,
    p: &'a [f64],
}

impl<'a> Params<'a> {
    /// The motion block (z or χ).
    pub fn motion(&self) -> &'a [f64] {
        &self.p[self.layout.motion_range()]
    }

    /// β.
    pub fn beta(&self) -> &'a [f64] {
        &self.p[self.layout.beta_range()]
    }

    /// β as `f32`.
    pub fn beta_f32(&self) -> [f32; NUM_BETAS] {
        let b = self.beta();
        std::array::from_fn(|k| b[k] as f32)
    }

    /// The rigid correction `[δyaw, δtx, δty, δtz]`.
    pub fn rigid(&self) -> &'a [f64] {
        &self.p[self.layout.rigid_range()]
    }

    /// δyaw (rad).
    pub fn dyaw(&self) -> f64 {
        self.rigid()[0]
    }

    /// δt (m).
    pub fn dt(&self) -> [f64; 3] {
        let r = self.rigid();
        [r[1], r[2], r[3]]
    }

    /// The placement displacements (3 per marker; empty when not estimated).
    pub fn placement(&self) -> &'a [f64] {
        &self.p[self.layout.placement_range()]
    }

    /// The placement displacements per marker (m, rest frame).
    pub fn placement_f32(&self) -> Vec<[f32; 3]> {
        self.placement()
            .chunks_exact(3)
            .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
            .collect()
    }

    /// The layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_tile_the_vector() {
        let l = Layout::latent(32).with_placement(5);
        assert_eq!(l.len(), 32 + 8 + 4 + 15);
        let p: Vec<f64> = (0..l.len()).map(|i| i as f64).collect();
        let v = l.view(&p);
        assert_eq!(v.motion().len(), 32);
        assert_eq!(v.beta()[0], 32.0);
        assert_eq!(v.dyaw(), 40.0);
        assert_eq!(v.dt(), [41.0, 42.0, 43.0]);
        assert_eq!(v.placement_f32().len(), 5);
        assert_eq!(l.refining(12).motion_len(), 12 * CHI_DIM);
        let r = l.refining(0);
        let chi = vec![0.5; NUM_SLOTS * CHI_DIM];
        let q = r.assemble(&chi, &v);
        let w = r.view(&q);
        assert_eq!(w.beta(), v.beta());
        assert_eq!(w.rigid(), v.rigid());
        assert_eq!(w.placement(), v.placement());
        // Adding a placement block to a vector without one starts it at zero.
        let l0 = Layout::latent(32);
        let p0 = l0.start(&[1.0; 32]);
        let p1 = l.assemble(l0.view(&p0).motion(), &l0.view(&p0));
        assert_eq!(l.view(&p1).placement(), &[0.0; 15]);
    }
}
