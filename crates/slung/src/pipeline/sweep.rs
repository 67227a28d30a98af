//! Monte Carlo sweeps: many closed-loop simulations from seeded random perturbations of
//! a reference, in parallel (rayon), with one outcome per run judged by a stated
//! criterion, written as a CSV that shards of the same sweep merge back into byte for byte.
//!
//! Determinism: run `i` draws its perturbation from its own generator, seeded by
//! `(seed, i)` alone, and results are gathered in run order, so the CSV is the same
//! whatever the thread count or sharding.

use super::{PipelineError, Shifted};
use crate::control::Controller;
use crate::flight::Flight;
use crate::math::SplitMix64;
use crate::model::Team;
use crate::numfmt::Num;
use crate::sim::{SimSettings, Trace};
use crate::trajectory::Trajectory;
use crate::world::Environment;
use rayon::prelude::*;

/// Largest perturbation of each kind (zero: none). Positions and velocities are vectors
/// in a random direction per body; attitudes rotate each quadrotor about a random axis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Perturbation {
    /// Quadrotor position offset (m).
    pub position: f64,
    /// Quadrotor and load velocity (m/s).
    pub velocity: f64,
    /// Quadrotor attitude error (rad).
    pub attitude: f64,
    /// Quadrotor body rate (rad/s).
    pub rate: f64,
    /// Load position offset (m).
    pub load_offset: f64,
    /// Raise the load by this much first (m); enough of it makes every cable slack.
    pub slack_rise: f64,
    /// A rigid load's attitude error (rad, about a random axis); zero for a point load.
    pub load_attitude: f64,
}

/// How the sizes of a run's perturbation are drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sizes {
    /// Each size uniform in `[0, max]` (one draw per kind per run).
    #[default]
    Uniform,
    /// Each size exactly its maximum, only the directions random (for success rate
    /// against perturbation size).
    Exact,
}

/// Settings of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSettings {
    /// Number of runs (indices `0 .. runs`).
    pub runs: usize,
    /// Seed of the whole sweep.
    pub seed: u64,
    /// Perturbation maxima.
    pub perturbation: Perturbation,
    /// How sizes are drawn.
    pub sizes: Sizes,
    /// Simulation settings (default 10 s, adaptive at 1e-8, samples every 0.01 s).
    pub sim: SimSettings,
    /// Convergence tolerance on the load's and every quadrotor's position error (m).
    /// Default 0.01.
    pub tolerance: f64,
    /// The run must stay within tolerance for at least this long before its end (s).
    /// Default 1.
    pub hold: f64,
    /// A rigid load's attitude must also come within this of the reference's (rad).
    /// Default 0.02 (about 1.1 degrees); not used for a point load.
    pub attitude_tolerance: f64,
    /// Flight conditions of every run (default none: the ideal simulator). Run `i`
    /// draws its noise and gusts from seed `run_seed(flight.seed, i)`.
    pub flight: Option<Flight>,
    /// Judge settling against where the run ends instead of the reference (default
    /// false): "comes to rest somewhere", for conditions that move the rest point (a
    /// steady wind, a wrong load mass) under a controller without integral action. The
    /// final errors are still against the reference.
    pub settle_at_end: bool,
    /// Judge the load alone (default false: the load and every quadrotor): for
    /// conditions that move the quadrotors while the load is held (wind on a controller
    /// whose integral acts on the load).
    pub load_only: bool,
    /// An environment every run is checked against (default none): a run in which any
    /// pair's clearance goes below zero fails, its first contact named.
    pub environment: Option<Environment>,
}

impl Default for SweepSettings {
    fn default() -> Self {
        Self {
            runs: 100,
            seed: 0,
            perturbation: Perturbation::default(),
            sizes: Sizes::Uniform,
            sim: SimSettings {
                t_final: 10.0,
                integrator: crate::ode::Integrator::adaptive(1e-8, 1e-8),
                sample_dt: 0.01,
            },
            tolerance: 0.01,
            hold: 1.0,
            attitude_tolerance: 0.02,
            flight: None,
            settle_at_end: false,
            load_only: false,
            environment: None,
        }
    }
}

