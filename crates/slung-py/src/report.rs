//! The HTML report of a run (`slung_report::Report::write_into`: staged, moved in file by
//! file).

use crate::{PyTrace, value_error};
use pyo3::prelude::*;

/// Writes the HTML report of a run (3D replay, plots, summary) into `out_dir` (made if
/// missing; other files in it are left as they are): written in full beside it first, then
/// moved in file by file, so a failed report changes nothing. With `env` (an Environment)
/// the top and side plots and the replay draw its obstacles and bounds, a clearance plot
/// is added and each first contact is marked. Returns the index page's path.
#[pyfunction]
#[pyo3(signature = (trace, out_dir, title="run", env=None))]
pub(crate) fn report(
    py: Python<'_>,
    trace: &PyTrace,
    out_dir: std::path::PathBuf,
    title: &str,
    env: Option<&crate::world::PyEnvironment>,
) -> PyResult<String> {
    let t = &trace.team;
    let env = env.map(|e| &e.env);
    let result = py.allow_threads(|| {
        let mut run = slung_report::Run::from_trace(t, &trace.trace, title);
        if let Some(e) = env {
            run.set_world(e);
        }
        run.summary = vec![("scenario".into(), format!("{} (n = {})", t.name(), t.n()))];
        run.summary.extend(run.standard_summary());
        slung_report::Report {
            title: title.to_string(),
            intro: vec![format!("{} samples, from Python.", trace.trace.len())],
            sections: vec![slung_report::Section {
                title: title.to_string(),
                dir: String::new(),
                text: Vec::new(),
                run: Some(run),
            }],
        }
        .write_into(&out_dir)
    });
    result.map(|p| p.display().to_string()).map_err(value_error)
}
