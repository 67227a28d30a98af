//! Recovery from a lost vehicle: a supervisor that flies the team's LQR until a
//! quadrotor is lost (its rotors stop, or its cable breaks), then re-solves the
//! equilibrium of the remaining `n - 1` warm-started from where they are, designs their
//! LQR and switches to it.
//!
//! If the remaining team has no equilibrium within its rotor limits, the supervisor
//! says so (`RecoveryReport::failure`) and sinks as slowly as the limits allow: every
//! remaining rotor at full thrust less the margin its attitude law needs, each
//! quadrotor held level.
//!
//! The supervisor is told of the fault (an ideal detector, after `detection_delay`); a
//! stopped quadrotor still hangs from the load on its cable, so the remaining team's
//! equilibrium carries its mass with the load's. A quadrotor whose cable broke is left to
//! its own flight controller, here its hover thrusts held.

use crate::control::Controller;
use crate::equilibrium::{Equilibrium, EquilibriumSettings, find_equilibrium, solve_warm};
use crate::flight::{Fault, FaultKind};
use crate::model::Team;
use crate::registry::{Design, DesignSettings, Reference, design};
use std::cell::RefCell;
use std::time::Instant;

/// What the supervisor did at the fault.
#[derive(Clone, Debug, Default)]
pub struct RecoveryReport {
    /// When it switched to the remaining team's controller (s).
    pub switched_at: Option<f64>,
    /// The remaining team's equilibrium, full layout of the remaining team.
    pub equilibrium: Option<Equilibrium>,
    /// Its team.
    pub team: Option<Team>,
    /// Whether the warm start solved (or the cold program had to).
    pub warm: bool,
    /// Wall time of the equilibrium solve (s).
    pub equilibrium_wall: f64,
    /// Wall time of the LQR design (s).
    pub lqr_wall: f64,
    /// Why it could not switch, when it could not.
    pub failure: Option<String>,
}

enum Phase {
    Before,
    After {
        controller: Box<dyn Controller>,
    },
    /// No equilibrium for the rest: every remaining rotor at full thrust, each
    /// quadrotor held level, so the team sinks as slowly as its limits allow.
    Descend,
    Failed,
}

/// The team's LQR, then the remaining team's after a lost quadrotor.
pub struct Supervisor {
    team: Team,
    before: Design,
    flying: Box<dyn Controller>,
    fault: Fault,
    lost: usize,
    detection_delay: f64,
    settings: DesignSettings,
    phase: RefCell<Phase>,
    report: RefCell<RecoveryReport>,
}

impl std::fmt::Debug for Supervisor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Supervisor").field("fault", &self.fault).finish()
    }
}

/// The state of the team without quadrotor `lost` (point load: drop its 13 entries).
fn without(team: &Team, lost: usize, x: &[f64]) -> Vec<f64> {
    let r = team.layout().quad_position(lost).start..team.layout().quad_rate(lost).end;
    x.iter()
        .enumerate()
        .filter(|(j, _)| !r.contains(j))
        .map(|(_, v)| *v)
        .collect()
}

impl Supervisor {
    /// Supervises `before` (a design of the registry holding the team's equilibrium)
    /// against `fault`, a quadrotor stop or a cable break (other faults leave it flying
    /// `before`); after the fault it designs the same kind, with `settings`, for the
    /// remaining team.
    pub fn new(before: &Design, settings: DesignSettings, fault: Fault, detection_delay: f64) -> Self {
        let team = before.team();
        let lost = match fault.kind {
            FaultKind::Quadrotor { quad } => quad,
            FaultKind::Cable { cable } => cable,
            FaultKind::Rotor { quad, .. } => quad,
        };
        Self {
            team: team.clone(),
            flying: before.build(),
            before: before.clone(),
            fault,
            lost,
            detection_delay,
            settings,
            phase: RefCell::new(Phase::Before),
            report: RefCell::new(RecoveryReport::default()),
        }
    }

    /// What it did.
    pub fn report(&self) -> RecoveryReport {
        self.report.borrow().clone()
    }

