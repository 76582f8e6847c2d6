//! Numeric types shared by every stage.
//!
//! Geometry is stored in `f32` (metres, seconds, radians); rigid transforms between frames are
//! nalgebra isometries named `<to>_from_<from>` at their use sites.

pub use nalgebra as na;

/// The scalar used for geometry.
pub type Real = f32;
/// A point in some frame (metres).
pub type Point3 = na::Point3<Real>;
/// A vector in some frame.
pub type Vec3 = na::Vector3<Real>;
/// A rigid transform (rotation + translation in metres).
pub type Iso3 = na::Isometry3<Real>;
/// A 3x3 matrix.
pub type Mat3 = na::Matrix3<Real>;

/// Builds an isometry from a rotation matrix (assumed orthonormal) and a translation.
pub fn iso_from_parts(rotation: &Mat3, translation: &Vec3) -> Iso3 {
    let rot = na::Rotation3::from_matrix_unchecked(*rotation);
    Iso3::from_parts(
        na::Translation3::from(*translation),
        na::UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// Median of a slice (sorted copy); `None` when empty or when it holds NaN.
pub fn median(values: &[f64]) -> Option<f64> {
    quantile(values, 0.5)
}

/// Linear-interpolated quantile `q` in [0, 1] of a slice; `None` when empty or when it holds NaN.
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() || values.iter().any(|v| v.is_nan()) {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let frac = pos - lo as f64;
    Some(sorted[lo] * (1.0 - frac) + sorted[hi] * frac)
}

/// `a − b` of plain 3-arrays.
#[inline]
pub fn sub3(a: &[f32; 3], b: &[f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a · b` of plain 3-arrays.
#[inline]
pub fn dot3(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a × b` of plain 3-arrays.
#[inline]
pub fn cross3(a: &[f32; 3], b: &[f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate() {
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(median(&v), Some(2.5));
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 1.0), Some(4.0));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[1.0, f64::NAN]), None);
    }
}
