//! The hybrid dynamics `dx/dt = f(x, u)` of MODEL.md: the state and input layouts,
//! the cable law, the equations of motion, and the quantities physics tests check
//! (tensions, energy, momentum).
//!
//! ```
//! use slung::{Team, Layout};
//! let team = Team::open("paper3").unwrap();
//! let layout = Layout::new(team.n());
//! let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
//! let mut dx = vec![0.0; layout.state_len()];
//! team.f(&eq.state, &eq.input, &mut dx);
//! assert!(dx.iter().all(|v| v.abs() < 1e-12)); // an equilibrium
//! ```

use crate::math::{
    Scalar, add, constant, cross, dot, quat_conj, quat_exp, quat_log, quat_mul, quat_to_matrix, quat_z_axis,
    scale, sub,
};
use crate::model::{LoadKind, Team};
use std::ops::Range;

/// Entries per quadrotor in the state: position 3, quaternion 4, velocity 3, body rate 3.
pub const QUAD_STATE: usize = 13;
/// Entries per quadrotor in the error state (the quaternion becomes a rotation vector).
pub const QUAD_ERROR: usize = 12;

/// Index arithmetic for MODEL.md's state, error state and input vectors: `13 n + 6`,
/// `12 n + 6` and `4 n` with a point load; `13 n + 13` and `12 n + 12` with a rigid
/// one, whose block is laid out as a quadrotor's (position, quaternion, velocity, body
/// rate; error `dx, dtheta, dv, dw`).
///
/// The load's kind decides only the load's block (its length and its parts); every
/// consumer reads sizes and ranges from here, so another kind of load is another
/// [`LoadKind`] with its block's ranges, not a change to the consumers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    n: usize,
    load: LoadKind,
}

impl Layout {
    /// The layout of a team of `n` quadrotors with a point load.
    pub fn new(n: usize) -> Self {
        Self::with_load(n, LoadKind::Point)
    }
    /// The layout of a team of `n` quadrotors with a load of `kind`.
    pub fn with_load(n: usize, load: LoadKind) -> Self {
        Self { n, load }
    }
    /// Number of quadrotors.
    pub fn n(&self) -> usize {
        self.n
    }
    /// The load's kind.
    pub fn load_kind(&self) -> LoadKind {
        self.load
    }
    /// Bodies laid out as a quadrotor's 13-entry block (12 in the error state): the
    /// quadrotors, then a rigid load.
    pub fn rigid_blocks(&self) -> usize {
        self.n + usize::from(self.load == LoadKind::Rigid)
    }
    /// Entries of the load's block of the state: 6 (point) or 13 (rigid).
    pub fn load_state_len(&self) -> usize {
        match self.load {
            LoadKind::Point => 6,
            LoadKind::Rigid => QUAD_STATE,
        }
    }
    /// Entries of the load's block of the error state: 6 (point) or 12 (rigid).
    pub fn load_error_len(&self) -> usize {
        match self.load {
            LoadKind::Point => 6,
            LoadKind::Rigid => QUAD_ERROR,
        }
    }
    /// `13 n + 6` (point load) or `13 n + 13` (rigid).
    pub fn state_len(&self) -> usize {
        QUAD_STATE * self.n + self.load_state_len()
    }
    /// `12 n + 6` (point load) or `12 n + 12` (rigid).
    pub fn error_len(&self) -> usize {
        QUAD_ERROR * self.n + self.load_error_len()
    }
    /// `4 n`.
    pub fn input_len(&self) -> usize {
        4 * self.n
    }
    /// Position `x_i` of quadrotor `i` (world, m).
    pub fn quad_position(&self, i: usize) -> Range<usize> {
        QUAD_STATE * i..QUAD_STATE * i + 3
    }
    /// Orientation quaternion `w, x, y, z` of quadrotor `i` (body to world).
    pub fn quad_quaternion(&self, i: usize) -> Range<usize> {
        QUAD_STATE * i + 3..QUAD_STATE * i + 7
    }
    /// Velocity `v_i` of quadrotor `i` (world, m/s).
    pub fn quad_velocity(&self, i: usize) -> Range<usize> {
        QUAD_STATE * i + 7..QUAD_STATE * i + 10
    }
    /// Body angular velocity `w_i` of quadrotor `i` (body, rad/s).
    pub fn quad_rate(&self, i: usize) -> Range<usize> {
        QUAD_STATE * i + 10..QUAD_STATE * i + 13
    }
    /// Load position `x_L` (world, m).
    pub fn load_position(&self) -> Range<usize> {
        QUAD_STATE * self.n..QUAD_STATE * self.n + 3
    }
    /// Load velocity `v_L` (world, m/s).
    pub fn load_velocity(&self) -> Range<usize> {
        let s = QUAD_STATE * self.n;
        match self.load {
            LoadKind::Point => s + 3..s + 6,
            LoadKind::Rigid => s + 7..s + 10,
        }
    }
    /// A rigid load's orientation quaternion `w, x, y, z` (body to world).
    pub fn load_quaternion(&self) -> Option<Range<usize>> {
        let s = QUAD_STATE * self.n;
        (self.load == LoadKind::Rigid).then_some(s + 3..s + 7)
    }
    /// A rigid load's body angular velocity `w_L` (body, rad/s).
    pub fn load_rate(&self) -> Option<Range<usize>> {
        let s = QUAD_STATE * self.n;
        (self.load == LoadKind::Rigid).then_some(s + 10..s + 13)
    }
    /// Rotor thrusts `u_0..u_3` of quadrotor `i` in the input vector.
    pub fn quad_input(&self, i: usize) -> Range<usize> {
        4 * i..4 * i + 4
    }
    /// Error-state block of quadrotor `i`: `dx (3), dtheta (3), dv (3), dw (3)`.
    pub fn quad_error(&self, i: usize) -> Range<usize> {
        QUAD_ERROR * i..QUAD_ERROR * (i + 1)
    }
    /// Error-state block of the load: `dx (3), dv (3)` for a point load, `dx (3),
    /// dtheta (3), dv (3), dw (3)` for a rigid one.
    pub fn load_error(&self) -> Range<usize> {
        QUAD_ERROR * self.n..QUAD_ERROR * self.n + self.load_error_len()
    }

