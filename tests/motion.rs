//! The motion side: BVH files, retargeting, segmentation, the generator, χ datasets.

use complete4d::body::BodyModel;
use complete4d::io::bvh::read_bvh;
use complete4d::motion::clip::SolePoints;
use complete4d::motion::feet::{clean_contacts, lowest_vertex_heights};
use complete4d::motion::gait::{
    Direction, GaitKind, GaitParams, GaitTemplate, generate, realized_speed, skate_mm_per_cycle,
};
use complete4d::motion::retarget::{BvhImport, retarget};
use complete4d::motion::segment::{SegmentOptions, find_cycles};

use crate::common::{bin, fixture};

#[test]
fn every_shared_bvh_reads_with_its_inspection_numbers() {
    // file, joints, channels, frames, rate (Hz)
    let cases = [
        ("131_01.bvh", 31, 96, 994, 120.0),
        ("131_03.bvh", 31, 96, 1102, 120.0),
        ("scaled_131_01.bvh", 31, 96, 995, 120.0),
        ("02_01.bvh", 31, 96, 343, 120.0),
        ("05_06.bvh", 31, 96, 885, 120.0),
        ("rest_02.bvh", 31, 96, 1, 24.0),
    ];
    for (f, joints, channels, frames, rate) in cases {
        let b = read_bvh(&fixture(&format!("bvh/{f}"))).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(
            (b.joints.len(), b.num_channels, b.num_frames(), b.rate_hz()),
            (joints, channels, frames, rate),
            "{f}"
        );
    }
}

#[test]
fn retargeted_02_01_walks_at_its_speed_with_feet_on_the_floor() {
    let model = BodyModel::shipped().unwrap();
    let p = fixture("bvh/02_01.bvh");
    let r = retarget(&read_bvh(&p).unwrap(), &p, &model, &BvhImport::default()).unwrap();
    assert_eq!(r.family, "MotionBuilder");
    assert!((r.unit_m - 0.056_444).abs() < 1e-6, "CMU units detected");
    let speed = realized_speed(&r.motion, &model);
    assert!(
        (speed - 1.26).abs() < 0.126,
        "speed {speed} m/s vs 1.26 in the inspection record"
    );
    // The lowest sole point of either foot stays near the floor: measured median 25 mm, 90th
    // percentile 42 mm above it.
    let soles = SolePoints::of(&model).track(&model, &r.motion);
    let mut lows: Vec<f32> = soles
        .iter()
        .map(|s| s.iter().map(|p| p.z).fold(f32::MAX, f32::min))
        .collect();
    lows.sort_by(f32::total_cmp);
    let q = |f: f64| lows[((lows.len() - 1) as f64 * f) as usize];
    assert!(
        q(0.02) > -0.02,
        "feet do not sink into the floor ({})",
        q(0.02)
    );
    assert!(
        q(0.5) < 0.03 && q(0.9) < 0.05,
        "stance foot near the floor: median {} m, p90 {} m",
        q(0.5),
        q(0.9)
    );
    // Feet levelled: where a foot carries weight its heel and ball are at one height (measured
    // median gaps 3.9 mm left, −10.6 mm right; 30 mm before the foot pitch calibration).
    for f in 0..2 {
        let mut gaps: Vec<f32> = soles
            .iter()
            .filter(|s| s[2 * f].z.min(s[2 * f + 1].z) < 0.015)
            .map(|s| s[2 * f].z - s[2 * f + 1].z)
            .collect();
        gaps.sort_by(f32::total_cmp);
        let gap = gaps[gaps.len() / 2];
        assert!(gap.abs() < 0.015, "foot {f}: heel − ball {gap} m in stance");
    }
    // The 3dsMax family and the metre-scaled copy retarget to the same motion.
    let a = fixture("bvh/131_01.bvh");
    let b = fixture("bvh/scaled_131_01.bvh");
    let ra = retarget(&read_bvh(&a).unwrap(), &a, &model, &BvhImport::default()).unwrap();
    let rb = retarget(&read_bvh(&b).unwrap(), &b, &model, &BvhImport::default()).unwrap();
    assert_eq!((ra.family.as_str(), rb.unit_m), ("3dsMax", 1.0));
    let d = (ra.motion.rotations[500][4] - rb.motion.rotations[500][4])
        .abs()
        .max();
    assert!(d < 0.02, "same knee rotation in both unit systems ({d})");
}

