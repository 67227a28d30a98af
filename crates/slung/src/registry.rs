//! The controller registry: every controller slung flies, named in one place.
//!
//! A [`ControllerKind`] is a controller's name (parsed by `FromStr`, shown by `Display`,
//! listed with its help in [`ControllerKind::ALL`]); [`design`] turns a kind, a team, a
//! [`Reference`] (an equilibrium held or a trajectory tracked) and [`DesignSettings`]
//! into a [`Design`] (gains computed, every setting checked); [`Design::build`] gives
//! the [`Controller`] a run closes the loop with, a fresh one per run, because digital
//! controllers and the NMPC keep state between their calls. The CLI, sweeps, `compare`,
//! `roa`, the supervisor and the Python binding all name, design and build controllers
//! here, so a new controller is its own module, one arm in each match of this file, and
//! its tests.

use crate::control::discrete::{
    DiscreteLqr, DiscreteLqrController, DiscreteTvlqr, DiscreteTvlqrController, discrete_tvlqr, dlqr,
    dlqr_integral,
};
use crate::control::geometric::{DecoupledController, GeometricController, GeometricGains};
use crate::control::{
    ConstantController, Controller, HoverController, Lqr, LqrController, LqrError, LqrWeights,
    RiccatiSettings, TimeVaryingLqr, TvlqrController, ZeroController, finite_horizon_lqr, lqr, tvlqr_to_rest,
};
use crate::equilibrium::Equilibrium;
use crate::flight::Flight;
use crate::model::Team;
use crate::mpc::{Nmpc, NmpcSettings};
use crate::numfmt::Num;
use crate::trajectory::{SampledTrajectory, Trajectory};
use std::sync::{Arc, Mutex};

/// A controller's name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// All rotors off.
    Zero,
    /// The equilibrium's thrusts (or given ones), held open loop.
    Hover,
    /// Given thrusts, held open loop.
    Constant,
    /// Infinite-horizon LQR about the equilibrium (TVLQR about a tracked trajectory).
    Lqr,
    /// Finite-horizon LQR about the equilibrium.
    Fhlqr,
    /// TVLQR about a tracked trajectory.
    Tvlqr,
    /// Discrete LQR at the flight's control rate (discrete TVLQR about a trajectory).
    Dlqr,
    /// The geometric cascade.
    Geometric,
    /// Nonlinear MPC.
    Nmpc,
    /// Every quadrotor on its own SE(3) position loop, no load feedback (the baseline).
    Decoupled,
}

impl ControllerKind {
    /// Every kind, in the order `--help` lists them.
    pub const ALL: [ControllerKind; 10] = [
        ControllerKind::Zero,
        ControllerKind::Hover,
        ControllerKind::Constant,
        ControllerKind::Lqr,
        ControllerKind::Fhlqr,
        ControllerKind::Tvlqr,
        ControllerKind::Dlqr,
        ControllerKind::Geometric,
        ControllerKind::Nmpc,
        ControllerKind::Decoupled,
    ];