    /// The name of the state block holding entry `index`, e.g. `quad1.quaternion`.
    pub fn block_name(&self, index: usize) -> String {
        const QUAD: [&str; 4] = ["position", "quaternion", "velocity", "angular_velocity"];
        if index < QUAD_STATE * self.n {
            let k = index % QUAD_STATE;
            let block = match k {
                0..3 => 0,
                3..7 => 1,
                7..10 => 2,
                _ => 3,
            };
            format!("quad{}.{}", index / QUAD_STATE, QUAD[block])
        } else if index < self.state_len() {
            let k = index - QUAD_STATE * self.n;
            let block = match (self.load, k) {
                (_, 0..3) => 0,
                (LoadKind::Point, _) => 2,
                (LoadKind::Rigid, 3..7) => 1,
                (LoadKind::Rigid, 7..10) => 2,
                (LoadKind::Rigid, _) => 3,
            };
            format!("load.{}", QUAD[block])
        } else {
            format!("index {index} (beyond the state)")
        }
    }

    /// MODEL.md's CSV column names of the state, in layout order.
    pub fn state_names(&self) -> Vec<String> {
        const Q: [&str; 13] = [
            "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
        ];
        let mut names = Vec::with_capacity(self.state_len());
        for i in 0..self.n {
            names.extend(Q.iter().map(|s| format!("quad{i}.{s}")));
        }
        let load: &[&str] = match self.load {
            LoadKind::Point => &["x", "y", "z", "vx", "vy", "vz"],
            LoadKind::Rigid => &Q,
        };
        names.extend(load.iter().map(|s| format!("load.{s}")));
        names
    }

    /// MODEL.md's CSV column names of the input.
    pub fn input_names(&self) -> Vec<String> {
        (0..self.n)
            .flat_map(|i| (0..4).map(move |j| format!("quad{i}.u{j}")))
            .collect()
    }

    /// The retraction `x ⊕ δ`: positions and velocities add, each quaternion becomes
    /// `q exp(δθ)` (the body-frame perturbation `R = R_x exp(hat(δθ))`).
    ///
    /// Generic in the perturbation's scalar, so `f(x ⊕ δ, u)` can be differentiated
    /// at `δ = 0` by dual numbers. Lengths: `x` and `out` state, `delta` error state.
    pub fn retract<T: Scalar>(&self, x: &[f64], delta: &[T], out: &mut [T]) {
        assert_eq!(x.len(), self.state_len(), "state length");
        assert_eq!(delta.len(), self.error_len(), "error-state length");
        assert_eq!(out.len(), self.state_len(), "output length");
        for i in 0..self.rigid_blocks() {
            let (s, e) = (QUAD_STATE * i, QUAD_ERROR * i);
            for k in 0..3 {
                out[s + k] = delta[e + k] + x[s + k];
                out[s + 7 + k] = delta[e + 6 + k] + x[s + 7 + k];
                out[s + 10 + k] = delta[e + 9 + k] + x[s + 10 + k];
            }
            let q: [T; 4] = std::array::from_fn(|k| constant(x[s + 3 + k]));
            let dq = quat_exp([delta[e + 3], delta[e + 4], delta[e + 5]]);
            out[s + 3..s + 7].copy_from_slice(&quat_mul(q, dq));
        }
        if self.load == LoadKind::Point {
            let (s, e) = (QUAD_STATE * self.n, QUAD_ERROR * self.n);
            for k in 0..6 {
                out[s + k] = delta[e + k] + x[s + k];
            }
        }
    }

