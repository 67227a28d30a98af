//! The loop check: whether a controller of the registry holds its equilibrium in the
//! loop it flies in, decided from the linearisation before anything is flown.
//!
//! About the equilibrium the team is `dδ/dt = A δ + B w` in the error state
//! ([`crate::linearize`]); with a motor time constant `T` the rotor thrusts `w` are
//! states too, `dw/dt = (v - w) / T`, driven by the commands `v`. Without a control rate
//! the law is continuous, `v = u_n - K δ`, and the loop is stable when every eigenvalue of
//! its matrix has a negative real part. With a rate `1/h` and a latency `τ = d h + τ'`
//! (`0 <= τ' < h`) the command of instant `k` is computed from the state measured at
//! `s_k = t_k - τ` and held from `t_k` over one period, as [`crate::flight::fly`] does.
//! On the grid of measurement instants the plant's state `p` obeys
//!
//! `p(s_{k+1}) = Φ(h) p(s_k) + Φ(h - τ') Γ(τ') v_{k-d-1} + Γ(h - τ') v_{k-d}`
//!
//! (`Φ`, `Γ` the zero-order hold of the plant over the given time), so the sampled
//! closed loop is linear in `[p(s_k), v_{k-1}, ..., v_{k-d-1}]` (and the discrete LQR's
//! integral, when it has one) and stable when its spectral radius is below 1.
//!
//! A static law (`lqr`, `fhlqr` about an equilibrium, `geometric`, `decoupled`, the open
//! loop ones) is linearised by central differences of its command in the error state
//! (retracted onto the state as the simulator's states are), the cascade's by its own
//! law, whose prediction across the latency
//! ([`crate::control::geometric::GeometricGains::predict`]) is written with the plant's
//! zero-order holds over the latency's pieces (the rotors' lag included: the loop model
//! carries the same thrusts from the same commands); the discrete LQR is written
//! from its design: its prediction across the latency with the model it was designed on
//! (which knows no motor lag) and its integral. The NMPC is not a static law of the
//! measurement (it warm-starts from its previous step), but to first order about the
//! equilibrium it is one: each step's Gauss-Newton QP on its horizon answers the
//! finite-horizon LQ problem of the horizon's linearisation, whatever point near the
//! equilibrium it was formed at (the linearisation points move the answer at second
//! order only). So its law is the central differences of a fresh controller's first step
//! (formed at the equilibrium held), predicting across the latency as the cascade does;
//! its horizon does not depend on the control rate, so the lowest rate keeps that law.
//! With its integral on the load it is refused, as it is along a plan.
//!
//! The geometric cascade's disturbance observer
//! ([`crate::control::geometric::GeometricGains::observer`]) predicts each measurement
//! with the model the check linearises, so about the equilibrium its estimate's error
//! moves on its own, `d ← (I - α (Γ_d)_v / h) d` (`α = h / (T + h)`, `Γ_d` the zero-order
//! hold of the plant with `d` added to the velocities): its modes are apart from the
//! loop's, and their radius (about `T / (T + h)`) counts in the loop's. The margins are
//! the loop's without the observer: an extra delay or a gain it does not model couples it
//! in.
//!
//! The margins are found on the same matrices: the largest extra delay the loop
//! tolerates (the delay doubled from 0.5 ms until the loop breaks, then bisected), the
//! lowest control rate (the design made again at each rate, bisected on a log scale
//! between 1 Hz and the flight's rate), and the range of gains `g` on the command's
//! deviation `v - u_n` that keep it stable. Each bisection assumes one crossing.
//!
//! ```
//! use slung::{Team, ControllerKind, symmetric_formation};
//! use slung::registry::DesignSettings;
//! let team = Team::open("paper3").unwrap();
//! let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let mut flight = slung::flight::Flight::default();
//! flight.control_rate = Some(100.0);
//! let settings = DesignSettings { flight: Some(flight), ..DesignSettings::default() };
//! let c = slung::loopcheck::check_loop(ControllerKind::Lqr, &team, &eq, &settings, true).unwrap();
//! assert!(c.stable && c.spectral_radius < 1.0);
//! ```

use crate::control::discrete::zoh;
use crate::dynamics::Layout;
use crate::equilibrium::Equilibrium;
use crate::linearize::linearize;
use crate::model::Team;
use crate::registry::{ControllerKind, Design, DesignSettings, Reference, RegistryError, design};
use faer::Mat;

/// Central-difference step of a static law's linearisation (error-state units).
const STEP: f64 = 1e-6;