#[test]
fn segmentation_finds_the_cycles_of_02_01() {
    let model = BodyModel::shipped().unwrap();
    let p = fixture("bvh/02_01.bvh");
    let r = retarget(&read_bvh(&p).unwrap(), &p, &model, &BvhImport::default()).unwrap();
    let cycles = find_cycles(&r.motion, &model, &SegmentOptions::default());
    // 2.86 s of walking at about 1.1 s per cycle: two whole cycles.
    assert_eq!(cycles.len(), 2, "{cycles:?}");
    for c in &cycles {
        let d = (c.end - c.start) as f64 / r.motion.rate_hz;
        assert!((0.95..1.25).contains(&d), "cycle of {d} s");
    }
}

fn template(model: &BodyModel) -> GaitTemplate {
    let reals = complete4d::motion::dataset::real_cycles(
        &complete4d::motion::dataset::shipped_calibration_clips(),
        model,
    )
    .unwrap();
    complete4d::motion::dataset::calibrate_template(&reals, model)
}

#[test]
fn generator_is_deterministic_and_follows_its_controls() {
    let model = BodyModel::shipped().unwrap();
    let t = template(&model);
    let shipped: GaitTemplate = serde_json::from_str(
        &std::fs::read_to_string(fixture("../models/motion/gait_template.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        shipped, t,
        "the shipped template is the one the fixtures calibrate"
    );
    assert_eq!(t.num_cycles, 2, "the two 02_01 cycles calibrate it");
    let beta = [0.5, -0.3, 0.0, 0.2, 0.0, 0.0, 0.1, 0.0];
    let p = GaitParams {
        style: 1.0,
        style_seed: 42,
        ..Default::default()
    };
    let a = generate(&t, &model, beta, &p, 3);
    let b = generate(&t, &model, beta, &p, 3);
    assert_eq!(a.motion, b.motion, "same seed, same motion");
    let c = generate(
        &t,
        &model,
        beta,
        &GaitParams {
            style_seed: 43,
            ..p
        },
        3,
    );
    assert_ne!(a.motion, c.motion, "another subject, another style");
    for (params, dir) in [
        (
            GaitParams {
                speed_m_s: 1.3,
                ..Default::default()
            },
            [0.0f32, -1.0],
        ),
        (
            GaitParams {
                speed_m_s: 1.0,
                direction: Direction::Backward,
                ..Default::default()
            },
            [0.0, 1.0],
        ),
        (
            GaitParams {
                speed_m_s: 0.6,
                direction: Direction::SideLeft,
                ..Default::default()
            },
            [1.0, 0.0],
        ),
        (
            GaitParams {
                speed_m_s: 3.0,
                kind: GaitKind::Run,
                ..Default::default()
            },
            [0.0, -1.0],
        ),
    ] {
        let g = generate(&t, &model, beta, &params, 3);
        let sk = g.motion.skeletons(&model);
        let d = sk[g.motion.len() - 1].joints[0] - sk[0].joints[0];
        let v = realized_speed(&g.motion, &model);
        assert!(
            (v - params.speed_m_s).abs() < 0.1 * params.speed_m_s,
            "{params:?}: speed {v}"
        );
        let along = (d.x * dir[0] + d.y * dir[1]) / (d.x * d.x + d.y * d.y).sqrt();
        assert!(along > 0.95, "{params:?}: travels along {dir:?} ({d:?})");
    }
}

#[test]
fn generated_stance_feet_do_not_skate() {
    // Sole points resting on the floor (5 mm band) travel less than 20 mm per cycle per foot;
    // measured 4.7–13.8 mm over these controls (before the foot-placement IK, 24 random controls
    // gave 7–323 mm, runs 124–323 mm).
    let model = BodyModel::shipped().unwrap();
    let t = template(&model);
    let cases = [
        GaitParams::default(),
        GaitParams {
            kind: GaitKind::Run,
            speed_m_s: 3.4,
            ..Default::default()
        },
        GaitParams {
            direction: Direction::Backward,
            speed_m_s: 0.8,
            ..Default::default()
        },
        GaitParams {
            direction: Direction::SideLeft,
            speed_m_s: 0.6,
            ..Default::default()
        },
        GaitParams {
            speed_m_s: 0.7,
            curvature_per_m: -0.4,
            asymmetry: 0.1,
            style: 0.8,
            style_seed: 7,
            ..Default::default()
        },
    ];
    for p in cases {
        let g = generate(&t, &model, [0.5; 8], &p, 3);
        let seg = g
            .motion
            .slice(g.samples_per_cycle, 2 * g.samples_per_cycle + 1);
        let skate = skate_mm_per_cycle(&seg, &model, 0.005, g.cycle_s as f64);
        assert!(skate < 20.0, "{p:?}: {skate} mm per cycle");
    }
}

#[test]
fn dataset_cli_builds_and_reads_back() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("tiny.safetensors");
    let r = bin()
        .args([
            "-q", "dataset", "build", "--count", "60", "--seed", "3", "-o",
        ])
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let ds = complete4d::motion::dataset::Dataset::load(&out).unwrap();
    assert_eq!(ds.len(), 60);
    assert!(
        ds.meta.iter().any(|m| m.source.starts_with("real"))
            && ds.meta.iter().any(|m| m.source == "generated")
    );
    assert!(
        ds.meta
            .iter()
            .filter(|m| m.test)
            .all(|m| m.source == "generated"),
        "real calibration cycles never in the test split"
    );
    // Same seed, same bytes.
    let out2 = d.path().join("again.safetensors");
    bin()
        .args([
            "-q", "dataset", "build", "--count", "60", "--seed", "3", "-o",
        ])
        .arg(&out2)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .assert()
        .success();
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&out2).unwrap());
    let stats = bin().args(["dataset", "stats"]).arg(&out).output().unwrap();
    assert!(String::from_utf8_lossy(&stats.stdout).contains("60 segments"));
    let show = d.path().join("show");
    bin()
        .args(["-q", "dataset", "show"])
        .arg(&out)
        .args(["--index", "5", "-o"])
        .arg(&show)
        .assert()
        .success();
    assert_eq!(std::fs::read_dir(&show).unwrap().count(), 100);
}

