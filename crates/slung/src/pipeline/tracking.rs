//! Tracking a plan in the hybrid simulator: the paper's Fig. 6 experiment for any
//! trajectory, its slack intervals.

use super::PipelineError;
use crate::control::{LqrWeights, RiccatiSettings, TimeVaryingLqr};
use crate::equilibrium::{EquilibriumSettings, find_equilibrium};
use crate::flatness::{FlatPlan, FlatSettings, Waypoints, plan_flat};
use crate::flight::{Flight, run};
use crate::model::Team;
use crate::registry::{ControllerKind, DesignSettings, Reference, design};
use crate::sim::{CableState, SimSettings, Trace};
use crate::trajectory::Trajectory;

/// Tracking a plan (flatness, collocation or any [`Trajectory`]) in the hybrid
/// simulator, by time-varying LQR as in the paper's Fig. 6 experiment or by another
/// tracking controller of the registry.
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
    /// ([`crate::control::discrete::DiscreteTvlqrController`]) instead of the continuous gains held.
    pub discrete: bool,
    /// The controller flown (default TVLQR; any kind that tracks, designed with the
    /// flight conditions and its defaults). The run's `design` is TVLQR's either way.
    pub controller: ControllerKind,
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
            controller: ControllerKind::Tvlqr,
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
    /// [`PlanTrack::run`] from the plan's start state with the load moved by `offset` (m)
    /// and a rigid load turned by `attitude_offset` (a body-frame rotation vector,
    /// degrees).
    pub fn run_offset<T: Trajectory + Clone + Send + Sync + 'static>(
        &self,
        team: &Team,
        plan: &T,
        offset: Option<&[f64; 3]>,
        attitude_offset: Option<&[f64; 3]>,
    ) -> Result<PlanTrackRun, PipelineError> {
        let lay = team.layout();
        let mut x0 = vec![0.0; lay.state_len()];
        plan.state(plan.start(), &mut x0);
        if let Some(d) = offset {
            for (k, v) in d.iter().enumerate() {
                x0[lay.load_position().start + k] += v;
            }
        }
        if let (Some(d), Some(q)) = (attitude_offset, lay.load_quaternion()) {
            let turn = crate::math::quat_exp([d[0].to_radians(), d[1].to_radians(), d[2].to_radians()]);
            let q0: [f64; 4] = x0[q.clone()].try_into().expect("quaternion");
            x0[q].copy_from_slice(&crate::math::quat_mul(q0, turn));
        }
        self.run(team, plan, Some(&x0))
    }

    /// Designs TVLQR about `plan` and simulates from `x0` (the plan's start state when
    /// `None`) to the plan's end plus `settle`.
    pub fn run<T: Trajectory + Clone + Send + Sync + 'static>(
        &self,
        team: &Team,
        plan: &T,
        x0: Option<&[f64]>,
    ) -> Result<PlanTrackRun, PipelineError> {
        let lay = team.layout();
        let reference = Reference::track(plan.clone());
        let settings = DesignSettings {
            weights: self.weights.clone(),
            riccati: self.riccati.clone(),
            ..DesignSettings::default()
        };
        let tracking = design(ControllerKind::Tvlqr, team, &reference, &settings)?;
        let mut start = vec![0.0; lay.state_len()];
        match x0 {
            Some(x) => start.copy_from_slice(x),
            None => plan.state(plan.start(), &mut start),
        }
        let sim = SimSettings {
            t_final: plan.end() - plan.start() + self.settle,
            ..self.settings.clone()
        };
        let rate = self.flight.as_ref().and_then(|f| f.control_rate);
        let digital = DesignSettings {
            flight: self.flight.clone(),
            ..settings
        };
        let flown = match self.controller {
            ControllerKind::Tvlqr if self.discrete && rate.is_some() => {
                design(ControllerKind::Dlqr, team, &reference, &digital)?
            }
            ControllerKind::Tvlqr => tracking.clone(),
            kind => design(kind, team, &reference, &digital)?,
        };
        // The simulator starts at t = 0; the plan's clock is shifted onto it.
        let controller = Shifted {
            inner: flown.build(),
            offset: plan.start(),
        };
        let trace = run(team, &controller, &start, &sim, self.flight.as_ref(), None)?;
        let settings = sim;
        let design = tracking.time_varying().expect("a TVLQR design").clone();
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
    fn report(&self) -> Option<String> {
        self.inner.report()
    }
    fn verdict(&self) -> Result<(), String> {
        self.inner.verdict()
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

/// A rigid load carried: moved by `moved` in `duration` while it turns to the Z-Y-X
/// angles `attitude`, its pose a flat output (internal forces held at the equilibrium's),
/// checked against every limit, then tracked by TVLQR from a start `offset` and
/// `attitude_offset` off.
#[derive(Clone, Debug)]
pub struct RigidCarry {
    /// The load's move (m). Default 2 m along x.
    pub moved: [f64; 3],
    /// The move's duration (s). Default 4.
    pub duration: f64,
    /// The load's attitude at the goal, Z-Y-X roll, pitch, yaw (rad). Default a 90-degree yaw.
    pub attitude: [f64; 3],
    /// The load's offset at the tracking run's start (m). Default 5 cm along x.
    pub offset: [f64; 3],
    /// The load's attitude offset at the start (a body-frame rotation vector, degrees).
    /// Default 5 degrees about y.
    pub attitude_offset: [f64; 3],
    /// The plan's settings and limits.
    pub plan: FlatSettings,
}

impl Default for RigidCarry {
    fn default() -> Self {
        Self {
            moved: [2.0, 0.0, 0.0],
            duration: 4.0,
            attitude: [0.0, 0.0, std::f64::consts::FRAC_PI_2],
            offset: [0.05, 0.0, 0.0],
            attitude_offset: [0.0, 5.0, 0.0],
            plan: FlatSettings::default(),
        }
    }
}

/// What a rigid carry did.
#[derive(Clone, Debug)]
pub struct RigidCarryRun {
    /// The plan.
    pub plan: FlatPlan,
    /// Wall time of the planning (s).
    pub plan_wall: f64,
    /// The limits the plan breaks (empty: every limit met).
    pub violations: Vec<String>,
    /// TVLQR tracking it from off the start.
    pub track: PlanTrackRun,
}

impl RigidCarry {
    /// Solves `team`'s equilibrium, plans the carry from it and tracks the plan.
    pub fn run(&self, team: &Team) -> Result<RigidCarryRun, PipelineError> {
        let eq = find_equilibrium(team, &EquilibriumSettings::default())?.equilibrium;
        let mut waypoints = Waypoints::new(vec![0.0, self.duration], vec![[0.0; 3], self.moved]);
        waypoints.load_attitude = Some(vec![[0.0; 3], self.attitude]);
        let started = std::time::Instant::now();
        let plan = plan_flat(team, &eq, &waypoints, &self.plan)?;
        let plan_wall = started.elapsed().as_secs_f64();
        let violations = plan.margins().violations(&self.plan.limits);
        let track =
            PlanTrack::default().run_offset(team, &plan, Some(&self.offset), Some(&self.attitude_offset))?;
        Ok(RigidCarryRun {
            plan,
            plan_wall,
            violations,
            track,
        })
    }
}
