//! Planning a task through clutter: a global stage that searches the team's
//! configurations (the load's position and a formation that turns and narrows, each a
//! rest state clear of every obstacle) and a local stage that turns the path into a
//! dynamically feasible, collision-free trajectory by direct collocation with the
//! clearance rows, warm-started through the path's rest states.
//!
//! ```no_run
//! let task = slung::world::Task::open("crates/slung/tests/data/dynobench/window_2robots.task.toml").unwrap();
//! let plan = slung::planner::plan_task(&task, &slung::planner::PlanSettings::default(), None).unwrap();
//! assert!(plan.summary.solved);
//! ```

mod formation;
mod search;

pub use formation::{Configuration, Formation, MAX_CABLE_ANGLE};
pub use search::{GlobalPath, SearchError, SearchSettings, search};

use crate::equilibrium::Equilibrium;
use crate::flatness::{FlatPlan, FlatSettings, Limits, TensionMode, Waypoints, plan_flat};
use crate::model::Team;
use crate::opt::Progress;
use crate::trajectory::Trajectory;
use crate::trajopt::{DircolError, DircolSettings, DircolSolution, Duration, Guess, dircol};
use crate::world::{ClearanceRows, Environment, Task, Tightest, check_samples};

/// Flatness plans tried before the collocation runs: after a failed one the motion a
/// quarter slower and the waypoints twice as close, down to [`MIN_FLAT_SPACING`].
pub const FLAT_ATTEMPTS: usize = 14;

/// The closest a flatness plan's waypoints get (m, in [`Formation::distance`]).
pub const MIN_FLAT_SPACING: f64 = 0.1;

/// Most knots of a task's collocation, refinements included.
pub const MAX_PLAN_KNOTS: usize = 121;

/// Settings of [`plan_task`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlanSettings {
    /// The global stage.
    pub search: SearchSettings,
    /// The motion's duration (s); default `None`: the farthest body's path length over
    /// `speed`, plus a second to start and stop.
    pub duration: Option<f64>,
    /// The farthest body's mean speed the duration is chosen for (m/s). Default 1.
    pub speed: f64,
    /// Knots of the collocation per second of motion (at least 11 in all, at most
    /// [`MAX_PLAN_KNOTS`]); a solution whose spline misses the dynamics by more than
    /// `max_mismatch` is solved again from itself on 1.5 times the knots, up to that
    /// bound. Default 8.
    pub knots_per_second: f64,
    /// Rest states handed to the local stage at most this far apart (m, in
    /// [`Formation::distance`]): the path's configurations subdivided. Default 0.6.
    pub via_spacing: f64,
    /// Try a flatness plan through the path's rest states first (point loads): the load's
    /// minimum-snap path and the cable forces through the rest states' at each, timed by
    /// a rest-to-rest minimum-jerk law along the path; taken when every margin and
    /// clearance holds at every millisecond (up to [`FLAT_ATTEMPTS`] plans, each slower
    /// with closer waypoints), else the collocation runs. Default true.
    pub flat: bool,
    /// The first flatness plan's waypoints at most this far apart (m, in
    /// [`Formation::distance`]). Default 1.
    pub flat_spacing: f64,
    /// The collocation (its duration, knots, guess and clearance rows are the planner's;
    /// its cost, tautness and solver settings are taken as given). Default: effort cost,
    /// cables at least 0.1 mm beyond their length, restarts 1.
    pub local: DircolSettings,
    /// The collocation keeps every clearance at least the margin plus this (m), and the
    /// quadrotors this much farther apart than their spheres need: room for the spline
    /// between its points. Default 0.01.
    pub allowance: f64,
    /// The collocation's spline may leave the dynamics by at most this relative
    /// mismatch. Default 0.1 (as `slung dircol --max-mismatch`).
    pub max_mismatch: f64,
}

impl Default for PlanSettings {
    fn default() -> Self {
        Self {
            search: SearchSettings::default(),
            duration: None,
            speed: 1.0,
            knots_per_second: 8.0,
            via_spacing: 0.6,
            flat: true,
            flat_spacing: 1.0,
            local: DircolSettings {
                taut_margin: Some(1e-4),
                restarts: 1,
                ..DircolSettings::default()
            },
            max_mismatch: 0.1,
            allowance: 0.01,
        }
    }
}

