//! The trial's files: meshes, params.npz, trial.glb, trial.bvh, markers_filled.c3d, preview.png
//! and trial.json, with the skinning weights for glTF and the preview's frames.

use std::path::Path;

use rayon::prelude::*;

use super::{TrialMotion, TrialReport, bvh_write, glb, to_y_up};
use crate::body::model::{BodyModel, JOINT_NAMES, NUM_JOINTS, PARENTS, Pose, SkinWeights};
use crate::capture::Capture;
use crate::error::Error;
use crate::fill::filled_c3d::FilledC3d;
use crate::io::atomic::write_bytes_atomic;

/// What the trial folder holds, before it is written.
pub(super) struct TrialFiles<'a> {
    pub(super) cap: &'a Capture,
    pub(super) model: &'a BodyModel,
    pub(super) motion: &'a TrialMotion,
    pub(super) rest_v: &'a [[f32; 3]],
    pub(super) rest_j: &'a [[f32; 3]],
    /// The pose of each of `motion`'s frames.
    pub(super) poses: &'a [Pose],
    /// The poses at the BVH's constant rate, every `bvh_frame_s`.
    pub(super) bvh_poses: &'a [Pose],
    pub(super) bvh_frame_s: f64,
    pub(super) filled: Option<&'a FilledC3d>,
    pub(super) report: &'a TrialReport,
}

impl TrialFiles<'_> {
    /// Writes every file into `tmp` (the trial folder before it is moved into place).
    pub(super) fn write(&self, tmp: &Path) -> Result<(), Error> {
        let TrialFiles {
            cap,
            model,
            motion,
            rest_v,
            rest_j,
            poses,
            bvh_poses,
            bvh_frame_s: dt,
            filled,
            report,
        } = *self;
        let up = to_y_up(cap.calib.up);
        let t0 = motion.frames[0].time_s;
        let meshes = tmp.join("meshes");
        std::fs::create_dir_all(&meshes).map_err(|source| crate::error::WriteError {
            path: meshes.clone(),
            source,
        })?;
        motion
            .frames
            .par_iter()
            .map(|f| {
                let skel = crate::body::model::forward_kinematics(rest_j, &f.pose);
                let v = crate::body::model::skin(rest_v, &model.weights, &skel);
                crate::io::ply::write_mesh(
                    &meshes.join(format!("frame_{:06}.ply", f.index)),
                    &v,
                    &model.faces,
                )
            })
            .collect::<Result<Vec<()>, _>>()?;
        write_params(&tmp.join("params.npz"), motion, rest_j)?;
        let skin = top4(model);
        let times: Vec<f32> = motion
            .frames
            .iter()
            .map(|f| (f.time_s - t0) as f32)
            .collect();
        let glb = glb::encode_glb(&glb::SkinnedAnimation {
            vertices: rest_v,
            faces: &model.faces,
            joints: rest_j,
            parents: &PARENTS,
            names: &JOINT_NAMES,
            skin: &skin,
            times_s: &times,
            poses,
            to_gltf: up,
            extras: serde_json::json!({
                "start_time_s": t0,
                "frame_index": motion.frames.iter().map(|f| f.index).collect::<Vec<_>>(),
            }),
        })
        .map_err(|e| Error::encode("trial.glb", e))?;
        write_bytes_atomic(&tmp.join("trial.glb"), &glb)?;
        let names = crate::motion::retarget::MOTIONBUILDER_NAMES;
        let bvh = bvh_write::encode_bvh(&bvh_write::BvhMotion {
            names: &names,
            parents: &PARENTS,
            joints: rest_j,
            poses: bvh_poses,
            frame_time_s: dt,
            to_bvh: up,
        })
        .map_err(|e| Error::encode("trial.bvh", e))?;
        write_bytes_atomic(&tmp.join("trial.bvh"), bvh.as_bytes())?;
        if let Some(f) = &filled {
            write_bytes_atomic(&tmp.join("markers_filled.c3d"), &f.bytes)?;
        }
        crate::report::preview::write_preview(
            &tmp.join("preview.png"),
            &preview_frames(cap, motion, model, rest_v, rest_j),
            up_axis(cap.calib.up),
        )?;
        let text = crate::error::to_json_pretty(&report, "trial.json")?;
        write_bytes_atomic(&tmp.join("trial.json"), text.as_bytes())?;
        Ok(())
    }
}

