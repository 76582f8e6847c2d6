//! χ → body pose in plain Rust with its analytic backward pass (the fit's path from the decoder's
//! output to the body model): per slot, each of the 20 joints' 6D vector (plus the identity)
//! becomes a rotation by Gram–Schmidt (columns `b1 = a1/|a1|`, `b2` = `a2` without its `b1`
//! part, normalised, `b3 = b1 × b2`, as [`crate::body::rotation::matrices_from_6d`]); the toe
//! joints are the identity; the root translation is scaled back by [`TRANSLATION_SCALE_M`].

use crate::body::fk_grad::M3;
use crate::body::model::NUM_JOINTS;
use crate::math::{cross3 as cross, dot3 as dot};
use crate::motion::chi::{CHI_DIM, CHI_JOINTS, TRANSLATION_SCALE_M};

/// The small constant under the norms' square roots (as the tensor version).
const EPS: f32 = 1e-12;
const IDENTITY: M3 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

/// The Gram–Schmidt intermediates of one 6D vector.
struct Frame {
    a2: [f32; 3],
    n1: f32,
    n2: f32,
    b1: [f32; 3],
    b2: [f32; 3],
    b3: [f32; 3],
}

fn frame(six: &[f32]) -> Frame {
    let a1 = [six[0] + 1.0, six[1], six[2]];
    let a2 = [six[3], six[4] + 1.0, six[5]];
    let n1 = (dot(&a1, &a1) + EPS).sqrt();
    let b1 = a1.map(|x| x / n1);
    let d = dot(&b1, &a2);
    let u: [f32; 3] = std::array::from_fn(|k| a2[k] - b1[k] * d);
    let n2 = (dot(&u, &u) + EPS).sqrt();
    let b2 = u.map(|x| x / n2);
    let b3 = cross(&b1, &b2);
    Frame {
        a2,
        n1,
        n2,
        b1,
        b2,
        b3,
    }
}

/// Local rotations `[F, 22]` (row-major, columns b1, b2, b3) and root translations `[F]` of
/// χ (`[F, 124]`, slot-major).
pub fn pose_from_chi(chi: &[f32]) -> (Vec<M3>, Vec<[f32; 3]>) {
    let frames = chi.len() / CHI_DIM;
    let mut local = vec![IDENTITY; frames * NUM_JOINTS];
    let mut translation = Vec::with_capacity(frames);
    for (f, row) in chi.chunks_exact(CHI_DIM).enumerate() {
        for (i, &j) in CHI_JOINTS.iter().enumerate() {
            let fr = frame(&row[6 * i..6 * i + 6]);
            local[f * NUM_JOINTS + j] = std::array::from_fn(|c| {
                let (r, col) = (c / 3, c % 3);
                [fr.b1, fr.b2, fr.b3][col][r]
            });
        }
        translation.push(std::array::from_fn(|d| {
            row[120 + d] * TRANSLATION_SCALE_M[d]
        }));
    }
    (local, translation)
}

/// The backward pass of [`pose_from_chi`]: the gradient with respect to χ (`[F, 124]`; zero on
/// the time channel) from those with respect to the local rotations and translations.
pub fn pose_from_chi_backward(chi: &[f32], d_local: &[M3], d_translation: &[[f32; 3]]) -> Vec<f32> {
    let mut out = vec![0.0f32; chi.len()];
    for (f, (row, d_row)) in chi
        .chunks_exact(CHI_DIM)
        .zip(out.chunks_exact_mut(CHI_DIM))
        .enumerate()
    {
        for (i, &j) in CHI_JOINTS.iter().enumerate() {
            let fr = frame(&row[6 * i..6 * i + 6]);
            let dr = &d_local[f * NUM_JOINTS + j];
            let col = |c: usize| [dr[c], dr[3 + c], dr[6 + c]];
            let (mut db1, mut db2, db3) = (col(0), col(1), col(2));
            // b3 = b1 × b2.
            let t1 = cross(&fr.b2, &db3);
            let t2 = cross(&db3, &fr.b1);
            for k in 0..3 {
                db1[k] += t1[k];
                db2[k] += t2[k];
            }
            // b2 = u / n2.
            let p2 = dot(&fr.b2, &db2);
            let du: [f32; 3] = std::array::from_fn(|k| (db2[k] - fr.b2[k] * p2) / fr.n2);
            // u = a2 − b1 (b1 · a2).
            let d = dot(&fr.b1, &fr.a2);
            let bu = dot(&fr.b1, &du);
            let da2: [f32; 3] = std::array::from_fn(|k| du[k] - fr.b1[k] * bu);
            for k in 0..3 {
                db1[k] -= d * du[k] + bu * fr.a2[k];
            }
            // b1 = a1 / n1.
            let p1 = dot(&fr.b1, &db1);
            let da1: [f32; 3] = std::array::from_fn(|k| (db1[k] - fr.b1[k] * p1) / fr.n1);
            d_row[6 * i..6 * i + 3].copy_from_slice(&da1);
            d_row[6 * i + 3..6 * i + 6].copy_from_slice(&da2);
        }
        for d in 0..3 {
            d_row[120 + d] = d_translation[f][d] * TRANSLATION_SCALE_M[d];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Tensor, TensorData};
    use rand::{Rng, SeedableRng};

    fn random_chi(frames: usize, seed: u64) -> Vec<f32> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..frames * CHI_DIM)
            .map(|_| rng.random_range(-0.6..0.6))
            .collect()
    }

    #[test]
    fn pose_matches_the_tensor_version() {
        let chi = random_chi(3, 1);
        let (local, tr) = pose_from_chi(&chi);
        let device = crate::backend::device();
        let t = Tensor::<3>::from_data(TensorData::new(chi.clone(), [1, 3, CHI_DIM]), &device);
        let (rot, trt) = crate::decoder::train::chi_to_pose(t);
        let want_r = rot.into_data().try_to_vec::<f32>().unwrap();
        let want_t = trt.into_data().try_to_vec::<f32>().unwrap();
        for (a, b) in local.concat().iter().zip(&want_r) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        for (a, b) in tr.concat().iter().zip(&want_t) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn backward_matches_finite_differences() {
        let chi = random_chi(2, 2);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let cr: Vec<M3> = (0..2 * NUM_JOINTS)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
            .collect();
        let ct: Vec<[f32; 3]> = (0..2)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
            .collect();
        let loss = |c: &[f32]| -> f64 {
            let (l, t) = pose_from_chi(c);
            let a: f64 = l
                .iter()
                .zip(&cr)
                .map(|(x, y)| (0..9).map(|k| x[k] as f64 * y[k] as f64).sum::<f64>())
                .sum();
            a + t
                .iter()
                .zip(&ct)
                .map(|(x, y)| (0..3).map(|k| x[k] as f64 * y[k] as f64).sum::<f64>())
                .sum::<f64>()
        };
        let g = pose_from_chi_backward(&chi, &cr, &ct);
        let h = 1e-3f32;
        for i in [
            0usize,
            4,
            5,
            13,
            60,
            119,
            121,
            CHI_DIM + 7,
            CHI_DIM + 122,
            123,
        ] {
            let mut p = chi.clone();
            p[i] += h;
            let lp = loss(&p);
            p[i] -= 2.0 * h;
            let lm = loss(&p);
            let fd = (lp - lm) / (2.0 * h as f64);
            assert!(
                (fd - g[i] as f64).abs() <= 1e-2 * fd.abs().max(1.0),
                "χ[{i}]: analytic {} vs finite differences {fd}",
                g[i]
            );
        }
    }
}
