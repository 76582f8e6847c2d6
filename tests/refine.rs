//! The refinement on motion the prior never saw: a real CMU walk (subject 7, in the Daz/Poser
//! release), simulated with 16 markers (and scans), fitted, against its truth.

use complete4d::body::BodyModel;
use complete4d::eval::trial::{TrialEvalJob, run};
use complete4d::fit::FitOptions;
use complete4d::motion::retarget::BvhImport;
use complete4d::synth::MotionSource;

use crate::common::fixture;

/// Median per-frame vertex error (mm) of the walk fitted from `frames` frames per segment.
fn error(frames: Option<usize>, refine: bool) -> f64 {
    error_with(frames, refine, 0)
}

/// The same with `points` scanner points per frame (0: markers only).
fn error_with(frames: Option<usize>, refine: bool, points: usize) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let mut options = FitOptions::default();
    options.selection.scans = points > 0;
    options.selection.frames = frames;
    if !refine {
        options = options.with_refine_iters(0);
    }
    let job = TrialEvalJob {
        motion: MotionSource::Bvh(fixture("bvh/cmu_daz_07_01.bvh"), BvhImport::default()),
        duration_s: 1.6,
        seed: 1,
        points,
        markers: true,
        work: dir.path().to_path_buf(),
        options,
    };
    let device = complete4d::backend::autodiff_device();
    let (decoder, _) = complete4d::decoder::load::shipped(&device).unwrap();
    let model = BodyModel::shipped().unwrap();
    run(&job, &decoder, &model).unwrap().vertex_error_mm[0]
}

#[test]
fn the_refinement_follows_unseen_motion_and_is_no_worse_from_five_frames() {
    // Measured: 61.1 → 21.5 mm from every frame, 59.8 → 36.7 mm from 5 frames per segment.
    let (off, on) = (error(None, false), error(None, true));
    assert!(
        on < 0.6 * off,
        "every frame: {off:.1} mm without, {on:.1} mm with"
    );
    let (off5, on5) = (error(Some(5), false), error(Some(5), true));
    assert!(
        on5 <= off5,
        "5 frames: {off5:.1} mm without, {on5:.1} mm with"
    );
}

#[test]
fn scans_add_to_the_markers_on_unseen_motion() {
    // The scans' refinement starts from the markers' one: scans must not make the fit worse than
    // markers alone (they did before, 45.6 against 33.4 mm on a held-out walk).
    let markers = error(None, true);
    let both = error_with(None, true, 2000);
    assert!(
        both <= markers + 0.5,
        "markers only {markers:.1} mm, 2000 points + markers {both:.1} mm"
    );
}