    /// The name the CLI and Python use.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Zero => "zero",
            ControllerKind::Hover => "hover",
            ControllerKind::Constant => "constant",
            ControllerKind::Lqr => "lqr",
            ControllerKind::Fhlqr => "fhlqr",
            ControllerKind::Tvlqr => "tvlqr",
            ControllerKind::Dlqr => "dlqr",
            ControllerKind::Geometric => "geometric",
            ControllerKind::Nmpc => "nmpc",
            ControllerKind::Decoupled => "decoupled",
        }
    }

    /// One line of help: what it is and what it needs.
    pub fn help(self) -> &'static str {
        match self {
            ControllerKind::Zero => "All rotors off.",
            ControllerKind::Hover => "The equilibrium's thrusts (or given thrusts), held open loop.",
            ControllerKind::Constant => "Given thrusts (a JSON `input`), held open loop.",
            ControllerKind::Lqr => {
                "Infinite-horizon LQR about the equilibrium with the paper's weights (TVLQR when it tracks a plan)."
            }
            ControllerKind::Fhlqr => {
                "Finite-horizon LQR about the equilibrium over a horizon (S(T) = S_inf)."
            }
            ControllerKind::Tvlqr => "Time-varying LQR about a plan, ending on the LQR of its last state.",
            ControllerKind::Dlqr => {
                "Discrete LQR at the flight's control rate, predicting across its latency, optional integral action (needs `control_rate`)."
            }
            ControllerKind::Geometric => {
                "The geometric cascade: load PD, cable-force allocation, SE(3) attitude law (point or rigid load)."
            }
            ControllerKind::Nmpc => {
                "Nonlinear MPC: multiple shooting, one structured QP per control step, rotor bounds and a tension band (needs `control_rate`)."
            }
            ControllerKind::Decoupled => {
                "The baseline: every quadrotor holds its place on the reference with the SE(3) law, its cable's reference force fed forward, no load feedback."
            }
        }
    }

    /// Whether it runs once per control instant (a digital law with memory).
    pub fn needs_control_rate(self) -> bool {
        matches!(self, ControllerKind::Dlqr | ControllerKind::Nmpc)
    }

    /// Whether it feeds the state back (the open-loop kinds do not).
    pub fn is_feedback(self) -> bool {
        !matches!(
            self,
            ControllerKind::Zero | ControllerKind::Hover | ControllerKind::Constant
        )
    }

    /// Whether it can hold an equilibrium (the open-loop kinds ignore the reference).
    pub fn holds(self) -> bool {
        self != ControllerKind::Tvlqr
    }

    /// Whether it can track a trajectory.
    pub fn tracks(self) -> bool {
        matches!(
            self,
            ControllerKind::Lqr
                | ControllerKind::Tvlqr
                | ControllerKind::Dlqr
                | ControllerKind::Geometric
                | ControllerKind::Nmpc
                | ControllerKind::Decoupled
        )
    }

    /// The names of the kinds that track a trajectory, comma-separated.
    pub fn tracking_names() -> String {
        Self::ALL
            .iter()
            .filter(|k| k.tracks())
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The names of every kind, comma-separated.
    pub fn names() -> String {
        Self::ALL.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = RegistryError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| RegistryError::Unknown(s.to_string()))
    }
}

/// Why a controller could not be designed.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// No controller of that name.
    #[error("no controller `{0}`; the controllers are {names}", names = ControllerKind::names())]
    Unknown(String),
    /// The controller needs something the settings or the reference do not give.
    #[error("{kind}: {reason}")]
    Settings {
        /// The controller.
        kind: ControllerKind,
        /// What is missing or wrong, and the fix.
        reason: String,
    },
    /// The Riccati design failed.
    #[error("{kind} design: {source}")]
    Lqr {
        /// The controller.
        kind: ControllerKind,
        /// Why.
        source: LqrError,
    },
}

/// What a controller is about: an equilibrium held, or a trajectory tracked (a flatness
/// plan, a collocation solution, any [`Trajectory`]).
#[derive(Clone, Debug)]
pub struct Reference {
    trajectory: Arc<dyn Trajectory + Send + Sync>,
    held: Option<Equilibrium>,
}

impl Reference {
    /// The equilibrium `eq` of `team`, held.
    pub fn hold(team: &Team, eq: &Equilibrium) -> Result<Self, crate::trajectory::TrajectoryError> {
        Ok(Self {
            trajectory: Arc::new(SampledTrajectory::hold(team.layout(), &eq.state, &eq.input)?),
            held: Some(eq.clone()),
        })
    }

    /// A trajectory, tracked.
    pub fn track(trajectory: impl Trajectory + Send + Sync + 'static) -> Self {
        Self {
            trajectory: Arc::new(trajectory),
            held: None,
        }
    }

    /// As a trajectory (the equilibrium held: a constant one).
    pub fn trajectory(&self) -> &(dyn Trajectory + Send + Sync) {
        self.trajectory.as_ref()
    }

    /// As a shared trajectory, for a controller built outside the registry.
    pub fn trajectory_arc(&self) -> Arc<dyn Trajectory + Send + Sync> {
        self.trajectory.clone()
    }

