//! Direct collocation (paper IV-B): a move between two equilibria transcribed by
//! Hermite–Simpson collocation and solved by interior point with exact sparse
//! derivatives, then judged on the spline it defines.
//!
//! Quaternions: knot and midpoint quaternions are plain variables and their norm is left
//! to the dynamics, which preserve it (the discretisation drifts by about h^4 per
//! interval; [`Quality::quaternion_error`] reports it, and sampled states are
//! normalised). The start state is fixed whole; at the goal only the vector part of
//! `conj(q_goal) q` is fixed (3 rows per quadrotor). Norm constraints, or all four
//! components at the goal, would constrain a quantity the inputs cannot move: the
//! constraints become nearly dependent and the solver stalls (tried: every start failed). With the tautness
//! constraint on, `f` uses the taut cable law at every point (the program is smooth);
//! without it, MODEL.md's hybrid law, as the paper did.

mod nlp;

use crate::dynamics::Layout;
use crate::equilibrium::Equilibrium;
use crate::flatness::{FlatSettings, Waypoints, plan_flat};
use crate::math::SplitMix64;
use crate::model::Team;
use crate::opt::{Nlp, Progress, SolveInfo, SolverSettings, solve_with_progress};
use crate::trajectory::Trajectory;
use nlp::Transcription;

/// Total time of the move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Duration {
    /// Exactly this long (s); interval lengths vary within the step bounds.
    Fixed(f64),
    /// Anywhere in `[min, max]` (s); pair with a time cost.
    Free {
        /// Shortest (s).
        min: f64,
        /// Longest (s).
        max: f64,
    },
}

/// Most knots of a transcription (the sparse KKT system of 500 knots for n = 3 has
/// about 60,000 rows).
pub const MAX_KNOTS: usize = 500;
/// Fewest knots of a transcription: with 5 or fewer the interior point finds too few
/// degrees of freedom once the start, the goal and the spacing rows are counted (seen
/// for n = 2, 3 and 6 and for rigid loads alike), so no such program can be solved.
pub const MIN_KNOTS: usize = 6;
/// Most quadrotors direct collocation takes.
pub const MAX_TEAM: usize = 8;

/// Running cost `integral (effort |u|^2 + hover |u - u_goal|^2) dt + time * T`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cost {
    /// Weight on input effort `|u|^2`.
    pub effort: f64,
    /// Weight on the deviation from the goal equilibrium's thrusts.
    pub hover: f64,
    /// Weight on the total time.
    pub time: f64,
}

impl Cost {
    /// No cost: a feasibility problem (the paper's only solvable case).
    pub fn none() -> Self {
        Self::default()
    }
    /// Input effort, weight 1.
    pub fn effort() -> Self {
        Self {
            effort: 1.0,
            ..Self::default()
        }
    }
    /// Deviation from hover, weight 1.
    pub fn hover() -> Self {
        Self {
            hover: 1.0,
            ..Self::default()
        }
    }
}

/// Settings of [`dircol`].
#[derive(Clone, Debug, PartialEq)]
pub struct DircolSettings {
    /// Knots (intervals + 1). Default 21.
    pub knots: usize,
    /// Total time. Default fixed 3 s (with uniform steps, see `step_ratio`).
    pub duration: Duration,
    /// Running cost. Default effort.
    pub cost: Cost,
    /// Every cable at least `L_i + margin` long at every knot and midpoint (m). Default
    /// `Some(0.002)`, the equilibrium program's margin; `None` leaves cables free to
    /// go slack (and `f` hybrid).
    pub taut_margin: Option<f64>,
    /// Quadrotors at least this far apart at every knot and midpoint (m). Default none.
    pub min_spacing: Option<f64>,
    /// Keep every body clear of an environment's obstacles by the margin at every knot
    /// and midpoint, and the quadrotors and the load inside its bounds: each quadrotor's
    /// sphere and a point load's by the signed distance, every cable (its ends at a rigid
    /// load's attachment points) by the segment's, a rigid load's box by a separating
    /// plane per obstacle and its corners, all with exact first and second derivatives.
    /// Default none.
    pub clearance: Option<crate::world::ClearanceRows>,
    /// Fix the first and last inputs to the equilibria's (rest at both ends, so the
    /// team can hold the goal). Default true.
    pub fix_end_inputs: bool,
    /// Interval lengths stay within `[T/(N-1)/r, r T/(N-1)]` of the uniform step for
    /// `r` this ratio (free duration: of its bounds), the total fixed by a constraint.
    /// Default 1: uniform steps, the interval lengths fixed. Free steps make every
    /// defect bilinear in `h`; measured on the paper3 move, they took the costed solve
    /// from 12-25 interior-point iterations to 56-150, for an optimum 0.18 % cheaper
    /// whose spline matches the dynamics three times worse.
    pub step_ratio: f64,
    /// Interior-point settings (default tolerance 1e-6, constraints to 1e-8, 500 iterations, 60 s, adaptive
    /// barrier, no inner refinement).
    pub solver: SolverSettings,
    /// Samples per interval for the quality check on the spline. Default 20.
    pub check_samples: usize,
    /// Restarts when the solver fails: first from the flatness guess, then from seeded
    /// perturbations of the paper's. Default 2. A failed result is the attempt with the
    /// smallest constraint violation.
    pub restarts: usize,
}

