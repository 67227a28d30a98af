//! Runs several subcommands make: a sweep's runs on a thread pool with a progress bar,
//! and a trace or a collocation written as MODEL.md's CSV.

use crate::paths::OutFile;
use anyhow::{Context, Result, bail};
use slung::pipeline::{PipelineError, RunOutcome, SweepSettings, run_design};
use slung::sim::Trace;
use slung::trajectory::Trajectory;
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

/// MODEL.md's CSV of the solution sampled every `dt`.
pub fn write_dircol(
    team: &Team,
    sol: &slung::trajopt::DircolSolution,
    path: &OutFile,
    dt: f64,
    env: Option<&slung::world::Environment>,
) -> Result<()> {
    let lay = team.layout();
    let t = &sol.trajectory;
    let mut header = slung::io::trajectory_header(lay);
    if env.is_some() {
        header.push(slung::world::CLEARANCE_COLUMN.to_string());
    }
    let mut text = header.join(",");
    text.push('\n');
    let count = ((t.end() - t.start()) / dt).round().max(1.0) as usize;
    let (mut x, mut u) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
    for k in 0..=count {
        let time = (t.start() + k as f64 * dt).min(t.end());
        t.state_input(time, &mut x, &mut u);
        let tensions = team.tensions(&x);
        let clearance =
            env.map(|e| slung::world::least_clearance(team, e, &x).map_or(f64::INFINITY, |c| c.value));
        let row: Vec<String> = std::iter::once(time)
            .chain(x.iter().copied())
            .chain(u.iter().copied())
            .chain(tensions)
            .chain(clearance)
            .map(|v| slung::numfmt::Num(v).to_string())
            .collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    path.write_str(&text)
}
