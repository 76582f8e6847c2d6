//! One limb's search at one slot, coarse to fine: the upper segment over a sphere of directions
//! (scored on its own vertices), the lower segment from the best of those, the neighbourhood of
//! the best; then whether the best is taken.

use crate::body::model::{Pose, forward_kinematics};
use crate::body::rotation::rotation_between;
use crate::math::{Mat3, Vec3};

use super::parts::{Limb, Vertices, limb_cost};
use crate::fit::chamfer::ScanSlot;

/// Directions of a segment tried in a coarse round.
const DIRECTIONS: usize = 64;
/// Upper-segment directions the lower segment's round starts from.
const KEPT: usize = 2;
/// Fastest a limb's end may move against its upper joint between two slots (m/s): a new pose
/// farther from the previous slot's is not taken.
pub(super) const MAX_SPEED_M_S: f32 = 6.0;
/// How much a limb's new pose may raise the slot's median point distance (m).
const MEDIAN_SLACK_M: f64 = 0.0005;
/// The best candidate must lower the slot's cost by this share.
const MIN_GAIN: f64 = 0.1;

/// Unit directions spread over the sphere (a Fibonacci lattice).
fn sphere(n: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f32;
            Vec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// Four directions around `d` at `step` (rad, small).
fn around(d: Vec3, step: f32) -> [Vec3; 4] {
    let a = if d.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let u = d.cross(&a).normalize();
    let v = d.cross(&u);
    [u, -u, v, -v].map(|o| (d + o * step).normalize())
}

/// The pose with joint `j`'s segment (towards `child`) turned to `dir` (canonical frame).
fn turned(pose: &Pose, rest_j: &[[f32; 3]], j: usize, child: usize, dir: Vec3) -> Pose {
    let skel = forward_kinematics(rest_j, pose);
    let current = skel.joints[child] - skel.joints[j];
    if current.norm() < 1e-6 {
        return pose.clone();
    }
    let delta = rotation_between(current.normalize(), dir);
    let parent = crate::body::model::PARENTS[j].map_or(Mat3::identity(), |p| skel.world[p]);
    let mut out = pose.clone();
    out.rotations[j] = parent.transpose() * delta * skel.world[j];
    out
}

/// What one limb's search at one slot reads.
pub(super) struct LimbSearch<'a> {
    pub(super) scan: &'a ScanSlot,
    pub(super) limb: &'a Limb,
    pub(super) rest_j: &'a [[f32; 3]],
    /// Each point's distance to the body without this limb.
    pub(super) rest_of_body: &'a [f32],
    /// Vertices scored in all.
    pub(super) scored: usize,
    /// The previous slot with a scan: its pose and how long before (s).
    pub(super) previous: Option<(&'a Pose, f32)>,
}

impl LimbSearch<'_> {
    /// The limb's end against its upper joint.
    fn reach(&self, p: &Pose) -> Vec3 {
        let s = forward_kinematics(self.rest_j, p);
        s.joints[self.limb.joints[2]] - s.joints[self.limb.joints[0]]
    }

    /// Whether the limb's end moved faster than [`MAX_SPEED_M_S`] since the previous slot.
    fn too_fast(&self, p: &Pose) -> bool {
        self.previous.is_some_and(|(prev, dt)| {
            (self.reach(p) - self.reach(prev)).norm() > MAX_SPEED_M_S * dt
        })
    }

    fn cost_on(&self, part: &Vertices, p: &Pose) -> f64 {
        limb_cost(
            self.scan,
            self.limb,
            part,
            self.rest_j,
            p,
            self.rest_of_body,
            self.scored,
        )
        .0
    }

    /// The slot's cost with this pose of the limb; infinite for one too fast.
    fn score(&self, p: &Pose) -> f64 {
        if self.too_fast(p) {
            f64::INFINITY
        } else {
            self.cost_on(&self.limb.all, p)
        }
    }

    /// The slot's median point distance with this pose of the limb.
    fn median(&self, p: &Pose) -> f64 {
        let (_, to_limb) = limb_cost(
            self.scan,
            self.limb,
            &self.limb.all,
            self.rest_j,
            p,
            self.rest_of_body,
            self.scored,
        );
        let d: Vec<f64> = to_limb
            .iter()
            .zip(self.rest_of_body)
            .map(|(a, b)| f64::from(a.min(*b)))
            .collect();
        crate::math::median(&d).unwrap_or(0.0)
    }

    /// The [`KEPT`] best upper-segment directions, the lower segment kept or straightened, scored
    /// on the upper segment's vertices.
    fn coarse_upper(&self, pose: &Pose, dirs: &[Vec3]) -> Vec<Pose> {
        let [upper, lower, _] = self.limb.joints;
        let mut straight = pose.clone();
        straight.rotations[lower] = Mat3::identity();
        let mut ups: Vec<(f64, Pose)> = [pose, &straight]
            .iter()
            .flat_map(|base| {
                dirs.iter()
                    .map(|&d| turned(base, self.rest_j, upper, lower, d))
            })
            .map(|p| {
                let c = if self.too_fast(&p) {
                    f64::INFINITY
                } else {
                    self.cost_on(&self.limb.upper, &p)
                };
                (c, p)
            })
            .collect();
        ups.sort_by(|a, b| a.0.total_cmp(&b.0));
        ups.into_iter().take(KEPT).map(|(_, p)| p).collect()
    }

    /// `best` improved by the lower segment turned over `dirs` from each upper pose.
    fn lower_from(&self, ups: Vec<Pose>, dirs: &[Vec3], best: &mut (f64, Pose)) {
        let [_, lower, end] = self.limb.joints;
        for up in ups {
            let c = self.score(&up);
            if c < best.0 {
                *best = (c, up.clone());
            }
            for &d in dirs {
                let p = turned(&up, self.rest_j, lower, end, d);
                let c = self.score(&p);
                if c < best.0 {
                    *best = (c, p);
                }
            }
        }
    }

    /// `best` improved by its four neighbouring directions of each segment at `step` (rad).
    fn polish(&self, best: &mut (f64, Pose), step: f32) {
        let [upper, lower, end] = self.limb.joints;
        for (j, child) in [(upper, lower), (lower, end)] {
            let skel = forward_kinematics(self.rest_j, &best.1);
            let d = (skel.joints[child] - skel.joints[j]).normalize();
            let base = best.1.clone();
            for dir in around(d, step) {
                let p = turned(&base, self.rest_j, j, child, dir);
                let c = self.score(&p);
                if c < best.0 {
                    *best = (c, p);
                }
            }
        }
    }

    /// The limb as the previous slot left it, on this slot's pose, with its cost.
    fn carried(&self, pose: &Pose) -> Option<(f64, Pose)> {
        let (prev, _) = self.previous?;
        let mut p = pose.clone();
        for &j in &self.limb.joints[..2] {
            p.rotations[j] = prev.rotations[j];
        }
        let c = self.score(&p);
        c.is_finite().then_some((c, p))
    }

    /// The limb's new pose at this slot, or `None` to keep `pose` (the fitted one).
    pub(super) fn run(&self, pose: &Pose) -> Option<Pose> {
        let dirs = sphere(DIRECTIONS);
        let spacing = (4.0 * std::f32::consts::PI / DIRECTIONS as f32).sqrt();
        // The fitted pose too is held to the limb's speed when the previous slot's was moved.
        let current = self.score(pose);
        let carried = self.carried(pose);
        let mut best = (current, pose.clone());
        if let Some((c, p)) = &carried
            && *c < best.0
        {
            best = (*c, p.clone());
        }
        let ups = self.coarse_upper(pose, &dirs);
        self.lower_from(ups, &dirs, &mut best);
        self.polish(&mut best, 0.5 * spacing);
        self.accept(pose, current, carried, best)
    }

    /// Whether the best is taken: a new pose must beat the fitted one clearly, the previous
    /// slot's only not be worse; and neither may raise the slot's median point distance (a
    /// body placed wrong as a whole has far points everywhere, and trading the median for them
    /// makes it worse). Where the fitted limb is too far from the previous slot's, the previous
    /// slot's limb carries on if it passes that test.
    fn accept(
        &self,
        pose: &Pose,
        current: f64,
        carried: Option<(f64, Pose)>,
        best: (f64, Pose),
    ) -> Option<Pose> {
        if !best.0.is_finite() {
            return None;
        }
        let chosen = match carried.clone() {
            Some((c, p)) if c < current && best.0 >= c * (1.0 - MIN_GAIN) => Some(p),
            _ if !current.is_finite() => Some(best.1),
            _ => (best.0 < current * (1.0 - MIN_GAIN)).then_some(best.1),
        }?;
        let base = self.median(pose);
        if self.median(&chosen) <= base + MEDIAN_SLACK_M {
            return Some(chosen);
        }
        let (_, p) = carried.filter(|_| !current.is_finite())?;
        (self.median(&p) <= base + MEDIAN_SLACK_M).then_some(p)
    }
}