/// The NMPC's step: its QP is solved to a tolerance of 1e-8, so the differences need a
/// larger step than a closed-form law's (error-state units).
const NMPC_STEP: f64 = 1e-4;

/// Delays beyond this are not searched (s).
pub const MAX_EXTRA_DELAY: f64 = 1.0;

/// The lowest control rate searched (Hz).
pub const MIN_SEARCHED_RATE: f64 = 1.0;

/// Gains beyond this factor either way are not searched.
pub const MAX_GAIN: f64 = 100.0;

/// What the loop check found.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopCheck {
    /// The controller.
    pub kind: ControllerKind,
    /// The loop: `None` for a continuous law, else the control rate (Hz).
    pub rate: Option<f64>,
    /// The latency (s) and the motor time constant (s, when the rotors lag).
    pub latency: f64,
    /// See [`LoopCheck::latency`].
    pub motor_time_constant: Option<f64>,
    /// The sampled loop's spectral radius, or for a continuous law `exp` of its
    /// spectral abscissa over 1 ms (below 1 exactly when every real part is negative).
    pub spectral_radius: f64,
    /// Whether the loop is stable (the radius below `1 - 1e-9`).
    pub stable: bool,
    /// The least stable mode: its frequency (Hz) and the error-state blocks it moves
    /// most, largest first.
    pub mode: Mode,
    /// The largest delay the loop tolerates beyond its latency (s; [`MAX_EXTRA_DELAY`]
    /// when it holds up to that); `None` when unstable, continuous or not asked.
    pub extra_delay: Option<f64>,
    /// The lowest control rate (Hz) at which the design made for that rate holds, at
    /// the same latency and motors ([`MIN_SEARCHED_RATE`] when it holds there too); `None` when unstable, continuous or not asked.
    pub min_rate: Option<f64>,
    /// The gains on the command's deviation from the equilibrium's between which the
    /// loop holds (1 inside when stable); `None` when unstable or not asked.
    pub gain_margin: Option<[f64; 2]>,
    /// The geometric cascade's disturbance observer, when it has one: the spectral radius
    /// of its own modes (see the module documentation), counted in
    /// [`LoopCheck::spectral_radius`].
    pub observer_radius: Option<f64>,
    /// The latency the law predicts across (s; 0 for a law on the measurement as it
    /// comes): the discrete LQR's and the cascade's with `predict`. The extra delay is
    /// beyond it.
    pub predicted_latency: f64,
}

/// A mode of the closed loop.
#[derive(Clone, Debug, PartialEq)]
pub struct Mode {
    /// `|λ|` (sampled) or `exp(Re λ · 1 ms)` (continuous).
    pub radius: f64,
    /// Its frequency (Hz; 0 for a real mode).
    pub frequency: f64,
    /// The blocks of the error state and the rotor thrusts it moves most (their share of
    /// the eigenvector's plant part), largest first, at most three.
    pub blocks: Vec<(String, f64)>,
}

impl std::fmt::Display for LoopCheck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use crate::numfmt::Num;
        let lp = match self.rate {
            None => "continuous law".to_string(),
            Some(r) => format!("{} Hz, latency {} ms", Num(r), Num(self.latency * 1e3)),
        };
        let motors = self.motor_time_constant.map_or("ideal rotors".to_string(), |t| {
            format!("motors {} ms", Num(t * 1e3))
        });
        writeln!(
            f,
            "{} ({lp}, {motors}): spectral radius {:.6}: {}",
            self.kind,
            self.spectral_radius,
            if self.stable { "stable" } else { "UNSTABLE" }
        )?;
        let blocks: Vec<String> = self
            .mode
            .blocks
            .iter()
            .map(|(b, s)| format!("{b} {:.0} %", 100.0 * s))
            .collect();
        write!(
            f,
            "  least stable mode: radius {:.6}, {:.2} Hz, moving {}",
            self.mode.radius,
            self.mode.frequency,
            blocks.join(", ")
        )?;
        if let Some(d) = self.extra_delay {
            write!(
                f,
                "\n  extra delay tolerated: {}{:.2} ms",
                if d >= MAX_EXTRA_DELAY { "at least " } else { "" },
                d * 1e3
            )?;
        }
        if let Some(r) = self.min_rate {
            if r <= MIN_SEARCHED_RATE {
                write!(
                    f,
                    "\n  lowest control rate (designed for it): at most {r:.2} Hz (the lowest searched)"
                )?;
            } else {
                write!(f, "\n  lowest control rate (designed for it): {r:.2} Hz")?;
            }
        }
        if let Some([lo, hi]) = self.gain_margin {
            write!(
                f,
                "\n  gain margin on the thrust commands: x{lo:.3} .. x{hi:.3}{}",
                if hi >= MAX_GAIN { " (or more)" } else { "" }
            )?;
        }
        if self.predicted_latency > 0.0 {
            write!(
                f,
                "\n  the law predicts across {} ms of latency (the extra delay is beyond it)",
                Num(self.predicted_latency * 1e3)
            )?;
        }
        if let Some(r) = self.observer_radius {
            write!(
                f,
                "\n  disturbance observer: radius {r:.6} (its modes apart from the loop's; the margins are the loop's without it)"
            )?;
        }
        Ok(())
    }
}

