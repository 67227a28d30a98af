//! Drops and catches: the slack-start drop, the paper's Fig. 4 LQR catch (and seeded
//! catches under flight conditions).

use super::{PipelineError, run_seed, settling_time};
use super::{PlanTrack, PlanTrackRun};
use crate::control::{HoverController, Lqr, LqrWeights};
use crate::equilibrium::{
    Equilibrium, EquilibriumSettings, EquilibriumSolution, find_equilibrium, symmetric_formation,
};
use crate::flatness::FlatPlan;
use crate::flight::{Flight, run};
use crate::math::SplitMix64;
use crate::model::Team;
use crate::registry::{ControllerKind, DesignSettings, Reference, design};
use crate::sim::{CableState, SimSettings, Trace};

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
        let trace = run(team, &hover, &x0, &self.settings, None, progress)?;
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
    /// across the latency ([`crate::control::discrete::DiscreteLqrController`]), instead of the continuous gain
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
        let reference = Reference::hold(team, eq).map_err(|e| PipelineError::Settings(e.to_string()))?;
        let settings = DesignSettings {
            weights: self.weights.clone(),
            ..DesignSettings::default()
        };
        let continuous = design(ControllerKind::Lqr, team, &reference, &settings)?;
        let rate = self.flight.as_ref().and_then(|f| f.control_rate);
        let flown = if self.discrete && rate.is_some() {
            let digital = DesignSettings {
                flight: self.flight.clone(),
                integral: self.integral,
                ..settings
            };
            design(ControllerKind::Dlqr, team, &reference, &digital)?
        } else {
            continuous.clone()
        };
        let trace = run(
            team,
            &flown.build(),
            x0,
            &self.settings,
            self.flight.as_ref(),
            None,
        )?;
        let (first_all_taut, stays_taut_from) = taut_times(team, x0, &trace);
        let xf = trace.final_state();
        let dist = |r: std::ops::Range<usize>| r.map(|j| (xf[j] - eq.state[j]).powi(2)).sum::<f64>().sqrt();
        let final_load_error = dist(lay.load_position());
        let final_quad_error = (0..team.n())
            .map(|i| dist(lay.quad_position(i)))
            .fold(0.0, f64::max);
        Ok(LqrCatchRun {
            trace,
            lqr: continuous.lqr().expect("an LQR design").clone(),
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
                let settling_time = settling_time(&t.times, errors.iter().rposition(|e| *e > tolerance));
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

/// The rigid-load analogue of Fig. 4: a rigid load raised by `rise` (every cable of
/// `box4` slack at 0.25 m) and tilted by `tilt` about its body x axis, caught by LQR about
/// the equilibrium the program solves with the load's pose free.
#[derive(Clone, Debug)]
pub struct RigidCatch {
    /// How far the load starts above its equilibrium (m). Default 0.25.
    pub rise: f64,
    /// The load's tilt about its body x axis at the start (rad). Default 10 degrees.
    pub tilt: f64,
    /// Simulation settings (default [`SimSettings::default`]: 10 s).
    pub settings: SimSettings,
    /// The equilibrium program's settings.
    pub equilibrium: EquilibriumSettings,
}

impl Default for RigidCatch {
    fn default() -> Self {
        Self {
            rise: 0.25,
            tilt: 10f64.to_radians(),
            settings: SimSettings::default(),
            equilibrium: EquilibriumSettings::default(),
        }
    }
}

/// What a rigid catch did.
#[derive(Clone, Debug)]
pub struct RigidCatchRun {
    /// The solved equilibrium (cost, residual, wall time).
    pub solution: EquilibriumSolution,
    /// The LQR design about it.
    pub lqr: Lqr,
    /// The sampled run.
    pub trace: Trace,
    /// The load's distance from its equilibrium position at the end (m).
    pub final_position_error: f64,
    /// The angle between the load's attitude and its equilibrium attitude at the end (rad).
    pub final_attitude_error: f64,
}

impl RigidCatch {
    /// Solves the equilibrium of `team` (a rigid load), designs the LQR and flies the catch.
    pub fn run(&self, team: &Team) -> Result<RigidCatchRun, PipelineError> {
        let lay = team.layout();
        if lay.load_quaternion().is_none() {
            return Err(PipelineError::Settings(
                "the rigid catch needs a rigid load (`[load] kind = \"rigid\"`)".into(),
            ));
        }
        let solution = find_equilibrium(team, &self.equilibrium)?;
        let eq = &solution.equilibrium;
        let reference = Reference::hold(team, eq).map_err(|e| PipelineError::Settings(e.to_string()))?;
        let lqr = design(ControllerKind::Lqr, team, &reference, &DesignSettings::default())?;
        let mut delta = vec![0.0; lay.error_len()];
        let l = lay.load_error().start;
        delta[l + 2] = self.rise;
        delta[l + 3] = self.tilt;
        let mut x0 = vec![0.0; lay.state_len()];
        lay.retract(&eq.state, &delta, &mut x0);
        let trace = run(team, &lqr.build(), &x0, &self.settings, None, None)?;
        let mut err = vec![0.0; lay.error_len()];
        lay.difference(trace.final_state(), &eq.state, &mut err);
        let norm = |v: &[f64]| v.iter().map(|e| e * e).sum::<f64>().sqrt();
        Ok(RigidCatchRun {
            final_position_error: norm(&err[l..l + 3]),
            final_attitude_error: norm(&err[l + 3..l + 6]),
            lqr: lqr.lqr().expect("an LQR design").clone(),
            solution,
            trace,
        })
    }
}

/// The paper's Fig. 4 catch under flight conditions (the demo's outdoor file: 100 Hz,
/// 10 ms latency, noise, 20 ms motors, wind), over seeded runs: the discrete LQR with
/// integral action against the paper's continuous gain held at the control rate, and
/// a plan tracked under the same conditions by TVLQR held and by discrete TVLQR.
#[derive(Clone, Debug)]
pub struct OutdoorCatch {
    /// The flight conditions (they must have a control rate).
    pub flight: Flight,
    /// How far the load starts above its equilibrium (m). Default 0.3.
    pub rise: f64,
    /// Seeded runs of each controller. Default 100.
    pub runs: usize,
    /// Settled: within this of the equilibrium (m). Default 0.02.
    pub tolerance: f64,
    /// ... for at least the last `hold` seconds (s). Default 2.
    pub hold: f64,
    /// Integral action's weight of the discrete LQR. Default 1e4.
    pub integral: f64,
}

impl OutdoorCatch {
    /// The catch under `flight` with the defaults above.
    pub fn new(flight: Flight) -> Self {
        Self {
            flight,
            rise: 0.3,
            runs: 100,
            tolerance: 0.02,
            hold: 2.0,
            integral: 1e4,
        }
    }
}

/// What the outdoor catch did.
#[derive(Clone, Debug)]
pub struct OutdoorCatchRun {
    /// The discrete LQR's seeded runs.
    pub digital: Vec<SeededCatch>,
    /// The paper's continuous LQR, held, over the same seeds.
    pub held: Vec<SeededCatch>,
    /// Seed 0 of the discrete LQR.
    pub shown: LqrCatchRun,
    /// The same catch in the ideal simulator (the reference the report draws).
    pub ideal: LqrCatchRun,
    /// The plan tracked under the flight by TVLQR gains held at the control rate.
    pub plan_held: PlanTrackRun,
    /// The plan tracked by discrete TVLQR on the control grid.
    pub plan_digital: PlanTrackRun,
    /// The run's length (s).
    pub t_final: f64,
}

impl OutdoorCatchRun {
    /// How many runs of `runs` settled within the tolerance for the last `hold` seconds.
    pub fn settled(&self, runs: &[SeededCatch], hold: f64) -> usize {
        runs.iter().filter(|r| r.settled(self.t_final, hold)).count()
    }

    /// The largest load error over the last `hold` seconds of any of `runs` (m).
    pub fn worst(runs: &[SeededCatch]) -> f64 {
        runs.iter().map(|r| r.max_load_error_held).fold(0.0, f64::max)
    }

    /// The `q` quantile of the settling times of `runs` (a run that never settled counts
    /// as infinitely slow), by the nearest rank.
    pub fn settling_quantile(runs: &[SeededCatch], q: f64) -> f64 {
        let mut e: Vec<f64> = runs
            .iter()
            .map(|r| r.settling_time.unwrap_or(f64::INFINITY))
            .collect();
        e.sort_by(f64::total_cmp);
        e.get(((e.len().max(1) - 1) as f64 * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    }
}

impl OutdoorCatch {
    /// Flies the catch of `team` about `eq` and tracks `plan`.
    pub fn run(
        &self,
        team: &Team,
        eq: &Equilibrium,
        plan: &FlatPlan,
    ) -> Result<OutdoorCatchRun, PipelineError> {
        let mut x0 = eq.state.clone();
        x0[team.layout().load_position().start + 2] += self.rise;
        let ideal = LqrCatch::default().run(team, eq, &x0)?;
        let digital = LqrCatch {
            flight: Some(self.flight.clone()),
            discrete: true,
            integral: Some(self.integral),
            ..LqrCatch::default()
        };
        let paper = LqrCatch {
            flight: Some(self.flight.clone()),
            ..LqrCatch::default()
        };
        let seeded = digital.seeded(team, eq, &x0, self.runs, self.tolerance, self.hold)?;
        let held = paper.seeded(team, eq, &x0, self.runs, self.tolerance, self.hold)?;
        let shown = digital.run(team, eq, &x0)?;
        let track = |discrete: bool| {
            PlanTrack {
                flight: Some(self.flight.clone()),
                discrete,
                ..PlanTrack::default()
            }
            .run(team, plan, None)
        };
        Ok(OutdoorCatchRun {
            digital: seeded,
            held,
            shown,
            ideal,
            plan_held: track(false)?,
            plan_digital: track(true)?,
            t_final: digital.settings.t_final,
        })
    }
}
