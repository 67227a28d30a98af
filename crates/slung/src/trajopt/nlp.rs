//! The Hermite–Simpson transcription as an [`Nlp`]: variables, constraints, and exact
//! sparse derivatives assembled from per-quadrotor dual-number blocks of the simulator's
//! own equations ([`Team::quad_rhs`]).
//!
//! Variables: every knot `k` holds `z_k = (x_k, u_k)`; every interval `j` holds its
//! midpoint `(x_c, u_c)` and its length `h_j`. Constraints per interval (separated form):
//!
//! ```text
//! x_c - (x_k + x_k1)/2 - h/8 (f_k - f_k1) = 0          (Hermite midpoint)
//! x_k1 - x_k - h/6 (f_k + 4 f_c + f_k1) = 0            (Simpson defect)
//! u_c - (u_k + u_k1)/2 = 0                             (first-order hold)
//! ```
//!
//! plus `|q_i|^2 = 1` at interior knots, the end states (and inputs), the total time,
//! and optionally `|x_i - x_L|^2 >= (L_i + delta)^2` and `|x_i - x_j|^2 >= d^2` at every
//! knot and midpoint. Each point's `f` enters the Lagrangian as `h nu^T f(z)`, so the
//! Hessian is `h grad^2(nu^T f)` on each point's block plus `J^T nu` in the `h` row.

use super::DircolSettings;
use crate::dynamics::QUAD_STATE;
use crate::math::Scalar;
use crate::model::Team;
use crate::opt::{INF, Nlp};
use crate::world::Solid;
use crate::world::distance;
use num_dual::Dual64;
use std::collections::HashMap;

mod planes;

/// Variables of one group's block of `f`, at most: a quadrotor's state (13), inputs (4)
/// and the load's state (6 for a point, 13 for a rigid body). A rigid load's own group
/// (its quaternion and rate, 7) uses the first entries.
const GV: usize = 30;
/// Outputs of one group, at most: a quadrotor's 13 derivatives, its cable's force on the
/// load over `m_L` (3) and, for a rigid load, its torque through `J_L^-1` (3).
const GO: usize = 19;

/// Every pair `(i, l)`, `i < l`, of quadrotors, in the order of the spacing rows.
fn quad_pairs(n: usize) -> Vec<(usize, usize)> {
    (0..n).flat_map(|i| (i + 1..n).map(move |l| (i, l))).collect()
}

/// The collocation program.
pub(crate) struct Transcription {
    pub(crate) team: Team,
    /// Knots.
    pub(crate) knots: usize,
    /// State and input lengths.
    pub(crate) d: usize,
    pub(crate) m: usize,
    /// Cables forced taut in `f` (smooth law) when the tautness constraint is on.
    taut_model: Option<Vec<bool>>,
    start: Vec<f64>,
    goal: Vec<f64>,
    start_input: Vec<f64>,
    goal_input: Vec<f64>,
    hover: Vec<f64>,
    settings: DircolSettings,
    /// Per group: the pairs `(a, b)`, `a <= b`, of group variables whose second
    /// derivative is not identically zero.
    pairs: Vec<Vec<(usize, usize)>>,
    /// Columns of each row of `f`'s Jacobian (point-local).
    pattern: Vec<Vec<usize>>,
    jac: Vec<(usize, usize)>,
    hess: Vec<(usize, usize)>,
    hess_index: HashMap<(usize, usize), usize>,
    rows: Rows,
    /// The solids of the clearance rows and the sign of each (built once).
    solids: Vec<(Solid, f64)>,
    /// The rows of a rigid load's box at each point (built once; see `planes`).
    boxes: Vec<planes::BoxRow>,
}

/// Where each family of constraints starts.
#[derive(Clone, Copy, Debug, Default)]
struct Rows {
    boundary: usize,
    duration: usize,
    taut: usize,
    spacing: usize,
    obstacles: usize,
    cables: usize,
    boxes: usize,
    total: usize,
}

impl Transcription {
    pub(crate) fn new(
        team: &Team,
        start: (&[f64], &[f64]),
        goal: (&[f64], &[f64]),
        settings: &DircolSettings,
    ) -> Self {
        let lay = team.layout();
        let (d, m, n, knots) = (lay.state_len(), lay.input_len(), team.n(), settings.knots);
        let mut t = Self {
            team: team.clone(),
            knots,
            d,
            m,
            taut_model: settings.taut_margin.map(|_| vec![true; n]),
            start: start.0.to_vec(),
            goal: goal.0.to_vec(),
            start_input: start.1.to_vec(),
            goal_input: goal.1.to_vec(),
            hover: goal.1.to_vec(),
            settings: settings.clone(),
            pairs: Vec::new(),
            pattern: Vec::new(),
            jac: Vec::new(),
            hess: Vec::new(),
            hess_index: HashMap::new(),
            rows: Rows::default(),
            solids: Vec::new(),
            boxes: Vec::new(),
        };
        let intervals = knots - 1;
        let mut r = intervals * (2 * d + m);
        t.rows.boundary = r;
        r += 2 * d - t.quaternions() + if settings.fix_end_inputs { 2 * m } else { 0 };
        t.rows.duration = r;
        if settings.duration_row() {
            r += 1;
        }
        t.rows.taut = r;
        if settings.taut_margin.is_some() {
            r += t.points() * n;
        }
        t.rows.spacing = r;
        if settings.min_spacing.is_some() {
            r += t.points() * n * (n - 1) / 2;
        }
        t.rows.obstacles = r;
        t.solids = t.clear_solids();
        r += t.points() * t.clear_bodies() * t.solids.len();
        t.rows.cables = r;
        r += t.points() * t.clear_cables() * t.obstacle_count();
        t.rows.boxes = r;
        t.boxes = t.box_rows();
        r += t.points() * t.boxes.len();
        t.rows.total = r;
        t.pairs = (0..t.groups()).map(|i| t.active_pairs(i)).collect();
        t.pattern = t.f_pattern();
        t.build_structures();
        t
    }

    /// The bodies with signed-distance rows: every quadrotor, and a point load (a rigid
    /// load's box has separating planes, `planes`; every cable has rows of its own).
    fn clear_bodies(&self) -> usize {
        if self.settings.clearance.is_none() {
            return 0;
        }
        self.team.n() + usize::from(!self.rigid())
    }

    /// The solids the clearance rows are taken against, with the sign of each (the
    /// bounds are kept from inside: minus the signed distance of their box).
    fn clear_solids(&self) -> Vec<(Solid, f64)> {
        let Some(c) = &self.settings.clearance else {
            return Vec::new();
        };
        let mut out: Vec<(Solid, f64)> = c.environment.solids().iter().map(|s| (*s, 1.0)).collect();
        if let Some(b) = c.environment.bounds() {
            let center = std::array::from_fn(|k| 0.5 * (b.min[k] + b.max[k]));
            let size = std::array::from_fn(|k| b.max[k] - b.min[k]);
            out.push((Solid::cuboid(center, size, 0.0), -1.0));
        }
        out
    }

