//! Batch manifests: a plain list of captures (a folder or a bare `.c3d` file per line; `#` starts
//! a comment) or a TOML file with per-entry settings:
//!
//! ```toml
//! [defaults]                 # optional, for every entry
//! no_scans = true
//!
//! [[entry]]
//! capture = "day1/trial_03"  # relative to the manifest
//! name = "trial_03"          # output folder (default: the capture's folder name)
//! marker_set = "plugin_gait"
//! segments = ["0.0:1.2", "1.2:2.4"]
//! frames = 20
//! ```
//!
//! Entry names are checked and unique; relative paths are resolved against the manifest's folder.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::capture::Segment;
use crate::error::toml_msg;
use crate::error::{ConfigError, Error};

/// Fit settings of an entry (each optional; unset ones keep the fit's defaults).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EntrySettings {
    /// Marker set name or TOML path (relative to the manifest).
    pub marker_set: Option<String>,
    /// Segments `START_S:END_S` in capture time (else the capture's segments.toml).
    pub segments: Option<Vec<String>>,
    /// Do not use the markers.
    pub no_markers: Option<bool>,
    /// Do not use the scans.
    pub no_scans: Option<bool>,
    /// Keep only this many uniformly spaced frames per segment.
    pub frames: Option<usize>,
    /// Keep at most this many points per scan.
    pub points_per_scan: Option<usize>,
    /// Observe only the first seconds of each segment.
    pub observe_first_s: Option<f64>,
    /// Refinement iterations (0: off).
    pub refine: Option<u64>,
    /// Marker placement prior weight (0: off; default the fit's, 0.2).
    pub placement: Option<f64>,
    /// Seed.
    pub seed: Option<u64>,
}

impl EntrySettings {
    /// These settings with the unset ones taken from `defaults`.
    pub fn or(&self, defaults: &EntrySettings) -> EntrySettings {
        EntrySettings {
            marker_set: self.marker_set.clone().or(defaults.marker_set.clone()),
            segments: self.segments.clone().or(defaults.segments.clone()),
            no_markers: self.no_markers.or(defaults.no_markers),
            no_scans: self.no_scans.or(defaults.no_scans),
            frames: self.frames.or(defaults.frames),
            points_per_scan: self.points_per_scan.or(defaults.points_per_scan),
            observe_first_s: self.observe_first_s.or(defaults.observe_first_s),
            refine: self.refine.or(defaults.refine),
            placement: self.placement.or(defaults.placement),
            seed: self.seed.or(defaults.seed),
        }
    }
}

/// One capture of a batch.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Entry {
    /// Output folder name under the batch's output.
    pub name: String,
    /// The capture folder.
    pub capture: PathBuf,
    /// Where in the manifest (line or entry number), for messages.
    pub place: String,
    /// Fit settings.
    pub settings: EntrySettings,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TomlManifest {
    #[serde(default)]
    defaults: EntrySettings,
    #[serde(default)]
    entry: Vec<toml::Table>,
}

/// An entry table: `capture`, an optional `name`, and settings.
fn toml_entry(
    mut t: toml::Table,
    path: &Path,
    place: &str,
) -> Result<(PathBuf, Option<String>, EntrySettings), ConfigError> {
    let bad = |m: String| ConfigError::format(path, place, m);
    let capture = match t.remove("capture") {
        Some(toml::Value::String(c)) => PathBuf::from(c),
        Some(_) => return Err(bad("capture must be a string (a path)".into())),
        None => return Err(bad("no capture".into())),
    };
    let name = match t.remove("name") {
        Some(toml::Value::String(n)) => Some(n),
        Some(_) => return Err(bad("name must be a string".into())),
        None => None,
    };
    let settings =
        EntrySettings::deserialize(toml::Value::Table(t)).map_err(|e| bad(toml_msg(&e)))?;
    Ok((capture, name, settings))
}

