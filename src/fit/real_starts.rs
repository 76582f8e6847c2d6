//! Real starts: χ of real gait cycles of the decoder's training split, whose codes seed the fit
//! beside the start library's generated gaits ([`crate::fit::start_library`]).
//!
//! The start library's gaits come from the gait generator; real people swing a leg and carry the
//! pelvis differently, and from a handful of frames the latent fit stays near the gait it starts
//! from. With the first [`PER_CLIP`] training cycles of each real clip added to the starts (from
//! markers at fewer than [`REAL_STARTS_SLOTS`] slots), the 16
//! real held-out test cycles (CMU subjects 07 and 09, never in training) completed from 5 frames
//! with 10,000 points and markers went 24.0 → 22.2 mm mean per-vertex error (docs/method.md,
//! Completion). Only training cycles are taken, so the test subjects stay unseen.
//!
//! Shipped in `models/motion/real_starts.safetensors` (embedded): each cycle's χ on the first
//! [`COSINES`] orthonormal DCT-II cosines over the 100 slots (the decoder's encoder reads the
//! first 20; a χ is read back as its cosines' sum), and the cycles' clips in the metadata.
//! `cargo run --release --example real_starts -- DATASET` writes it from the dataset the
//! decoder was trained on (the docs/method.md's `dataset build` command).

use std::path::Path;
use std::sync::OnceLock;

use crate::decoder::model::dct_basis;
use crate::error::Error;
use crate::io::tensors::TensorFile;
use crate::motion::chi::{CHI_DIM, NUM_SLOTS};
use crate::motion::dataset::Dataset;

/// Training cycles taken from each real clip (the first in the dataset's order). Measured:
/// docs/experiments/2026-12-fit-constants.md.
pub const PER_CLIP: usize = 6;
/// Real starts join when the fit starts from markers and fewer slots than this carry data.
/// Measured: docs/experiments/2026-12-fit-constants.md.
pub const REAL_STARTS_SLOTS: usize = 10;
/// Cosines kept per χ channel.
pub const COSINES: usize = 32;

/// The shipped file, embedded.
static SHIPPED: &[u8] = include_bytes!("../../models/motion/real_starts.safetensors");
/// Its name in messages.
const SHIPPED_NAME: &str = "models/motion/real_starts.safetensors (embedded)";

/// Real starts: each cycle's cosine coefficients (`[COSINES × CHI_DIM]`) and its clip.
#[derive(Debug, Clone, PartialEq)]
pub struct RealStarts {
    /// Coefficients per cycle, cosine-major.
    pub coefficients: Vec<Vec<f32>>,
    /// The clip (dataset source, `real:<clip>`) of each cycle.
    pub sources: Vec<String>,
}

/// χ `[NUM_SLOTS × CHI_DIM]` → its first [`COSINES`] cosine coefficients `[COSINES × CHI_DIM]`.
pub fn project(chi: &[f32]) -> Vec<f32> {
    let basis = dct_basis(COSINES);
    let mut out = vec![0.0f32; COSINES * CHI_DIM];
    for (i, b) in basis.chunks_exact(NUM_SLOTS).enumerate() {
        for (t, w) in b.iter().enumerate() {
            for d in 0..CHI_DIM {
                out[i * CHI_DIM + d] += w * chi[t * CHI_DIM + d];
            }
        }
    }
    out
}

/// Coefficients `[COSINES × CHI_DIM]` → χ `[NUM_SLOTS × CHI_DIM]`.
pub fn reconstruct(coefficients: &[f32]) -> Vec<f32> {
    let basis = dct_basis(COSINES);
    let mut chi = vec![0.0f32; NUM_SLOTS * CHI_DIM];
    for (i, b) in basis.chunks_exact(NUM_SLOTS).enumerate() {
        for (t, w) in b.iter().enumerate() {
            for d in 0..CHI_DIM {
                chi[t * CHI_DIM + d] += w * coefficients[i * CHI_DIM + d];
            }
        }
    }
    chi
}

/// The first [`PER_CLIP`] training cycles of every real clip of `dataset`, clips in name order.
///
/// # Errors
/// A dataset without real training cycles.
pub fn build(dataset: &Dataset) -> Result<RealStarts, Error> {
    let mut by_clip: std::collections::BTreeMap<&str, Vec<usize>> = Default::default();
    for i in dataset.split(false) {
        let m = &dataset.meta[i];
        if m.is_real() {
            let rows = by_clip.entry(m.source.as_str()).or_default();
            if rows.len() < PER_CLIP {
                rows.push(i);
            }
        }
    }
    if by_clip.is_empty() {
        return Err(Error::Usage(
            "the dataset has no real training cycles (build it with --real-bvh)".into(),
        ));
    }
    let mut out = RealStarts {
        coefficients: Vec::new(),
        sources: Vec::new(),
    };
    for (clip, rows) in by_clip {
        for i in rows {
            out.coefficients.push(project(dataset.chi_of(i)));
            out.sources.push(clip.to_string());
        }
    }
    Ok(out)
}

/// The starts as a safetensors file (array `coefficients`, `[n, COSINES, CHI_DIM]`; metadata
/// `sources`, the clips joined by commas).
///
/// # Errors
/// An encoding failure.
pub fn to_bytes(starts: &RealStarts) -> Result<Vec<u8>, Error> {
    let meta = std::collections::HashMap::from([("sources".to_string(), starts.sources.join(","))]);
    crate::fit::start_library::f32_rows_to_bytes(
        "real starts",
        "coefficients",
        &starts.coefficients,
        &[COSINES, CHI_DIM],
        Some(meta),
    )
}

