//! The sampled-data loop: the integrator's stops (samples, control and measurement
//! instants, gust knots, faults), the latency queue, rotor lag as states, and [`run`],
//! the one entry every run goes through.

use super::disturbances::drag;
use super::sensing::Sensing;
use super::{FaultKind, Flight, GUST_STEP, Gusts, Stream, Wind, add_noise};
use crate::control::{Controller, saturate};
use crate::dynamics::CableModes;
use crate::model::Team;
use crate::ode::{HybridOde, Solver, Switch};
use crate::sim::{
    FaultRecord, SimError, SimSettings, SimStats, Trace, cable_guard, cable_switches, ode_error,
};
use std::collections::VecDeque;
use std::time::Instant;

struct FlightLoop<'a, C: ?Sized> {
    team: &'a Team,
    controller: &'a C,
    /// Length of the team's state; the rotor thrusts (with motor lag) follow it.
    d: usize,
    sampled: bool,
    tau: Option<f64>,
    /// The controller's command, saturated to `[0, u_max]` (held when sampled).
    cmd: Vec<f64>,
    /// What each rotor is driven to: its efficiency times `cmd`.
    driven: Vec<f64>,
    efficiency: Vec<f64>,
    broken: Vec<bool>,
    modes: Vec<bool>,
    wind: Wind,
    gusts: Option<Gusts>,
    /// Clamped (rotor, command) pairs, and commands given.
    saturated: usize,
    commands_given: usize,
    bad_input: Option<(f64, usize)>,
}

impl<C: Controller + ?Sized> FlightLoop<'_, C> {
    /// Runs the controller on `x` at `t` and holds its saturated command; `count`: the
    /// command is one of the run's (a control instant or a sample), not a stage's.
    fn command(&mut self, t: f64, x: &[f64], count: bool) {
        self.controller.control(t, x, &mut self.cmd);
        if self.bad_input.is_none() {
            self.bad_input = self.cmd.iter().position(|v| !v.is_finite()).map(|k| (t, k));
        }
        let clamped = saturate(self.team, &mut self.cmd);
        if count {
            self.saturated += clamped;
            self.commands_given += 1;
        }
        self.drive();
    }
    fn drive(&mut self) {
        for ((d, c), e) in self.driven.iter_mut().zip(&self.cmd).zip(&self.efficiency) {
            *d = c * e;
        }
    }
    fn air(&self, t: f64) -> [f64; 3] {
        let g = self.gusts.as_ref().map_or([0.0; 3], |g| g.at(t));
        [0, 1, 2].map(|j| self.wind.mean[j] + g[j])
    }
}

impl<C: Controller + ?Sized> HybridOde for FlightLoop<'_, C> {
    fn dim(&self) -> usize {
        self.d + if self.tau.is_some() { self.cmd.len() } else { 0 }
    }
    fn num_guards(&self) -> usize {
        self.team.n()
    }
    fn rhs(&mut self, t: f64, y: &[f64], modes: Option<&[bool]>, dy: &mut [f64]) {
        let d = self.d;
        let (x, rotors) = y.split_at(d);
        if !self.sampled {
            self.command(t, x, false);
        }
        for i in 0..self.modes.len() {
            let taut = match modes {
                Some(m) => m[i],
                None => cable_guard(self.team, i, x) > 0.0,
            };
            self.modes[i] = taut && !self.broken[i];
        }
        let u = if self.tau.is_some() {
            rotors
        } else {
            &self.driven[..]
        };
        let (dx, drotors) = dy.split_at_mut(d);
        self.team.f_modes(x, u, CableModes::Fixed(&self.modes), dx);
        let lay = self.team.layout();
        if self.wind.quadrotor_drag > 0.0 || self.wind.load_drag > 0.0 {
            let w = self.air(t);
            for (i, q) in self.team.quads().iter().enumerate() {
                let v = lay.quad_velocity(i);
                drag(self.wind.quadrotor_drag, q.mass, &x[v.clone()], w, &mut dx[v]);
            }
            let v = lay.load_velocity();
            drag(
                self.wind.load_drag,
                self.team.load().mass,
                &x[v.clone()],
                w,
                &mut dx[v],
            );
        }
        if let Some(tau) = self.tau {
            for ((dr, r), c) in drotors.iter_mut().zip(rotors).zip(&self.driven) {
                *dr = (c - r) / tau;
            }
        }
    }
    fn guard(&self, i: usize, y: &[f64]) -> f64 {
        if self.broken[i] {
            -1.0
        } else {
            cable_guard(self.team, i, y)
        }
    }
    fn project(&self, y: &mut [f64]) {
        self.team.layout().normalize_quaternions(&mut y[..self.d]);
    }
}

