//! A picture of the locomotion generator against the real cycles it is calibrated on: hip, knee
//! and ankle sagittal angles of the left leg over one cycle (0 = left heel strike).

use std::path::Path;

use crate::body::BodyModel;
use crate::error::Error;
use crate::io::plot::{Panel, Series, line_charts};
use crate::motion::clip::{Motion, sagittal_angles};
use crate::motion::dataset::real_cycles;
use crate::motion::gait::{GaitParams, GaitTemplate, generate};
use crate::motion::segment::Lead;

fn curves(m: &Motion, model: &BodyModel) -> [Vec<(f64, f64)>; 3] {
    let sk = m.skeletons(model);
    let n = sk.len().max(2);
    let mut out: [Vec<(f64, f64)>; 3] = Default::default();
    for (f, s) in sk.iter().enumerate() {
        let a = sagittal_angles(s)[0];
        let x = 100.0 * f as f64 / (n - 1) as f64;
        for k in 0..3 {
            out[k].push((x, a[k] as f64));
        }
    }
    out
}

/// `dataset gait-plot`: calibrates the generator on `clips` with the shipped body model and
/// writes the comparison PNG; returns the number of real cycles drawn.
///
/// # Errors
/// Unreadable clips, write failures.
pub fn gait_plot(clips: &[crate::motion::dataset::BvhSource], out: &Path) -> Result<usize, Error> {
    let model = BodyModel::shipped()?;
    let reals = real_cycles(clips, &model)?;
    let template = crate::motion::dataset::calibrate_template(&reals, &model);
    plot_gait_curves(&model, &template, clips, out)
}

/// Writes the comparison PNG; returns the number of real cycles drawn.
///
/// # Errors
/// Unreadable clips, write failures.
pub fn plot_gait_curves(
    model: &BodyModel,
    template: &GaitTemplate,
    calibration_bvh: &[crate::motion::dataset::BvhSource],
    out: &Path,
) -> Result<usize, Error> {
    let reals = real_cycles(calibration_bvh, model)?;
    let titles = ["hip flexion", "knee flexion", "ankle dorsiflexion"];
    let mut panels: Vec<Panel> = titles
        .iter()
        .map(|t| Panel {
            title: (*t).into(),
            x_label: "% of gait cycle".into(),
            y_label: "degrees".into(),
            series: vec![],
            log_y: false,
        })
        .collect();
    for (i, (name, m, c)) in reals.iter().enumerate() {
        let seg = m.slice(c.start, c.end + 1);
        let seg = if c.lead == Lead::Right {
            seg.mirrored(model)
        } else {
            seg
        };
        let cv = curves(&seg, model);
        for k in 0..3 {
            let label = if i == 0 || reals[i - 1].0 != *name {
                format!("real CMU {name}")
            } else {
                String::new()
            };
            let grey = if name.contains("02_01") {
                (40, 40, 40)
            } else {
                (150, 150, 150)
            };
            panels[k].series.push(Series {
                name: label,
                color: grey,
                points: cv[k].clone(),
                dots: false,
            });
        }
    }
    for (v, color) in [
        (0.5f32, (30u8, 110u8, 220u8)),
        (1.3, (220, 40, 40)),
        (2.0, (20, 160, 60)),
    ] {
        let g = generate(
            template,
            model,
            [0.0; 8],
            &GaitParams {
                speed_m_s: v,
                ..Default::default()
            },
            3,
        );
        let seg = g
            .motion
            .slice(g.samples_per_cycle, 2 * g.samples_per_cycle + 1);
        let cv = curves(&seg, model);
        for k in 0..3 {
            panels[k].series.push(Series {
                name: format!("generated {v} m/s"),
                color,
                points: cv[k].clone(),
                dots: false,
            });
        }
    }
    line_charts(out, &panels, 3, (420, 320))?;
    Ok(reals.len())
}
