//! The intercorrelation fill of Gløersen & Federolf ("Predicting missing marker trajectories in
//! human motion data using marker intercorrelations", PLoS ONE 2016), strategy R2, written from
//! the paper: each gapped marker is reconstructed from a weighted PCA of the frames where it and
//! its kept neighbours are recorded, in a frame moving with the mean of the complete markers.
//!
//! - Every sample is taken relative to the mean of the markers recorded at every frame.
//! - Marker j's weight is `exp(−d²/2σ²)` with d the mean distance (mm) of j to the gapped
//!   marker and σ = 200 mm; the gapped marker itself weighs 0.02.
//! - Other gapped markers farther than 0.5 × the mean distance are left out, and so are those
//!   with a gap overlapping the marker's.
//! - The columns are standardised and weighted; the PCA of the complete frames and of the same
//!   frames with the gapped marker zeroed keep the vectors up to 99 % of the summed singular
//!   values; the zeroed data are taken into the complete basis through the product of the two.

use nalgebra::{DMatrix, SymmetricEigen};

use super::Trajectories;

/// The method's parameters (the published defaults by [`Default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PcaOptions {
    /// σ of the distance weights (mm).
    pub weight_scale_mm: f64,
    /// Weight of the gapped marker itself.
    pub missing_weight: f64,
    /// Other gapped markers farther than this × the mean distance are left out.
    pub distal_threshold: f64,
    /// Share of the summed singular values the kept vectors reach.
    pub min_cum_sv: f64,
}

impl Default for PcaOptions {
    fn default() -> Self {
        Self {
            weight_scale_mm: 200.0,
            missing_weight: 0.02,
            distal_threshold: 0.5,
            min_cum_sv: 0.99,
        }
    }
}

/// Fills every gap of `t` by strategy R2. Needs at least one marker recorded at every frame (the
/// moving frame) and frames where the gapped marker and its kept neighbours are all recorded;
/// gaps it cannot fill stay gaps.
pub fn pca_fill(t: &Trajectories, o: &PcaOptions) -> Trajectories {
    fill_some(t, t, None, o)
}

/// [`pca_fill`] of the gaps of `markers` only (the other gapped markers are treated as R2
/// treats them).
pub fn pca_fill_markers(t: &Trajectories, markers: &[usize], o: &PcaOptions) -> Trajectories {
    fill_some(t, t, Some(markers), o)
}

/// The fill of the gapped markers in `only` (all when `None`).
fn fill_some(
    t: &Trajectories,
    positions: &Trajectories,
    only: Option<&[usize]>,
    o: &PcaOptions,
) -> Trajectories {
    let mut out = t.clone();
    let n = t.markers;
    let gapped: Vec<usize> = (0..n).filter(|&m| !t.complete(m)).collect();
    let complete: Vec<usize> = (0..n).filter(|&m| t.complete(m)).collect();
    if gapped.is_empty() || complete.is_empty() {
        return out;
    }
    // Centred samples in mm; NaN where missing.
    let mean: Vec<[f64; 3]> = (0..t.frames)
        .map(|f| {
            let mut s = [0.0; 3];
            for &m in &complete {
                let p = t.positions[f * n + m];
                for c in 0..3 {
                    s[c] += p[c];
                }
            }
            s.map(|v| v / complete.len() as f64)
        })
        .collect();
    let data = DMatrix::from_fn(t.frames, 3 * n, |f, col| {
        let (m, c) = (col / 3, col % 3);
        match t.get(f, m) {
            Some(p) => (p[c] - mean[f][c]) * 1000.0,
            None => f64::NAN,
        }
    });
    let placed = DMatrix::from_fn(t.frames, 3 * n, |f, col| match positions.get(f, col / 3) {
        Some(p) => p[col % 3] * 1000.0,
        None => f64::NAN,
    });
    for &i in gapped.iter().filter(|i| only.is_none_or(|o| o.contains(i))) {
        let dist = mean_distances(&placed, i);
        let Some(rows) = reconstruct_marker(&data, i, &dist, &gapped, o) else {
            continue;
        };
        for (f, p) in rows {
            out.set(f, i, std::array::from_fn(|c| p[c] / 1000.0 + mean[f][c]));
        }
    }
    out
}

