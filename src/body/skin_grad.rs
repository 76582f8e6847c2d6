//! Shape blend and linear blend skinning in plain Rust, batched over frames, with their analytic
//! backward passes: the fit's body model (burn autodiff stays on the decoder, where it pays).
//!
//! A posed point is `v_f,i = Σ_j w_ij A_f,j [p_i; 1]` with `A_f,j` the 3×4 skinning transform of
//! joint `j` at frame `f` (the capture's rigid transform folded in, see [`crate::body::fk_grad`])
//! and `p_i = p̄_i + S_i β` the shaped rest point. Only the (joint, weight) pairs a point has are
//! visited (one to four per vertex in the shipped model, 2.1 on average), so skinning costs ≈ 37
//! multiply-adds per point and frame, its backward ≈ 65 (the blended rotation again, the rest
//! point's gradient, and the transforms' outer products).
//!
//! The backward pass runs over fixed chunks of points (not per thread), and the chunks' sums are
//! added in chunk order, so that the gradient does not depend on the number of threads.

use rayon::prelude::*;

use crate::body::model::{BodyModel, NUM_BETAS, NUM_JOINTS, SkinWeights};

/// A 3×4 affine transform, row-major: each row is three rotation entries, then the translation.
pub type Affine = [f32; 12];

/// Points per chunk of the backward pass.
const CHUNK: usize = 512;

/// Rest positions linear in β: `p = p̄ + S β`.
#[derive(Debug, Clone, Default)]
pub struct ShapeBasis {
    template: Vec<[f32; 3]>,
    /// `[P, 3, NUM_BETAS]`, row-major.
    dirs: Vec<f32>,
}

impl ShapeBasis {
    /// The basis of the model's vertices `subset` (in that order), or of all of them.
    pub fn vertices(model: &BodyModel, subset: Option<&[usize]>) -> Self {
        let all: Vec<usize>;
        let idx = match subset {
            Some(s) => s,
            None => {
                all = (0..model.num_vertices()).collect();
                &all
            }
        };
        let stride = 3 * NUM_BETAS;
        Self {
            template: idx.iter().map(|&i| model.v_template[i]).collect(),
            dirs: idx
                .iter()
                .flat_map(|&i| {
                    model.shapedirs[i * stride..(i + 1) * stride]
                        .iter()
                        .copied()
                })
                .collect(),
        }
    }

    /// The basis of the model's 22 rest joints.
    pub fn joints(model: &BodyModel) -> Self {
        Self {
            template: model.j_template.clone(),
            dirs: model.j_shapedirs.clone(),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.template.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.template.is_empty()
    }

    /// Rest positions of shape `beta`.
    pub fn shape(&self, beta: &[f32; NUM_BETAS]) -> Vec<[f32; 3]> {
        self.template
            .iter()
            .zip(self.dirs.chunks_exact(3 * NUM_BETAS))
            .map(|(t, d)| {
                std::array::from_fn(|a| {
                    let row = &d[a * NUM_BETAS..(a + 1) * NUM_BETAS];
                    t[a] + row.iter().zip(beta).map(|(s, b)| s * b).sum::<f32>()
                })
            })
            .collect()
    }

    /// Adds `Σ_i S_iᵀ d_i` (the gradient with respect to β of `Σ_i d_i · p_i`) to `d_beta`.
    pub fn backward(&self, d: &[[f32; 3]], d_beta: &mut [f64; NUM_BETAS]) {
        let mut acc = [0.0f64; NUM_BETAS];
        for (di, s) in d.iter().zip(self.dirs.chunks_exact(3 * NUM_BETAS)) {
            for a in 0..3 {
                let g = di[a] as f64;
                if g == 0.0 {
                    continue;
                }
                for (k, x) in acc.iter_mut().enumerate() {
                    *x += g * s[a * NUM_BETAS + k] as f64;
                }
            }
        }
        for (x, a) in d_beta.iter_mut().zip(acc) {
            *x += a;
        }
    }
}

/// Sparse skin weights of a set of points: the (joint, weight) pairs of each point, zeros
/// dropped, in rows of their own length (the shipped model's vertices have 2.1 pairs on average
/// and at most four).
#[derive(Debug, Clone, Default)]
pub struct SkinTable {
    /// Row `i` is `start[i]..start[i + 1]` of `joint` and `weight`.
    start: Vec<u32>,
    joint: Vec<u8>,
    weight: Vec<f32>,
}

impl SkinTable {
    /// The table of rows of dense `[P, 22]` weights (zeros dropped).
    pub fn from_dense(dense: &[f32]) -> Self {
        let mut t = Self {
            start: vec![0],
            ..Self::default()
        };
        for row in dense.chunks_exact(NUM_JOINTS) {
            for (j, &w) in row.iter().enumerate() {
                if w != 0.0 {
                    t.joint.push(j as u8);
                    t.weight.push(w);
                }
            }
            t.start.push(t.joint.len() as u32);
        }
        t
    }