impl PlanSettings {
    /// Checks every field, naming the one at fault.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |m: String| Err(PlanError::Settings(m));
        let s = &self.search;
        if !(1..=10_000_000).contains(&s.max_samples) {
            return bad(format!(
                "max samples must be from 1 to 10,000,000, got {}",
                s.max_samples
            ));
        }
        for (name, v, lo, hi) in [
            ("step", s.step, 1e-3, 10.0),
            ("resolution", s.resolution, 1e-4, 1.0),
            ("inflation", s.inflation, 0.0, 1.0),
            ("speed", self.speed, 1e-2, 100.0),
            ("knots per second", self.knots_per_second, 1.0, 100.0),
            ("via spacing", self.via_spacing, 1e-2, 100.0),
            ("flat spacing", self.flat_spacing, 1e-2, 100.0),
            ("max mismatch", self.max_mismatch, 1e-9, 10.0),
            ("allowance", self.allowance, 0.0, 1.0),
        ] {
            if !(v >= lo && v <= hi) {
                return bad(format!(
                    "{name} must be from {} to {}, got {}",
                    crate::numfmt::Num(lo),
                    crate::numfmt::Num(hi),
                    crate::numfmt::Num(v)
                ));
            }
        }
        if s.resolution > s.step {
            return bad("the resolution must not exceed the step".into());
        }
        if s.shortcuts > 1_000_000 {
            return bad(format!(
                "shortcuts must be at most 1,000,000, got {}",
                s.shortcuts
            ));
        }
        if let Some(t) = self.duration
            && !(t > 0.0 && t <= 600.0)
        {
            return bad(format!(
                "duration must be in (0, 600] s, got {}",
                crate::numfmt::Num(t)
            ));
        }
        Ok(())
    }
}

/// Why a task could not be planned.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// A setting that breaks a rule.
    #[error("planner: {0}")]
    Settings(String),
    /// The global stage found no path.
    #[error(transparent)]
    Search(#[from] SearchError),
    /// The local stage could not be set up.
    #[error(transparent)]
    Local(#[from] DircolError),
}

/// What a plan achieved, judged on its trajectory sampled every millisecond.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanSummary {
    /// The collocation converged, its spline meets the dynamics within the mismatch
    /// bound, every cable stays taut and every clearance stays at or above the margin.
    pub solved: bool,
    /// What was violated, when not solved.
    pub failure: Option<String>,
    /// The motion's duration (s).
    pub duration: f64,
    /// The global stage's wall time (s).
    pub search_time: f64,
    /// The local stage's wall time (s).
    pub local_time: f64,
    /// The tightest pair (none when nothing is checked).
    pub tightest: Option<Tightest>,
    /// The margin clearances are held to (m).
    pub margin: f64,
    /// Least rotor thrust and the least headroom below `u_max` over the motion (N).
    pub rotor_margins: [f64; 2],
    /// Least cable tension over the motion (N).
    pub min_tension: f64,
    /// The integral of every rotor's thrust over the motion (N s).
    pub energy: f64,
    /// The local stage's largest relative dynamics mismatch: the collocation's on its
    /// spline, a flatness plan's residual of the flat map.
    pub max_mismatch: f64,
}

/// A planned task: the global path, the rest states the collocation starts through, and
/// the local stage's trajectory.
#[derive(Clone, Debug)]
pub struct TaskPlan {
    /// The global stage's path.
    pub path: GlobalPath,
    /// The goal's rest state.
    pub goal: Equilibrium,
    /// The rest states between the start and the goal the local stage was guessed
    /// through.
    pub via: Vec<Equilibrium>,
    /// The local stage's trajectory.
    pub local: LocalPlan,
    /// Why the flatness plan was not taken, when the collocation ran.
    pub flat_failure: Option<String>,
    /// Its judgement.
    pub summary: PlanSummary,
}

/// The local stage's trajectory.
#[derive(Clone, Debug)]
pub enum LocalPlan {
    /// A flatness plan through the path's rest states (exact dynamics by the flat map).
    Flat(Box<FlatPlan>),
    /// A collocation through them.
    Collocation(Box<DircolSolution>),
}

impl LocalPlan {
    /// The trajectory.
    pub fn trajectory(&self) -> &dyn Trajectory {
        match self {
            LocalPlan::Flat(p) => p.as_ref(),
            LocalPlan::Collocation(s) => &s.trajectory,
        }
    }
    /// `"flatness"` or `"collocation"`.
    pub fn stage(&self) -> &'static str {
        match self {
            LocalPlan::Flat(_) => "flatness",
            LocalPlan::Collocation(_) => "collocation",
        }
    }
    /// Interior-point iterations (none for a flatness plan).
    pub fn iterations(&self) -> usize {
        match self {
            LocalPlan::Flat(_) => 0,
            LocalPlan::Collocation(s) => s.info.iterations,
        }
    }
}

