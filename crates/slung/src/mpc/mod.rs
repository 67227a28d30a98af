//! Nonlinear MPC of the team (issue 19, first version): multiple shooting over a horizon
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
//! measured state fixes node 0. It is a controller ([`Controller`]) for `flight::fly` at
//! a control rate (one call per control instant); every step's wall time is recorded.

use crate::control::{Controller, LqrWeights, lqr};
use crate::dynamics::{CableModes, Layout};
use crate::math::{DualVec, Scalar, quat_conj, quat_exp, quat_log, quat_mul};
use crate::model::Team;
use crate::opt::ocp::{OcpQp, OcpStage, QpSettings, QpStatus, solve_ocp_in_place};
use crate::trajectory::Trajectory;
use faer::Mat;
use std::cell::RefCell;
use std::sync::Arc;

mod nlp;
pub use nlp::HorizonNlp;

/// Derivative directions per pass of the sensitivities.
const LANES: usize = 9;
type Lanes = DualVec<LANES>;

/// Settings of [`Nmpc`].
#[derive(Clone, Debug)]
pub struct NmpcSettings {
    /// Horizon (s). Default 1.
    pub horizon: f64,
    /// Intervals of the horizon. Default 20.
    pub nodes: usize,
    /// Weights (default: the paper's LQR weights).
    pub weights: Option<LqrWeights>,
    /// The QP solver's settings (default tolerance 1e-8, 30 iterations).
    pub qp: QpSettings,
    /// Gauss-Newton iterations per control step (1: real-time iterations). Default 1.
    pub iterations: usize,
    /// With more than one iteration, stop once a QP step's largest entry (error state
    /// and inputs) is below this. Default 1e-10.
    pub step_tol: f64,
    /// Longest RK4 step inside an interval (s): each interval takes
    /// `ceil(interval / max_step)` steps. Default 0.02: the cables' stretch mode (about
    /// 26 rad/s for paper3) is then integrated to a few parts in 1e4 per step; at one
    /// 50 ms step the predictor's error left centimetre oscillations in the loop.
    pub max_step: f64,
    /// Every cable's tension at every predicted node from 1 on is kept within this band
    /// (N) on the taut branch of the law, so the predictor's taut model stays true. `None`
    /// (the default): from a twentieth of the smallest tension at the reference's start
    /// up, no upper side. A step whose QP finds no point inside the band within
    /// `band_iterations` (cables slack at the measurement, say) is solved again without
    /// it, and counted.
    pub tension_band: Option<[f64; 2]>,
    /// Keep the tension band (default true).
    pub tension_constraints: bool,
    /// Keep every pair of quadrotors at least this far apart (m) at every predicted node
    /// from 1 on (each pair's distance, linearised at the node). Default `None`. Kept
    /// when a step is solved again without the tension band.
    pub separation: Option<f64>,
    /// The QP iterations a step with the tension band may take before it is solved
    /// again without the band. Default 15: a solvable band converges in 6-10 at the
    /// default tolerance, while proving a band infeasible takes the interior point 10-30
    /// iterations of growing multipliers.
    pub band_iterations: usize,
}

impl Default for NmpcSettings {
    fn default() -> Self {
        Self {
            horizon: 1.0,
            nodes: 20,
            weights: None,
            qp: QpSettings {
                tol: 1e-8,
                max_iterations: 30,
            },
            iterations: 1,
            step_tol: 1e-10,
            max_step: 0.02,
            tension_band: None,
            tension_constraints: true,
            band_iterations: 15,
            separation: None,
        }
    }
}

/// Why an NMPC could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum NmpcError {
    /// A setting breaks a rule.
    #[error("NMPC setting {0}")]
    Settings(String),
    /// The terminal cost's CARE failed.
    #[error(transparent)]
    Lqr(#[from] crate::control::LqrError),
}

