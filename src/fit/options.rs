//! Fit settings: data selection, stage sizes, priors, placement and refinement, each checked when
//! it is set ([`FitOptions::validate`]); the defaults are the measured ones of the docs/method.md.

use std::sync::Arc;

use serde::Serialize;

use crate::body::markers::MarkerSet;
use crate::capture::resample::DataSelection;
use crate::fit::FitError;

/// Fit settings. Build with [`Default`] and the `with_*` setters, which check their input; code
/// that fills the fields directly calls [`FitOptions::validate`] (the fit does too).
#[derive(Debug, Clone, Serialize)]
pub struct FitOptions {
    /// Data selection (scans, markers, frames, points, observe-first).
    #[serde(skip)]
    pub selection: DataSelection,
    /// Marker set name or path (else the calibration's, else the shipped set that knows the most
    /// labels); labels it does not know go to the landmark dictionary.
    pub marker_set: Option<String>,
    /// A marker set given as it is (a calibration's earlier pass): it takes the place of
    /// `marker_set`.
    #[serde(skip)]
    pub marker_set_given: Option<Arc<MarkerSet>>,
    /// Attach labels that no set or dictionary knows to the body after a first fit on the known
    /// ones, then fit again with all ([`crate::fit::attach`]).
    pub attach: bool,
    /// Marker labels to leave out of the fit (for held-out evaluation).
    pub exclude_markers: Vec<String>,
    /// Markers-stage L-BFGS iterations.
    pub iters_markers: u64,
    /// Dense-only initial stage (no markers to start from): rounds.
    pub outer_init: usize,
    /// Iterations per initial round.
    pub iters_init: u64,
    /// Scan points per slot in the initial stage.
    pub init_points: usize,
    /// Coarse stage: rounds of (pair refresh, L-BFGS).
    pub outer_coarse: usize,
    /// L-BFGS iterations per coarse round.
    pub iters_coarse: u64,
    /// Fine stage rounds.
    pub outer_fine: usize,
    /// L-BFGS iterations per fine round.
    pub iters_fine: u64,
    /// Scan points per slot in the coarse stage.
    pub coarse_points: usize,
    /// Scan points per slot in the fine stage.
    pub fine_points: usize,
    /// Prior samples of z tried besides z = 0.
    pub z_samples: usize,
    /// Robust Chamfer scale (m).
    pub robust_m: f32,
    /// Latent prior weight.
    pub prior_z: f64,
    /// Shape prior weight.
    pub prior_beta: f64,
    /// Estimate the subject's marker placement (a displacement per marker, rest frame) after the
    /// first markers stage: weight of its Gaussian prior relative to the marker term, per m² of
    /// mean squared displacement (`None`: use the marker set as placed). Default
    /// [`FIT_PLACEMENT`]; it does nothing without markers.
    pub placement: Option<f64>,
    /// Scale c (m) of a robust placement prior: each marker's squared displacement s counts as c²s
    /// / (c² + s) (Geman–McClure), so a marker far from the set's placement costs little more than
    /// c² and does not pull the shape and the other markers with it (`None` or infinite: the
    /// Gaussian, the default). Measured: docs/experiments/2026-12-fit-constants.md.
    pub placement_scale_m: Option<f64>,
    /// Labels whose placement prior weighs [`RELAXED_PLACEMENT`] of the others': markers a
    /// calibration found far off where the set puts them (a wand, a misplaced marker), so that
    /// they move there without the shape, the pose and the other markers taking a share of
    /// their move ([`crate::subject::OUTLIER_FACTOR`]).
    pub relaxed_markers: Vec<String>,
    /// Refinement after the prior fit: the most L-BFGS iterations on the markers (0: off); it stops
    /// earlier when the last [`REFINE_BLOCK`] iterations lowered the cost by less than
    /// `refine_tol` of it.
    pub refine_iters: u64,
    /// The cap of the scans' refinement, with markers (after theirs) and without, in blocks of
    /// [`DENSE_BLOCK`] with the pairs refreshed (see [`REFINE_ITERS_SCANS`]).
    pub refine_iters_scans: u64,
    /// Refinement freedom: a residual χ in the first K cosines of the orthonormal DCT-II over the
    /// 100 slots (K × 124 unknowns; 0: χ itself per slot, 12,400 unknowns).
    pub refine_basis: usize,
    /// Refinement stop: relative cost decrease over [`REFINE_BLOCK`] iterations.
    pub refine_tol: f64,
    /// Refinement: weight of the mean squared second difference of χ.
    pub refine_smooth: f64,
    /// Refinement: weight of the mean squared distance to the prior fit's χ.
    pub refine_anchor: f64,
    /// Start from the codes of typical gaits (walks forward and backward, runs, side steps) too.
    pub library_starts: bool,
    /// Refinement runs only when at least this many slots carry data (with the free χ per slot,
    /// `refine_basis` 0, use 10 or more: with fewer, it follows a handful of observations and the
    /// empty slots in between drift; the cosine basis shrinks with the filled slots instead).
    pub refine_min_slots: usize,
    /// Seed.
    pub seed: u64,
}

