//! The data a report draws: a sampled run or plan of one team, with an optional load
//! reference, from library types or from MODEL.md's trajectory CSV.

use crate::ReportError;
use slung::Team;
use slung::flatness::FlatPlan;
use slung::io::Table;
use slung::numfmt::Num;
use slung::sim::Trace;
use slung::trajectory::Trajectory;
use slung::world::{Contact, Environment, Tightest, check_run};

/// A sampled run (or plan) of a team: states, inputs and tensions at increasing times.
#[derive(Clone, Debug)]
pub struct Run {
    /// What it is, for titles.
    pub title: String,
    /// The team.
    pub team: Team,
    /// Sample times (s).
    pub times: Vec<f64>,
    /// States, row-major (the layout's state length per sample).
    pub states: Vec<f64>,
    /// Rotor thrusts, row-major (`4 n` per sample).
    pub inputs: Vec<f64>,
    /// Cable tensions, row-major (`n` per sample).
    pub tensions: Vec<f64>,
    /// The load's reference position at every sample (`3` per sample), if any.
    pub reference: Option<Vec<f64>>,
    /// Lines of the run's summary, as (label, value).
    pub summary: Vec<(String, String)>,
    /// Faults during the run: time (s) and what failed; marked on every time plot.
    pub faults: Vec<(f64, String)>,
    /// The environment it flew in and the run's check against it ([`Run::set_world`]):
    /// drawn in the top and side plots and the replay, with a clearance plot.
    pub world: Option<RunWorld>,
    /// The load's estimated position at every sample (`3` per sample) and its 3-sigma
    /// bounds (`3` per sample), when the run flew on an estimator's estimate: drawn
    /// beside the truth in the load plot.
    pub estimate: Option<(Vec<f64>, Vec<f64>)>,
}

/// An environment and a run's check against it.
#[derive(Clone, Debug)]
pub struct RunWorld {
    /// The obstacles and bounds.
    pub environment: Environment,
    /// The least clearance at each sample (m).
    pub clearance: Vec<f64>,
    /// The tightest pair over the samples.
    pub tightest: Option<Tightest>,
    /// Each pair's first contact, in time order.
    pub contacts: Vec<Contact>,
}

/// Largest time a CSV row may have (s).
pub const MAX_TIME: f64 = 1e9;
/// Largest magnitude of a thrust or tension in a CSV (N).
pub const MAX_FORCE: f64 = 1e9;

impl Run {
    /// From a simulation trace.
    pub fn from_trace(team: &Team, trace: &Trace, title: &str) -> Self {
        Self {
            title: title.to_string(),
            team: team.clone(),
            times: trace.times.clone(),
            states: trace.states.clone(),
            inputs: trace.inputs.clone(),
            tensions: trace.tensions.clone(),
            reference: None,
            summary: Vec::new(),
            faults: trace.faults.iter().map(|f| (f.t, f.what.clone())).collect(),
            world: None,
            estimate: trace.estimation.as_ref().map(|e| {
                let lay = trace.layout;
                let (d, m, n) = (lay.state_len(), lay.error_len(), lay.n());
                let p = lay.load_position().start;
                let at = (0..trace.len())
                    .flat_map(|k| e.estimates[k * d + p..k * d + p + 3].to_vec())
                    .collect();
                let bound = (0..trace.len())
                    .flat_map(|k| e.sigma3[k * m + 12 * n..k * m + 12 * n + 3].to_vec())
                    .collect();
                (at, bound)
            }),
        }
    }

    /// A flatness plan sampled every `dt`.
    pub fn from_plan(plan: &FlatPlan, dt: f64, title: &str) -> Result<Self, ReportError> {
        let team = plan.team().clone();
        let times = plan
            .sample_times(dt)
            .map_err(|e| ReportError::Input(e.to_string()))?;
        let mut run = Self {
            title: title.to_string(),
            team,
            times: Vec::new(),
            states: Vec::new(),
            inputs: Vec::new(),
            tensions: Vec::new(),
            reference: None,
            summary: Vec::new(),
            faults: Vec::new(),
            world: None,
            estimate: None,
        };
        for t in times {
            let p = plan.point(t).map_err(|e| ReportError::Input(e.to_string()))?;
            run.times.push(t);
            run.states.extend_from_slice(&p.state);
            run.inputs.extend_from_slice(&p.input);
            run.tensions.extend_from_slice(&p.tensions);
        }
        Ok(run)
    }

