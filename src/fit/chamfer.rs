//! The Chamfer term, defined once and used everywhere (fit, reports, evaluation):
//!
//! ```text
//! CD(S, V) = 1/|S| Σ_{s∈S} ρ(min_{v∈V} ‖s − v‖²)  +  1/|V| Σ_{v∈V} ρ(min_{s∈S} ‖v − s‖²)
//! ```
//!
//! between the scan points S and the model vertices V of one time slot: both directions, squared
//! distances, means (so both directions weigh the same whatever the point counts). ρ(x) = x for
//! the plain Chamfer; the robust variant is Geman–McClure, ρ(x) = c²x / (c² + x) with c = 5 cm, so
//! that outliers, clutter and holes in the scan pull with a bounded force (graduated: the first
//! rounds of the early fit stages use a wider c, up to 30 cm, so that a far start still feels the
//! whole scan). The fit's data term
//! is the mean of CD over the slots that have a scan, with the scan-to-model distance measured
//! along the model's normal at the paired vertex when the pairs carry normals (point-to-plane: the
//! fit's stages use every 4th or 8th vertex, and a point-to-vertex pull draws each vertex toward
//! the middle of its patch of scan points, inside a curved limb). Reports quote the plain,
//! unsquared point-to-point variant in mm: the mean over both directions of the nearest-neighbour
//! distance.
//!
//! Nearest neighbours come from kiddo k-d trees: the scan trees are built once, the model trees are
//! rebuilt when the correspondences are refreshed; between refreshes the pairs are kept and only
//! their distances change (correspondence reuse).

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// A scan of one slot with its k-d tree.
pub struct ScanSlot {
    /// Points (m).
    pub points: Vec<[f32; 3]>,
    tree: ImmutableKdTree<f32, 3>,
}

impl std::fmt::Debug for ScanSlot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ScanSlot({} points)", self.points.len())
    }
}

impl ScanSlot {
    /// Builds the tree.
    ///
    /// # Panics
    /// Never for a non-empty, finite set of points (callers filter empty scans).
    pub fn new(points: Vec<[f32; 3]>) -> Self {
        let tree = ImmutableKdTree::new_from_slice(&points).unwrap_or_else(|_| {
            ImmutableKdTree::new_from_slice(&[[0.0f32; 3]]).unwrap_or_else(|_| unreachable!())
        });
        Self { points, tree }
    }

    /// Nearest scan point to `p`: (index, squared distance).
    pub fn nearest(&self, p: &[f32; 3]) -> (usize, f32) {
        let r = self
            .tree
            .query(p)
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute();
        (r.item as usize, r.distance)
    }

    /// Distance from `p` to the nearest point (m).
    pub fn distance(&self, p: &[f32; 3]) -> f32 {
        self.nearest(p).1.sqrt()
    }
}

/// Robust kernel: value and derivative with respect to the squared distance.
pub fn rho(x: f32, robust_m: Option<f32>) -> (f32, f32) {
    match robust_m {
        None => (x, 1.0),
        Some(c) => {
            let c2 = c * c;
            let q = c2 / (c2 + x);
            (q * x, q * q)
        }
    }
}

/// Kept nearest-neighbour pairs of one slot.
#[derive(Debug, Clone, Default)]
pub struct Pairs {
    /// For each scan point, its nearest model vertex.
    pub scan_to_model: Vec<u32>,
    /// For each model vertex, its nearest scan point.
    pub model_to_scan: Vec<u32>,
    /// The model's unit normals at the vertices when the pairs were found: with them a pair's
    /// distance is measured along the vertex's normal (point-to-plane); empty: point-to-point.
    pub normals: Vec<[f32; 3]>,
}

/// Finds the nearest-neighbour pairs (rebuilding the model tree).
pub fn pairs(scan: &ScanSlot, verts: &[[f32; 3]]) -> Pairs {
    let tree = match ImmutableKdTree::new_from_slice(verts) {
        Ok(t) => t,
        Err(_) => return Pairs::default(),
    };
    let scan_to_model = scan
        .points
        .iter()
        .map(|p| {
            tree.query(p)
                .nearest_one::<SquaredEuclidean<f32>>()
                .execute()
                .item
        })
        .collect();
    let model_to_scan = verts.iter().map(|v| scan.nearest(v).0 as u32).collect();
    Pairs {
        scan_to_model,
        model_to_scan,
        normals: Vec::new(),
    }
}

