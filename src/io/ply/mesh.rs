//! A read PLY's vertices and faces made usable: non-finite vertices dropped (with their
//! attributes), faces remapped and fanned into triangles.

use std::path::Path;

use super::{PlyData, PlyReadReport};
use crate::error::PlyError;

/// Keeps the finite vertices (and their normals, colours and confidences) in `data`; returns each
/// raw vertex's new index (`u32::MAX`: dropped).
pub(super) fn keep_finite(
    raw_points: &[[f64; 3]],
    data: &mut PlyData,
    report: &mut PlyReadReport,
) -> Vec<u32> {
    let mut remap: Vec<u32> = Vec::with_capacity(raw_points.len());
    let keep: Vec<bool> = raw_points
        .iter()
        .map(|p| p.iter().all(|c| (*c as f32).is_finite()))
        .collect();
    let mut next = 0u32;
    for &k in &keep {
        remap.push(if k { next } else { u32::MAX });
        if k {
            next += 1;
        }
    }
    report.dropped_nonfinite = keep.iter().filter(|k| !**k).count();
    data.points = raw_points
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    if report.dropped_nonfinite > 0 {
        if let Some(n) = data.normals.as_mut() {
            retain_mask(n, &keep);
        }
        if let Some(c) = data.colors.as_mut() {
            retain_mask(c, &keep);
        }
        if let Some(c) = data.confidence.as_mut() {
            retain_mask(c, &keep);
        }
    }
    remap
}

/// The faces as triangles on the kept vertices (polygons fanned; faces with a dropped vertex or
/// fewer than three dropped, counted).
pub(super) fn triangulate(
    raw_faces: &[Vec<i64>],
    remap: &[u32],
    data: &mut PlyData,
    report: &mut PlyReadReport,
    path: &Path,
) -> Result<(), PlyError> {
    let num_raw = remap.len() as i64;
    for (fi, poly) in raw_faces.iter().enumerate() {
        if let Some(&bad) = poly.iter().find(|&&i| i < 0 || i >= num_raw) {
            return Err(PlyError::format(
                path,
                format!("face {fi}"),
                format!("vertex index {bad} is out of range (the file has {num_raw} vertices)"),
            ));
        }
        if poly.len() < 3 {
            report.dropped_faces += 1;
            continue;
        }
        let mapped: Vec<u32> = poly.iter().map(|&i| remap[i as usize]).collect();
        if mapped.contains(&u32::MAX) {
            report.dropped_faces += 1;
            continue;
        }
        if mapped.len() > 3 {
            report.triangulated_polygons += 1;
        }
        for k in 1..mapped.len() - 1 {
            data.faces.push([mapped[0], mapped[k], mapped[k + 1]]);
        }
    }
    Ok(())
}

fn retain_mask<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut i = 0;
    v.retain(|_| {
        let k = keep.get(i).copied().unwrap_or(false);
        i += 1;
        k
    });
}
