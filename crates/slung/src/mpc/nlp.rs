//! The NMPC's horizon problem as an [`Nlp`] for the general interior-point solver
//! ([`crate::opt::solve`]): the same multiple-shooting transcription the Gauss-Newton
//! iterations linearise (RK4 intervals on the taut-cable model, the tracking cost with
//! the CARE's tail, the inputs in `[0, u_max]`, the tension band and the separation at
//! nodes 1..N), in the perturbations `d_k` of fixed base nodes (`x_k = x̄_k ⊕ d_k`, so
//! the quaternions stay unit) and the inputs. It is the check that the real-time
//! machinery (Riccati QP, the error-state updates, the shift) converges to the problem's
//! own optimum, and a way to solve one horizon to convergence by another method.
//!
//! Variables `z = (d_0 .. d_N, u_0 .. u_{N-1})`, `d_0` fixed to the measurement;
//! constraints: the defects `Phi(x_k, u_k) ⊖ x_{k+1} = 0`, then per node from 1 the
//! tensions and the pairs' distances. First derivatives are exact (dual numbers, nine
//! directions per pass); the Hessian is the cost's Gauss-Newton one (`J^T W J` per node,
//! `R h` per input), without the constraints' curvature, which moves the iterates' path,
//! not the optimum the solver's own KKT test accepts.

use super::{Nmpc, jacobian, rk4, taut_tensions};
use crate::dynamics::Layout;
use crate::model::Team;
use crate::opt::{INF, Nlp};
use faer::Mat;

/// The horizon problem of an [`Nmpc`] at one time and measurement (see the module
/// documentation). Built by [`Nmpc::horizon_nlp`].
pub struct HorizonNlp {
    team: Team,
    lay: Layout,
    nodes: usize,
    h: f64,
    max_step: f64,
    /// The base nodes `x̄_k`.
    base: Vec<Vec<f64>>,
    /// The measurement's perturbation of node 0.
    d0: Vec<f64>,
    /// The reference at the node times.
    xr: Vec<Vec<f64>>,
    ur: Vec<Vec<f64>>,
    /// Stage weights (`Q h`, the CARE's `S` at the last node) and `R h`.
    wq: Vec<Mat<f64>>,
    wr: Mat<f64>,
    u_max: Vec<f64>,
    band: Option<[f64; 2]>,
    separation: Option<f64>,
    /// The start's inputs (the controller's nodes).
    u_start: Vec<Vec<f64>>,
}

impl Nmpc {
    /// The horizon problem at `t` from the measured `x`, about the controller's current
    /// nodes (not shifted) and the reference at `t + k h`: the program one
    /// [`Nmpc::step`] with many iterations converges to.
    pub fn horizon_nlp(&self, t: f64, x: &[f64]) -> HorizonNlp {
        let lay = self.team.layout();
        let nodes = self.nodes.borrow();
        let n = self.settings.nodes;
        let h = self.h();
        let (mut xr, mut ur) = (Vec::new(), Vec::new());
        for k in 0..=n {
            let (mut xk, mut uk) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
            let tk = (t + k as f64 * h).min(self.reference.end());
            self.reference.state_input(tk, &mut xk, &mut uk);
            xr.push(xk);
            ur.push(uk);
        }
        let mut d0 = vec![0.0; lay.error_len()];
        lay.difference(x, &nodes.x[0], &mut d0);
        let wq = (0..=n)
            .map(|k| {
                if k == n {
                    self.terminal.clone()
                } else {
                    &self.weights.q * faer::Scale(h)
                }
            })
            .collect();
        HorizonNlp {
            team: self.team.clone(),
            lay,
            nodes: n,
            h,
            max_step: self.settings.max_step,
            base: nodes.x.clone(),
            d0,
            xr,
            ur,
            wq,
            wr: &self.weights.r * faer::Scale(h),
            u_max: self.u_max.clone(),
            band: self.band,
            separation: self.settings.separation,
            u_start: nodes.u.clone(),
        }
    }
}

impl HorizonNlp {
    fn ne(&self) -> usize {
        self.lay.error_len()
    }
    fn nu(&self) -> usize {
        self.lay.input_len()
    }
    /// Where `u_k` starts in `z`.
    fn u_at(&self, k: usize) -> usize {
        (self.nodes + 1) * self.ne() + k * self.nu()
    }
    /// Tension rows per node (0 without the band).
    fn nt(&self) -> usize {
        if self.band.is_some() { self.team.n() } else { 0 }
    }
    /// Separation rows per node (0 without a separation).
    fn np(&self) -> usize {
        let n = self.team.n();
        if self.separation.is_some() {
            n * (n - 1) / 2
        } else {
            0
        }
    }
    /// Rows per node from 1 on beyond the defects: tensions, then separations.
    fn nx_rows(&self) -> usize {
        self.nt() + self.np()
    }

    /// The start: the controller's nodes (`d = 0` but `d_0`, the measurement) and inputs.
    pub fn start(&self) -> Vec<f64> {
        let mut z = vec![0.0; self.num_variables()];
        z[..self.ne()].copy_from_slice(&self.d0);
        for k in 0..self.nodes {
            let at = self.u_at(k);
            z[at..at + self.nu()].copy_from_slice(&self.u_start[k]);
        }
        z
    }

