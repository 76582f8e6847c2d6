//! Anny's phenotype sliders (gender, age, muscle, weight, height, proportions) and the blend
//! weights they induce: every one of the 624 phenotype blendshapes is a product of up to six
//! piecewise-linear anchor weights (race fixed at 1/3 each, cup size and firmness at 0.5).

use std::collections::BTreeMap;
use std::fmt;

use crate::error::BodyError;
use crate::io::tensors::TensorFile;

/// The six phenotype sliders, in Anny's order.
pub const PHENOTYPE_LABELS: [&str; 6] =
    ["gender", "age", "muscle", "weight", "height", "proportions"];

/// Features whose anchors interpolate, in the order of the 26 variation weights (after race).
const FEATURES: [&str; 8] = [
    "gender",
    "age",
    "muscle",
    "weight",
    "height",
    "proportions",
    "cupsize",
    "firmness",
];
const ANCHOR_COUNTS: [usize; 8] = [2, 5, 3, 3, 2, 2, 3, 3];
/// Number of variation weights (3 race + the features' anchors).
const NUM_VARIATIONS: usize = 26;

/// Phenotype slider values (Anny's units: 0..1, age −1/3..1 where 0.77 ≈ 18 years, 0.83 ≈ 64 years).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phenotype {
    /// Values in [`PHENOTYPE_LABELS`] order.
    pub values: [f64; 6],
}

impl Default for Phenotype {
    /// Anny's neutral body: every slider at 0.5.
    fn default() -> Self {
        Self { values: [0.5; 6] }
    }
}

impl fmt::Display for Phenotype {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = PHENOTYPE_LABELS
            .iter()
            .zip(self.values)
            .map(|(l, v)| format!("{l}={v}"))
            .collect();
        write!(f, "{}", parts.join(","))
    }
}

impl Phenotype {
    /// A random adult (seeded): Anny age 0.77–0.93 (about 18–90 years), gender uniform,
    /// mid-range build and height.
    pub fn random_adult(seed: u64) -> Self {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut u = |a: f64, b: f64| a + (b - a) * rng.random::<f64>();
        Self {
            values: [
                u(0.0, 1.0),
                u(0.77, 0.93),
                u(0.2, 0.8),
                u(0.2, 0.8),
                u(0.15, 0.65),
                u(0.2, 0.8),
            ],
        }
    }

    /// Builds a phenotype from slider values.
    ///
    /// # Errors
    /// A message naming the slider when a value is out of range or not finite.
    pub fn new(values: [f64; 6]) -> Result<Self, String> {
        for (l, v) in PHENOTYPE_LABELS.iter().zip(values) {
            let lo = if *l == "age" { -1.0 / 3.0 } else { 0.0 };
            if !(v.is_finite() && v >= lo - 1e-9 && v <= 1.0 + 1e-9) {
                return Err(format!("phenotype {l}={v} is outside [{lo:.3}, 1]"));
            }
        }
        Ok(Self { values })
    }

    /// Parses `gender=0.2,age=0.8,…`; sliders not named stay at 0.5.
    ///
    /// # Errors
    /// Unknown names, repeated names, bad numbers, values out of range.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut values = [0.5; 6];
        let mut seen = BTreeMap::new();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| format!("phenotype entry {part:?} must be NAME=VALUE"))?;
            let k = k.trim();
            let i = PHENOTYPE_LABELS
                .iter()
                .position(|l| *l == k)
                .ok_or_else(|| {
                    format!(
                        "unknown phenotype {k:?} (expected one of {})",
                        PHENOTYPE_LABELS.join(", ")
                    )
                })?;
            if seen.insert(k.to_string(), ()).is_some() {
                return Err(format!("phenotype {k:?} given twice"));
            }
            values[i] = v
                .trim()
                .parse()
                .map_err(|_| format!("phenotype {k}: bad number {v:?}"))?;
        }
        Self::new(values)
    }
}