    /// The table of the model's vertices `subset` (in that order), or of all of them.
    pub fn vertices(weights: &SkinWeights, num_vertices: usize, subset: Option<&[usize]>) -> Self {
        let dense = weights.to_dense(num_vertices);
        match subset {
            None => Self::from_dense(&dense),
            Some(s) => Self::from_dense(
                &s.iter()
                    .flat_map(|&i| dense[i * NUM_JOINTS..(i + 1) * NUM_JOINTS].iter().copied())
                    .collect::<Vec<_>>(),
            ),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The (joint, weight) pairs of point `i`.
    #[inline]
    fn row(&self, i: usize) -> (&[u8], &[f32]) {
        let r = self.start[i] as usize..self.start[i + 1] as usize;
        (&self.joint[r.clone()], &self.weight[r])
    }

    /// The blended transform `Σ_j w_ij A_j` of point `i` over one frame's transforms.
    #[inline]
    fn blend(&self, i: usize, a: &[Affine]) -> Affine {
        let mut t = [0.0f32; 12];
        let (joints, weights) = self.row(i);
        for (&j, &w) in joints.iter().zip(weights) {
            let aj = &a[j as usize];
            for c in 0..12 {
                t[c] += w * aj[c];
            }
        }
        t
    }
}

/// A set of body points: rest positions linear in β and their skin weights.
#[derive(Debug, Clone, Default)]
pub struct BodyPoints {
    /// Rest positions.
    pub shape: ShapeBasis,
    /// Skin weights.
    pub skin: SkinTable,
    /// Unit outward normals of the template mesh at the points (area-weighted face normals).
    pub normals: Vec<[f32; 3]>,
}

impl BodyPoints {
    /// The model's vertices `subset` (in that order), or all of them.
    pub fn vertices(model: &BodyModel, subset: Option<&[usize]>) -> Self {
        let all = vertex_normals(&model.v_template, &model.faces);
        let normals = match subset {
            Some(s) => s.iter().map(|&i| all[i]).collect(),
            None => all,
        };
        Self {
            shape: ShapeBasis::vertices(model, subset),
            skin: SkinTable::vertices(&model.weights, model.num_vertices(), subset),
            normals,
        }
    }

    /// The normals at one frame: each rest normal turned by its point's blended transform
    /// (`transforms[frame]`, `[F, 22]`), unit length; empty when the points carry none.
    pub fn posed_normals(&self, transforms: &[Affine], frame: usize) -> Vec<[f32; 3]> {
        if self.normals.len() != self.len() {
            return Vec::new();
        }
        let a = &transforms[frame * NUM_JOINTS..(frame + 1) * NUM_JOINTS];
        self.normals
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let t = self.skin.blend(i, a);
                let m: [f32; 3] = std::array::from_fn(|r| {
                    t[4 * r] * n[0] + t[4 * r + 1] * n[1] + t[4 * r + 2] * n[2]
                });
                let l = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
                if l > 0.0 { m.map(|x| x / l) } else { *n }
            })
            .collect()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.shape.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.shape.is_empty()
    }
}

/// Area-weighted unit vertex normals of a mesh (zero for a vertex in no face).
pub fn vertex_normals(verts: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut acc = vec![[0.0f64; 3]; verts.len()];
    for f in faces {
        let [a, b, c] = f.map(|i| verts[i as usize].map(f64::from));
        let (u, v) = (
            [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
            [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
        );
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        for &i in f {
            for (x, y) in acc[i as usize].iter_mut().zip(n) {
                *x += y;
            }
        }
    }
    acc.iter()
        .map(|n| {
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if l > 0.0 {
                n.map(|x| (x / l) as f32)
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

#[inline]
fn apply(t: &Affine, p: &[f32; 3]) -> [f32; 3] {
    std::array::from_fn(|a| {
        t[4 * a] * p[0] + t[4 * a + 1] * p[1] + t[4 * a + 2] * p[2] + t[4 * a + 3]
    })
}

/// One frame's posed points into `out` (`[P]`), from that frame's transforms `a` (`[22]`).
#[inline]
pub fn skin_frame(rest: &[[f32; 3]], table: &SkinTable, a: &[Affine], out: &mut [[f32; 3]]) {
    debug_assert_eq!(table.len(), rest.len());
    for (i, (o, x)) in out.iter_mut().zip(rest).enumerate() {
        *o = apply(&table.blend(i, a), x);
    }
}

/// The backward pass of [`skin_frame`] over points `range`: from `grad` (the gradient with
/// respect to the posed points of `range`) adds the gradient with respect to the frame's
/// transforms to `d_a` (`[22]`) and the one with respect to the rest points of `range` to
/// `d_rest`.
#[inline]
pub fn skin_frame_backward(
    rest: &[[f32; 3]],
    table: &SkinTable,
    a: &[Affine],
    range: std::ops::Range<usize>,
    grad: &[[f32; 3]],
    d_a: &mut [Affine],
    d_rest: &mut [[f32; 3]],
) {
    for ((i, g), dr) in range.zip(grad).zip(d_rest.iter_mut()) {
        if *g == [0.0; 3] {
            continue;
        }
        // The blended rotation only: the translation column has no gradient to the rest point.
        let (joints, weights) = table.row(i);
        let mut t = [0.0f32; 9];
        for (&j, &w) in joints.iter().zip(weights) {
            let aj = &a[j as usize];
            for r in 0..3 {
                for c in 0..3 {
                    t[3 * r + c] += w * aj[4 * r + c];
                }
            }
        }
        for b in 0..3 {
            dr[b] += t[b] * g[0] + t[3 + b] * g[1] + t[6 + b] * g[2];
        }
        let x = rest[i];
        let gp: Affine = std::array::from_fn(|c| {
            let xb = if c % 4 == 3 { 1.0 } else { x[c % 4] };
            g[c / 4] * xb
        });
        for (&j, &w) in joints.iter().zip(weights) {
            let dj = &mut d_a[j as usize];
            for c in 0..12 {
                dj[c] += w * gp[c];
            }
        }
    }
}

/// Posed points `[frames.len(), P]` (frame-major) of rest points `rest` with skin `table`, at
/// the listed frames of `transforms` (`[F, 22]`, frame-major).
pub fn skin(
    rest: &[[f32; 3]],
    table: &SkinTable,
    transforms: &[Affine],
    frames: &[usize],
) -> Vec<[f32; 3]> {
    let p = rest.len();
    debug_assert_eq!(table.len(), p);
    let mut out = vec![[0.0f32; 3]; frames.len() * p];
    if p == 0 {
        return out;
    }
    out.par_chunks_mut(p)
        .zip(frames.par_iter())
        .for_each(|(row, &f)| {
            skin_frame(
                rest,
                table,
                &transforms[f * NUM_JOINTS..(f + 1) * NUM_JOINTS],
                row,
            )
        });
    out
}

/// The backward pass of [`skin`]: from `grad` (`[frames.len(), P]`, the gradient with respect to
/// the posed points) adds the gradient with respect to the transforms to `d_transforms`
/// (`[F, 22]`) and returns the one with respect to the rest points (`[P]`).
pub fn skin_backward(
    rest: &[[f32; 3]],
    table: &SkinTable,
    transforms: &[Affine],
    frames: &[usize],
    grad: &[[f32; 3]],
    d_transforms: &mut [Affine],
) -> Vec<[f32; 3]> {
    let p = rest.len();
    debug_assert_eq!(grad.len(), frames.len() * p);
    if p == 0 {
        return Vec::new();
    }
    let chunks: Vec<(Vec<Affine>, Vec<[f32; 3]>)> = (0..p.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let lo = c * CHUNK;
            let hi = (lo + CHUNK).min(p);
            let mut d_a = vec![[0.0f32; 12]; frames.len() * NUM_JOINTS];
            let mut d_rest = vec![[0.0f32; 3]; hi - lo];
            for (r, &f) in frames.iter().enumerate() {
                skin_frame_backward(
                    rest,
                    table,
                    &transforms[f * NUM_JOINTS..(f + 1) * NUM_JOINTS],
                    lo..hi,
                    &grad[r * p + lo..r * p + hi],
                    &mut d_a[r * NUM_JOINTS..(r + 1) * NUM_JOINTS],
                    &mut d_rest,
                );
            }
            (d_a, d_rest)
        })
        .collect();
    let mut d_rest = Vec::with_capacity(p);
    for (d_a, dr) in chunks {
        for (r, &f) in frames.iter().enumerate() {
            for j in 0..NUM_JOINTS {
                let src = &d_a[r * NUM_JOINTS + j];
                let dst = &mut d_transforms[f * NUM_JOINTS + j];
                for c in 0..12 {
                    dst[c] += src[c];
                }
            }
        }
        d_rest.extend(dr);
    }
    d_rest
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::fk_grad::{M3, Rigid, kinematics, skinning_transforms};
    use crate::body::model::Pose;
    use crate::math::Mat3;

    #[test]
    fn skinning_matches_the_body_model() {
        let model = BodyModel::shipped().unwrap();
        let beta = [0.4f32, -0.2, 0.1, 0.3, 0.0, -0.5, 0.2, 0.1];
        let mut pose = Pose::default();
        for (j, r) in pose.rotations.iter_mut().enumerate() {
            *r = *crate::math::na::Rotation3::from_euler_angles(
                0.1 * j as f32,
                -0.05 * j as f32,
                0.2,
            )
            .matrix();
        }
        pose.translation = crate::math::Vec3::new(0.3, -0.2, 0.9);
        let (want, _) = model.posed(&beta, &pose);
        let points = BodyPoints::vertices(&model, None);
        let joints = ShapeBasis::joints(&model);
        let rest_joints = joints.shape(&beta);
        let local: Vec<M3> = pose
            .rotations
            .iter()
            .map(|m: &Mat3| std::array::from_fn(|c| m[(c / 3, c % 3)]))
            .collect();
        let t = pose.translation;
        let kin = kinematics(&rest_joints, &local, &[[t.x, t.y, t.z]]);
        let a = skinning_transforms(&kin, &rest_joints, &Rigid::IDENTITY);
        let got = skin(&points.shape.shape(&beta), &points.skin, &a, &[0]);
        assert_eq!(got.len(), want.len());
        let worst = want
            .iter()
            .zip(&got)
            .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "largest difference {worst} m");
    }

    #[test]
    fn posed_normals_are_the_posed_mesh_normals() {
        // Posed normals (rest normals turned by the skinning) against the normals of the posed
        // mesh itself: close wherever the skinning is near rigid, outward everywhere.
        let model = BodyModel::shipped().unwrap();
        let mut pose = Pose::default();
        pose.rotations[0] = *crate::math::na::Rotation3::from_euler_angles(0.3, 0.0, 1.2).matrix();
        pose.rotations[4] = *crate::math::na::Rotation3::from_euler_angles(0.8, 0.0, 0.0).matrix();
        let (posed, _) = model.posed(&[0.0; 8], &pose);
        let want = vertex_normals(&posed, &model.faces);
        let points = BodyPoints::vertices(&model, None);
        let joints = ShapeBasis::joints(&model);
        let rest_joints = joints.shape(&[0.0; 8]);
        let local: Vec<M3> = pose
            .rotations
            .iter()
            .map(|m: &Mat3| std::array::from_fn(|c| m[(c / 3, c % 3)]))
            .collect();
        let kin = kinematics(&rest_joints, &local, &[[0.0; 3]]);
        let a = skinning_transforms(&kin, &rest_joints, &Rigid::IDENTITY);
        let got = points.posed_normals(&a, 0);
        assert_eq!(got.len(), want.len());
        let dots: Vec<f32> = got
            .iter()
            .zip(&want)
            .map(|(g, w)| g[0] * w[0] + g[1] * w[1] + g[2] * w[2])
            .collect();
        let mut sorted = dots.clone();
        sorted.sort_by(f32::total_cmp);
        let median = sorted[sorted.len() / 2];
        let p05 = sorted[sorted.len() / 20];
        assert!(median > 0.995, "median cosine {median}");
        assert!(p05 > 0.9, "5th percentile cosine {p05}");
        // Unit length, and a subset picks the same normals.
        assert!(
            got.iter()
                .all(|n| ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-4)
        );
        let sub = BodyPoints::vertices(&model, Some(&[5, 700, 3000]));
        let gs = sub.posed_normals(&a, 0);
        for (k, i) in [5usize, 700, 3000].into_iter().enumerate() {
            assert!((0..3).all(|c| (gs[k][c] - got[i][c]).abs() < 1e-6));
        }
    }
}