    /// The states `x̄_k ⊕ d_k` and the inputs of `z`.
    pub fn trajectory(&self, z: &[f64]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let ne = self.ne();
        let states = (0..=self.nodes)
            .map(|k| {
                let mut x = vec![0.0; self.lay.state_len()];
                self.lay.retract(&self.base[k], &z[k * ne..(k + 1) * ne], &mut x);
                x
            })
            .collect();
        let inputs = (0..self.nodes)
            .map(|k| z[self.u_at(k)..self.u_at(k) + self.nu()].to_vec())
            .collect();
        (states, inputs)
    }

    /// The cost's error at node `k` for the perturbation `d`.
    fn error<T: crate::math::Scalar>(&self, k: usize, d: &[T]) -> Vec<T> {
        let mut x = vec![T::from(0.0); self.lay.state_len()];
        self.lay.retract(&self.base[k], d, &mut x);
        let xr: Vec<T> = self.xr[k].iter().map(|v| T::from(*v)).collect();
        let mut e = vec![T::from(0.0); self.ne()];
        self.lay.difference(&x, &xr, &mut e);
        e
    }

    /// Node `k`'s error and its Jacobian in `d_k` (`ne x ne`).
    fn error_jacobian(&self, k: usize, z: &[f64]) -> (Vec<f64>, Mat<f64>) {
        let ne = self.ne();
        jacobian(&z[k * ne..(k + 1) * ne], |d| self.error(k, d))
    }

    /// The defect of interval `k`: `Phi(x̄_k ⊕ d_k, u_k) ⊖ (x̄_{k+1} ⊕ d_{k+1})`.
    fn defect<T: crate::math::Scalar>(&self, k: usize, dk: &[T], uk: &[T], dn: &[T]) -> Vec<T> {
        let zero = T::from(0.0);
        let (mut x, mut next) = (vec![zero; self.lay.state_len()], vec![zero; self.lay.state_len()]);
        self.lay.retract(&self.base[k], dk, &mut x);
        self.lay.retract(&self.base[k + 1], dn, &mut next);
        let phi = rk4(&self.team, self.h, self.max_step, &[], &x, uk);
        let mut out = vec![zero; self.ne()];
        self.lay.difference(&phi, &next, &mut out);
        out
    }