    /// From MODEL.md's trajectory CSV (columns found by name; tensions recomputed from
    /// the states when the `cable{i}.tension` columns are absent). Every row is checked:
    /// times finite and increasing, each state one a team can be in
    /// ([`slung::Layout::check_state`]), thrusts and tensions finite and within
    /// [`MAX_FORCE`]; the first row that is not names itself.
    pub fn from_table(team: &Team, table: &Table, title: &str) -> Result<Self, ReportError> {
        let lay = team.layout();
        let n = team.n();
        let found = (0..)
            .take_while(|i| table.index(&format!("quad{i}.x")).is_some())
            .count();
        if found != n {
            return Err(ReportError::Input(format!(
                "the CSV has {found} quadrotors (quad0.x .. columns) but the scenario `{}` has {n}; pass the scenario it was made with",
                team.name()
            )));
        }
        if team.rigid_body().is_none() && table.index("load.qw").is_some() {
            return Err(ReportError::Input(format!(
                "the CSV is of a rigid load (it has load.qw .. columns) but the scenario `{}` carries a point load; pass the scenario it was made with",
                team.name()
            )));
        }
        let col = |name: &str| {
            table.index(name).ok_or_else(|| {
                ReportError::Input(format!(
                    "the CSV has no column `{name}` (MODEL.md's trajectory format)"
                ))
            })
        };
        let t_col = col("t")?;
        let state_cols: Vec<usize> = lay
            .state_names()
            .iter()
            .map(|c| col(c))
            .collect::<Result<_, _>>()?;
        let input_cols: Vec<usize> = lay
            .input_names()
            .iter()
            .map(|c| col(c))
            .collect::<Result<_, _>>()?;
        let tension_cols: Option<Vec<usize>> = (0..n)
            .map(|i| table.index(&format!("cable{i}.tension")))
            .collect();
        let mut run = Self {
            title: title.to_string(),
            team: team.clone(),
            times: Vec::with_capacity(table.rows.len()),
            states: Vec::new(),
            inputs: Vec::new(),
            tensions: Vec::new(),
            reference: None,
            summary: Vec::new(),
            faults: Vec::new(),
            world: None,
            estimate: None,
        };
        let estimate_cols: Option<Vec<usize>> = [
            "est.load.x",
            "est.load.y",
            "est.load.z",
            "sigma3.load.x",
            "sigma3.load.y",
            "sigma3.load.z",
        ]
        .iter()
        .map(|c| table.index(c))
        .collect();
        if let Some(cols) = &estimate_cols {
            let at = table
                .rows
                .iter()
                .flat_map(|r| cols[..3].iter().map(|&c| r[c]).collect::<Vec<_>>())
                .collect();
            let bound = table
                .rows
                .iter()
                .flat_map(|r| cols[3..].iter().map(|&c| r[c]).collect::<Vec<_>>())
                .collect();
            run.estimate = Some((at, bound));
        }
        for (k, row) in table.rows.iter().enumerate() {
            let t = row[t_col];
            if !(t.abs() <= MAX_TIME) || run.times.last().is_some_and(|p| t <= *p) {
                return Err(ReportError::Input(format!(
                    "CSV row {}: time {} is not finite and increasing (within ±{} s)",
                    k + 2,
                    Num(t),
                    Num(MAX_TIME)
                )));
            }
            run.times.push(t);
            let x: Vec<f64> = state_cols.iter().map(|&c| row[c]).collect();
            lay.check_state(&x)
                .map_err(|e| ReportError::Input(format!("CSV row {}: the state {e}", k + 2)))?;
            let forces = input_cols
                .iter()
                .chain(tension_cols.iter().flatten())
                .map(|&c| (c, row[c]));
            for (c, v) in forces {
                if !(v.abs() <= MAX_FORCE) {
                    return Err(ReportError::Input(format!(
                        "CSV row {}: `{}` is {}; thrusts and tensions must be finite and within ±{} N",
                        k + 2,
                        table.names[c],
                        Num(v),
                        Num(MAX_FORCE)
                    )));
                }
            }
            run.inputs.extend(input_cols.iter().map(|&c| row[c]));
            match &tension_cols {
                Some(cols) => run.tensions.extend(cols.iter().map(|&c| row[c])),
                None => run.tensions.extend(team.tensions(&x)),
            }
            run.states.extend(x);
        }
        if run.times.is_empty() {
            return Err(ReportError::Input("the CSV has no rows".into()));
        }
        // A flight's `fault_count` column counts the faults so far: each rise is one.
        if let Some(c) = table.index(slung::sim::FAULT_COLUMN) {
            let mut before = 0.0;
            for (k, row) in table.rows.iter().enumerate() {
                let now = row[c];
                if now.is_finite() && now > before {
                    for f in before as usize..(now.min(1e6) as usize) {
                        run.faults.push((run.times[k], format!("fault {}", f + 1)));
                    }
                    before = now;
                }
            }
        }
        Ok(run)
    }

    /// Sets the load reference from a trajectory (a plan), at this run's times shifted by
    /// `offset` (the plan's time at the run's `t = 0`).
    pub fn set_reference(&mut self, reference: &dyn Trajectory, offset: f64) {
        let lay = self.team.layout();
        let mut x = vec![0.0; lay.state_len()];
        let mut out = Vec::with_capacity(3 * self.times.len());
        for &t in &self.times {
            reference.state(t + offset, &mut x);
            out.extend_from_slice(&x[lay.load_position()]);
        }
        self.reference = Some(out);
    }

