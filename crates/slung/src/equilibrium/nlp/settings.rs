//! The equilibrium program's settings, starts, solution and errors, and the checks of
//! the settings against the team.

use super::{Equilibrium, MAX_RESTARTS, MAX_TEAM};
use crate::model::Team;
use crate::numfmt::Num;
use crate::opt::{SolveInfo, SolveStatus, SolverSettings};

/// The equilibrium program's settings (every default written out).
#[derive(Clone, Debug, PartialEq)]
pub struct EquilibriumSettings {
    /// Tautness margin `δ` (m, default 0.002).
    pub delta: f64,
    /// Minimum quadrotor spacing `d_min` (m, default 0.8).
    pub d_min: f64,
    /// Yaw of every quadrotor (rad, default `Some(0.0)`); `None` leaves yaw free.
    pub yaw: Option<f64>,
    /// Weight on `Σ |x_i|^2` (default 1).
    pub weight_quad_position: f64,
    /// Weight on `|x_L|^2` (default 1).
    pub weight_load_position: f64,
    /// Weight on `|u|^2` (default 1).
    pub weight_input: f64,
    /// Seed of the random starts (default 0).
    pub seed: u64,
    /// Random starts tried after the formation start (default 20).
    pub restarts: usize,
    /// Keep going after the first success and return the best of all starts
    /// (default false: stop at the first verified solution).
    pub best_of_all: bool,
    /// Seed random starts with the convex allocation ([`crate::equilibrium::allocate`]) of their
    /// cable directions, so the load's balance holds from the start (default true).
    pub allocate_starts: bool,
    /// Interior-point settings.
    pub solver: SolverSettings,
}

impl Default for EquilibriumSettings {
    fn default() -> Self {
        Self {
            delta: 0.002,
            d_min: 0.8,
            yaw: Some(0.0),
            weight_quad_position: 1.0,
            weight_load_position: 1.0,
            weight_input: 1.0,
            seed: 0,
            restarts: 20,
            best_of_all: false,
            allocate_starts: true,
            solver: SolverSettings::default(),
        }
    }
}

/// Where a solve started.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// The closed-form symmetric formation (at 30 degrees, else 20, 10, 0); for a team
    /// with none (a rigid load's lopsided attachments) the middle of the random starts'
    /// ranges: the load level at 0.8 m below the origin, the cables meeting below its
    /// centre of mass at 40 degrees, tensions allocated to hold it.
    Formation,
    /// Random start number `k` (0-based) of the seeded generator.
    Random(usize),
    /// A given equilibrium (see [`super::solve_warm`]; `solve_from` starts it from the
    /// formation, having no guess).
    Warm,
}

/// A verified equilibrium and how it was found.
#[derive(Clone, Debug)]
pub struct EquilibriumSolution {
    /// The equilibrium (state, thrusts, tensions).
    pub equilibrium: Equilibrium,
    /// Objective value.
    pub cost: f64,
    /// `|f(x, u)|_inf` at the answer.
    pub residual: f64,
    /// Largest violation of any bound or constraint at the answer.
    pub violation: f64,
    /// The start that produced it.
    pub start: Start,
    /// Starts tried in all.
    pub starts_tried: usize,
    /// Diagnostics of the winning solve.
    pub info: SolveInfo,
    /// Wall time of the whole search (s).
    pub wall_time: f64,
}

/// Why no equilibrium was returned.
#[derive(Debug, thiserror::Error)]
pub enum EquilibriumError {
    /// A setting breaks a rule.
    #[error("invalid equilibrium setting `{field}`: {reason}")]
    Settings {
        /// The setting.
        field: &'static str,
        /// The rule and a fix.
        reason: String,
    },
    /// Every start failed; the last solver status and the best violation reached.
    #[error(
        "no equilibrium found in {tried} starts (last status {last:?}, smallest constraint violation {violation:e}); \
         the constraints may be infeasible: check d_min against the cable lengths and max_rotor_thrust against the weight"
    )]
    NotFound {
        /// Starts tried.
        tried: usize,
        /// Status of the last solve.
        last: SolveStatus,
        /// Smallest violation reached by any start.
        violation: f64,
    },
}

