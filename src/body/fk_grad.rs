//! Forward kinematics in plain Rust, batched over frames, and the skinning transforms with a rigid
//! transform of the whole body folded in, with the analytic backward pass of both:
//!
//! ```text
//! G_0 = L_0,  t_0 = J_0 + τ;   G_j = G_p L_j,  t_j = t_p + G_p (J_j − J_p)
//! A_j = [R G_j | R (t_j − G_j J_j) + T]
//! ```
//!
//! with `L_j` the local rotations, `τ` the root translation, `J` the rest joints and `(R, T)` the
//! rigid transform (the fit's capture_from_canonical). The backward pass takes the gradient with
//! respect to the `A_j` (from [`crate::body::skin_grad::skin_backward`]) back to `L`, `τ`, `J`,
//! `R` and `T`.

use crate::body::model::{NUM_JOINTS, PARENTS};
use crate::body::skin_grad::Affine;
use crate::math::sub3 as sub;

/// A row-major 3×3 matrix.
pub type M3 = [f32; 9];

#[inline]
fn mul(a: &M3, b: &M3) -> M3 {
    std::array::from_fn(|c| {
        let (r, k) = (c / 3, c % 3);
        a[3 * r] * b[k] + a[3 * r + 1] * b[3 + k] + a[3 * r + 2] * b[6 + k]
    })
}

/// `a bᵀ`.
#[inline]
fn mul_t(a: &M3, b: &M3) -> M3 {
    std::array::from_fn(|c| {
        let (r, k) = (c / 3, c % 3);
        a[3 * r] * b[3 * k] + a[3 * r + 1] * b[3 * k + 1] + a[3 * r + 2] * b[3 * k + 2]
    })
}

/// `aᵀ b`.
#[inline]
fn t_mul(a: &M3, b: &M3) -> M3 {
    std::array::from_fn(|c| {
        let (r, k) = (c / 3, c % 3);
        a[r] * b[k] + a[3 + r] * b[3 + k] + a[6 + r] * b[6 + k]
    })
}

#[inline]
fn mv(a: &M3, v: &[f32; 3]) -> [f32; 3] {
    std::array::from_fn(|r| a[3 * r] * v[0] + a[3 * r + 1] * v[1] + a[3 * r + 2] * v[2])
}

/// `aᵀ v`.
#[inline]
fn t_mv(a: &M3, v: &[f32; 3]) -> [f32; 3] {
    std::array::from_fn(|r| a[r] * v[0] + a[3 + r] * v[1] + a[6 + r] * v[2])
}

#[inline]
fn add_to(a: &mut [f32; 3], b: &[f32; 3]) {
    for k in 0..3 {
        a[k] += b[k];
    }
}

#[inline]
fn add_to9(a: &mut M3, b: &M3) {
    for k in 0..9 {
        a[k] += b[k];
    }
}

/// `a += u vᵀ`.
#[inline]
fn add_outer(a: &mut M3, u: &[f32; 3], v: &[f32; 3]) {
    for r in 0..3 {
        for k in 0..3 {
            a[3 * r + k] += u[r] * v[k];
        }
    }
}

/// A posed skeleton per frame.
#[derive(Debug, Clone)]
pub struct Kinematics {
    /// World rotations `G`, `[F, 22]`.
    pub world: Vec<M3>,
    /// Posed joint positions `t` (before the rigid transform), `[F, 22]`.
    pub joints: Vec<[f32; 3]>,
}