impl Default for DircolSettings {
    fn default() -> Self {
        Self {
            knots: 21,
            duration: Duration::Fixed(3.0),
            cost: Cost::effort(),
            taut_margin: Some(0.002),
            min_spacing: None,
            clearance: None,
            fix_end_inputs: true,
            step_ratio: 1.0,
            solver: SolverSettings {
                tol: 1e-6,
                constraint_tol: 1e-8,
                max_iterations: 500,
                max_wall_time: 60.0,
                print_level: 0,
                adaptive_mu: true,
                refine_linear_solves: false,
                ..SolverSettings::default()
            },
            check_samples: 20,
            restarts: 2,
        }
    }
}

impl DircolSettings {
    /// `[h_min, h_max]` of every interval.
    fn step_bounds(&self) -> (f64, f64) {
        let intervals = (self.knots - 1) as f64;
        let (lo, hi) = match self.duration {
            Duration::Fixed(t) => (t, t),
            Duration::Free { min, max } => (min, max),
        };
        (lo / intervals / self.step_ratio, hi / intervals * self.step_ratio)
    }

    /// Whether the total time needs its own constraint (a fixed duration with free
    /// steps; uniform steps, `step_ratio = 1`, fix it already).
    pub(crate) fn duration_row(&self) -> bool {
        matches!(self.duration, Duration::Fixed(_)) && self.step_ratio > 1.0
    }

    /// Checks every field, naming the one at fault.
    pub fn validate(&self) -> Result<(), DircolError> {
        let bad = |m: String| Err(DircolError::Settings(m));
        if !(MIN_KNOTS..=MAX_KNOTS).contains(&self.knots) {
            return bad(format!(
                "knots must be from {MIN_KNOTS} to {MAX_KNOTS}, got {}",
                self.knots
            ));
        }
        match self.duration {
            Duration::Fixed(t) if !(t > 0.0 && t.is_finite()) => {
                return bad(format!(
                    "duration must be positive, got {}",
                    crate::numfmt::Num(t)
                ));
            }
            Duration::Free { min, max } if !(min > 0.0 && max >= min && max.is_finite()) => {
                return bad(format!(
                    "free duration needs 0 < min <= max, got [{}, {}]",
                    crate::numfmt::Num(min),
                    crate::numfmt::Num(max)
                ));
            }
            _ => {}
        }
        let c = &self.cost;
        if [c.effort, c.hover, c.time]
            .iter()
            .any(|w| !(*w >= 0.0 && w.is_finite()))
        {
            return bad("cost weights must be finite and non-negative".into());
        }
        if self.taut_margin.is_some_and(|m| !(m >= 0.0 && m.is_finite())) {
            return bad("taut margin must be finite and non-negative".into());
        }
        if self.min_spacing.is_some_and(|m| !(m > 0.0 && m.is_finite())) {
            return bad("min spacing must be positive".into());
        }
        if !(self.step_ratio >= 1.0 && self.step_ratio.is_finite()) {
            return bad(format!(
                "step ratio must be at least 1, got {}",
                crate::numfmt::Num(self.step_ratio)
            ));
        }
        if !(2..=1000).contains(&self.check_samples) {
            return bad("check samples must be from 2 to 1000 per interval".into());
        }
        Ok(())
    }
}