    /// Node `k`'s rows beyond the defects: the tensions on the taut branch (with the
    /// band), then every pair's distance (with a separation).
    fn node_rows<T: crate::math::Scalar>(&self, k: usize, d: &[T]) -> Vec<T> {
        let mut x = vec![T::from(0.0); self.lay.state_len()];
        self.lay.retract(&self.base[k], d, &mut x);
        let mut rows = if self.band.is_some() {
            taut_tensions(&self.team, &x)
        } else {
            Vec::new()
        };
        if self.separation.is_some() {
            let n = self.team.n();
            for i in 0..n {
                for j in i + 1..n {
                    let (pi, pj) = (self.lay.quad_position(i).start, self.lay.quad_position(j).start);
                    let d: [T; 3] = std::array::from_fn(|a| x[pi + a] - x[pj + a]);
                    rows.push((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
                }
            }
        }
        rows
    }
}

impl Nlp for HorizonNlp {
    fn num_variables(&self) -> usize {
        (self.nodes + 1) * self.ne() + self.nodes * self.nu()
    }
    fn num_constraints(&self) -> usize {
        self.nodes * (self.ne() + self.nx_rows())
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(-INF);
        upper.fill(INF);
        let ne = self.ne();
        lower[..ne].copy_from_slice(&self.d0);
        upper[..ne].copy_from_slice(&self.d0);
        for k in 0..self.nodes {
            for (i, m) in self.u_max.iter().enumerate() {
                lower[self.u_at(k) + i] = 0.0;
                upper[self.u_at(k) + i] = *m;
            }
        }
    }
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(0.0);
        upper.fill(0.0);
        let (nt, m) = (self.nt(), self.nx_rows());
        for k in 0..self.nodes {
            let at = self.nodes * self.ne() + k * m;
            if let Some([lo, hi]) = self.band {
                lower[at..at + nt].fill(lo);
                upper[at..at + nt].fill(if hi.is_finite() { hi } else { INF });
            }
            if let Some(d_min) = self.separation {
                lower[at + nt..at + m].fill(d_min);
                upper[at + nt..at + m].fill(INF);
            }
        }
    }
    fn objective(&self, z: &[f64]) -> f64 {
        let mut f = 0.0;
        for k in 0..=self.nodes {
            let e = self.error(k, &z[k * self.ne()..(k + 1) * self.ne()]);
            f += 0.5 * quadratic(&self.wq[k], &e);
            if k < self.nodes {
                let du: Vec<f64> = z[self.u_at(k)..self.u_at(k) + self.nu()]
                    .iter()
                    .zip(&self.ur[k])
                    .map(|(a, b)| a - b)
                    .collect();
                f += 0.5 * quadratic(&self.wr, &du);
            }
        }
        f
    }
    fn gradient(&self, z: &[f64], grad: &mut [f64]) {
        let ne = self.ne();
        for k in 0..=self.nodes {
            let (e, j) = self.error_jacobian(k, z);
            let we = mat_vec(&self.wq[k], &e);
            for c in 0..ne {
                grad[k * ne + c] = (0..ne).map(|r| j[(r, c)] * we[r]).sum();
            }
            if k < self.nodes {
                let at = self.u_at(k);
                let du: Vec<f64> = z[at..at + self.nu()]
                    .iter()
                    .zip(&self.ur[k])
                    .map(|(a, b)| a - b)
                    .collect();
                grad[at..at + self.nu()].copy_from_slice(&mat_vec(&self.wr, &du));
            }
        }
    }
    fn constraints(&self, z: &[f64], c: &mut [f64]) {
        let (ne, nu, nt) = (self.ne(), self.nu(), self.nx_rows());
        for k in 0..self.nodes {
            let d = self.defect(
                k,
                &z[k * ne..(k + 1) * ne],
                &z[self.u_at(k)..self.u_at(k) + nu],
                &z[(k + 1) * ne..(k + 2) * ne],
            );
            c[k * ne..(k + 1) * ne].copy_from_slice(&d);
            if nt > 0 {
                let t = self.node_rows(k + 1, &z[(k + 1) * ne..(k + 2) * ne]);
                let at = self.nodes * ne + k * nt;
                c[at..at + nt].copy_from_slice(&t);
            }
        }
    }
    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        let (ne, nu, nt) = (self.ne(), self.nu(), self.nx_rows());
        let mut s = Vec::new();
        for k in 0..self.nodes {
            let cols: Vec<usize> = (k * ne..(k + 1) * ne)
                .chain(self.u_at(k)..self.u_at(k) + nu)
                .chain((k + 1) * ne..(k + 2) * ne)
                .collect();
            for r in 0..ne {
                s.extend(cols.iter().map(|c| (k * ne + r, *c)));
            }
        }
        for k in 0..self.nodes {
            for r in 0..nt {
                let row = self.nodes * ne + k * nt + r;
                s.extend(((k + 1) * ne..(k + 2) * ne).map(|c| (row, c)));
            }
        }
        s
    }
    fn jacobian_values(&self, z: &[f64], values: &mut [f64]) {
        let (ne, nu, nt) = (self.ne(), self.nu(), self.nx_rows());
        let width = 2 * ne + nu;
        let mut v = 0;
        for k in 0..self.nodes {
            // The interval's variables (d_k, u_k, d_{k+1}) in one vector, its columns in
            // passes of LANES directions.
            let w: Vec<f64> = z[k * ne..(k + 1) * ne]
                .iter()
                .chain(&z[self.u_at(k)..self.u_at(k) + nu])
                .chain(&z[(k + 1) * ne..(k + 2) * ne])
                .copied()
                .collect();
            let (_, block) = jacobian(&w, |w| self.defect(k, &w[..ne], &w[ne..ne + nu], &w[ne + nu..]));
            for r in 0..ne {
                for c in 0..width {
                    values[v] = block[(r, c)];
                    v += 1;
                }
            }
        }
        for k in 0..self.nodes {
            if nt == 0 {
                break;
            }
            let (_, g) = jacobian(&z[(k + 1) * ne..(k + 2) * ne], |d| self.node_rows(k + 1, d));
            for r in 0..nt {
                for c in 0..ne {
                    values[v] = g[(r, c)];
                    v += 1;
                }
            }
        }
    }
    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        let (ne, nu) = (self.ne(), self.nu());
        let mut s = Vec::new();
        for k in 0..=self.nodes {
            for r in 0..ne {
                s.extend((0..=r).map(|c| (k * ne + r, k * ne + c)));
            }
        }
        for k in 0..self.nodes {
            for r in 0..nu {
                s.extend((0..=r).map(|c| (self.u_at(k) + r, self.u_at(k) + c)));
            }
        }
        s
    }
    fn hessian_values(&self, z: &[f64], sigma: f64, _lambda: &[f64], values: &mut [f64]) {
        let (ne, nu) = (self.ne(), self.nu());
        let mut v = 0;
        for k in 0..=self.nodes {
            let (_, j) = self.error_jacobian(k, z);
            let jtwj = j.transpose() * &self.wq[k] * &j;
            for r in 0..ne {
                for c in 0..=r {
                    values[v] = sigma * jtwj[(r, c)];
                    v += 1;
                }
            }
        }
        for _ in 0..self.nodes {
            for r in 0..nu {
                for c in 0..=r {
                    values[v] = sigma * self.wr[(r, c)];
                    v += 1;
                }
            }
        }
    }
}

/// `M v`.
fn mat_vec(m: &Mat<f64>, v: &[f64]) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)] * v[j]).sum())
        .collect()
}

/// `v^T M v`.
fn quadratic(m: &Mat<f64>, v: &[f64]) -> f64 {
    mat_vec(m, v).iter().zip(v).map(|(a, b)| a * b).sum()
}