    /// The difference `x ⊖ y`: the error state `δ` with `y ⊕ δ = x` (quaternion
    /// part `log(q_y^-1 q_x)`, the shorter of the two rotations). Generic in the scalar,
    /// so its derivatives come by dual numbers.
    pub fn difference<T: Scalar>(&self, x: &[T], y: &[T], out: &mut [T]) {
        assert_eq!(x.len(), self.state_len(), "state length");
        assert_eq!(y.len(), self.state_len(), "state length");
        assert_eq!(out.len(), self.error_len(), "error-state length");
        for i in 0..self.rigid_blocks() {
            let (s, e) = (QUAD_STATE * i, QUAD_ERROR * i);
            for k in 0..3 {
                out[e + k] = x[s + k] - y[s + k];
                out[e + 6 + k] = x[s + 7 + k] - y[s + 7 + k];
                out[e + 9 + k] = x[s + 10 + k] - y[s + 10 + k];
            }
            let qx: [T; 4] = std::array::from_fn(|k| x[s + 3 + k]);
            let qy: [T; 4] = std::array::from_fn(|k| y[s + 3 + k]);
            out[e + 3..e + 6].copy_from_slice(&quat_log(quat_mul(quat_conj(qy), qx)));
        }
        if self.load == LoadKind::Point {
            let (s, e) = (QUAD_STATE * self.n, QUAD_ERROR * self.n);
            for k in 0..6 {
                out[e + k] = x[s + k] - y[s + k];
            }
        }
    }

    /// Renormalises every quaternion of `x` to unit length.
    ///
    /// Policy: the integrators call this after every accepted step. The dynamics
    /// assume unit quaternions (`R(q)` is only a rotation then), and the quaternion
    /// kinematics `dq/dt = q (0, w) / 2` preserve `|q|` exactly, so the correction is
    /// of the order of the step's truncation error and never changes the physics.
    ///
    /// When `|q|^2` is within 1e-6 of 1 (always, between steps), one Newton step for
    /// `1/sqrt(|q|^2)`, `(3 - |q|^2) / 2`, is exact to rounding (its error is of the
    /// order of `(|q|^2 - 1)^2`); otherwise the exact square root is used.
    pub fn normalize_quaternions(&self, x: &mut [f64]) {
        for q in x[..QUAD_STATE * self.rigid_blocks()].chunks_exact_mut(QUAD_STATE) {
            let q = &mut q[3..7];
            let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
            let inv = if (n2 - 1.0).abs() < 1e-6 {
                0.5 * (3.0 - n2)
            } else {
                1.0 / n2.sqrt()
            };
            q.iter_mut().for_each(|v| *v *= inv);
        }
    }

    /// Checks that `x` is a state a team could be in: the right length, every entry
    /// finite, no quaternion (near) zero, and positions, speeds and body rates within
    /// [`crate::limits`]'s bounds. Starts are refused with this; the simulator uses
    /// [`Layout::check_magnitudes`] on every sample to stop a run that has diverged.
    pub fn check_state(&self, x: &[f64]) -> Result<(), StateError> {
        if x.len() != self.state_len() {
            return Err(StateError::Length {
                n: self.n,
                expected: self.state_len(),
                got: x.len(),
            });
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(StateError::NonFinite {
                block: self.block_name(index),
                value: x[index],
            });
        }
        for i in 0..self.rigid_blocks() {
            let r = QUAD_STATE * i + 3..QUAD_STATE * i + 7;
            // Scaled, so that a huge quaternion is named rather than overflowing to inf.
            let big = x[r.clone()].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let norm = if big > 0.0 {
                big * x[r.clone()].iter().map(|v| (v / big).powi(2)).sum::<f64>().sqrt()
            } else {
                0.0
            };
            if norm < 1e-6 {
                return Err(StateError::ZeroQuaternion {
                    block: self.block_name(r.start),
                    norm,
                });
            }
            if norm > 1e6 {
                return Err(StateError::HugeQuaternion {
                    block: self.block_name(r.start),
                    norm,
                });
            }
        }
        self.check_magnitudes(x)
    }