/// The initial guess.
#[derive(Clone, Debug)]
pub enum Guess {
    /// The paper's: states interpolated linearly from start to goal (quaternions
    /// normalised), every input held at the start's (zero-order hold). With a seed,
    /// positions are perturbed by up to 5 cm and inputs by up to 10 %.
    Paper {
        /// Seed of the perturbation (none: the exact paper guess).
        seed: Option<u64>,
    },
    /// A flatness plan from the start's load position to the goal's (rest to rest,
    /// minimum snap, tensions shared), sampled at the knots: dynamically exact where the
    /// formation does not change. With a seed, perturbed as above.
    Flatness {
        /// Seed of the perturbation.
        seed: Option<u64>,
    },
    /// A previous solution (of this or a related problem), sampled at the new knots with
    /// its time scaled to the new duration: a warm start.
    Previous(Box<DircolTrajectory>),
    /// Through these rest states (formations on the way: around an obstacle, narrowed
    /// for a gap) between the start and the goal: positions and inputs interpolated
    /// linearly between consecutive ones (quaternions normalised) with the legs' constant
    /// velocities, each leg's time in proportion to the farthest any quadrotor or the load
    /// moves on it. With a seed, perturbed as above.
    Through {
        /// The rest states between the start and the goal, in order.
        via: Vec<Equilibrium>,
        /// Seed of the perturbation.
        seed: Option<u64>,
    },
}

/// Why a transcription could not be set up.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DircolError {
    /// A setting that breaks a rule.
    #[error("dircol: {0}")]
    Settings(String),
    /// The start or goal is not a state and input of this team.
    #[error("dircol: {0}")]
    Endpoints(String),
    /// The flatness guess could not be planned.
    #[error("dircol: the flatness guess failed: {0}")]
    Guess(String),
}

/// How good a solution is, judged on the spline it defines, not only at collocation
/// points: the dynamics mismatch `|dx/dt - f(x, u)|_inf / max(1, |f|_inf)` with MODEL.md's
/// hybrid law, sampled `check_samples` times per interval, and the cables' state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quality {
    /// Largest mismatch.
    pub max_defect: f64,
    /// RMS mismatch.
    pub rms_defect: f64,
    /// Smallest cable tension at the samples (N).
    pub min_tension: f64,
    /// Some cable slack at some sample.
    pub slack: bool,
    /// Largest `|q| - 1` of any quaternion at the knots.
    pub quaternion_error: f64,
}

/// A solved (or failed) transcription.
#[derive(Clone, Debug)]
pub struct DircolSolution {
    /// Solver status and diagnostics.
    pub info: SolveInfo,
    /// The trajectory it defines.
    pub trajectory: DircolTrajectory,
    /// Its quality.
    pub quality: Quality,
    /// Objective value.
    pub cost: f64,
    /// Solves run (the first guess, then restarts while the solver failed).
    pub attempts: usize,
    /// Wall time of all attempts (s).
    pub wall_time: f64,
}

impl DircolSolution {
    /// The solver converged and the spline respects the dynamics (`max_defect <= tol`)
    /// with no cable slack.
    pub fn acceptable(&self, tol: f64) -> bool {
        self.info.status.converged() && self.quality.max_defect <= tol && !self.quality.slack
    }
}

/// The trajectory of a collocation solution: the cubic Hermite spline of the knot states
/// and their derivatives (quaternions normalised when sampled), inputs linear between
/// knots (first-order hold).
#[derive(Clone, Debug)]
pub struct DircolTrajectory {
    layout: Layout,
    /// Knot times (s).
    pub times: Vec<f64>,
    /// Knot states, row-major.
    pub states: Vec<f64>,
    /// Knot inputs, row-major.
    pub inputs: Vec<f64>,
    /// `f` at the knots, row-major.
    derivatives: Vec<f64>,
}

impl DircolTrajectory {
    /// Interval and local time of `t` (clamped).
    fn locate(&self, t: f64) -> (usize, f64, f64) {
        let (j, s) = crate::trajectory::segment(&self.times, t);
        (j, s, self.times[j + 1] - self.times[j])
    }

