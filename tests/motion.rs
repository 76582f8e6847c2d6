//! The motion side: BVH files, retargeting, segmentation, the generator, χ datasets.

use complete4d::body::BodyModel;
use complete4d::io::bvh::read_bvh;
use complete4d::motion::clip::{SolePoints, sagittal_angles};
use complete4d::motion::retarget::{BvhUnits, retarget};

use crate::common::fixture;

#[test]
fn explore_02_01() {
    let model = BodyModel::shipped().unwrap();
    for f in ["bvh/02_01.bvh", "bvh/131_01.bvh"] {
        let p = fixture(f);
        let b = read_bvh(&p).unwrap();
        let r = retarget(&b, &p, &model, BvhUnits::Auto).unwrap();
        let m = &r.motion;
        let sk = m.skeletons(&model);
        let n = m.len();
        let d = sk[n - 1].joints[0] - sk[0].joints[0];
        println!(
            "{f}: family {} unit {} height {:.2} leg ratio {:.3} beta {:?}",
            r.family, r.unit_m, r.source_height_m, r.leg_ratio, m.beta
        );
        println!(
            "  speed {:.3} m/s over {:.2} s, displacement {:?}",
            (d.x * d.x + d.y * d.y).sqrt() / m.duration_s() as f32,
            m.duration_s(),
            d
        );
        let soles = SolePoints::of(&model).track(&model, m);
        for fr in (0..n).step_by(n / 12) {
            let a = sagittal_angles(&sk[fr]);
            let s = soles[fr];
            println!(
                "  f{fr:4} root {:6.2} {:6.2} {:5.2} | L hip {:6.1} knee {:5.1} ank {:6.1} | R hip {:6.1} knee {:5.1} ank {:6.1} | soles z {:.3} {:.3} {:.3} {:.3}",
                sk[fr].joints[0].x,
                sk[fr].joints[0].y,
                sk[fr].joints[0].z,
                a[0][0],
                a[0][1],
                a[0][2],
                a[1][0],
                a[1][1],
                a[1][2],
                s[0].z,
                s[1].z,
                s[2].z,
                s[3].z
            );
        }
    }
}

#[test]
fn explore_segments() {
    use complete4d::motion::segment::{SegmentOptions, find_cycles, hip_signals};
    let model = BodyModel::shipped().unwrap();
    for f in [
        "bvh/02_01.bvh",
        "bvh/131_01.bvh",
        "bvh/131_03.bvh",
        "bvh/05_06.bvh",
    ] {
        let p = fixture(f);
        let b = read_bvh(&p).unwrap();
        let r = retarget(&b, &p, &model, BvhUnits::Auto).unwrap();
        let cycles = find_cycles(&r.motion, &model, &SegmentOptions::default());
        println!("{f}: {} cycles: {:?}", cycles.len(), cycles);
        if f.contains("02_01") {
            let s = hip_signals(&r.motion, &model);
            for i in (0..s.len()).step_by(6) {
                print!("{:.0}/{:.0} ", s[i][0], s[i][1]);
            }
            println!();
        }
    }
}

#[test]
fn explore_generator() {
    use complete4d::motion::gait::*;
    use complete4d::motion::segment::{SegmentOptions, find_cycles};
    let model = BodyModel::shipped().unwrap();
    let mut cycles = Vec::new();
    for f in ["bvh/02_01.bvh", "bvh/131_01.bvh"] {
        let p = fixture(f);
        let r = retarget(&read_bvh(&p).unwrap(), &p, &model, BvhUnits::Auto).unwrap();
        for c in find_cycles(&r.motion, &model, &SegmentOptions::default()) {
            let sk = skate_mm_per_cycle(
                &r.motion.slice(c.start, c.end + 1),
                &model,
                0.015,
                (c.end - c.start) as f64 / r.motion.rate_hz,
            );
            println!("real {f} {c:?} skate {sk:.1} mm/cycle");
            cycles.push((r.motion.clone(), c));
        }
    }
    let t = GaitTemplate::calibrate(&cycles[..2], &model);
    println!(
        "template from {} cycles, mean speed {:.2}",
        t.num_cycles, t.mean_speed_m_s
    );
    for (name, p) in [
        ("walk 1.3", GaitParams::default()),
        (
            "walk 0.5",
            GaitParams {
                speed_m_s: 0.5,
                ..Default::default()
            },
        ),
        (
            "walk 2.0",
            GaitParams {
                speed_m_s: 2.0,
                ..Default::default()
            },
        ),
        (
            "back 1.0",
            GaitParams {
                speed_m_s: 1.0,
                direction: Direction::Backward,
                ..Default::default()
            },
        ),
        (
            "side L 0.6",
            GaitParams {
                speed_m_s: 0.6,
                direction: Direction::SideLeft,
                ..Default::default()
            },
        ),
        (
            "run 3.0",
            GaitParams {
                speed_m_s: 3.0,
                kind: GaitKind::Run,
                ..Default::default()
            },
        ),
        (
            "turn 0.5",
            GaitParams {
                curvature_per_m: 0.5,
                ..Default::default()
            },
        ),
    ] {
        let g = generate(&t, &model, [0.0; 8], &p, 3);
        let m = &g.motion;
        let sk = m.skeletons(&model);
        let d = sk[m.len() - 1].joints[0] - sk[0].joints[0];
        let skate = skate_mm_per_cycle(m, &model, 0.015, g.cycle_s as f64);
        let zs: Vec<f32> = sk.iter().map(|s| s.joints[0].z).collect();
        println!(
            "{name}: T {:.2} s, disp {:.2} {:.2}, speed {:.2}, skate {skate:.1} mm/cycle, root z {:.3}..{:.3}",
            g.cycle_s,
            d.x,
            d.y,
            (d.x * d.x + d.y * d.y).sqrt() / m.duration_s() as f32,
            zs.iter().cloned().fold(f32::MAX, f32::min),
            zs.iter().cloned().fold(f32::MIN, f32::max)
        );
    }
}
