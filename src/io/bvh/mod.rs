//! BVH motion files: hierarchy (ROOT / JOINT / End Site, OFFSET, CHANNELS in any order) and motion
//! (Frames, Frame Time, one line of channel values per frame). CRLF and LF line endings may mix.
//! Errors name the file and the line. Values are kept in the file's units and axes; the motion
//! module converts them (`crate::motion::retarget`).

use std::path::Path;

use crate::error::BvhError;
use crate::math::{Mat3, Vec3};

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

struct Lexer<'a> {
    lines: Vec<(usize, Vec<&'a str>)>,
    at: usize,
}

impl<'a> Lexer<'a> {
    fn new(text: &'a str) -> Self {
        let lines = text
            .split('\n')
            .enumerate()
            .map(|(i, l)| {
                (
                    i + 1,
                    l.trim_end_matches('\r')
                        .split_whitespace()
                        .collect::<Vec<_>>(),
                )
            })
            .filter(|(_, w)| !w.is_empty())
            .collect();
        Self { lines, at: 0 }
    }

    fn next(&mut self) -> Option<(usize, Vec<&'a str>)> {
        let l = self.lines.get(self.at).cloned();
        self.at += 1;
        l
    }

    fn last_line(&self) -> usize {
        self.lines.last().map_or(1, |l| l.0)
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

/// An error at `line` of `path`.
fn line_err(path: &Path, line: usize, msg: String) -> BvhError {
    BvhError::format(path, format!("line {line}"), msg)
}

/// The HIERARCHY section as it is read: the joints so far, the open blocks, the block about to open.
struct Hierarchy<'p> {
    path: &'p Path,
    joints: Vec<BvhJoint>,
    /// The open blocks, innermost last (`None`: an End Site).
    stack: Vec<Option<usize>>,
    /// The name of the block the next `{` opens, and whether it is an End Site.
    pending: Option<(String, bool)>,
    num_channels: usize,
}

/// The HIERARCHY section: the joints and the channel count.
fn parse_hierarchy(lx: &mut Lexer, path: &Path) -> Result<(Vec<BvhJoint>, usize), BvhError> {
    let err = |line: usize, msg: String| line_err(path, line, msg);
    match lx.next() {
        Some((_, w)) if w[0] == "HIERARCHY" => {}
        Some((l, w)) => {
            return Err(err(
                l,
                format!("expected HIERARCHY, found {:?}", w.join(" ")),
            ));
        }
        None => return Err(BvhError::format(path, "", "empty file")),
    }
    let mut h = Hierarchy {
        path,
        joints: Vec::new(),
        stack: Vec::new(),
        pending: None,
        num_channels: 0,
    };
    loop {
        let Some((l, w)) = lx.next() else {
            return Err(err(
                lx.last_line(),
                "file ends inside the hierarchy (missing MOTION)".into(),
            ));
        };
        match w[0] {
            "ROOT" | "JOINT" => h.joint(l, &w)?,
            "End" => h.pending = Some((String::new(), true)),
            "{" => h.open(l)?,
            "}" => {
                if h.stack.pop().is_none() {
                    return Err(err(l, "unbalanced '}'".into()));
                }
                if h.stack.is_empty() {
                    // End of the root block: MOTION must follow.
                    break;
                }
            }
            "OFFSET" => h.offset(l, &w)?,
            "CHANNELS" => h.channels(l, &w)?,
            "Site" => return Err(err(l, "'Site' without 'End'".into())),
            other => return Err(err(l, format!("unexpected {other:?} in the hierarchy"))),
        }
        if w[0] == "End" && w.get(1) != Some(&"Site") {
            return Err(err(l, "expected 'End Site'".into()));
        }
    }
    if h.joints.is_empty() {
        return Err(BvhError::format(path, "HIERARCHY", "no joints"));
    }
    Ok((h.joints, h.num_channels))
}

impl Hierarchy<'_> {
    fn err(&self, line: usize, msg: String) -> BvhError {
        line_err(self.path, line, msg)
    }

    /// `ROOT name` or `JOINT name`: the block the next `{` opens.
    fn joint(&mut self, l: usize, w: &[&str]) -> Result<(), BvhError> {
        let (stack, joints) = (&self.stack, &self.joints);
        let err = |line: usize, msg: String| self.err(line, msg);
        if (w[0] == "ROOT") != stack.is_empty() {
            return Err(err(
                l,
                format!(
                    "{} where a {} was expected",
                    w[0],
                    if stack.is_empty() { "ROOT" } else { "JOINT" }
                ),
            ));
        }
        if w[0] == "ROOT" && !joints.is_empty() {
            return Err(err(
                l,
                "a second ROOT: only one skeleton per file is supported".into(),
            ));
        }
        // Names may hold spaces (`Bip01 L Thigh`).
        let name = (w.len() > 1)
            .then(|| w[1..].join(" "))
            .ok_or_else(|| err(l, format!("{} needs a name", w[0])))?;
        self.pending = Some((name, false));
        Ok(())
    }