    /// The spline's state and its time derivative at `t`, unnormalised.
    pub fn spline(&self, t: f64, x: &mut [f64], dx: &mut [f64]) {
        let d = self.layout.state_len();
        let (j, s, h) = self.locate(t);
        let (x0, x1) = (
            &self.states[j * d..(j + 1) * d],
            &self.states[(j + 1) * d..(j + 2) * d],
        );
        let (f0, f1) = (
            &self.derivatives[j * d..(j + 1) * d],
            &self.derivatives[(j + 1) * d..(j + 2) * d],
        );
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        let (d00, d10, d01, d11) = (
            6.0 * s2 - 6.0 * s,
            3.0 * s2 - 4.0 * s + 1.0,
            -6.0 * s2 + 6.0 * s,
            3.0 * s2 - 2.0 * s,
        );
        for a in 0..d {
            x[a] = h00 * x0[a] + h10 * h * f0[a] + h01 * x1[a] + h11 * h * f1[a];
            dx[a] = (d00 * x0[a] + d01 * x1[a]) / h + d10 * f0[a] + d11 * f1[a];
        }
    }
}

impl Trajectory for DircolTrajectory {
    fn layout(&self) -> Layout {
        self.layout
    }
    fn start(&self) -> f64 {
        self.times[0]
    }
    fn end(&self) -> f64 {
        self.times[self.times.len() - 1]
    }
    fn state(&self, t: f64, out: &mut [f64]) {
        let mut dx = vec![0.0; out.len()];
        self.spline(t, out, &mut dx);
        self.layout.normalize_quaternions(out);
    }
    fn input(&self, t: f64, out: &mut [f64]) {
        let m = self.layout.input_len();
        let (j, s, _) = self.locate(t);
        for (e, o) in out.iter_mut().enumerate().take(m) {
            *o = (1.0 - s) * self.inputs[j * m + e] + s * self.inputs[(j + 1) * m + e];
        }
    }
}

/// `(t, x, u)`: the guess's state and input at time `t`.
type Sampler<'a> = dyn Fn(f64, &mut [f64], &mut [f64]) + 'a;

/// The state a fraction `s` of the way from `ends[0]` to `ends[1]`, linearly, with the
/// quaternions normalised.
fn interpolate(team: &Team, ends: [&Equilibrium; 2], s: f64, x: &mut [f64]) {
    let lay = team.layout();
    for (a, v) in x.iter_mut().enumerate() {
        *v = (1.0 - s) * ends[0].state[a] + s * ends[1].state[a];
    }
    for r in (0..team.n())
        .map(|i| lay.quad_quaternion(i))
        .chain(lay.load_quaternion())
    {
        let norm = x[r.clone()].iter().map(|v| v * v).sum::<f64>().sqrt();
        x[r].iter_mut().for_each(|v| *v /= norm);
    }
}

