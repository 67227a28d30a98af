//! One control step: the shift of the nodes, the linearisation of every interval, the
//! Gauss-Newton QP with its bound, tension and separation rows, and the update.

use super::{Lanes, Nmpc, StepTime, gauss_newton, jacobian, rk4, separation_rows, taut_tensions};
use crate::math::Scalar;
use crate::opt::ocp::{OcpQp, OcpStage, QpSettings, QpStatus, solve_ocp_in_place};
use faer::Mat;

impl Nmpc {
    /// The interval (s).
    pub(super) fn h(&self) -> f64 {
        self.settings.horizon / self.settings.nodes as f64
    }

    /// RK4 over one interval from `x` with `u` held, the accelerations `disturbance`
    /// added (see [`rk4`]).
    pub(super) fn rk4<T: Scalar>(&self, disturbance: &[f64], x: &[T], u: &[T]) -> Vec<T> {
        rk4(&self.team, self.h(), self.settings.max_step, disturbance, x, u)
    }

    /// `A`, `B` and the defect of interval `k` about nodes `x`, `u` (and `x_next`): the
    /// columns of `[A B]` in passes of [`LANES`] directions at once.
    pub(super) fn interval(
        &self,
        disturbance: &[f64],
        x: &[f64],
        u: &[f64],
        x_next: &[f64],
    ) -> (Mat<f64>, Mat<f64>, Vec<f64>) {
        let lay = self.team.layout();
        let (ne, nu) = (lay.error_len(), lay.input_len());
        let mut y = vec![Lanes::from(0.0); lay.state_len()];
        let mut out = vec![Lanes::from(0.0); ne];
        // Phi itself: every pass's value, the f64 map's to the bit (taken from the first).
        let mut phi: Option<(Vec<f64>, Vec<Lanes>)> = None;
        let w: Vec<f64> = std::iter::repeat_n(0.0, ne).chain(u.iter().copied()).collect();
        let (_, ab) = jacobian(&w, |w| {
            lay.retract(x, &w[..ne], &mut y);
            let next = self.rk4(disturbance, &y, &w[ne..]);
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
    pub(super) fn tension_rows(&self, x: &[f64]) -> (Vec<f64>, Mat<f64>) {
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
        let (predicted, shift) = self.predict(&mut nodes, t, x);
        let x = &predicted[..];
        let disturbance = nodes.memory.model.disturbance().to_vec();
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
        // A cable slack at the measurement leaves the band no point inside it at the
        // first nodes, and so does one slack at the last measurement (the cable has
        // just snapped taut, its tension far outside the band): solved without it at
        // once, not after a failed first solve.
        let slack_now = self.team.tensions(x).iter().any(|t| *t <= 0.0);
        let slack = self.band.is_some() && (slack_now || nodes.was_slack);
        nodes.was_slack = slack_now;
        for _ in 0..self.settings.iterations {
            let lin_clock = std::time::Instant::now();
            let mut stages = Vec::with_capacity(n + 1);
            // Per stage, the rows kept when the band is dropped (all but the tensions).
            let mut keep = Vec::with_capacity(n + 1);
            for k in 0..=n {
                let last = k == n;
                let mut st = OcpStage::new(ne, if last { 0 } else { nu });
                let tk = (t0 + k as f64 * h).min(self.reference.end());
                self.reference.state_input(tk, &mut xr, &mut ur);
                if shift != [0.0; 3] {
                    for p in (0..self.team.n())
                        .map(|i| lay.quad_position(i))
                        .chain([lay.load_position()])
                    {
                        for (j, v) in xr[p].iter_mut().enumerate() {
                            *v += shift[j];
                        }
                    }
                }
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
                    st.dynamics =
                        Some(self.interval(&disturbance, &nodes.x[k], &nodes.u[k], &nodes.x[k + 1]));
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
                // Obstacles near the node: each clearance's gradient in the error state.
                let near = match &self.settings.clearance {
                    Some(c) if k > 0 => crate::world::near_obstacles(
                        &self.team,
                        &c.environment,
                        &nodes.x[k],
                        c.margin + c.reach,
                    )
                    .into_iter()
                    .map(|cl| (c.margin - cl.value, cl.gradient(&self.team, &nodes.x[k])))
                    .collect(),
                    _ => Vec::new(),
                };
                let (nb, ns, nc, nt) = (
                    if last { 0 } else { nu },
                    pairs.len(),
                    near.len(),
                    rows.as_ref().map_or(0, |r| r.1.0.len()),
                );
                keep.push(nb + ns + nc);
                st.cx = Mat::zeros(nb + ns + nc + nt, ne);
                st.cu = Mat::zeros(nb + ns + nc + nt, if last { 0 } else { nu });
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
                // Clearance: g . d >= margin - value, g mapped from the configuration
                // (quadrotor positions, the load's position and attitude) to the error
                // state (whose attitude parts are body-frame, as the gradient's).
                let load = lay.load_error().start;
                for (r, (gap, g)) in near.iter().enumerate() {
                    let row = nb + ns + r;
                    for i in 0..self.team.n() {
                        for a in 0..3 {
                            st.cx[(row, lay.quad_error(i).start + a)] = g[3 * i + a];
                        }
                    }
                    for a in 0..g.len() - 3 * self.team.n() {
                        st.cx[(row, load + a)] = g[3 * self.team.n() + a];
                    }
                    st.lower.push(*gap);
                    st.upper.push(f64::INFINITY);
                }
                if let Some((band, (t, g))) = &rows {
                    for (i, ti) in t.iter().enumerate() {
                        for j in 0..ne {
                            st.cx[(nb + ns + nc + i, j)] = g[(i, j)];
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
            let drop_band = |qp: &mut OcpQp| {
                for (st, &nb) in qp.stages.iter_mut().zip(&keep) {
                    st.cx = st.cx.subrows(0, nb).to_owned();
                    st.cu = st.cu.subrows(0, nb).to_owned();
                    st.lower.truncate(nb);
                    st.upper.truncate(nb);
                }
            };
            let mut sol = if slack {
                drop_band(&mut qp);
                nodes.relaxed += 1;
                solve_ocp_in_place(&mut qp, &self.settings.qp)
            } else {
                // With the band the first solve gets a budget of `band_iterations`.
                let first = match self.band {
                    Some(_) => QpSettings {
                        max_iterations: self.settings.qp.max_iterations.min(self.settings.band_iterations),
                        ..self.settings.qp
                    },
                    None => self.settings.qp,
                };
                solve_ocp_in_place(&mut qp, &first)
            };
            time.qp_iterations += sol.iterations;
            // A budget's last iterate inside every row is applied, as a real-time
            // iteration's is; one still outside the band is not.
            let inside = matches!(sol.status, QpStatus::Solved | QpStatus::MaxIterations);
            if self.band.is_some() && !slack && !inside {
                // No point inside the band (or none found in the budget): again with the
                // input bounds (and separations and clearances) alone.
                drop_band(&mut qp);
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
        nodes.memory.model.sent(t, &u0);
        time.total = clock.elapsed().as_secs_f64();
        nodes.times.push(time);
        u0
    }
}