/// Refinement iterations between two checks of the stop rule on the markers.
pub const REFINE_BLOCK: u64 = 25;

/// Iterations of the scans' refinement between two pair refreshes and checks of the stop rule (the
/// L-BFGS memory carried from block to block). Measured: docs/experiments/2026-12-fit-constants.md.
pub const DENSE_BLOCK: u64 = 50;

/// Default cap of the scans' refinement without markers. Measured:
/// docs/experiments/2026-12-fit-constants.md.
pub const REFINE_ITERS_SCANS: u64 = 1200;

/// The placement prior's weight of a relaxed marker ([`FitOptions::relaxed_markers`]), against 1
/// for the others.
pub const RELAXED_PLACEMENT: f64 = 0.1;

/// Default placement prior of a fit with markers. Measured:
/// docs/experiments/2026-12-fit-constants.md.
pub const FIT_PLACEMENT: f64 = 0.2;

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            selection: DataSelection {
                scans: true,
                markers: true,
                ..Default::default()
            },
            marker_set: None,
            marker_set_given: None,
            attach: true,
            exclude_markers: Vec::new(),
            iters_markers: 200,
            outer_init: 16,
            iters_init: 15,
            init_points: 300,
            outer_coarse: 5,
            iters_coarse: 8,
            outer_fine: 2,
            iters_fine: 6,
            coarse_points: 1000,
            fine_points: 4000,
            z_samples: 3,
            robust_m: 0.05,
            prior_z: 2e-4,
            prior_beta: 2e-4,
            placement: Some(FIT_PLACEMENT),
            placement_scale_m: None,
            relaxed_markers: Vec::new(),
            refine_iters: 1000,
            refine_iters_scans: REFINE_ITERS_SCANS,
            refine_basis: 24,
            refine_tol: 1e-3,
            refine_smooth: 10.0,
            refine_anchor: 0.1,
            refine_min_slots: 1,
            library_starts: true,
            seed: 1,
        }
    }
}

/// A robust placement scale: positive (infinite allowed: the Gaussian).
fn positive_scale(c: f64) -> Result<f64, FitError> {
    if c > 0.0 {
        Ok(c)
    } else {
        Err(FitError::Option {
            option: "placement_scale_m",
            message: format!("{c}: must be positive"),
        })
    }
}

fn non_negative(what: &'static str, v: f64) -> Result<f64, FitError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(FitError::Option {
            option: what,
            message: format!("{v}: must be a finite non-negative number"),
        })
    }
}

impl FitOptions {
    /// Checks every field.
    ///
    /// # Errors
    /// [`FitError::Option`] naming the field: no data selected, a frame count outside 2–100, a
    /// non-positive observation window or robust scale, a negative or non-finite weight.
    pub fn validate(&self) -> Result<(), FitError> {
        let bad = |option: &'static str, message: String| Err(FitError::Option { option, message });
        let s = &self.selection;
        if !s.scans && !s.markers {
            return bad(
                "selection",
                "neither scans nor markers: nothing to fit".into(),
            );
        }
        if let Some(k) = s.frames.filter(|k| !(2..=100).contains(k)) {
            return bad("frames", format!("{k}: must be 2-100"));
        }
        if let Some(m) = s.points_per_scan.filter(|m| *m == 0) {
            return bad("points_per_scan", format!("{m}: must be at least 1"));
        }
        if let Some(t) = s.observe_first_s.filter(|t| !(t.is_finite() && *t > 0.0)) {
            return bad("observe_first_s", format!("{t}: must be positive"));
        }
        if !(self.robust_m.is_finite() && self.robust_m > 0.0) {
            return bad("robust_m", format!("{}: must be positive", self.robust_m));
        }
        non_negative("prior_z", self.prior_z)?;
        non_negative("prior_beta", self.prior_beta)?;
        non_negative("refine_smooth", self.refine_smooth)?;
        non_negative("refine_anchor", self.refine_anchor)?;
        if let Some(c) = self.placement_scale_m {
            positive_scale(c)?;
        }
        if let Some(p) = self.placement {
            non_negative("placement", p)?;
        }
        for (option, n) in [
            ("init_points", self.init_points),
            ("coarse_points", self.coarse_points),
            ("fine_points", self.fine_points),
        ] {
            if n == 0 {
                return bad(option, "0: must be at least 1".into());
            }
        }
        Ok(())
    }

