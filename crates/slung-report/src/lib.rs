//! # slung-report
//!
//! Turns slung runs and plans into things to look at, offline: plots (SVG and PNG, via
//! plotters, text in the bundled DejaVu Sans), a self-contained 3D replay page (one
//! HTML file, no network), and reports that gather them with a summary per experiment.
//!
//! ```no_run
//! use slung::{sim::{simulate, SimSettings}, Team, symmetric_formation};
//! use slung_report::{Report, Run, Section};
//! let team = Team::open("paper3").unwrap();
//! let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let mut x0 = eq.state.clone();
//! x0[team.layout().load_position().start + 2] += 0.3;
//! let trace = simulate(&team, &eq.hover(), &x0, &SimSettings::default(), None).unwrap();
//! let report = Report {
//!     title: "Slack drop".into(),
//!     intro: vec![],
//!     sections: vec![Section { title: "Drop".into(), dir: String::new(), text: vec![], run: Some(Run::from_trace(&team, &trace, "drop")) }],
//! };
//! report.write(std::path::Path::new("report")).unwrap();
//! ```
#![warn(missing_docs)]

mod curves;
mod index;
mod plots;
mod replay;
mod run;

pub use curves::{Axes, Curve, Scale, write_curves};
pub use index::{Report, ReportFiles, Section};
pub use plots::{PlotFile, write_plots};
pub use replay::{replay_html, write_replay};
pub use run::{MAX_FORCE, MAX_TIME, Run, RunWorld};

use std::path::PathBuf;

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Data that cannot be drawn (no samples, a CSV of another team, ...).
    #[error("report: {0}")]
    Input(String),
    /// A file that could not be written.
    #[error("cannot write {0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// A plot that failed to draw.
    #[error("plot {0}: {1}")]
    Plot(String, String),
}
