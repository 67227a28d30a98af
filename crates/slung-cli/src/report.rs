//! `slung report`: a trajectory CSV turned into plots, a 3D replay and an index page.

use crate::paths::{InFile, OutDir, Spec, read_text};
use anyhow::{Context, Result};
use slung::Team;
use slung::limits::MAX_TABLE_BYTES;
use std::path::Path;

#[derive(clap::Args)]
pub struct ReportArgs {
    /// A trajectory CSV in MODEL.md's columns (as `simulate --out` or `plan --out` write).
    #[arg(long)]
    trace: InFile,
    /// A plan CSV whose load path is the reference (interpolated at the trace's times).
    #[arg(long)]
    reference: Option<InFile>,
    /// The scenario the trace was made with (for limits, arm lengths; n must match).
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// Title of the report (default: the trace's file name).
    #[arg(long)]
    title: Option<String>,
    /// What controlled the run, for the summary (the CSV does not say).
    #[arg(long)]
    controller: Option<String>,
    /// Directory for index.html, replay.html and the plots.
    #[arg(long)]
    out: OutDir,
}

/// A trajectory CSV read as a run (at most `MAX_TABLE_BYTES`).
pub fn read_run(team: &Team, flag: &str, path: &Path, title: &str) -> Result<slung_report::Run> {
    let text = read_text(flag, path, MAX_TABLE_BYTES)?;
    let table = slung::io::Table::parse_csv(&text).with_context(|| format!("{flag} {}", path.display()))?;
    slung_report::Run::from_table(team, &table, title).with_context(|| format!("{flag} {}", path.display()))
}

pub fn report_cmd(a: &ReportArgs) -> Result<()> {
    let team = crate::inputs::team(&a.scenario)?;
    let name = a
        .trace
        .path()
        .file_name()
        .map_or("run".into(), |s| s.to_string_lossy().into_owned());
    let title = a.title.clone().unwrap_or(name);
    let _busy = crate::progress::busy("drawing the report");
    let mut run = read_run(&team, "--trace", a.trace.path(), &title)?;
    if let Some(path) = &a.reference {
        let plan = read_run(&team, "--reference", path.path(), "reference")?;
        run.set_reference_run(&plan);
    }
    run.summary = vec![
        (
            "scenario".to_string(),
            format!("{} (n = {})", team.name(), team.n()),
        ),
        ("file".to_string(), a.trace.to_string()),
    ];
    if let Some(c) = &a.controller {
        run.summary.push(("controller".to_string(), c.clone()));
    }
    run.summary.extend(run_summary(&run));
    let report = slung_report::Report {
        title: title.clone(),
        intro: vec![format!(
            "{} (scenario {}, n = {}), {} samples from t = {} s to {} s.",
            a.trace,
            team.name(),
            team.n(),
            run.len(),
            slung::numfmt::Num(run.times[0]),
            slung::numfmt::Num(run.times[run.len() - 1])
        )],
        sections: vec![slung_report::Section {
            title,
            dir: String::new(),
            text: Vec::new(),
            run: Some(run),
        }],
    };
    let files = report.write(&a.out.stage()?)?;
    say!(
        "report: {} ({} plots, replay {})",
        a.out.shown(&files.index).display(),
        files.plots.len(),
        a.out.shown(&files.replays[0]).display()
    );
    Ok(())
}

/// Summary lines every run gets: duration, tensions, slack, thrusts, tracking error.
pub fn run_summary(run: &slung_report::Run) -> Vec<(String, String)> {
    let n = run.team.n();
    let mut s = vec![(
        "samples".to_string(),
        format!(
            "{} over {:.3} s",
            run.len(),
            run.times[run.len() - 1] - run.times[0]
        ),
    )];
    let t_max = run.tensions.iter().copied().fold(0.0f64, f64::max);
    s.push(("max tension".into(), format!("{t_max:.3} N")));
    let slack: usize = (0..n).map(|i| run.slack_intervals(i).len()).sum();
    s.push(("slack intervals (at the samples)".into(), slack.to_string()));
    let switches = (1..run.len())
        .flat_map(|k| (0..n).map(move |i| (k, i)))
        .filter(|&(k, i)| (run.tension(k)[i] > 0.0) != (run.tension(k - 1)[i] > 0.0))
        .count();
    s.push(("cable switches (at the samples)".into(), switches.to_string()));
    let t_min = run.tensions.iter().copied().fold(f64::INFINITY, f64::min);
    s.push(("min tension".into(), format!("{t_min:.3} N")));
    let tilt = (0..run.len())
        .flat_map(|k| (0..n).map(move |i| (k, i)))
        .map(|(k, i)| run.tilt(k, i))
        .fold(0.0f64, f64::max);
    s.push(("max tilt".into(), format!("{:.2} degrees", tilt.to_degrees())));
    let mut sep = f64::INFINITY;
    for k in 0..run.len() {
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (run.quad(k, i), run.quad(k, j));
                sep = sep.min(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt());
            }
        }
    }
    s.push(("min quadrotor separation".into(), format!("{sep:.3} m")));
    let (u_lo, u_hi) = run
        .inputs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), u| {
            (a.min(*u), b.max(*u))
        });
    s.push(("rotor thrusts".into(), format!("{u_lo:.3} .. {u_hi:.3} N")));
    if let Some(e) = run.load_errors() {
        let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
        let max = e.iter().copied().fold(0.0f64, f64::max);
        s.push((
            "load error".into(),
            format!("RMS {rms:.2e} m, max {max:.2e} m, final {:.2e} m", e[e.len() - 1]),
        ));
    }
    s
}
