//! Nonlinear MPC of the team: multiple shooting over a horizon
//! of `N` nodes on the taut-cable model, one explicit RK4 step per interval with its
//! exact sensitivities by dual numbers, a Gauss-Newton QP in the error state solved by
//! [`crate::opt::ocp`] (input bounds `[0, u_max]`), and real-time iterations: one QP per
//! control step, warm-started by the previous solution shifted by the elapsed time
//! (interpolated between its nodes, so the control period need not be the interval).
//!
//! The QP at nodes `(x_k, u_k)`: `d_{k+1} = A_k d_k + B_k du_k + b_k` with
//! `A_k = d(Phi(x_k + d, u_k) - Phi_k)/dd`, `B_k` likewise in `u`, the defect
//! `b_k = Phi(x_k, u_k) - x_{k+1}` (all in the error state, `-` being MODEL.md's
//! difference); the cost is the paper's LQR weights on the deviation from the reference
//! at every node and its CARE solution `S` at the last (so the tail is the LQR's). The
//! measured state, carried to the control instant across the flight's latency and motor
//! lag (`predict`), fixes node 0. It is a controller ([`Controller`]) for `flight::fly`
//! at a control rate (one call per control instant); every step's wall time is recorded.

use crate::control::{Controller, LqrWeights, lqr};
use crate::model::Team;
use crate::trajectory::Trajectory;
use faer::Mat;
use std::cell::RefCell;
use std::sync::Arc;

mod nlp;
mod predict;
mod settings;
mod shooting;
mod step;
pub use nlp::HorizonNlp;
pub use settings::{ClearanceRows, NmpcError, NmpcSettings, StepTime};
use shooting::{Lanes, gauss_newton, jacobian, rk4, separation_rows, taut_tensions};

/// The shooting nodes and what the controller measured.
struct Nodes {
    x: Vec<Vec<f64>>,
    u: Vec<Vec<f64>>,
    /// Time of node 0 (s), once stepped.
    t0: Option<f64>,
    /// Every step's wall time.
    times: Vec<StepTime>,
    /// QP statuses other than solved, counted.
    failures: usize,
    /// Steps solved again without the tension band.
    relaxed: usize,
    /// QPs stopped at the iteration limit (their iterate used).
    unconverged: usize,
    /// Whether a cable was slack at the last step's measurement.
    was_slack: bool,
    /// The loop's model (commands sent, rotors, disturbance), the load's integral.
    memory: predict::LoopMemory,
}

/// Most RK4 steps one prediction of the horizon may take (the default takes 60).
pub const MAX_RK4_STEPS: usize = 10_000;

/// The NMPC controller (see the module documentation).
pub struct Nmpc {
    team: Team,
    reference: Arc<dyn Trajectory + Send + Sync>,
    settings: NmpcSettings,
    weights: LqrWeights,
    terminal: Mat<f64>,
    u_max: Vec<f64>,
    /// The tension band kept (N), if any.
    band: Option<[f64; 2]>,
    nodes: RefCell<Nodes>,
    /// Where the step times go when the controller is dropped (a sweep's runs).
    sink: Option<Arc<std::sync::Mutex<Vec<f64>>>>,
}

impl Drop for Nmpc {
    fn drop(&mut self) {
        if let Some(sink) = &self.sink {
            let times = self.nodes.get_mut().times.iter().map(|t| t.total);
            sink.lock().unwrap_or_else(|e| e.into_inner()).extend(times);
        }
    }
}