    /// The magnitude part of [`Layout::check_state`]: every position coordinate within
    /// `MAX_POSITION`, every speed within `MAX_SPEED`, every body rate within `MAX_RATE`.
    pub fn check_magnitudes(&self, x: &[f64]) -> Result<(), StateError> {
        use crate::limits::{MAX_POSITION, MAX_RATE, MAX_SPEED};
        let check = |r: Range<usize>, limit: f64, unit: &'static str| {
            // Scaled, so that 1e300 is reported as 1e300 and not as an overflowed inf.
            let big = x[r.clone()].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let value = if big > 0.0 {
                big * x[r.clone()].iter().map(|v| (v / big).powi(2)).sum::<f64>().sqrt()
            } else {
                0.0
            };
            if value <= limit {
                Ok(())
            } else {
                Err(StateError::TooLarge {
                    block: self.block_name(r.start),
                    value,
                    limit,
                    unit,
                })
            }
        };
        for i in 0..self.n {
            check(self.quad_position(i), MAX_POSITION, "m")?;
            check(self.quad_velocity(i), MAX_SPEED, "m/s")?;
            check(self.quad_rate(i), MAX_RATE, "rad/s")?;
        }
        check(self.load_position(), MAX_POSITION, "m")?;
        if let Some(r) = self.load_rate() {
            check(r, MAX_RATE, "rad/s")?;
        }
        check(self.load_velocity(), MAX_SPEED, "m/s")
    }
}

/// Why a state vector was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StateError {
    /// The wrong number of entries.
    #[error("has {got} entries, but a team of {n} needs {expected}")]
    Length {
        /// Team size.
        n: usize,
        /// Entries expected.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// NaN or infinite.
    #[error("{block} is not finite ({value})")]
    NonFinite {
        /// The block, e.g. `quad1.velocity`.
        block: String,
        /// The value.
        value: f64,
    },
    /// A quaternion that is zero (or nearly), so no orientation.
    #[error(
        "{block} is zero (norm {}); give a unit quaternion [w, x, y, z], such as [1, 0, 0, 0] for level",
        crate::numfmt::Num(*norm)
    )]
    ZeroQuaternion {
        /// The block.
        block: String,
        /// Its norm.
        norm: f64,
    },
    /// A quaternion so long (norm above 1e6) that it is no orientation anyone meant, and
    /// normalising its square in flight would overflow.
    #[error(
        "{block} has norm {}, far from a unit quaternion; give a unit quaternion [w, x, y, z], such as [1, 0, 0, 0] for level",
        crate::numfmt::Num(*norm)
    )]
    HugeQuaternion {
        /// The block.
        block: String,
        /// Its norm.
        norm: f64,
    },
    /// Beyond the magnitude any physical state of a team has.
    #[error(
        "{block} has magnitude {} {unit}, beyond the {} {unit} any state of a team may have",
        crate::numfmt::Num(*value),
        crate::numfmt::Num(*limit)
    )]
    TooLarge {
        /// The block.
        block: String,
        /// Its Euclidean norm.
        value: f64,
        /// The limit.
        limit: f64,
        /// Unit.
        unit: &'static str,
    },
}

/// Mechanical energy split by kind (J).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyParts {
    /// Translational and rotational kinetic energy.
    pub kinetic: f64,
    /// Gravitational potential energy, zero at `z = 0`.
    pub gravitational: f64,
    /// Elastic energy of the taut cables.
    pub elastic: f64,
}

impl EnergyParts {
    /// Their sum.
    pub fn total(&self) -> f64 {
        self.kinetic + self.gravitational + self.elastic
    }
}

/// `dq/dt = q (0, w) / 2` for a unit quaternion `q` and body rate `w`.
#[inline(always)]
pub(crate) fn quat_rate<T: Scalar>(q: [T; 4], w: [T; 3]) -> [T; 4] {
    [
        (-q[1] * w[0] - q[2] * w[1] - q[3] * w[2]) * 0.5,
        (q[0] * w[0] + q[2] * w[2] - q[3] * w[1]) * 0.5,
        (q[0] * w[1] - q[1] * w[2] + q[3] * w[0]) * 0.5,
        (q[0] * w[2] + q[1] * w[1] - q[2] * w[0]) * 0.5,
    ]
}