/// What turns a phenotype into the 624 blend weights.
#[derive(Debug, Clone)]
pub struct PhenotypeBasis {
    /// For each blendshape, up to 6 indices into the 26 variation weights (−1 = unused).
    pub rows: Vec<[i32; 6]>,
    /// Anchors of each feature, in [`FEATURES`] order.
    anchors: Vec<Vec<f64>>,
}

impl PhenotypeBasis {
    /// Reads `phenotype_rows` and `anchors_*` from a model file.
    ///
    /// # Errors
    /// Missing arrays, wrong shapes, invalid indices or anchors.
    pub fn load(t: &TensorFile) -> Result<Self, BodyError> {
        let n = t.shape("phenotype_rows")?.first().copied().unwrap_or(0);
        let raw = t.i32s("phenotype_rows", &[n, 6])?;
        let mut rows = Vec::with_capacity(n);
        for (k, r) in raw.chunks_exact(6).enumerate() {
            if r.iter().any(|&x| x < -1 || x >= NUM_VARIATIONS as i32) {
                return Err(BodyError::format(
                    t.path(),
                    format!("phenotype_rows[{k}]"),
                    "index outside the 26 variation weights",
                ));
            }
            rows.push([r[0], r[1], r[2], r[3], r[4], r[5]]);
        }
        let mut anchors = Vec::new();
        for (f, count) in FEATURES.iter().zip(ANCHOR_COUNTS) {
            let name = format!("anchors_{f}");
            let a: Vec<f64> = t
                .f32s(&name, &[count])?
                .into_iter()
                .map(f64::from)
                .collect();
            if a.windows(2).any(|w| w[1] <= w[0]) {
                return Err(BodyError::format(t.path(), name, "anchors must increase"));
            }
            anchors.push(a);
        }
        Ok(Self { rows, anchors })
    }

    /// Number of phenotype blendshapes.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The 26 variation weights of a phenotype (race 1/3 each; cup size and firmness at 0.5).
    fn variations(&self, ph: &Phenotype) -> [f64; NUM_VARIATIONS] {
        let mut out = [0.0; NUM_VARIATIONS];
        out[..3].fill(1.0 / 3.0);
        let mut at = 3;
        for (fi, f) in FEATURES.iter().enumerate() {
            let value = PHENOTYPE_LABELS
                .iter()
                .position(|l| l == f)
                .map_or(0.5, |i| ph.values[i]);
            let a = &self.anchors[fi];
            let v = value.clamp(a[0], a[a.len() - 1]);
            // searchsorted(side="left"), clamped to [1, n-1], as Anny does.
            let idx = a
                .iter()
                .position(|&x| x >= v)
                .unwrap_or(a.len())
                .clamp(1, a.len() - 1);
            let alpha = (v - a[idx - 1]) / (a[idx] - a[idx - 1]);
            out[at + idx - 1] = 1.0 - alpha;
            out[at + idx] = alpha;
            at += a.len();
        }
        out
    }

    /// The blend weight of every phenotype blendshape.
    pub fn blend_weights(&self, ph: &Phenotype) -> Vec<f64> {
        let var = self.variations(ph);
        self.rows
            .iter()
            .map(|r| {
                r.iter()
                    .filter(|&&i| i >= 0)
                    .map(|&i| var[i as usize])
                    .product()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_phenotypes() {
        let p = Phenotype::parse("gender=0.2, age=0.8").unwrap();
        assert_eq!(p.values, [0.2, 0.8, 0.5, 0.5, 0.5, 0.5]);
        assert!(
            Phenotype::parse("gendre=0.2")
                .unwrap_err()
                .contains("unknown phenotype")
        );
        assert!(
            Phenotype::parse("height=1.5")
                .unwrap_err()
                .contains("height=1.5")
        );
        assert!(Phenotype::parse("age=-0.3").is_ok());
        assert!(
            Phenotype::parse("age=x")
                .unwrap_err()
                .contains("bad number")
        );
        assert!(
            Phenotype::parse("age=0.1,age=0.2")
                .unwrap_err()
                .contains("twice")
        );
    }
}
