//! BVH motion files: hierarchy (ROOT / JOINT / End Site, OFFSET, CHANNELS in any order) and motion
//! (Frames, Frame Time, one line of channel values per frame). CRLF and LF line endings may mix.
//! Errors name the file and the line. Values are kept in the file's units and axes; the motion
//! module converts them (`crate::motion::retarget`).

use std::path::Path;

use crate::error::BvhError;
use crate::math::{Mat3, Vec3};
use parse::{Lexer, parse_frames, parse_hierarchy, parse_motion_header};

mod parse;

/// One channel of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Translation along X.
    Xposition,
    /// Translation along Y.
    Yposition,
    /// Translation along Z.
    Zposition,
    /// Rotation about X (degrees).
    Xrotation,
    /// Rotation about Y (degrees).
    Yrotation,
    /// Rotation about Z (degrees).
    Zrotation,
}

/// A joint of the hierarchy.
#[derive(Debug, Clone)]
pub struct BvhJoint {
    /// Name as written.
    pub name: String,
    /// Parent index (`None` for the root).
    pub parent: Option<usize>,
    /// Offset from the parent (file units).
    pub offset: Vec3,
    /// Channels in file order.
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel in a frame line.
    pub first_channel: usize,
    /// End Site offset, when the joint has one.
    pub end_site: Option<Vec3>,
}

/// A parsed BVH file.
#[derive(Debug, Clone)]
pub struct Bvh {
    /// Joints, parents before children.
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame as written.
    pub frame_time_s: f64,
    /// Channel values, frame-major (`frames × num_channels`).
    pub values: Vec<f32>,
    /// Channels per frame.
    pub num_channels: usize,
}

impl Bvh {
    /// Number of frames.
    pub fn num_frames(&self) -> usize {
        self.values
            .len()
            .checked_div(self.num_channels)
            .unwrap_or(0)
    }

    /// Frame rate (Hz), with the writer's rounding of the frame time undone when it is close to a
    /// whole rate (0.008333 s → 120 Hz).
    pub fn rate_hz(&self) -> f64 {
        let r = 1.0 / self.frame_time_s;
        if (r - r.round()).abs() < 0.05 {
            r.round()
        } else {
            r
        }
    }

    /// Index of a joint by name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Local rotation and translation of a joint at a frame (file units; rotation from the
    /// channels in file order, `R = R_c1 R_c2 R_c3`). A position channel gives that coordinate of
    /// the translation and replaces the OFFSET's (exporters that give every joint six channels
    /// write the bone's own offset there; roots mostly have a zero OFFSET).
    pub fn local(&self, frame: usize, joint: usize) -> (Mat3, Vec3) {
        let j = &self.joints[joint];
        let row = &self.values[frame * self.num_channels..(frame + 1) * self.num_channels];
        let mut r = Mat3::identity();
        let mut t = j.offset;
        for (k, c) in j.channels.iter().enumerate() {
            let v = row[j.first_channel + k];
            let axis = match c {
                Channel::Xposition => {
                    t.x = v;
                    continue;
                }
                Channel::Yposition => {
                    t.y = v;
                    continue;
                }
                Channel::Zposition => {
                    t.z = v;
                    continue;
                }
                Channel::Xrotation => Vec3::x_axis(),
                Channel::Yrotation => Vec3::y_axis(),
                Channel::Zrotation => Vec3::z_axis(),
            };
            r *= *nalgebra::Rotation3::from_axis_angle(&axis, v.to_radians()).matrix();
        }
        (r, t)
    }

    /// Global rotations and positions of every joint at a frame (file units and axes).
    pub fn global(&self, frame: usize) -> (Vec<Mat3>, Vec<Vec3>) {
        let n = self.joints.len();
        let mut rot = vec![Mat3::identity(); n];
        let mut pos = vec![Vec3::zeros(); n];
        for i in 0..n {
            let (r, t) = self.local(frame, i);
            match self.joints[i].parent {
                None => {
                    rot[i] = r;
                    pos[i] = t;
                }
                Some(p) => {
                    rot[i] = rot[p] * r;
                    pos[i] = pos[p] + rot[p] * t;
                }
            }
        }
        (rot, pos)
    }

    /// Rest-pose (all channels zero) global joint positions, and End Site positions.
    pub fn rest_positions(&self) -> (Vec<Vec3>, Vec<Option<Vec3>>) {
        let n = self.joints.len();
        let mut pos = vec![Vec3::zeros(); n];
        for i in 0..n {
            pos[i] = match self.joints[i].parent {
                None => self.joints[i].offset,
                Some(p) => pos[p] + self.joints[i].offset,
            };
        }
        let ends = (0..n)
            .map(|i| self.joints[i].end_site.map(|e| pos[i] + e))
            .collect();
        (pos, ends)
    }
}