/// CD of one slot for given pairs, with its gradient with respect to the model vertices.
pub fn chamfer_with_pairs(
    scan: &ScanSlot,
    verts: &[[f32; 3]],
    p: &Pairs,
    robust_m: Option<f32>,
) -> (f64, Vec<[f32; 3]>) {
    let mut grad = vec![[0.0f32; 3]; verts.len()];
    if p.scan_to_model.len() != scan.points.len()
        || p.model_to_scan.len() != verts.len()
        || verts.is_empty()
        || scan.points.is_empty()
    {
        return (0.0, grad);
    }
    // Reciprocals once (a division per pair cost more than the rest of the pair's arithmetic).
    let (ks, kv) = (2.0 / scan.points.len() as f32, 2.0 / verts.len() as f32);
    let planes = (p.normals.len() == verts.len()).then_some(p.normals.as_slice());
    let mut sum_s = 0.0f64;
    for (s, &vi) in scan.points.iter().zip(&p.scan_to_model) {
        let v = verts[vi as usize];
        let d = offset(&v, s, planes.map(|n| &n[vi as usize]));
        let (r, dr) = rho(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], robust_m);
        sum_s += r as f64;
        let k = ks * dr;
        let gv = &mut grad[vi as usize];
        gv[0] += k * d[0];
        gv[1] += k * d[1];
        gv[2] += k * d[2];
    }
    let mut sum_v = 0.0f64;
    for ((v, &si), gv) in verts.iter().zip(&p.model_to_scan).zip(grad.iter_mut()) {
        let s = scan.points[si as usize];
        let d = [v[0] - s[0], v[1] - s[1], v[2] - s[2]];
        let (r, dr) = rho(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], robust_m);
        sum_v += r as f64;
        let k = kv * dr;
        gv[0] += k * d[0];
        gv[1] += k * d[1];
        gv[2] += k * d[2];
    }
    (
        sum_s / scan.points.len() as f64 + sum_v / verts.len() as f64,
        grad,
    )
}

/// The pair's offset v − s, or its component along the unit normal `n` (whose squared length is
/// the point-to-plane distance and which is the gradient's direction, `n` held fixed).
#[inline]
fn offset(v: &[f32; 3], s: &[f32; 3], n: Option<&[f32; 3]>) -> [f32; 3] {
    let d = [v[0] - s[0], v[1] - s[1], v[2] - s[2]];
    match n {
        Some(n) => {
            let t = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
            [t * n[0], t * n[1], t * n[2]]
        }
        None => d,
    }
}

/// Plain unsquared Chamfer distance (m): the mean over both directions of nearest-neighbour
/// distances (for reports and evaluation).
pub fn chamfer_distance_m(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::NAN;
    }
    let (ta, tb) = (ScanSlot::new(a.to_vec()), ScanSlot::new(b.to_vec()));
    let ab: f64 = a
        .iter()
        .map(|p| (tb.nearest(p).1 as f64).sqrt())
        .sum::<f64>()
        / a.len() as f64;
    let ba: f64 = b
        .iter()
        .map(|p| (ta.nearest(p).1 as f64).sqrt())
        .sum::<f64>()
        / b.len() as f64;
    0.5 * (ab + ba)
}

