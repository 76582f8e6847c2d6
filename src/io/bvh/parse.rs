//! The BVH text read in three parts: the HIERARCHY (joints, offsets, channels), the MOTION
//! header (frame count and time) and the frame lines.

use std::path::Path;

use super::{BvhJoint, Channel, num};
use crate::error::BvhError;
use crate::math::Vec3;

pub(super) struct Lexer<'a> {
    lines: Vec<(usize, Vec<&'a str>)>,
    at: usize,
}

impl<'a> Lexer<'a> {
    pub(super) fn new(text: &'a str) -> Self {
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
pub(super) fn parse_hierarchy(
    lx: &mut Lexer,
    path: &Path,
) -> Result<(Vec<BvhJoint>, usize), BvhError> {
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
pub(super) fn parse_motion_header(lx: &mut Lexer, path: &Path) -> Result<(usize, f64), BvhError> {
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
pub(super) fn parse_frames(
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