    /// Re-solves and re-designs for the remaining team from the state `x` at `t`.
    fn switch(&self, t: f64, x: &[f64]) -> Phase {
        let mut report = self.report.borrow_mut();
        let extra = match self.fault.kind {
            FaultKind::Quadrotor { quad } => self.team.quads()[quad].mass,
            _ => 0.0,
        };
        let Some(rest) = self.team.without(self.lost, extra) else {
            report.failure = Some("no remaining team (a rigid load, or fewer than two would be left)".into());
            return Phase::Failed;
        };
        // Warm start: where the remaining team is, at rest, each rotor its share.
        let lay = rest.layout();
        let mut state = without(&self.team, self.lost, x);
        for i in 0..rest.n() {
            state[lay.quad_velocity(i)].fill(0.0);
            state[lay.quad_rate(i)].fill(0.0);
        }
        state[lay.load_velocity()].fill(0.0);
        let g = rest.gravity();
        let share = rest.load().mass * g / rest.n() as f64;
        let input: Vec<f64> = rest
            .quads()
            .iter()
            .flat_map(|q| [(q.mass * g + share) / 4.0; 4])
            .collect();
        let tensions = rest.tensions(&state);
        let guess = Equilibrium {
            state,
            input,
            tensions,
        };
        let settings = EquilibriumSettings::default();
        let clock = Instant::now();
        let solved = match solve_warm(&rest, &settings, &guess) {
            Ok(s) => {
                report.warm = true;
                Ok(s.equilibrium)
            }
            Err(_) => find_equilibrium(&rest, &settings).map(|s| s.equilibrium),
        };
        report.equilibrium_wall = clock.elapsed().as_secs_f64();
        let eq = match solved {
            Ok(eq) => eq,
            Err(e) => {
                report.failure = Some(format!(
                    "the remaining team has no equilibrium ({e}); descending at full thrust, level"
                ));
                report.switched_at = Some(t);
                report.team = Some(rest);
                return Phase::Descend;
            }
        };
        let clock = Instant::now();
        let designed = Reference::hold(&rest, &eq)
            .map_err(|e| e.to_string())
            .and_then(|r| design(self.before.kind(), &rest, &r, &self.settings).map_err(|e| e.to_string()));
        let after = match designed {
            Ok(d) => d,
            Err(e) => {
                report.failure = Some(format!("no {} for the remaining team: {e}", self.before.kind()));
                return Phase::Failed;
            }
        };
        report.lqr_wall = clock.elapsed().as_secs_f64();
        report.switched_at = Some(t);
        report.equilibrium = Some(eq);
        report.team = Some(rest.clone());
        Phase::After {
            controller: after.build(),
        }
    }
}

impl Controller for Supervisor {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let detected = t >= self.fault.t + self.detection_delay
            && matches!(
                self.fault.kind,
                FaultKind::Quadrotor { .. } | FaultKind::Cable { .. }
            );
        if detected && matches!(*self.phase.borrow(), Phase::Before) {
            let next = self.switch(t, x);
            *self.phase.borrow_mut() = next;
        }
        match &*self.phase.borrow() {
            Phase::After { controller } => {
                let lay = self.team.layout();
                let mut sub = vec![0.0; 4 * (self.team.n() - 1)];
                controller.control(t, &without(&self.team, self.lost, x), &mut sub);
                let lost = lay.quad_input(self.lost);
                let mut k = 0;
                for i in 0..self.team.n() {
                    let r = lay.quad_input(i);
                    if r == lost {
                        // Stopped: nothing; freed: its own hover thrusts.
                        let q = &self.team.quads()[i];
                        let hover = q.mass * self.team.gravity() / 4.0;
                        u[r].fill(if matches!(self.fault.kind, FaultKind::Cable { .. }) {
                            hover
                        } else {
                            0.0
                        });
                    } else {
                        u[r].copy_from_slice(&sub[4 * k..4 * k + 4]);
                        k += 1;
                    }
                }
            }
            Phase::Descend => {
                let lay = self.team.layout();
                for (i, q) in self.team.quads().iter().enumerate() {
                    let r = lay.quad_input(i);
                    if i == self.lost {
                        u[r].fill(0.0);
                        continue;
                    }
                    // Level, yaw kept: the geometric attitude law towards R_d = Rz(psi).
                    let quat: [f64; 4] = x[lay.quad_quaternion(i)].try_into().expect("quaternion");
                    let rot = crate::math::quat_to_matrix(quat);
                    let psi = rot[1][0].atan2(rot[0][0]);
                    let rd = crate::math::rotation_from_z_yaw([0.0, 0.0, 1.0], psi);
                    let e_r = crate::control::geometric::attitude_error(rot, rd);
                    let w = &x[lay.quad_rate(i)];
                    let (wa, za) = (25.0, 0.9);
                    let moment: [f64; 3] =
                        std::array::from_fn(|k| -q.inertia[k] * (wa * wa * e_r[k] + 2.0 * za * wa * w[k]));
                    // Full collective thrust, less the margin the moments need.
                    let m = self.team.unmix(i, 0.0, moment);
                    let spare = m.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                    let top = q.max_rotor_thrust - spare.min(q.max_rotor_thrust);
                    for (uj, mj) in u[r].iter_mut().zip(m) {
                        *uj = (top + mj).clamp(0.0, q.max_rotor_thrust);
                    }
                }
            }
            _ => self.flying.control(t, x, u),
        }
    }
    fn name(&self) -> String {
        let kind = match self.before.kind() {
            crate::registry::ControllerKind::Lqr => "LQR".to_string(),
            k => k.to_string(),
        };
        format!("{kind} with a supervisor for a lost quadrotor")
    }
    fn verdict(&self) -> Result<(), String> {
        self.flying.verdict()?;
        match &*self.phase.borrow() {
            Phase::After { controller } => controller.verdict(),
            _ => Ok(()),
        }
    }
}