impl Nmpc {
    /// An NMPC tracking `reference` (a plan, a collocation solution or a held
    /// equilibrium); the terminal cost is the CARE's `S` at the reference's end.
    pub fn new<T: Trajectory + Send + Sync + 'static>(
        team: &Team,
        reference: T,
        settings: NmpcSettings,
    ) -> Result<Self, NmpcError> {
        let lay = team.layout();
        // Each rule and what breaking it says.
        let rule = |ok: bool, why: String| if ok { Ok(()) } else { Err(NmpcError::Settings(why)) };
        rule(
            reference.layout() == lay,
            "reference: a trajectory of another team".into(),
        )?;
        let s = &settings;
        rule(
            s.horizon.is_finite() && s.horizon > 0.0,
            format!("horizon must be positive, got {}", s.horizon),
        )?;
        rule(
            (1..=200).contains(&s.nodes),
            format!("nodes must be 1 to 200, got {}", s.nodes),
        )?;
        rule(
            s.max_step.is_finite() && s.max_step > 0.0,
            format!("max_step must be positive, got {}", s.max_step),
        )?;
        // Each control step integrates the whole horizon once per iteration: bound its
        // RK4 steps so that a long horizon or a tiny step cannot stall the loop.
        let per_interval = (s.horizon / s.nodes.max(1) as f64 / s.max_step).ceil();
        let rk4_steps = per_interval * s.nodes as f64;
        rule(
            rk4_steps <= MAX_RK4_STEPS as f64,
            format!(
                "horizon {} s in {} intervals of RK4 steps up to max_step {} s takes {} steps per \
                 control step, above the limit {MAX_RK4_STEPS}; give a shorter horizon or a longer max_step",
                crate::numfmt::Num(s.horizon),
                s.nodes,
                crate::numfmt::Num(s.max_step),
                crate::numfmt::Num(rk4_steps)
            ),
        )?;
        rule(
            (1..=50).contains(&s.iterations),
            format!("iterations must be 1 to 50, got {}", s.iterations),
        )?;
        if let Some(d) = s.separation {
            rule(
                d.is_finite() && d > 0.0,
                format!("separation must be a positive distance (m), got {d}"),
            )?;
        }
        if let Some(c) = &s.clearance {
            rule(
                c.margin.is_finite() && (0.0..=10.0).contains(&c.margin),
                format!("clearance margin must be from 0 to 10 m, got {}", c.margin),
            )?;
            rule(
                c.reach.is_finite() && c.reach > 0.0 && c.reach <= 100.0,
                format!(
                    "clearance reach must be a positive distance of at most 100 m, got {}",
                    c.reach
                ),
            )?;
        }
        rule(
            s.band_iterations >= 1,
            "band_iterations must be at least 1, got 0".into(),
        )?;
        rule(
            s.step_tol.is_finite() && s.step_tol >= 0.0,
            format!("step_tol must be finite and non-negative, got {}", s.step_tol),
        )?;
        if let Some(k) = s.integral {
            rule(
                k.is_finite() && k > 0.0 && k <= 100.0,
                format!("integral must be above 0 and at most 100 (1/s), got {k}"),
            )?;
        }
        rule(
            s.integral_zone.is_finite() && s.integral_zone > 0.0,
            format!(
                "integral_zone must be a positive distance (m), got {}",
                s.integral_zone
            ),
        )?;
        let weights = settings.weights.clone().unwrap_or_else(|| LqrWeights::paper(lay));
        let (mut x_end, mut u_end) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
        reference.state_input(reference.end(), &mut x_end, &mut u_end);
        let terminal = lqr(team, &x_end, &u_end, &weights)?.care.s;
        let band = if settings.tension_constraints {
            let band = match settings.tension_band {
                Some(b) => b,
                None => {
                    let mut x0 = vec![0.0; lay.state_len()];
                    reference.state(reference.start(), &mut x0);
                    let least = team.tensions(&x0).into_iter().fold(f64::INFINITY, f64::min);
                    [least / 20.0, f64::INFINITY]
                }
            };
            if !(band[0].is_finite() && band[0] >= 0.0 && band[1] > band[0]) {
                return Err(NmpcError::Settings(format!(
                    "tension_band [{}, {}] must be 0 <= T_min < T_max (N)",
                    band[0], band[1]
                )));
            }
            Some(band)
        } else {
            None
        };
        let model = crate::control::loopmodel::LoopModel::new(
            team,
            settings.latency,
            settings.motor_time_constant,
            settings.observer,
        )
        .map_err(|e| NmpcError::Settings(e.to_string()))?;
        let h = settings.horizon / settings.nodes as f64;
        let (mut x, mut u) = (Vec::new(), Vec::new());
        for k in 0..=settings.nodes {
            let (mut xk, mut uk) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
            reference.state_input(reference.start() + k as f64 * h, &mut xk, &mut uk);
            x.push(xk);
            if k < settings.nodes {
                u.push(uk);
            }
        }
        Ok(Self {
            team: team.clone(),
            reference: Arc::new(reference),
            u_max: team.rotor_limits(),
            settings,
            weights,
            terminal,
            band,
            sink: None,
            nodes: RefCell::new(Nodes {
                x,
                u,
                t0: None,
                times: Vec::new(),
                failures: 0,
                relaxed: 0,
                unconverged: 0,
                was_slack: false,
                memory: predict::LoopMemory::new(model),
            }),
        })
    }

    /// Wall time of every control step so far (s).
    pub fn step_times(&self) -> Vec<f64> {
        self.nodes.borrow().times.iter().map(|t| t.total).collect()
    }

    /// Hands every step's wall time (s) to `sink` when the controller is dropped.
    pub fn with_time_sink(mut self, sink: Arc<std::sync::Mutex<Vec<f64>>>) -> Self {
        self.sink = Some(sink);
        self
    }

    /// The predicted states at the nodes (after the last step).
    pub fn predicted(&self) -> Vec<Vec<f64>> {
        self.nodes.borrow().x.clone()
    }

    /// The predicted inputs at the nodes (after the last step).
    pub fn predicted_inputs(&self) -> Vec<Vec<f64>> {
        self.nodes.borrow().u.clone()
    }

    /// Every cable's tension on the taut branch of the law at `x` (N), as the predictor
    /// sees it.
    pub fn predicted_tensions(&self, x: &[f64]) -> Vec<f64> {
        taut_tensions(&self.team, x)
    }

    /// The disturbance observer's estimate (m/s^2, world frame; quadrotors, then the
    /// load; zeros without an observer), as [`crate::control::loopmodel::LoopModel::disturbance`].
    pub fn disturbance(&self) -> Vec<f64> {
        self.nodes.borrow().memory.model.disturbance().to_vec()
    }

    /// Steps solved again without the tension band so far.
    pub fn relaxed_steps(&self) -> usize {
        self.nodes.borrow().relaxed
    }

    /// QPs stopped at their iteration limit so far, their last iterate (inside every
    /// row) applied.
    pub fn budget_steps(&self) -> usize {
        self.nodes.borrow().unconverged
    }

    /// Where every control step's time went.
    pub fn step_breakdown(&self) -> Vec<StepTime> {
        self.nodes.borrow().times.clone()
    }
}