    /// The equilibrium, when held.
    pub fn equilibrium(&self) -> Option<&Equilibrium> {
        self.held.as_ref()
    }
}

/// Everything a design may use beyond the team and the reference; each kind reads what
/// it needs and [`design`] refuses a setting that cannot take effect for the kind.
#[derive(Clone, Debug, Default)]
pub struct DesignSettings {
    /// LQR weights of the LQR kinds (default: the paper's).
    pub weights: Option<LqrWeights>,
    /// Riccati settings of the time-varying designs (default: [`RiccatiSettings::default`]).
    pub riccati: RiccatiSettings,
    /// The finite horizon of `fhlqr` (s); default: 10.
    pub horizon: Option<f64>,
    /// The flight the controller flies in: its control rate and latency (the digital
    /// kinds need a rate).
    pub flight: Option<Flight>,
    /// `dlqr`: integral action on the load's position with this weight.
    pub integral: Option<f64>,
    /// `geometric`: its gains (default: [`GeometricGains::for_loop`] of the flight
    /// conditions for the law predicting across the latency, the documented defaults
    /// without them; `decoupled`, whose law acts on the measurement, takes those for a
    /// law that does not predict).
    pub gains: Option<GeometricGains>,
    /// `nmpc`: its settings (default: [`NmpcSettings::default`]).
    pub nmpc: Option<NmpcSettings>,
    /// `hover` and `constant`: the thrusts (4n, N); `hover` defaults to the equilibrium's.
    pub thrusts: Option<Vec<f64>>,
}

/// A designed controller: what [`Design::build`] makes a fresh [`Controller`] of.
#[derive(Clone, Debug)]
pub struct Design {
    kind: ControllerKind,
    team: Team,
    inner: Inner,
    note: Option<String>,
}

#[derive(Clone, Debug)]
enum Inner {
    Zero,
    Hover(Vec<f64>),
    Constant(Vec<f64>),
    Lqr(Box<Lqr>),
    TimeVarying(Box<TimeVaryingLqr>),
    Discrete(Box<DiscreteLqr>, f64),
    DiscreteTv(Box<DiscreteTvlqr>, f64),
    /// The reference, the gains, and the loop's latency and motor lag (its observer's model).
    Geometric(
        Arc<dyn Trajectory + Send + Sync>,
        GeometricGains,
        (f64, Option<f64>),
    ),
    Nmpc(Arc<dyn Trajectory + Send + Sync>, Box<NmpcSettings>),
    Decoupled(Arc<dyn Trajectory + Send + Sync>, GeometricGains),
}

impl Design {
    /// The kind designed.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// The team it was designed on.
    pub fn team(&self) -> &Team {
        &self.team
    }