    /// The row of clearance body `b` against solid `k` at point `pt`.
    fn obstacle_row(&self, pt: usize, b: usize, k: usize) -> usize {
        self.rows.obstacles + (pt * self.clear_bodies() + b) * self.solids.len() + k
    }

    /// The cables with clearance rows against the obstacles: every cable. A cable's ends
    /// are its quadrotor, whose own rows keep it inside the bounds, and the load (or a
    /// rigid load's attachment point, which turns with its attitude).
    fn clear_cables(&self) -> usize {
        if self.settings.clearance.is_none() {
            return 0;
        }
        self.team.n()
    }

    /// Point-local variables cable `i`'s ends move with: its quadrotor's position and the
    /// load's (and a rigid load's quaternion).
    fn cable_vars(&self, i: usize) -> Vec<usize> {
        if self.rigid() {
            return self.taut_vars(i).to_vec();
        }
        let ls = QUAD_STATE * self.team.n();
        (0..3)
            .map(|c| QUAD_STATE * i + c)
            .chain((0..3).map(|c| ls + c))
            .collect()
    }

    /// A rigid load's attachment point `i`, `x_L + R(q_L) r_i`, at `taut_vars(i)`'s values.
    fn attachment<T: Scalar>(&self, i: usize, v: &[T; 10]) -> [T; 3] {
        let body = self.team.rigid_body().expect("rigid");
        let r = crate::math::quat_to_matrix([v[6], v[7], v[8], v[9]]);
        crate::math::add(
            [v[3], v[4], v[5]],
            crate::dynamics::mat_vec(&r, body.attachments[i].map(T::from)),
        )
    }

    /// The row of cable `i` against obstacle `k` at point `pt`.
    fn cable_row(&self, pt: usize, i: usize, k: usize) -> usize {
        self.rows.cables + (pt * self.clear_cables() + i) * self.obstacle_count() + k
    }

    /// Cable `i`'s ends at the point whose variables start at `base`: its quadrotor's
    /// position and the load's (a rigid load's attachment point).
    fn cable_ends(&self, x: &[f64], base: usize, i: usize) -> ([f64; 3], [f64; 3]) {
        let n = self.team.n();
        let at = |o: usize| [x[base + o], x[base + o + 1], x[base + o + 2]];
        if self.rigid() {
            return (
                at(QUAD_STATE * i),
                self.attachment(i, &self.taut_values(x, base, i)),
            );
        }
        (at(QUAD_STATE * i), at(QUAD_STATE * n))
    }

    /// The derivatives of a rigid load's attachment point `i` in its quaternion: `J[k][j]
    /// = d b_k / d q_j` and the second derivatives `d^2 b_k / d q_j d q_l` (constant: the
    /// rotation is quadratic in `q`), at the point starting at `base`.
    fn attachment_derivatives(
        &self,
        x: &[f64],
        base: usize,
        i: usize,
    ) -> ([[f64; 4]; 3], [[[f64; 4]; 4]; 3]) {
        let v = self.taut_values(x, base, i);
        let mut jac = [[0.0; 4]; 3];
        let mut hess = [[[0.0; 4]; 4]; 3];
        for (j, l) in (0..4).flat_map(|j| (0..=j).map(move |l| (j, l))) {
            if l == 0 {
                let b = self.attachment(i, &crate::math::dual_seeded(&v, 6 + j));
                for (row, bk) in jac.iter_mut().zip(b) {
                    row[j] = bk.eps;
                }
            }
            let b = self.attachment(i, &crate::math::hyper_dual_seeded(&v, 6 + j, 6 + l));
            for (h, bk) in hess.iter_mut().zip(b) {
                h[j][l] = bk.eps1eps2;
                h[l][j] = bk.eps1eps2;
            }
        }
        (jac, hess)
    }

    /// The obstacles (without the bounds).
    fn obstacle_count(&self) -> usize {
        self.settings
            .clearance
            .as_ref()
            .map_or(0, |c| c.environment.solids().len())
    }

    /// Body `b` of the clearance rows: the first of its position's three variables
    /// (point-local) and its radius.
    fn clear_body(&self, b: usize) -> (usize, f64) {
        let n = self.team.n();
        if b < n {
            (QUAD_STATE * b, self.team.quads()[b].collision_radius)
        } else {
            (QUAD_STATE * n, self.team.load().collision_radius)
        }
    }

    /// Whether the load is a rigid body.
    fn rigid(&self) -> bool {
        self.team.rigid_body().is_some()
    }
    /// Groups of `f`: one per quadrotor, and the rigid load's own.
    fn groups(&self) -> usize {
        self.team.n() + usize::from(self.rigid())
    }
    /// Quaternions in the state (each fixed at the goal by 3 rows, not 4).
    fn quaternions(&self) -> usize {
        self.team.n() + usize::from(self.rigid())
    }
    /// Variables of group `i`.
    fn group_len(&self, i: usize) -> usize {
        if i < self.team.n() {
            17 + self.team.layout().load_state_len()
        } else {
            7
        }
    }
    /// Outputs of group `i`.
    fn group_outputs(&self, i: usize) -> usize {
        match (i < self.team.n(), self.rigid()) {
            (true, false) => 16,
            (true, true) => 19,
            (false, _) => 7,
        }
    }
    /// The state row (of `f`) of group `i`'s output `r`.
    fn out_row(&self, i: usize, r: usize) -> usize {
        let n = self.team.n();
        let ls = QUAD_STATE * n;
        let vr = self.team.layout().load_velocity().start;
        if i < n {
            match r {
                0..13 => QUAD_STATE * i + r,
                13..16 => vr + (r - 13),
                _ => ls + 10 + (r - 16),
            }
        } else if r < 4 {
            ls + 3 + r
        } else {
            ls + 10 + (r - 4)
        }
    }
    /// Knots plus midpoints.
    fn points(&self) -> usize {
        2 * self.knots - 1
    }
    /// Variables per point.
    fn p(&self) -> usize {
        self.d + self.m
    }
    /// First variable of knot `k`.
    pub(crate) fn knot(&self, k: usize) -> usize {
        k * self.p()
    }
    /// First variable of interval `j`'s midpoint.
    pub(crate) fn mid(&self, j: usize) -> usize {
        self.knots * self.p() + j * (self.p() + 1)
    }
    /// Interval `j`'s length variable.
    pub(crate) fn h(&self, j: usize) -> usize {
        self.mid(j) + self.p()
    }
    /// First variable of point `p` (knots `0..N`, then midpoints).
    fn point_base(&self, p: usize) -> usize {
        if p < self.knots {
            self.knot(p)
        } else {
            self.mid(p - self.knots)
        }
    }
    /// Point-local index of group `i`'s variable `k`.
    fn gidx(&self, i: usize, k: usize) -> usize {
        let n = self.team.n();
        if i == n {
            // The rigid load's own group: quaternion, then rate.
            return QUAD_STATE * n + if k < 4 { 3 + k } else { 10 + (k - 4) };
        }
        match k {
            0..13 => QUAD_STATE * i + k,
            13..17 => self.d + 4 * i + (k - 13),
            _ => QUAD_STATE * n + (k - 17),
        }
    }

