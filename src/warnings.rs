//! Collects partial failures (a skipped frame, a missing marker, a guessed unit) so that they land in
//! reports instead of being dropped silently.
//!
//! Every warning is also logged at `warn` level when it is pushed, once; the same warning pushed
//! again is kept once.

use serde::Serialize;

/// One thing that was skipped, guessed or looked suspicious.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Warning {
    /// Where it comes from: a file path, optionally with a place (`markers.c3d: POINT:UNITS`).
    pub source: String,
    /// What happened, in one sentence.
    pub message: String,
}

/// An ordered list of warnings; order is the order in which the pipeline met them (deterministic).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct Warnings(Vec<Warning>);

impl Warnings {
    /// An empty list.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records a warning and logs it; one already recorded (same source and message: a
    /// calibration's later pass over the same segment) is neither recorded nor logged again.
    pub fn push(&mut self, source: impl Into<String>, message: impl Into<String>) {
        let w = Warning {
            source: source.into(),
            message: message.into(),
        };
        if self.0.contains(&w) {
            return;
        }
        tracing::warn!("{}: {}", w.source, w.message);
        self.0.push(w);
    }

    /// Appends all warnings of `other` (already logged).
    pub fn extend(&mut self, other: Warnings) {
        self.0.extend(other.0);
    }

    /// The warnings, in order.
    pub fn as_slice(&self) -> &[Warning] {
        &self.0
    }

    /// Number of warnings.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// True when nothing was reported.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// True when some warning's message contains `needle` (for tests and callers that react).
    pub fn contains(&self, needle: &str) -> bool {
        self.0
            .iter()
            .any(|w| w.message.contains(needle) || w.source.contains(needle))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_warning_is_kept_once_in_order() {
        let mut w = Warnings::new();
        w.push("a.c3d", "gap filled");
        w.push("b.c3d", "gap filled");
        w.push("a.c3d", "gap filled");
        w.push("a.c3d", "label ignored");
        let got: Vec<(&str, &str)> = w
            .as_slice()
            .iter()
            .map(|x| (x.source.as_str(), x.message.as_str()))
            .collect();
        assert_eq!(
            got,
            [
                ("a.c3d", "gap filled"),
                ("b.c3d", "gap filled"),
                ("a.c3d", "label ignored")
            ]
        );
    }
}