/// Where one control step's wall time went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTime {
    /// The whole step (s).
    pub total: f64,
    /// Shooting and sensitivities of every interval (s).
    pub linearize: f64,
    /// The QP solves (s).
    pub qp: f64,
    /// Interior-point iterations of the QPs (1: the QP's unconstrained answer met every
    /// bound).
    pub qp_iterations: usize,
    /// Gauss-Newton iterations taken (at most [`NmpcSettings::iterations`]; fewer when a
    /// step falls below [`NmpcSettings::step_tol`]).
    pub sqp_iterations: usize,
    /// The largest entry of the last iteration's QP step (error state and inputs).
    pub last_step: f64,
}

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
}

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

/// Every cable's tension on the taut branch of MODEL.md's law (`K (len - L) + c d.dv /
/// len`, not clipped at zero), generic in the scalar.
fn taut_tensions<T: Scalar>(team: &Team, x: &[T]) -> Vec<T> {
    use crate::math::quat_to_matrix;
    let lay = team.layout();
    let (xl, vl) = (lay.load_position().start, lay.load_velocity().start);
    let body = team
        .rigid_body()
        .zip(lay.load_quaternion().map(|q| q.start))
        .zip(lay.load_rate().map(|w| w.start));
    let rot = body.map(|((_, q), _)| quat_to_matrix([x[q], x[q + 1], x[q + 2], x[q + 3]]));
    team.cables()
        .iter()
        .enumerate()
        .map(|(i, cable)| {
            let (p, v) = (lay.quad_position(i).start, lay.quad_velocity(i).start);
            let mut anchor = [x[xl], x[xl + 1], x[xl + 2]];
            let mut anchor_v = [x[vl], x[vl + 1], x[vl + 2]];
            if let (Some(((b, _), w)), Some(r)) = (body, rot) {
                let ri = b.attachments[i];
                let w = [x[w], x[w + 1], x[w + 2]];
                let wxr = [
                    w[1] * ri[2] - w[2] * ri[1],
                    w[2] * ri[0] - w[0] * ri[2],
                    w[0] * ri[1] - w[1] * ri[0],
                ];
                for a in 0..3 {
                    for c in 0..3 {
                        anchor[a] += r[a][c] * ri[c];
                        anchor_v[a] += r[a][c] * wxr[c];
                    }
                }
            }
            let d: [T; 3] = std::array::from_fn(|a| x[p + a] - anchor[a]);
            let dv: [T; 3] = std::array::from_fn(|a| x[v + a] - anchor_v[a]);
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let rate = (d[0] * dv[0] + d[1] * dv[1] + d[2] * dv[2]) / len;
            (len - cable.length) * cable.stiffness + rate * cable.damping
        })
        .collect()
}

/// RK4 steps of the taut-cable dynamics over an interval `h` from `x` with `u` held,
/// `ceil(h / max_step)` of them, generic in the scalar.
fn rk4<T: Scalar>(team: &Team, h: f64, max_step: f64, x: &[T], u: &[T]) -> Vec<T> {
    let steps = (h / max_step - 1e-9).ceil().max(1.0) as usize;
    let h = h / steps as f64;
    let taut = vec![true; team.n()];
    let modes = CableModes::Fixed(&taut);
    let d = x.len();
    let zero = T::from(0.0);
    // One buffer each for the stages and the point they are taken at.
    let (mut y, mut k, mut acc, mut at) = (x.to_vec(), vec![zero; d], vec![zero; d], vec![zero; d]);
    for _ in 0..steps {
        // k1 at y; then k2, k3 at y + c h k; k4 at y + h k3; acc sums the weights.
        team.f_modes(&y, u, modes, &mut k);
        for i in 0..d {
            acc[i] = k[i];
            at[i] = y[i] + k[i] * (0.5 * h);
        }
        team.f_modes(&at, u, modes, &mut k);
        for i in 0..d {
            acc[i] += k[i] * 2.0;
            at[i] = y[i] + k[i] * (0.5 * h);
        }
        team.f_modes(&at, u, modes, &mut k);
        for i in 0..d {
            acc[i] += k[i] * 2.0;
            at[i] = y[i] + k[i] * h;
        }
        team.f_modes(&at, u, modes, &mut k);
        for i in 0..d {
            y[i] += (acc[i] + k[i]) * (h / 6.0);
        }
    }
    y
}