    /// Group `i`'s block of `f` at group variables `w`: quadrotor `i`'s 13 derivatives,
    /// its cable force on the load (over `m_L`) and for a rigid load the torque of that
    /// force (through `J_L^-1`); the rigid load's own group (`i = n`): `dq/dt` and the
    /// gyroscopic term `-J_L^-1 (w x J_L w)`. Summed over groups (plus gravity and
    /// `dx_L/dt = v_L`), exactly [`Team::f_modes`].
    fn group<T: Scalar>(&self, i: usize, w: &[T; GV], out: &mut [T; GO]) {
        use crate::dynamics::{mat_t_vec, mat_vec, quat_rate};
        use crate::math::{add, cross, quat_to_matrix};
        let n = self.team.n();
        let inv_j = self.team.load_inverse_inertia;
        if i == n {
            let body = self.team.rigid_body().expect("rigid group");
            let q = [w[0], w[1], w[2], w[3]];
            let rate = [w[4], w[5], w[6]];
            let dq = quat_rate(q, rate);
            out[..4].copy_from_slice(&dq);
            let j = body.inertia;
            let gyro = cross(rate, [rate[0] * j[0], rate[1] * j[1], rate[2] * j[2]]);
            for k in 0..3 {
                out[4 + k] = -gyro[k] * inv_j[k];
            }
            return;
        }
        let s: &[T; 13] = w[..13].try_into().expect("13");
        let u: &[T; 4] = w[13..17].try_into().expect("4");
        let taut = self.taut_model.as_ref().map(|m| m[i]);
        let mut dq = [T::from(0.0); 13];
        let xl = [w[17], w[18], w[19]];
        let force = match self.team.rigid_body() {
            None => {
                let vl = [w[20], w[21], w[22]];
                self.team.quad_rhs(i, s, u, xl, vl, taut, &mut dq)
            }
            Some(body) => {
                let q = [w[20], w[21], w[22], w[23]];
                let vl = [w[24], w[25], w[26]];
                let rate = [w[27], w[28], w[29]];
                let r = quat_to_matrix(q);
                let ri = body.attachments[i].map(T::from);
                let anchor = add(xl, mat_vec(&r, ri));
                let anchor_v = add(vl, mat_vec(&r, cross(rate, ri)));
                let force = self.team.quad_rhs(i, s, u, anchor, anchor_v, taut, &mut dq);
                let torque = cross(ri, mat_t_vec(&r, force));
                for k in 0..3 {
                    out[16 + k] = torque[k] * inv_j[k];
                }
                force
            }
        };
        let inv_ml = 1.0 / self.team.load().mass;
        out[..13].copy_from_slice(&dq);
        for k in 0..3 {
            out[13 + k] = force[k] * inv_ml;
        }
    }

    /// Group `i`'s variables at point `z`.
    fn group_vars(&self, i: usize, z: &[f64]) -> [f64; GV] {
        let len = self.group_len(i);
        std::array::from_fn(|k| if k < len { z[self.gidx(i, k)] } else { 0.0 })
    }

    /// `phi_i(w) = nu_quad . d_i + nu_vl . F_i / m_L`, the group's share of `nu^T f`.
    fn phi<T: Scalar>(&self, i: usize, w: &[T; GV], nu: &[f64]) -> T {
        let mut out = [T::from(0.0); GO];
        self.group(i, w, &mut out);
        let mut acc = T::from(0.0);
        for (r, o) in out[..self.group_outputs(i)].iter().enumerate() {
            acc += *o * nu[self.out_row(i, r)];
        }
        acc
    }

    /// The pairs of group `i`'s variables with a second derivative somewhere: found by
    /// evaluating every pair at two seeded taut states with random weights (a superset
    /// of what any state needs: slack cables only remove terms).
    fn active_pairs(&self, i: usize) -> Vec<(usize, usize)> {
        let mut rng = crate::math::SplitMix64(0x5EED + i as u64);
        let gv = self.group_len(i);
        let mut found = vec![false; GV * GV];
        for x_ref in [&self.start, &self.goal] {
            let mut z = x_ref.clone();
            z.extend_from_slice(&self.start_input);
            for v in z.iter_mut() {
                *v += 0.01 * rng.symmetric();
            }
            // Every rate, velocity and input nonzero, so no product term hides.
            let nu: Vec<f64> = (0..self.d).map(|_| 1.0 + rng.unit()).collect();
            let w = self.group_vars(i, &z);
            for a in 0..gv {
                for b in a..gv {
                    if self.hessian_entry(i, &w, &nu, a, b) != 0.0 {
                        found[a * GV + b] = true;
                    }
                }
            }
        }
        (0..gv)
            .flat_map(|a| (a..gv).map(move |b| (a, b)))
            .filter(|(a, b)| found[a * GV + b])
            .collect()
    }

    /// `d^2 phi_i / dw_a dw_b` by one hyper-dual evaluation.
    fn hessian_entry(&self, i: usize, w: &[f64; GV], nu: &[f64], a: usize, b: usize) -> f64 {
        let wd = crate::math::hyper_dual_seeded(w, a, b);
        self.phi(i, &wd, nu).eps1eps2
    }

    /// `f` at point `z` (state and input) into `out`.
    fn f_at(&self, z: &[f64], out: &mut [f64]) {
        let (x, u) = z.split_at(self.d);
        match &self.taut_model {
            Some(m) => self
                .team
                .f_modes(x, &u[..self.m], crate::dynamics::CableModes::Fixed(m), out),
            None => self.team.f(x, &u[..self.m], out),
        }
    }

    /// The Jacobian of `f` at point `z`, dense `d x (d + m)`, row-major.
    fn jac_at(&self, z: &[f64], out: &mut [f64]) {
        let (n, p) = (self.team.n(), self.p());
        out.fill(0.0);
        for i in 0..self.groups() {
            let w = self.group_vars(i, z);
            for k in 0..self.group_len(i) {
                let wd = crate::math::dual_seeded(&w, k);
                let mut o = [Dual64::from(0.0); GO];
                self.group(i, &wd, &mut o);
                let col = self.gidx(i, k);
                for (r, v) in o[..self.group_outputs(i)].iter().enumerate() {
                    out[self.out_row(i, r) * p + col] += v.eps;
                }
            }
        }
        let vr = self.team.layout().load_velocity().start;
        for r in 0..3 {
            out[(QUAD_STATE * n + r) * p + vr + r] = 1.0;
        }
    }

    /// Structural pattern of `f`'s Jacobian rows (point-local columns), with the
    /// diagonal of the state part added (the collocation rows need it). Found like the
    /// Hessian pairs: each group's Jacobian evaluated at two seeded taut states, keeping
    /// the entries that are not zero (positions depend only on velocities, rates only on
    /// rates and inputs, ...; about a third of the dense block).
    fn f_pattern(&self) -> Vec<Vec<usize>> {
        let (d, p) = (self.d, self.p());
        let mut found = vec![false; d * p];
        let mut rng = crate::math::SplitMix64(0xFACE);
        let mut jac = vec![0.0; d * p];
        for x_ref in [&self.start, &self.goal] {
            let mut z = x_ref.clone();
            z.extend_from_slice(&self.start_input);
            for v in z.iter_mut() {
                *v += 0.01 * rng.symmetric();
            }
            self.jac_at(&z, &mut jac);
            for (f, v) in found.iter_mut().zip(&jac) {
                *f |= *v != 0.0;
            }
        }
        (0..d)
            .map(|a| (0..p).filter(|&b| found[a * p + b] || a == b).collect())
            .collect()
    }

