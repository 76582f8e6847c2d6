//! `eval recon`: reconstruction of the test split — mean vertex error per sequence (mm; median,
//! quartiles, 95th percentile), joint error, timestamp and duration error — for the PCA baseline,
//! the decoders given, and the temporal basis alone (its truncation floor).

use burn::tensor::{Device, Tensor, TensorData};
use serde::Serialize;

use crate::body::lbs::BodyTensors;
use crate::body::model::{BodyModel, NUM_BETAS};
use crate::decoder::model::Cvae;
use crate::decoder::pca::Pca;
use crate::decoder::train::chi_to_pose;
use crate::error::Error;
use crate::math::quantile;
use crate::motion::chi::{CHI_DIM, MAX_DURATION_S, NUM_SLOTS};
use crate::motion::dataset::Dataset;

/// Error statistics of one method.
#[derive(Debug, Clone, Serialize)]
pub struct ReconRow {
    /// Method.
    pub method: String,
    /// Per-sequence mean vertex error (mm): median.
    pub vertex_median_mm: f64,
    /// First quartile.
    pub vertex_q1_mm: f64,
    /// Third quartile.
    pub vertex_q3_mm: f64,
    /// 95th percentile.
    pub vertex_p95_mm: f64,
    /// Mean over sequences.
    pub vertex_mean_mm: f64,
    /// Per-sequence mean joint error (mm): median.
    pub joint_median_mm: f64,
    /// Mean absolute timestamp error (ms).
    pub time_mean_ms: f64,
    /// Mean absolute duration error (ms).
    pub duration_mean_ms: f64,
}

fn beta_tensor(d: &Dataset, idx: &[usize], device: &Device) -> Tensor<2> {
    let v: Vec<f32> = idx.iter().flat_map(|&i| d.beta_of(i)).collect();
    Tensor::from_data(TensorData::new(v, [idx.len(), NUM_BETAS]), device)
}

fn chi_tensor(d: &Dataset, idx: &[usize], device: &Device) -> Tensor<3> {
    let v: Vec<f32> = idx.iter().flat_map(|&i| d.chi_of(i).to_vec()).collect();
    Tensor::from_data(TensorData::new(v, [idx.len(), NUM_SLOTS, CHI_DIM]), device)
}

/// Per-sequence vertex and joint errors (m) and time errors (s) of `pred` against `truth`.
fn errors(
    body: &BodyTensors,
    joints_body: &BodyTensors,
    pred: Tensor<3>,
    truth: Tensor<3>,
    beta: Tensor<2>,
) -> Vec<[f64; 4]> {
    let [b, _, _] = pred.dims();
    let mesh = |chi: Tensor<3>, bt: &BodyTensors| {
        let (r, t) = chi_to_pose(chi);
        bt.forward_batch(r, t, beta.clone(), NUM_SLOTS)
    };
    let dist = |a: Tensor<4>, c: Tensor<4>| {
        let d = ((a - c).powf_scalar(2.0).sum_dim(3)).sqrt(); // [B, T, P, 1]
        d.mean_dim(2)
            .mean_dim(1)
            .reshape([b])
            .into_data()
            .try_to_vec::<f32>()
            .unwrap_or_default()
    };
    let v = dist(mesh(pred.clone(), body), mesh(truth.clone(), body));
    let j = dist(
        mesh(pred.clone(), joints_body),
        mesh(truth.clone(), joints_body),
    );
    let tp = pred
        .narrow(2, CHI_DIM - 1, 1)
        .reshape([b, NUM_SLOTS])
        .into_data()
        .try_to_vec::<f32>()
        .unwrap_or_default();
    let tt = truth
        .narrow(2, CHI_DIM - 1, 1)
        .reshape([b, NUM_SLOTS])
        .into_data()
        .try_to_vec::<f32>()
        .unwrap_or_default();
    (0..b)
        .map(|i| {
            let ts = (0..NUM_SLOTS)
                .map(|k| {
                    ((tp[i * NUM_SLOTS + k] - tt[i * NUM_SLOTS + k]) * MAX_DURATION_S).abs() as f64
                })
                .sum::<f64>()
                / NUM_SLOTS as f64;
            let dur = ((tp[i * NUM_SLOTS + NUM_SLOTS - 1] - tt[i * NUM_SLOTS + NUM_SLOTS - 1])
                * MAX_DURATION_S)
                .abs() as f64;
            [v[i] as f64, j[i] as f64, ts, dur]
        })
        .collect()
}

