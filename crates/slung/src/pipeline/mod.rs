//! The paper's experiments as reusable runs, shared by the CLI's `demo`, the examples
//! and the tests.

use crate::control::discrete::{
    DiscreteLqrController, DiscreteTvlqrController, discrete_tvlqr, dlqr, dlqr_integral,
};
use crate::control::{
    HoverController, Lqr, LqrController, LqrError, LqrWeights, RiccatiSettings, TimeVaryingLqr,
    TvlqrController, lqr, tvlqr,
};
use crate::equilibrium::{Equilibrium, FormationError, symmetric_formation};
use crate::flight::{Flight, fly};
use crate::math::SplitMix64;
use crate::model::Team;
use crate::sim::{CableState, SimError, SimSettings, Trace, simulate};
use crate::trajectory::Trajectory;

mod recipe;
mod recovery;
mod sweep;
pub use recipe::{
    SweepController, SweepDesign, SweepRecipe, SweepReference, discrete_design, geometric_design, nmpc_sweep,
    run_design,
};
pub use recovery::{RecoveryReport, Supervisor};
pub use sweep::{
    MAX_RUNS, Perturbation, RunOutcome, SWEEP_HEADER, Sizes, SweepSettings, SweepSummary, merge_sweep_csv,
    perturbed_start, run_seed, shard_runs, sweep, sweep_csv, sweep_rows,
};

/// The slack-start drop: the closed-form formation with the load raised by `rise` (m),
/// every cable slack, the hover thrusts held open loop. The load falls, the cables
/// catch it, and it bounces on them (nothing damps it unless the cables are damped).
#[derive(Clone, Debug)]
pub struct SlackDrop {
    /// Cable angle from vertical of the formation (rad, default 30 degrees).
    pub cable_angle: f64,
    /// How far the load starts above its equilibrium (m, default 0.3).
    pub rise: f64,
    /// Simulation settings (default 5 s, adaptive at 1e-10, samples every 0.01 s).
    pub settings: SimSettings,
}

impl Default for SlackDrop {
    fn default() -> Self {
        Self {
            cable_angle: 30f64.to_radians(),
            rise: 0.3,
            settings: SimSettings {
                t_final: 5.0,
                integrator: crate::ode::Integrator::adaptive(1e-10, 1e-10),
                sample_dt: 0.01,
            },
        }
    }
}