    /// `{`: opens the pending joint or End Site.
    fn open(&mut self, l: usize) -> Result<(), BvhError> {
        let (name, end) = self
            .pending
            .take()
            .ok_or_else(|| self.err(l, "'{' without a ROOT, JOINT or End Site before it".into()))?;
        let (stack, joints) = (&mut self.stack, &mut self.joints);
        let err = |line: usize, msg: String| line_err(self.path, line, msg);
        if end {
            stack.push(None);
        } else {
            if joints.len() > 1000 {
                return Err(err(l, "more than 1000 joints".into()));
            }
            let parent = stack.iter().rev().find_map(|s| *s);
            if stack.last().is_some_and(|s| s.is_none()) {
                return Err(err(l, "a JOINT inside an End Site".into()));
            }
            joints.push(BvhJoint {
                name,
                parent,
                offset: Vec3::zeros(),
                channels: Vec::new(),
                first_channel: 0,
                end_site: None,
            });
            stack.push(Some(joints.len() - 1));
        }
        Ok(())
    }

    /// `OFFSET x y z` of the open joint or End Site.
    fn offset(&mut self, l: usize, w: &[&str]) -> Result<(), BvhError> {
        let path = self.path;
        let (stack, joints) = (&self.stack, &mut self.joints);
        let err = |line: usize, msg: String| line_err(path, line, msg);
        if w.len() != 4 {
            return Err(err(l, "OFFSET needs 3 numbers".into()));
        }
        let o = Vec3::new(
            num(path, l, w[1])?,
            num(path, l, w[2])?,
            num(path, l, w[3])?,
        );
        match stack.last() {
            Some(Some(j)) => joints[*j].offset = o,
            Some(None) => {
                let owner = stack
                    .iter()
                    .rev()
                    .find_map(|s| *s)
                    .ok_or_else(|| err(l, "End Site outside a joint".into()))?;
                joints[owner].end_site = Some(o);
            }
            None => return Err(err(l, "OFFSET outside a joint".into())),
        }
        Ok(())
    }

    /// `CHANNELS n names…` of the open joint.
    fn channels(&mut self, l: usize, w: &[&str]) -> Result<(), BvhError> {
        let err = |line: usize, msg: String| line_err(self.path, line, msg);
        let Some(Some(j)) = self.stack.last().copied() else {
            return Err(err(l, "CHANNELS outside a joint".into()));
        };
        let n: usize = w
            .get(1)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| err(l, "CHANNELS needs a count".into()))?;
        if w.len() != n + 2 {
            return Err(err(
                l,
                format!("CHANNELS says {n} but lists {}", w.len().saturating_sub(2)),
            ));
        }
        let mut ch = Vec::with_capacity(n);
        for c in &w[2..] {
            ch.push(match *c {
                "Xposition" => Channel::Xposition,
                "Yposition" => Channel::Yposition,
                "Zposition" => Channel::Zposition,
                "Xrotation" => Channel::Xrotation,
                "Yrotation" => Channel::Yrotation,
                "Zrotation" => Channel::Zrotation,
                other => return Err(err(l, format!("unknown channel {other:?}"))),
            });
        }
        self.joints[j].first_channel = self.num_channels;
        self.num_channels += n;
        self.joints[j].channels = ch;
        Ok(())
    }
}

/// `MOTION`, `Frames: N` and `Frame Time: SECONDS`.
fn parse_motion_header(lx: &mut Lexer, path: &Path) -> Result<(usize, f64), BvhError> {
    let err = |line: usize, msg: String| line_err(path, line, msg);
    let (l, w) = lx
        .next()
        .ok_or_else(|| err(lx.last_line(), "missing MOTION".into()))?;
    if w[0] != "MOTION" {
        return Err(err(l, format!("expected MOTION, found {:?}", w.join(" "))));
    }
    let (l, w) = lx
        .next()
        .ok_or_else(|| err(l, "missing 'Frames:'".into()))?;
    if w.first() != Some(&"Frames:") || w.len() != 2 {
        return Err(err(l, "expected 'Frames: N'".into()));
    }
    let frames: usize = w[1]
        .parse()
        .map_err(|_| err(l, format!("bad frame count {:?}", w[1])))?;
    let (l, w) = lx
        .next()
        .ok_or_else(|| err(l, "missing 'Frame Time:'".into()))?;
    if w.len() != 3 || w[0] != "Frame" || w[1] != "Time:" {
        return Err(err(l, "expected 'Frame Time: SECONDS'".into()));
    }
    let frame_time_s = num(path, l, w[2])? as f64;
    if frame_time_s <= 0.0 {
        return Err(err(
            l,
            format!("frame time {frame_time_s} must be positive"),
        ));
    }
    let frame_time_s: f64 = w[2].parse().unwrap_or(frame_time_s);
    Ok((frames, frame_time_s))
}

/// The frame lines: `frames` of `num_channels` values each.
fn parse_frames(
    lx: &mut Lexer,
    path: &Path,
    frames: usize,
    num_channels: usize,
    text_len: usize,
) -> Result<Vec<f32>, BvhError> {
    let err = |line: usize, msg: String| line_err(path, line, msg);
    // Each value takes at least two characters ("0 "): a declared frame count beyond what the
    // text can hold is caught below without allocating for it.
    let mut values = Vec::with_capacity(frames.saturating_mul(num_channels).min(text_len / 2));
    let mut got = 0usize;
    while let Some((l, w)) = lx.next() {
        if w.len() != num_channels {
            return Err(err(
                l,
                format!(
                    "frame {got} has {} values, the hierarchy declares {num_channels} channels",
                    w.len()
                ),
            ));
        }
        for s in w {
            values.push(num(path, l, s)?);
        }
        got += 1;
    }
    if got != frames {
        return Err(BvhError::format(
            path,
            "MOTION",
            format!("'Frames: {frames}' but {got} frame lines"),
        ));
    }
    if frames == 0 {
        return Err(BvhError::format(path, "MOTION", "no frames"));
    }
    Ok(values)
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