/// Parses a real-starts file.
///
/// # Errors
/// A file that is not one: another array shape, non-finite values, or metadata that does not
/// name one clip per cycle.
pub fn parse(bytes: &[u8], path: &Path) -> Result<RealStarts, Error> {
    let t = TensorFile::parse(bytes, path)?;
    let shape = t.shape("coefficients")?;
    let n = shape.first().copied().unwrap_or(0);
    let c = t.f32s("coefficients", &[n, COSINES, CHI_DIM])?;
    let sources: Vec<String> = safetensors::SafeTensors::read_metadata(bytes)
        .ok()
        .and_then(|(_, m)| m.metadata().as_ref()?.get("sources").cloned())
        .map(|s| s.split(',').map(str::to_string).collect())
        .unwrap_or_default();
    if sources.len() != n {
        return Err(crate::error::BodyError::format(
            path,
            "metadata sources",
            format!("{} clips for {n} cycles", sources.len()),
        )
        .into());
    }
    Ok(RealStarts {
        coefficients: c
            .chunks_exact(COSINES * CHI_DIM)
            .map(<[f32]>::to_vec)
            .collect(),
        sources,
    })
}

/// χ of the shipped real starts (parsed once per process).
///
/// # Errors
/// Only if the embedded file is corrupt (a build problem).
pub fn shipped() -> Result<&'static [Vec<f32>], Error> {
    static CHI: OnceLock<Vec<Vec<f32>>> = OnceLock::new();
    if let Some(c) = CHI.get() {
        return Ok(c);
    }
    let starts = parse(SHIPPED, Path::new(SHIPPED_NAME))?;
    let chi = starts.coefficients.iter().map(|c| reconstruct(c)).collect();
    Ok(CHI.get_or_init(|| chi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::dataset::SegmentMeta;

    fn meta(source: &str, test: bool) -> SegmentMeta {
        serde_json::from_value(serde_json::json!({
            "source": source, "motion_type": "walk", "speed_m_s": 1.0, "duration_s": 1.0,
            "skate_mm": 0.0, "skate_5mm": 0.0, "test": test, "subject": 0, "params": null
        }))
        .unwrap()
    }

    #[test]
    fn the_first_training_cycles_of_each_real_clip_are_taken() {
        // 3 clips: b (9 training cycles), a (2, one test cycle between), generated rows; a test
        // clip c. Each row's χ is its index, so the picked rows can be read back.
        let mut rows = Vec::new();
        for i in 0..9 {
            rows.push(meta("real:b", false));
            if i == 1 {
                rows.push(meta("real:a", false));
                rows.push(meta("real:a", true));
                rows.push(meta("generated", false));
            }
        }
        rows.push(meta("real:a", false));
        rows.push(meta("real:c", true));
        let n = rows.len();
        let chi: Vec<f32> = (0..n)
            .flat_map(|i| std::iter::repeat_n(i as f32, NUM_SLOTS * CHI_DIM))
            .collect();
        let ds = Dataset {
            chi,
            beta: vec![0.0; n * 8],
            meta: rows,
        };
        let s = build(&ds).unwrap();
        let mut want = vec!["real:a"; 2];
        want.extend(vec!["real:b"; PER_CLIP]);
        assert_eq!(s.sources, want);
        // Constant χ lives in the first cosine alone and comes back exactly.
        let picked: Vec<f32> = s
            .coefficients
            .iter()
            .map(|c| (reconstruct(c)[7 * CHI_DIM + 3] * 1e3).round() / 1e3)
            .collect();
        assert_eq!(picked, [2.0, 12.0, 0.0, 1.0, 5.0, 6.0, 7.0, 8.0]);
        let back = parse(&to_bytes(&s).unwrap(), Path::new("memory")).unwrap();
        assert_eq!(back, s);
        let generated = Dataset {
            meta: vec![meta("generated", false)],
            chi: vec![0.0; NUM_SLOTS * CHI_DIM],
            beta: vec![0.0; 8],
        };
        assert!(build(&generated).is_err());
    }

    #[test]
    fn the_shipped_starts_are_real_training_cycles_of_smooth_motion() {
        let s = parse(SHIPPED, Path::new(SHIPPED_NAME)).unwrap();
        assert!(s.coefficients.len() >= 100, "{}", s.coefficients.len());
        // Never a test subject's clip (CMU 07 and 09) nor a clip not cleared for shipped models.
        for src in &s.sources {
            let clip = src.strip_prefix("real:").expect(src);
            let subject = crate::motion::dataset::cmu_subject(clip);
            assert!(!matches!(subject, Some(7 | 9)), "{src}");
            assert!(
                !clip.starts_with("dataset-") && !clip.starts_with("sfu"),
                "{src}"
            );
        }
        // A cycle's time channel rises over the slots (the last χ channel).
        for chi in shipped().unwrap() {
            let t = |k: usize| chi[k * CHI_DIM + CHI_DIM - 1];
            assert!(t(99) > t(0) && t(50) > t(0) && t(99) > t(50));
        }
    }
}
