//! A sweep as `slung sweep` describes it: the controller to design, the settings, and
//! the CSV header that names them, in one place, so that every front end (the CLI, the
//! Python binding and its Dask tasks) designs the same controller and writes the same
//! bytes for the same settings.

use super::PipelineError;
use super::sweep::{RunOutcome, SweepSettings, replay, sweep, sweep_csv};
use crate::control::geometric::GeometricGains;
use crate::equilibrium::Equilibrium;
use crate::flatness::{FlatSettings, Waypoints, plan_flat};
use crate::model::Team;
use crate::mpc::NmpcSettings;
use crate::registry::{ControllerKind, Design, DesignSettings, Reference, design};
use crate::sim::Trace;
use std::sync::{Arc, Mutex};

/// Runs `runs` of a sweep with `design` on rayon's current pool, flying `truth` when
/// given (the controller was designed on [`Design::team`]); `progress` is called after
/// each run. Returns the outcomes and the wall time (s) of every control step an NMPC
/// took, in no particular order (empty for the other controllers).
pub fn run_design(
    truth: Option<&Team>,
    reference: &Reference,
    design: &Design,
    settings: &SweepSettings,
    runs: &[usize],
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<(Vec<RunOutcome>, Vec<f64>), PipelineError> {
    check_rate(design, settings)?;
    let sink = Arc::new(Mutex::new(Vec::new()));
    let out = sweep(
        truth.unwrap_or(design.team()),
        reference.trajectory(),
        || design.build_timed(Some(sink.clone())),
        settings,
        runs,
        progress,
    )?;
    let times = std::mem::take(&mut *sink.lock().unwrap_or_else(|e| e.into_inner()));
    Ok((out, times))
}

/// A controller that runs once per control instant needs flight conditions with a rate.
fn check_rate(design: &Design, settings: &SweepSettings) -> Result<(), PipelineError> {
    if design.kind().needs_control_rate() && settings.flight.as_ref().and_then(|f| f.control_rate).is_none() {
        return Err(PipelineError::Settings(format!(
            "the {} controller runs once per control instant: give flight conditions with `control_rate`",
            design.kind()
        )));
    }
    Ok(())
}

/// Flies run `run` of the sweep [`run_design`] runs, alone, and returns its trace (`None`
/// when the simulation failed) beside its outcome, the same as that run's in the sweep.
pub fn replay_design(
    truth: Option<&Team>,
    reference: &Reference,
    design: &Design,
    settings: &SweepSettings,
    run: usize,
) -> Result<(Option<Trace>, RunOutcome), PipelineError> {
    check_rate(design, settings)?;
    replay(
        truth.unwrap_or(design.team()),
        reference.trajectory(),
        || design.build(),
        settings,
        run,
    )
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
    pub controller: ControllerKind,
    /// The plan's waypoints for [`ControllerKind::Tvlqr`] (default: the built-in example).
    pub waypoints: Option<Waypoints>,
    /// Integral action's weight for [`ControllerKind::Dlqr`].
    pub integral: Option<f64>,
    /// Gains for [`ControllerKind::Geometric`] (default: the documented ones).
    pub gains: Option<GeometricGains>,
    /// Settings of [`ControllerKind::Nmpc`] (default: its defaults).
    pub nmpc: Option<NmpcSettings>,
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
    /// Designs the controller and its reference: the equilibrium held, or for
    /// [`ControllerKind::Tvlqr`] the flatness plan through the waypoints.
    pub fn design(&self) -> Result<(Reference, Design), PipelineError> {
        let (team, eq) = (&self.team, &self.equilibrium);
        if self.controller != ControllerKind::Tvlqr && self.waypoints.is_some() {
            return Err(PipelineError::Settings(
                "waypoints are for the tvlqr controller".into(),
            ));
        }
        let reference = if self.controller == ControllerKind::Tvlqr {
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
            Reference::track(plan)
        } else {
            Reference::hold(team, eq).map_err(|e| PipelineError::Settings(e.to_string()))?
        };
        let d = design(self.controller, team, &reference, &self.design_settings())?;
        Ok((reference, d))
    }

    /// The settings [`SweepRecipe::design`] designs the controller with.
    pub fn design_settings(&self) -> DesignSettings {
        DesignSettings {
            flight: self.settings.flight.clone(),
            integral: self.integral,
            gains: self.gains,
            nmpc: self.nmpc.clone(),
            horizon: (self.controller == ControllerKind::Fhlqr).then_some(self.settings.sim.t_final),
            ..DesignSettings::default()
        }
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
        if let Some(e) = &s.environment {
            comments.push(format!(
                "environment: {} obstacles{}; a contact fails a run",
                e.obstacles().len(),
                e.bounds()
                    .map_or(String::new(), |b| format!(", bounds {:?} .. {:?}", b.min, b.max))
            ));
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
        let (outcomes, _) = run_design(
            self.truth.as_ref(),
            &reference,
            &design,
            &self.settings,
            &runs,
            progress,
        )?;
        Ok((sweep_csv(&self.comments(shard), &outcomes), outcomes))
    }

    /// Designs and flies run `run` of the sweep alone ([`replay_design`]): its trace
    /// (`None` when the simulation failed) and its outcome, the same as its row's.
    pub fn replay(&self, run: usize) -> Result<(Option<Trace>, RunOutcome), PipelineError> {
        let (reference, design) = self.design()?;
        replay_design(self.truth.as_ref(), &reference, &design, &self.settings, run)
    }
}