/// Forward kinematics of `local` (`[F, 22]` local rotations) and `translation` (`[F]`) on the
/// rest joints.
pub fn kinematics(rest_joints: &[[f32; 3]], local: &[M3], translation: &[[f32; 3]]) -> Kinematics {
    let frames = translation.len();
    debug_assert_eq!(local.len(), frames * NUM_JOINTS);
    let mut world = vec![[0.0f32; 9]; frames * NUM_JOINTS];
    let mut joints = vec![[0.0f32; 3]; frames * NUM_JOINTS];
    for f in 0..frames {
        let o = f * NUM_JOINTS;
        for (j, parent) in PARENTS.iter().enumerate() {
            match *parent {
                None => {
                    world[o + j] = local[o + j];
                    let mut t = rest_joints[j];
                    add_to(&mut t, &translation[f]);
                    joints[o + j] = t;
                }
                Some(p) => {
                    world[o + j] = mul(&world[o + p], &local[o + j]);
                    let mut t = mv(&world[o + p], &sub(&rest_joints[j], &rest_joints[p]));
                    add_to(&mut t, &joints[o + p]);
                    joints[o + j] = t;
                }
            }
        }
    }
    Kinematics { world, joints }
}

/// A rigid transform `x ↦ R x + T`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Rotation, row-major.
    pub rotation: M3,
    /// Translation.
    pub translation: [f32; 3],
}

impl Rigid {
    /// The identity.
    pub const IDENTITY: Rigid = Rigid {
        rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        translation: [0.0; 3],
    };
}

/// The skinning transforms `A_j = [R G_j | R (t_j − G_j J_j) + T]`, `[F, 22]`.
pub fn skinning_transforms(
    kin: &Kinematics,
    rest_joints: &[[f32; 3]],
    rigid: &Rigid,
) -> Vec<Affine> {
    let r = &rigid.rotation;
    kin.world
        .iter()
        .zip(&kin.joints)
        .enumerate()
        .map(|(i, (g, t))| {
            let rg = mul(r, g);
            let o = sub(t, &mv(g, &rest_joints[i % NUM_JOINTS]));
            let mut ot = mv(r, &o);
            add_to(&mut ot, &rigid.translation);
            [
                rg[0], rg[1], rg[2], ot[0], rg[3], rg[4], rg[5], ot[1], rg[6], rg[7], rg[8], ot[2],
            ]
        })
        .collect()
}

/// Gradients of the kinematics' inputs.
#[derive(Debug, Clone)]
pub struct KinematicsGrad {
    /// With respect to the local rotations, `[F, 22]`.
    pub local: Vec<M3>,
    /// With respect to the root translations, `[F]`.
    pub translation: Vec<[f32; 3]>,
    /// With respect to the rest joints, `[22]`.
    pub rest_joints: Vec<[f32; 3]>,
    /// With respect to the rigid rotation.
    pub rotation: M3,
    /// With respect to the rigid translation.
    pub rigid_translation: [f32; 3],
}