    /// What the design says of itself for a run's summary (the DARE's residual, the
    /// horizon, the cascade), where there is something to say.
    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }

    /// The continuous LQR design, for `lqr` about an equilibrium.
    pub fn lqr(&self) -> Option<&Lqr> {
        match &self.inner {
            Inner::Lqr(l) => Some(l),
            _ => None,
        }
    }

    /// The time-varying LQR design, for `fhlqr` and `tvlqr` (and `lqr` about a trajectory).
    pub fn time_varying(&self) -> Option<&TimeVaryingLqr> {
        match &self.inner {
            Inner::TimeVarying(d) => Some(d),
            _ => None,
        }
    }

    /// The discrete design and the latency its controller predicts across, for `dlqr`
    /// about an equilibrium.
    pub fn discrete(&self) -> Option<(&DiscreteLqr, f64)> {
        match &self.inner {
            Inner::Discrete(d, latency) => Some((d, *latency)),
            _ => None,
        }
    }

    /// An `nmpc` design's settings, the flight's latency and motor lag in them.
    pub fn nmpc_settings(&self) -> Option<&NmpcSettings> {
        match &self.inner {
            Inner::Nmpc(_, s) => Some(s),
            _ => None,
        }
    }

    /// A fresh cascade of a `geometric` design, as its own type (for its
    /// [`GeometricController::law`]).
    pub fn geometric(&self) -> Option<GeometricController> {
        match &self.inner {
            Inner::Geometric(r, gains, (latency, motor)) => Some(
                GeometricController::new(&self.team, r.clone(), *gains)
                    .and_then(|c| c.in_loop(*latency, *motor))
                    .expect("checked when it was designed"),
            ),
            _ => None,
        }
    }

    /// A fresh controller of this design.
    pub fn build(&self) -> Box<dyn Controller> {
        self.build_timed(None)
    }

    /// A fresh controller; an NMPC adds the wall time of each control step to `sink`.
    pub fn build_timed(&self, sink: Option<Arc<Mutex<Vec<f64>>>>) -> Box<dyn Controller> {
        let team = &self.team;
        match &self.inner {
            Inner::Zero => Box::new(ZeroController),
            Inner::Hover(u) => Box::new(HoverController { thrusts: u.clone() }),
            Inner::Constant(u) => Box::new(ConstantController { thrusts: u.clone() }),
            Inner::Lqr(d) => Box::new(LqrController::new(d, team)),
            Inner::TimeVarying(d) => Box::new(TvlqrController::new(d, team)),
            Inner::Discrete(d, latency) => Box::new(DiscreteLqrController::new(d, team, *latency)),
            Inner::DiscreteTv(d, latency) => Box::new(DiscreteTvlqrController::new(d, team, *latency)),
            Inner::Geometric(r, gains, (latency, motor)) => Box::new(
                GeometricController::new(team, r.clone(), *gains)
                    .and_then(|c| c.in_loop(*latency, *motor))
                    .expect("checked when it was designed"),
            ),
            Inner::Decoupled(r, gains) => Box::new(
                DecoupledController::new(team, r.clone(), *gains).expect("checked when it was designed"),
            ),
            Inner::Nmpc(r, settings) => {
                let m = Nmpc::new(team, r.clone(), settings.as_ref().clone())
                    .expect("checked when it was designed");
                match sink {
                    Some(s) => Box::new(m.with_time_sink(s)),
                    None => Box::new(m),
                }
            }
        }
    }
}

/// Why `kind` cannot be designed about `reference` with `settings`, if it cannot: a
/// setting it does not read, a reference it cannot take, no control rate for a digital
/// kind.
fn refuse_what_cannot_take_effect(
    kind: ControllerKind,
    reference: &Reference,
    settings: &DesignSettings,
) -> Result<(), String> {
    use ControllerKind as K;
    let unread: [(&str, bool, K); 4] = [
        ("integral action", settings.integral.is_some(), K::Dlqr),
        ("geometric gains", settings.gains.is_some(), K::Geometric),
        ("NMPC settings", settings.nmpc.is_some(), K::Nmpc),
        ("a horizon", settings.horizon.is_some(), K::Fhlqr),
    ];
    if let Some((what, _, owner)) = unread.iter().find(|(_, given, owner)| *given && *owner != kind) {
        return Err(format!("{what} is for the {owner} controller"));
    }
    if settings.thrusts.is_some() && !matches!(kind, K::Hover | K::Constant) {
        return Err("thrusts are for the hover and constant controllers".into());
    }
    let held = reference.equilibrium();
    if held.is_none() && kind.is_feedback() && !kind.tracks() {
        return Err(format!(
            "it holds an equilibrium and cannot track a trajectory; the controllers that track are {}",
            K::tracking_names()
        ));
    }
    if held.is_some() && !kind.holds() {
        return Err(
            "it tracks a plan: give waypoints (or a plan) to track, or pick lqr to hold the equilibrium"
                .into(),
        );
    }
    let rate = settings.flight.as_ref().and_then(|f| f.control_rate);
    if kind.needs_control_rate() && rate.is_none() {
        return Err(
            "it runs once per control instant: give flight conditions with a control rate (`control_rate`)"
                .into(),
        );
    }
    Ok(())
}