/// The initial point of the program.
fn initial_point(
    tr: &Transcription,
    team: &Team,
    start: &Equilibrium,
    goal: &Equilibrium,
    settings: &DircolSettings,
    guess: &Guess,
) -> Result<Vec<f64>, DircolError> {
    let lay = team.layout();
    let (d, m, knots) = (tr.d, tr.m, tr.knots);
    let total = match settings.duration {
        Duration::Fixed(t) => t,
        Duration::Free { min, max } => 0.5 * (min + max),
    };
    let h = total / (knots - 1) as f64;
    let mut z = vec![0.0; tr.num_variables()];
    // (state, input) at time t of the guess.
    let sample: Box<Sampler<'_>> = match guess {
        Guess::Paper { .. } => Box::new(move |t: f64, x: &mut [f64], u: &mut [f64]| {
            interpolate(team, [start, goal], t / total, x);
            u.copy_from_slice(&start.input);
        }),
        Guess::Through { via, .. } => {
            for (k, e) in via.iter().enumerate() {
                if e.state.len() != d || e.input.len() != m {
                    return Err(DircolError::Guess(format!(
                        "via[{k}] is not a rest state of this team ({} state and {} input values, not {d} and {m})",
                        e.state.len(),
                        e.input.len()
                    )));
                }
            }
            let points: Vec<&Equilibrium> = std::iter::once(start).chain(via).chain([goal]).collect();
            // Each leg takes time in proportion to the farthest any body (a quadrotor or
            // the load) moves on it, so the fastest body keeps one speed.
            let positions = |i: usize| {
                (0..team.n())
                    .map(move |q| lay.quad_position(q))
                    .chain([lay.load_position()])
                    .map(move |r| (i, r))
            };
            let reach: Vec<f64> = (0..points.len() - 1)
                .map(|j| {
                    positions(j)
                        .map(|(_, r)| {
                            let (a, b) = (&points[j].state[r.clone()], &points[j + 1].state[r]);
                            a.iter()
                                .zip(b)
                                .map(|(p, q)| (q - p) * (q - p))
                                .sum::<f64>()
                                .sqrt()
                        })
                        .fold(0.0, f64::max)
                })
                .collect();
            let whole: f64 = reach.iter().sum();
            let ends: Vec<f64> = reach
                .iter()
                .scan(0.0, |acc, r| {
                    *acc += if whole > 0.0 {
                        r / whole
                    } else {
                        1.0 / reach.len() as f64
                    };
                    Some(*acc * total)
                })
                .collect();
            Box::new(move |t: f64, x: &mut [f64], u: &mut [f64]| {
                let j = ends.partition_point(|e| *e < t).min(ends.len() - 1);
                let t0 = if j == 0 { 0.0 } else { ends[j - 1] };
                let span = ends[j] - t0;
                let w = if span > 0.0 {
                    ((t - t0) / span).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                let (a, b) = (points[j], points[j + 1]);
                interpolate(team, [a, b], w, x);
                // Each cable kept at its length (stretched as interpolated between the two
                // rest states): a cable between formations would otherwise stretch by
                // centimetres, a force far above any the program could balance.
                for q in 0..team.n() {
                    let stretch = |e: &Equilibrium| {
                        let (p, c) = (&e.state[lay.quad_position(q)], team.anchor(&e.state, q).0);
                        (0..3).map(|k| (p[k] - c[k]).powi(2)).sum::<f64>().sqrt()
                    };
                    let len = (1.0 - w) * stretch(a) + w * stretch(b);
                    let c = team.anchor(x, q).0;
                    let r = lay.quad_position(q);
                    let d: Vec<f64> = (0..3).map(|k| x[r.start + k] - c[k]).collect();
                    let now = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                    if now > 0.0 {
                        for k in 0..3 {
                            x[r.start + k] = c[k] + len * d[k] / now;
                        }
                    }
                }
                // Velocities of the straight legs (body rates stay zero).
                let vel = (0..team.n()).map(|q| (lay.quad_position(q), lay.quad_velocity(q)));
                for (p, v) in vel.chain([(lay.load_position(), lay.load_velocity())]) {
                    for (pk, vk) in p.zip(v) {
                        x[vk] = if span > 0.0 {
                            (b.state[pk] - a.state[pk]) / span
                        } else {
                            0.0
                        };
                    }
                }
                for (e, v) in u.iter_mut().enumerate() {
                    *v = (1.0 - w) * a.input[e] + w * b.input[e];
                }
            })
        }
        Guess::Flatness { .. } => {
            let xl0 = &start.state[lay.load_position()];
            let xl1 = &goal.state[lay.load_position()];
            let mut w = Waypoints::new(
                vec![0.0, total],
                vec![[xl0[0], xl0[1], xl0[2]], [xl1[0], xl1[1], xl1[2]]],
            );
            if let Some(q) = lay.load_quaternion() {
                let rpy = |e: &Equilibrium| {
                    let q: [f64; 4] = e.state[q.clone()].try_into().expect("quaternion");
                    crate::flatness::attitude::rpy_from_quat(crate::math::quat_normalize(q))
                };
                w.load_attitude = Some(vec![rpy(start), rpy(goal)]);
            }
            let plan = plan_flat(team, start, &w, &FlatSettings::default())
                .map_err(|e| DircolError::Guess(e.to_string()))?;
            Box::new(move |t: f64, x: &mut [f64], u: &mut [f64]| plan.state_input(t, x, u))
        }
        Guess::Previous(previous) => {
            if previous.layout != lay {
                return Err(DircolError::Guess(
                    "the previous solution is of another team".into(),
                ));
            }
            let scale = (previous.end() - previous.start()) / total;
            let t0 = previous.start();
            Box::new(move |t: f64, x: &mut [f64], u: &mut [f64]| previous.state_input(t0 + t * scale, x, u))
        }
    };
    let (mut x, mut u) = (vec![0.0; d], vec![0.0; m]);
    for k in 0..knots {
        sample(k as f64 * h, &mut x, &mut u);
        let b = tr.knot(k);
        z[b..b + d].copy_from_slice(&x);
        z[b + d..b + d + m].copy_from_slice(&u);
    }
    for j in 0..knots - 1 {
        sample((j as f64 + 0.5) * h, &mut x, &mut u);
        let b = tr.mid(j);
        z[b..b + d].copy_from_slice(&x);
        z[b + d..b + d + m].copy_from_slice(&u);
        z[tr.h(j)] = h;
    }
    let seed = match guess {
        Guess::Paper { seed } | Guess::Flatness { seed } | Guess::Through { seed, .. } => *seed,
        Guess::Previous(_) => None,
    };
    if let Some(seed) = seed {
        let mut rng = SplitMix64(seed);
        let points: Vec<usize> = (0..knots)
            .map(|k| tr.knot(k))
            .chain((0..knots - 1).map(|j| tr.mid(j)))
            .collect();
        for b in points {
            for i in 0..team.n() {
                for a in lay.quad_position(i) {
                    z[b + a] += 0.05 * rng.symmetric();
                }
            }
            for a in lay.load_position() {
                z[b + a] += 0.05 * rng.symmetric();
            }
            for e in 0..m {
                z[b + d + e] *= 1.0 + 0.1 * rng.symmetric();
            }
        }
    }
    tr.init_planes(&mut z);
    Ok(z)
}

