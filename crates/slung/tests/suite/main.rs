//! The library's integration tests, one module per capability, in one test binary: one
//! build and link of the library's generics instead of one per file (the suite's build
//! time on two cores was mostly twenty test binaries). Run one part with
//! `cargo test --release -p slung --test suite physics::`.

mod architecture;
mod collocation;
mod common;
mod discrete;
mod equilibrium;
mod estimation;
mod flatness;
mod flight;
mod fuzz;
mod geometric;
mod hardening;
mod integrators;
mod interior_point;
mod loopcheck;
mod lqr;
mod mpc;
mod ocp_qp;
mod oracle;
mod physics;
mod planner;
mod recovery;
mod registry;
mod rigid_flatness;
mod rigid_load;
mod scenarios;
mod sweeps;
mod world;