/// The backward pass of [`kinematics`] followed by [`skinning_transforms`], from the gradient
/// `d_transforms` (`[F, 22]`) with respect to the transforms.
pub fn kinematics_backward(
    kin: &Kinematics,
    rest_joints: &[[f32; 3]],
    local: &[M3],
    rigid: &Rigid,
    d_transforms: &[Affine],
) -> KinematicsGrad {
    let frames = kin.joints.len() / NUM_JOINTS;
    let r = &rigid.rotation;
    let mut out = KinematicsGrad {
        local: vec![[0.0; 9]; frames * NUM_JOINTS],
        translation: vec![[0.0; 3]; frames],
        rest_joints: vec![[0.0; 3]; NUM_JOINTS],
        rotation: [0.0; 9],
        rigid_translation: [0.0; 3],
    };
    // Rest-joint sums in f64 over the frames (many small terms).
    let mut d_rest = [[0.0f64; 3]; NUM_JOINTS];
    let mut d_rot = [0.0f64; 9];
    for f in 0..frames {
        let o = f * NUM_JOINTS;
        let mut d_g = [[0.0f32; 9]; NUM_JOINTS];
        let mut d_t = [[0.0f32; 3]; NUM_JOINTS];
        let mut d_j = [[0.0f32; 3]; NUM_JOINTS];
        let mut d_r = [0.0f32; 9];
        for j in 0..NUM_JOINTS {
            let da = &d_transforms[o + j];
            let dar: M3 = [
                da[0], da[1], da[2], da[4], da[5], da[6], da[8], da[9], da[10],
            ];
            let dat = [da[3], da[7], da[11]];
            let g = &kin.world[o + j];
            let jj = &rest_joints[j];
            let off = sub(&kin.joints[o + j], &mv(g, jj));
            // A_rot = R G, A_t = R off + T.
            add_to9(&mut d_r, &mul_t(&dar, g));
            add_outer(&mut d_r, &dat, &off);
            add_to(&mut out.rigid_translation, &dat);
            let d_off = t_mv(r, &dat);
            d_g[j] = t_mul(r, &dar);
            // off = t − G J.
            add_outer(&mut d_g[j], &d_off.map(|x| -x), jj);
            d_t[j] = d_off;
            let back = t_mv(g, &d_off);
            d_j[j] = back.map(|x| -x);
        }
        for j in (0..NUM_JOINTS).rev() {
            match PARENTS[j] {
                None => {
                    out.local[o + j] = d_g[j];
                    out.translation[f] = d_t[j];
                    let dt = d_t[j];
                    add_to(&mut d_j[j], &dt);
                }
                Some(p) => {
                    let gp = kin.world[o + p];
                    out.local[o + j] = t_mul(&gp, &d_g[j]);
                    let dgj = d_g[j];
                    let dtj = d_t[j];
                    add_to9(&mut d_g[p], &mul_t(&dgj, &local[o + j]));
                    add_outer(&mut d_g[p], &dtj, &sub(&rest_joints[j], &rest_joints[p]));
                    add_to(&mut d_t[p], &dtj);
                    let back = t_mv(&gp, &dtj);
                    add_to(&mut d_j[j], &back);
                    add_to(&mut d_j[p], &back.map(|x| -x));
                }
            }
        }
        for j in 0..NUM_JOINTS {
            for a in 0..3 {
                d_rest[j][a] += d_j[j][a] as f64;
            }
        }
        for k in 0..9 {
            d_rot[k] += d_r[k] as f64;
        }
    }
    out.rest_joints = d_rest.iter().map(|v| v.map(|x| x as f32)).collect();
    out.rotation = d_rot.map(|x| x as f32);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::skin_grad::{SkinTable, skin, skin_backward};
    use rand::{Rng, SeedableRng};

    fn rotation(rng: &mut impl Rng) -> M3 {
        let axis = crate::math::Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let angle: f32 = rng.random_range(-1.0..1.0);
        let m = crate::math::na::Rotation3::from_scaled_axis(axis.normalize() * angle);
        let m = m.matrix();
        std::array::from_fn(|c| m[(c / 3, c % 3)])
    }

    /// A scalar loss `Σ c · skin(...)` and its gradient, against central differences in f64
    /// terms of the inputs (f32 arithmetic, so a loose relative tolerance).
    #[test]
    fn skinning_and_kinematics_gradients_match_finite_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let frames = 3;
        let pts = 40;
        let rest_joints: Vec<[f32; 3]> = (0..NUM_JOINTS)
            .map(|_| std::array::from_fn(|_| rng.random_range(-0.5..0.5)))
            .collect();
        let rest: Vec<[f32; 3]> = (0..pts)
            .map(|_| std::array::from_fn(|_| rng.random_range(-0.8..0.8)))
            .collect();
        let dense: Vec<f32> = (0..pts)
            .flat_map(|_| {
                let mut w = [0.0f32; NUM_JOINTS];
                for _ in 0..3 {
                    w[rng.random_range(0..NUM_JOINTS)] += rng.random_range(0.1..1.0);
                }
                let s: f32 = w.iter().sum();
                w.map(|x| x / s)
            })
            .collect();
        let table = SkinTable::from_dense(&dense);
        let local: Vec<M3> = (0..frames * NUM_JOINTS)
            .map(|_| rotation(&mut rng))
            .collect();
        let transl: Vec<[f32; 3]> = (0..frames)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
            .collect();
        let rigid = Rigid {
            rotation: rotation(&mut rng),
            translation: [0.3, -0.1, 0.7],
        };
        let coef: Vec<[f32; 3]> = (0..frames * pts)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
            .collect();
        let all: Vec<usize> = (0..frames).collect();
        let loss =
            |rest: &[[f32; 3]], rj: &[[f32; 3]], local: &[M3], tr: &[[f32; 3]], rg: &Rigid| {
                let kin = kinematics(rj, local, tr);
                let a = skinning_transforms(&kin, rj, rg);
                let v = skin(rest, &table, &a, &all);
                v.iter()
                    .zip(&coef)
                    .map(|(x, c)| (0..3).map(|k| x[k] as f64 * c[k] as f64).sum::<f64>())
                    .sum::<f64>()
            };
        let kin = kinematics(&rest_joints, &local, &transl);
        let a = skinning_transforms(&kin, &rest_joints, &rigid);
        let mut d_a = vec![[0.0f32; 12]; frames * NUM_JOINTS];
        let d_rest = skin_backward(&rest, &table, &a, &all, &coef, &mut d_a);
        let g = kinematics_backward(&kin, &rest_joints, &local, &rigid, &d_a);
        let h = 1e-3f32;
        let check = |name: &str, analytic: f64, plus: f64, minus: f64| {
            let fd = (plus - minus) / (2.0 * h as f64);
            let tol = 2e-2 * fd.abs().max(analytic.abs()) + 2e-3;
            assert!(
                (analytic - fd).abs() <= tol,
                "{name}: analytic {analytic} vs finite differences {fd}"
            );
        };
        for (i, a) in [(3usize, 0usize), (17, 2), (39, 1)] {
            let mut p = rest.clone();
            p[i][a] += h;
            let lp = loss(&p, &rest_joints, &local, &transl, &rigid);
            p[i][a] -= 2.0 * h;
            let lm = loss(&p, &rest_joints, &local, &transl, &rigid);
            check("rest point", d_rest[i][a] as f64, lp, lm);
        }
        for (j, a) in [(0usize, 1usize), (4, 0), (12, 2), (20, 1)] {
            let mut p = rest_joints.clone();
            p[j][a] += h;
            let lp = loss(&rest, &p, &local, &transl, &rigid);
            p[j][a] -= 2.0 * h;
            let lm = loss(&rest, &p, &local, &transl, &rigid);
            check("rest joint", g.rest_joints[j][a] as f64, lp, lm);
        }
        // Local rotations as free matrices (the gradient is with respect to every entry).
        for (i, c) in [
            (0usize, 4usize),
            (NUM_JOINTS + 1, 0),
            (2 * NUM_JOINTS + 9, 7),
            (18, 5),
        ] {
            let mut p = local.clone();
            p[i][c] += h;
            let lp = loss(&rest, &rest_joints, &p, &transl, &rigid);
            p[i][c] -= 2.0 * h;
            let lm = loss(&rest, &rest_joints, &p, &transl, &rigid);
            check("local rotation", g.local[i][c] as f64, lp, lm);
        }
        for (f, a) in [(0usize, 0usize), (2, 2)] {
            let mut p = transl.clone();
            p[f][a] += h;
            let lp = loss(&rest, &rest_joints, &local, &p, &rigid);
            p[f][a] -= 2.0 * h;
            let lm = loss(&rest, &rest_joints, &local, &p, &rigid);
            check("root translation", g.translation[f][a] as f64, lp, lm);
        }
        for c in [0usize, 5, 7] {
            let mut p = rigid;
            p.rotation[c] += h;
            let lp = loss(&rest, &rest_joints, &local, &transl, &p);
            p.rotation[c] -= 2.0 * h;
            let lm = loss(&rest, &rest_joints, &local, &transl, &p);
            check("rigid rotation", g.rotation[c] as f64, lp, lm);
        }
        let mut p = rigid;
        p.translation[1] += h;
        let lp = loss(&rest, &rest_joints, &local, &transl, &p);
        p.translation[1] -= 2.0 * h;
        let lm = loss(&rest, &rest_joints, &local, &transl, &p);
        check("rigid translation", g.rigid_translation[1] as f64, lp, lm);
    }
}