/// What a slack drop did.
#[derive(Clone, Debug)]
pub struct SlackDropRun {
    /// The sampled run.
    pub trace: Trace,
    /// When every cable was first taut at once (s), if ever.
    pub first_all_taut: Option<f64>,
    /// Largest tension seen at a sample (N), and the equilibrium tension for scale.
    pub max_tension: f64,
    /// The formation's tension (N).
    pub equilibrium_tension: f64,
}

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The formation could not be built.
    #[error(transparent)]
    Formation(#[from] FormationError),
    /// The simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The controller could not be designed.
    #[error(transparent)]
    Lqr(#[from] LqrError),
    /// A setting that breaks a rule (named in the message).
    #[error("{0}")]
    Settings(String),
    /// [`crate::limits::interrupt`] was called during the sweep.
    #[error("the sweep was interrupted")]
    Interrupted,
}

impl SlackDrop {
    /// The start state and the hover controller.
    pub fn start(&self, team: &Team) -> Result<(Vec<f64>, HoverController), PipelineError> {
        let eq = symmetric_formation(team, self.cable_angle, [0.0; 3], 0.0)?;
        let mut x0 = eq.state.clone();
        x0[team.layout().load_position().start + 2] += self.rise;
        Ok((x0, eq.hover()))
    }

    /// Runs the drop.
    pub fn run(
        &self,
        team: &Team,
        progress: Option<&mut dyn FnMut(f64)>,
    ) -> Result<SlackDropRun, PipelineError> {
        let (x0, hover) = self.start(team)?;
        let trace = simulate(team, &hover, &x0, &self.settings, progress)?;
        let n = team.n();
        let (first_all_taut, _) = taut_times(team, &x0, &trace);
        let max_tension = trace.tensions.iter().fold(0.0f64, |a, t| a.max(*t));
        let equilibrium_tension = team.load.mass * team.gravity / (n as f64 * self.cable_angle.cos());
        Ok(SlackDropRun {
            trace,
            first_all_taut,
            max_tension,
            equilibrium_tension,
        })
    }
}

/// The paper's Fig. 4 experiment: LQR about an equilibrium catches a load dropped onto
/// slack cables (or recovers from another perturbed start) and settles.
#[derive(Clone, Debug)]
pub struct LqrCatch {
    /// Simulation settings (default 10 s, adaptive at 1e-9, samples every 0.01 s).
    pub settings: SimSettings,
    /// LQR weights (default: the paper's).
    pub weights: Option<LqrWeights>,
    /// Flight conditions (default none: the ideal simulator, a continuous-time law).
    pub flight: Option<Flight>,
    /// With a control rate in `flight`: fly the discrete LQR at that rate, predicting
    /// across the latency ([`DiscreteLqrController`]), instead of the continuous gain
    /// held (default false: the paper's controller).
    pub discrete: bool,
    /// With `discrete`: integral action on the load's position with this weight
    /// ([`crate::control::discrete::dlqr_integral`]); default none.
    pub integral: Option<f64>,
}

impl Default for LqrCatch {
    fn default() -> Self {
        Self {
            settings: SimSettings {
                t_final: 10.0,
                integrator: crate::ode::Integrator::adaptive(1e-9, 1e-9),
                sample_dt: 0.01,
            },
            weights: None,
            flight: None,
            discrete: false,
            integral: None,
        }
    }
}

/// What an LQR catch did.
#[derive(Clone, Debug)]
pub struct LqrCatchRun {
    /// The sampled run.
    pub trace: Trace,
    /// The design (gain, Riccati residual, closed-loop eigenvalue bound).
    pub lqr: Lqr,
    /// When every cable was first taut at once (s).
    pub first_all_taut: Option<f64>,
    /// From when every cable stayed taut to the end (s).
    pub stays_taut_from: Option<f64>,
    /// `|x_L - x_L*|` at the end (m).
    pub final_load_error: f64,
    /// Largest `|x_i - x_i*|` of any quadrotor at the end (m).
    pub final_quad_error: f64,
}

impl LqrCatch {
    /// Designs the LQR about `eq` and simulates from `x0`.
    pub fn run(&self, team: &Team, eq: &Equilibrium, x0: &[f64]) -> Result<LqrCatchRun, PipelineError> {
        let lay = team.layout();
        let weights = self.weights.clone().unwrap_or_else(|| LqrWeights::paper(lay));
        let design = lqr(team, &eq.state, &eq.input, &weights)?;
        let trace = match (&self.flight, self.flight.as_ref().and_then(|f| f.control_rate)) {
            (None, _) => simulate(team, &LqrController::new(&design, team), x0, &self.settings, None)?,
            (Some(f), Some(rate)) if self.discrete => {
                let d = match self.integral {
                    None => dlqr(team, &eq.state, &eq.input, &weights, rate)?,
                    Some(wi) => dlqr_integral(team, &eq.state, &eq.input, &weights, rate, wi)?,
                };
                let c = DiscreteLqrController::new(&d, team, f.latency);
                fly(team, &c, x0, &self.settings, f, None)?
            }
            (Some(f), _) => fly(
                team,
                &LqrController::new(&design, team),
                x0,
                &self.settings,
                f,
                None,
            )?,
        };
        let (first_all_taut, stays_taut_from) = taut_times(team, x0, &trace);
        let xf = trace.final_state();
        let dist = |r: std::ops::Range<usize>| r.map(|j| (xf[j] - eq.state[j]).powi(2)).sum::<f64>().sqrt();
        let final_load_error = dist(lay.load_position());
        let final_quad_error = (0..team.n())
            .map(|i| dist(lay.quad_position(i)))
            .fold(0.0, f64::max);
        Ok(LqrCatchRun {
            trace,
            lqr: design,
            first_all_taut,
            stays_taut_from,
            final_load_error,
            final_quad_error,
        })
    }
}

/// One seeded run of [`LqrCatch::seeded`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeededCatch {
    /// The flight seed of the run.
    pub seed: u64,
    /// From when the load stayed within the tolerance of its equilibrium to the end
    /// (s); `None` if it was outside at the end.
    pub settling_time: Option<f64>,
    /// Largest `|x_L - x_L*|` over the last `hold` seconds (m).
    pub max_load_error_held: f64,
    /// RMS of `|x_L - x_L*|` over the last `hold` seconds (m).
    pub rms_load_error_held: f64,
}

