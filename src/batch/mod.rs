//! `complete4d batch`: a capture day. The captures of a manifest ([`manifest`]) are fitted one
//! entry per output folder `OUT/<name>/`, each written under a hidden name and renamed when
//! complete, with a completion marker ([`DONE_MARKER`]) inside: a rerun skips finished entries,
//! so a killed batch resumes where it stopped; a failed entry is reported and the others go on.
//! `--shard I/N` takes every N-th entry (round robin, manifest order), so that a SLURM job array
//! or GNU parallel shares the work with no scheduler of ours; `--jobs J` fits J entries at once,
//! each on its own pool of `--threads T` threads.

pub(crate) mod manifest;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use crate::body::model::BodyModel;
use crate::capture::Segment;
use crate::error::{Error, WriteError};
use crate::fit::FitOptions;
use crate::io::atomic::{Replace, write_bytes_atomic, write_dir_atomic};
use crate::pipeline::{FitJob, run_fit_with};

pub use manifest::{Entry, EntrySettings, Shard, read_manifest};

/// The completion marker inside a finished entry's folder.
pub const DONE_MARKER: &str = "batch_entry.json";

/// What `complete4d batch` does.
#[derive(Debug, Clone)]
pub struct BatchJob {
    /// The manifest.
    pub manifest: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// This process's share of the entries.
    pub shard: Shard,
    /// Entries fitted at once.
    pub jobs: usize,
    /// Threads per entry.
    pub threads: usize,
    /// Decoder folder (else the shipped decoder).
    pub decoder: Option<PathBuf>,
}

/// How an entry ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Fitted in this run.
    Done,
    /// Finished by an earlier run (its marker is there); not touched.
    AlreadyDone,
    /// Failed; its folder was not written (a rerun tries again).
    Failed,
}

/// One entry's outcome.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EntryOutcome {
    /// Entry name (its folder under OUT).
    pub name: String,
    /// Capture folder.
    pub capture: PathBuf,
    /// Status.
    pub status: Status,
    /// Wall time of the fit (s; of the earlier run for `already_done`).
    pub seconds: f64,
    /// Segments fitted.
    pub segments: usize,
    /// Mean marker residual over the segments (mm).
    pub marker_residual_mm: Option<f64>,
    /// Mean scan-to-mesh distance over the segments (mm).
    pub scan_residual_mm: Option<f64>,
    /// Why it failed.
    pub error: Option<String>,
}

/// A batch run's summary (also written as JSON under OUT).
#[derive(Debug, Clone, Serialize)]
pub struct BatchSummary {
    /// The manifest.
    pub manifest: PathBuf,
    /// Shard `[index, count]`.
    pub shard: [usize; 2],
    /// Entries of the manifest (all shards).
    pub manifest_entries: usize,
    /// This shard's entries, in manifest order.
    pub entries: Vec<EntryOutcome>,
    /// Wall time of the run (s).
    pub seconds: f64,
    /// Segments fitted in this run per minute of wall time.
    pub segments_per_minute: f64,
    /// Where the summary was written.
    pub summary_file: PathBuf,
}

impl BatchSummary {
    /// Entries that failed.
    pub fn failed(&self) -> usize {
        self.entries
            .iter()
            .filter(|e| e.status == Status::Failed)
            .count()
    }

    /// The summary as a table.
    pub fn table(&self) -> String {
        use std::fmt::Write as _;
        let mut s = format!(
            "{:<28} {:<12} {:>9} {:>9} {:>11} {:>10}\n",
            "entry", "status", "segments", "time s", "markers mm", "scans mm"
        );
        let mm = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
        for e in &self.entries {
            let status = match e.status {
                Status::Done => "done",
                Status::AlreadyDone => "already done",
                Status::Failed => "FAILED",
            };
            let _ = writeln!(
                s,
                "{:<28} {:<12} {:>9} {:>9.1} {:>11} {:>10}",
                e.name,
                status,
                e.segments,
                e.seconds,
                mm(e.marker_residual_mm),
                mm(e.scan_residual_mm)
            );
            if let Some(err) = &e.error {
                let _ = writeln!(s, "  {err}");
            }
        }
        let _ = writeln!(
            s,
            "shard {}/{}: {} of {} entries, {} failed, {:.1} s, {:.2} segments per minute",
            self.shard[0],
            self.shard[1],
            self.entries.len(),
            self.manifest_entries,
            self.failed(),
            self.seconds,
            self.segments_per_minute
        );
        s
    }
}

