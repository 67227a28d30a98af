//! A sweep as `slung sweep` describes it: the controller to design, the settings, and
//! the CSV header that names them, in one place, so that every front end (the CLI, the
//! Python binding and its Dask tasks) designs the same controller and writes the same
//! bytes for the same settings.

use super::sweep::{RunOutcome, SweepSettings, sweep, sweep_csv};
use super::{PipelineError, tvlqr_to_rest};
use crate::control::discrete::{DiscreteLqr, DiscreteLqrController, dlqr, dlqr_integral};
use crate::control::geometric::{GeometricController, GeometricGains};
use crate::control::{
    Lqr, LqrController, LqrWeights, RiccatiSettings, TimeVaryingLqr, TvlqrController, finite_horizon_lqr, lqr,
};
use crate::equilibrium::Equilibrium;
use crate::flatness::{FlatPlan, FlatSettings, Waypoints, plan_flat};
use crate::flight::Flight;
use crate::model::Team;
use crate::mpc::{Nmpc, NmpcSettings};
use crate::trajectory::{SampledTrajectory, Trajectory};

/// The controller of a sweep's runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SweepController {
    /// Infinite-horizon LQR about the equilibrium.
    Lqr,
    /// Finite-horizon LQR about the equilibrium over the run.
    Fhlqr,
    /// TVLQR about a flatness plan.
    Tvlqr,
    /// Discrete LQR at the flight's control rate.
    Dlqr,
    /// The geometric cascade holding the equilibrium.
    Geometric,
}

/// A sweep's controller, designed once; each run builds its own copy.
pub enum SweepDesign {
    /// Infinite-horizon LQR.
    Lqr(Lqr),
    /// Finite-horizon or time-varying LQR.
    TimeVarying(TimeVaryingLqr),
    /// A discrete design and the latency its controller predicts across.
    Discrete(Box<DiscreteLqr>, f64),
    /// The geometric cascade about a reference, with its gains.
    Geometric(SampledTrajectory, GeometricGains),
    /// The geometric cascade tracking a plan.
    GeometricPlan(Box<FlatPlan>, GeometricGains),
    /// The NMPC tracking the sweep's reference (it runs at the flight's control rate).
    Nmpc(NmpcSettings),
}

/// What the runs track: the equilibrium (held) or a plan.
pub enum SweepReference {
    /// The equilibrium, held.
    Hold(SampledTrajectory),
    /// A flatness plan.
    Plan(Box<FlatPlan>),
}

impl SweepReference {
    /// As a trajectory.
    pub fn as_dyn(&self) -> &(dyn Trajectory + Sync) {
        match self {
            SweepReference::Hold(r) => r,
            SweepReference::Plan(p) => p.as_ref(),
        }
    }
}

/// The geometric cascade holding `eq` (checked once here, so each run's copy builds).
pub fn geometric_design(
    team: &Team,
    eq: &Equilibrium,
    gains: GeometricGains,
) -> Result<SweepDesign, PipelineError> {
    let hold = SampledTrajectory::constant(team.layout(), &eq.state, &eq.input, 0.0, 1.0)
        .map_err(|e| PipelineError::Settings(e.to_string()))?;
    GeometricController::new(team, hold.clone(), gains)
        .map_err(|e| PipelineError::Settings(format!("the geometric controller: {e}")))?;
    Ok(SweepDesign::Geometric(hold, gains))
}

/// The discrete LQR at `flight`'s control rate about `eq` (with integral action of
/// weight `integral` on the load) and the latency its controller predicts across.
pub fn discrete_design(
    team: &Team,
    eq: &Equilibrium,
    flight: Option<&Flight>,
    integral: Option<f64>,
) -> Result<(DiscreteLqr, f64), PipelineError> {
    let Some(f) = flight else {
        return Err(PipelineError::Settings(
            "the discrete LQR needs flight conditions with a control rate (`control_rate`)".into(),
        ));
    };
    let Some(rate) = f.control_rate else {
        return Err(PipelineError::Settings(
            "the discrete LQR needs `control_rate` in the flight conditions".into(),
        ));
    };
    let w = LqrWeights::paper(team.layout());
    let d = match integral {
        None => dlqr(team, &eq.state, &eq.input, &w, rate),
        Some(wi) => {
            if !(wi.is_finite() && wi > 0.0) {
                return Err(PipelineError::Settings(format!(
                    "the integral weight must be positive, got {}",
                    crate::numfmt::Num(wi)
                )));
            }
            dlqr_integral(team, &eq.state, &eq.input, &w, rate, wi)
        }
    }?;
    Ok((d, f.latency))
}