/// Why a loop could not be checked.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    /// The controller could not be designed.
    #[error(transparent)]
    Design(#[from] RegistryError),
    /// A kind the check cannot linearise.
    #[error("the loop check cannot linearise {0}: {1}")]
    Unsupported(ControllerKind, &'static str),
    /// The equilibrium is not of the team.
    #[error("the equilibrium is of another team: {0}")]
    Equilibrium(String),
}

/// The controller's law, linear about the equilibrium.
enum Law {
    /// `v - u_n = -K δ(s_k)`, and with integral action `- Ki ξ_k`,
    /// `ξ_{k+1} = ξ_k + h e(s_k)` (`e` the load's position error, from `load`). With
    /// `predicted` latency (the cascade's prediction) `δ(s_k)` is replaced by the error
    /// state predicted at `t_k` across it with the plant's own model (the rotors' lag
    /// included), as the loop model predicts it.
    Static {
        k: Mat<f64>,
        integral: Option<(Mat<f64>, usize)>,
        predicted: f64,
    },
    /// The discrete LQR: its gain on the predicted error state (and on the integral),
    /// the model it predicts with and the latency it predicts across.
    Discrete {
        k: Mat<f64>,
        ki: Option<Mat<f64>>,
        a: Mat<f64>,
        b: Mat<f64>,
        latency: f64,
        rate: f64,
        /// Where the load's position starts in the error state (the integral's input).
        load: usize,
    },
}

impl Law {
    /// The latency the law predicts across (s; 0: none).
    fn predicted_latency(&self) -> f64 {
        match self {
            Law::Static { predicted, .. } => *predicted,
            Law::Discrete { latency, .. } => *latency,
        }
    }
}

/// The plant about the equilibrium: error state, then rotor thrusts when they lag.
struct Plant {
    a: Mat<f64>,
    b: Mat<f64>,
    /// Error-state length.
    e: usize,
    /// Inputs.
    m: usize,
}

impl Plant {
    fn new(team: &Team, eq: &Equilibrium, motor: Option<f64>) -> Self {
        let lin = linearize(team, &eq.state, &eq.input);
        let (e, m) = (lin.a.nrows(), lin.b.ncols());
        match motor {
            None => Plant {
                a: lin.a,
                b: lin.b,
                e,
                m,
            },
            Some(tm) => {
                let mut a = Mat::<f64>::zeros(e + m, e + m);
                a.as_mut().submatrix_mut(0, 0, e, e).copy_from(&lin.a);
                a.as_mut().submatrix_mut(0, e, e, m).copy_from(&lin.b);
                let mut b = Mat::<f64>::zeros(e + m, m);
                for j in 0..m {
                    a[(e + j, e + j)] = -1.0 / tm;
                    b[(e + j, j)] = 1.0 / tm;
                }
                Plant { a, b, e, m }
            }
        }
    }
    fn dim(&self) -> usize {
        self.a.nrows()
    }
}

/// Checks the loop `kind` flies about `eq` under `settings.flight` (none: the ideal
/// continuous loop), designed with `settings` as [`design`] designs it; with `margins`,
/// a stable loop's margins too (tens of designs and eigenvalue problems, milliseconds
/// to a second), else only its radius and least stable mode.
pub fn check_loop(
    kind: ControllerKind,
    team: &Team,
    eq: &Equilibrium,
    settings: &DesignSettings,
    margins: bool,
) -> Result<LoopCheck, LoopError> {
    if eq.state.len() != team.layout().state_len() || eq.input.len() != team.layout().input_len() {
        return Err(LoopError::Equilibrium(format!(
            "{} state and {} input entries, the team has {} and {}",
            eq.state.len(),
            eq.input.len(),
            team.layout().state_len(),
            team.layout().input_len()
        )));
    }
    let flight = settings.flight.clone().unwrap_or_default();
    let reference = Reference::hold(team, eq).map_err(|e| LoopError::Equilibrium(e.to_string()))?;
    let made = design(kind, team, &reference, settings)?;
    if made.nmpc_settings().is_some_and(|s| s.integral.is_some()) {
        return Err(LoopError::Unsupported(
            kind,
            "its integral on the load (--nmpc-integral) is not modelled; check it without, or fly it to check it",
        ));
    }
    let law = law_of(&made, team, eq, 0.0)?;
    let plant = Plant::new(team, eq, flight.motor_time_constant);
    let lay = team.layout();
    let at = |law: &Law, rate: Option<f64>, delay: f64, gain: f64| -> (f64, Mode) {
        let (m, cont) = match rate {
            None => (closed_continuous(&plant, law, gain), true),
            Some(r) => (closed_sampled(&plant, law, 1.0 / r, delay, gain), false),
        };
        dominant(&m, cont, rate, &plant, lay)
    };
    let rate = flight.control_rate;
    let (mut radius, mut mode) = at(&law, rate, flight.latency, 1.0);
    let observer_radius = match (observer_of(&made), rate) {
        (Some(td), Some(r)) => {
            let o = observer_radius(&plant, team, td, 1.0 / r);
            if o > radius {
                (radius, mode) = (o, observer_mode(o));
            }
            Some(o)
        }
        _ => None,
    };
    let stable = radius < 1.0 - 1e-9;
    let holds = |r: f64| r < 1.0 - 1e-9;
    let margins = margins && stable;
    let extra_delay = match rate {
        Some(_) if margins => Some(largest_true(MAX_EXTRA_DELAY, 5e-4, 1e-5, |d| {
            holds(at(&law, rate, flight.latency + d, 1.0).0)
        })),
        _ => None,
    };
    let gain_margin = margins.then(|| {
        let hi = 1.0
            + largest_true(MAX_GAIN - 1.0, 0.01, 1e-4, |g| {
                holds(at(&law, rate, flight.latency, 1.0 + g).0)
            });
        // Down from 1: the smallest gain that still holds.
        let lo = 1.0
            - largest_true(1.0, 0.01, 1e-4, |g| {
                g < 1.0 && holds(at(&law, rate, flight.latency, 1.0 - g).0)
            });
        [lo, hi]
    });
    let min_rate = match rate {
        Some(r) if margins => {
            let redesigned = |rate: f64| -> Option<f64> {
                // The NMPC's horizon and its nodes do not depend on the control rate:
                // its law is the same at every rate.
                if made.nmpc_settings().is_some() {
                    return Some(at(&law, Some(rate), flight.latency, 1.0).0);
                }
                let mut f = flight.clone();
                f.control_rate = Some(rate);
                let s = DesignSettings {
                    flight: Some(f),
                    ..settings.clone()
                };
                let d = design(kind, team, &reference, &s).ok()?;
                let law = law_of(&d, team, eq, 0.0).ok()?;
                Some(at(&law, Some(rate), flight.latency, 1.0).0)
            };
            // Bisection of log(rate) between 1 Hz and the flight's rate.
            let (mut lo, mut hi) = (MIN_SEARCHED_RATE.min(r).ln(), r.ln());
            if redesigned(lo.exp()).is_some_and(holds) {
                Some(lo.exp())
            } else {
                while hi - lo > 1e-4 {
                    let mid = 0.5 * (lo + hi);
                    if redesigned(mid.exp()).is_some_and(holds) {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                Some(hi.exp())
            }
        }
        _ => None,
    };
    Ok(LoopCheck {
        kind,
        rate,
        latency: flight.latency,
        motor_time_constant: flight.motor_time_constant,
        spectral_radius: radius,
        stable,
        mode,
        extra_delay,
        min_rate,
        gain_margin,
        observer_radius,
        predicted_latency: law.predicted_latency(),
    })
}

/// The time constant of a design's disturbance observer (the cascade's or the NMPC's).
fn observer_of(made: &Design) -> Option<f64> {
    made.geometric()
        .and_then(|c| c.gains().observer)
        .or_else(|| made.nmpc_settings().and_then(|s| s.observer))
}

/// The least stable mode when it is the disturbance observer's (a real mode).
fn observer_mode(radius: f64) -> Mode {
    Mode {
        radius,
        frequency: 0.0,
        blocks: vec![("disturbance observer".into(), 1.0)],
    }
}

/// The spectral radius of a disturbance observer's own modes (time constant `td`, period
/// `h`): with the plant the model it predicts with, each measurement's velocity residual
/// is minus what the estimate `d` itself moved the prediction, `-(Γ_d d)_v / h` (`Γ_d` the
/// zero-order hold of the plant with `d` added to every body's velocity), so
/// `d ← (I - h / (td + h) (Γ_d)_v / h) d`, whatever the commands.
fn observer_radius(plant: &Plant, team: &Team, td: f64, h: f64) -> f64 {
    let lay = team.layout();
    let n = team.n();
    let load_v = lay.load_error().start + lay.load_error_len() / 2;
    let rows: Vec<usize> = (0..=n)
        .flat_map(|b| {
            let start = if b < n {
                lay.quad_error(b).start + 6
            } else {
                load_v
            };
            start..start + 3
        })
        .collect();
    let mut bd = Mat::<f64>::zeros(plant.dim(), rows.len());
    for (c, &r) in rows.iter().enumerate() {
        bd[(r, c)] = 1.0;
    }
    let (_, gd) = zoh(plant.a.as_ref(), bd.as_ref(), h);
    let alpha = h / (td + h);
    let k = rows.len();
    let mut m = Mat::<f64>::identity(k, k);
    for (i, &r) in rows.iter().enumerate() {
        for j in 0..k {
            m[(i, j)] -= alpha / h * gd[(r, j)];
        }
    }
    m.eigen().map_or(f64::INFINITY, |e| {
        e.S().column_vector().iter().map(|z| z.norm()).fold(0.0, f64::max)
    })
}

/// One knot of a plan, its loop checked frozen there.
#[derive(Clone, Debug)]
pub struct KnotCheck {
    /// The knot's time on the plan (s).
    pub t: f64,
    /// The frozen loop's spectral radius (as [`LoopCheck::spectral_radius`]).
    pub spectral_radius: f64,
    /// Below 1.
    pub stable: bool,
    /// Its least stable mode.
    pub mode: Mode,
}

/// The loop of `kind` tracking `reference` (a plan), frozen at `knots` times evenly
/// spread over it, first and last included: at each, the plant linearised about the
/// plan's state and input there and the law's linearisation at that time, checked as
/// [`check_loop`] checks an equilibrium (without the margins; the cascade's observer's
/// modes counted as there). A frozen loop that is
/// unstable is a warning, not a proof: the plan moves on; one that is stable at every
/// knot is what a slowly varying plan needs.
pub fn check_plan(
    kind: ControllerKind,
    team: &Team,
    reference: &Reference,
    settings: &DesignSettings,
    knots: usize,
) -> Result<Vec<KnotCheck>, LoopError> {
    if kind == ControllerKind::Nmpc {
        return Err(LoopError::Unsupported(
            kind,
            "along a plan (its first-order law is taken about an equilibrium held); check it about the equilibrium, or fly it to check it",
        ));
    }
    if !(2..=10_000).contains(&knots) {
        return Err(LoopError::Equilibrium(format!("{knots} knots: give 2 to 10000")));
    }
    let flight = settings.flight.clone().unwrap_or_default();
    let made = design(kind, team, reference, settings)?;
    let observer = made.geometric().and_then(|c| c.gains().observer);
    let traj = reference.trajectory();
    let lay = team.layout();
    let (t0, t1) = (traj.start(), traj.end());
    (0..knots)
        .map(|k| {
            let t = t0 + (t1 - t0) * k as f64 / (knots - 1) as f64;
            let (mut x, mut u) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
            traj.state_input(t, &mut x, &mut u);
            let point = Equilibrium {
                tensions: team.tensions(&x),
                state: x,
                input: u,
            };
            let law = law_of(&made, team, &point, t)?;
            let plant = Plant::new(team, &point, flight.motor_time_constant);
            let (m, cont) = match flight.control_rate {
                None => (closed_continuous(&plant, &law, 1.0), true),
                Some(r) => (closed_sampled(&plant, &law, 1.0 / r, flight.latency, 1.0), false),
            };
            let (mut radius, mut mode) = dominant(&m, cont, flight.control_rate, &plant, lay);
            if let (Some(td), Some(r)) = (observer, flight.control_rate) {
                let o = observer_radius(&plant, team, td, 1.0 / r);
                if o > radius {
                    (radius, mode) = (o, observer_mode(o));
                }
            }
            Ok(KnotCheck {
                t,
                spectral_radius: radius,
                stable: radius < 1.0 - 1e-9,
                mode,
            })
        })
        .collect()
}

/// The largest `x` in `[0, max]` with `ok(x)`, given `ok(0)`: doubled from `first`
/// until it fails, then bisected to `tol`.
fn largest_true(max: f64, first: f64, tol: f64, ok: impl Fn(f64) -> bool) -> f64 {
    let (mut lo, mut hi) = (0.0, first.min(max));
    while ok(hi) {
        if hi >= max {
            return max;
        }
        lo = hi;
        hi = (2.0 * hi).min(max);
    }
    while hi - lo > tol {
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The law of a design, linear about `eq`.
fn law_of(made: &Design, team: &Team, eq: &Equilibrium, t: f64) -> Result<Law, LoopError> {
    if let Some((d, latency)) = made.discrete() {
        let (e, m) = (d.a.nrows(), d.b.ncols());
        let k = d.dare.k.as_ref();
        return Ok(Law::Discrete {
            k: k.submatrix(0, 0, m, e).to_owned(),
            ki: d.integral.map(|_| k.submatrix(0, e, m, 3).to_owned()),
            a: d.a.clone(),
            b: d.b.clone(),
            latency,
            rate: d.rate,
            load: team.layout().load_error().start,
        });
    }
    if let Some(s) = made.nmpc_settings() {
        return nmpc_law(made, team, eq, t, s.latency);
    }
    if made.kind().needs_control_rate() {
        return Err(LoopError::Unsupported(made.kind(), "no linear form of its law"));
    }
    // A static law: minus the central differences of its command in the error state.
    // The cascade's own law, without the loop model that predicts its argument (modelled
    // by the check) and estimates its disturbance (checked apart).
    let lay = team.layout();
    let cascade = made.geometric();
    let controller = made.build();
    let command = |x: &[f64], u: &mut [f64]| match &cascade {
        Some(c) => c.law(t, x, [0.0; 3], u),
        None => controller.control(t, x, u),
    };
    let k = gain_of(lay, eq, STEP, command);
    let (m, mut up, mut down) = (
        lay.input_len(),
        vec![0.0; lay.input_len()],
        vec![0.0; lay.input_len()],
    );
    // The cascade's integral: minus the central differences of its law in `ξ`.
    let predicted = cascade.as_ref().map_or(0.0, |c| c.predicted_latency());
    let integral = cascade.filter(|c| c.gains().load_integral > 0.0).map(|c| {
        let mut ki = Mat::<f64>::zeros(m, 3);
        for j in 0..3 {
            let mut xi = [0.0; 3];
            xi[j] = STEP;
            c.law(t, &eq.state, xi, &mut up);
            xi[j] = -STEP;
            c.law(t, &eq.state, xi, &mut down);
            for i in 0..m {
                ki[(i, j)] = -(up[i] - down[i]) / (2.0 * STEP);
            }
        }
        (ki, lay.load_error().start)
    });
    Ok(Law::Static {
        k,
        integral,
        predicted,
    })
}

/// The NMPC's law about `eq`: the first step of a fresh controller, its real-time
/// iteration's QP formed at the reference (the equilibrium held) from the measured
/// state, is the finite-horizon LQ answer of the horizon's linearisation to first order
/// in the state's deviation (a Gauss-Newton step on a quadratic model is exact, and the
/// later steps' linearisation points move it only at second order): minus its central
/// differences, each from a fresh controller. It predicts across `latency` with the
/// plant's model, as the cascade does.
fn nmpc_law(made: &Design, team: &Team, eq: &Equilibrium, t: f64, latency: f64) -> Result<Law, LoopError> {
    let first_step = |x: &[f64], u: &mut [f64]| made.build().control(t, x, u);
    Ok(Law::Static {
        k: gain_of(team.layout(), eq, NMPC_STEP, first_step),
        integral: None,
        predicted: latency,
    })
}

/// Minus the central differences (of step `step`) of `command` in the error state about
/// `eq`, each direction retracted onto the state as the simulator's states are.
fn gain_of(lay: Layout, eq: &Equilibrium, step: f64, command: impl Fn(&[f64], &mut [f64])) -> Mat<f64> {
    let (e, m) = (lay.error_len(), lay.input_len());
    let mut k = Mat::<f64>::zeros(m, e);
    let (mut x, mut up, mut down) = (vec![0.0; lay.state_len()], vec![0.0; m], vec![0.0; m]);
    let mut delta = vec![0.0; e];
    for j in 0..e {
        delta[j] = step;
        lay.retract(&eq.state, &delta, &mut x);
        command(&x, &mut up);
        delta[j] = -step;
        lay.retract(&eq.state, &delta, &mut x);
        command(&x, &mut down);
        delta[j] = 0.0;
        for i in 0..m {
            k[(i, j)] = -(up[i] - down[i]) / (2.0 * step);
        }
    }
    k
}

/// The continuous loop's matrix: the plant with `v - u_n = -g K δ`.
fn closed_continuous(plant: &Plant, law: &Law, gain: f64) -> Mat<f64> {
    let Law::Static {
        k, integral: None, ..
    } = law
    else {
        unreachable!("a discrete law and integral action have a control rate")
    };
    let mut m = plant.a.clone();
    let bk = &plant.b * k;
    for i in 0..plant.dim() {
        for j in 0..plant.e {
            m[(i, j)] -= gain * bk[(i, j)];
        }
    }
    m
}

/// The sampled loop's matrix over `[p, v_{k-1}, .., v_{k-r}, ξ]` at period `h` with
/// the delay `delay` between measurement and command (`r` covers the delay and the
/// discrete LQR's prediction).
fn closed_sampled(plant: &Plant, law: &Law, h: f64, delay: f64, gain: f64) -> Mat<f64> {
    let (np, m) = (plant.dim(), plant.m);
    let whole = |delay: f64, h: f64| {
        let d = (delay / h + 1e-9).floor() as usize;
        (d, (delay - d as f64 * h).max(0.0))
    };
    let (d, rem) = whole(delay, h);
    let (phi, _) = zoh(plant.a.as_ref(), plant.b.as_ref(), h);
    let (phi_rest, gamma_rest) = zoh(plant.a.as_ref(), plant.b.as_ref(), h - rem);
    let (_, gamma_rem) = zoh(plant.a.as_ref(), plant.b.as_ref(), rem);
    let gamma_a = &phi_rest * &gamma_rem;
    let (predicted, integral) = match law {
        Law::Discrete {
            latency, rate, ki, ..
        } => (whole(*latency, 1.0 / rate).0 + 1, ki.is_some()),
        Law::Static {
            integral, predicted, ..
        } => (
            if *predicted > 0.0 {
                whole(*predicted, h).0 + 1
            } else {
                0
            },
            integral.is_some(),
        ),
    };
    let blocks = (d + 1).max(predicted);
    let nz = np + blocks * m + if integral { 3 } else { 0 };
    let reg = |j: usize| np + j * m;
    // The command's deviation v_k - u_n as rows over the loop's state.
    let mut v = Mat::<f64>::zeros(m, nz);
    // With an integral: the predicted error state, whose load position it sums.
    let mut prediction = None;
    // The state predicted across `latency` with the model `(a, b)` of period `hd`, as
    // rows over the loop's state: piece by piece, oldest command first, as the
    // controller carries it.
    let predict = |a: &Mat<f64>, b: &Mat<f64>, latency: f64, hd: f64| {
        let e = a.nrows();
        let (dd, rd) = whole(latency, hd);
        let mut p = Mat::<f64>::zeros(e, nz);
        for i in 0..e {
            p[(i, i)] = 1.0;
        }
        let carry = |p: &mut Mat<f64>, s: f64, col: usize| {
            let (ph, ga) = zoh(a.as_ref(), b.as_ref(), s);
            let mut next = &ph * &*p;
            for i in 0..e {
                for c in 0..m {
                    next[(i, col + c)] += ga[(i, c)];
                }
            }
            *p = next;
        };
        if rd > 0.0 {
            carry(&mut p, rd, reg(dd));
        }
        for j in (0..dd).rev() {
            carry(&mut p, hd, reg(j));
        }
        p
    };
    match law {
        Law::Static {
            k,
            integral,
            predicted,
        } => {
            let kp = if *predicted > 0.0 {
                let p = predict(&plant.a, &plant.b, *predicted, h);
                k * p.as_ref().submatrix(0, 0, plant.e, nz)
            } else {
                let mut kp = Mat::<f64>::zeros(m, nz);
                kp.as_mut().submatrix_mut(0, 0, m, plant.e).copy_from(k);
                kp
            };
            for i in 0..m {
                for j in 0..nz {
                    v[(i, j)] = -gain * kp[(i, j)];
                }
            }
            if let Some((ki, load)) = integral {
                let xi = nz - 3;
                for i in 0..m {
                    for j in 0..3 {
                        v[(i, xi + j)] -= gain * ki[(i, j)];
                    }
                }
                // It sums the measured error itself.
                let p = Mat::<f64>::from_fn(plant.e, nz, |i, j| if i == j { 1.0 } else { 0.0 });
                prediction = Some((p, *load, 1.0 / h));
            }
        }
        Law::Discrete {
            k,
            ki,
            a,
            b,
            latency,
            rate,
            load,
        } => {
            // The prediction z = P [δ, v's] across the latency the design assumes.
            let p = predict(a, b, *latency, 1.0 / rate);
            let kp = k * &p;
            for i in 0..m {
                for j in 0..nz {
                    v[(i, j)] = -gain * kp[(i, j)];
                }
            }
            if let Some(ki) = ki {
                let xi = nz - 3;
                for i in 0..m {
                    for j in 0..3 {
                        v[(i, xi + j)] -= gain * ki[(i, j)];
                    }
                }
                prediction = Some((p, *load, *rate));
            }
        }
    }
    let mut cl = Mat::<f64>::zeros(nz, nz);
    // p_{k+1} = Φ p + Γa v_{k-d-1} + Γb v_{k-d}.
    cl.as_mut().submatrix_mut(0, 0, np, np).copy_from(&phi);
    for i in 0..np {
        for c in 0..m {
            cl[(i, reg(d) + c)] += gamma_a[(i, c)];
        }
    }
    if d == 0 {
        let gv = &gamma_rest * &v;
        for i in 0..np {
            for j in 0..nz {
                cl[(i, j)] += gv[(i, j)];
            }
        }
    } else {
        for i in 0..np {
            for c in 0..m {
                cl[(i, reg(d - 1) + c)] += gamma_rest[(i, c)];
            }
        }
    }
    // The register shifts: v_k enters, the oldest leaves.
    for i in 0..m {
        for j in 0..nz {
            cl[(reg(0) + i, j)] = v[(i, j)];
        }
    }
    for b in 1..blocks {
        for i in 0..m {
            cl[(reg(b) + i, reg(b - 1) + i)] = 1.0;
        }
    }
    // ξ_{k+1} = ξ_k + (the predicted load position error) / rate.
    if let Some((p, load, rate)) = prediction {
        let xi = nz - 3;
        for j in 0..3 {
            cl[(xi + j, xi + j)] += 1.0;
            for c in 0..nz {
                cl[(xi + j, c)] += p[(load + j, c)] / rate;
            }
        }
    }
    cl
}

/// The least stable mode of a loop matrix (continuous: the rightmost eigenvalue).
fn dominant(m: &Mat<f64>, continuous: bool, rate: Option<f64>, plant: &Plant, lay: Layout) -> (f64, Mode) {
    let Ok(eig) = m.eigen() else {
        // No decomposition (not converged): reported as not stable.
        let mode = Mode {
            radius: f64::INFINITY,
            frequency: f64::NAN,
            blocks: Vec::new(),
        };
        return (f64::INFINITY, mode);
    };
    let values = eig.S().column_vector();
    let vectors = eig.U();
    let score = |z: faer::c64| {
        if continuous { (z.re * 1e-3).exp() } else { z.norm() }
    };
    let (mut best, mut at) = (f64::NEG_INFINITY, 0);
    for (j, z) in values.iter().enumerate() {
        let s = score(*z);
        if s > best {
            (best, at) = (s, j);
        }
    }
    let z = values[at];
    let frequency = if continuous {
        z.im.abs() / std::f64::consts::TAU
    } else {
        z.im.atan2(z.re).abs() * rate.unwrap_or(1.0) / std::f64::consts::TAU
    };
    // Shares of the plant's part (error state and rotors); the commands in flight and
    // an integral follow from it.
    let col = vectors.col(at);
    let total: f64 = (0..plant.dim())
        .map(|i| col[i].norm_sqr())
        .sum::<f64>()
        .max(1e-300);
    let mut shares: Vec<(String, f64)> = Vec::new();
    let mut add = |name: String, range: std::ops::Range<usize>| {
        let s: f64 = range.map(|i| col[i].norm_sqr()).sum::<f64>() / total;
        shares.push((name, s));
    };
    let parts = ["position", "attitude", "velocity", "body rate"];
    for i in 0..lay.n() {
        let r = lay.quad_error(i);
        for (k, p) in parts.iter().enumerate() {
            add(format!("quadrotor {i} {p}"), r.start + 3 * k..r.start + 3 * k + 3);
        }
    }
    let load = lay.load_error();
    let load_parts: &[&str] = if load.len() == 6 {
        &["position", "velocity"]
    } else {
        &parts
    };
    for (k, p) in load_parts.iter().enumerate() {
        add(format!("load {p}"), load.start + 3 * k..load.start + 3 * k + 3);
    }
    if plant.dim() > plant.e {
        add("rotor thrusts".into(), plant.e..plant.dim());
    }
    shares.sort_by(|a, b| b.1.total_cmp(&a.1));
    shares.truncate(3);
    (
        best,
        Mode {
            radius: best,
            frequency,
            blocks: shares,
        },
    )
}