/// Solves the move from `start` to `goal` (equilibria of `team`) by direct collocation.
///
/// Returns the solution whatever the solver's status (check
/// [`DircolSolution::acceptable`] and `info.status`); a failed solve is restarted up to
/// `settings.restarts` times, all attempts together within
/// `settings.solver.max_wall_time` (a solve stopped by it ends with
/// [`SolveStatus::MaxTime`](crate::opt::SolveStatus::MaxTime), and no restart follows). Errors only for settings or endpoints that cannot be
/// transcribed, or a first guess that cannot be built.
/// `progress` is called after every interior-point iteration.
pub fn dircol(
    team: &Team,
    start: &Equilibrium,
    goal: &Equilibrium,
    settings: &DircolSettings,
    guess: &Guess,
    progress: Option<Progress>,
) -> Result<DircolSolution, DircolError> {
    settings.validate()?;
    let lay = team.layout();
    if team.n() > MAX_TEAM {
        return Err(DircolError::Settings(format!(
            "the team has {} quadrotors; direct collocation supports at most {MAX_TEAM} (n = 6 takes about 7 s at 21 knots, and the work grows faster than n^3)",
            team.n()
        )));
    }
    if let Some(d) = settings.min_spacing {
        // Every quadrotor hangs within its stretched cable of the load (a tension of at
        // most its rotors' lift), so no spacing beyond twice the longest reach can hold.
        let reach = team
            .quads()
            .iter()
            .zip(team.cables())
            .map(|(q, c)| c.length + 4.0 * q.max_rotor_thrust / c.stiffness)
            .fold(0.0, f64::max);
        if d > 2.0 * reach {
            return Err(DircolError::Settings(format!(
                "min spacing {} m cannot be met: no two quadrotors can be more than {:.3} m apart on these cables",
                crate::numfmt::Num(d),
                2.0 * reach
            )));
        }
    }
    for (name, e) in [("start", start), ("goal", goal)] {
        if let Err(why) = lay.check_state(&e.state) {
            return Err(DircolError::Endpoints(format!("the {name} state {why}")));
        }
        if let Some(k) = e.input.iter().position(|v| !v.is_finite()) {
            return Err(DircolError::Endpoints(format!(
                "the {name} input {k} is not finite"
            )));
        }
    }
    for (name, e) in [("start", start), ("goal", goal)] {
        if e.state.len() != lay.state_len() || e.input.len() != lay.input_len() {
            return Err(DircolError::Endpoints(format!(
                "the {name} has {} state and {} input entries; a team of {} needs {} and {}",
                e.state.len(),
                e.input.len(),
                team.n(),
                lay.state_len(),
                lay.input_len()
            )));
        }
    }
    // The first guess, then (while the solver fails) the flatness guess and seeded
    // perturbations of the paper's: restarts, as the equilibrium program does.
    let mut guesses = vec![guess.clone()];
    for k in 0..settings.restarts {
        guesses.push(if k == 0 {
            Guess::Flatness { seed: None }
        } else {
            Guess::Paper {
                seed: Some(0x5EED_0000 + k as u64),
            }
        });
    }
    let shared = progress.map(|p| std::sync::Arc::new(std::sync::Mutex::new(p)));
    let clock = std::time::Instant::now();
    let mut best: Option<DircolSolution> = None;
    let mut made = 0;
    for (attempt, g) in guesses.iter().enumerate() {
        let left = settings.solver.max_wall_time - clock.elapsed().as_secs_f64();
        if attempt > 0 && left <= 0.0 {
            break;
        }
        made = attempt + 1;
        let mut attempt_settings = settings.clone();
        attempt_settings.solver.max_wall_time = left.max(1e-3);
        let settings = &attempt_settings;
        let tr = Transcription::new(
            team,
            (&start.state, &start.input),
            (&goal.state, &goal.input),
            settings,
        );
        let z0 = match initial_point(&tr, team, start, goal, settings, g) {
            Ok(z) => z,
            Err(e) if attempt == 0 => return Err(e),
            Err(_) => continue,
        };
        let forward: Option<Progress> = shared.clone().map(|p| {
            Box::new(move |it: &crate::opt::Iteration| {
                if let Ok(mut f) = p.lock() {
                    f(it);
                }
            }) as Progress
        });
        let (info, tr) = solve_with_progress(tr, &z0, &settings.solver, forward);
        let cost = info.objective;
        let trajectory = extract(&tr, &info.x);
        let quality = judge(team, &trajectory, settings.check_samples);
        let converged = info.status.converged();
        let sol = DircolSolution {
            info,
            trajectory,
            quality,
            cost,
            attempts: attempt + 1,
            wall_time: clock.elapsed().as_secs_f64(),
        };
        if converged {
            return Ok(sol);
        }
        let timed_out = sol.info.status == crate::opt::SolveStatus::MaxTime;
        if best
            .as_ref()
            .is_none_or(|b| sol.info.constraint_violation < b.info.constraint_violation)
        {
            best = Some(sol);
        }
        if timed_out {
            break;
        }
    }
    let mut sol = best.expect("at least one attempt");
    sol.attempts = made;
    sol.wall_time = clock.elapsed().as_secs_f64();
    Ok(sol)
}