#[test]
fn real_clips_of_held_out_subjects_are_test_data_once_each_on_prior_bodies() {
    use complete4d::motion::dataset::{BuildOptions, BvhSource, Origin, build};
    let model = BodyModel::shipped().unwrap();
    let opts = BuildOptions {
        count: 60,
        seed: 5,
        calibration_bvh: vec![BvhSource::File(fixture("bvh/02_01.bvh"))],
        real_bvh: vec![
            BvhSource::File(fixture("bvh/mass_walk.bvh")),
            BvhSource::File(fixture("bvh/cmu_daz_07_01.bvh")),
            BvhSource::File(fixture("bvh/05_06.bvh")),
        ],
        test_subjects: vec![7],
        real_copies: 4,
        threads: 2,
    };
    let (d, _, reports) = build(&model, &opts, &|_| {}).unwrap();
    assert_eq!(d.len(), 60);
    // Calibration clip first, then the others by name; every clip has a report.
    let names: Vec<&str> = reports.iter().map(|r| r.clip.as_str()).collect();
    assert_eq!(names, ["02_01", "05_06", "cmu_daz_07_01", "mass_walk"]);
    let by = |n: &str| reports.iter().find(|r| r.clip == n).unwrap();
    let daz = by("cmu_daz_07_01");
    assert!(daz.test && daz.subject == Some(7) && daz.cycles > 0);
    assert_eq!(daz.segments, daz.cycles, "test cycles are taken once each");
    let cmu5 = by("05_06");
    assert!(!cmu5.test && cmu5.subject == Some(5));
    assert!(cmu5.segments > cmu5.cycles, "training cycles are augmented");
    // A clip that gives nothing says why.
    let mass = by("mass_walk");
    if mass.segments == 0 {
        assert!(!mass.skipped.is_empty(), "{mass:?}");
    }
    let test_real = d.split_of(true, Origin::Real);
    assert_eq!(test_real.len(), daz.segments);
    for &i in &test_real {
        assert_eq!(d.meta[i].source, "real:cmu_daz_07_01");
        assert_eq!(d.meta[i].subject, 7);
    }
    assert!(d.split_of(false, Origin::Real).len() >= cmu5.segments);
    assert!(
        d.split_of(true, Origin::Generated)
            .iter()
            .all(|&i| !d.meta[i].source.starts_with("real"))
    );
    // Real cycles are put on bodies from the prior, not the ±4 β fitted to a BVH skeleton.
    for &i in &d.split_of(false, Origin::Real) {
        assert!(
            d.beta_of(i).iter().all(|b| b.abs() <= 2.5),
            "{:?}",
            d.beta_of(i)
        );
    }
}