impl Controller for Nmpc {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        u.copy_from_slice(&self.step(t, x));
    }
    fn name(&self) -> String {
        format!(
            "NMPC ({} nodes over {} s, {} QP per step)",
            self.settings.nodes, self.settings.horizon, self.settings.iterations
        )
    }
    fn report(&self) -> Option<String> {
        let nodes = self.nodes.borrow();
        if nodes.times.is_empty() {
            return None;
        }
        let median = |f: &dyn Fn(&StepTime) -> f64| {
            let mut v: Vec<f64> = nodes.times.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            (v[v.len() / 2], v[v.len() - 1])
        };
        let (total, worst) = median(&|t| t.total);
        let (lin, _) = median(&|t| t.linearize);
        let (qp, _) = median(&|t| t.qp);
        let (its, _) = median(&|t| t.qp_iterations as f64);
        Some(format!(
            "{} steps, median {:.2} ms, worst {:.2} ms per step (median linearisation {:.2} ms, \
             QP {:.2} ms in {its} iterations); {} QP failures, {} QPs at the iteration limit, {} steps solved again without the tension band",
            nodes.times.len(),
            1e3 * total,
            1e3 * worst,
            1e3 * lin,
            1e3 * qp,
            nodes.failures,
            nodes.unconverged,
            nodes.relaxed
        ))
    }
    /// Failed when a step's program found no answer (the step flew the previous plan,
    /// open loop), or when the tension band was dropped at more than half the steps (the
    /// band the run asked for did not hold).
    fn verdict(&self) -> Result<(), String> {
        let nodes = self.nodes.borrow();
        let steps = nodes.times.len();
        if nodes.failures > 0 {
            return Err(format!(
                "{} of {steps} NMPC steps found no QP solution and flew the previous plan open loop \
                 (the separation, the tension band or the horizon may ask for what the team \
                 cannot do)",
                nodes.failures
            ));
        }
        if 2 * nodes.relaxed > steps {
            return Err(format!(
                "the tension band was dropped at {} of {steps} NMPC steps (no point inside it); \
                 widen the band (`tension_band`) or give it more iterations \
                 (`band_iterations`)",
                nodes.relaxed
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Settings that break a rule are refused with the setting named.
    #[test]
    fn bad_settings_are_refused_by_name() {
        let team = Team::open("paper3").unwrap();
        let eq = crate::equilibrium::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
        let hold = crate::trajectory::SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap();
        let cases = [
            (
                "band_iterations",
                NmpcSettings {
                    band_iterations: 0,
                    ..Default::default()
                },
            ),
            (
                "separation",
                NmpcSettings {
                    separation: Some(-1.0),
                    ..Default::default()
                },
            ),
            (
                "step_tol",
                NmpcSettings {
                    step_tol: f64::NAN,
                    ..Default::default()
                },
            ),
            (
                "nodes",
                NmpcSettings {
                    nodes: 0,
                    ..Default::default()
                },
            ),
        ];
        for (name, settings) in cases {
            let e = Nmpc::new(&team, hold.clone(), settings)
                .err()
                .expect("refused")
                .to_string();
            assert!(e.contains(name), "{name}: {e}");
        }
    }

    /// The cost's Gauss-Newton terms with attitude errors of 0.3-0.6 rad (where `J` is far
    /// from the identity): the gradient `J^T W e` matches central differences of the
    /// cost and the Hessian `J^T W J` those of `e(d) = (x ⊕ d) ⊖ x_ref`, for a point and
    /// a rigid load and a full weight (step 1e-6: truncation 1e-12; rounding 1e-16 of a
    /// cost of O(100) over the step, some 1e-9 relative; seen 1.2e-9 and 3.1e-9).
    #[test]
    fn gauss_newton_terms_match_finite_differences() {
        for name in ["paper3", "box4"] {
            let team = Team::open(name).unwrap();
            let lay = team.layout();
            let eq = crate::equilibrium::find_equilibrium(&team, &Default::default())
                .unwrap()
                .equilibrium;
            let ne = lay.error_len();
            let mut tilt = vec![0.0; ne];
            for i in 0..lay.rigid_blocks() {
                let a = 0.3 + 0.1 * i as f64;
                tilt[12 * i + 3..12 * i + 6].copy_from_slice(&[a, -0.5 * a, 0.7 * a]);
                tilt[12 * i] = 0.1;
            }
            let mut x = vec![0.0; lay.state_len()];
            lay.retract(&eq.state, &tilt, &mut x);
            let mut rng = crate::math::SplitMix64(7);
            let m = Mat::from_fn(ne, ne, |_, _| rng.symmetric());
            let w = m.transpose() * &m + Mat::<f64>::identity(ne, ne);
            let (h, v) = gauss_newton(lay, w.clone(), &x, &eq.state);
            let e_at = |d: &[f64]| {
                let (mut y, mut e) = (vec![0.0; lay.state_len()], vec![0.0; ne]);
                lay.retract(&x, d, &mut y);
                lay.difference(&y, &eq.state, &mut e);
                e
            };
            let cost = |d: &[f64]| {
                let e = e_at(d);
                0.5 * (0..ne)
                    .map(|i| (0..ne).map(|j| e[i] * w[(i, j)] * e[j]).sum::<f64>())
                    .sum::<f64>()
            };
            let step = 1e-6;
            let mut j_fd = Mat::zeros(ne, ne);
            let mut worst_g = 0.0f64;
            for c in 0..ne {
                let (mut p, mut q) = (vec![0.0; ne], vec![0.0; ne]);
                p[c] = step;
                q[c] = -step;
                let g = (cost(&p) - cost(&q)) / (2.0 * step);
                worst_g = worst_g.max((g - v[c]).abs() / (1.0 + v[c].abs()));
                let (ep, eq_) = (e_at(&p), e_at(&q));
                for r in 0..ne {
                    j_fd[(r, c)] = (ep[r] - eq_[r]) / (2.0 * step);
                }
            }
            let h_fd = j_fd.transpose() * &w * &j_fd;
            let scale = (0..ne).fold(0.0f64, |a, i| a.max(h[(i, i)].abs()));
            let worst_h = (0..ne)
                .flat_map(|i| (0..ne).map(move |j| (i, j)))
                .fold(0.0f64, |a, (i, j)| {
                    a.max((h[(i, j)] - h_fd[(i, j)]).abs() / scale)
                });
            let off_identity = (0..ne)
                .flat_map(|i| (0..ne).map(move |j| (i, j)))
                .fold(0.0f64, |a, (i, j)| {
                    a.max((j_fd[(i, j)] - f64::from(i == j)).abs())
                });
            println!(
                "{name}: gradient within {worst_g:.1e}, Hessian within {worst_h:.1e}; J - I up to {off_identity:.2}"
            );
            assert!(off_identity > 0.05, "the test must leave J = I");
            assert!(worst_g < 1e-8 && worst_h < 1e-8, "{worst_g} {worst_h}");
        }
    }

    /// The predictor's tension rows: on taut cables `taut_tensions` is the law
    /// `Team::tensions` uses (to rounding, 1e-12 of O(1) N), for a point and a rigid load
    /// moving and turning; its gradient in the error state matches central differences
    /// through the retraction (step 1e-6: truncation 1e-12, rounding 1e-10 relative).
    #[test]
    fn tension_rows_are_the_law_and_its_gradient() {
        for name in ["paper3", "box4"] {
            let team = Team::open(name).unwrap();
            let lay = team.layout();
            let eq = crate::equilibrium::find_equilibrium(&team, &Default::default())
                .unwrap()
                .equilibrium;
            let delta: Vec<f64> = (0..lay.error_len())
                .map(|i| 1e-4 * ((i * 5 % 13) as f64 - 6.0) / 6.0)
                .collect();
            let mut x = vec![0.0; lay.state_len()];
            lay.retract(&eq.state, &delta, &mut x);
            assert!(team.modes(&x).iter().all(|t| *t), "{name}: taut");
            let exact = team.tensions(&x);
            let ours = taut_tensions(&team, &x);
            let worst = exact
                .iter()
                .zip(&ours)
                .fold(0.0f64, |a, (e, o)| a.max((e - o).abs()));
            assert!(worst < 1e-12, "{name}: {worst}");
            let hold = crate::trajectory::SampledTrajectory::hold(lay, &eq.state, &eq.input).unwrap();
            let nmpc = Nmpc::new(&team, hold, NmpcSettings::default()).unwrap();
            let (_, g) = nmpc.tension_rows(&x);
            let h = 1e-6;
            let mut worst = 0.0f64;
            for j in 0..lay.error_len() {
                let at = |s: f64| {
                    let mut d = vec![0.0; lay.error_len()];
                    d[j] = s;
                    let mut y = vec![0.0; lay.state_len()];
                    lay.retract(&x, &d, &mut y);
                    taut_tensions(&team, &y)
                };
                let (p, m) = (at(h), at(-h));
                for i in 0..team.n() {
                    let fd = (p[i] - m[i]) / (2.0 * h);
                    worst = worst.max((fd - g[(i, j)]).abs() / (1.0 + g[(i, j)].abs()));
                }
            }
            assert!(worst < 1e-6, "{name}: gradient off by {worst}");
        }
    }

    /// The dual-number sensitivities of the shooting map against central differences of
    /// the same map through the retraction (step 1e-6: truncation 1e-12, rounding
    /// 1e-10 of O(1) values).
    #[test]
    fn sensitivities_match_finite_differences() {
        let team = Team::open("paper2").unwrap();
        let eq = crate::equilibrium::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
        let lay = team.layout();
        let hold = crate::trajectory::SampledTrajectory::hold(lay, &eq.state, &eq.input).unwrap();
        let nmpc = Nmpc::new(&team, hold, NmpcSettings::default()).unwrap();
        // A state off the equilibrium: moving, tilted.
        let delta: Vec<f64> = (0..lay.error_len())
            .map(|i| 0.05 * ((i * 7 % 11) as f64 - 5.0) / 5.0)
            .collect();
        let mut x = vec![0.0; lay.state_len()];
        lay.retract(&eq.state, &delta, &mut x);
        let u: Vec<f64> = eq
            .input
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.1 * (i as f64 - 3.0))
            .collect();
        let (a, b, defect) = nmpc.interval(&[], &x, &u, &eq.state);
        let phi = nmpc.rk4(&[], &x, &u);
        let (ne, nu) = (lay.error_len(), lay.input_len());
        // The defect from the dual passes' value is the f64 map's to the bit.
        let mut expected = vec![0.0; ne];
        lay.difference(&phi, &eq.state, &mut expected);
        assert_eq!(defect, expected);
        let h = 1e-6;
        let mut worst = 0.0f64;
        for j in 0..ne + nu {
            let eval = |s: f64| {
                let mut d = vec![0.0; ne];
                let mut uu = u.clone();
                if j < ne {
                    d[j] = s;
                } else {
                    uu[j - ne] += s;
                }
                let mut y = vec![0.0; lay.state_len()];
                lay.retract(&x, &d, &mut y);
                let next = nmpc.rk4(&[], &y, &uu);
                let mut out = vec![0.0; ne];
                lay.difference(&next, &phi, &mut out);
                out
            };
            let (p, m) = (eval(h), eval(-h));
            for i in 0..ne {
                let fd = (p[i] - m[i]) / (2.0 * h);
                let exact = if j < ne { a[(i, j)] } else { b[(i, j - ne)] };
                worst = worst.max((fd - exact).abs() / (1.0 + exact.abs()));
            }
        }
        assert!(worst < 1e-6, "{worst}");
    }
}