    /// Sets the load reference from another run (a plan CSV), interpolated linearly at this
    /// run's times (held at its ends).
    pub fn set_reference_run(&mut self, plan: &Run) {
        let lay = plan.team.layout();
        let load = |k: usize| &plan.state(k)[lay.load_position()];
        let mut out = Vec::with_capacity(3 * self.times.len());
        for &t in &self.times {
            let i = plan.times.partition_point(|s| *s <= t);
            let p: Vec<f64> = if i == 0 {
                load(0).to_vec()
            } else if i >= plan.times.len() {
                load(plan.times.len() - 1).to_vec()
            } else {
                let s = (t - plan.times[i - 1]) / (plan.times[i] - plan.times[i - 1]);
                (0..3)
                    .map(|j| load(i - 1)[j] + s * (load(i)[j] - load(i - 1)[j]))
                    .collect()
            };
            out.extend(p);
        }
        self.reference = Some(out);
    }

    /// Checks the run against `env` (the least clearance at every sample, the tightest
    /// pair, each first contact) and keeps both for the plots and the replay.
    pub fn set_world(&mut self, env: &Environment) {
        let c = check_run(&self.team, env, &self.times, &self.states);
        self.world = Some(RunWorld {
            environment: env.clone(),
            clearance: c.least,
            tightest: c.tightest,
            contacts: c.contacts,
        });
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// State at sample `k`.
    pub fn state(&self, k: usize) -> &[f64] {
        let d = self.team.layout().state_len();
        &self.states[k * d..(k + 1) * d]
    }

    /// Rotor thrusts at sample `k`.
    pub fn input(&self, k: usize) -> &[f64] {
        let m = self.team.layout().input_len();
        &self.inputs[k * m..(k + 1) * m]
    }

    /// Tensions at sample `k`.
    pub fn tension(&self, k: usize) -> &[f64] {
        let n = self.team.n();
        &self.tensions[k * n..(k + 1) * n]
    }

    /// Load position at sample `k`.
    pub fn load(&self, k: usize) -> [f64; 3] {
        let r = self.team.layout().load_position();
        self.state(k)[r].try_into().expect("3 entries")
    }

    /// A rigid load's attitude at sample `k` as Z-Y-X angles (roll, pitch, yaw; rad),
    /// `None` for a point load.
    pub fn load_attitude(&self, k: usize) -> Option<[f64; 3]> {
        let q = &self.state(k)[self.team.layout().load_quaternion()?];
        let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
        Some([
            (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y)),
            (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin(),
            (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)),
        ])
    }

    /// A rigid load's body angular velocity at sample `k` (rad/s), `None` for a point
    /// load.
    pub fn load_rate(&self, k: usize) -> Option<[f64; 3]> {
        let r = self.team.layout().load_rate()?;
        Some(self.state(k)[r].try_into().expect("3 entries"))
    }

    /// Position of quadrotor `i` at sample `k`.
    pub fn quad(&self, k: usize, i: usize) -> [f64; 3] {
        let r = self.team.layout().quad_position(i);
        self.state(k)[r].try_into().expect("3 entries")
    }

    /// Tilt of quadrotor `i`'s body z axis from vertical at sample `k` (rad).
    pub fn tilt(&self, k: usize, i: usize) -> f64 {
        let r = self.team.layout().quad_quaternion(i);
        let q: [f64; 4] = self.state(k)[r].try_into().expect("4 entries");
        slung::math::quat_z_axis(q)[2].clamp(-1.0, 1.0).acos()
    }

    /// `|x_L - x_L,ref|` at every sample, when there is a reference.
    pub fn load_errors(&self) -> Option<Vec<f64>> {
        let r = self.reference.as_ref()?;
        Some(
            (0..self.len())
                .map(|k| {
                    let x = self.load(k);
                    ((x[0] - r[3 * k]).powi(2)
                        + (x[1] - r[3 * k + 1]).powi(2)
                        + (x[2] - r[3 * k + 2]).powi(2))
                    .sqrt()
                })
                .collect(),
        )
    }

    /// The intervals `[from, to]` in which cable `i` was slack (zero tension) at the samples.
    pub fn slack_intervals(&self, i: usize) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        let mut from = None;
        for k in 0..self.len() {
            let slack = self.tension(k)[i] <= 0.0;
            match (slack, from) {
                (true, None) => from = Some(self.times[k]),
                (false, Some(f)) => {
                    out.push((f, self.times[k]));
                    from = None;
                }
                _ => {}
            }
        }
        if let Some(f) = from {
            out.push((f, self.times[self.len() - 1]));
        }
        out
    }
}

impl Run {
    /// Summary lines every run gets: duration, tensions, slack, thrusts, tracking error.
    pub fn standard_summary(&self) -> Vec<(String, String)> {
        let run = self;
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
                    sep = sep
                        .min(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt());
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
        if let Some(w) = &run.world {
            if let Some(t) = &w.tightest {
                s.push(("tightest clearance".into(), t.to_string()));
            }
            let contacts = match w.contacts.first() {
                None => "none".to_string(),
                Some(c) => format!("{} (first: {c})", w.contacts.len()),
            };
            s.push(("contacts".into(), contacts));
        }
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
}
