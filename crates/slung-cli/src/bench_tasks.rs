//! `slung bench-tasks DIR`: every task file of a directory planned (and flown, with
//! `--track`) one after another, one row each: the benchmark table.

use crate::paths::{InFile, OutFile};
use anyhow::{Context, Result, bail};
use slung::pipeline::{TASK_TABLE_HEADER, run_task, task_row};

#[derive(clap::Args)]
pub struct BenchTasksArgs {
    /// A directory of task files (`*.task.toml`, MODEL.md "Obstacles, clearance and
    /// tasks"), planned in name order; e.g. crates/slung/tests/data/dynobench.
    dir: InFile,
    /// Only the tasks whose file name contains this (repeatable).
    #[arg(long)]
    only: Vec<String>,
    /// Fly each solved plan by TVLQR in the hybrid simulator: solved then also means no
    /// contact and the load within 5 cm of the goal at the end.
    #[arg(long)]
    track: bool,
    #[command(flatten)]
    planner: crate::tasks::PlannerArgs,
    /// Where to write the table (CSV: task, n, solved, search and collocation times,
    /// motion duration, least clearance, tracking RMS, goal error, energy, failure).
    #[arg(long)]
    out: Option<OutFile>,
}

pub fn bench_tasks_cmd(a: &BenchTasksArgs) -> Result<()> {
    let settings = a.planner.settings()?;
    let mut files: Vec<_> = std::fs::read_dir(a.dir.path())
        .with_context(|| format!("reading the task directory {}", a.dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".task.toml"))
        .filter(|p| {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            a.only.is_empty() || a.only.iter().any(|o| name.contains(o.as_str()))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        bail!(
            "{} holds no task file (*.task.toml){}",
            a.dir,
            if a.only.is_empty() { "" } else { " matching --only" }
        );
    }
    if files.len() > 10_000 {
        bail!(
            "{} holds {} task files; at most 10,000 are run",
            a.dir,
            files.len()
        );
    }
    let mut table = String::from(TASK_TABLE_HEADER);
    table.push('\n');
    let (mut solved, mut times) = (0, Vec::new());
    for (k, path) in files.iter().enumerate() {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().trim_end_matches(".task.toml").to_string())
            .unwrap_or_default();
        let task = slung::world::Task::open(path).with_context(|| format!("task {}", path.display()))?;
        let run = run_task(&task, &settings, a.track, None);
        let row = task_row(&name, task.team.n(), &run);
        let (ok, time, what) = match &run {
            Ok(r) => (
                r.solved(),
                r.plan.summary.search_time + r.plan.summary.local_time,
                r.failure().unwrap_or_else(|| {
                    format!(
                        "least clearance {}",
                        r.plan
                            .summary
                            .tightest
                            .map_or("none".into(), |t| format!("{:.4} m", t.clearance.value))
                    )
                }),
            ),
            Err(e) => (false, f64::NAN, e.to_string()),
        };
        solved += usize::from(ok);
        if time.is_finite() {
            times.push(time);
        }
        say!(
            "[{}/{}] {name}: {} in {:.2} s; {what}",
            k + 1,
            files.len(),
            if ok { "solved" } else { "NOT SOLVED" },
            time
        );
        table.push_str(&row);
        table.push('\n');
    }
    times.sort_by(f64::total_cmp);
    let median = if times.is_empty() {
        f64::NAN
    } else {
        times[times.len() / 2]
    };
    say!(
        "{solved} of {} solved; planning time median {:.2} s, worst {:.2} s",
        files.len(),
        median,
        times.last().copied().unwrap_or(f64::NAN)
    );
    if let Some(out) = &a.out {
        out.write_str(&table)?;
        say!("table written to {out}");
    }
    Ok(())
}