/// Runs `team` under `controller` from `x0`: the ideal simulator
/// ([`crate::sim::simulate`]: a continuous-time law on the exact state) without flight
/// conditions, the flight loop ([`fly`]) with them. The one entry every run goes through
/// (sweeps, experiments, the CLI and the Python binding).
pub fn run<C: Controller + ?Sized>(
    team: &Team,
    controller: &C,
    x0: &[f64],
    settings: &SimSettings,
    flight: Option<&Flight>,
    progress: Option<&mut dyn FnMut(f64)>,
) -> Result<Trace, SimError> {
    match flight {
        None => crate::sim::simulate(team, controller, x0, settings, progress),
        Some(f) => fly(team, controller, x0, settings, f, progress),
    }
}

/// Simulates the closed loop under `flight`: `team` is the truth the controller flies
/// (it may have been designed on another team of the same layout, `--truth`).
///
/// Samples, the switch log and errors are as [`crate::sim::simulate`]'s; the trace adds
/// the commands (`Trace::commands`) and the faults. With a control rate the controller
/// sees noisy, delayed measurements at its instants; without one it is called at every
/// right-hand-side evaluation on the exact state, as in `simulate`.
pub fn fly<C: Controller + ?Sized>(
    team: &Team,
    controller: &C,
    x0: &[f64],
    settings: &SimSettings,
    flight: &Flight,
    mut progress: Option<&mut dyn FnMut(f64)>,
) -> Result<Trace, SimError> {
    let lay = team.layout();
    let samples = settings.check(team)?;
    flight.check(team, settings)?;
    lay.check_state(x0).map_err(|reason| SimError::Start { reason })?;
    let (d, m, n) = (lay.state_len(), lay.input_len(), lay.n());
    let mut sys = FlightLoop {
        team,
        controller,
        d,
        sampled: flight.control_rate.is_some(),
        tau: flight.motor_time_constant,
        cmd: vec![0.0; m],
        driven: vec![0.0; m],
        efficiency: vec![1.0; m],
        broken: vec![false; n],
        modes: vec![false; n],
        wind: flight.wind,
        gusts: (flight.wind.gust > 0.0).then(|| Gusts::new(&flight.wind, flight.seed)),
        saturated: 0,
        commands_given: 0,
        bad_input: None,
    };
    let mut rngs =
        [Stream::Position, Stream::Attitude, Stream::Velocity, Stream::Rate].map(|s| s.rng(flight.seed));
    let period = flight.control_rate.map(|r| 1.0 / r);
    let eps = |t: f64| 1e-12 * (1.0 + t.abs());
    let sample_time = |k: usize| {
        if k + 1 == samples {
            settings.t_final
        } else {
            k as f64 * settings.sample_dt
        }
    };
    let control_time = |k: u64| period.map_or(f64::INFINITY, |p| k as f64 * p);
    let measure_time = |k: u64| (control_time(k) - flight.latency).max(0.0);
    let knot_time = |k: u64| {
        if flight.wind.gust > 0.0 {
            k as f64 * GUST_STEP
        } else {
            f64::INFINITY
        }
    };
    let (mut k_sample, mut k_control, mut k_measure, mut k_knot, mut k_fault) =
        (0usize, 0u64, 0u64, 0u64, 0usize);
    let mut queue: VecDeque<Vec<f64>> = VecDeque::new();
    let mut y = x0.to_vec();
    lay.normalize_quaternions(&mut y);
    y.resize(sys.dim(), 0.0);
    let mut solver: Option<Solver> = None;
    let mut switches: Vec<Switch> = Vec::new();
    let mut trace = Trace {
        layout: lay,
        times: Vec::with_capacity(samples),
        states: Vec::with_capacity(samples * d),
        inputs: Vec::with_capacity(samples * m),
        tensions: Vec::with_capacity(samples * n),
        switches: Vec::new(),
        stats: SimStats::default(),
        commands: Vec::with_capacity(samples * m),
        faults: Vec::new(),
        clearance: Vec::new(),
        tightest: None,
        contacts: Vec::new(),
        estimation: None,
    };
    let mut sensing = flight
        .sensors
        .as_ref()
        .map(|s| Sensing::new(team, s, flight, x0, settings.t_final));
    let mut dy = vec![0.0; sys.dim()];
    let mut tension = vec![0.0; n];
    let start = Instant::now();
    let mut t = 0.0;
    loop {
        let x: Vec<f64> = solver.as_ref().map_or(&y[..], |s| s.y()).to_vec();
        let mut changed = false;
        while let Some(f) = flight.faults.get(k_fault).filter(|f| f.t <= t + eps(t)) {
            match f.kind {
                FaultKind::Rotor {
                    quad,
                    rotor,
                    efficiency,
                } => sys.efficiency[4 * quad + rotor] = efficiency,
                FaultKind::Cable { cable } => sys.broken[cable] = true,
                FaultKind::Quadrotor { quad } => sys.efficiency[4 * quad..4 * quad + 4].fill(0.0),
            }
            sys.drive();
            trace.faults.push(FaultRecord {
                t,
                what: f.describe(),
            });
            k_fault += 1;
            changed = true;
        }
        while knot_time(k_knot) <= t + eps(t) {
            if let Some(g) = sys.gusts.as_mut() {
                g.advance_to(k_knot);
            }
            k_knot += 1;
        }
        if let Some(se) = sensing.as_mut() {
            se.fixes(t, &x[..d]);
        }
        while control_time(k_measure) <= settings.t_final + eps(settings.t_final)
            && measure_time(k_measure) <= t + eps(t)
        {
            let mut z = x[..d].to_vec();
            match &sensing {
                Some(se) => se.estimate(measure_time(k_measure), &mut z),
                None => add_noise(lay, &flight.noise, &mut rngs, &mut z),
            }
            queue.push_back(z);
            k_measure += 1;
        }
        if control_time(k_control) <= t + eps(t) {
            let z = queue
                .pop_front()
                .expect("a control instant's measurement is taken before it");
            sys.command(control_time(k_control), &z, true);
            if let Some(se) = sensing.as_mut() {
                se.command(control_time(k_control), &sys.cmd);
            }
            k_control += 1;
            changed = true;
        }
        if solver.is_none() {
            if !sys.sampled {
                sys.command(0.0, &x[..d], false);
            }
            // Rotors start at their first command.
            if sys.tau.is_some() {
                y[d..].copy_from_slice(&sys.driven);
            }
            solver =
                Some(Solver::new(settings.integrator.clone(), &sys, 0.0, &y).map_err(|e| ode_error(lay, e))?);
            changed = false;
        }
        let s = solver.as_mut().expect("started");
        if let Some((t, index)) = sys.bad_input {
            return Err(SimError::ControllerNonFinite {
                t,
                quad: index / 4,
                rotor: index % 4,
            });
        }
        if changed {
            s.restart(&sys, &mut switches);
        }
        if let Some(se) = sensing.as_mut()
            && se.imu_due(t)
        {
            let y = s.y();
            sys.rhs(t, y, None, &mut dy);
            team.tensions_into(&y[..d], &mut tension);
            for (tn, b) in tension.iter_mut().zip(&sys.broken) {
                if *b {
                    *tn = 0.0;
                }
            }
            se.imu(t, team, &y[..d], &dy[..d], &tension);
        }
        if sample_time(k_sample) <= t + eps(t) {
            let t_s = sample_time(k_sample);
            let x = s.y();
            if let Err(reason) = lay.check_magnitudes(&x[..d]) {
                return Err(SimError::Diverged { t: t_s, reason });
            }
            if !sys.sampled {
                sys.command(t_s, &x[..d], true);
            }
            team.tensions_into(&x[..d], &mut tension);
            for (tn, b) in tension.iter_mut().zip(&sys.broken) {
                if *b {
                    *tn = 0.0;
                }
            }
            trace.times.push(t_s);
            trace.states.extend_from_slice(&x[..d]);
            if sys.tau.is_some() {
                trace.inputs.extend_from_slice(&x[d..]);
            } else {
                trace.inputs.extend_from_slice(&sys.driven);
            }
            trace.commands.extend_from_slice(&sys.cmd);
            trace.tensions.extend_from_slice(&tension);
            if let Some(se) = sensing.as_mut() {
                se.sample(t_s, team, &x[..d]);
            }
            if let Some(p) = progress.as_mut() {
                p(t_s);
            }
            if crate::limits::interrupted() {
                return Err(SimError::Interrupted { t: t_s });
            }
            k_sample += 1;
            if k_sample == samples {
                break;
            }
        }
        let t_next = [
            sample_time(k_sample),
            control_time(k_control),
            if control_time(k_measure) <= settings.t_final + eps(settings.t_final) {
                measure_time(k_measure)
            } else {
                f64::INFINITY
            },
            knot_time(k_knot),
            flight.faults.get(k_fault).map_or(f64::INFINITY, |f| f.t),
            sensing.as_ref().map_or(f64::INFINITY, |se| se.next_stop()),
        ]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
        .min(settings.t_final);
        s.advance(&mut sys, t_next, &mut switches)
            .map_err(|e| ode_error(lay, e))?;
        if let Some((t, index)) = sys.bad_input {
            return Err(SimError::ControllerNonFinite {
                t,
                quad: index / 4,
                rotor: index % 4,
            });
        }
        t = t_next;
    }
    let s = solver.expect("started");
    trace.stats = SimStats {
        ode: s.stats(),
        saturated_fraction: sys.saturated as f64 / (sys.commands_given.max(1) * m) as f64,
        wall_time: start.elapsed().as_secs_f64(),
    };
    trace.switches = cable_switches(&switches);
    trace.estimation = sensing.map(Sensing::finish);
    Ok(trace)
}
