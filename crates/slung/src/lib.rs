//! # slung
//!
//! Plan, simulate and control a team of `n >= 2` quadrotors carrying one load (a point
//! mass or a rigid body) on one-sided spring cables (Cohn and Shaw, after Sreenath and
//! Kumar 2013).
//! The physics, signs, units and layouts are those of the project's MODEL.md.
//!
//! ```
//! use slung::{sim::{simulate, SimSettings}, Team};
//! let team = Team::open("paper3").unwrap();
//! // Closed-form formation, cables at 30 degrees from vertical, load at the origin.
//! let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
//! // Raise the load 0.3 m: every cable slack. Hold the hover thrusts and let it drop.
//! let mut x0 = eq.state.clone();
//! x0[team.layout().load_position().start + 2] += 0.3;
//! let settings = SimSettings { t_final: 2.0, ..SimSettings::default() };
//! let trace = simulate(&team, &eq.hover(), &x0, &settings, None).unwrap();
//! assert!(!trace.switches.is_empty()); // the cables went taut (and slack again)
//! ```
#![warn(missing_docs)]

pub mod control;
pub mod dynamics;
pub mod equilibrium;
pub mod estimate;
pub mod export;
pub mod flatness;
pub mod flight;
pub mod io;
pub mod limits;
pub mod linearize;
pub mod loopcheck;
pub mod math;
pub mod model;
pub mod mpc;
pub mod numfmt;
pub mod ode;
pub mod opt;
pub mod pipeline;
pub mod planner;
pub mod poly;
pub mod registry;
pub mod sim;
pub mod trajectory;
pub mod trajopt;
pub mod world;

pub use control::{ConstantController, Controller, HoverController, ZeroController};
pub use dynamics::{CableModes, EnergyParts, Layout};
pub use equilibrium::{Equilibrium, symmetric_formation};
pub use flight::run;
pub use model::{Scenario, ScenarioError, Team};
pub use registry::{ControllerKind, Design, DesignSettings, Reference};
pub use sim::{SimSettings, Trace, simulate};