/// The geometric kinds' gains for the loop of `settings.flight`, for a law that
/// predicts across the latency or not ([`GeometricGains::for_loop`]; the defaults
/// without flight conditions).
fn loop_gains(settings: &DesignSettings, predict: bool) -> GeometricGains {
    settings.flight.as_ref().map_or_else(
        || GeometricGains {
            predict,
            ..GeometricGains::default()
        },
        |f| GeometricGains::for_loop(f.control_rate, f.latency, f.motor_time_constant, predict),
    )
}

/// Designs `kind` for `team` about `reference` with `settings`.
///
/// Refuses (naming the setting and the fix) a kind that cannot use the reference (TVLQR
/// holding an equilibrium, FHLQR tracking a plan), a digital kind without a control
/// rate, and a setting the kind does not read (integral action on anything but `dlqr`,
/// gains on anything but `geometric`, NMPC settings on anything but `nmpc`).
pub fn design(
    kind: ControllerKind,
    team: &Team,
    reference: &Reference,
    settings: &DesignSettings,
) -> Result<Design, RegistryError> {
    use ControllerKind as K;
    let refuse = |reason: String| RegistryError::Settings { kind, reason };
    let riccati = |source: LqrError| RegistryError::Lqr { kind, source };
    let lay = team.layout();
    if reference.trajectory().layout() != lay {
        return Err(refuse("the reference is a trajectory of another team".into()));
    }
    refuse_what_cannot_take_effect(kind, reference, settings).map_err(refuse)?;
    let held = reference.equilibrium();
    let rate = settings.flight.as_ref().and_then(|f| f.control_rate);
    let latency = settings.flight.as_ref().map_or(0.0, |f| f.latency);
    let weights = || settings.weights.clone().unwrap_or_else(|| LqrWeights::paper(lay));
    let thrusts = |u: &[f64]| -> Result<Vec<f64>, RegistryError> {
        if u.len() != lay.input_len() {
            return Err(refuse(format!(
                "{} thrusts given, the team has {} rotors",
                u.len(),
                lay.input_len()
            )));
        }
        if let Some(v) = u.iter().find(|v| !v.is_finite()) {
            return Err(refuse(format!("the thrusts must be finite, got {}", Num(*v))));
        }
        Ok(u.to_vec())
    };
    let mut note = None;
    let inner = match (kind, held) {
        (K::Zero, _) => Inner::Zero,
        (K::Constant, _) => match &settings.thrusts {
            Some(u) => Inner::Constant(thrusts(u)?),
            None => return Err(refuse("it needs the thrusts (a JSON file with `input`)".into())),
        },
        (K::Hover, eq) => match (&settings.thrusts, eq) {
            (Some(u), _) => Inner::Hover(thrusts(u)?),
            (None, Some(eq)) => Inner::Hover(eq.input.clone()),
            (None, None) => return Err(refuse("it holds an equilibrium's thrusts".into())),
        },
        (K::Lqr, Some(eq)) => Inner::Lqr(Box::new(
            lqr(team, &eq.state, &eq.input, &weights()).map_err(riccati)?,
        )),
        (K::Lqr | K::Tvlqr, _) => Inner::TimeVarying(Box::new(
            tvlqr_to_rest(team, &reference.trajectory, &weights(), &settings.riccati).map_err(riccati)?,
        )),
        (K::Fhlqr, Some(eq)) => {
            let horizon = settings.horizon.unwrap_or(10.0);
            if !(horizon.is_finite() && horizon > 0.0) {
                return Err(refuse(format!(
                    "the horizon must be positive, got {} s",
                    Num(horizon)
                )));
            }
            let d = finite_horizon_lqr(
                team,
                &eq.state,
                &eq.input,
                &weights(),
                None,
                horizon,
                &settings.riccati,
            )
            .map_err(riccati)?;
            note = Some(if d.propagated {
                format!("finite-horizon LQR over {} s", Num(horizon))
            } else {
                format!(
                    "finite-horizon LQR over {} s with the default final cost S(T) = S_inf, which solves the Riccati equation exactly: S(t) = S_inf and K(t) = K_inf throughout (nothing propagated)",
                    Num(horizon)
                )
            });
            Inner::TimeVarying(Box::new(d))
        }
        (K::Dlqr, eq) => {
            let rate = rate.expect("checked above");
            if let Some(wi) = settings.integral
                && !(wi.is_finite() && wi > 0.0)
            {
                return Err(refuse(format!(
                    "the integral weight must be positive, got {}",
                    Num(wi)
                )));
            }
            match eq {
                Some(eq) => {
                    let d = match settings.integral {
                        None => dlqr(team, &eq.state, &eq.input, &weights(), rate),
                        Some(wi) => dlqr_integral(team, &eq.state, &eq.input, &weights(), rate, wi),
                    }
                    .map_err(riccati)?;
                    note = Some(format!(
                        "discrete LQR at {} Hz: DARE residual {:.1e}, closed-loop spectral radius {:.6}",
                        Num(d.rate),
                        d.dare.residual,
                        d.dare.spectral_radius
                    ));
                    Inner::Discrete(Box::new(d), latency)
                }
                None => {
                    if settings.integral.is_some() {
                        return Err(refuse("integral action is for holding an equilibrium".into()));
                    }
                    let d = discrete_tvlqr(team, &reference.trajectory, &weights(), rate).map_err(riccati)?;
                    Inner::DiscreteTv(Box::new(d), latency)
                }
            }
        }
        (K::Geometric, _) => {
            let gains = settings.gains.unwrap_or_else(|| loop_gains(settings, true));
            if gains.load_integral > 0.0 && rate.is_none() {
                return Err(refuse(
                    "load_integral needs the flight's control_rate: the integral is summed at each control instant; give one, or load_integral = 0".into(),
                ));
            }
            if gains.observer.is_some() && rate.is_none() {
                return Err(refuse(
                    "the geometric observer needs the flight's control_rate: it compares each measurement with the model's prediction from the last; give one, or leave observer out".into(),
                ));
            }
            let in_loop = settings
                .flight
                .as_ref()
                .map_or((0.0, None), |f| (f.latency, f.motor_time_constant));
            let made = GeometricController::new(team, reference.trajectory.clone(), gains)
                .and_then(|c| c.in_loop(in_loop.0, in_loop.1))
                .map_err(|e| refuse(e.to_string()))?;
            let acts_on = match made.predicted_latency() {
                0.0 => String::new(),
                l => format!(", on the state predicted across {} ms of latency", Num(l * 1e3)),
            };
            note = Some(format!(
                "geometric cascade: load PD, cable-force allocation (least change within the tension bounds), SE(3) attitude law{acts_on}; attitude {} rad/s, quadrotors {} rad/s, load {} rad/s",
                Num(gains.attitude_frequency),
                Num(gains.quad_frequency),
                Num(gains.load_frequency)
            ));
            Inner::Geometric(reference.trajectory.clone(), gains, in_loop)
        }
        (K::Nmpc, _) => {
            // It predicts across the loop it flies in.
            let mut s = settings.nmpc.clone().unwrap_or_default();
            if let Some(f) = &settings.flight {
                s.latency = f.latency;
                s.motor_time_constant = f.motor_time_constant;
            }
            Nmpc::new(team, reference.trajectory.clone(), s.clone()).map_err(|e| refuse(e.to_string()))?;
            Inner::Nmpc(reference.trajectory.clone(), Box::new(s))
        }
        (K::Decoupled, _) => {
            // Nothing is fed back from the load, so no integral on it; its law acts on
            // the measurement as it comes.
            let gains = GeometricGains {
                load_integral: 0.0,
                ..loop_gains(settings, false)
            };
            DecoupledController::new(team, reference.trajectory.clone(), gains)
                .map_err(|e| refuse(e.to_string()))?;
            note = Some(format!(
                "decoupled: each quadrotor on its own SE(3) position loop ({} rad/s) with the reference's cable force fed forward; no load feedback",
                Num(gains.quad_frequency)
            ));
            Inner::Decoupled(reference.trajectory.clone(), gains)
        }
        (K::Fhlqr, None) => unreachable!("refused above: fhlqr does not track"),
    };
    Ok(Design {
        kind,
        team: team.clone(),
        inner,
        note,
    })
}