impl SeededCatch {
    /// Settled: within the tolerance for at least the last `hold` seconds of a run of
    /// `t_final` seconds.
    pub fn settled(&self, t_final: f64, hold: f64) -> bool {
        self.settling_time.is_some_and(|t| t <= t_final - hold + 1e-9)
    }
}

impl LqrCatch {
    /// The catch from `x0` under `self.flight` (which must be given) `runs` times, run
    /// `i` with the flight's seed replaced by `run_seed(seed, i)` as in sweeps, in
    /// parallel; each judged by the load's distance from its equilibrium: when it came
    /// within `tolerance` (m) for good, and its errors over the last `hold` seconds.
    pub fn seeded(
        &self,
        team: &Team,
        eq: &Equilibrium,
        x0: &[f64],
        runs: usize,
        tolerance: f64,
        hold: f64,
    ) -> Result<Vec<SeededCatch>, PipelineError> {
        use rayon::prelude::*;
        let Some(base) = &self.flight else {
            return Err(PipelineError::Settings(
                "seeded catches need flight conditions".into(),
            ));
        };
        let lay = team.layout();
        (0..runs)
            .into_par_iter()
            .map(|i| {
                let seed = run_seed(base.seed, i);
                let catch = LqrCatch {
                    flight: Some(Flight { seed, ..base.clone() }),
                    ..self.clone()
                };
                let t = catch.run(team, eq, x0)?.trace;
                let errors: Vec<f64> = (0..t.len())
                    .map(|k| {
                        let x = t.state(k);
                        lay.load_position()
                            .map(|j| (x[j] - eq.state[j]).powi(2))
                            .sum::<f64>()
                            .sqrt()
                    })
                    .collect();
                let settling_time = match errors.iter().rposition(|e| *e > tolerance) {
                    None => Some(t.times[0]),
                    Some(k) if k + 1 < t.len() => Some(t.times[k + 1]),
                    Some(_) => None,
                };
                let t_end = t.times[t.len() - 1];
                let held: Vec<f64> = (0..t.len())
                    .filter(|&k| t.times[k] >= t_end - hold - 1e-9)
                    .map(|k| errors[k])
                    .collect();
                Ok(SeededCatch {
                    seed,
                    settling_time,
                    max_load_error_held: held.iter().copied().fold(0.0, f64::max),
                    rms_load_error_held: (held.iter().map(|e| e * e).sum::<f64>() / held.len().max(1) as f64)
                        .sqrt(),
                })
            })
            .collect()
    }
}

/// Tracking a plan (flatness, collocation or any [`Trajectory`]) with time-varying LQR in
/// the hybrid simulator, as in the paper's Fig. 6 experiment.
#[derive(Clone, Debug)]
pub struct PlanTrack {
    /// Simulation settings; `t_final` is ignored (the run lasts the plan plus `settle`).
    pub settings: SimSettings,
    /// LQR weights (default: the paper's).
    pub weights: Option<LqrWeights>,
    /// Riccati settings (default: rtol = atol = 1e-8, knots every 0.01 s).
    pub riccati: RiccatiSettings,
    /// Time simulated after the plan ends, holding its final state (s). Default 1.
    pub settle: f64,
    /// Flight conditions (default none: the ideal simulator, a continuous-time law).
    pub flight: Option<Flight>,
    /// With a control rate in `flight`: fly the discrete time-varying LQR on that grid
    /// ([`DiscreteTvlqrController`]) instead of the continuous gains held.
    pub discrete: bool,
}

impl Default for PlanTrack {
    fn default() -> Self {
        Self {
            settings: SimSettings {
                t_final: 0.0,
                integrator: crate::ode::Integrator::adaptive(1e-9, 1e-9),
                sample_dt: 0.01,
            },
            weights: None,
            riccati: RiccatiSettings::default(),
            settle: 1.0,
            flight: None,
            discrete: false,
        }
    }
}

/// A slack interval of one cable (s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlackInterval {
    /// The cable.
    pub cable: usize,
    /// When it went slack (or the start).
    pub from: f64,
    /// When it went taut again (or the end).
    pub to: f64,
}