/// The goal configuration of `task`: its formation when it gives one (the start's
/// turned by the goal's heading otherwise; a rigid load's heading is its goal yaw
/// less its start yaw).
fn goal_configuration(task: &Task) -> Configuration {
    let mut c = Configuration::at(task.goal.load);
    let lay = task.team.layout();
    if let (Some(a), Some(r)) = (task.goal.load_attitude, lay.load_quaternion()) {
        let q0 = &task.start.state[r];
        let yaw0 = crate::math::rpy_from_quat([q0[0], q0[1], q0[2], q0[3]])[2];
        c.heading = a[2] - yaw0;
    }
    c
}

/// Plans `task`: the global search, then the collocation through its rest states. A
/// search that finds no path, or a transcription that cannot be set up, is an error;
/// a collocation that does not meet the dynamics or the clearances is returned with
/// `summary.solved` false and the reason.
pub fn plan_task(
    task: &Task,
    settings: &PlanSettings,
    progress: Option<Progress>,
) -> Result<TaskPlan, PlanError> {
    settings.validate()?;
    let team = &task.team;
    let formation = Formation::new(team, &task.start);
    let started = std::time::Instant::now();
    let goal_c = goal_configuration(task);
    let path = search(
        &formation,
        &task.environment,
        task.margin,
        Configuration::at(array3(&task.start.state[team.layout().load_position()])),
        goal_c,
        &settings.search,
    )?;
    let goal = match &task.goal.formation {
        Some(f) => f.clone(),
        None => formation
            .rest(&goal_c)
            .expect("the search checked the goal's rest state"),
    };
    let configurations = subdivide(&formation, &path.configurations, settings.via_spacing);
    let via = rest_states(&formation, &configurations[1..configurations.len() - 1]);
    let search_time = started.elapsed().as_secs_f64();
    let reach = path_reach(team, &task.start, &via, &goal);
    let duration = settings.duration.unwrap_or(reach / settings.speed + 1.0);
    let started = std::time::Instant::now();
    let mut flat_failure = None;
    if settings.flat && team.rigid_body().is_none() && task.goal.formation.is_none() {
        // A plan that fails is flown slower with its waypoints closer together.
        let (mut time, mut spacing) = (duration, settings.flat_spacing);
        for _ in 0..FLAT_ATTEMPTS {
            match flat_stage(task, &formation, &path.configurations, time, spacing) {
                Ok((plan, broke)) => {
                    let local_time = started.elapsed().as_secs_f64();
                    let summary = summarize(
                        team,
                        &task.environment,
                        task.margin,
                        plan.as_ref(),
                        broke,
                        plan.margins().max_residual,
                        [search_time, local_time],
                    );
                    if summary.solved {
                        return Ok(TaskPlan {
                            path,
                            goal,
                            via,
                            local: LocalPlan::Flat(plan),
                            flat_failure: None,
                            summary,
                        });
                    }
                    flat_failure = summary.failure;
                    (time, spacing) = next_flat_try(time, spacing);
                }
                Err(e) => {
                    flat_failure = Some(e);
                    (time, spacing) = next_flat_try(time, spacing);
                }
            }
        }
    }
    let knots = ((duration * settings.knots_per_second).ceil() as usize + 1)
        .clamp(crate::trajopt::MIN_KNOTS.max(11), MAX_PLAN_KNOTS);
    let local = DircolSettings {
        knots,
        duration: Duration::Fixed(duration),
        clearance: (!task.environment.is_empty()).then(|| {
            ClearanceRows::new(
                std::sync::Arc::new(task.environment.clone()),
                task.margin + settings.allowance,
            )
        }),
        min_spacing: (team.n() > 1).then(|| {
            let r = team
                .quads()
                .iter()
                .map(|q| q.collision_radius)
                .fold(0.0, f64::max);
            2.0 * r + task.margin + settings.allowance.max(1e-3)
        }),
        ..settings.local.clone()
    };
    let solution = dircol(
        team,
        &task.start,
        &goal,
        &local,
        &Guess::Through {
            via: via.clone(),
            seed: None,
        },
        progress,
    )?;
    // A solution whose spline misses the dynamics between the knots is refined: solved
    // again from itself on half as many knots again.
    let mut solution = solution;
    let mut knots = knots;
    while solution.info.status.converged()
        && solution.quality.max_defect > settings.max_mismatch
        && knots < MAX_PLAN_KNOTS
    {
        knots = (knots * 3 / 2).min(MAX_PLAN_KNOTS);
        let finer = DircolSettings {
            knots,
            ..local.clone()
        };
        let guess = Guess::Previous(Box::new(solution.trajectory.clone()));
        solution = dircol(team, &task.start, &goal, &finer, &guess, None)?;
    }
    let local_time = started.elapsed().as_secs_f64();
    let q = &solution.quality;
    let failure = if !solution.info.status.converged() {
        Some(format!(
            "the collocation did not converge: {:?} after {} iterations (constraint violation {})",
            solution.info.status,
            solution.info.iterations,
            crate::numfmt::Num(solution.info.constraint_violation)
        ))
    } else if q.max_defect > settings.max_mismatch {
        Some(format!(
            "the spline leaves the dynamics by {} (bound {})",
            crate::numfmt::Num(q.max_defect),
            crate::numfmt::Num(settings.max_mismatch)
        ))
    } else if q.slack {
        Some("a cable goes slack on the spline".into())
    } else {
        None
    };
    let summary = summarize(
        team,
        &task.environment,
        task.margin,
        &solution.trajectory,
        failure,
        q.max_defect,
        [search_time, local_time],
    );
    Ok(TaskPlan {
        path,
        goal,
        via,
        local: LocalPlan::Collocation(Box::new(solution)),
        flat_failure,
        summary,
    })
}

