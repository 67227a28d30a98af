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
    /// Environment TOML the run flew in: the obstacles and bounds drawn in the top and
    /// side plots and the replay, a clearance plot, and each first contact marked.
    #[arg(long = "env")]
    env: Option<InFile>,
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
    if let Some(file) = &a.env {
        run.set_world(&crate::inputs::environment(file)?);
        run.summary.push(("environment".to_string(), file.to_string()));
    }
    run.summary.extend(run.standard_summary());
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