/// Checks the settings, naming the field, and the requests that cannot be met whatever
/// the solver does.
pub(super) fn check(team: &Team, s: &EquilibriumSettings) -> Result<(), EquilibriumError> {
    let bad = |field, reason: String| Err(EquilibriumError::Settings { field, reason });
    if team.n() > MAX_TEAM {
        return bad(
            "team",
            format!(
                "has {} quadrotors; the equilibrium program supports at most {MAX_TEAM} (a solve for n = 16 takes about 0.3 s, and beyond about 16 the default spacing d_min = 0.8 m no longer fits around 1 m cables)",
                team.n()
            ),
        );
    }
    if s.restarts > MAX_RESTARTS {
        return bad(
            "restarts",
            format!(
                "is {}; at most {MAX_RESTARTS} random starts are allowed",
                s.restarts
            ),
        );
    }
    for (i, q) in team.quads.iter().enumerate() {
        let weight = q.mass * team.gravity;
        if 4.0 * q.max_rotor_thrust <= weight {
            return bad(
                "max_rotor_thrust",
                format!(
                    "quadrotor {i} cannot lift even itself: 4 x {} N <= its weight {weight:.3} N",
                    q.max_rotor_thrust
                ),
            );
        }
    }
    // Every quadrotor is within one cable's reach of the load, so no two are further
    // apart than twice the longest stretched cable (tension at most the rotors' lift).
    let reach = team
        .quads
        .iter()
        .zip(&team.cables)
        .map(|(q, c)| c.length + 4.0 * q.max_rotor_thrust / c.stiffness)
        .fold(0.0, f64::max);
    if s.d_min > 2.0 * reach {
        return bad(
            "d_min",
            format!(
                "is {} m, but no two quadrotors can be more than {:.3} m apart on these cables",
                Num(s.d_min),
                2.0 * reach
            ),
        );
    }
    if !(s.delta.is_finite() && s.delta >= 0.0) {
        return bad(
            "delta",
            format!("is {}; use a non-negative margin such as 0.002 m", Num(s.delta)),
        );
    }
    // A cable stretched by delta pulls its quadrotor with at least K delta; the rotors'
    // thrust must balance that and the weight, so K delta <= 4 u_max + m g.
    for (i, (q, c)) in team.quads.iter().zip(&team.cables).enumerate() {
        let most = 4.0 * q.max_rotor_thrust + q.mass * team.gravity;
        if c.stiffness * s.delta > most {
            return bad(
                "delta",
                format!(
                    "is {} m: cable {i} stretched that far pulls with K delta = {:.3} N, more than \
                     quadrotor {i} can hold (4 u_max + m g = {most:.3} N); give delta below {} m",
                    Num(s.delta),
                    c.stiffness * s.delta,
                    Num(most / c.stiffness)
                ),
            );
        }
    }
    if !(s.d_min.is_finite() && s.d_min >= 0.0) {
        return bad(
            "d_min",
            format!("is {}; use a non-negative spacing such as 0.8 m", Num(s.d_min)),
        );
    }
    for (field, w) in [
        ("weight_quad_position", s.weight_quad_position),
        ("weight_load_position", s.weight_load_position),
        ("weight_input", s.weight_input),
    ] {
        if !(w.is_finite() && w >= 0.0) {
            return bad(
                field,
                format!("is {}; weights must be finite and non-negative", Num(w)),
            );
        }
    }
    if let Some(y) = s.yaw
        && !y.is_finite()
    {
        return bad(
            "yaw",
            format!("is {}; give a finite angle in radians or leave yaw free", Num(y)),
        );
    }
    Ok(())
}