/// What a tracking run did.
#[derive(Clone, Debug)]
pub struct PlanTrackRun {
    /// The sampled run.
    pub trace: Trace,
    /// The design.
    pub design: TimeVaryingLqr,
    /// The load's reference at every sample of the trace (m), `3` per sample.
    pub reference: Vec<f64>,
    /// RMS of `|x_L - x_L,ref|` over the samples (m).
    pub rms_load_error: f64,
    /// Largest `|x_L - x_L,ref|` (m).
    pub max_load_error: f64,
    /// `|x_L - x_L,ref|` at the end (m).
    pub final_load_error: f64,
    /// A rigid load's attitude error, the angle of `R_ref^T R_L`: RMS over the samples,
    /// largest and at the end (rad; zero for a point load).
    pub attitude_error: [f64; 3],
    /// Every interval in which a cable was slack.
    pub slack: Vec<SlackInterval>,
}

impl PlanTrack {
    /// Designs TVLQR about `plan` and simulates from `x0` (the plan's start state when
    /// `None`) to the plan's end plus `settle`.
    pub fn run<T: Trajectory + Clone + Send + Sync + 'static>(
        &self,
        team: &Team,
        plan: &T,
        x0: Option<&[f64]>,
    ) -> Result<PlanTrackRun, PipelineError> {
        let lay = team.layout();
        let weights = self.weights.clone().unwrap_or_else(|| LqrWeights::paper(lay));
        let design = tvlqr_to_rest(team, plan, &weights, &self.riccati)?;
        let mut start = vec![0.0; lay.state_len()];
        match x0 {
            Some(x) => start.copy_from_slice(x),
            None => plan.state(plan.start(), &mut start),
        }
        let settings = SimSettings {
            t_final: plan.end() - plan.start() + self.settle,
            ..self.settings.clone()
        };
        // The simulator starts at t = 0; the plan's clock is shifted onto it.
        let shift = |inner: Box<dyn crate::control::Controller>| Shifted {
            inner,
            offset: plan.start(),
        };
        let trace = match (&self.flight, self.flight.as_ref().and_then(|f| f.control_rate)) {
            (None, _) => simulate(
                team,
                &shift(Box::new(TvlqrController::new(&design, team))),
                &start,
                &settings,
                None,
            )?,
            (Some(f), Some(rate)) if self.discrete => {
                let d = discrete_tvlqr(team, plan, &weights, rate)?;
                let c = shift(Box::new(DiscreteTvlqrController::new(&d, team, f.latency)));
                fly(team, &c, &start, &settings, f, None)?
            }
            (Some(f), _) => fly(
                team,
                &shift(Box::new(TvlqrController::new(&design, team))),
                &start,
                &settings,
                f,
                None,
            )?,
        };
        let mut reference = Vec::with_capacity(3 * trace.len());
        let (mut sum, mut max_load_error, mut final_load_error) = (0.0, 0.0f64, 0.0);
        let (mut attitude_sum, mut attitude_error) = (0.0, [0.0f64; 3]);
        let mut x_ref = vec![0.0; lay.state_len()];
        for k in 0..trace.len() {
            plan.state(trace.times[k] + plan.start(), &mut x_ref);
            let r = &x_ref[lay.load_position()];
            let x = &trace.state(k)[lay.load_position()];
            let e = ((x[0] - r[0]).powi(2) + (x[1] - r[1]).powi(2) + (x[2] - r[2]).powi(2)).sqrt();
            reference.extend_from_slice(r);
            sum += e * e;
            max_load_error = max_load_error.max(e);
            final_load_error = e;
            if let Some(q) = lay.load_quaternion() {
                let a =
                    crate::math::quat_normalize(trace.state(k)[q.clone()].try_into().expect("quaternion"));
                let b: [f64; 4] = x_ref[q].try_into().expect("quaternion");
                let d = crate::math::quat_mul(crate::math::quat_conj(b), a);
                let angle = 2.0 * crate::math::norm([d[1], d[2], d[3]]).atan2(d[0].abs());
                attitude_sum += angle * angle;
                attitude_error[1] = attitude_error[1].max(angle);
                attitude_error[2] = angle;
            }
        }
        attitude_error[0] = (attitude_sum / trace.len().max(1) as f64).sqrt();
        let rms_load_error = (sum / trace.len().max(1) as f64).sqrt();
        let slack = slack_intervals(team, &start, &trace, settings.t_final);
        Ok(PlanTrackRun {
            trace,
            design,
            reference,
            rms_load_error,
            max_load_error,
            final_load_error,
            attitude_error,
            slack,
        })
    }
}