/// A reconstruction method under test.
pub enum Method<'a> {
    /// The temporal basis alone (projection and expansion).
    Basis(&'a Cvae),
    /// PCA with the true β.
    Pca(&'a Pca),
    /// A CVAE: encoder mean, decoder with the true β.
    Decoder(&'a Cvae),
}

/// Evaluates methods on dataset rows.
///
/// # Errors
/// The embedded body model does not load (a broken build).
pub fn evaluate(
    d: &Dataset,
    idx: &[usize],
    methods: &[(String, Method)],
    device: &Device,
    progress: &dyn Fn(usize),
) -> Result<Vec<ReconRow>, Error> {
    let model = BodyModel::shipped()?;
    let body = BodyTensors::new(&model, device);
    // Joints are skinned as the rest joints themselves (one-hot weights).
    let joints_body = BodyTensors::joints_only(&model, device);
    let mut out = Vec::new();
    for (name, m) in methods {
        let mut per: Vec<[f64; 4]> = Vec::with_capacity(idx.len());
        for chunk in idx.chunks(8) {
            let truth = chi_tensor(d, chunk, device);
            let beta = beta_tensor(d, chunk, device);
            let pred = match m {
                Method::Basis(c) => c.expand(c.project(truth.clone())),
                Method::Pca(p) => p.reconstruct(d, chunk, device),
                Method::Decoder(c) => {
                    let (mu, _) = c.encode(truth.clone());
                    c.decode(mu, beta.clone())
                }
            };
            per.extend(errors(&body, &joints_body, pred, truth, beta));
            progress(per.len());
        }
        let col = |k: usize| per.iter().map(|e| e[k] * 1000.0).collect::<Vec<f64>>();
        let v = col(0);
        let q = |x: &[f64], f: f64| quantile(x, f).unwrap_or(f64::NAN);
        out.push(ReconRow {
            method: name.clone(),
            vertex_median_mm: q(&v, 0.5),
            vertex_q1_mm: q(&v, 0.25),
            vertex_q3_mm: q(&v, 0.75),
            vertex_p95_mm: q(&v, 0.95),
            vertex_mean_mm: v.iter().sum::<f64>() / v.len().max(1) as f64,
            joint_median_mm: q(&col(1), 0.5),
            time_mean_ms: col(2).iter().sum::<f64>() / v.len().max(1) as f64,
            duration_mean_ms: col(3).iter().sum::<f64>() / v.len().max(1) as f64,
        });
    }
    Ok(out)
}

/// The table as text.
pub fn table(rows: &[ReconRow], count: usize) -> String {
    use std::fmt::Write as _;
    let mut s = format!("reconstruction of {count} test sequences (per-sequence mean errors)\n");
    let _ = writeln!(
        s,
        "{:<26} {:>9} {:>9} {:>9} {:>9} {:>9} {:>11} {:>9} {:>10}",
        "method",
        "vtx med",
        "vtx q1",
        "vtx q3",
        "vtx p95",
        "vtx mean",
        "joint med",
        "time ms",
        "dur ms"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<26} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>11.1} {:>9.1} {:>10.1}",
            r.method,
            r.vertex_median_mm,
            r.vertex_q1_mm,
            r.vertex_q3_mm,
            r.vertex_p95_mm,
            r.vertex_mean_mm,
            r.joint_median_mm,
            r.time_mean_ms,
            r.duration_mean_ms
        );
    }
    s.push_str("(mm unless noted; vertex = mean over 100 slots × 6933 vertices; decoders use the encoder mean and the true β; PCA uses the true β)\n");
    s
}

/// A decoder to compare: a label and a folder (`shipped` for the embedded decoder).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecoderSpec {
    /// Label in the table.
    pub label: String,
    /// Folder, or `None` for the shipped decoder.
    pub dir: Option<std::path::PathBuf>,
}

impl std::str::FromStr for DecoderSpec {
    type Err = Error;

    /// `LABEL=DIR`, `DIR`, or `shipped`.
    fn from_str(s: &str) -> Result<Self, Error> {
        if s.is_empty() {
            return Err(Error::Usage("empty decoder".into()));
        }
        let (label, dir) = s.split_once('=').unwrap_or((s, s));
        Ok(Self {
            label: label.to_string(),
            dir: (dir != "shipped").then(|| std::path::PathBuf::from(dir)),
        })
    }
}

/// `eval recon`: the PCA baseline (72 components, true β), every decoder, and the temporal basis
/// alone on the first `max` test segments of a dataset of the given origin; `progress(done)`
/// while it runs. Returns the rows and the number of segments.
///
/// # Errors
/// An unreadable dataset or decoder.
pub fn recon(
    dataset: &std::path::Path,
    decoders: &[DecoderSpec],
    max: Option<usize>,
    origin: crate::motion::dataset::Origin,
    progress: &dyn Fn(usize, usize),
) -> Result<(Vec<ReconRow>, usize), Error> {
    let device = crate::backend::device();
    let d = Dataset::load(dataset)?;
    let mut test = d.test_of(origin, dataset)?;
    if let Some(m) = max {
        test.truncate(m);
    }
    let t0 = std::time::Instant::now();
    let train = d.split(false);
    if train.len() < 2 {
        return Err(Error::Usage(format!(
            "{}: the PCA baseline needs at least 2 training segments, the dataset has {}",
            dataset.display(),
            train.len()
        )));
    }
    let pca = Pca::fit(&d, &train, 72, 1, &device);
    tracing::info!("PCA fitted in {:.1} s", t0.elapsed().as_secs_f64());
    let shipped = [DecoderSpec {
        label: "decoder (shipped)".into(),
        dir: None,
    }];
    let specs = if decoders.is_empty() {
        &shipped[..]
    } else {
        decoders
    };
    let mut loaded = Vec::new();
    for s in specs {
        loaded.push((
            s.label.clone(),
            crate::decoder::load::load_or_shipped(s.dir.as_deref(), &device)?,
        ));
    }
    let mut methods: Vec<(String, Method)> =
        vec![(format!("PCA ({}, true β)", pca.dim()), Method::Pca(&pca))];
    for (l, m) in &loaded {
        methods.push((l.clone(), Method::Decoder(m)));
    }
    if let Some((_, m)) = loaded.first() {
        methods.push((
            format!("DCT basis alone (K={})", m.config.basis),
            Method::Basis(m),
        ));
    }
    let total = test.len() * methods.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let rows = evaluate(&d, &test, &methods, &device, &|_| {
        let n = done.fetch_add(8, std::sync::atomic::Ordering::Relaxed) + 8;
        progress(n.min(total), total);
    })?;
    Ok((rows, test.len()))
}
