//! Gap filling of marker trajectories: the fills a lab already has (a cubic spline across the
//! gap, the Gløersen–Federolf intercorrelation fill, a rigid-body fill from three donors) and
//! complete4d's own, which takes the fitted body's virtual marker as the donor
//! ([`body::fill_from_body`]).
//!
//! Every fill works on [`Trajectories`]: frames × markers in metres, frame-major, with a flag per
//! sample. A fill never changes a recorded sample and never fills from nothing: a gap that a rule
//! cannot bridge stays a gap.

pub(crate) mod blend;
pub(crate) mod body;
pub(crate) mod donor;
pub(crate) mod filled_c3d;
pub(crate) mod pca;
pub(crate) mod rigid;
pub(crate) mod spline;
pub(crate) mod virtual_markers;

use serde::Serialize;

/// Marker trajectories on a common frame grid (m), frame-major, with gaps.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectories {
    /// Frames.
    pub frames: usize,
    /// Markers.
    pub markers: usize,
    /// Positions, `positions[frame * markers + marker]`; meaningless where not valid.
    pub positions: Vec<[f64; 3]>,
    /// Whether each sample holds a position.
    pub valid: Vec<bool>,
}

impl Trajectories {
    /// All samples missing.
    pub fn empty(frames: usize, markers: usize) -> Self {
        Self {
            frames,
            markers,
            positions: vec![[0.0; 3]; frames * markers],
            valid: vec![false; frames * markers],
        }
    }

    /// The sample of `marker` at `frame`, `None` when missing.
    pub fn get(&self, frame: usize, marker: usize) -> Option<[f64; 3]> {
        let i = frame * self.markers + marker;
        self.valid[i].then(|| self.positions[i])
    }

    /// Sets a sample.
    pub fn set(&mut self, frame: usize, marker: usize, p: [f64; 3]) {
        let i = frame * self.markers + marker;
        self.positions[i] = p;
        self.valid[i] = true;
    }

    /// Marks a sample missing.
    pub fn clear(&mut self, frame: usize, marker: usize) {
        let i = frame * self.markers + marker;
        self.positions[i] = [0.0; 3];
        self.valid[i] = false;
    }

    /// Whether `marker` is recorded at every frame.
    pub fn complete(&self, marker: usize) -> bool {
        (0..self.frames).all(|f| self.valid[f * self.markers + marker])
    }

    /// The frames `[lo, hi)` of every marker.
    pub fn window(&self, lo: usize, hi: usize) -> Self {
        let n = self.markers;
        Self {
            frames: hi - lo,
            markers: n,
            positions: self.positions[lo * n..hi * n].to_vec(),
            valid: self.valid[lo * n..hi * n].to_vec(),
        }
    }

    /// The maximal runs of missing frames of every marker, by marker then frame.
    pub fn gaps(&self) -> Vec<Gap> {
        let mut out = Vec::new();
        for m in 0..self.markers {
            let mut f = 0;
            while f < self.frames {
                if self.get(f, m).is_some() {
                    f += 1;
                    continue;
                }
                let start = f;
                while f < self.frames && self.get(f, m).is_none() {
                    f += 1;
                }
                out.push(Gap {
                    marker: m,
                    start,
                    end: f,
                });
            }
        }
        out
    }
}

/// A run of missing frames `[start, end)` of one marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Gap {
    /// Marker index.
    pub marker: usize,
    /// First missing frame.
    pub start: usize,
    /// One past the last missing frame.
    pub end: usize,
}

impl Gap {
    /// Missing frames.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// Whether a recorded sample bounds the gap on both sides.
    pub fn interior(&self, frames: usize) -> bool {
        self.start > 0 && self.end < frames
    }
}

/// The rule that filled a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FillRule {
    /// The fills of [`blend`] (the body's, Gløersen–Federolf, rigid body, spline) weighted by
    /// how well each fills this marker's own samples cut out at the gap's length.
    Blend,
    /// The body's virtual marker with the marker's own residual carried across the gap,
    /// blended between its two ends.
    BodyBridge,
    /// The body's virtual marker with the residual of the recorded end of the gap (a gap at a
    /// trial's or a span's end).
    BodyEnd,
    /// The body's virtual marker moved as its body part's recorded markers say (no sample of
    /// the marker bounds the gap).
    BodyPart,
    /// The body's virtual marker alone (no sample of the marker, none of its part).
    Body,
}

impl FillRule {
    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            FillRule::Blend => "blend",
            FillRule::BodyBridge => "body_bridge",
            FillRule::BodyEnd => "body_end",
            FillRule::BodyPart => "body_part",
            FillRule::Body => "body",
        }
    }
}

/// Linear interpolation of two points.
pub(crate) fn lerp3(a: [f64; 3], b: [f64; 3], u: f64) -> [f64; 3] {
    [
        a[0] + (b[0] - a[0]) * u,
        a[1] + (b[1] - a[1]) * u,
        a[2] + (b[2] - a[2]) * u,
    ]
}

/// Distance between two points.
pub(crate) fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_the_maximal_missing_runs() {
        let mut t = Trajectories::empty(6, 2);
        for f in [0, 1, 4] {
            t.set(f, 0, [f as f64, 0.0, 0.0]);
        }
        for f in 0..6 {
            t.set(f, 1, [0.0; 3]);
        }
        let g = t.gaps();
        assert_eq!(
            g,
            vec![
                Gap {
                    marker: 0,
                    start: 2,
                    end: 4
                },
                Gap {
                    marker: 0,
                    start: 5,
                    end: 6
                }
            ]
        );
        assert!(g[0].interior(6));
        assert!(!g[1].interior(6));
        assert!(t.complete(1) && !t.complete(0));
    }
}
