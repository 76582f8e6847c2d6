//! Fit settings: data selection, stage sizes, priors, placement and refinement, each checked when
//! it is set ([`FitOptions::validate`]); the defaults are the measured ones of the docs/method.md.

use std::sync::Arc;

use serde::Serialize;

use crate::body::markers::MarkerSet;
use crate::capture::resample::DataSelection;
use crate::fit::FitError;

/// Fit settings, grouped as the fit uses them: the data, the markers, the stage plan, the starts,
/// the priors, the placement and the refinement. Build with [`Default`] and the `with_*` setters,
/// which check their input; code that fills the fields directly calls [`FitOptions::validate`]
/// (the fit does too). `report.json` lists them flat, under their historical names.
#[derive(Debug, Clone, Serialize)]
pub struct FitOptions {
    /// Data selection (scans, markers, frames, points, observe-first).
    #[serde(skip)]
    pub selection: DataSelection,
    /// Which markers and how their labels map to the body.
    #[serde(flatten)]
    pub markers: MarkerOptions,
    /// The prior fit's stages.
    #[serde(flatten)]
    pub stages: StageOptions,
    /// The first stage's starts.
    #[serde(flatten)]
    pub starts: StartOptions,
    /// The priors' weights.
    #[serde(flatten)]
    pub priors: PriorOptions,
    /// Where the markers sit on the body.
    #[serde(flatten)]
    pub placement: PlacementOptions,
    /// The per-slot refinement after the prior fit.
    #[serde(flatten)]
    pub refine: RefineOptions,
    /// Seed.
    pub seed: u64,
}

/// Which markers a fit uses and how their labels map to the body.
#[derive(Debug, Clone, Serialize)]
pub struct MarkerOptions {
    /// Marker set name or path (else the calibration's, else the shipped set that knows the most
    /// labels); labels it does not know go to the landmark dictionary.
    #[serde(rename = "marker_set")]
    pub set: Option<String>,
    /// A marker set given as it is (a calibration's earlier pass): it takes the place of `set`.
    #[serde(skip)]
    pub given: Option<Arc<MarkerSet>>,
    /// Attach labels that no set or dictionary knows to the body after a first fit on the known
    /// ones, then fit again with all ([`crate::fit::attach`]).
    pub attach: bool,
    /// Marker labels to leave out of the fit (for held-out evaluation).
    #[serde(rename = "exclude_markers")]
    pub exclude: Vec<String>,
}

/// The prior fit's stages: markers, a dense-only initial stage, coarse and fine.
#[derive(Debug, Clone, Serialize)]
pub struct StageOptions {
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
    /// Robust Chamfer scale (m).
    pub robust_m: f32,
}

/// The first stage's starts.
#[derive(Debug, Clone, Serialize)]
pub struct StartOptions {
    /// Prior samples of z tried besides z = 0.
    pub z_samples: usize,
    /// Start from the codes of typical gaits (walks forward and backward, runs, side steps) too.
    #[serde(rename = "library_starts")]
    pub library: bool,
}

/// The priors' weights.
#[derive(Debug, Clone, Serialize)]
pub struct PriorOptions {
    /// Latent prior weight.
    #[serde(rename = "prior_z")]
    pub z: f64,
    /// Shape prior weight.
    #[serde(rename = "prior_beta")]
    pub beta: f64,
}

/// Where the markers sit on the body.
#[derive(Debug, Clone, Serialize)]
pub struct PlacementOptions {
    /// Estimate the subject's marker placement (a displacement per marker, rest frame) after the
    /// first markers stage: weight of its Gaussian prior relative to the marker term, per m² of
    /// mean squared displacement (`None`: use the marker set as placed). Default
    /// [`FIT_PLACEMENT`]; it does nothing without markers.
    #[serde(rename = "placement")]
    pub weight: Option<f64>,
    /// Scale c (m) of a robust placement prior: each marker's squared displacement s counts as c²s
    /// / (c² + s) (Geman–McClure), so a marker far from the set's placement costs little more than
    /// c² and does not pull the shape and the other markers with it (`None` or infinite: the
    /// Gaussian, the default). Measured: docs/experiments/2026-12-fit-constants.md.
    #[serde(rename = "placement_scale_m")]
    pub scale_m: Option<f64>,
    /// Labels whose placement prior weighs [`RELAXED_PLACEMENT`] of the others': markers a
    /// calibration found far off where the set puts them (a wand, a misplaced marker), so that
    /// they move there without the shape, the pose and the other markers taking a share of
    /// their move ([`crate::subject::OUTLIER_FACTOR`]).
    #[serde(rename = "relaxed_markers")]
    pub relaxed: Vec<String>,
}

/// The per-slot refinement after the prior fit.
#[derive(Debug, Clone, Serialize)]
pub struct RefineOptions {
    /// The most L-BFGS iterations on the markers (0: off); it stops earlier when the last
    /// [`REFINE_BLOCK`] iterations lowered the cost by less than `tol` of it.
    #[serde(rename = "refine_iters")]
    pub iters: u64,
    /// The cap of the scans' refinement, with markers (after theirs) and without, in blocks of
    /// [`DENSE_BLOCK`] with the pairs refreshed (see [`REFINE_ITERS_SCANS`]).
    #[serde(rename = "refine_iters_scans")]
    pub iters_scans: u64,
    /// Freedom: a residual χ in the first K cosines of the orthonormal DCT-II over the 100 slots
    /// (K × 124 unknowns; 0: χ itself per slot, 12,400 unknowns).
    #[serde(rename = "refine_basis")]
    pub basis: usize,
    /// Stop: relative cost decrease over [`REFINE_BLOCK`] iterations.
    #[serde(rename = "refine_tol")]
    pub tol: f64,
    /// Weight of the mean squared second difference of χ.
    #[serde(rename = "refine_smooth")]
    pub smooth: f64,
    /// Weight of the mean squared distance to the prior fit's χ.
    #[serde(rename = "refine_anchor")]
    pub anchor: f64,
    /// The refinement runs only when at least this many slots carry data (with the free χ per
    /// slot, `basis` 0, use 10 or more: with fewer, it follows a handful of observations and the
    /// empty slots in between drift; the cosine basis shrinks with the filled slots instead).
    #[serde(rename = "refine_min_slots")]
    pub min_slots: usize,
}

