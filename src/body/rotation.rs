//! Rotation representations in one place: 6D (Zhou et al. 2019: the first two columns of the
//! matrix), 3x3 matrices and axis-angle vectors (radians), on nalgebra values and on burn tensors.

use burn::tensor::Tensor;

use crate::math::{Mat3, Vec3, na};

/// The 6D representation of a rotation: its first two columns `[r00, r10, r20, r01, r11, r21]`.
pub fn matrix_to_6d(r: &Mat3) -> [f32; 6] {
    [
        r[(0, 0)],
        r[(1, 0)],
        r[(2, 0)],
        r[(0, 1)],
        r[(1, 1)],
        r[(2, 1)],
    ]
}

/// The rotation of a 6D vector by Gram–Schmidt (any non-degenerate input gives a rotation).
pub fn matrix_from_6d(x: &[f32; 6]) -> Mat3 {
    let a1 = Vec3::new(x[0], x[1], x[2]);
    let a2 = Vec3::new(x[3], x[4], x[5]);
    let b1 = a1.normalize();
    let b2 = (a2 - b1 * b1.dot(&a2)).normalize();
    let b3 = b1.cross(&b2);
    Mat3::from_columns(&[b1, b2, b3])
}

/// The rotation of an axis-angle vector (direction = axis, norm = angle in radians).
pub fn matrix_from_axis_angle(v: &Vec3) -> Mat3 {
    *na::Rotation3::new(*v).matrix()
}

/// The axis-angle vector of a rotation matrix (angle in [0, π]).
pub fn axis_angle_from_matrix(r: &Mat3) -> Vec3 {
    na::Rotation3::from_matrix(r).scaled_axis()
}

/// Minimal rotation taking unit vector `a` to unit vector `b` (identity for parallel vectors, half
/// a turn about a perpendicular axis for opposite ones; never NaN for unit inputs).
pub fn rotation_between(a: Vec3, b: Vec3) -> Mat3 {
    let axis = a.cross(&b);
    let sin = axis.norm();
    let cos = a.dot(&b);
    if sin < 1e-7 {
        if cos > 0.0 {
            return Mat3::identity();
        }
        // Opposite vectors: half a turn about any perpendicular axis.
        let p = if a.x.abs() < 0.9 {
            Vec3::x()
        } else {
            Vec3::y()
        };
        let axis = na::Unit::new_normalize(a.cross(&p));
        return *na::Rotation3::from_axis_angle(&axis, std::f32::consts::PI).matrix();
    }
    let axis = na::Unit::new_unchecked(axis / sin);
    *na::Rotation3::from_axis_angle(&axis, sin.atan2(cos)).matrix()
}

/// 6D → rotation matrices on tensors.
///
/// # Shapes
/// `x`: `[N, 6]` → `[N, 3, 3]` (columns b1, b2, b3).
pub fn matrices_from_6d(x: Tensor<2>) -> Tensor<3> {
    let [n, _] = x.dims();
    let a1 = x.clone().narrow(1, 0, 3);
    let a2 = x.narrow(1, 3, 3);
    let b1 = normalize_rows(a1);
    let dot = (b1.clone() * a2.clone()).sum_dim(1);
    let b2 = normalize_rows(a2 - b1.clone() * dot);
    let b3 = cross_rows(b1.clone(), b2.clone());
    // Stack as columns: [N, 3 (row), 3 (column)].
    Tensor::stack::<3>(vec![b1, b2, b3], 2).reshape([n, 3, 3])
}

/// Row-wise unit vectors.
///
/// # Shapes
/// `[N, 3]` → `[N, 3]`.
pub fn normalize_rows(x: Tensor<2>) -> Tensor<2> {
    let norm = (x.clone() * x.clone()).sum_dim(1).add_scalar(1e-12).sqrt();
    x / norm
}

/// Row-wise cross products.
///
/// # Shapes
/// `[N, 3] × [N, 3]` → `[N, 3]`.
pub fn cross_rows(a: Tensor<2>, b: Tensor<2>) -> Tensor<2> {
    let c = |t: &Tensor<2>, i: usize| t.clone().narrow(1, i, 1);
    let x = c(&a, 1) * c(&b, 2) - c(&a, 2) * c(&b, 1);
    let y = c(&a, 2) * c(&b, 0) - c(&a, 0) * c(&b, 2);
    let z = c(&a, 0) * c(&b, 1) - c(&a, 1) * c(&b, 0);
    Tensor::cat(vec![x, y, z], 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    #[test]
    fn six_d_round_trips() {
        for v in [
            Vec3::new(0.3, -0.2, 0.9),
            Vec3::new(0.0, 0.0, 3.0),
            Vec3::new(-2.0, 0.5, 0.1),
            Vec3::zeros(),
        ] {
            let r = matrix_from_axis_angle(&v);
            let back = matrix_from_6d(&matrix_to_6d(&r));
            assert!((back - r).abs().max() < 1e-6, "{v:?}");
            let aa = axis_angle_from_matrix(&r);
            assert!((matrix_from_axis_angle(&aa) - r).abs().max() < 1e-5);
            assert!((r.transpose() * r - Mat3::identity()).abs().max() < 1e-6);
        }
        assert_eq!(
            matrix_to_6d(&Mat3::identity()),
            [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        );
    }

    #[test]
    fn tensor_6d_matches_nalgebra() {
        let device = crate::backend::device();
        let xs: Vec<[f32; 6]> = vec![
            [1.0, 0.2, -0.3, 0.1, 0.9, 0.4],
            [0.0, 2.0, 0.0, -1.0, 0.5, 0.0],
        ];
        let flat: Vec<f32> = xs.iter().flatten().copied().collect();
        let t = Tensor::<2>::from_data(TensorData::new(flat, [2, 6]), &device);
        let m = matrices_from_6d(t).into_data().try_to_vec::<f32>().unwrap();
        for (i, x) in xs.iter().enumerate() {
            let r = matrix_from_6d(x);
            for a in 0..3 {
                for b in 0..3 {
                    assert!((m[i * 9 + a * 3 + b] - r[(a, b)]).abs() < 1e-5);
                }
            }
        }
    }
}