/// `n` nearest neighbours, exposed for callers that need more than one.
pub fn nearest_n(scan: &ScanSlot, p: &[f32; 3], n: usize) -> Vec<usize> {
    let Some(n) = NonZero::new(n) else {
        return Vec::new();
    };
    scan.tree
        .query(p)
        .nearest_n::<SquaredEuclidean<f32>>(n)
        .execute()
        .into_iter()
        .map(|r| r.item as usize)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(s: &[[f32; 3]], v: &[[f32; 3]], robust: Option<f32>) -> f64 {
        let d2 = |a: &[f32; 3], b: &[f32; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>();
        let one = |a: &[[f32; 3]], b: &[[f32; 3]]| {
            a.iter()
                .map(|p| rho(b.iter().map(|q| d2(p, q)).fold(f32::MAX, f32::min), robust).0 as f64)
                .sum::<f64>()
                / a.len() as f64
        };
        one(s, v) + one(v, s)
    }

    fn cloud(seed: u64, n: usize) -> Vec<[f32; 3]> {
        let mut x = seed.wrapping_mul(2654435761) | 1;
        let mut r = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 10_000) as f32 / 10_000.0
        };
        (0..n).map(|_| [r(), r(), r()]).collect()
    }

    #[test]
    fn kd_tree_chamfer_equals_brute_force_and_gradient_matches_finite_differences() {
        for robust in [None, Some(0.05)] {
            let s = cloud(3, 300);
            let v = cloud(9, 200);
            let scan = ScanSlot::new(s.clone());
            let p = pairs(&scan, &v);
            let (val, grad) = chamfer_with_pairs(&scan, &v, &p, robust);
            assert!(
                (val - brute(&s, &v, robust)).abs() < 1e-9 * val.max(1.0),
                "{val} vs {}",
                brute(&s, &v, robust)
            );
            // Finite differences on a few vertices (pairs fixed, as between refreshes).
            for i in [0usize, 17, 199] {
                for k in 0..3 {
                    let mut vp = v.clone();
                    let mut vm = v.clone();
                    vp[i][k] += 1e-3;
                    vm[i][k] -= 1e-3;
                    let fd = (chamfer_with_pairs(&scan, &vp, &p, robust).0
                        - chamfer_with_pairs(&scan, &vm, &p, robust).0)
                        / 2e-3;
                    assert!(
                        (fd - grad[i][k] as f64).abs() < 1e-4 + 1e-3 * fd.abs(),
                        "vertex {i} axis {k}: {fd} vs {}",
                        grad[i][k]
                    );
                }
            }
        }
    }

    #[test]
    fn point_to_plane_ignores_sliding_along_the_surface_and_has_the_right_gradient() {
        // A flat patch of vertices on z = 0 with normals +z; scan points on the plane between
        // them cost nothing scan-to-model, points 1 cm above cost (1 cm)² each.
        let v: Vec<[f32; 3]> = (0..5)
            .flat_map(|i| (0..5).map(move |j| [i as f32 * 0.03, j as f32 * 0.03, 0.0]))
            .collect();
        let on: Vec<[f32; 3]> = (0..8)
            .map(|i| [0.011 + i as f32 * 0.013, 0.007 * i as f32, 0.0])
            .collect();
        let above: Vec<[f32; 3]> = on.iter().map(|p| [p[0], p[1], 0.01]).collect();
        let scan_to_model_part = |pts: &[[f32; 3]]| {
            let scan = ScanSlot::new(pts.to_vec());
            let mut p = pairs(&scan, &v);
            p.normals = vec![[0.0, 0.0, 1.0]; v.len()];
            let plane = chamfer_with_pairs(&scan, &v, &p, None).0;
            let p2p = chamfer_with_pairs(&scan, &v, &pairs(&scan, &v), None).0;
            let back: f64 =
                v.iter().map(|x| scan.nearest(x).1 as f64).sum::<f64>() / v.len() as f64;
            (plane - back, p2p - back, p, scan)
        };
        let (s_on, p2p_on, _, _) = scan_to_model_part(&on);
        assert!(s_on.abs() < 1e-9, "{s_on}");
        assert!(
            p2p_on > 1e-5,
            "point-to-vertex counts the sliding: {p2p_on}"
        );
        let (s_up, _, p, scan) = scan_to_model_part(&above);
        assert!((s_up - 1e-4).abs() < 1e-9, "{s_up}");
        // Gradient against finite differences (pairs and normals fixed), robust kernel on.
        let (_, g) = chamfer_with_pairs(&scan, &v, &p, Some(0.05));
        for i in [0usize, 6, 12] {
            for k in 0..3 {
                let (mut vp, mut vm) = (v.clone(), v.clone());
                vp[i][k] += 1e-3;
                vm[i][k] -= 1e-3;
                let fd = (chamfer_with_pairs(&scan, &vp, &p, Some(0.05)).0
                    - chamfer_with_pairs(&scan, &vm, &p, Some(0.05)).0)
                    / 2e-3;
                assert!(
                    (fd - g[i][k] as f64).abs() < 1e-5 + 1e-3 * fd.abs(),
                    "{i} {k}: {fd} vs {}",
                    g[i][k]
                );
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(5), failure_persistence: None, ..Default::default() })]
        #[test]
        fn chamfer_is_zero_on_itself_symmetric_and_rigid_invariant(seed in 0u64..1000, yaw in -3.0f32..3.0, tx in -2.0f32..2.0) {
            let a = cloud(seed, 40);
            let b = cloud(seed + 7, 30);
            prop_assert!(chamfer_distance_m(&a, &a).abs() < 1e-12);
            prop_assert!((chamfer_distance_m(&a, &b) - chamfer_distance_m(&b, &a)).abs() < 1e-9);
            let (c, s) = (yaw.cos(), yaw.sin());
            let m = |p: &[f32; 3]| [c * p[0] - s * p[1] + tx, s * p[0] + c * p[1], p[2] - tx];
            let ra: Vec<[f32; 3]> = a.iter().map(m).collect();
            let rb: Vec<[f32; 3]> = b.iter().map(m).collect();
            prop_assert!((chamfer_distance_m(&ra, &rb) - chamfer_distance_m(&a, &b)).abs() < 1e-5);
            prop_assert!((brute(&a, &b, None) - brute(&ra, &rb, None)).abs() < 1e-5);
        }
    }
}