/// Refinement iterations between two checks of the stop rule on the markers.
pub const REFINE_BLOCK: u64 = 25;

/// Iterations of the scans' refinement between two pair refreshes and checks of the stop rule (the
/// L-BFGS memory carried from block to block). Measured: docs/experiments/2026-12-fit-constants.md.
pub const DENSE_BLOCK: u64 = 50;

/// Default cap of the scans' refinement without markers. Measured:
/// docs/experiments/2026-12-fit-constants.md.
pub const REFINE_ITERS_SCANS: u64 = 1200;

/// The placement prior's weight of a relaxed marker ([`PlacementOptions::relaxed`]), against 1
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
            markers: MarkerOptions {
                set: None,
                given: None,
                attach: true,
                exclude: Vec::new(),
            },
            stages: StageOptions {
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
                robust_m: 0.05,
            },
            starts: StartOptions {
                z_samples: 3,
                library: true,
            },
            priors: PriorOptions {
                z: 2e-4,
                beta: 2e-4,
            },
            placement: PlacementOptions {
                weight: Some(FIT_PLACEMENT),
                scale_m: None,
                relaxed: Vec::new(),
            },
            refine: RefineOptions {
                iters: 1000,
                iters_scans: REFINE_ITERS_SCANS,
                basis: 24,
                tol: 1e-3,
                smooth: 10.0,
                anchor: 0.1,
                min_slots: 1,
            },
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
        if !(self.stages.robust_m.is_finite() && self.stages.robust_m > 0.0) {
            return bad(
                "robust_m",
                format!("{}: must be positive", self.stages.robust_m),
            );
        }
        non_negative("prior_z", self.priors.z)?;
        non_negative("prior_beta", self.priors.beta)?;
        non_negative("refine_smooth", self.refine.smooth)?;
        non_negative("refine_anchor", self.refine.anchor)?;
        if let Some(c) = self.placement.scale_m {
            positive_scale(c)?;
        }
        if let Some(p) = self.placement.weight {
            non_negative("placement", p)?;
        }
        for (option, n) in [
            ("init_points", self.stages.init_points),
            ("coarse_points", self.stages.coarse_points),
            ("fine_points", self.stages.fine_points),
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
        self.priors.z = non_negative("prior_z", w)?;
        Ok(self)
    }

    /// The shape prior weight.
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_prior_beta(mut self, w: f64) -> Result<Self, FitError> {
        self.priors.beta = non_negative("prior_beta", w)?;
        Ok(self)
    }

    /// The robust placement prior's scale (m; infinite: the Gaussian).
    ///
    /// # Errors
    /// A scale that is not positive.
    pub fn with_placement_scale_m(mut self, c: f64) -> Result<Self, FitError> {
        self.placement.scale_m = Some(positive_scale(c)?);
        Ok(self)
    }

    /// Marker placement estimation with this prior weight (0 switches it off).
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_placement(mut self, w: f64) -> Result<Self, FitError> {
        self.placement.weight = (non_negative("placement", w)? > 0.0).then_some(w);
        Ok(self)
    }

    /// Refinement iterations, with and without scans (0: off).
    pub fn with_refine_iters(mut self, iters: u64) -> Self {
        self.refine.iters = iters;
        self.refine.iters_scans = iters;
        self
    }

    /// Refinement iterations when scans are fitted (with markers and without).
    pub fn with_refine_iters_dense(mut self, iters: u64) -> Self {
        self.refine.iters_scans = iters;
        self
    }

    /// Refinement smoothness weight.
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_refine_smooth(mut self, w: f64) -> Result<Self, FitError> {
        self.refine.smooth = non_negative("refine_smooth", w)?;
        Ok(self)
    }

    /// Refinement anchor weight.
    ///
    /// # Errors
    /// A negative or non-finite weight.
    pub fn with_refine_anchor(mut self, w: f64) -> Result<Self, FitError> {
        self.refine.anchor = non_negative("refine_anchor", w)?;
        Ok(self)
    }

    /// Refinement basis size (0: free χ per slot).
    pub fn with_refine_basis(mut self, k: usize) -> Self {
        self.refine.basis = k.min(crate::motion::chi::NUM_SLOTS);
        self
    }

    /// Refinement stop on the relative cost decrease per block.
    ///
    /// # Errors
    /// A negative or non-finite value.
    pub fn with_refine_tol(mut self, t: f64) -> Result<Self, FitError> {
        self.refine.tol = non_negative("refine_tol", t)?;
        Ok(self)
    }

    /// The fewest filled slots for the refinement to run.
    pub fn with_refine_min_slots(mut self, n: usize) -> Self {
        self.refine.min_slots = n;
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
            FitOptions::default()
                .with_placement(0.0)
                .unwrap()
                .placement
                .weight,
            None
        );
    }
}