    fn build_structures(&mut self) {
        let (n, d, m, p) = (self.team.n(), self.d, self.m, self.p());
        let pattern = self.pattern.clone();
        let mut jac = Vec::new();
        for j in 0..self.knots - 1 {
            let (k, k1, c, h) = (self.knot(j), self.knot(j + 1), self.mid(j), self.h(j));
            let r1 = j * (2 * d + m);
            let r2 = r1 + d;
            let r3 = r2 + d;
            for (a, cols) in pattern.iter().enumerate() {
                jac.push((r1 + a, c + a));
                for &b in cols {
                    jac.push((r1 + a, k + b));
                    jac.push((r1 + a, k1 + b));
                }
                jac.push((r1 + a, h));
                for &b in cols {
                    jac.push((r2 + a, k + b));
                    jac.push((r2 + a, k1 + b));
                    jac.push((r2 + a, c + b));
                }
                jac.push((r2 + a, h));
            }
            for e in 0..m {
                jac.push((r3 + e, c + d + e));
                jac.push((r3 + e, k + d + e));
                jac.push((r3 + e, k1 + d + e));
            }
        }
        let last = self.knot(self.knots - 1);
        for a in 0..d {
            jac.push((self.rows.boundary + a, a));
        }
        let goal_rows = self.goal_rows();
        for (r, cols) in goal_rows.iter().enumerate() {
            for &(c, _) in cols {
                jac.push((self.rows.boundary + d + r, last + c));
            }
        }
        if self.settings.fix_end_inputs {
            let base = self.rows.boundary + 2 * d - self.quaternions();
            for e in 0..m {
                jac.push((base + e, d + e));
                jac.push((base + m + e, last + d + e));
            }
        }
        if self.settings.duration_row() {
            for j in 0..self.knots - 1 {
                jac.push((self.rows.duration, self.h(j)));
            }
        }
        let points = self.points();
        if self.settings.taut_margin.is_some() {
            for pt in 0..points {
                let base = self.point_base(pt);
                for i in 0..n {
                    let row = self.rows.taut + pt * n + i;
                    if self.rigid() {
                        for v in self.taut_vars(i) {
                            jac.push((row, base + v));
                        }
                        continue;
                    }
                    for c in 0..3 {
                        jac.push((row, base + QUAD_STATE * i + c));
                        jac.push((row, base + QUAD_STATE * n + c));
                    }
                }
            }
        }
        if self.settings.min_spacing.is_some() {
            let pairs = quad_pairs(n);
            for pt in 0..points {
                let base = self.point_base(pt);
                for (q, &(i, l)) in pairs.iter().enumerate() {
                    let row = self.rows.spacing + pt * pairs.len() + q;
                    for c in 0..3 {
                        jac.push((row, base + QUAD_STATE * i + c));
                        jac.push((row, base + QUAD_STATE * l + c));
                    }
                }
            }
        }
        for pt in 0..points {
            let base = self.point_base(pt);
            for b in 0..self.clear_bodies() {
                let (at, _) = self.clear_body(b);
                for k in 0..self.solids.len() {
                    let row = self.obstacle_row(pt, b, k);
                    for c in 0..3 {
                        jac.push((row, base + at + c));
                    }
                }
            }
            for i in 0..self.clear_cables() {
                let vars = self.cable_vars(i);
                for k in 0..self.obstacle_count() {
                    let row = self.cable_row(pt, i, k);
                    for v in &vars {
                        jac.push((row, base + v));
                    }
                }
            }
        }
        self.jac = jac;

        // Hessian: lower triangle, deduplicated.
        let mut index: HashMap<(usize, usize), usize> = HashMap::new();
        let mut hess = Vec::new();
        let mut add = |r: usize, c: usize| {
            let key = if r >= c { (r, c) } else { (c, r) };
            index.entry(key).or_insert_with(|| {
                hess.push(key);
                hess.len() - 1
            });
        };
        for pt in 0..points {
            let base = self.point_base(pt);
            for (i, pairs) in self.pairs.iter().enumerate() {
                for &(a, b) in pairs {
                    add(base + self.gidx(i, a), base + self.gidx(i, b));
                }
                if i == n {
                    continue;
                }
                if self.rigid() && self.settings.taut_margin.is_some() {
                    let vars = self.taut_vars(i);
                    for (a, &va) in vars.iter().enumerate() {
                        for &vb in &vars[..=a] {
                            add(base + va, base + vb);
                        }
                    }
                }
                // Quaternion norm and tautness terms.
                for c in 0..4 {
                    let q = base + QUAD_STATE * i + 3 + c;
                    add(q, q);
                }
                for c in 0..3 {
                    let (xi, xl) = (base + QUAD_STATE * i + c, base + QUAD_STATE * n + c);
                    add(xi, xi);
                    add(xl, xl);
                    add(xi, xl);
                    if self.settings.min_spacing.is_some() {
                        for l in i + 1..n {
                            add(xi, base + QUAD_STATE * l + c);
                        }
                    }
                }
            }
            // Cable rows: the 6 x 6 block of the quadrotor's and the load's positions.
            for i in 0..self.clear_cables() {
                let vars = self.cable_vars(i);
                for a in &vars {
                    for b in &vars {
                        if a >= b {
                            add(base + a, base + b);
                        }
                    }
                }
            }
            // Clearance rows: a 3 x 3 block on each body's position.
            for b in 0..self.clear_bodies() {
                let (at, _) = self.clear_body(b);
                for c in 0..3 {
                    for c2 in 0..=c {
                        add(base + at + c, base + at + c2);
                    }
                }
            }
            // Running cost on the inputs.
            for e in 0..m {
                add(base + d + e, base + d + e);
            }
        }
        for j in 0..self.knots - 1 {
            let h = self.h(j);
            for base in [self.knot(j), self.knot(j + 1), self.mid(j)] {
                for b in 0..p {
                    add(h, base + b);
                }
            }
        }
        let mut box_jac = Vec::new();
        self.box_structure(&mut box_jac, &mut add);
        self.jac.extend(box_jac);
        self.hess = hess;
        self.hess_index = index;
    }