/// `f(w)` and its Jacobian at `w` (`f`'s length x `w`'s), in passes of [`LANES`]
/// directions: each pass seeds the next `LANES` entries of `w`.
fn jacobian<F: FnMut(&[Lanes]) -> Vec<Lanes>>(w: &[f64], mut f: F) -> (Vec<f64>, Mat<f64>) {
    let (mut value, mut jac) = (Vec::new(), Mat::zeros(0, w.len()));
    for first in (0..w.len()).step_by(LANES) {
        let seeded: Vec<Lanes> = w
            .iter()
            .enumerate()
            .map(|(i, v)| Lanes::seeded(*v, i.wrapping_sub(first)))
            .collect();
        let out = f(&seeded);
        if first == 0 {
            value = out.iter().map(|o| o.re).collect();
            jac = Mat::zeros(out.len(), w.len());
        }
        for (lane, c) in (first..(first + LANES).min(w.len())).enumerate() {
            for (r, o) in out.iter().enumerate() {
                jac[(r, c)] = o.eps[lane];
            }
        }
    }
    (value, jac)
}

/// Every pair `i < j` of quadrotors at `x`: their distance and the unit vector from `j`
/// to `i`.
fn separation_rows(team: &Team, x: &[f64]) -> Vec<(usize, usize, f64, [f64; 3])> {
    let lay = team.layout();
    let mut out = Vec::new();
    for i in 0..team.n() {
        for j in i + 1..team.n() {
            let (pi, pj) = (&x[lay.quad_position(i)], &x[lay.quad_position(j)]);
            let d: [f64; 3] = std::array::from_fn(|a| pi[a] - pj[a]);
            let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            out.push((i, j, dist, d.map(|v| v / dist)));
        }
    }
    out
}