    /// The latent prior weight.
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_prior_z(mut self, w: f64) -> Result<Self, FitError> {
        self.prior_z = non_negative("prior_z", w)?;
        Ok(self)
    }

    /// The shape prior weight.
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_prior_beta(mut self, w: f64) -> Result<Self, FitError> {
        self.prior_beta = non_negative("prior_beta", w)?;
        Ok(self)
    }

    /// The robust placement prior's scale (m; infinite: the Gaussian).
    ///
    /// # Errors
    /// A scale that is not positive.
    pub fn with_placement_scale_m(mut self, c: f64) -> Result<Self, FitError> {
        self.placement_scale_m = Some(positive_scale(c)?);
        Ok(self)
    }

    /// Marker placement estimation with this prior weight (0 switches it off).
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_placement(mut self, w: f64) -> Result<Self, FitError> {
        self.placement = (non_negative("placement", w)? > 0.0).then_some(w);
        Ok(self)
    }

    /// Refinement iterations, with and without scans (0: off).
    pub fn with_refine_iters(mut self, iters: u64) -> Self {
        self.refine_iters = iters;
        self.refine_iters_scans = iters;
        self
    }

    /// Refinement iterations when scans are fitted (with markers and without).
    pub fn with_refine_iters_dense(mut self, iters: u64) -> Self {
        self.refine_iters_scans = iters;
        self
    }

    /// Refinement smoothness weight.
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_refine_smooth(mut self, w: f64) -> Result<Self, FitError> {
        self.refine_smooth = non_negative("refine_smooth", w)?;
        Ok(self)
    }

    /// Refinement anchor weight.
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_refine_anchor(mut self, w: f64) -> Result<Self, FitError> {
        self.refine_anchor = non_negative("refine_anchor", w)?;
        Ok(self)
    }

    /// Refinement basis size (0: free χ per slot).
    pub fn with_refine_basis(mut self, k: usize) -> Self {
        self.refine_basis = k.min(crate::motion::chi::NUM_SLOTS);
        self
    }

    /// Refinement stop on the relative cost decrease per block.
    ///
    /// # Errors
    /// A negative or non-finite value.
    pub fn with_refine_tol(mut self, t: f64) -> Result<Self, FitError> {
        self.refine_tol = non_negative("refine_tol", t)?;
        Ok(self)
    }

    /// The fewest filled slots for the refinement to run.
    pub fn with_refine_min_slots(mut self, n: usize) -> Self {
        self.refine_min_slots = n;
        self
    }

    /// The data selection.
    ///
    /// # Errors
    /// As [`FitOptions::validate`] for the selection's fields.
    pub fn with_selection(mut self, selection: DataSelection) -> Result<Self, FitError> {
        self.selection = selection;
        self.validate()?;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_the_field() {
        assert!(FitOptions::default().validate().is_ok());
        let e = FitOptions::default().with_prior_z(-1.0).unwrap_err();
        assert!(e.to_string().contains("prior_z"), "{e}");
        let e = FitOptions::default()
            .with_selection(DataSelection {
                frames: Some(1),
                scans: true,
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("frames"), "{e}");
        let e = FitOptions::default()
            .with_selection(DataSelection::default())
            .unwrap_err();
        assert!(e.to_string().contains("nothing to fit"), "{e}");
        assert_eq!(
            FitOptions::default().with_placement(0.0).unwrap().placement,
            None
        );
    }
}
