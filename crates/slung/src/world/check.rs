//! Checks of whole trajectories against an environment: the least clearance at each
//! sample (the trajectory CSV's `clearance` column), the tightest pair over the run,
//! and each pair's first contact (the first time its clearance goes below zero, placed
//! between the samples that bracket it by linear interpolation of that clearance).

use super::Environment;
use super::clearance::{Body, Clearance, Other, clearances, least_clearance};
use crate::model::Team;
use crate::numfmt::Num;

/// The trajectory CSV column a trajectory checked against an environment adds: the least
/// clearance at that sample (m).
pub const CLEARANCE_COLUMN: &str = "clearance";

/// The tightest pair of a trajectory and when.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tightest {
    /// Time (s).
    pub t: f64,
    /// The pair and its clearance then.
    pub clearance: Clearance,
}

impl std::fmt::Display for Tightest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = &self.clearance;
        let what = if c.other == Other::Bounds {
            format!("{} inside the bounds", c.body)
        } else {
            format!("{} against {}", c.body, c.other)
        };
        write!(
            f,
            "{what} at t = {} s: {} m",
            Num(round(self.t, 1e6)),
            Num(round(c.value, 1e6))
        )
    }
}

fn round(v: f64, scale: f64) -> f64 {
    (v * scale).round() / scale
}

/// A pair's first contact in a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// When its clearance first went below zero (s).
    pub t: f64,
    /// The body.
    pub body: Body,
    /// What it touched.
    pub other: Other,
    /// Where on the body (m, world frame): the point of its core nearest to what it
    /// touched, at the first sample inside.
    pub at: [f64; 3],
}

impl std::fmt::Display for Contact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = if self.other == Other::Bounds {
            format!("{} left the bounds", self.body)
        } else {
            format!("{} touched {}", self.body, self.other)
        };
        write!(f, "{what} at t = {} s", Num(round(self.t, 1e6)))
    }
}

/// The line that names a trajectory's tightest pair against `margin`: "clearance:
/// tightest ... (margin ...)", or "clearance: ..., below the margin ..." when it breaks it.
pub fn margin_line(tightest: Option<&Tightest>, margin: f64) -> String {
    match tightest {
        Some(t) if t.clearance.value < margin => {
            format!("clearance: {t}, below the margin {} m", Num(margin))
        }
        Some(t) => format!("clearance: tightest {t} (margin {} m)", Num(margin)),
        None => "clearance: nothing to check (no obstacles, no bounds, one body)".to_string(),
    }
}

/// A sampled run checked against an environment.
#[derive(Clone, Debug, PartialEq)]
pub struct RunCheck {
    /// The least clearance at each sample (empty when there is nothing to check).
    pub least: Vec<f64>,
    /// The tightest pair over the samples.
    pub tightest: Option<Tightest>,
    /// Each pair's first contact, in time order.
    pub contacts: Vec<Contact>,
}

/// Checks the samples `times` with their `states` (row-major, the team's state length
/// each): [`check_samples`] and [`first_contacts`] together.
pub fn check_run(team: &Team, env: &Environment, times: &[f64], states: &[f64]) -> RunCheck {
    let d = team.layout().state_len();
    let samples = times
        .iter()
        .enumerate()
        .map(|(k, t)| (*t, &states[k * d..(k + 1) * d]));
    let (least, tightest) = check_samples(team, env, samples);
    let contacts = first_contacts(team, env, times, states, &least);
    RunCheck {
        least,
        tightest,
        contacts,
    }
}

/// The least clearance at each sample and the tightest pair over them (`None` for no
/// samples or nothing to check). `samples` gives `(t, state)` in time order.
pub fn check_samples<'a>(
    team: &Team,
    env: &Environment,
    samples: impl IntoIterator<Item = (f64, &'a [f64])>,
) -> (Vec<f64>, Option<Tightest>) {
    let mut least = Vec::new();
    let mut tightest: Option<Tightest> = None;
    for (t, x) in samples {
        match least_clearance(team, env, x) {
            Some(c) => {
                least.push(c.value);
                if tightest.is_none_or(|b| c.value < b.clearance.value) {
                    tightest = Some(Tightest { t, clearance: c });
                }
            }
            None => least.push(f64::INFINITY),
        }
    }
    (least, tightest)
}

/// Each pair's first contact, in time order, given the samples and their least
/// clearances (from [`check_samples`]): the whole list of pairs is evaluated only at
/// samples where the least is below zero, and at the sample before.
pub fn first_contacts(
    team: &Team,
    env: &Environment,
    times: &[f64],
    states: &[f64],
    least: &[f64],
) -> Vec<Contact> {
    let d = team.layout().state_len();
    let mut seen: Vec<(Body, Other)> = Vec::new();
    let mut out = Vec::new();
    for (k, &l) in least.iter().enumerate() {
        if !(l < 0.0) {
            continue;
        }
        let now = clearances(team, env, &states[k * d..(k + 1) * d]);
        let before = (k > 0).then(|| clearances(team, env, &states[(k - 1) * d..k * d]));
        for (m, c) in now.iter().enumerate() {
            if c.value >= 0.0 || seen.contains(&(c.body, c.other)) {
                continue;
            }
            seen.push((c.body, c.other));
            let t = match &before {
                Some(b) if b[m].value >= 0.0 => {
                    let (v0, v1) = (b[m].value, c.value);
                    times[k - 1] + (times[k] - times[k - 1]) * v0 / (v0 - v1)
                }
                _ => times[k],
            };
            out.push(Contact {
                t,
                body: c.body,
                other: c.other,
                at: c.point(team, &states[k * d..(k + 1) * d]),
            });
        }
    }
    out.sort_by(|a, b| a.t.total_cmp(&b.t));
    out
}
