//! One evaluation (cost and gradient) of the fit's objective at each stage's size, on a simulated
//! capture like the README's grid (24 cameras, 10,000 points per scan at 50 fps, 16 markers at
//! 100 Hz, one 1.2 s segment): markers (8 body vertices + the marker points), init (every 8th
//! vertex, 300 points per slot), coarse (every 4th vertex, 1000 points), fine (all 6,933
//! vertices, 4000 points) and the refinement (free χ at the coarse size). Nearest-neighbour
//! pairs are computed once before timing, as within an L-BFGS run.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};

use complete4d::body::{BodyModel, MarkerPoints, ShapeBasis};
use complete4d::capture::align::{initial_alignments, up_rotation};
use complete4d::capture::resample::{DataSelection, resample_segment};
use complete4d::fit::FitOptions;
use complete4d::fit::FreeChi;
use complete4d::fit::builder::ObjectiveBuilder;
use complete4d::fit::data::{MarkerObs, match_markers};
use complete4d::fit::floor::Floor;
use complete4d::fit::objective::EvalState;
use complete4d::fit::stages::{StageKind, plan};
use complete4d::fit::weights::Weights;
use complete4d::motion::chi::{CHI_DIM, NUM_SLOTS};
use complete4d::synth::{MotionSource, RigToml, SynthBody, SynthJob, run_with_truth};
use complete4d::{Capture, CaptureOptions, Warnings};

fn bench_objective(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let job = SynthJob {
        motion: MotionSource::parse("gen:speed=1.3").expect("motion"),
        body: SynthBody::Beta([0.0; 8]),
        rig: RigToml::default(),
        seed: 3,
        duration_s: 1.3,
        markers: true,
        truth_meshes: false,
        out: dir.path().to_path_buf(),
    };
    run_with_truth(&job).expect("synth");
    let cap = Capture::load(dir.path(), &CaptureOptions::default()).expect("capture");
    let seg = cap.segments[0].clone();
    let opts = FitOptions::default();
    let sel = DataSelection {
        scans: true,
        markers: true,
        ..Default::default()
    };
    let data = resample_segment(&cap, &seg, &sel).expect("resample");
    let model = BodyModel::shipped().expect("model");
    let device = complete4d::backend::autodiff_device();
    let decoder = complete4d::decoder::load::shipped(&device)
        .expect("decoder")
        .0;
    let mut w = Warnings::new();
    let matched = match_markers(&data, &cap, &opts, &model, &mut w)
        .expect("markers")
        .expect("a marker set");
    let builder = ObjectiveBuilder {
        device: device.clone(),
        decoder,
        markers: Some(MarkerPoints::new(&matched.set, &model)),
        joints: ShapeBasis::joints(&model),
        marker_obs: Some(MarkerObs::new(&data, &matched)),
        times_s: data.times_s.clone(),
        scan_blend: data.scan_blend(),
        up: up_rotation(cap.calib.up),
        floor: Floor::from_scans(&data.scans, &up_rotation(cap.calib.up)).map(Arc::new),
        robust_m: opts.stages.robust_m,
        placement_ratio: None,
        placement_scale_m: None,
        placement_weights: Vec::new(),
        beta_mean: [0.0; 8],
    };
    let a = initial_alignments(&data, cap.calib.up)[0];
    let weights = Weights {
        dense: 1.0,
        mocap: 1.0,
        time: 1.0,
        prior_z: 1e-4,
        prior_beta: 1e-4,
    };
    let mut stages = plan(&model, &data, &opts, true, true);
    stages.extend(
        plan(&model, &data, &opts, true, false)
            .into_iter()
            .filter(|s| s.kind == StageKind::Init),
    );
    let layout = builder.layout(false);
    let p = layout.start(&vec![0.0; layout.motion_len()]);
    let mut g = c.benchmark_group("objective");
    g.sample_size(10);
    for stage in &stages {
        let obj = builder.objective(stage, &a, weights, layout);
        let mut st = EvalState::refreshing();
        obj.evaluate(&p, &mut st).expect("first evaluation");
        g.bench_function(stage.kind.name(), |b| {
            b.iter(|| black_box(obj.evaluate(&p, &mut st).expect("evaluate")))
        });
        split(stage.kind.name(), &st);
    }
    if let Some(coarse) = stages.iter().find(|s| s.kind == StageKind::Coarse) {
        // The refinement's layouts: the default cosine residual (plain Rust) and χ free per slot
        // (burn).
        let anchor = vec![0.0f32; NUM_SLOTS * CHI_DIM];
        for (name, basis) in [("refine", opts.refine.basis), ("refine_free", 0)] {
            let free = layout.refining(basis);
            let mut obj = builder.objective(coarse, &a, weights, free);
            obj.free = Some(FreeChi::new(
                &anchor,
                basis,
                opts.refine.smooth,
                opts.refine.anchor,
                &obj.device,
            ));
            let q = free.start(&vec![0.0; free.motion_len()]);
            let mut st = EvalState::refreshing();
            obj.evaluate(&q, &mut st).expect("first evaluation");
            g.bench_function(name, |b| {
                b.iter(|| black_box(obj.evaluate(&q, &mut st).expect("evaluate")))
            });
            split(name, &st);
        }
    }
    g.finish();
}

/// Mean milliseconds per evaluation over everything `st` has seen: the burn half (decoder, time
/// term, priors), the dense term (skinning at the scan slots, Chamfer, and the skinning's backward)
/// and the rest of the body side (pose, kinematics, the markers, and their backward).
fn split(name: &str, st: &EvalState) {
    let n = st.evaluations().max(1) as f64;
    let ms = |s: f64| 1e3 * s / n;
    println!(
        "{name}: per evaluation {:.2} ms = burn {:.2} + dense {:.2} + body {:.2} ({} evaluations)",
        ms(st.model_s),
        ms(st.decoder_s),
        ms(st.dense_s),
        ms(st.model_s - st.decoder_s - st.dense_s),
        st.evaluations()
    );
}

criterion_group!(benches, bench_objective);
criterion_main!(benches);