#[test]
fn a_motion_on_another_body_keeps_its_joint_angles_and_scales_its_path_with_the_legs() {
    let model = BodyModel::shipped().unwrap();
    let r = retarget(
        &read_bvh(&fixture("bvh/02_01.bvh")).unwrap(),
        &fixture("bvh/02_01.bvh"),
        &model,
        &BvhImport::default(),
    )
    .unwrap();
    let m = r.motion;
    let tall = m.on_body(&model, [2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let short = m.on_body(&model, [-2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let leg = |b: &[f32; 8]| {
        let (_, j) = model.rest(b);
        let j: Vec<_> = j.iter().map(|p| complete4d::math::Vec3::from(*p)).collect();
        ((j[1] - j[4]).norm() + (j[4] - j[7]).norm() + (j[2] - j[5]).norm() + (j[5] - j[8]).norm())
            / 2.0
    };
    let ratio = leg(&tall.beta) / leg(&short.beta);
    assert!(
        (ratio - 1.0).abs() > 0.05,
        "β 1 must change the legs ({ratio})"
    );
    let travel = |m: &complete4d::motion::clip::Motion| {
        let (a, b) = (m.translation[0], m.translation[m.len() - 1]);
        ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt()
    };
    let got = travel(&tall) / travel(&short);
    assert!(
        (got - ratio).abs() < 0.01 * ratio,
        "travel ratio {got}, leg ratio {ratio}"
    );
    assert_eq!(tall.rotations, m.rotations);
    // Soles on the floor.
    for mm in [&tall, &short] {
        let mut lows: Vec<f32> = SolePoints::of(&model)
            .track(&model, mm)
            .iter()
            .map(|s| s.iter().map(|p| p.z).fold(f32::MAX, f32::min))
            .collect();
        lows.sort_by(f32::total_cmp);
        assert!(lows[lows.len() / 10].abs() < 1e-4);
    }
}

#[test]
fn planting_a_retargeted_clips_feet_stops_most_of_their_sliding() {
    use complete4d::motion::feet::{plant_feet, stance_of};
    let model = BodyModel::shipped().unwrap();
    let path = fixture("bvh/cmu_daz_07_01.bvh");
    let r = retarget(
        &read_bvh(&path).unwrap(),
        &path,
        &model,
        &BvhImport::default(),
    )
    .unwrap();
    let cycles = find_cycles(&r.motion, &model, &SegmentOptions::default());
    assert!(!cycles.is_empty());
    for c in &cycles {
        // As the dataset takes it: the cycle's soles on the floor (on the same body).
        let seg = r.motion.slice(c.start, c.end + 1);
        let seg = seg.on_body(&model, seg.beta);
        let dur = seg.duration_s();
        let before = complete4d::motion::gait::skate_mm_per_cycle(&seg, &model, 0.005, dur);
        let mut planted = seg.clone();
        let stance = stance_of(&model, &planted);
        assert!(stance.iter().any(|s| s[0]) && stance.iter().any(|s| s[1]));
        plant_feet(&model, &mut planted, &stance, 0.025);
        let after = complete4d::motion::gait::skate_mm_per_cycle(&planted, &model, 0.005, dur);
        assert!(
            after < 0.5 * before,
            "skating {before:.1} -> {after:.1} mm per cycle"
        );
    }
}

#[test]
fn the_contact_clean_up_stands_a_retargeted_walk_on_one_floor() {
    // CMU 07_01 (Daz): the lowest vertex's height varies with a std of 26.5 mm as retargeted
    // (the root bobs and drifts against the feet; the toes of a rolling foot sink) and 7.0 mm
    // after the clean-up.
    let model = BodyModel::shipped().unwrap();
    let p = fixture("bvh/cmu_daz_07_01.bvh");
    let r = retarget(&read_bvh(&p).unwrap(), &p, &model, &BvhImport::default()).unwrap();
    let mut cleaned = r.motion.clone();
    clean_contacts(&model, &mut cleaned, false);
    let stats = |m| {
        let h: Vec<f32> = lowest_vertex_heights(&model, m, 4);
        let mean = h.iter().sum::<f32>() / h.len() as f32;
        let std = (h.iter().map(|z| (z - mean).powi(2)).sum::<f32>() / h.len() as f32).sqrt();
        let lowest = h.iter().copied().fold(f32::MAX, f32::min);
        (1000.0 * std, 1000.0 * mean, 1000.0 * lowest)
    };
    let (raw_std, _, _) = stats(&r.motion);
    let (std, mean, lowest) = stats(&cleaned);
    assert!(raw_std > 15.0, "as retargeted: std {raw_std} mm");
    assert!(
        std < 10.0,
        "cleaned: std {std} mm (as retargeted {raw_std})"
    );
    assert!(mean.abs() < 15.0, "cleaned: mean height {mean} mm");
    assert!(lowest > -25.0, "cleaned: {lowest} mm through the floor");
    // Only the height changes at the root: the path over the floor is the clip's.
    let (a, b) = (r.motion.translation[100], cleaned.translation[100]);
    assert!((a.x - b.x).abs() < 1e-6 && (a.y - b.y).abs() < 1e-6);
}