/// Reads a BVH file.
///
/// # Errors
/// A [`BvhError`] naming the file and the line.
pub fn read_bvh(path: &Path) -> Result<Bvh, BvhError> {
    let bytes = std::fs::read(path).map_err(|e| BvhError::io(path, e))?;
    let text = String::from_utf8_lossy(&bytes);
    parse_bvh(&text, path)
}

fn num(path: &Path, line: usize, s: &str) -> Result<f32, BvhError> {
    let v: f32 = s
        .parse()
        .map_err(|_| BvhError::format(path, format!("line {line}"), format!("bad number {s:?}")))?;
    if !v.is_finite() {
        return Err(BvhError::format(
            path,
            format!("line {line}"),
            format!("value {s} is not finite"),
        ));
    }
    Ok(v)
}

/// Parses BVH text; `path` is used in messages.
///
/// # Errors
/// As [`read_bvh`].
pub fn parse_bvh(text: &str, path: &Path) -> Result<Bvh, BvhError> {
    let mut lx = Lexer::new(text);
    let (joints, num_channels) = parse_hierarchy(&mut lx, path)?;
    let (frames, frame_time_s) = parse_motion_header(&mut lx, path)?;
    let values = parse_frames(&mut lx, path, frames, num_channels, text.len())?;
    Ok(Bvh {
        joints,
        frame_time_s,
        values,
        num_channels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "HIERARCHY\r\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n JOINT Knee\n {\n  OFFSET 0 -1 0\n  CHANNELS 3 Xrotation Zrotation Yrotation\n  End Site\n  {\n   OFFSET 0 -1 0\n  }\n }\n}\r\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n1 2 3 0 0 0 90 0 0\r\n0 0 0 90 0 0 0 0 0\n";

    #[test]
    fn parses_any_channel_order_and_line_endings() {
        let b = parse_bvh(TINY, Path::new("t.bvh")).unwrap();
        assert_eq!(b.joints.len(), 2);
        assert_eq!(b.num_frames(), 2);
        assert_eq!(b.rate_hz(), 30.0);
        let (rot, pos) = b.global(0);
        // Knee rotated 90° about X: its child end site would point along -Z... the knee itself sits at (1, 1, 3).
        assert!((pos[1] - Vec3::new(1.0, 1.0, 3.0)).norm() < 1e-6);
        assert!((rot[1] * Vec3::new(0.0, -1.0, 0.0) - Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-6);
        let (rot, _) = b.global(1);
        assert!(
            (rot[0] * Vec3::x() - Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-6,
            "90° about Y"
        );
        let (rest, ends) = b.rest_positions();
        assert_eq!(rest[1], Vec3::new(0.0, -1.0, 0.0));
        assert_eq!(ends[1], Some(Vec3::new(0.0, -2.0, 0.0)));
    }

    #[test]
    fn malformed_snippets_name_the_line() {
        let cases = [
            (TINY.replace("Frames: 2", "Frames: 3"), "Frames: 3"),
            (TINY.replace("90 0 0\r\n", "90 0\r\n"), "line 19"),
            (
                TINY.replace("Xrotation Zrotation", "Xrotation Wrotation"),
                "Wrotation",
            ),
            (
                TINY.replace("OFFSET 0 -1 0\n  CHANNELS", "OFFSET 0 x 0\n  CHANNELS"),
                "line 8",
            ),
            (TINY.replace("MOTION", "MOTON"), "MOTON"),
            (TINY.replace(" }\n}", " }\n"), "MOTION"),
            (
                TINY.replace("Frame Time: 0.0333333", "Frame Time: -1"),
                "positive",
            ),
            ("".to_string(), "empty"),
            (
                TINY.replace("0 0 0 90 0 0 0 0 0", "0 0 0 90 0 0 0 0 nan"),
                "not finite",
            ),
        ];
        for (text, needle) in cases {
            let e = parse_bvh(&text, Path::new("t.bvh"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("t.bvh") && e.contains(needle), "{needle}: {e}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config { cases: 512, rng_seed: proptest::test_runner::RngSeed::Fixed(7), failure_persistence: None, ..Default::default() })]
        #[test]
        fn random_text_never_panics(s in "[A-Za-z0-9 {}:.\\-\n\r]{0,400}") {
            let _ = parse_bvh(&s, Path::new("r.bvh"));
            let _ = parse_bvh(&format!("HIERARCHY\nROOT a\n{s}"), Path::new("r.bvh"));
        }
    }
}