/// `R v`.
#[inline(always)]
pub(crate) fn mat_vec<T: Scalar>(r: &[[T; 3]; 3], v: [T; 3]) -> [T; 3] {
    std::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// `R v` for a constant `v`.
#[inline(always)]
pub(crate) fn mat_vec_const<T: Scalar>(r: &[[T; 3]; 3], v: [f64; 3]) -> [T; 3] {
    std::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// `R^T v`.
#[inline(always)]
pub(crate) fn mat_t_vec<T: Scalar>(r: &[[T; 3]; 3], v: [T; 3]) -> [T; 3] {
    std::array::from_fn(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
}

/// Which law each cable follows in an evaluation of `f`.
#[derive(Clone, Copy, Debug)]
pub enum CableModes<'a> {
    /// MODEL.md's law: taut exactly when `len_i > L_i`.
    Geometric,
    /// Cable `i` is taut when `modes[i]`, whatever its length. A taut cable shorter
    /// than its rest length then pushes (`T = K (len - L) < 0`): the smooth extension
    /// of the taut law that an event-locating integrator uses inside one step, so the
    /// right-hand side stays smooth up to the switch it is looking for.
    Fixed(&'a [bool]),
}

impl Team {
    /// MODEL.md's layout for this team (its load's kind included).
    pub fn layout(&self) -> Layout {
        Layout::with_load(self.n(), self.load_kind())
    }

    /// `dx/dt = f(x, u)`, MODEL.md's equations of motion with the geometric cable law.
    ///
    /// Plus-layout mixer `f = Σ u_j`, `M = (l (u_1 - u_3), l (u_2 - u_0),
    /// k_m (u_0 - u_1 + u_2 - u_3))`; tension `T_i = max(K_i (len_i - L_i) + c_i
    /// d(len_i)/dt, 0)` when `len_i > L_i`, else 0; force `+T_i q_i` on the load and
    /// `-T_i q_i` on quadrotor `i`, with `q_i` the unit vector from the load to the
    /// quadrotor. `x` and `dx`: the layout's state length, `u`: `4 n`; panics on other lengths
    /// (a bug, not bad input). The quaternion derivative is `q (0, w) / 2`.
    ///
    /// Generic over the scalar (f64 or num-dual numbers); allocates nothing.
    #[inline]
    pub fn f<T: Scalar>(&self, x: &[T], u: &[T], dx: &mut [T]) {
        self.f_modes(x, u, CableModes::Geometric, dx);
    }

    /// [`Team::f`] with the cable laws chosen by `modes`.
    pub fn f_modes<T: Scalar>(&self, x: &[T], u: &[T], modes: CableModes<'_>, dx: &mut [T]) {
        let lay = self.layout();
        let n = self.n();
        let ls = QUAD_STATE * n;
        assert!(
            x.len() == lay.state_len() && dx.len() == lay.state_len() && u.len() == 4 * n,
            "f: state, derivative and input lengths must be the layout's (13n+6 or 13n+13) and 4n"
        );
        let g = self.gravity;
        let xl = [x[ls], x[ls + 1], x[ls + 2]];
        let vr = lay.load_velocity().start;
        let vl = [x[vr], x[vr + 1], x[vr + 2]];
        // A rigid load: its orientation (as a matrix, once) and body rate.
        let rigid = self.body.as_ref().map(|body| {
            let q = [x[ls + 3], x[ls + 4], x[ls + 5], x[ls + 6]];
            let w = [x[ls + 10], x[ls + 11], x[ls + 12]];
            (body, quat_to_matrix(q), q, w)
        });
        let mut load_force = [constant::<T>(0.0); 3];
        let mut load_torque = [constant::<T>(0.0); 3];
        for (i, (s, d)) in x
            .chunks_exact(QUAD_STATE)
            .zip(dx.chunks_exact_mut(QUAD_STATE))
            .take(n)
            .enumerate()
        {
            let s: &[T; QUAD_STATE] = s.try_into().expect("chunk");
            let d: &mut [T; QUAD_STATE] = d.try_into().expect("chunk");
            let ui: &[T; 4] = u[4 * i..4 * i + 4].try_into().expect("chunk");
            let taut = match modes {
                CableModes::Geometric => None,
                CableModes::Fixed(m) => Some(m[i]),
            };
            match &rigid {
                None => {
                    let cable_force = self.quad_rhs(i, s, ui, xl, vl, taut, d);
                    load_force = add(load_force, cable_force);
                }
                Some((body, r, _, w)) => {
                    // Cable i is tied at p_i = x_L + R r_i, moving at v_L + R (w x r_i).
                    // r_i is a constant: products with it cost no derivative terms.
                    let ri = body.attachments[i];
                    let anchor = add(xl, mat_vec_const(r, ri));
                    let wxr = [
                        w[1] * ri[2] - w[2] * ri[1],
                        w[2] * ri[0] - w[0] * ri[2],
                        w[0] * ri[1] - w[1] * ri[0],
                    ];
                    let anchor_v = add(vl, mat_vec(r, wxr));
                    let cable_force = self.quad_rhs(i, s, ui, anchor, anchor_v, taut, d);
                    load_force = add(load_force, cable_force);
                    let f = mat_t_vec(r, cable_force);
                    let torque = [
                        f[2] * ri[1] - f[1] * ri[2],
                        f[0] * ri[2] - f[2] * ri[0],
                        f[1] * ri[0] - f[0] * ri[1],
                    ];
                    load_torque = add(load_torque, torque);
                }
            }
        }
        let inv_ml = 1.0 / self.load.mass;
        dx[ls] = vl[0];
        dx[ls + 1] = vl[1];
        dx[ls + 2] = vl[2];
        dx[vr] = load_force[0] * inv_ml;
        dx[vr + 1] = load_force[1] * inv_ml;
        dx[vr + 2] = load_force[2] * inv_ml - g;
        if let Some((body, _, q, w)) = rigid {
            // J_L dw/dt = sum r_i x (R^T T_i q_i) - w x (J_L w); dq/dt = q (0, w) / 2.
            let dq = quat_rate(q, w);
            dx[ls + 3..ls + 7].copy_from_slice(&dq);
            let j = body.inertia;
            let gyro = cross(w, [w[0] * j[0], w[1] * j[1], w[2] * j[2]]);
            let inv = self.load_inverse_inertia;
            for k in 0..3 {
                dx[ls + 10 + k] = (load_torque[k] - gyro[k]) * inv[k];
            }
        }
    }

    /// One quadrotor's part of `f`: its 13 state derivatives into `d`, and the force its
    /// cable puts on the load (`T_i q_i`, returned). `s` is the quadrotor's state, `u`
    /// its rotor thrusts, `anchor` and `anchor_v` the position and velocity of the point
    /// where its cable is tied (the load's own for a point load, its attachment point
    /// `x_L + R_L r_i` for a rigid one); `taut` fixes the cable's law (`None`: MODEL.md's
    /// geometric law). [`Team::f_modes`] is the sum of these over the team plus the
    /// load's own terms, so planners that need per-body derivative blocks (collocation)
    /// evaluate exactly the simulator's equations.
    #[inline(always)]
    pub fn quad_rhs<T: Scalar>(
        &self,
        i: usize,
        s: &[T; QUAD_STATE],
        u: &[T; 4],
        anchor: [T; 3],
        anchor_v: [T; 3],
        taut: Option<bool>,
        d: &mut [T; QUAD_STATE],
    ) -> [T; 3] {
        let (quad, cable, inv) = (&self.quads[i], &self.cables[i], &self.inverse[i]);
        let p = [s[0], s[1], s[2]];
        let q = [s[3], s[4], s[5], s[6]];
        let v = [s[7], s[8], s[9]];
        let w = [s[10], s[11], s[12]];

        // Cable: force on the load, T q (zero when slack).
        let dl = sub(p, anchor);
        let len = dot(dl, dl).sqrt();
        let cable_force = if taut.unwrap_or(len.re() > cable.length) {
            let inv_len = len.recip();
            let mut tension = (len - cable.length) * cable.stiffness;
            if cable.damping > 0.0 {
                let len_dot = dot(dl, sub(v, anchor_v)) * inv_len;
                tension += len_dot * cable.damping;
                if len.re() > cable.length && tension.re() < 0.0 {
                    tension = constant(0.0); // a damped cable never pushes
                }
            }
            scale(dl, tension * inv_len)
        } else {
            [constant::<T>(0.0); 3]
        };

        // Rotors: collective thrust and moments (plus layout).
        let thrust = u[0] + u[1] + u[2] + u[3];
        let moment = [
            (u[1] - u[3]) * quad.arm_length,
            (u[2] - u[0]) * quad.arm_length,
            (u[0] - u[1] + u[2] - u[3]) * quad.torque_constant,
        ];
        let inv_m = inv[0];
        let b3 = quat_z_axis(q);
        let j = quad.inertia;
        let jw = [w[0] * j[0], w[1] * j[1], w[2] * j[2]];
        let gyro = cross(w, jw);
        d[0] = v[0];
        d[1] = v[1];
        d[2] = v[2];
        let dq = quat_rate(q, w);
        d[3] = dq[0];
        d[4] = dq[1];
        d[5] = dq[2];
        d[6] = dq[3];
        d[7] = (b3[0] * thrust - cable_force[0]) * inv_m;
        d[8] = (b3[1] * thrust - cable_force[1]) * inv_m;
        d[9] = (b3[2] * thrust - cable_force[2]) * inv_m - self.gravity;
        d[10] = (moment[0] - gyro[0]) * inv[1];
        d[11] = (moment[1] - gyro[1]) * inv[2];
        d[12] = (moment[2] - gyro[2]) * inv[3];
        cable_force
    }

    /// Where cable `i` is tied to the load, and how fast that point moves (world): the
    /// load's position and velocity for a point load, `x_L + R_L r_i` and
    /// `v_L + R_L (w_L x r_i)` for a rigid one.
    pub fn anchor(&self, x: &[f64], i: usize) -> ([f64; 3], [f64; 3]) {
        let lay = self.layout();
        let xl: [f64; 3] = x[lay.load_position()].try_into().expect("3");
        let vl: [f64; 3] = x[lay.load_velocity()].try_into().expect("3");
        match (&self.body, lay.load_quaternion(), lay.load_rate()) {
            (Some(body), Some(qr), Some(wr)) => {
                let r = quat_to_matrix::<f64>(x[qr].try_into().expect("4"));
                let w: [f64; 3] = x[wr].try_into().expect("3");
                let ri = body.attachments[i];
                (add(xl, mat_vec(&r, ri)), add(vl, mat_vec(&r, cross(w, ri))))
            }
            _ => (xl, vl),
        }
    }

    /// Cable stretch `len_i - L_i` (m; negative while slack), into `out` (length n).
    pub fn stretches_into(&self, x: &[f64], out: &mut [f64]) {
        let lay = self.layout();
        for (i, (cable, o)) in self.cables.iter().zip(out.iter_mut()).enumerate() {
            let p = &x[lay.quad_position(i)];
            let (a, _) = self.anchor(x, i);
            let d = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
            *o = dot(d, d).sqrt() - cable.length;
        }
    }

    /// Cable stretches `len_i - L_i` (m).
    pub fn stretches(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.n()];
        self.stretches_into(x, &mut out);
        out
    }

    /// Cable tensions `T_i` (N) by MODEL.md's law, into `out` (length n).
    pub fn tensions_into(&self, x: &[f64], out: &mut [f64]) {
        let lay = self.layout();
        for (i, (cable, o)) in self.cables.iter().zip(out.iter_mut()).enumerate() {
            let p = &x[lay.quad_position(i)];
            let v = &x[lay.quad_velocity(i)];
            let (xl, vl) = self.anchor(x, i);
            let d = [p[0] - xl[0], p[1] - xl[1], p[2] - xl[2]];
            let len = dot(d, d).sqrt();
            *o = if len > cable.length {
                let dv = [v[0] - vl[0], v[1] - vl[1], v[2] - vl[2]];
                let t = cable.stiffness * (len - cable.length) + cable.damping * dot(d, dv) / len;
                t.max(0.0)
            } else {
                0.0
            };
        }
    }

    /// Cable tensions `T_i` (N).
    pub fn tensions(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.n()];
        self.tensions_into(x, &mut out);
        out
    }

    /// Cable modes: `true` where taut (`len_i > L_i`).
    pub fn modes(&self, x: &[f64]) -> Vec<bool> {
        self.stretches(x).iter().map(|s| *s > 0.0).collect()
    }

    /// The parts of the mechanical energy (J): kinetic (translational and rotational),
    /// gravitational (zero at `z = 0`), and elastic, `K_i (len_i - L_i)^2 / 2` for every
    /// taut cable.
    pub fn energy_parts(&self, x: &[f64]) -> EnergyParts {
        let lay = self.layout();
        let g = self.gravity;
        let mut e = EnergyParts::default();
        for (i, quad) in self.quads.iter().enumerate() {
            let v = &x[lay.quad_velocity(i)];
            let w = &x[lay.quad_rate(i)];
            let j = quad.inertia;
            e.kinetic += 0.5 * quad.mass * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
            e.kinetic += 0.5 * (j[0] * w[0] * w[0] + j[1] * w[1] * w[1] + j[2] * w[2] * w[2]);
            e.gravitational += quad.mass * g * x[lay.quad_position(i).start + 2];
        }
        let vl = &x[lay.load_velocity()];
        e.kinetic += 0.5 * self.load.mass * (vl[0] * vl[0] + vl[1] * vl[1] + vl[2] * vl[2]);
        if let (Some(body), Some(wr)) = (&self.body, lay.load_rate()) {
            let (w, j) = (&x[wr], body.inertia);
            e.kinetic += 0.5 * (j[0] * w[0] * w[0] + j[1] * w[1] * w[1] + j[2] * w[2] * w[2]);
        }
        e.gravitational += self.load.mass * g * x[lay.load_position().start + 2];
        for (s, cable) in self.stretches(x).iter().zip(&self.cables) {
            if *s > 0.0 {
                e.elastic += 0.5 * cable.stiffness * s * s;
            }
        }
        e
    }

    /// Total mechanical energy (J): the sum of [`Team::energy_parts`]. Conserved with
    /// undamped cables and no thrust.
    pub fn energy(&self, x: &[f64]) -> f64 {
        self.energy_parts(x).total()
    }

    /// Total linear momentum `Σ m_i v_i + m_L v_L` (kg m/s).
    pub fn momentum(&self, x: &[f64]) -> [f64; 3] {
        let lay = self.layout();
        let vl = &x[lay.load_velocity()];
        let mut p = [0.0; 3];
        for k in 0..3 {
            p[k] = self.load.mass * vl[k];
        }
        for (i, quad) in self.quads.iter().enumerate() {
            let v = &x[lay.quad_velocity(i)];
            for k in 0..3 {
                p[k] += quad.mass * v[k];
            }
        }
        p
    }

    /// Total angular momentum about the point `about` (world frame, kg m^2/s): every
    /// body's `m (x - about) x v` plus its spin `R J w` (the quadrotors', and a rigid
    /// load's). With zero thrust and uniform gravity, conserved about the team's centre
    /// of mass (the cables' forces are equal and opposite along one line).
    pub fn angular_momentum(&self, x: &[f64], about: [f64; 3]) -> [f64; 3] {
        let lay = self.layout();
        let mut total = [0.0; 3];
        let mut body = |pos: &[f64], vel: &[f64], mass: f64, spin: Option<([f64; 4], [f64; 3], [f64; 3])>| {
            let r = [pos[0] - about[0], pos[1] - about[1], pos[2] - about[2]];
            let p = [mass * vel[0], mass * vel[1], mass * vel[2]];
            total = add(total, cross(r, p));
            if let Some((q, w, j)) = spin {
                let rot = quat_to_matrix::<f64>(q);
                total = add(total, mat_vec(&rot, [j[0] * w[0], j[1] * w[1], j[2] * w[2]]));
            }
        };
        for (i, quad) in self.quads.iter().enumerate() {
            let q: [f64; 4] = x[lay.quad_quaternion(i)].try_into().expect("4");
            let w: [f64; 3] = x[lay.quad_rate(i)].try_into().expect("3");
            body(
                &x[lay.quad_position(i)],
                &x[lay.quad_velocity(i)],
                quad.mass,
                Some((q, w, quad.inertia)),
            );
        }
        let spin = match (&self.body, lay.load_quaternion(), lay.load_rate()) {
            (Some(b), Some(qr), Some(wr)) => Some((
                x[qr].try_into().expect("4"),
                x[wr].try_into().expect("3"),
                b.inertia,
            )),
            _ => None,
        };
        body(
            &x[lay.load_position()],
            &x[lay.load_velocity()],
            self.load.mass,
            spin,
        );
        total
    }

    /// The team's centre of mass (world, m).
    pub fn center_of_mass(&self, x: &[f64]) -> [f64; 3] {
        let lay = self.layout();
        let mut c = [0.0; 3];
        for (i, quad) in self.quads.iter().enumerate() {
            let p = &x[lay.quad_position(i)];
            (0..3).for_each(|k| c[k] += quad.mass * p[k]);
        }
        let p = &x[lay.load_position()];
        (0..3).for_each(|k| c[k] += self.load.mass * p[k]);
        c.map(|v| v / self.total_mass())
    }

    /// Collective thrust `f` and body moments `M` of quadrotor `i` from its four rotor
    /// thrusts (the plus-layout mixer).
    pub fn mix(&self, i: usize, u: [f64; 4]) -> (f64, [f64; 3]) {
        let q = &self.quads[i];
        (
            u[0] + u[1] + u[2] + u[3],
            [
                q.arm_length * (u[1] - u[3]),
                q.arm_length * (u[2] - u[0]),
                q.torque_constant * (u[0] - u[1] + u[2] - u[3]),
            ],
        )
    }

    /// Rotor thrusts from a collective thrust and body moments: the inverse mixer.
    pub fn unmix(&self, i: usize, thrust: f64, moment: [f64; 3]) -> [f64; 4] {
        let q = &self.quads[i];
        let (a, b, y) = (
            moment[0] / q.arm_length,
            moment[1] / q.arm_length,
            moment[2] / q.torque_constant,
        );
        // u0 + u2 = (f + y)/2, u1 + u3 = (f - y)/2, u2 - u0 = b, u1 - u3 = a.
        let s02 = 0.5 * (thrust + y);
        let s13 = 0.5 * (thrust - y);
        [0.5 * (s02 - b), 0.5 * (s13 + a), 0.5 * (s02 + b), 0.5 * (s13 - a)]
    }
}