/// The flatness plan through the path: its rest states at most `flat_spacing` apart,
/// each a waypoint with its load position and its cable forces `F_1 .. F_{n-1}`, timed
/// along the path by the rest-to-rest minimum-jerk law `s = 10 τ^3 - 15 τ^4 + 6 τ^5` of
/// the farthest body's travel. Returns the plan and its broken margins, if any.
fn flat_stage(
    task: &Task,
    formation: &Formation,
    path: &[Configuration],
    duration: f64,
    spacing: f64,
) -> Result<(Box<FlatPlan>, Option<String>), String> {
    let team = &task.team;
    let lay = team.layout();
    let configurations = subdivide(formation, path, spacing);
    let rests = rest_states(formation, &configurations);
    let legs: Vec<f64> = rests
        .windows(2)
        .map(|w| path_reach(team, &w[0], &[], &w[1]))
        .collect();
    let whole: f64 = legs.iter().sum();
    let mut times = vec![0.0];
    let mut done = 0.0;
    for leg in &legs {
        done += leg;
        times.push(duration * min_jerk_time((done / whole.max(1e-12)).min(1.0)));
    }
    // Legs too short to time apart (a turn in place is timed by its quadrotors' travel,
    // so only a repeated configuration is dropped).
    let mut keep = vec![0];
    for k in 1..times.len() {
        if times[k] - times[*keep.last().expect("non-empty")] > 1e-3 || k + 1 == times.len() {
            keep.push(k);
        }
    }
    if keep.len() < 2 {
        return Err("the path is too short to plan".into());
    }
    let load = keep
        .iter()
        .map(|&k| array3(&rests[k].state[lay.load_position()]))
        .collect();
    let tensions = keep
        .iter()
        .map(|&k| {
            let r = &rests[k];
            (1..team.n())
                .map(|i| {
                    let d = crate::math::sub(
                        array3(&r.state[lay.quad_position(i)]),
                        array3(&r.state[lay.load_position()]),
                    );
                    crate::math::scale(d, r.tensions[i] / crate::math::norm(d))
                })
                .collect()
        })
        .collect();
    let mut waypoints = Waypoints::new(keep.iter().map(|&k| times[k]).collect(), load);
    waypoints.tensions = Some(tensions);
    let radius = team
        .quads()
        .iter()
        .map(|q| q.collision_radius)
        .fold(0.0, f64::max);
    let flat = FlatSettings {
        tensions: TensionMode::Waypoints,
        limits: Limits {
            min_tension: 0.0,
            min_separation: 2.0 * radius + task.margin,
            ..Limits::default()
        },
        ..FlatSettings::default()
    };
    let plan = plan_flat(team, &task.start, &waypoints, &flat)
        .map_err(|e| format!("the flatness plan failed: {e}"))?;
    let violations = plan.margins().violations(&flat.limits);
    let failure = (!violations.is_empty())
        .then(|| format!("the flatness plan breaks its limits: {}", violations.join("; ")));
    Ok((Box::new(plan), failure))
}

/// The next flatness plan's duration and spacing after a failed one: a quarter slower,
/// the waypoints twice as close down to [`MIN_FLAT_SPACING`] (closer waypoints keep the
/// formation nearer the path's; at the same speed their shorter segments swing the cable
/// forces harder, hence both together).
fn next_flat_try(time: f64, spacing: f64) -> (f64, f64) {
    (1.25 * time, (0.5 * spacing).max(MIN_FLAT_SPACING))
}