/// Mean distance (mm) of marker `i` to every marker over the frames both are recorded (NaN when
/// never together).
fn mean_distances(data: &DMatrix<f64>, i: usize) -> Vec<f64> {
    let n = data.ncols() / 3;
    (0..n)
        .map(|j| {
            let (mut s, mut k) = (0.0, 0usize);
            for f in 0..data.nrows() {
                let d: f64 = (0..3)
                    .map(|c| (data[(f, 3 * i + c)] - data[(f, 3 * j + c)]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d.is_finite() {
                    s += d;
                    k += 1;
                }
            }
            if k > 0 { s / k as f64 } else { f64::NAN }
        })
        .collect()
}

/// Marker `i`'s reconstruction at its missing frames (mm, centred): `(frame, xyz)`.
fn reconstruct_marker(
    data: &DMatrix<f64>,
    i: usize,
    dist: &[f64],
    gapped: &[usize],
    o: &PcaOptions,
) -> Option<Vec<(usize, [f64; 3])>> {
    let (frames, n) = (data.nrows(), data.ncols() / 3);
    let missing = |f: usize, m: usize| data[(f, 3 * m)].is_nan();
    let finite: Vec<f64> = dist.iter().copied().filter(|d| d.is_finite()).collect();
    let thresh = o.distal_threshold * finite.iter().sum::<f64>() / finite.len().max(1) as f64;
    let gap_frames: Vec<usize> = (0..frames).filter(|&f| missing(f, i)).collect();
    // Markers zeroed out: distal gapped ones, and gapped ones missing where `i` is.
    let removed: Vec<bool> = (0..n)
        .map(|m| {
            m != i
                && gapped.contains(&m)
                && (dist[m] > thresh || gap_frames.iter().any(|&f| missing(f, m)))
        })
        .collect();
    let kept_present = |f: usize| (0..n).all(|m| removed[m] || !missing(f, m));
    let complete_rows: Vec<usize> = (0..frames).filter(|&f| kept_present(f)).collect();
    if complete_rows.len() < 2 || gap_frames.is_empty() {
        return None;
    }
    let value = |f: usize, col: usize| {
        if removed[col / 3] {
            0.0
        } else {
            data[(f, col)]
        }
    };
    let cols = 3 * n;
    let nrow = complete_rows.len();
    let full = DMatrix::from_fn(nrow, cols, |r, c| value(complete_rows[r], c));
    let is_gap_col = |c: usize| c / 3 == i;
    let mean_full: Vec<f64> = (0..cols).map(|c| full.column(c).mean()).collect();
    let mean_zero: Vec<f64> = (0..cols)
        .map(|c| if is_gap_col(c) { 0.0 } else { mean_full[c] })
        .collect();
    let std: Vec<f64> = (0..cols)
        .map(|c| {
            let m = mean_full[c];
            let v = full.column(c).iter().map(|x| (x - m).powi(2)).sum::<f64>() / nrow as f64;
            if v > 0.0 { v.sqrt() } else { 1.0 }
        })
        .collect();
    let weight: Vec<f64> = (0..cols)
        .map(|c| {
            let m = c / 3;
            if m == i {
                o.missing_weight
            } else if dist[m].is_finite() {
                (-dist[m].powi(2) / (2.0 * o.weight_scale_mm.powi(2))).exp()
            } else {
                0.0
            }
        })
        .collect();
    let scale = |c: usize| weight[c] / std[c];
    let n_full = DMatrix::from_fn(nrow, cols, |r, c| (full[(r, c)] - mean_full[c]) * scale(c));
    let n_zero = DMatrix::from_fn(nrow, cols, |r, c| {
        if is_gap_col(c) {
            0.0
        } else {
            (full[(r, c)] - mean_zero[c]) * scale(c)
        }
    });
    let (v_full, sv_full) = principal_vectors(&n_full)?;
    let (v_zero, sv_zero) = principal_vectors(&n_zero)?;
    let k = kept_count(&sv_full, o.min_cum_sv).max(kept_count(&sv_zero, o.min_cum_sv));
    let (vf, vz) = (v_full.columns(0, k), v_zero.columns(0, k));
    let transform = vf.transpose() * vz;
    let m_zero = DMatrix::from_fn(gap_frames.len(), cols, |r, c| {
        if is_gap_col(c) {
            0.0
        } else {
            (value(gap_frames[r], c) - mean_zero[c]) * scale(c)
        }
    });
    let recon = m_zero * vz * transform * vf.transpose();
    let rows = gap_frames
        .iter()
        .enumerate()
        .map(|(r, &f)| {
            let p = std::array::from_fn(|a| {
                let c = 3 * i + a;
                mean_full[c] + recon[(r, c)] / scale(c)
            });
            (f, p)
        })
        .collect::<Vec<_>>();
    rows.iter()
        .all(|(_, p)| p.iter().all(|v| v.is_finite()))
        .then_some(rows)
}

/// The principal vectors (columns, by decreasing singular value) and the singular values of the
/// data scaled by 1/√(rows − 1).
fn principal_vectors(x: &DMatrix<f64>) -> Option<(DMatrix<f64>, Vec<f64>)> {
    let rows = x.nrows();
    if rows < 2 || x.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let cov = x.transpose() * x / (rows - 1) as f64;
    let eig = SymmetricEigen::new(cov);
    let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let vectors = DMatrix::from_fn(x.ncols(), order.len(), |r, c| {
        eig.eigenvectors[(r, order[c])]
    });
    let sv = order
        .iter()
        .map(|&k| eig.eigenvalues[k].max(0.0).sqrt())
        .collect();
    Some((vectors, sv))
}

/// The fewest leading singular values whose sum reaches `share` of the total (at least one).
fn kept_count(sv: &[f64], share: f64) -> usize {
    let total: f64 = sv.iter().sum();
    let mut acc = 0.0;
    for (k, s) in sv.iter().enumerate() {
        acc += s;
        if acc >= share * total {
            return k + 1;
        }
    }
    sv.len().max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rigid body of six markers turning and moving: every marker is a fixed combination of
    /// the body's pose, so the intercorrelations predict a gap.
    fn rigid_cluster(frames: usize) -> Trajectories {
        let local = [
            [0.0, 0.0, 0.0],
            [0.1, 0.0, 0.0],
            [0.0, 0.12, 0.0],
            [0.0, 0.0, 0.09],
            [0.08, 0.07, 0.0],
            [0.05, 0.0, 0.11],
        ];
        let mut t = Trajectories::empty(frames, local.len());
        for f in 0..frames {
            let a = f as f64 * 0.02;
            let (s, c) = a.sin_cos();
            let origin = [0.3 * a, 0.1 * (2.0 * a).sin(), 1.0];
            for (m, p) in local.iter().enumerate() {
                t.set(
                    f,
                    m,
                    [
                        origin[0] + c * p[0] - s * p[1],
                        origin[1] + s * p[0] + c * p[1],
                        origin[2] + p[2],
                    ],
                );
            }
        }
        t
    }

    #[test]
    fn a_gap_in_a_turning_cluster_is_recovered() {
        let truth = rigid_cluster(200);
        let mut t = truth.clone();
        for f in 80..130 {
            t.clear(f, 4);
        }
        for f in 20..40 {
            t.clear(f, 1);
        }
        let filled = pca_fill(&t, &PcaOptions::default());
        for f in (80..130).chain(20..40) {
            let m = if f < 80 { 1 } else { 4 };
            let e = super::super::dist3(
                filled.get(f, m).expect("filled"),
                truth.get(f, m).expect("truth"),
            );
            assert!(e < 1e-3, "frame {f} marker {m}: {:.4} mm", e * 1000.0);
        }
        for f in 0..200 {
            assert_eq!(filled.get(f, 0), t.get(f, 0));
        }
    }

    #[test]
    fn without_a_complete_marker_nothing_is_filled() {
        let mut t = rigid_cluster(50);
        for m in 0..6 {
            t.clear(m, m);
        }
        assert_eq!(pca_fill(&t, &PcaOptions::default()), t);
    }

    #[test]
    fn the_kept_count_reaches_the_share() {
        assert_eq!(kept_count(&[5.0, 3.0, 1.0, 1.0], 0.8), 2);
        assert_eq!(kept_count(&[5.0, 3.0, 1.0, 1.0], 0.99), 4);
        assert_eq!(kept_count(&[0.0, 0.0], 0.99), 1);
    }
}