fn options_for(e: &Entry) -> Result<(FitOptions, Vec<Segment>), Error> {
    let s = &e.settings;
    let segments = s
        .segments
        .iter()
        .flatten()
        .enumerate()
        .map(|(k, t)| Segment::parse_cli(t, k + 1))
        .collect::<Result<Vec<_>, _>>()
        .map_err(Error::Usage)?;
    let seed = s.seed.unwrap_or(1);
    let selection = crate::capture::resample::DataSelection {
        scans: !s.no_scans.unwrap_or(false),
        markers: !s.no_markers.unwrap_or(false),
        frames: s.frames,
        points_per_scan: s.points_per_scan,
        observe_first_s: s.observe_first_s,
        seed,
    };
    let mut o = FitOptions {
        seed,
        ..Default::default()
    };
    o.markers.set = s.marker_set.clone();
    let mut o = o.with_selection(selection)?;
    if let Some(r) = s.refine {
        o = o.with_refine_iters(r);
    }
    if let Some(p) = s.placement {
        o = o.with_placement(p)?;
    }
    Ok((o, segments))
}

/// Fits one entry into `out/<name>/` (atomically, with its marker).
fn run_entry(
    e: &Entry,
    out: &Path,
    decoder: &crate::decoder::Cvae,
    model: &BodyModel,
) -> Result<EntryOutcome, Error> {
    let t0 = std::time::Instant::now();
    let (options, segments) = options_for(e)?;
    write_dir_atomic(&out.join(&e.name), Replace::Ours, |tmp| {
        let job = FitJob {
            capture: e.capture.clone(),
            out: tmp.to_path_buf(),
            segments,
            options,
            decoder: None,
            rate_hz: None,
        };
        let outcomes = run_fit_with(&job, decoder, model, &|_, _, _| {})?.segments;
        let failed: Vec<String> = outcomes
            .iter()
            .filter_map(|o| o.error.as_ref().map(|err| format!("{}: {err}", o.name)))
            .collect();
        if !failed.is_empty() {
            return Err(Error::Segments {
                failed: failed.len(),
                total: outcomes.len(),
                details: failed.join("; "),
            });
        }
        let mean = |f: &dyn Fn(&crate::pipeline::SegmentOutcome) -> Option<f64>| {
            let v: Vec<f64> = outcomes.iter().filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let outcome = EntryOutcome {
            name: e.name.clone(),
            capture: e.capture.clone(),
            status: Status::Done,
            seconds: t0.elapsed().as_secs_f64(),
            segments: outcomes.len(),
            marker_residual_mm: mean(&|o| o.marker_residual_mm),
            scan_residual_mm: mean(&|o| o.scan_residual_mm),
            error: None,
        };
        let text = crate::error::to_json_pretty(&outcome, DONE_MARKER)?;
        write_bytes_atomic(&tmp.join(DONE_MARKER), text.as_bytes())?;
        Ok(outcome)
    })
}

/// An entry finished by an earlier run, from its marker.
fn finished(e: &Entry, out: &Path) -> Option<EntryOutcome> {
    let text = std::fs::read_to_string(out.join(&e.name).join(DONE_MARKER)).ok()?;
    let mut o: EntryOutcome = serde_json::from_str(&text).ok()?;
    o.status = Status::AlreadyDone;
    Some(o)
}

/// The shard's summary, written as `batch_summary.json` (`batch_summary.shard-I-of-N.json`).
fn write_summary(
    job: &BatchJob,
    manifest_entries: usize,
    entries: Vec<EntryOutcome>,
    t0: std::time::Instant,
) -> Result<BatchSummary, Error> {
    let seconds = t0.elapsed().as_secs_f64();
    let fitted: usize = entries
        .iter()
        .filter(|e| e.status == Status::Done)
        .map(|e| e.segments)
        .sum();
    let summary_file = if job.shard.count == 1 {
        job.out.join("batch_summary.json")
    } else {
        job.out.join(format!(
            "batch_summary.shard-{}-of-{}.json",
            job.shard.index, job.shard.count
        ))
    };
    let summary = BatchSummary {
        manifest: job.manifest.clone(),
        shard: [job.shard.index, job.shard.count],
        manifest_entries,
        entries,
        seconds,
        segments_per_minute: if seconds > 0.0 {
            60.0 * fitted as f64 / seconds
        } else {
            0.0
        },
        summary_file: summary_file.clone(),
    };
    let text = crate::error::to_json_pretty(&summary, "batch summary")?;
    write_bytes_atomic(&summary_file, text.as_bytes())?;
    Ok(summary)
}

/// Runs this shard of a batch; `progress(done, total, entry)` as entries finish.
///
/// # Errors
/// An unreadable or invalid manifest, bad job settings, an output folder that cannot be created,
/// a decoder that does not load. Entry failures are in the summary instead.
pub fn run_batch(
    job: &BatchJob,
    progress: &(dyn Fn(usize, usize, &str) + Sync),
) -> Result<BatchSummary, Error> {
    if job.jobs == 0 || job.threads == 0 {
        return Err(Error::Usage(format!(
            "jobs {} and threads {}: both must be at least 1",
            job.jobs, job.threads
        )));
    }
    let t0 = std::time::Instant::now();
    let all = read_manifest(&job.manifest)?;
    let mine: Vec<&Entry> = all
        .iter()
        .enumerate()
        .filter(|(k, _)| job.shard.takes(*k))
        .map(|(_, e)| e)
        .collect();
    std::fs::create_dir_all(&job.out).map_err(|source| WriteError {
        path: job.out.clone(),
        source,
    })?;
    // The decoder is loaded (and checked) once here; each worker loads its own copy.
    crate::decoder::load::load_or_shipped(
        job.decoder.as_deref(),
        &crate::backend::autodiff_device(),
    )?;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<EntryOutcome>>> = Mutex::new(vec![None; mine.len()]);
    let fail = |e: &Entry, t: std::time::Instant, err: String| EntryOutcome {
        name: e.name.clone(),
        capture: e.capture.clone(),
        status: Status::Failed,
        seconds: t.elapsed().as_secs_f64(),
        segments: 0,
        marker_residual_mm: None,
        scan_residual_mm: None,
        error: Some(err),
    };
    let worker = || -> Result<(), Error> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(job.threads)
            .build()
            .map_err(|e| Error::Usage(format!("a pool of {} threads: {e}", job.threads)))?;
        pool.install(|| -> Result<(), Error> {
            let device = crate::backend::autodiff_device();
            let decoder = crate::decoder::load::load_or_shipped(job.decoder.as_deref(), &device)?;
            let model = BodyModel::shipped()?;
            loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(e) = mine.get(i) else { break };
                let t = std::time::Instant::now();
                let outcome = match finished(e, &job.out) {
                    Some(o) => o,
                    None => {
                        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                            run_entry(e, &job.out, &decoder, &model)
                        }));
                        match r {
                            Ok(Ok(o)) => o,
                            Ok(Err(err)) => {
                                tracing::error!("{} ({}): {err:#}", e.name, e.place);
                                fail(e, t, err.to_string())
                            }
                            Err(_) => {
                                fail(e, t, "the fit stopped on an internal error (a bug)".into())
                            }
                        }
                    }
                };
                if let Ok(mut r) = results.lock() {
                    r[i] = Some(outcome);
                }
                progress(done.fetch_add(1, Ordering::SeqCst) + 1, mine.len(), &e.name);
            }
            Ok(())
        })
    };
    let n_workers = job.jobs.min(mine.len()).max(1);
    let worker_results: Vec<Result<(), Error>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..n_workers).map(|_| s.spawn(worker)).collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(Err(Error::Worker("batch"))))
            .collect()
    });
    for r in worker_results {
        r?;
    }
    let entries: Vec<EntryOutcome> = results
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .zip(&mine)
        .map(|(o, e)| o.unwrap_or_else(|| fail(e, t0, "not run".into())))
        .collect();
    write_summary(job, all.len(), entries, t0)
}