/// The time fraction at which the minimum-jerk law `10 τ^3 - 15 τ^4 + 6 τ^5` has
/// covered the fraction `s` of the path (bisection: the law is increasing on [0, 1]).
fn min_jerk_time(s: f64) -> f64 {
    let law = |t: f64| t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if law(mid) < s {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The rest state of each configuration of a searched path (the search checked each).
fn rest_states(formation: &Formation, configurations: &[Configuration]) -> Vec<Equilibrium> {
    configurations
        .iter()
        .map(|c| {
            formation
                .rest(c)
                .expect("the search checked every configuration's rest state")
        })
        .collect()
}

/// The path with every edge cut into pieces no longer than `spacing`.
fn subdivide(f: &Formation, path: &[Configuration], spacing: f64) -> Vec<Configuration> {
    let mut out = vec![path[0]];
    for w in path.windows(2) {
        let pieces = (f.distance(&w[0], &w[1]) / spacing).ceil().max(1.0) as usize;
        out.extend((1..=pieces).map(|k| w[0].lerp(&w[1], k as f64 / pieces as f64)));
    }
    out
}

/// The farthest any body (a quadrotor or the load) travels through the rest states.
fn path_reach(team: &Team, start: &Equilibrium, via: &[Equilibrium], goal: &Equilibrium) -> f64 {
    let lay = team.layout();
    let points: Vec<&Equilibrium> = std::iter::once(start).chain(via).chain([goal]).collect();
    (0..team.n())
        .map(|i| lay.quad_position(i))
        .chain([lay.load_position()])
        .map(|r| {
            points
                .windows(2)
                .map(|w| {
                    crate::math::norm(crate::math::sub(
                        array3(&w[1].state[r.clone()]),
                        array3(&w[0].state[r.clone()]),
                    ))
                })
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
}

/// Judges a task's trajectory sampled every millisecond: `failure` is what the local
/// stage already found broken; a clearance below the margin is added here.
pub fn summarize(
    team: &Team,
    env: &Environment,
    margin: f64,
    traj: &dyn Trajectory,
    failure: Option<String>,
    mismatch: f64,
    [search_time, local_time]: [f64; 2],
) -> PlanSummary {
    let lay = team.layout();
    let (t0, t1) = (traj.start(), traj.end());
    let steps = ((t1 - t0) / 1e-3).ceil().max(1.0) as usize;
    let mut x = vec![0.0; lay.state_len()];
    let mut u = vec![0.0; lay.input_len()];
    let mut states = Vec::with_capacity((steps + 1) * x.len());
    let mut times = Vec::with_capacity(steps + 1);
    let mut rotor = [f64::INFINITY, f64::INFINITY];
    let mut min_tension = f64::INFINITY;
    let mut energy = 0.0;
    let u_max: Vec<f64> = team.quads().iter().map(|q| q.max_rotor_thrust).collect();
    for k in 0..=steps {
        let t = (t0 + k as f64 * 1e-3).min(t1);
        traj.state_input(t, &mut x, &mut u);
        for (j, v) in u.iter().enumerate() {
            rotor[0] = rotor[0].min(*v);
            rotor[1] = rotor[1].min(u_max[j / 4] - v);
        }
        let weight = if k == 0 || k == steps { 0.5 } else { 1.0 };
        let dt = if k == steps {
            t1 - (t0 + (k - 1) as f64 * 1e-3)
        } else {
            1e-3
        };
        energy += weight * dt * u.iter().sum::<f64>();
        for tension in team.tensions(&x) {
            min_tension = min_tension.min(tension);
        }
        times.push(t);
        states.extend_from_slice(&x);
    }
    let d = x.len();
    let (_, tightest) = check_samples(
        team,
        env,
        times
            .iter()
            .enumerate()
            .map(|(k, t)| (*t, &states[k * d..(k + 1) * d])),
    );
    let failure = failure.or_else(|| {
        tightest
            .filter(|t| t.clearance.value < margin)
            .map(|t| format!("{t}, below the margin {} m", crate::numfmt::Num(margin)))
    });
    PlanSummary {
        solved: failure.is_none(),
        failure,
        duration: t1 - t0,
        search_time,
        local_time,
        tightest,
        margin,
        rotor_margins: rotor,
        min_tension,
        energy,
        max_mismatch: mismatch,
    }
}

fn array3(v: &[f64]) -> [f64; 3] {
    [v[0], v[1], v[2]]
}