/// Runs `runs` of a sweep with `design` on rayon's current pool, flying `truth` when
/// given (the controllers designed on `team`); `progress` is called after each run.
pub fn run_design(
    team: &Team,
    truth: Option<&Team>,
    reference: &SweepReference,
    design: &SweepDesign,
    settings: &SweepSettings,
    runs: &[usize],
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Vec<RunOutcome>, PipelineError> {
    let r = reference.as_dyn();
    let flown = truth.unwrap_or(team);
    match design {
        SweepDesign::Discrete(d, latency) => sweep(
            flown,
            r,
            || DiscreteLqrController::new(d, team, *latency),
            settings,
            runs,
            progress,
        ),
        SweepDesign::Geometric(reference, gains) => sweep(
            flown,
            r,
            || {
                GeometricController::new(team, reference.clone(), *gains)
                    .expect("checked when the design was made")
            },
            settings,
            runs,
            progress,
        ),
        SweepDesign::GeometricPlan(plan, gains) => sweep(
            flown,
            r,
            || GeometricController::new(team, plan.as_ref().clone(), *gains).expect("a plan of this team"),
            settings,
            runs,
            progress,
        ),
        SweepDesign::Lqr(d) => sweep(flown, r, || LqrController::new(d, team), settings, runs, progress),
        SweepDesign::Nmpc(nmpc) => {
            nmpc_sweep(team, truth, reference, nmpc, settings, runs, progress).map(|(out, _)| out)
        }
        SweepDesign::TimeVarying(d) => sweep(
            flown,
            r,
            || TvlqrController::new(d, team),
            settings,
            runs,
            progress,
        ),
    }
}

/// The NMPC's runs of a sweep (at the flight's control rate), with the wall time (s) of
/// every control step of every run, in no particular order.
pub fn nmpc_sweep(
    team: &Team,
    truth: Option<&Team>,
    reference: &SweepReference,
    nmpc: &NmpcSettings,
    settings: &SweepSettings,
    runs: &[usize],
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<(Vec<RunOutcome>, Vec<f64>), PipelineError> {
    if settings.flight.as_ref().and_then(|f| f.control_rate).is_none() {
        return Err(PipelineError::Settings(
            "the NMPC runs once per control instant: give flight conditions with `control_rate`".into(),
        ));
    }
    let make = || match reference {
        SweepReference::Hold(h) => Nmpc::new(team, h.clone(), nmpc.clone()),
        SweepReference::Plan(p) => Nmpc::new(team, p.as_ref().clone(), nmpc.clone()),
    };
    make().map_err(|e| PipelineError::Settings(format!("the NMPC: {e}")))?;
    let sink = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let out = sweep(
        truth.unwrap_or(team),
        reference.as_dyn(),
        || make().expect("checked above").with_time_sink(sink.clone()),
        settings,
        runs,
        progress,
    )?;
    let times = std::mem::take(&mut *sink.lock().unwrap_or_else(|e| e.into_inner()));
    Ok((out, times))
}

/// Everything `slung sweep` is told, as values: the design team, the equilibrium and
/// how it was given, the controller, the settings, and the angles as the user gave them
/// (degrees, so the header prints them exactly).
#[derive(Clone)]
pub struct SweepRecipe {
    /// The team the controllers are designed on.
    pub team: Team,
    /// The team flown, when the model is wrong (same n and load kind).
    pub truth: Option<Team>,
    /// The equilibrium held (or whose tensions and yaws the plan starts from).
    pub equilibrium: Equilibrium,
    /// How the equilibrium was given (`solve`, `formation` or a file), for the header.
    pub equilibrium_label: String,
    /// The controller.
    pub controller: SweepController,
    /// The plan's waypoints for [`SweepController::Tvlqr`].
    pub waypoints: Option<Waypoints>,
    /// Integral action's weight for [`SweepController::Dlqr`].
    pub integral: Option<f64>,
    /// Gains for [`SweepController::Geometric`].
    pub gains: GeometricGains,
    /// The settings (perturbation in radians).
    pub settings: SweepSettings,
    /// The quadrotor attitude perturbation as given (degrees).
    pub attitude_deg: f64,
    /// A rigid load's attitude perturbation as given (degrees).
    pub load_attitude_deg: f64,
    /// A rigid load's attitude tolerance as given (degrees).
    pub attitude_tolerance_deg: f64,
}

impl SweepRecipe {
    /// Designs the controller and its reference.
    pub fn design(&self) -> Result<(SweepReference, SweepDesign), PipelineError> {
        let (team, eq) = (&self.team, &self.equilibrium);
        let lay = team.layout();
        let w = LqrWeights::paper(lay);
        let hold = || {
            SampledTrajectory::constant(lay, &eq.state, &eq.input, 0.0, 1.0)
                .map(SweepReference::Hold)
                .map_err(|e| PipelineError::Settings(e.to_string()))
        };
        if self.controller != SweepController::Tvlqr && self.waypoints.is_some() {
            return Err(PipelineError::Settings(
                "waypoints are for the tvlqr controller".into(),
            ));
        }
        if self.controller != SweepController::Dlqr && self.integral.is_some() {
            return Err(PipelineError::Settings(
                "integral action is for the dlqr controller".into(),
            ));
        }
        Ok(match self.controller {
            SweepController::Lqr => (hold()?, SweepDesign::Lqr(lqr(team, &eq.state, &eq.input, &w)?)),
            SweepController::Fhlqr => (
                hold()?,
                SweepDesign::TimeVarying(finite_horizon_lqr(
                    team,
                    &eq.state,
                    &eq.input,
                    &w,
                    None,
                    self.settings.sim.t_final,
                    &RiccatiSettings::default(),
                )?),
            ),
            SweepController::Tvlqr => {
                let example;
                let waypoints = match &self.waypoints {
                    Some(w) => w,
                    None => {
                        example = Waypoints::parse(crate::flatness::EXAMPLE_WAYPOINTS, team.n())
                            .map_err(|e| PipelineError::Settings(e.to_string()))?;
                        &example
                    }
                };
                let plan = plan_flat(team, eq, waypoints, &FlatSettings::default())
                    .map_err(|e| PipelineError::Settings(format!("planning: {e}")))?;
                let design = tvlqr_to_rest(team, &plan, &w, &RiccatiSettings::default())?;
                (
                    SweepReference::Plan(Box::new(plan)),
                    SweepDesign::TimeVarying(design),
                )
            }
            SweepController::Geometric => (hold()?, geometric_design(team, eq, self.gains)?),
            SweepController::Dlqr => {
                let (d, latency) = discrete_design(team, eq, self.settings.flight.as_ref(), self.integral)?;
                (hold()?, SweepDesign::Discrete(Box::new(d), latency))
            }
        })
    }

    /// The CSV's comment lines (`shard` = `(k, n)` adds the shard's own line first).
    pub fn comments(&self, shard: Option<(usize, usize)>) -> Vec<String> {
        let (team, s) = (&self.team, &self.settings);
        let p = &s.perturbation;
        let mut comments = vec![format!(
            "slung sweep scenario={} n={} equilibrium={} controller={:?} runs={} seed={} sizes={} position={} velocity={} attitude_deg={} rate={} load_offset={} slack_rise={} t_final={} tolerance={} hold={}",
            team.name(),
            team.n(),
            self.equilibrium_label,
            self.controller,
            s.runs,
            s.seed,
            match s.sizes {
                super::sweep::Sizes::Exact => "exact",
                super::sweep::Sizes::Uniform => "uniform",
            },
            p.position,
            p.velocity,
            self.attitude_deg,
            p.rate,
            p.load_offset,
            p.slack_rise,
            s.sim.t_final,
            s.tolerance,
            s.hold
        )];
        if let Some(f) = &s.flight {
            comments.push(format!("flight {}", crate::flight::summary(f)));
        }
        if let Some(t) = &self.truth {
            comments.push(format!(
                "truth={} (controllers designed on {})",
                t.name(),
                team.name()
            ));
        }
        comments.push(
            if s.load_only {
                "success = finite states and the load within tolerance of the reference at every sample from settling_time to the end, for at least hold s".into()
            } else {
                "success = finite states and load and every quadrotor within tolerance of the reference at every sample from settling_time to the end, for at least hold s".into()
            },
        );
        if team.rigid_body().is_some() {
            comments.push(format!(
                "rigid load: load_attitude_deg={} attitude_tolerance_deg={}; success also needs the load's attitude within attitude_tolerance of the reference's over the same samples",
                self.load_attitude_deg, self.attitude_tolerance_deg
            ));
        }
        if let Some((k, n)) = shard {
            comments.insert(0, format!("shard {k}/{n}"));
        }
        comments
    }

    /// Designs, runs `runs` (all when `None`) on rayon's current pool and returns the
    /// CSV `slung sweep` writes for them.
    pub fn run_csv(
        &self,
        shard: Option<(usize, usize)>,
        progress: Option<&(dyn Fn() + Sync)>,
    ) -> Result<(String, Vec<RunOutcome>), PipelineError> {
        self.settings.check(&self.team)?;
        let runs = match shard {
            Some((k, n)) => super::sweep::shard_runs(self.settings.runs, k, n)?,
            None => (0..self.settings.runs).collect(),
        };
        let (reference, design) = self.design()?;
        let outcomes = run_design(
            &self.team,
            self.truth.as_ref(),
            &reference,
            &design,
            &self.settings,
            &runs,
            progress,
        )?;
        Ok((sweep_csv(&self.comments(shard), &outcomes), outcomes))
    }
}