fn default_name(capture: &Path) -> String {
    capture
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Reads a manifest (TOML when the name ends in `.toml`, else a plain list).
///
/// # Errors
/// [`ConfigError`] naming the manifest and the line or entry: unreadable, malformed, an invalid
/// or duplicate name, a bad segment, no entries.
pub fn read_manifest(path: &Path) -> Result<Vec<Entry>, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::io(path, e))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let resolve = |p: &Path| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        }
    };
    let mut entries = Vec::new();
    if path.extension().is_some_and(|e| e == "toml") {
        let m: TomlManifest =
            toml::from_str(&text).map_err(|e| ConfigError::format(path, "", toml_msg(&e)))?;
        for (k, t) in m.entry.into_iter().enumerate() {
            let place = format!("entry {}", k + 1);
            let (capture, name, settings) = toml_entry(t, path, &place)?;
            let mut settings = settings.or(&m.defaults);
            if let Some(ms) = &settings.marker_set
                && ms.ends_with(".toml")
            {
                settings.marker_set = Some(resolve(Path::new(ms)).display().to_string());
            }
            entries.push(Entry {
                name: name.unwrap_or_else(|| default_name(&capture)),
                capture: resolve(&capture),
                place,
                settings,
            });
        }
    } else {
        for (k, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let capture = Path::new(line);
            entries.push(Entry {
                name: default_name(capture),
                capture: resolve(capture),
                place: format!("line {}", k + 1),
                settings: EntrySettings::default(),
            });
        }
    }
    if entries.is_empty() {
        return Err(ConfigError::format(path, "", "no entries").into());
    }
    let mut seen: std::collections::BTreeMap<String, String> = Default::default();
    for e in &entries {
        // The name becomes a folder: the segment-name rules apply.
        Segment::new(e.name.clone(), 0.0, 1.0).map_err(|m| {
            ConfigError::format(path, &e.place, m.replace("segment name", "entry name"))
        })?;
        if let Some(first) = seen.insert(e.name.clone(), e.place.clone()) {
            return Err(ConfigError::format(
                path,
                &e.place,
                format!(
                    "entry name {:?} is also the name of {first}: give one of them another `name`",
                    e.name
                ),
            )
            .into());
        }
        for (k, s) in e.settings.segments.iter().flatten().enumerate() {
            Segment::parse_cli(s, k + 1).map_err(|m| ConfigError::format(path, &e.place, m))?;
        }
    }
    Ok(entries)
}

/// A share of the entries: the `index`-th (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1-based index.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Self { index: 1, count: 1 }
    }
}

impl std::str::FromStr for Shard {
    type Err = Error;

    /// `I/N` with 1 ≤ I ≤ N.
    fn from_str(s: &str) -> Result<Self, Error> {
        let bad = || Error::Usage(format!("shard {s:?}: expected I/N with 1 <= I <= N"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl Shard {
    /// Whether the `k`-th entry (0-based, manifest order) belongs to this shard: entries are dealt
    /// round-robin, so every entry is in exactly one shard and shards differ by at most one entry.
    pub fn takes(&self, k: usize) -> bool {
        k % self.count == self.index - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_entry_exactly_once() {
        for n in 1..=7 {
            let shards: Vec<Shard> = (1..=n)
                .map(|i| format!("{i}/{n}").parse().unwrap())
                .collect();
            for k in 0..50 {
                assert_eq!(
                    shards.iter().filter(|s| s.takes(k)).count(),
                    1,
                    "{k} of {n}"
                );
            }
        }
        for bad in ["0/3", "4/3", "1/0", "x/2", "2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn manifests_resolve_paths_and_refuse_duplicates() {
        let d = tempfile::tempdir().unwrap();
        let list = d.path().join("day.txt");
        std::fs::write(
            &list,
            "# capture day\ntrial_01\n\n/abs/trial_02  # absolute\n",
        )
        .unwrap();
        let e = read_manifest(&list).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].capture, d.path().join("trial_01"));
        assert_eq!(e[1].capture, PathBuf::from("/abs/trial_02"));
        assert_eq!(
            (e[0].place.as_str(), e[1].name.as_str()),
            ("line 2", "trial_02")
        );
        let toml = d.path().join("day.toml");
        std::fs::write(
            &toml,
            "[defaults]\nno_scans = true\n[[entry]]\ncapture = \"a/t1\"\nframes = 20\n[[entry]]\ncapture = \"b/t2\"\nno_scans = false\nsegments = [\"0:1.2\"]\n",
        )
        .unwrap();
        let e = read_manifest(&toml).unwrap();
        assert_eq!(e[0].settings.no_scans, Some(true));
        assert_eq!(e[0].settings.frames, Some(20));
        assert_eq!(e[1].settings.no_scans, Some(false));
        std::fs::write(&list, "a/t1\nb/t1\n").unwrap();
        let err = read_manifest(&list).unwrap_err().to_string();
        assert!(err.contains("line 2") && err.contains("line 1"), "{err}");
        std::fs::write(&toml, "[[entry]]\ncapture = \"t\"\nsegments = [\"1:0\"]\n").unwrap();
        let err = read_manifest(&toml).unwrap_err().to_string();
        assert!(err.contains("entry 1"), "{err}");
        std::fs::write(&toml, "[[entry]]\ncapture = \"t\"\nbogus = 1\n").unwrap();
        assert!(read_manifest(&toml).is_err());
    }
}
