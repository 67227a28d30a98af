//! `slung bench-tasks DIR`: every task file of a directory planned (and flown, with
//! `--track`) one after another, one row each: the benchmark table.

use crate::paths::{InFile, OutDir, OutFile};
use anyhow::{Context, Result, bail};
use slung::pipeline::{TASK_TABLE_HEADER, run_task, task_name, task_row};

#[derive(clap::Args)]
pub struct BenchTasksArgs {
    /// A directory of task files (`*.task.toml`, MODEL.md "Obstacles, clearance and
    /// tasks"), planned in name order; e.g. crates/slung/tests/data/dynobench.
    dir: InFile,
    /// Only the tasks whose file name contains this (repeatable).
    #[arg(long)]
    only: Vec<String>,
    /// Fly each solved plan in the hybrid simulator (by TVLQR, or --controller): solved
    /// then also means no contact and the load within 5 cm of the goal at the end.
    #[arg(long)]
    track: bool,
    #[command(flatten)]
    planner: crate::tasks::PlannerArgs,
    /// Where to write the table (CSV: task, n, solved, search and collocation times,
    /// motion duration, least clearance, tracking RMS, goal error, energy, failure).
    #[arg(long)]
    out: Option<OutFile>,
    /// Directory for the plot `tasks_planning_time` (SVG and PNG): each family of tasks
    /// (the file name before its first `_`: empty, forest, maze, window) as a curve of
    /// planning time against team size.
    #[arg(long)]
    plot: Option<OutDir>,
}

pub fn bench_tasks_cmd(a: &BenchTasksArgs) -> Result<()> {
    let settings = a.planner.settings()?;
    let tracker = a.planner.tracker(a.track)?;
    let plot_dir = a.plot.as_ref().map(OutDir::stage).transpose()?;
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
    let mut curves: Vec<slung_report::Curve> = Vec::new();
    for (k, path) in files.iter().enumerate() {
        let name = task_name(path);
        let task = slung::world::Task::open(path).with_context(|| format!("task {}", path.display()))?;
        let run = run_task(&task, &settings, tracker, None);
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
            let family = name.split('_').next().unwrap_or(&name).to_string();
            let point = (task.team.n() as f64, time);
            match curves.iter_mut().find(|c| c.label == family) {
                Some(c) => c.points.push(point),
                None => curves.push(slung_report::Curve {
                    label: family,
                    points: vec![point],
                }),
            }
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
    let median = match times.len() {
        0 => f64::NAN,
        k if k % 2 == 1 => times[k / 2],
        k => 0.5 * (times[k / 2 - 1] + times[k / 2]),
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
    if let (Some(dir), Some(out)) = (plot_dir, &a.plot) {
        for c in &mut curves {
            c.points.sort_by(|p, q| p.0.total_cmp(&q.0));
        }
        let plot = slung_report::write_curves(
            &dir,
            "tasks_planning_time",
            &slung_report::Axes {
                title: format!(
                    "Planning time per task ({solved} of {} solved; median {median:.2} s)",
                    files.len()
                ),
                x: "quadrotors".into(),
                y: "planning time, search and local stage (s)".into(),
                scale: slung_report::Scale::LogY,
                x_range: None,
            },
            &curves,
        )?;
        say!("plot: {}", out.shown(&plot.png).display());
    }
    Ok(())
}