/// Four (joint, weight) pairs per vertex for glTF; an unused slot (weight 0) names joint 0, as
/// glTF validators expect.
pub(super) fn top4(model: &BodyModel) -> Vec<([u16; 4], [f32; 4])> {
    let pairs: Vec<([u16; 4], [f32; 4])> = match &model.weights {
        SkinWeights::Top4 { indices, weights } => indices
            .iter()
            .zip(weights)
            .map(|(i, w)| (i.map(|x| x as u16), *w))
            .collect(),
        SkinWeights::Dense(d) => d
            .chunks(NUM_JOINTS)
            .map(|row| {
                let mut idx: Vec<usize> = (0..NUM_JOINTS).collect();
                idx.sort_by(|a, b| row[*b].total_cmp(&row[*a]).then(a.cmp(b)));
                let j: [usize; 4] = [idx[0], idx[1], idx[2], idx[3]];
                let s: f32 = j.iter().map(|&k| row[k]).sum::<f32>().max(1e-12);
                (j.map(|k| k as u16), j.map(|k| row[k] / s))
            })
            .collect(),
    };
    pairs
        .into_iter()
        .map(|(j, w)| {
            (
                std::array::from_fn(|k| if w[k] == 0.0 { 0 } else { j[k] }),
                w,
            )
        })
        .collect()
}

/// The capture axis nearest to `up`.
pub(super) fn up_axis(up: crate::math::Vec3) -> usize {
    (0..3)
        .max_by(|&a, &b| up[a].abs().total_cmp(&up[b].abs()))
        .unwrap_or(2)
}

/// Six frames spread over the trial, with their scan points and markers.
pub(super) fn preview_frames(
    cap: &Capture,
    m: &TrialMotion,
    model: &BodyModel,
    rest_v: &[[f32; 3]],
    rest_j: &[[f32; 3]],
) -> Vec<crate::report::preview::PreviewFrame> {
    let n = m.frames.len();
    let count = n.min(6);
    let mut picks: Vec<usize> = (0..count)
        .map(|k| {
            if count > 1 {
                k * (n - 1) / (count - 1)
            } else {
                0
            }
        })
        .collect();
    picks.dedup();
    picks
        .into_iter()
        .map(|i| {
            let f = &m.frames[i];
            let skel = crate::body::model::forward_kinematics(rest_j, &f.pose);
            let mesh = crate::body::model::skin(rest_v, &model.weights, &skel);
            let scan = cap
                .scans
                .as_ref()
                .and_then(|s| s.frames.iter().find(|s| s.index == f.index))
                .map(|s| s.points.clone())
                .unwrap_or_default();
            let markers = cap
                .markers
                .as_ref()
                .and_then(|mk| {
                    let k = (0..mk.data.num_frames).min_by(|a, b| {
                        (mk.time_s(*a) - f.time_s)
                            .abs()
                            .total_cmp(&(mk.time_s(*b) - f.time_s).abs())
                    })?;
                    (((mk.time_s(k) - f.time_s).abs()) < 0.05).then(|| {
                        (0..mk.labels.len())
                            .filter(|&j| mk.used[j])
                            .filter_map(|j| mk.position(k, j))
                            .collect()
                    })
                })
                .unwrap_or_default();
            crate::report::preview::PreviewFrame {
                index: f.index,
                time_s: f.time_s,
                mesh,
                scan,
                markers,
            }
        })
        .collect()
}

/// One pose per asked time: a stitched frame, or the previous one where no fit covers it.
pub(super) fn fill_uncovered(times: &[(i64, f64)], m: &TrialMotion) -> Vec<Pose> {
    let mut out = Vec::with_capacity(times.len());
    let mut it = m.frames.iter().peekable();
    let mut last = m.frames.first().map(|f| f.pose.clone()).unwrap_or_default();
    for &(index, _) in times {
        if let Some(f) = it.peek()
            && f.index == index
        {
            last = f.pose.clone();
            it.next();
        }
        out.push(last.clone());
    }
    out
}

pub(super) fn write_params(path: &Path, m: &TrialMotion, rest_j: &[[f32; 3]]) -> Result<(), Error> {
    let n = m.frames.len() as u64;
    let t: Vec<f32> = m.frames.iter().map(|f| f.time_s as f32).collect();
    let idx: Vec<f32> = m.frames.iter().map(|f| f.index as f32).collect();
    let rot: Vec<f32> = m
        .frames
        .iter()
        .flat_map(|f| {
            f.pose
                .rotations
                .iter()
                .flat_map(|r| (0..3).flat_map(move |i| (0..3).map(move |j| r[(i, j)])))
                .collect::<Vec<_>>()
        })
        .collect();
    let tr: Vec<f32> = m
        .frames
        .iter()
        .flat_map(|f| f.pose.translation.iter().copied().collect::<Vec<_>>())
        .collect();
    let joints: Vec<f32> = m
        .frames
        .iter()
        .flat_map(|f| {
            crate::body::model::forward_kinematics(rest_j, &f.pose)
                .joints
                .iter()
                .flat_map(|p| [p.x, p.y, p.z])
                .collect::<Vec<_>>()
        })
        .collect();
    let nj = NUM_JOINTS as u64;
    crate::io::params::write_npz(
        path,
        &[
            ("time_s", vec![n], &t),
            ("frame_index", vec![n], &idx),
            ("rotations", vec![n, nj, 3, 3], &rot),
            ("translation", vec![n, 3], &tr),
            ("joints", vec![n, nj, 3], &joints),
            ("beta", vec![8], &m.beta),
        ],
    )?;
    Ok(())
}