/// Most runs of one sweep.
pub const MAX_RUNS: usize = 1_000_000;

impl SweepSettings {
    /// Checks the settings, naming the field at fault: every perturbation finite,
    /// non-negative and within the magnitudes a state may have ([`crate::limits`];
    /// attitudes up to 180 degrees), at most [`MAX_RUNS`] runs, and the simulation
    /// settings for `team` ([`SimSettings::check`]).
    pub fn check(&self, team: &Team) -> Result<(), PipelineError> {
        self.validate()?;
        self.sim.check(team)?;
        if let Some(f) = &self.flight {
            f.check(team, &self.sim)?;
        }
        if team.rigid_body().is_none() && self.perturbation.load_attitude != 0.0 {
            return Err(PipelineError::Settings(
                "sweep load_attitude: the load is a point; only a rigid load has an attitude to perturb"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The checks of [`SweepSettings::check`] that do not need the team.
    pub fn validate(&self) -> Result<(), PipelineError> {
        use crate::limits::{MAX_POSITION, MAX_RATE, MAX_SPEED};
        let bad = |field: &str, why: String| Err(PipelineError::Settings(format!("sweep {field}: {why}")));
        let p = &self.perturbation;
        for (name, v, limit, unit) in [
            ("position", p.position, MAX_POSITION, "m"),
            ("velocity", p.velocity, MAX_SPEED, "m/s"),
            (
                "attitude",
                p.attitude,
                std::f64::consts::PI * (1.0 + 1e-12),
                "rad",
            ),
            ("rate", p.rate, MAX_RATE, "rad/s"),
            ("load_offset", p.load_offset, MAX_POSITION, "m"),
            ("slack_rise", p.slack_rise, MAX_POSITION, "m"),
            (
                "load_attitude",
                p.load_attitude,
                std::f64::consts::PI * (1.0 + 1e-12),
                "rad",
            ),
        ] {
            if !(v >= 0.0 && v <= limit) {
                return bad(
                    name,
                    format!(
                        "is {}; it must be finite, non-negative and at most {} {unit}",
                        Num(v),
                        Num(limit)
                    ),
                );
            }
        }
        if !(self.attitude_tolerance > 0.0 && self.attitude_tolerance.is_finite()) {
            return bad(
                "attitude_tolerance",
                format!("is {}; it must be positive (rad)", Num(self.attitude_tolerance)),
            );
        }
        if !(self.tolerance > 0.0 && self.tolerance.is_finite()) {
            return bad(
                "tolerance",
                format!("is {}; it must be positive", Num(self.tolerance)),
            );
        }
        if !(self.hold >= 0.0 && self.hold < self.sim.t_final) {
            return bad(
                "hold",
                format!(
                    "is {} s; it must be non-negative and shorter than the run (t_final = {} s)",
                    Num(self.hold),
                    Num(self.sim.t_final)
                ),
            );
        }
        if !(1..=MAX_RUNS).contains(&self.runs) {
            return bad("runs", format!("is {}; give 1 to {MAX_RUNS}", self.runs));
        }
        Ok(())
    }
}

/// What one run did. Success: no failure, every state finite, no contact in the
/// sweep's environment (if any), the controller's own verdict passed
/// ([`Controller::verdict`](crate::control::Controller::verdict)), and from `settling_time`
/// to the end (at least `hold` seconds) the load and every quadrotor within `tolerance`
/// of the reference at every sample (and a rigid load's attitude within
/// `attitude_tolerance` of the reference's).
#[derive(Clone, Debug, PartialEq)]
pub struct RunOutcome {
    /// Run index.
    pub run: usize,
    /// The run's own seed (from the sweep's seed and the index).
    pub seed: u64,
    /// Sizes drawn: quadrotor position (m), velocity (m/s), attitude (rad), rate
    /// (rad/s), load offset (m), slack rise (m).
    pub sizes: [f64; 6],
    /// Judged by the criterion above.
    pub success: bool,
    /// When the run entered the tolerance for good (s), if it did.
    pub settling_time: Option<f64>,
    /// Load position error at the end (m).
    pub final_load_error: f64,
    /// Largest quadrotor position error at the end (m).
    pub final_quad_error: f64,
    /// Largest load error over the run (m).
    pub max_load_error: f64,
    /// Smallest cable tension at any sample (N; 0 when some cable went slack).
    pub min_tension: f64,
    /// Cable switches.
    pub switches: usize,
    /// Why the run failed outright (simulation error, non-finite state, a contact, the
    /// controller's verdict), if it did.
    pub failure: Option<String>,
    /// A rigid load's attitude error drawn (rad) and its attitude error at the end
    /// (rad); `None` for a point load.
    pub load_attitude: Option<(f64, f64)>,
}

/// The seed of run `run` of a sweep seeded `seed`.
pub fn run_seed(seed: u64, run: usize) -> u64 {
    SplitMix64(seed ^ (run as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)).next_u64()
}

/// A direction uniform on the sphere.
fn direction(rng: &mut SplitMix64) -> [f64; 3] {
    let (z, phi) = (rng.symmetric(), std::f64::consts::PI * rng.symmetric());
    let r = (1.0 - z * z).max(0.0).sqrt();
    [r * phi.cos(), r * phi.sin(), z]
}

/// The start of one run: `x_ref` perturbed per `p`, with the sizes drawn.
pub fn perturbed_start(
    team: &Team,
    x_ref: &[f64],
    p: &Perturbation,
    sizes: Sizes,
    seed: u64,
) -> (Vec<f64>, [f64; 6]) {
    let lay = team.layout();
    let mut rng = SplitMix64(seed);
    let size = |max: f64, rng: &mut SplitMix64| match sizes {
        Sizes::Uniform => max * rng.unit(),
        Sizes::Exact => max,
    };
    let drawn = [
        size(p.position, &mut rng),
        size(p.velocity, &mut rng),
        size(p.attitude, &mut rng),
        size(p.rate, &mut rng),
        size(p.load_offset, &mut rng),
        p.slack_rise,
    ];
    let mut delta = vec![0.0; lay.error_len()];
    for i in 0..team.n() {
        let e = lay.quad_error(i).start;
        let blocks = [(0, drawn[0]), (3, drawn[2]), (6, drawn[1]), (9, drawn[3])];
        for (offset, magnitude) in blocks {
            let d = direction(&mut rng);
            for k in 0..3 {
                delta[e + offset + k] = magnitude * d[k];
            }
        }
    }
    let l = lay.load_error().start;
    // The load's velocity error follows its position error (and, on a rigid load, its
    // attitude error, left unperturbed here).
    let lv = l + if lay.load_quaternion().is_some() { 6 } else { 3 };
    let (d, v) = (direction(&mut rng), direction(&mut rng));
    for k in 0..3 {
        delta[l + k] = drawn[4] * d[k];
        delta[lv + k] = drawn[1] * v[k];
    }
    delta[l + 2] += drawn[5];
    // A rigid load's attitude: drawn after everything else, so a point load's starts
    // are what they were.
    if lay.load_quaternion().is_some() {
        let a = size(p.load_attitude, &mut rng);
        let d = direction(&mut rng);
        for k in 0..3 {
            delta[l + 3 + k] = a * d[k];
        }
    }
    let mut x = x_ref.to_vec();
    lay.retract(x_ref, &delta, &mut x);
    (x, drawn)
}

/// The angle between a rigid load's attitudes in `x` and `y` (rad); `None` for a point
/// load.
fn load_attitude_error(team: &Team, x: &[f64], y: &[f64]) -> Option<f64> {
    let r = team.layout().load_quaternion()?;
    let qx: [f64; 4] = x[r.clone()].try_into().expect("4");
    let qy: [f64; 4] = y[r].try_into().expect("4");
    Some(crate::math::norm(crate::math::quat_log(crate::math::quat_mul(
        crate::math::quat_conj(qy),
        qx,
    ))))
}

/// Runs the sweep's runs `runs` (a subset of `0 .. settings.runs`, any order), each from
/// a perturbation of `reference` at its start, under a fresh controller from `make`
/// (on the reference's clock), in parallel on rayon's pool; calls `progress` after each.
/// Outcomes come back in the order of `runs`.
pub fn sweep<C: Controller, F: Fn() -> C + Sync>(
    team: &Team,
    reference: &(dyn Trajectory + Sync),
    make: F,
    settings: &SweepSettings,
    runs: &[usize],
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Vec<RunOutcome>, PipelineError> {
    settings.check(team)?;
    if let Some(r) = runs.iter().find(|r| **r >= settings.runs) {
        return Err(PipelineError::Settings(format!(
            "sweep run {r} is outside 0..{}",
            settings.runs
        )));
    }
    let outcomes: Vec<Option<RunOutcome>> = runs
        .par_iter()
        .map(|&run| {
            if crate::limits::interrupted() {
                return None;
            }
            let (_, outcome) = fly_and_judge(team, reference, make(), settings, run);
            if let Some(p) = progress {
                p();
            }
            Some(outcome)
        })
        .collect();
    if crate::limits::interrupted() {
        // Runs cut short would be judged as failures: no partial sweep is returned.
        return Err(PipelineError::Interrupted);
    }
    Ok(outcomes.into_iter().flatten().collect())
}

/// Flies run `run` of a sweep alone, exactly as [`sweep`] flies it (the same start, the
/// same flight seed, a fresh controller from `make`), and returns its trace beside its
/// outcome, which equals the sweep's for that run: a failing row of a sweep's CSV
/// replayed to be looked at. The trace is `None` when the simulation itself failed (the
/// outcome's `failure` says why).
pub fn replay<C: Controller>(
    team: &Team,
    reference: &(dyn Trajectory + Sync),
    make: impl FnOnce() -> C,
    settings: &SweepSettings,
    run: usize,
) -> Result<(Option<Trace>, RunOutcome), PipelineError> {
    settings.check(team)?;
    if run >= settings.runs {
        return Err(PipelineError::Settings(format!(
            "sweep run {run} is outside 0..{}: replay a run below the sweep's number of runs",
            settings.runs
        )));
    }
    Ok(fly_and_judge(team, reference, make(), settings, run))
}

/// Run `run`'s start and seeds, flown under `controller` (on the reference's clock) and
/// judged.
fn fly_and_judge<C: Controller>(
    team: &Team,
    reference: &(dyn Trajectory + Sync),
    controller: C,
    settings: &SweepSettings,
    run: usize,
) -> (Option<Trace>, RunOutcome) {
    let mut x_ref = vec![0.0; team.layout().state_len()];
    reference.state(reference.start(), &mut x_ref);
    let seed = run_seed(settings.seed, run);
    let (x0, sizes) = perturbed_start(team, &x_ref, &settings.perturbation, settings.sizes, seed);
    let controller = Shifted {
        inner: controller,
        offset: reference.start(),
    };
    judge(team, reference, &controller, &x0, settings, run, seed, sizes)
}

/// Simulates one run and judges it; returns the trace too (`None` when the simulation
/// failed).
fn judge(
    team: &Team,
    reference: &(dyn Trajectory + Sync),
    controller: &dyn Controller,
    x0: &[f64],
    settings: &SweepSettings,
    run: usize,
    seed: u64,
    sizes: [f64; 6],
) -> (Option<Trace>, RunOutcome) {
    let mut out = RunOutcome {
        run,
        seed,
        sizes,
        success: false,
        settling_time: None,
        final_load_error: f64::NAN,
        final_quad_error: f64::NAN,
        max_load_error: f64::NAN,
        min_tension: f64::NAN,
        switches: 0,
        failure: None,
        load_attitude: None,
    };
    let lay = team.layout();
    let mut x_ref = vec![0.0; lay.state_len()];
    reference.state(reference.start(), &mut x_ref);
    let drawn_attitude = load_attitude_error(team, x0, &x_ref);
    out.load_attitude = drawn_attitude.map(|a| (a, f64::NAN));
    let flight = settings.flight.as_ref().map(|f| Flight {
        seed: run_seed(f.seed, run),
        ..f.clone()
    });
    let flown = crate::flight::run(team, controller, x0, &settings.sim, flight.as_ref(), None);
    let mut trace = match flown {
        Ok(t) => t,
        Err(e) => {
            out.failure = Some(e.to_string());
            return (None, out);
        }
    };
    if let Some(env) = &settings.environment {
        trace.check_world(team, env);
    }
    let dist = |x: &[f64], y: &[f64], r: std::ops::Range<usize>| {
        r.map(|j| (x[j] - y[j]).powi(2)).sum::<f64>().sqrt()
    };
    let mut last_outside = None;
    let (mut max_load, mut load, mut quad, mut attitude) = (0.0f64, 0.0, 0.0, None);
    let end = trace.final_state().to_vec();
    for k in 0..trace.len() {
        let x = trace.state(k);
        if x.iter().any(|v| !v.is_finite()) {
            out.failure = Some(format!("non-finite state at t = {}", trace.times[k]));
            return (Some(trace), out);
        }
        reference.state(trace.times[k] + reference.start(), &mut x_ref);
        load = dist(x, &x_ref, lay.load_position());
        quad = (0..team.n())
            .map(|i| dist(x, &x_ref, lay.quad_position(i)))
            .fold(0.0, f64::max);
        max_load = max_load.max(load);
        attitude = load_attitude_error(team, x, &x_ref);
        let target = if settings.settle_at_end {
            &end[..]
        } else {
            &x_ref[..]
        };
        let off = |r: std::ops::Range<usize>| dist(x, target, r) > settings.tolerance;
        if off(lay.load_position())
            || (!settings.load_only && (0..team.n()).any(|i| off(lay.quad_position(i))))
            || load_attitude_error(team, x, target).is_some_and(|a| a > settings.attitude_tolerance)
        {
            last_outside = Some(k);
        }
    }
    if let (Some(d), Some(a)) = (drawn_attitude, attitude) {
        out.load_attitude = Some((d, a));
    }
    out.final_load_error = load;
    out.final_quad_error = quad;
    out.max_load_error = max_load;
    out.min_tension = trace.tensions.iter().copied().fold(f64::INFINITY, f64::min);
    out.switches = trace.switches.len();
    out.settling_time = settling_time(&trace.times, last_outside);
    let t_end = trace.times[trace.len() - 1];
    out.success = out.settling_time.is_some_and(|t| t <= t_end - settings.hold);
    if let Some(c) = trace.contacts.first() {
        out.success = false;
        out.failure = Some(format!("contact: {c}"));
    }
    // A controller that did not do its job (an NMPC that flew open loop) fails the run,
    // however close the load came: the figures are not the controller's.
    if let Err(why) = controller.verdict() {
        out.success = false;
        out.failure.get_or_insert(format!("controller: {why}"));
    }
    (Some(trace), out)
}

/// The settling time of a run sampled at `times` whose last sample outside the
/// tolerance is `last_outside`: the first sample after it (the first sample when none
/// was outside), `None` when the last sample itself was outside.
pub fn settling_time(times: &[f64], last_outside: Option<usize>) -> Option<f64> {
    match last_outside {
        None => times.first().copied(),
        Some(k) if k + 1 < times.len() => Some(times[k + 1]),
        Some(_) => None,
    }
}

/// The header row of a sweep CSV.
pub const SWEEP_HEADER: &str = "run,seed,position,velocity,attitude_deg,rate,load_offset,slack_rise,success,settling_time,final_load_error,final_quad_error,max_load_error,min_tension,switches,failure";
/// The columns a rigid load's sweep adds at the end of [`SWEEP_HEADER`]: the load's
/// attitude error drawn (degrees) and at the end (rad).
pub const RIGID_COLUMNS: &str = "load_attitude_deg,final_load_attitude_error";

/// The header of a sweep CSV of outcomes like `outcomes` (rigid loads add columns).
fn header_for(outcomes: &[RunOutcome]) -> String {
    if outcomes.iter().any(|o| o.load_attitude.is_some()) {
        format!("{SWEEP_HEADER},{RIGID_COLUMNS}")
    } else {
        SWEEP_HEADER.to_string()
    }
}

/// Writes outcomes as CSV lines (no header), numbers in shortest round-trip form.
pub fn sweep_rows(outcomes: &[RunOutcome]) -> String {
    let mut s = String::new();
    for o in outcomes {
        let settle = o.settling_time.map_or(String::new(), |t| Num(t).to_string());
        let failure = o.failure.as_deref().unwrap_or("").replace([',', '\n', '\r'], ";");
        s.push_str(&format!("{},{}", o.run, o.seed));
        for v in [
            o.sizes[0],
            o.sizes[1],
            o.sizes[2].to_degrees(),
            o.sizes[3],
            o.sizes[4],
            o.sizes[5],
        ] {
            s.push_str(&format!(",{}", Num(v)));
        }
        s.push_str(&format!(",{},{settle}", u8::from(o.success)));
        for v in [
            o.final_load_error,
            o.final_quad_error,
            o.max_load_error,
            o.min_tension,
        ] {
            s.push_str(&format!(",{}", Num(v)));
        }
        s.push_str(&format!(",{},{failure}", o.switches));
        if let Some((drawn, last)) = o.load_attitude {
            s.push_str(&format!(",{},{}", Num(drawn.to_degrees()), Num(last)));
        }
        s.push('\n');
    }
    s
}

/// A whole sweep CSV: `# ` comment lines describing the sweep (they must include
/// `runs=N`), the header, the rows in run order.
pub fn sweep_csv(comments: &[String], outcomes: &[RunOutcome]) -> String {
    let mut s = String::new();
    for c in comments {
        s.push_str("# ");
        s.push_str(c);
        s.push('\n');
    }
    s.push_str(&header_for(outcomes));
    s.push('\n');
    s.push_str(&sweep_rows(outcomes));
    s
}

/// The run indices of shard `k` of `of` (1-based): every `of`-th run from `k - 1`.
pub fn shard_runs(runs: usize, k: usize, of: usize) -> Result<Vec<usize>, PipelineError> {
    if of == 0 || k == 0 || k > of {
        return Err(PipelineError::Settings(format!(
            "shard {k}/{of}: K must be between 1 and N (for example --shard 2/4)"
        )));
    }
    Ok((k - 1..runs).step_by(of).collect())
}

/// Merges shard CSVs of one sweep into the file a single run would have written: the
/// same comment lines (`# shard ...` lines dropped), the same header, every run exactly
/// once, in run order.
pub fn merge_sweep_csv(parts: &[String]) -> Result<String, PipelineError> {
    let bad = |m: String| Err(PipelineError::Settings(format!("sweep merge: {m}")));
    if parts.is_empty() {
        return bad("no files given".into());
    }
    let mut comments: Option<Vec<&str>> = None;
    let mut rows: Vec<(usize, &str)> = Vec::new();
    let rigid_header = format!("{SWEEP_HEADER},{RIGID_COLUMNS}");
    let mut found_header: Option<&str> = None;
    for (p, text) in parts.iter().enumerate() {
        if !text.ends_with('\n') {
            return bad(format!(
                "part {} does not end with a newline: it was cut short (a run still writing it, or a full disk); rerun that shard",
                p + 1
            ));
        }
        let mut own = Vec::new();
        let mut header = None;
        for line in text.lines() {
            if let Some(c) = line.strip_prefix("# ") {
                if !c.starts_with("shard ") {
                    own.push(line);
                }
            } else if header.is_none() {
                header = Some(line);
            } else if !line.is_empty() {
                let fields = header.map_or(0, |h| h.split(',').count());
                let cells: Vec<&str> = line.split(',').collect();
                if cells.len() != fields {
                    return bad(format!(
                        "part {}: row `{line:.40}` has {} fields, the header {fields}",
                        p + 1,
                        cells.len()
                    ));
                }
                let index = cells[0].parse::<usize>().ok();
                match index {
                    Some(i) => rows.push((i, line)),
                    None => return bad(format!("part {}: row `{line:.40}` has no run index", p + 1)),
                }
            }
        }
        match header {
            Some(h) if h == SWEEP_HEADER || h == rigid_header => {}
            _ => {
                return bad(format!(
                    "part {} is not a slung sweep CSV (header differs)",
                    p + 1
                ));
            }
        }
        if found_header.is_some_and(|h| Some(h) != header) {
            return bad(format!(
                "part {} comes from a different sweep (its columns differ from part 1's)",
                p + 1
            ));
        }
        found_header = header;
        match &comments {
            None => comments = Some(own),
            Some(c) if *c != own => {
                return bad(format!(
                    "part {} comes from a different sweep (its settings lines differ from part 1's)",
                    p + 1
                ));
            }
            Some(_) => {}
        }
    }
    let comments = comments.unwrap_or_default();
    let runs = comments
        .iter()
        .flat_map(|c| c.split_whitespace())
        .find_map(|w| w.strip_prefix("runs=").and_then(|v| v.parse::<usize>().ok()));
    let Some(runs) = runs else {
        return bad("the settings lines do not say runs=N".into());
    };
    // Each run's seed follows from the sweep's seed and its index: a row whose seed
    // does not is damaged (or from another sweep).
    let seed = comments
        .iter()
        .flat_map(|c| c.split_whitespace())
        .find_map(|w| w.strip_prefix("seed=").and_then(|v| v.parse::<u64>().ok()));
    if let Some(seed) = seed {
        for (i, line) in &rows {
            let theirs = line.split(',').nth(1).and_then(|f| f.parse::<u64>().ok());
            if theirs != Some(run_seed(seed, *i)) {
                return bad(format!(
                    "run {i}'s seed field is not the one the sweep's seed={seed} gives it: the row is damaged"
                ));
            }
        }
    }
    rows.sort_by_key(|r| r.0);
    for (expected, (i, _)) in rows.iter().enumerate() {
        if *i != expected {
            let what = if *i < expected { "twice" } else { "missing" };
            let which = if *i < expected { *i } else { expected };
            return bad(format!(
                "run {which} is {what}; merge every shard of the sweep once"
            ));
        }
    }
    if rows.len() != runs {
        return bad(format!(
            "{} of {runs} runs present; a shard is missing",
            rows.len()
        ));
    }
    let mut s = String::new();
    for c in comments {
        s.push_str(c);
        s.push('\n');
    }
    s.push_str(found_header.unwrap_or(SWEEP_HEADER));
    s.push('\n');
    for (_, line) in rows {
        s.push_str(line);
        s.push('\n');
    }
    Ok(s)
}

/// Distribution summary of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSummary {
    /// Runs.
    pub runs: usize,
    /// Successful runs.
    pub successes: usize,
    /// Settling times of the successful runs: median, 90th percentile, max (s).
    pub settling: [f64; 3],
    /// Final load errors of all runs that finished: median, 90th percentile, max (m).
    pub final_error: [f64; 3],
    /// Smallest tension of all runs that finished: min, median (N).
    pub min_tension: [f64; 2],
}

/// `p`-quantile (nearest rank) of sorted values; NaN when empty.
fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

impl SweepSummary {
    /// Summarises outcomes.
    pub fn of(outcomes: &[RunOutcome]) -> Self {
        let sorted = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v
        };
        let settle = sorted(
            outcomes
                .iter()
                .filter(|o| o.success)
                .filter_map(|o| o.settling_time)
                .collect(),
        );
        let finished: Vec<&RunOutcome> = outcomes.iter().filter(|o| o.failure.is_none()).collect();
        let fin = sorted(finished.iter().map(|o| o.final_load_error).collect());
        let ten = sorted(finished.iter().map(|o| o.min_tension).collect());
        Self {
            runs: outcomes.len(),
            successes: outcomes.iter().filter(|o| o.success).count(),
            settling: [
                quantile(&settle, 0.5),
                quantile(&settle, 0.9),
                quantile(&settle, 1.0),
            ],
            final_error: [quantile(&fin, 0.5), quantile(&fin, 0.9), quantile(&fin, 1.0)],
            min_tension: [quantile(&ten, 0.0), quantile(&ten, 0.5)],
        }
    }

    /// Success rate in `[0, 1]`.
    pub fn rate(&self) -> f64 {
        self.successes as f64 / self.runs.max(1) as f64
    }
}