    /// The goal rows: every state entry but the quaternions as `x = goal`, and for each
    /// quaternion the vector part of `conj(q_goal) q = 0` (3 rows, linear in `q`). The
    /// norm is left to the dynamics, which preserve it: constraining it too (or all four
    /// components at the end) makes the constraints nearly dependent, since the inputs
    /// cannot change a quaternion's norm. Each row: `(column, weight)` pairs in the last
    /// knot's point-local indices; a single-column row means `x[col] = goal[col]`.
    fn goal_rows(&self) -> Vec<Vec<(usize, f64)>> {
        let n = self.team.n();
        let mut rows = Vec::with_capacity(self.d - self.quaternions());
        // A 13-entry body block at `b`: position, quaternion (3 rows), velocity, rate.
        let body = |b: usize, rows: &mut Vec<Vec<(usize, f64)>>| {
            for a in (b..b + 3).chain(b + 7..b + 13) {
                rows.push(vec![(a, 1.0)]);
            }
            let g = &self.goal[b + 3..b + 7];
            // Vector part of conj(g) q: g_w q_v - q_w g_v - g_v x q_v.
            let (gw, gx, gy, gz) = (g[0], g[1], g[2], g[3]);
            let q = b + 3;
            rows.push(vec![(q, -gx), (q + 1, gw), (q + 2, gz), (q + 3, -gy)]);
            rows.push(vec![(q, -gy), (q + 1, -gz), (q + 2, gw), (q + 3, gx)]);
            rows.push(vec![(q, -gz), (q + 1, gy), (q + 2, -gx), (q + 3, gw)]);
        };
        for i in 0..n {
            body(QUAD_STATE * i, &mut rows);
        }
        if self.rigid() {
            body(QUAD_STATE * n, &mut rows);
        } else {
            for a in QUAD_STATE * n..self.d {
                rows.push(vec![(a, 1.0)]);
            }
        }
        rows
    }

    /// Point-local variables of a rigid load's tautness row `i`: `x_i`, `x_L`, `q_L`.
    fn taut_vars(&self, i: usize) -> [usize; 10] {
        let ls = QUAD_STATE * self.team.n();
        std::array::from_fn(|k| match k {
            0..3 => QUAD_STATE * i + k,
            3..6 => ls + (k - 3),
            _ => ls + 3 + (k - 6),
        })
    }

    /// `|x_i - x_L - R(q_L) r_i|^2` at `taut_vars(i)`'s values (a rigid load).
    fn taut_rigid<T: Scalar>(&self, i: usize, v: &[T; 10]) -> T {
        let body = self.team.rigid_body().expect("rigid");
        let r = crate::math::quat_to_matrix([v[6], v[7], v[8], v[9]]);
        let p = crate::math::add(
            [v[3], v[4], v[5]],
            crate::dynamics::mat_vec(&r, body.attachments[i].map(T::from)),
        );
        let dl = crate::math::sub([v[0], v[1], v[2]], p);
        crate::math::dot(dl, dl)
    }

    /// `taut_vars(i)`'s values at the point starting at `base`.
    fn taut_values(&self, x: &[f64], base: usize, i: usize) -> [f64; 10] {
        self.taut_vars(i).map(|v| x[base + v])
    }

    /// The running-cost integrand `rho(u) = w_e |u|^2 + w_h |u - u_hover|^2`, its
    /// gradient, and its (constant, diagonal) second derivative.
    fn rho(&self, u: &[f64]) -> f64 {
        let c = &self.settings.cost;
        u.iter()
            .zip(&self.hover)
            .map(|(v, h)| c.effort * v * v + c.hover * (v - h) * (v - h))
            .sum()
    }
    fn rho_grad(&self, u: &[f64], e: usize) -> f64 {
        let c = &self.settings.cost;
        2.0 * c.effort * u[e] + 2.0 * c.hover * (u[e] - self.hover[e])
    }

    /// All points' `f` values, `points x d`.
    fn all_f(&self, x: &[f64]) -> Vec<f64> {
        let (d, p) = (self.d, self.p());
        let mut out = vec![0.0; self.points() * d];
        for pt in 0..self.points() {
            let base = self.point_base(pt);
            self.f_at(&x[base..base + p], &mut out[pt * d..(pt + 1) * d]);
        }
        out
    }
}

