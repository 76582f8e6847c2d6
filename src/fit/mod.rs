//! Completion (`complete4d fit`): for each segment, the data on the 100 slots, an initial
//! alignment, then L-BFGS over the latent code z, the shape β and a small rigid correction under
//! the Chamfer, marker, time and prior terms, then an optional per-slot refinement.
//!
//! Files, in the order a fit uses them:
//!
//! - [`options`]: the settings, checked;
//! - [`data`]: the labels matched to body points (set, dictionary), marker tensors, scans per
//!   stage budget; [`attach`]: unknown labels attached after a first fit;
//! - [`stages`]: the stage plan (markers, init, coarse, fine) as data;
//! - [`layout`]: the typed parameter vector (latent size from the decoder);
//! - [`builder`], [`objective`] and the terms `loss_dense`, `loss_markers`, `loss_time`,
//!   `loss_priors`; [`weights`] balances them; [`problem`] adapts the objective to argmin;
//! - [`driver`]: one stage run (rounds of pair refresh + L-BFGS), its log; [`lbfgs`]: the
//!   solver (argmin's line search), [`stall`]: its stop rule over a window;
//! - [`starts`]: the starts of the first stage; [`placement`]; [`refine`];
//! - [`result`]: the fitted segment and its rendering;
//! - [`chamfer`]: nearest neighbours and the robust Chamfer.

pub(crate) mod attach;
mod between;
pub mod builder;
pub mod chamfer;
pub mod data;
pub(crate) mod driver;
pub mod floor;
pub mod layout;
pub(crate) mod lbfgs;
mod limbs;
mod loss_dense;
mod loss_markers;
mod loss_priors;
mod loss_time;
pub mod objective;
mod objective_body;
pub(crate) mod options;
pub(crate) mod placement;
pub(crate) mod problem;
pub mod real_starts;
pub(crate) mod refine;
mod residual;
pub(crate) mod result;
pub mod stages;
pub(crate) mod stall;
pub mod start_library;
pub(crate) mod starts;
mod steps;
pub mod weights;

use steps::fit_matched;

use std::time::Instant;

use crate::body::model::BodyModel;
use crate::capture::resample::resample_segment;
use crate::capture::{Capture, Segment};
use crate::decoder::model::Cvae;
use crate::error::{CaptureError, Error};
use crate::fit::data::match_markers;
use crate::fit::driver::{StageLog, Stop};
use crate::warnings::Warnings;

pub use crate::error::FitError;
pub use driver::Stop as StageStop;
pub use loss_priors::FreeChi;
pub use options::{FIT_PLACEMENT, FitOptions, RELAXED_PLACEMENT};
pub use result::{Rendered, SegmentFit};

/// Fits one segment. Labels that neither the marker set nor the landmark dictionary knows are
/// attached to the body after a first fit on the known ones (`FitOptions::attach`), and the
/// segment is fitted again with all of them.
///
/// # Errors
/// Invalid options; a segment outside the data or without data; a marker set that does not load;
/// a failed evaluation. Optimiser stops are not errors: they are in the stage logs and `warnings`.
pub fn fit_segment(
    cap: &Capture,
    seg: &Segment,
    opts: &FitOptions,
    decoder: &Cvae,
    model: &BodyModel,
    warnings: &mut Warnings,
) -> Result<SegmentFit, Error> {
    opts.validate()?;
    let t_prep = Instant::now();
    let data = resample_segment(cap, seg, &opts.selection)?;
    let matched = match_markers(&data, cap, opts, model, warnings)?;
    if data.point_count() == 0 && matched.is_none() {
        let what = if data.marker_count() > 0 {
            format!(
                "no scan points, and none of the marker labels is in a marker set or the landmark dictionary (markers are attached only after a fit on known ones): {}",
                data.marker_labels.join(", ")
            )
        } else {
            "no usable data: no scan points and no marker of the marker set".to_string()
        };
        return Err(CaptureError::format(&cap.root, format!("segment {}", seg.name), what).into());
    }
    let seconds = t_prep.elapsed().as_secs_f64();
    let base = match matched {
        Some(m) if !m.unknown.is_empty() => m,
        matched => {
            return fit_matched(
                cap, seg, opts, decoder, model, data, matched, seconds, warnings,
            );
        }
    };
    // A first fit on the known labels (with the cluster markers on their segments' provisional
    // points when too few are known), then rounds of (attach, fit): each round attaches every
    // unknown label afresh from the latest fit (a better fit lets more be attached); the last
    // round's attachment is reported, and the warnings of the latest fit only.
    let mut fit_warnings = Warnings::new();
    let mut fit = fit_matched(
        cap,
        seg,
        opts,
        decoder,
        model,
        data,
        Some(base.first_fit()),
        seconds,
        &mut fit_warnings,
    )?;
    let source = format!("segment {}", seg.name);
    for round in 0..ATTACH_ROUNDS {
        let att = attach::attach(&fit, &base.unknown, model);
        let last = att.markers.is_empty() || round + 1 == ATTACH_ROUNDS;
        if last {
            report_attachment(&source, &att, warnings);
        }
        if att.markers.is_empty() && round == 0 {
            break;
        }
        let spent = fit.seconds_prepare + fit.seconds_optimise;
        fit_warnings = Warnings::new();
        fit = fit_matched(
            cap,
            seg,
            opts,
            decoder,
            model,
            fit.data,
            Some(base.with(&att.markers)),
            spent,
            &mut fit_warnings,
        )?;
        if last {
            break;
        }
    }
    warnings.extend(fit_warnings);
    Ok(fit)
}

/// Logs what was attached and warns about what could not be.
fn report_attachment(source: &str, att: &attach::Attached, warnings: &mut Warnings) {
    if !att.rejected.is_empty() {
        let list: Vec<String> = att
            .rejected
            .iter()
            .map(|(l, why)| format!("{l} ({why})"))
            .collect();
        warnings.push(
            source,
            format!(
                "{} unknown labels could not be attached to the body and are ignored: {}",
                list.len(),
                list.join("; ")
            ),
        );
    }
    if !att.markers.is_empty() {
        let list: Vec<String> = att
            .markers
            .iter()
            .map(|(_, k, s)| format!("{} ({s})", k.label))
            .collect();
        tracing::info!("{source}: attached {}", list.join("; "));
    }
}

/// How much stronger the shape prior is when the marker set carries the subject's β (its mean):
/// the calibrated shape is all but held (MoSh keeps it fixed after calibration).
pub const SUBJECT_BETA_FACTOR: f64 = 10_000.0;

/// Rounds of attaching unknown labels (each followed by a fit).
const ATTACH_ROUNDS: usize = 2;

/// Optimiser errors and non-finite evaluations of the runs, as warnings.
fn report_stops(logs: &[StageLog], segment: &str, warnings: &mut Warnings) {
    for log in logs {
        for f in &log.failures {
            warnings.push(
                format!("segment {segment}: {}", log.name),
                format!("optimiser {f}; the run went on from its best point"),
            );
        }
        if log.non_finite_evaluations > 0 {
            warnings.push(
                format!("segment {segment}: {}", log.name),
                format!(
                    "{} of {} evaluations had a non-finite cost (the line search stepped back)",
                    log.non_finite_evaluations, log.evaluations
                ),
            );
        }
        debug_assert!(!matches!(log.stop, Stop::Failed(_)) || !log.failures.is_empty());
    }
}