/// The knots of a solution as a trajectory.
fn extract(tr: &Transcription, z: &[f64]) -> DircolTrajectory {
    let (d, m) = (tr.d, tr.m);
    let mut t = DircolTrajectory {
        layout: tr.team.layout(),
        times: vec![0.0],
        states: Vec::new(),
        inputs: Vec::new(),
        derivatives: Vec::new(),
    };
    let mut f = vec![0.0; d];
    for k in 0..tr.knots {
        let b = tr.knot(k);
        t.states.extend_from_slice(&z[b..b + d]);
        t.inputs.extend_from_slice(&z[b + d..b + d + m]);
        tr.team.f(&z[b..b + d], &z[b + d..b + d + m], &mut f);
        t.derivatives.extend_from_slice(&f);
        if k + 1 < tr.knots {
            let last = t.times[k];
            t.times.push(last + z[tr.h(k)].max(1e-12));
        }
    }
    t
}

/// Samples the spline and judges it against the hybrid dynamics.
fn judge(team: &Team, t: &DircolTrajectory, samples: usize) -> Quality {
    let lay = team.layout();
    let (d, m) = (lay.state_len(), lay.input_len());
    let (mut x, mut dx, mut u, mut f) = (vec![0.0; d], vec![0.0; d], vec![0.0; m], vec![0.0; d]);
    let (mut max, mut sum, mut count) = (0.0f64, 0.0, 0usize);
    let mut min_tension = f64::INFINITY;
    let mut slack = false;
    for j in 0..t.times.len() - 1 {
        for s in 0..=samples {
            let time = t.times[j] + (t.times[j + 1] - t.times[j]) * s as f64 / samples as f64;
            t.spline(time, &mut x, &mut dx);
            t.input(time, &mut u);
            team.f(&x, &u, &mut f);
            let scale = f.iter().fold(1.0f64, |a, v| a.max(v.abs()));
            let e = dx.iter().zip(&f).fold(0.0f64, |a, (p, q)| a.max((p - q).abs())) / scale;
            max = max.max(if e.is_nan() { f64::INFINITY } else { e });
            sum += e * e;
            count += 1;
            for (tension, stretch) in team.tensions(&x).iter().zip(team.stretches(&x)) {
                min_tension = min_tension.min(*tension);
                slack |= stretch <= 0.0;
            }
        }
    }
    let quaternions: Vec<_> = (0..team.n())
        .map(|i| lay.quad_quaternion(i))
        .chain(lay.load_quaternion())
        .collect();
    let quaternion_error = (0..t.times.len())
        .flat_map(|k| quaternions.iter().map(move |r| (k, r.clone())))
        .map(|(k, r)| {
            let q = &t.states[k * d..(k + 1) * d][r];
            (q.iter().map(|v| v * v).sum::<f64>().sqrt() - 1.0).abs()
        })
        .fold(0.0, f64::max);
    Quality {
        max_defect: max,
        rms_defect: (sum / count.max(1) as f64).sqrt(),
        min_tension,
        slack,
        quaternion_error,
    }
}

