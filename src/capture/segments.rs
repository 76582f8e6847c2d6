//! Named time segments of a capture (`segments.toml`), in capture time (s).
//!
//! ```toml
//! [[segment]]
//! name = "cycle_1"     # letters, digits, '_', '-', '.'; becomes an output folder name
//! start_s = 0.10
//! end_s = 1.22
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::error::toml_msg;

/// One segment to reconstruct.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Unique name, safe as a folder name.
    pub name: String,
    /// Start, capture clock (s).
    pub start_s: f64,
    /// End, capture clock (s); greater than `start_s`.
    pub end_s: f64,
}

impl Segment {
    /// Checks a segment's name and times.
    ///
    /// # Errors
    /// A message naming what is wrong.
    pub fn new(name: impl Into<String>, start_s: f64, end_s: f64) -> Result<Self, String> {
        let name = name.into();
        if name.is_empty()
            || name.len() > 64
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
            || name.starts_with('.')
        {
            return Err(format!(
                "segment name {name:?} must be 1-64 letters, digits, '_', '-' or '.' (not starting with '.')"
            ));
        }
        if !(start_s.is_finite() && end_s.is_finite()) {
            return Err(format!("segment {name}: times must be finite"));
        }
        if end_s <= start_s {
            return Err(format!(
                "segment {name}: end_s {end_s} must be after start_s {start_s}"
            ));
        }
        Ok(Self {
            name,
            start_s,
            end_s,
        })
    }

    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }

    /// Parses `START_S:END_S` (as given on the command line); the name is `seg_<k>`.
    ///
    /// # Errors
    /// A message when the text is not two numbers separated by ':'.
    pub fn parse_cli(text: &str, k: usize) -> Result<Self, String> {
        let (a, b) = text
            .split_once(':')
            .ok_or_else(|| format!("segment {text:?} must be START_S:END_S"))?;
        let a: f64 = a
            .trim()
            .parse()
            .map_err(|_| format!("segment {text:?}: bad start {a:?}"))?;
        let b: f64 = b
            .trim()
            .parse()
            .map_err(|_| format!("segment {text:?}: bad end {b:?}"))?;
        Self::new(format!("seg_{k:02}"), a, b)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SegmentsToml {
    #[serde(default)]
    segment: Vec<Segment>,
}

/// Reads `segments.toml`, sorted by start time.
///
/// # Errors
/// [`ConfigError`] for syntax errors, bad names or times, duplicates.
pub fn load_segments(path: &Path) -> Result<Vec<Segment>, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::io(path, e))?;
    let parsed: SegmentsToml =
        toml::from_str(&text).map_err(|e| ConfigError::format(path, "", toml_msg(&e)))?;
    let mut out = Vec::with_capacity(parsed.segment.len());
    for (i, s) in parsed.segment.into_iter().enumerate() {
        let seg = Segment::new(s.name, s.start_s, s.end_s)
            .map_err(|m| ConfigError::format(path, format!("segment {i}"), m))?;
        if out.iter().any(|o: &Segment| o.name == seg.name) {
            return Err(ConfigError::format(
                path,
                format!("segment {i}"),
                format!("duplicate name {:?}", seg.name),
            ));
        }
        out.push(seg);
    }
    out.sort_by(|a, b| a.start_s.total_cmp(&b.start_s).then(a.name.cmp(&b.name)));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_validate() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("segments.toml");
        std::fs::write(&p, "[[segment]]\nname = \"b\"\nstart_s = 2.0\nend_s = 3.0\n[[segment]]\nname = \"a\"\nstart_s = 0.5\nend_s = 1.5\n").unwrap();
        let s = load_segments(&p).unwrap();
        assert_eq!(s[0].name, "a");
        std::fs::write(
            &p,
            "[[segment]]\nname = \"a\"\nstart_s = 2.0\nend_s = 1.0\n",
        )
        .unwrap();
        assert!(
            load_segments(&p)
                .unwrap_err()
                .to_string()
                .contains("segment 0")
        );
        std::fs::write(
            &p,
            "[[segment]]\nname = \"../x\"\nstart_s = 0.0\nend_s = 1.0\n",
        )
        .unwrap();
        assert!(load_segments(&p).is_err());
        assert_eq!(Segment::parse_cli("0.5:1.25", 1).unwrap().end_s, 1.25);
        assert!(Segment::parse_cli("0.5", 1).is_err());
    }
}