/// A lost vehicle in a hover: the team's LQR at `control_rate`, quadrotor or cable
/// `lost` failing at `t_fault`; flown alone, with the supervisor, and (a stopped
/// quadrotor instead of a broken cable) with the supervisor again.
#[derive(Clone, Debug)]
pub struct LostVehicle {
    /// The quadrotor (or its cable) lost. Default 0.
    pub lost: usize,
    /// When (s). Default 3.
    pub t_fault: f64,
    /// The control rate (Hz). Default 100.
    pub control_rate: f64,
    /// Simulation settings (default 15 s).
    pub settings: crate::sim::SimSettings,
}

impl Default for LostVehicle {
    fn default() -> Self {
        Self {
            lost: 0,
            t_fault: 3.0,
            control_rate: 100.0,
            settings: crate::sim::SimSettings {
                t_final: 15.0,
                ..crate::sim::SimSettings::default()
            },
        }
    }
}

/// What the lost-vehicle experiment did.
#[derive(Clone, Debug)]
pub struct LostVehicleRun {
    /// The equilibrium held before the fault.
    pub equilibrium: Equilibrium,
    /// The cable broken, the LQR alone.
    pub alone: crate::sim::Trace,
    /// The cable broken, supervised.
    pub recovered: crate::sim::Trace,
    /// The supervisor's report of that run.
    pub report: RecoveryReport,
    /// The quadrotor stopped, supervised.
    pub stopped: crate::sim::Trace,
    /// The supervisor's report of that run.
    pub stopped_report: RecoveryReport,
}

impl LostVehicle {
    /// Flies the three runs for `team`.
    pub fn run(&self, team: &Team) -> Result<LostVehicleRun, super::PipelineError> {
        use crate::flight::{Flight, fly};
        if self.lost >= team.n() {
            return Err(super::PipelineError::Settings(format!(
                "the lost quadrotor must be one of 0..{}, got {}",
                team.n(),
                self.lost
            )));
        }
        let eq = find_equilibrium(team, &EquilibriumSettings::default())?.equilibrium;
        let reference =
            Reference::hold(team, &eq).map_err(|e| super::PipelineError::Settings(e.to_string()))?;
        let lqr = design(
            crate::registry::ControllerKind::Lqr,
            team,
            &reference,
            &DesignSettings::default(),
        )?;
        let fly_with = |kind: FaultKind,
                        supervised: bool|
         -> Result<(crate::sim::Trace, Option<RecoveryReport>), super::PipelineError> {
            let fault = Fault {
                t: self.t_fault,
                kind,
            };
            let flight = Flight {
                control_rate: Some(self.control_rate),
                faults: vec![fault],
                ..Flight::default()
            };
            if supervised {
                let sup = Supervisor::new(&lqr, DesignSettings::default(), fault, 0.0);
                let trace = fly(team, &sup, &eq.state, &self.settings, &flight, None)?;
                Ok((trace, Some(sup.report())))
            } else {
                Ok((
                    fly(team, &lqr.build(), &eq.state, &self.settings, &flight, None)?,
                    None,
                ))
            }
        };
        let cable = FaultKind::Cable { cable: self.lost };
        let (alone, _) = fly_with(cable, false)?;
        let (recovered, report) = fly_with(cable, true)?;
        let (stopped, stopped_report) = fly_with(FaultKind::Quadrotor { quad: self.lost }, true)?;
        Ok(LostVehicleRun {
            equilibrium: eq,
            alone,
            recovered,
            report: report.expect("supervised"),
            stopped,
            stopped_report: stopped_report.expect("supervised"),
        })
    }
}