/// The Gauss-Newton terms of a weight `w` on the error `e = x ⊖ x_ref` at node `x`, in
/// the node's own perturbation `d` (`x ⊕ d`): the gradient `J^T w e` and Hessian
/// `J^T w J` with `J = d((x ⊕ d) ⊖ x_ref)/dd` at 0. `J` is the identity but for one
/// 3 x 3 block per body (the rotation error's inverse right Jacobian, by dual numbers),
/// so the products touch those rows and columns alone. With `J = I` (the first version)
/// the iterations' fixed point was not the horizon problem's optimum once an attitude
/// error was present.
fn gauss_newton(lay: Layout, w: Mat<f64>, x: &[f64], x_ref: &[f64]) -> (Mat<f64>, Vec<f64>) {
    use crate::dynamics::QUAD_STATE;
    let ne = lay.error_len();
    let mut e = vec![0.0; ne];
    lay.difference(x, x_ref, &mut e);
    let blocks: Vec<(usize, [[f64; 3]; 3])> = (0..lay.rigid_blocks())
        .map(|i| {
            let s = QUAD_STATE * i;
            let q: [DualVec<3>; 4] = std::array::from_fn(|k| x[s + 3 + k].into());
            let qr: [DualVec<3>; 4] = std::array::from_fn(|k| x_ref[s + 3 + k].into());
            let d = std::array::from_fn(|k| DualVec::seeded(0.0, k));
            let err = quat_log(quat_mul(quat_conj(qr), quat_mul(q, quat_exp(d))));
            (
                12 * i + 3,
                std::array::from_fn(|r| std::array::from_fn(|c| err[r].eps[c])),
            )
        })
        .collect();
    // v = J^T w e; h = J^T (w J).
    let mut v: Vec<f64> = (0..ne).map(|i| (0..ne).map(|j| w[(i, j)] * e[j]).sum()).collect();
    // In place: the blocks' columns (w J), then their rows (J^T (w J)).
    let mut h = w;
    for (c, b) in &blocks {
        let part: Vec<f64> = (0..3).map(|r| (0..3).map(|k| b[k][r] * v[c + k]).sum()).collect();
        v[*c..c + 3].copy_from_slice(&part);
        for i in 0..ne {
            let row: [f64; 3] = std::array::from_fn(|k| h[(i, c + k)]);
            for r in 0..3 {
                h[(i, c + r)] = (0..3).map(|k| row[k] * b[k][r]).sum();
            }
        }
    }
    for (c, b) in &blocks {
        for j in 0..ne {
            let col: [f64; 3] = std::array::from_fn(|k| h[(c + k, j)]);
            for r in 0..3 {
                h[(c + r, j)] = (0..3).map(|k| b[k][r] * col[k]).sum();
            }
        }
    }
    (h, v)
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
        rule(
            s.band_iterations >= 1,
            "band_iterations must be at least 1, got 0".into(),
        )?;
        rule(
            s.step_tol.is_finite() && s.step_tol >= 0.0,
            format!("step_tol must be finite and non-negative, got {}", s.step_tol),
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
            u_max: team
                .quads()
                .iter()
                .flat_map(|q| [q.max_rotor_thrust; 4])
                .collect(),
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
            }),
        })
    }

    /// The interval (s).
    fn h(&self) -> f64 {
        self.settings.horizon / self.settings.nodes as f64
    }

    /// RK4 over one interval from `x` with `u` held (see [`rk4`]).
    fn rk4<T: Scalar>(&self, x: &[T], u: &[T]) -> Vec<T> {
        rk4(&self.team, self.h(), self.settings.max_step, x, u)
    }

    /// `A`, `B` and the defect of interval `k` about nodes `x`, `u` (and `x_next`): the
    /// columns of `[A B]` in passes of [`LANES`] directions at once.
    fn interval(&self, x: &[f64], u: &[f64], x_next: &[f64]) -> (Mat<f64>, Mat<f64>, Vec<f64>) {
        let lay = self.team.layout();
        let (ne, nu) = (lay.error_len(), lay.input_len());
        let mut y = vec![Lanes::from(0.0); lay.state_len()];
        let mut out = vec![Lanes::from(0.0); ne];
        // Phi itself: every pass's value, the f64 map's to the bit (taken from the first).
        let mut phi: Option<(Vec<f64>, Vec<Lanes>)> = None;
        let w: Vec<f64> = std::iter::repeat_n(0.0, ne).chain(u.iter().copied()).collect();
        let (_, ab) = jacobian(&w, |w| {
            lay.retract(x, &w[..ne], &mut y);
            let next = self.rk4(&y, &w[ne..]);
            let (_, phi_l) = phi.get_or_insert_with(|| {
                let v: Vec<f64> = next.iter().map(|l| l.re).collect();
                let l = v.iter().map(|v| Lanes::from(*v)).collect();
                (v, l)
            });
            lay.difference(&next, phi_l, &mut out);
            out.clone()
        });
        let (phi, _) = phi.expect("at least one pass");
        let mut defect = vec![0.0; ne];
        lay.difference(&phi, x_next, &mut defect);
        (
            ab.subcols(0, ne).to_owned(),
            ab.subcols(ne, nu).to_owned(),
            defect,
        )
    }

    /// The tension rows of node `x`: the tensions and their gradient in the error state
    /// (`n x ne`, [`LANES`] error components per pass).
    fn tension_rows(&self, x: &[f64]) -> (Vec<f64>, Mat<f64>) {
        let lay = self.team.layout();
        let mut y = vec![Lanes::from(0.0); lay.state_len()];
        jacobian(&vec![0.0; lay.error_len()], |d| {
            lay.retract(x, d, &mut y);
            taut_tensions(&self.team, &y)
        })
    }

    /// One control step at `t` from the measured `x`: shift, linearise, one QP (or
    /// `iterations`), update; returns the first input.
    pub fn step(&self, t: f64, x: &[f64]) -> Vec<f64> {
        let clock = std::time::Instant::now();
        let lay = self.team.layout();
        let (ne, nu, n) = (lay.error_len(), lay.input_len(), self.settings.nodes);
        let h = self.h();
        let mut nodes = self.nodes.borrow_mut();
        // Warm start: the previous solution at the new node times `t + k h`, states
        // interpolated along its intervals (in the error state), inputs held.
        if let Some(t0) = nodes.t0 {
            let shift = ((t - t0) / h).max(0.0);
            if shift > 0.0 {
                let (old_x, old_u) = (nodes.x.clone(), nodes.u.clone());
                let mut d = vec![0.0; ne];
                let mut delta = vec![0.0; ne];
                for k in 0..=n {
                    let pos = (k as f64 + shift).min(n as f64);
                    let j = (pos.floor() as usize).min(n);
                    let frac = pos - j as f64;
                    if j < n && frac > 0.0 {
                        lay.difference(&old_x[j + 1], &old_x[j], &mut d);
                        delta.iter_mut().zip(&d).for_each(|(a, b)| *a = frac * b);
                        lay.retract(&old_x[j], &delta, &mut nodes.x[k]);
                    } else {
                        nodes.x[k].copy_from_slice(&old_x[j]);
                    }
                    if k < n {
                        nodes.u[k].copy_from_slice(&old_u[j.min(n - 1)]);
                    }
                }
            }
        }
        nodes.t0 = Some(t);
        let t0 = nodes.t0.expect("set");
        let mut xr = vec![0.0; lay.state_len()];
        let mut ur = vec![0.0; nu];
        let mut time = StepTime::default();
        for _ in 0..self.settings.iterations {
            let lin_clock = std::time::Instant::now();
            let mut stages = Vec::with_capacity(n + 1);
            for k in 0..=n {
                let last = k == n;
                let mut st = OcpStage::new(ne, if last { 0 } else { nu });
                let tk = (t0 + k as f64 * h).min(self.reference.end());
                self.reference.state_input(tk, &mut xr, &mut ur);
                // The paper's weights are continuous-time: each interval carries `h` of
                // them, the tail the CARE's cost-to-go.
                let w = if last {
                    self.terminal.clone()
                } else {
                    &self.weights.q * faer::Scale(h)
                };
                (st.q, st.qv) = gauss_newton(lay, w, &nodes.x[k], &xr);
                if !last {
                    st.r = &self.weights.r * faer::Scale(h);
                    let du: Vec<f64> = nodes.u[k].iter().zip(&ur).map(|(a, b)| a - b).collect();
                    st.rv = (0..nu)
                        .map(|i| (0..nu).map(|j| st.r[(i, j)] * du[j]).sum())
                        .collect();
                    st.dynamics = Some(self.interval(&nodes.x[k], &nodes.u[k], &nodes.x[k + 1]));
                }
                // Rows: the inputs within [0, u_max], then (from node 1) the separations
                // and the tensions within the band.
                let rows = match self.band {
                    Some(band) if k > 0 => Some((band, self.tension_rows(&nodes.x[k]))),
                    _ => None,
                };
                let pairs = match self.settings.separation {
                    Some(d_min) if k > 0 => separation_rows(&self.team, &nodes.x[k])
                        .into_iter()
                        .map(|(i, j, dist, unit)| (i, j, d_min - dist, unit))
                        .collect(),
                    _ => Vec::new(),
                };
                let (nb, ns, nt) = (
                    if last { 0 } else { nu },
                    pairs.len(),
                    rows.as_ref().map_or(0, |r| r.1.0.len()),
                );
                st.cx = Mat::zeros(nb + ns + nt, ne);
                st.cu = Mat::zeros(nb + ns + nt, if last { 0 } else { nu });
                for i in 0..nb {
                    st.cu[(i, i)] = 1.0;
                    st.lower.push(-nodes.u[k][i]);
                    st.upper.push(self.u_max[i] - nodes.u[k][i]);
                }
                // Separation: (p_i - p_j) / |p_i - p_j| . (d_i - d_j) >= d_min - |p_i - p_j|.
                for (r, (i, j, gap, unit)) in pairs.iter().enumerate() {
                    for (a, v) in unit.iter().enumerate() {
                        st.cx[(nb + r, 12 * i + a)] = *v;
                        st.cx[(nb + r, 12 * j + a)] = -*v;
                    }
                    st.lower.push(*gap);
                    st.upper.push(f64::INFINITY);
                }
                if let Some((band, (t, g))) = &rows {
                    for (i, ti) in t.iter().enumerate() {
                        for j in 0..ne {
                            st.cx[(nb + ns + i, j)] = g[(i, j)];
                        }
                        st.lower.push(band[0] - ti);
                        st.upper.push(band[1] - ti);
                    }
                }
                stages.push(st);
            }
            let mut d0 = vec![0.0; ne];
            lay.difference(x, &nodes.x[0], &mut d0);
            time.linearize += lin_clock.elapsed().as_secs_f64();
            let qp_clock = std::time::Instant::now();
            let mut qp = OcpQp { x0: d0, stages };
            // With the band the first solve gets a budget of `band_iterations`.
            let first = match self.band {
                Some(_) => QpSettings {
                    max_iterations: self.settings.qp.max_iterations.min(self.settings.band_iterations),
                    ..self.settings.qp
                },
                None => self.settings.qp,
            };
            let mut sol = solve_ocp_in_place(&mut qp, &first);
            time.qp_iterations += sol.iterations;
            if self.band.is_some() && sol.status != QpStatus::Solved {
                // No point inside the band (or none found in the budget): again with the
                // input bounds (and separations) alone.
                let pairs = self.settings.separation.map_or(0, |_| {
                    let m = self.team.n();
                    m * (m - 1) / 2
                });
                for (k, st) in qp.stages.iter_mut().enumerate() {
                    let nb = if k == n { 0 } else { nu } + if k > 0 { pairs } else { 0 };
                    st.cx = st.cx.subrows(0, nb).to_owned();
                    st.cu = st.cu.subrows(0, nb).to_owned();
                    st.lower.truncate(nb);
                    st.upper.truncate(nb);
                }
                sol = solve_ocp_in_place(&mut qp, &self.settings.qp);
                time.qp_iterations += sol.iterations;
                nodes.relaxed += 1;
            }
            time.qp += qp_clock.elapsed().as_secs_f64();
            if sol.status == QpStatus::MaxIterations {
                nodes.unconverged += 1;
            }
            if sol.status != QpStatus::Solved && sol.status != QpStatus::MaxIterations {
                nodes.failures += 1;
                break;
            }
            time.sqp_iterations += 1;
            time.last_step = sol
                .x
                .iter()
                .chain(&sol.u)
                .flatten()
                .fold(0.0f64, |a, v| a.max(v.abs()));
            for k in 0..=n {
                let mut next = vec![0.0; lay.state_len()];
                lay.retract(&nodes.x[k], &sol.x[k], &mut next);
                nodes.x[k] = next;
                if k < n {
                    for (a, d) in nodes.u[k].iter_mut().zip(&sol.u[k]) {
                        *a += d;
                    }
                }
            }
            if time.last_step < self.settings.step_tol {
                break;
            }
        }
        let mut u0 = nodes.u[0].clone();
        for (u, m) in u0.iter_mut().zip(&self.u_max) {
            *u = u.clamp(0.0, *m);
        }
        time.total = clock.elapsed().as_secs_f64();
        nodes.times.push(time);
        u0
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

    /// Steps solved again without the tension band so far.
    pub fn relaxed_steps(&self) -> usize {
        self.nodes.borrow().relaxed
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
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Settings that break a rule are refused with the setting named.
    #[test]
    fn bad_settings_are_refused_by_name() {
        let team = Team::open("paper3").unwrap();
        let eq = crate::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
        let hold =
            crate::trajectory::SampledTrajectory::constant(team.layout(), &eq.state, &eq.input, 0.0, 1.0)
                .unwrap();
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
            let hold =
                crate::trajectory::SampledTrajectory::constant(lay, &eq.state, &eq.input, 0.0, 1.0).unwrap();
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
        let eq = crate::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
        let lay = team.layout();
        let hold =
            crate::trajectory::SampledTrajectory::constant(lay, &eq.state, &eq.input, 0.0, 1.0).unwrap();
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
        let (a, b, defect) = nmpc.interval(&x, &u, &eq.state);
        let phi = nmpc.rk4(&x, &u);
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
                let next = nmpc.rk4(&y, &uu);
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