/// TVLQR about a plan that ends at rest, with the final cost `S(T) = S_inf`, the
/// infinite-horizon solution at the plan's last state: the gains then end on the LQR
/// gain of that equilibrium, so holding them after the plan ends stabilises it. (With
/// `S(T) = Q` the held end gain `R^-1 B^T Q` need not stabilise; runs held past the end
/// drifted by millimetres.) Falls back to `S(T) = Q` when the last state is not an
/// equilibrium the CARE can be solved about.
pub fn tvlqr_to_rest<T: Trajectory + Clone + Send + Sync + 'static>(
    team: &Team,
    plan: &T,
    weights: &LqrWeights,
    riccati: &RiccatiSettings,
) -> Result<TimeVaryingLqr, LqrError> {
    let lay = team.layout();
    let (mut x, mut u) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
    plan.state_input(plan.end(), &mut x, &mut u);
    let at_rest = lqr(team, &x, &u, weights).ok().filter(|d| d.care.stable());
    tvlqr(
        team,
        plan,
        weights,
        at_rest.as_ref().map(|d| d.care.s.as_ref()),
        riccati,
    )
}

/// A controller on a clock shifted by `offset`.
#[derive(Debug)]
pub(crate) struct Shifted<C> {
    pub(crate) inner: C,
    pub(crate) offset: f64,
}

impl<C: crate::control::Controller> crate::control::Controller for Shifted<C> {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        self.inner.control(t + self.offset, x, u);
    }
    fn name(&self) -> String {
        self.inner.name()
    }
}

/// The slack intervals of every cable in a run that started at `x0` and lasted `t_end`.
pub fn slack_intervals(team: &Team, x0: &[f64], trace: &Trace, t_end: f64) -> Vec<SlackInterval> {
    let mut since: Vec<Option<f64>> = team.modes(x0).iter().map(|taut| (!taut).then_some(0.0)).collect();
    let mut out = Vec::new();
    for s in &trace.switches {
        match (s.to, since[s.cable]) {
            (CableState::Taut, Some(from)) => {
                out.push(SlackInterval {
                    cable: s.cable,
                    from,
                    to: s.t,
                });
                since[s.cable] = None;
            }
            (CableState::Slack, None) => since[s.cable] = Some(s.t),
            _ => {}
        }
    }
    for (cable, from) in since.iter().enumerate() {
        if let Some(from) = from {
            out.push(SlackInterval {
                cable,
                from: *from,
                to: t_end,
            });
        }
    }
    out.sort_by(|a, b| a.from.total_cmp(&b.from));
    out
}

/// When all cables are first taut together, and from when they stay so, from the
/// switch log of a run that started at `x0`.
pub fn taut_times(team: &Team, x0: &[f64], trace: &Trace) -> (Option<f64>, Option<f64>) {
    let mut taut = team.modes(x0);
    let all = |t: &[bool]| t.iter().all(|m| *m);
    let mut first = all(&taut).then_some(0.0);
    let mut stays = first;
    for s in &trace.switches {
        taut[s.cable] = s.to == CableState::Taut;
        if all(&taut) {
            first.get_or_insert(s.t);
            stays = Some(s.t);
        } else {
            stays = None;
        }
    }
    (first, stays)
}

/// A seeded random perturbation of an equilibrium: every position (quadrotors and load)
/// moved by up to `position` (m) per axis, every attitude turned by a random rotation of
/// up to `attitude` (rad).
pub fn perturb(team: &Team, eq: &Equilibrium, seed: u64, position: f64, attitude: f64) -> Vec<f64> {
    let lay = team.layout();
    let mut rng = SplitMix64(seed);
    let mut x = eq.state.clone();
    let mut delta = vec![0.0; lay.error_len()];
    for i in 0..team.n() {
        let e = lay.quad_error(i).start;
        for k in 0..3 {
            delta[e + k] = position * rng.symmetric();
        }
        // A direction uniform on the sphere and an angle up to `attitude`.
        let (z, phi) = (rng.symmetric(), std::f64::consts::PI * rng.symmetric());
        let r = (1.0 - z * z).sqrt();
        let angle = attitude * rng.unit();
        for (k, c) in [r * phi.cos(), r * phi.sin(), z].iter().enumerate() {
            delta[e + 3 + k] = angle * c;
        }
    }
    for k in 0..3 {
        delta[lay.load_error().start + k] = position * rng.symmetric();
    }
    lay.retract(&eq.state, &delta, &mut x);
    x
}