/// `start` turned by `yaw` about the vertical through its load, then moved by `offset`:
/// every position and velocity rotated, every attitude turned, the same thrusts and
/// tensions. An equilibrium again, since gravity is the same in every heading.
pub fn moved(team: &Team, start: &Equilibrium, offset: [f64; 3], yaw: f64) -> Equilibrium {
    let lay = team.layout();
    let turn = crate::math::quat_exp([0.0, 0.0, yaw]);
    let r = crate::math::quat_to_matrix(turn);
    let rot =
        |v: &[f64]| -> [f64; 3] { std::array::from_fn(|k| r[k][0] * v[0] + r[k][1] * v[1] + r[k][2] * v[2]) };
    let xl: Vec<f64> = start.state[lay.load_position()].to_vec();
    let mut state = start.state.clone();
    let positions = (0..team.n())
        .map(|i| lay.quad_position(i))
        .chain([lay.load_position()]);
    for p in positions {
        let rel: Vec<f64> = state[p.clone()].iter().zip(&xl).map(|(a, b)| a - b).collect();
        let turned = rot(&rel);
        for (k, a) in p.enumerate() {
            state[a] = xl[k] + turned[k] + offset[k];
        }
    }
    let velocities = (0..team.n())
        .map(|i| lay.quad_velocity(i))
        .chain([lay.load_velocity()]);
    for v in velocities {
        let turned = rot(&state[v.clone()]);
        state[v].copy_from_slice(&turned);
    }
    for q in (0..team.n())
        .map(|i| lay.quad_quaternion(i))
        .chain(lay.load_quaternion())
    {
        let old: [f64; 4] = state[q.clone()].try_into().expect("quaternion");
        state[q].copy_from_slice(&crate::math::quat_mul(turn, old));
    }
    Equilibrium {
        state,
        input: start.input.clone(),
        tensions: start.tensions.clone(),
    }
}

/// `goal` as `start` moved by `offset` (every position), the same thrusts.
pub fn translated(team: &Team, start: &Equilibrium, offset: [f64; 3]) -> Equilibrium {
    let lay = team.layout();
    let mut state = start.state.clone();
    for i in 0..team.n() {
        for (k, a) in lay.quad_position(i).enumerate() {
            state[a] += offset[k];
        }
    }
    for (k, a) in lay.load_position().enumerate() {
        state[a] += offset[k];
    }
    Equilibrium {
        state,
        input: start.input.clone(),
        tensions: start.tensions.clone(),
    }
}
