//! Progress on stderr for anything that may take more than a second: a bar where the
//! work is measured (simulated time, runs), a spinner with the elapsed time otherwise.
//! Both appear only after a second, and only when stderr is a terminal.

use anyhow::Result;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use slung::flight::{Flight, fly};
use slung::sim::{SimSettings, Trace, simulate};
use slung::{Controller, Team};
use std::time::{Duration, Instant};

/// A spinner shown while it lives (from a second on).
pub struct Busy {
    bar: ProgressBar,
}

/// Starts a spinner saying `what` is under way.
pub fn busy(what: &str) -> Busy {
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.set_message(what.to_string());
    let shown = bar.clone();
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs(1));
        if !shown.is_finished() {
            shown.set_draw_target(ProgressDrawTarget::stderr());
            shown.enable_steady_tick(Duration::from_millis(200));
        }
    });
    Busy { bar }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// A bar over `len` units of `unit` (runs), drawn from the start on a terminal.
pub fn bar(len: usize, label: &str, unit: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{msg}} {{bar:40}} {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, eta {{eta}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(label.to_string());
    bar
}

/// [`fly`] under `flight` (none: [`simulate`]), with a bar of simulated milliseconds
/// after the first second.
pub fn fly_with_progress(
    team: &Team,
    controller: &dyn Controller,
    x0: &[f64],
    settings: &SimSettings,
    flight: Option<&Flight>,
) -> Result<Trace> {
    let bar = ProgressBar::hidden();
    bar.set_length((settings.t_final * 1000.0).ceil() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} ms simulated, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let mut shown = false;
    let mut progress = |t: f64| {
        if !shown && start.elapsed() > Duration::from_secs(1) {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            shown = true;
        }
        bar.set_position((t * 1000.0) as u64);
    };
    let trace = match flight {
        None => simulate(team, controller, x0, settings, Some(&mut progress))?,
        Some(f) => fly(team, controller, x0, settings, f, Some(&mut progress))?,
    };
    bar.finish_and_clear();
    Ok(trace)
}