impl Nlp for Transcription {
    fn num_variables(&self) -> usize {
        self.planes_start() + self.plane_variables()
    }
    fn num_constraints(&self) -> usize {
        self.rows.total
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(-INF);
        upper.fill(INF);
        let (d, m) = (self.d, self.m);
        let u_max = self.team.rotor_limits();
        let mut bound_inputs = |base: usize| {
            for e in 0..m {
                lower[base + d + e] = 0.0;
                upper[base + d + e] = u_max[e];
            }
        };
        for k in 0..self.knots {
            bound_inputs(self.knot(k));
        }
        for j in 0..self.knots - 1 {
            bound_inputs(self.mid(j));
        }
        let (h_min, h_max) = self.settings.step_bounds();
        for j in 0..self.knots - 1 {
            lower[self.h(j)] = h_min;
            upper[self.h(j)] = h_max;
        }
    }
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(0.0);
        upper.fill(0.0);
        let n = self.team.n();
        if let (super::Duration::Fixed(t), true) = (self.settings.duration, self.settings.duration_row()) {
            lower[self.rows.duration] = t;
            upper[self.rows.duration] = t;
        }
        if let Some(delta) = self.settings.taut_margin {
            for pt in 0..self.points() {
                for i in 0..n {
                    let l = self.team.cables()[i].length + delta;
                    lower[self.rows.taut + pt * n + i] = l * l;
                    upper[self.rows.taut + pt * n + i] = INF;
                }
            }
        }
        if let Some(dm) = self.settings.min_spacing {
            for r in self.rows.spacing..self.rows.obstacles {
                lower[r] = dm * dm;
                upper[r] = INF;
            }
        }
        // Clearance rows: sign sd(p) - radius >= margin (cables: the least over them).
        if let Some(c) = &self.settings.clearance {
            for r in self.rows.obstacles..self.rows.boxes {
                lower[r] = c.margin;
                upper[r] = INF;
            }
        }
        self.box_constraint_bounds(lower, upper);
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let (d, m) = (self.d, self.m);
        let mut total = 0.0;
        for j in 0..self.knots - 1 {
            let h = x[self.h(j)];
            let u = |b: usize| &x[b + d..b + d + m];
            let (uk, uc, uk1) = (u(self.knot(j)), u(self.mid(j)), u(self.knot(j + 1)));
            total +=
                h / 6.0 * (self.rho(uk) + 4.0 * self.rho(uc) + self.rho(uk1)) + self.settings.cost.time * h;
        }
        total
    }
    fn gradient(&self, x: &[f64], grad: &mut [f64]) {
        let (d, m) = (self.d, self.m);
        grad.fill(0.0);
        for j in 0..self.knots - 1 {
            let h = x[self.h(j)];
            let bases = [(self.knot(j), 1.0), (self.mid(j), 4.0), (self.knot(j + 1), 1.0)];
            let mut r = 0.0;
            for (b, wgt) in bases {
                let u = &x[b + d..b + d + m];
                r += wgt * self.rho(u);
                for e in 0..m {
                    grad[b + d + e] += h / 6.0 * wgt * self.rho_grad(u, e);
                }
            }
            grad[self.h(j)] += r / 6.0 + self.settings.cost.time;
        }
    }
    fn constraints(&self, x: &[f64], c: &mut [f64]) {
        let (n, d, m) = (self.team.n(), self.d, self.m);
        let f = self.all_f(x);
        let fp = |pt: usize| &f[pt * d..(pt + 1) * d];
        for j in 0..self.knots - 1 {
            let (k, k1, cm) = (self.knot(j), self.knot(j + 1), self.mid(j));
            let h = x[self.h(j)];
            let (fk, fk1, fc) = (fp(j), fp(j + 1), fp(self.knots + j));
            let r1 = j * (2 * d + m);
            for a in 0..d {
                c[r1 + a] = x[cm + a] - 0.5 * (x[k + a] + x[k1 + a]) - h / 8.0 * (fk[a] - fk1[a]);
                c[r1 + d + a] = x[k1 + a] - x[k + a] - h / 6.0 * (fk[a] + 4.0 * fc[a] + fk1[a]);
            }
            for e in 0..m {
                c[r1 + 2 * d + e] = x[cm + d + e] - 0.5 * (x[k + d + e] + x[k1 + d + e]);
            }
        }
        let last = self.knot(self.knots - 1);
        for a in 0..d {
            c[self.rows.boundary + a] = x[a] - self.start[a];
        }
        for (r, cols) in self.goal_rows().iter().enumerate() {
            let offset = if cols.len() == 1 {
                self.goal[cols[0].0]
            } else {
                0.0
            };
            c[self.rows.boundary + d + r] =
                cols.iter().map(|&(col, w)| w * x[last + col]).sum::<f64>() - offset;
        }
        if self.settings.fix_end_inputs {
            let base = self.rows.boundary + 2 * d - self.quaternions();
            for e in 0..m {
                c[base + e] = x[d + e] - self.start_input[e];
                c[base + m + e] = x[last + d + e] - self.goal_input[e];
            }
        }
        if self.settings.duration_row() {
            c[self.rows.duration] = (0..self.knots - 1).map(|j| x[self.h(j)]).sum();
        }
        let sq = |a: usize, b: usize| (0..3).map(|t| (x[a + t] - x[b + t]).powi(2)).sum::<f64>();
        if self.settings.taut_margin.is_some() {
            for pt in 0..self.points() {
                let base = self.point_base(pt);
                for i in 0..n {
                    c[self.rows.taut + pt * n + i] = if self.rigid() {
                        self.taut_rigid(i, &self.taut_values(x, base, i))
                    } else {
                        sq(base + QUAD_STATE * i, base + QUAD_STATE * n)
                    };
                }
            }
        }
        if self.settings.min_spacing.is_some() {
            let pairs = quad_pairs(n);
            for pt in 0..self.points() {
                let base = self.point_base(pt);
                for (q, &(i, l)) in pairs.iter().enumerate() {
                    c[self.rows.spacing + pt * pairs.len() + q] =
                        sq(base + QUAD_STATE * i, base + QUAD_STATE * l);
                }
            }
        }
        let solids = &self.solids;
        for pt in 0..self.points() {
            let base = self.point_base(pt);
            for b in 0..self.clear_bodies() {
                let (at, radius) = self.clear_body(b);
                let p = [x[base + at], x[base + at + 1], x[base + at + 2]];
                for (k, (solid, sign)) in solids.iter().enumerate() {
                    let row = self.obstacle_row(pt, b, k);
                    c[row] = sign * solid.signed(p).value - radius;
                }
            }
            for i in 0..self.clear_cables() {
                let (a, b) = self.cable_ends(x, base, i);
                let radius = self.team.cables()[i].collision_radius;
                for (k, (solid, _)) in solids.iter().take(self.obstacle_count()).enumerate() {
                    c[self.cable_row(pt, i, k)] = distance::segment(solid, a, b).value - radius;
                }
            }
        }
        self.box_constraints(x, c);
    }
    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        self.jac.clone()
    }
    fn jacobian_values(&self, x: &[f64], values: &mut [f64]) {
        let (n, d, m, p) = (self.team.n(), self.d, self.m, self.p());
        let f = self.all_f(x);
        let pattern = &self.pattern;
        let mut jk = vec![0.0; d * p];
        let mut jk1 = vec![0.0; d * p];
        let mut jc = vec![0.0; d * p];
        let mut v = 0;
        let mut push = |val: f64| {
            values[v] = val;
            v += 1;
        };
        for j in 0..self.knots - 1 {
            let (k, k1, cm) = (self.knot(j), self.knot(j + 1), self.mid(j));
            let h = x[self.h(j)];
            self.jac_at(&x[k..k + p], &mut jk);
            self.jac_at(&x[k1..k1 + p], &mut jk1);
            self.jac_at(&x[cm..cm + p], &mut jc);
            let fp = |pt: usize| &f[pt * d..(pt + 1) * d];
            let (fk, fk1, fc) = (fp(j), fp(j + 1), fp(self.knots + j));
            for a in 0..d {
                push(1.0);
                for &b in &pattern[a] {
                    let delta = if a == b { 1.0 } else { 0.0 };
                    push(-0.5 * delta - h / 8.0 * jk[a * p + b]);
                    push(-0.5 * delta + h / 8.0 * jk1[a * p + b]);
                }
                push(-(fk[a] - fk1[a]) / 8.0);
                for &b in &pattern[a] {
                    let delta = if a == b { 1.0 } else { 0.0 };
                    push(-delta - h / 6.0 * jk[a * p + b]);
                    push(delta - h / 6.0 * jk1[a * p + b]);
                    push(-4.0 * h / 6.0 * jc[a * p + b]);
                }
                push(-(fk[a] + 4.0 * fc[a] + fk1[a]) / 6.0);
            }
            for _ in 0..m {
                push(1.0);
                push(-0.5);
                push(-0.5);
            }
        }
        for _ in 0..d {
            push(1.0);
        }
        for cols in self.goal_rows() {
            for (_, w) in cols {
                push(w);
            }
        }
        if self.settings.fix_end_inputs {
            for _ in 0..2 * m {
                push(1.0);
            }
        }
        if self.settings.duration_row() {
            for _ in 0..self.knots - 1 {
                push(1.0);
            }
        }
        if self.settings.taut_margin.is_some() {
            for pt in 0..self.points() {
                let base = self.point_base(pt);
                for i in 0..n {
                    if self.rigid() {
                        let v = self.taut_values(x, base, i);
                        for k in 0..10 {
                            push(self.taut_rigid(i, &crate::math::dual_seeded(&v, k)).eps);
                        }
                        continue;
                    }
                    for c in 0..3 {
                        let dl = x[base + QUAD_STATE * i + c] - x[base + QUAD_STATE * n + c];
                        push(2.0 * dl);
                        push(-2.0 * dl);
                    }
                }
            }
        }
        if self.settings.min_spacing.is_some() {
            for pt in 0..self.points() {
                let base = self.point_base(pt);
                for (i, l) in quad_pairs(n) {
                    for c in 0..3 {
                        let dl = x[base + QUAD_STATE * i + c] - x[base + QUAD_STATE * l + c];
                        push(2.0 * dl);
                        push(-2.0 * dl);
                    }
                }
            }
        }
        let solids = &self.solids;
        for pt in 0..self.points() {
            let base = self.point_base(pt);
            for b in 0..self.clear_bodies() {
                let (at, _) = self.clear_body(b);
                let p = [x[base + at], x[base + at + 1], x[base + at + 2]];
                for (solid, sign) in solids {
                    let g = solid.signed(p).gradient;
                    for gc in g {
                        push(sign * gc);
                    }
                }
            }
            for i in 0..self.clear_cables() {
                let (a, b) = self.cable_ends(x, base, i);
                let turn = self.rigid().then(|| self.attachment_derivatives(x, base, i).0);
                for (solid, _) in solids.iter().take(self.obstacle_count()) {
                    let c = distance::segment(solid, a, b);
                    for gc in c.gradient {
                        push((1.0 - c.t) * gc);
                    }
                    for gc in c.gradient {
                        push(c.t * gc);
                    }
                    if let Some(jq) = &turn {
                        for j in 0..4 {
                            push(jq.iter().zip(c.gradient).map(|(row, g)| c.t * g * row[j]).sum());
                        }
                    }
                }
            }
        }
        self.box_jacobian(x, &mut push);
        debug_assert_eq!(v, values.len());
    }
    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        self.hess.clone()
    }
    fn hessian_values(&self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        let (n, d, m, p) = (self.team.n(), self.d, self.m, self.p());
        values.fill(0.0);
        let idx = |r: usize, c: usize| {
            let key = if r >= c { (r, c) } else { (c, r) };
            self.hess_index[&key]
        };
        // Per point: the h-weighted nu of f, summed over the intervals it belongs to.
        let mut nu = vec![0.0; self.points() * d];
        let mut jac = vec![0.0; d * p];
        for j in 0..self.knots - 1 {
            let h = x[self.h(j)];
            let r1 = j * (2 * d + m);
            let (l1, l2) = (&lambda[r1..r1 + d], &lambda[r1 + d..r1 + 2 * d]);
            let weights = [
                (j, 1.0, -1.0 / 8.0, -1.0 / 6.0),
                (j + 1, 1.0, 1.0 / 8.0, -1.0 / 6.0),
                (self.knots + j, 1.0, 0.0, -4.0 / 6.0),
            ];
            for (pt, _, a1, a2) in weights {
                let base = self.point_base(pt);
                // nu_p = a1 l1 + a2 l2; the h row gets J_p^T nu_p.
                let nu_p: Vec<f64> = (0..d).map(|a| a1 * l1[a] + a2 * l2[a]).collect();
                self.jac_at(&x[base..base + p], &mut jac);
                for b in 0..p {
                    let g: f64 = (0..d).map(|a| jac[a * p + b] * nu_p[a]).sum();
                    if g != 0.0 {
                        values[idx(self.h(j), base + b)] += g;
                    }
                }
                for a in 0..d {
                    nu[pt * d + a] += h * nu_p[a];
                }
            }
        }
        for pt in 0..self.points() {
            let base = self.point_base(pt);
            let nu_p = &nu[pt * d..(pt + 1) * d];
            if nu_p.iter().all(|v| *v == 0.0) {
                continue;
            }
            let z = &x[base..base + p];
            for i in 0..self.groups() {
                let w = self.group_vars(i, z);
                for &(a, b) in &self.pairs[i] {
                    let v = self.hessian_entry(i, &w, nu_p, a, b);
                    values[idx(base + self.gidx(i, a), base + self.gidx(i, b))] += v;
                }
            }
        }
        // Objective.
        if sigma != 0.0 {
            let c = &self.settings.cost;
            let second = 2.0 * (c.effort + c.hover);
            for j in 0..self.knots - 1 {
                let h = x[self.h(j)];
                for (b, wgt) in [(self.knot(j), 1.0), (self.mid(j), 4.0), (self.knot(j + 1), 1.0)] {
                    let u = &x[b + d..b + d + m];
                    for e in 0..m {
                        values[idx(b + d + e, b + d + e)] += sigma * h / 6.0 * wgt * second;
                        values[idx(self.h(j), b + d + e)] += sigma * wgt / 6.0 * self.rho_grad(u, e);
                    }
                }
            }
        }
        if self.settings.taut_margin.is_some() {
            for pt in 0..self.points() {
                let base = self.point_base(pt);
                for i in 0..n {
                    let l = lambda[self.rows.taut + pt * n + i];
                    if self.rigid() {
                        let v = self.taut_values(x, base, i);
                        let vars = self.taut_vars(i);
                        for a in 0..10 {
                            for b in 0..=a {
                                let h = self
                                    .taut_rigid(i, &crate::math::hyper_dual_seeded(&v, a, b))
                                    .eps1eps2;
                                values[idx(base + vars[a], base + vars[b])] += l * h;
                            }
                        }
                        continue;
                    }
                    for c in 0..3 {
                        let (xi, xl) = (base + QUAD_STATE * i + c, base + QUAD_STATE * n + c);
                        values[idx(xi, xi)] += 2.0 * l;
                        values[idx(xl, xl)] += 2.0 * l;
                        values[idx(xi, xl)] -= 2.0 * l;
                    }
                }
            }
        }
        if self.settings.min_spacing.is_some() {
            let pairs = quad_pairs(n);
            for pt in 0..self.points() {
                let base = self.point_base(pt);
                for (q, &(i, l)) in pairs.iter().enumerate() {
                    let lam = lambda[self.rows.spacing + pt * pairs.len() + q];
                    for c in 0..3 {
                        let (xi, xj) = (base + QUAD_STATE * i + c, base + QUAD_STATE * l + c);
                        values[idx(xi, xi)] += 2.0 * lam;
                        values[idx(xj, xj)] += 2.0 * lam;
                        values[idx(xi, xj)] -= 2.0 * lam;
                    }
                }
            }
        }
        let solids = &self.solids;
        for pt in 0..self.points() {
            let base = self.point_base(pt);
            for b in 0..self.clear_bodies() {
                let (at, _) = self.clear_body(b);
                let p = [x[base + at], x[base + at + 1], x[base + at + 2]];
                for (k, (solid, sign)) in solids.iter().enumerate() {
                    let lam = lambda[self.obstacle_row(pt, b, k)];
                    if lam == 0.0 {
                        continue;
                    }
                    let h = solid.hessian(p);
                    for c in 0..3 {
                        for c2 in 0..=c {
                            values[idx(base + at + c, base + at + c2)] += lam * sign * h[c][c2];
                        }
                    }
                }
            }
            for i in 0..self.clear_cables() {
                let (a, b) = self.cable_ends(x, base, i);
                let vars = self.cable_vars(i);
                let turn = self.rigid().then(|| self.attachment_derivatives(x, base, i));
                // The ends (a, b) in the cable's variables: a = x_i; b = x_L (+ R(q) r_i).
                let nv = vars.len();
                let mut ends = vec![[0.0; 10]; 6];
                for k in 0..3 {
                    ends[k][k] = 1.0;
                    ends[3 + k][3 + k] = 1.0;
                    if let Some((jq, _)) = &turn {
                        ends[3 + k][6..10].copy_from_slice(&jq[k]);
                    }
                }
                for (k, (solid, _)) in solids.iter().take(self.obstacle_count()).enumerate() {
                    let lam = lambda[self.cable_row(pt, i, k)];
                    if lam == 0.0 {
                        continue;
                    }
                    let c = distance::segment(solid, a, b);
                    let h = distance::segment_hessian(solid, a, b, &c);
                    for r in 0..nv {
                        for s2 in 0..nv {
                            if vars[r] < vars[s2] {
                                continue;
                            }
                            // J^T H J, and the attachment's own curvature in q.
                            let mut v = 0.0;
                            for e in 0..6 {
                                if ends[e][r] == 0.0 {
                                    continue;
                                }
                                for f in 0..6 {
                                    v += ends[e][r] * h[e][f] * ends[f][s2];
                                }
                            }
                            if let Some((_, hq)) = &turn
                                && r >= 6
                                && s2 >= 6
                            {
                                v += (0..3)
                                    .map(|e| c.t * c.gradient[e] * hq[e][r - 6][s2 - 6])
                                    .sum::<f64>();
                            }
                            values[idx(base + vars[r], base + vars[s2])] += lam * v;
                        }
                    }
                }
            }
        }
        self.box_hessian(x, lambda, values, &idx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajopt::{Cost, DircolSettings};

    /// Jacobian and Lagrangian Hessian against central differences at a seeded point.
    #[test]
    fn derivatives_match_finite_differences() {
        let team = Team::open("paper2").unwrap();
        let eq = crate::equilibrium::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
        check_derivatives(&team, &eq);
    }

    /// The same for a rigid load (its own group, the attachment points' tautness rows,
    /// the load quaternion's goal rows).
    #[test]
    fn rigid_load_derivatives_match_finite_differences() {
        let team = Team::open("triangle3").unwrap();
        let eq = crate::equilibrium::find_equilibrium(&team, &Default::default())
            .unwrap()
            .equilibrium;
        check_derivatives(&team, &eq);
    }

    /// The same for a rigid load with a box: its separating planes' rows (corners,
    /// each obstacle's support, the normal's length) and its corners inside the bounds.
    #[test]
    fn boxed_load_derivatives_match_finite_differences() {
        let team = Team::open("box4").unwrap();
        let eq = crate::equilibrium::find_equilibrium(&team, &Default::default())
            .unwrap()
            .equilibrium;
        check_derivatives(&team, &eq);
    }

    fn check_derivatives(team: &Team, eq: &crate::equilibrium::Equilibrium) {
        let team = team.clone();
        let settings = DircolSettings {
            knots: 4,
            cost: Cost {
                effort: 0.7,
                hover: 0.3,
                time: 0.1,
            },
            min_spacing: Some(0.5),
            step_ratio: 2.0,
            // Obstacles whose nearest features to the bodies are curved (a ball, a
            // cylinder's rim, a box's edges), and the bounds.
            clearance: Some(crate::world::ClearanceRows::new(
                std::sync::Arc::new(
                    crate::world::Environment::parse(
                        "[bounds]\nmin = [-3.0, -3.0, -2.0]\nmax = [3.0, 3.0, 3.0]\n\
                         [[obstacle]]\nkind = \"sphere\"\ncenter = [0.8, 0.6, 1.2]\nradius = 0.2\n\
                         [[obstacle]]\nkind = \"cylinder\"\ncenter = [-0.4, 0.5, -0.6]\nradius = 0.1\nheight = 0.4\n\
                         [[obstacle]]\nkind = \"box\"\ncenter = [0.6, -0.7, 1.4]\nsize = [0.3, 0.3, 0.3]\nyaw = 0.5\n",
                    )
                    .unwrap(),
                ),
                0.05,
            )),
            ..DircolSettings::default()
        };
        let goal = crate::trajopt::translated(&team, eq, [0.3, 0.0, 0.1]);
        let tr = Transcription::new(
            &team,
            (&eq.state, &eq.input),
            (&goal.state, &goal.input),
            &settings,
        );
        let nv = tr.num_variables();
        let nc = tr.num_constraints();
        let mut rng = crate::math::SplitMix64(9);
        let mut x = vec![0.0; nv];
        for k in 0..tr.knots {
            let b = tr.knot(k);
            x[b..b + tr.d].copy_from_slice(&eq.state);
            x[b + tr.d..b + tr.d + tr.m].copy_from_slice(&eq.input);
        }
        for j in 0..tr.knots - 1 {
            let b = tr.mid(j);
            x[b..b + tr.d].copy_from_slice(&eq.state);
            x[b + tr.d..b + tr.d + tr.m].copy_from_slice(&eq.input);
            x[tr.h(j)] = 0.15;
        }
        for v in x.iter_mut() {
            *v += 0.05 * rng.symmetric();
        }
        // A rigid box's separating planes from their own start, moved a little.
        tr.init_planes(&mut x);
        let planes = tr.planes_start();
        for v in x[planes..].iter_mut() {
            *v += 0.05 * rng.symmetric();
        }
        // Jacobian.
        let js = tr.jacobian_structure();
        let mut jv = vec![0.0; js.len()];
        tr.jacobian_values(&x, &mut jv);
        let mut dense = vec![0.0; nc * nv];
        for (&(r, c), v) in js.iter().zip(&jv) {
            dense[r * nv + c] += v;
        }
        let err = crate::math::finite_difference_error(|z, out| tr.constraints(z, out), &x, nc, &dense, 1e-6);
        assert!(err < 1e-6, "Jacobian error {err}");
        // Hessian of sigma f + lambda^T c, from differences of its gradient.
        let lambda: Vec<f64> = (0..nc).map(|_| rng.symmetric()).collect();
        let sigma = 0.8;
        let grad_l = |z: &[f64], out: &mut [f64]| {
            let mut g = vec![0.0; nv];
            tr.gradient(z, &mut g);
            let mut jv = vec![0.0; js.len()];
            tr.jacobian_values(z, &mut jv);
            for (k, o) in out.iter_mut().enumerate() {
                *o = sigma * g[k];
            }
            for (&(r, c), v) in js.iter().zip(&jv) {
                out[c] += lambda[r] * v;
            }
        };
        let hs = tr.hessian_structure();
        let mut hv = vec![0.0; hs.len()];
        tr.hessian_values(&x, sigma, &lambda, &mut hv);
        let mut hd = vec![0.0; nv * nv];
        for (&(r, c), v) in hs.iter().zip(&hv) {
            hd[r * nv + c] += v;
            if r != c {
                hd[c * nv + r] += v;
            }
        }
        let err = crate::math::finite_difference_error(grad_l, &x, nv, &hd, 1e-6);
        assert!(err < 1e-6, "Hessian error {err}");
        // Objective gradient.
        let mut g = vec![0.0; nv];
        tr.gradient(&x, &mut g);
        let err = crate::math::finite_difference_error(|z, out| out[0] = tr.objective(z), &x, 1, &g, 1e-6);
        assert!(err < 1e-6, "gradient error {err}");
    }
}
