//! Runs several subcommands make: a sweep's runs on a thread pool with a progress bar,
//! and a trace written as MODEL.md's CSV.

use crate::paths::OutFile;
use anyhow::{Context, Result, bail};
use slung::pipeline::{PipelineError, RunOutcome, SweepSettings, run_design};
use slung::sim::Trace;
use slung::{Design, Reference, Team};
use std::sync::atomic::{AtomicU64, Ordering};

/// Most worker threads of a sweep.
const MAX_THREADS: usize = 1024;

/// Writes a trace as MODEL.md's CSV to `out` (staged: see `paths`).
pub fn write_trace(trace: &Trace, out: &OutFile) -> Result<()> {
    out.write(|w| Ok(trace.write_csv(w)?))
}

/// Runs a sweep's `runs` of `design` on a pool of `threads` (all cores when `None`), with
/// a progress bar on a terminal; flies `truth` when given. Returns the outcomes and the
/// wall time (s) of every NMPC control step.
pub fn run_sweep(
    truth: Option<&Team>,
    reference: &Reference,
    design: &Design,
    settings: &SweepSettings,
    runs: &[usize],
    threads: Option<usize>,
    label: &str,
) -> Result<(Vec<RunOutcome>, Vec<f64>)> {
    in_pool(threads, runs.len(), label, |tick| {
        run_design(truth, reference, design, settings, runs, Some(tick))
    })
}

/// Runs `work` on a pool of `threads` (default: all cores) with a progress bar of
/// `total` runs that `work` ticks once per run.
fn in_pool<T: Send>(
    threads: Option<usize>,
    total: usize,
    label: &str,
    work: impl FnOnce(&(dyn Fn() + Sync)) -> Result<T, PipelineError> + Send,
) -> Result<T> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        if !(1..=MAX_THREADS).contains(&t) {
            bail!("--threads must be from 1 to {MAX_THREADS}, got {t}");
        }
        builder = builder.num_threads(t);
    }
    let pool = builder.build().context("thread pool")?;
    let bar = crate::progress::bar(total, label, "runs");
    let done = AtomicU64::new(0);
    let tick = || {
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        bar.set_position(d);
    };
    let out = pool.install(|| work(&tick))?;
    bar.finish_and_clear();
    Ok(out)
}
