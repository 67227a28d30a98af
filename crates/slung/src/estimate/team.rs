//! The team's estimator: a [`QuadFilter`] per quadrotor and a [`LoadFilter`] fed by
//! the cable forces the quadrotors feel, with the rotors' thrust modelled from the
//! commands sent (through the motors' lag when the flight has one).

use super::load::Consider;
use super::quad::{ImuNoise, QUAD_ERROR_LEN, QuadFilter};
use super::{Fix, ImuSample, LOAD_STATE_LEN, LoadFilter, Sensors};
use crate::dynamics::Layout;
use crate::math::quat_mul;
use crate::model::Team;
use crate::sim::NisRecord;
use std::str::FromStr;

/// The estimators `--estimator` names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EstimatorKind {
    /// An error-state Kalman filter per quadrotor (IMU propagation, fix updates, biases
    /// estimated) and a Kalman filter for the load from the cable forces the
    /// quadrotors' accelerometers feel, the taut cables' geometry and any load sensor.
    #[default]
    Eskf,
}

impl FromStr for EstimatorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "default" | "eskf" => Ok(EstimatorKind::Eskf),
            other => Err(format!(
                "unknown estimator \"{other}\"; give \"default\" or \"eskf\""
            )),
        }
    }
}

impl std::fmt::Display for EstimatorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("eskf")
    }
}

/// The prior standard deviations the filters start from beside the position's (MODEL.md
/// gives only `initial_position_std`): velocity (m/s) and attitude (rad).
pub const PRIOR_VELOCITY_STD: f64 = 0.05;
/// See [`PRIOR_VELOCITY_STD`].
pub const PRIOR_ATTITUDE_STD: f64 = 0.01;
/// The thrust model's relative error (standard deviation) the load's filter allows for
/// when it counts the shared errors ([`SharedErrors::Counted`]; the consider filter
/// takes the thrust model as exact).
pub const THRUST_STD_REL: f64 = 0.01;
/// Spectral density of the load's unmodelled acceleration (drag, the thrust model's
/// slow errors), (m/s^2)^2 per Hz, when the shared errors are counted: it covers what
/// the count misses of the felt forces' errors. The consider filter has none: its
/// process noise is the sensors'.
pub const LOAD_ACCEL_DENSITY: f64 = 0.1;

/// What the estimator knows of the air: the drag coefficients of `[flight.wind]` (a
/// model identified beforehand, as the thrust's), and how the wind wanders (its
/// random walk), not the wind itself, which the load's filter estimates.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AirModel {
    /// N s^2/m^2, on each quadrotor.
    pub quadrotor_drag: f64,
    /// N s^2/m^2, on the load.
    pub load_drag: f64,
    /// (m/s)^2 per s: the variance the wind gains per second.
    pub wind_walk: f64,
    /// m/s: the prior standard deviation of each horizontal axis of the wind.
    pub wind_prior: f64,
    /// m/s: the same of the vertical wind (no mean, only gusts).
    pub vertical_wind_prior: f64,
    /// Whether the wind gusts (its drag's error then lasts seconds).
    pub gusts: bool,
}

impl AirModel {
    /// Whether the estimator knows of no air: no drag, no wind to estimate.
    pub fn still(&self) -> bool {
        *self == AirModel::default()
    }
}

/// How the load's filter accounts for the errors its cable updates and its propagation
/// share with the quadrotors' filters (each quadrotor's position, attitude and
/// accelerometer bias errors, which its own filter corrects only at its fix rate).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SharedErrors {
    /// Carried as consider states (Schmidt's filter): the load's cross-covariance with
    /// each quadrotor's 15-entry error state, propagated through that filter's steps and
    /// fixes. Consistent where its model holds: in still air the load's NEES and the
    /// cable updates' NIS sit at their degrees of freedom (tests/suite/estimation.rs).
    Consider,
    /// Counted in each update's noise this many times ([`cable_share`]), the quadrotors'
    /// errors otherwise taken as white.
    Counted(f64),
}

impl SharedErrors {
    /// The treatment the estimator takes for `sensors` in `air`: the consider filter in
    /// still air; with air it counts. In air the felt forces' largest error is the drag
    /// of the wind's error, quadratic in the airspeed and correlated over the gusts'
    /// seconds, which the consider filter's linear model of the quadrotors' errors does
    /// not hold: measured on the outdoor catch (BENCHMARKS.md) it lost 12-14 loads of
    /// 100 where the count loses none.
    pub fn for_flight(sensors: &Sensors, air: &AirModel) -> Self {
        if air.still() {
            SharedErrors::Consider
        } else {
            SharedErrors::Counted(cable_share(sensors, air))
        }
    }
}

/// A cable's felt force (see [`TeamEstimator`]): the force `T_i q_i` on the load (world),
/// the variances per axis of its white part (the accelerometer's noise, a jump between
/// samples) and of its slowly varying part left to count (zero for the consider
/// filter), its Jacobian in the wind (3 x 3) and, for the consider filter, in its
/// quadrotor's error state (3 x 15: the attitude's and the accelerometer bias's errors
/// turn and shift it).
#[derive(Clone, Copy, Debug)]
struct Felt {
    force: [f64; 3],
    sample: f64,
    white: f64,
    slow: f64,
    f_w: [f64; 9],
    f_c: [f64; 3 * QUAD_ERROR_LEN],
}

/// The drag `-c |u| u` with `u = v - w`, and its Jacobian in the wind,
/// `c (|u| I + u u^T / |u|)` (row-major).
fn drag(c: f64, v: [f64; 3], w: [f64; 3]) -> ([f64; 3], [f64; 9]) {
    let u = [0, 1, 2].map(|k| v[k] - w[k]);
    let s = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    let mut j = [0.0; 9];
    if c == 0.0 || s == 0.0 {
        return ([0.0; 3], j);
    }
    for a in 0..3 {
        for b in 0..3 {
            j[a * 3 + b] = c * (if a == b { s } else { 0.0 } + u[a] * u[b] / s);
        }
    }
    (u.map(|x| -c * s * x), j)
}

/// The gate on a cable update's NIS: the chi-square 99.9 % point of 3 degrees of
/// freedom. A cable judged taut from its felt force that is in fact slack (drag or a
/// gust felt as a pull) puts the load metres away; such an update is refused.
pub const CABLE_GATE: f64 = 16.27;

/// The consider filter's test of a felt force's jump between samples against the
/// accelerometer's noise: the chi-square 95 % point of 3 degrees of freedom. Over 50
/// seeded hover runs the load's NEES is 6.2 with it for the Pixhawk grade and 5.5 for
/// the Crazyflie grade; with the 99.9 % point 6.5 and 6.0, and counting every jump's
/// excess 5.9 and 5.0 (tests/suite/estimation.rs).
pub const JUMP_TEST: f64 = 7.81;

/// How long (s) every taut cable's update may be refused before the load's filter
/// restarts from the cables.
pub const RESET_AFTER: f64 = 0.05;
/// The fraction of its length by which a cable must be clearly slack (the estimates of
/// its two ends that much closer) to be judged slack whatever its felt pull.
pub const SLACK_GAP: f64 = 0.1;
/// How close (m) the refused cables must put the load to restart it there.
pub const RESET_AGREE: f64 = 0.05;
/// The restarted filter's prior: position (m), velocity (m/s), wind (m/s) standard
/// deviations.
pub const RESET_POSITION_STD: f64 = 0.05;
/// See [`RESET_POSITION_STD`].
pub const RESET_VELOCITY_STD: f64 = 0.5;
/// See [`RESET_POSITION_STD`].
pub const RESET_WIND_STD: f64 = 2.0;

/// How many times a cable update counts the slowly varying part of its noise (the
/// quadrotor's position estimate, its attitude and bias in the felt force, the drag of
/// the wind's error). The updates between two fixes share that error (`imu_rate /
/// fix_rate` of them). In still or steady air successive fix intervals renew most of
/// it, and `sqrt(imu_rate / fix_rate)` is the count that brings the load's NEES to its 6
/// degrees of freedom over seeded hover runs, the Fig. 4 catch and a plan
/// (tests/suite/estimation.rs; 1 gives 11.5-14 and the full ratio 3.5-4.3). In gusts the slow
/// error is dominated by the gusts' drag, correlated over the gusts' seconds, and every
/// update of a fix interval shares it in full: the count is the ratio (over 1000
/// outdoor catches with the default sensors, no load lost, where the square root loses
/// 1.4 %). At least 1.
pub fn cable_share(sensors: &Sensors, air: &AirModel) -> f64 {
    let ratio = sensors.imu_rate / sensors.fix_rate;
    if air.gusts { ratio } else { ratio.sqrt() }.max(1.0)
}

/// How long (s) the consider filter takes the accelerometer biases' share of a felt
/// direction's shortening to persist: its spread counts `imu_rate` times this in a
/// cable update ([`shortening_share`]). Over 50 seeded hover runs (BENCHMARKS.md) the
/// load's NEES peaks in the first second, while the quadrotors' filters find their
/// biases, at 7.7 with 0.2 s (8.9 for the Crazyflie grade) against 10.5 (50) with the
/// share counted once as white noise; from 1 s on it is 6.2 either way, and nearer its 6
/// degrees with 0.2 s where a quadrotor's attitude is poorly known (GNSS at 10 Hz 5.7
/// against 6.2; a mocap attitude of 0.05 rad 4.8 against 10.1). A whole second brings
/// the peak to 6.9 but leaves those two underconfident (5.2 and 3.9): the load's filter
/// remembers a cable's updates for less than that.
pub const SHORTENING_SHARE_TIME: f64 = 0.2;

/// How many times a cable update counts the biases' share of its felt direction's
/// shortening: the IMU samples in [`SHORTENING_SHARE_TIME`], at least 1.
pub fn shortening_share(sensors: &Sensors) -> f64 {
    (sensors.imu_rate * SHORTENING_SHARE_TIME).max(1.0)
}

/// The team's estimator.
#[derive(Clone, Debug)]
pub struct TeamEstimator {
    layout: Layout,
    masses: Vec<f64>,
    lengths: Vec<f64>,
    stiffness: Vec<f64>,
    load_mass: f64,
    gravity: f64,
    sensors: Sensors,
    quads: Vec<QuadFilter>,
    load: LoadFilter,
    shared: SharedErrors,
    tau: Option<f64>,
    air: AirModel,
    cmd: Vec<f64>,
    /// The rotors' modelled thrust at `t_thrust`.
    thrust: Vec<f64>,
    t_thrust: f64,
    /// The modelled thrust when the held IMU samples were taken.
    held_thrust: Vec<f64>,
    load_accel: [f64; 3],
    commanded: bool,
    t: Option<f64>,
    taut: Vec<bool>,
    /// Every update's NIS, in time order.
    pub nis: Vec<NisRecord>,
    /// Cable updates refused by the gate.
    pub refused: usize,
    refused_run: usize,
    /// Each felt cable force's squared change since the previous sample (N^2).
    jump: Vec<f64>,
    /// Times the load's filter restarted from the cables.
    pub resets: usize,
}

impl TeamEstimator {
    /// The estimator of `team` (a point load) with `sensors`, starting at `t = 0` from
    /// the estimate `x_hat` (a state vector) and the rotors at `thrust`; `tau`: the
    /// motors' time constant the flight has; `air`: what it knows of the air.
    pub fn new(
        team: &Team,
        sensors: &Sensors,
        x_hat: &[f64],
        thrust: &[f64],
        tau: Option<f64>,
        air: AirModel,
    ) -> Self {
        let lay = team.layout();
        let noise = ImuNoise {
            accel: sensors.accel_noise,
            gyro: sensors.gyro_noise,
            accel_walk: sensors.accel_bias_walk,
            gyro_walk: sensors.gyro_bias_walk,
        };
        let keep = sensors.fix_latency + 2.0 / sensors.imu_rate + 0.02;
        let quads = (0..lay.n())
            .map(|i| {
                let g = |r: std::ops::Range<usize>| -> [f64; 3] { x_hat[r].try_into().expect("3") };
                let q: [f64; 4] = x_hat[lay.quad_quaternion(i)].try_into().expect("4");
                QuadFilter::new(
                    0.0,
                    (g(lay.quad_position(i)), g(lay.quad_velocity(i)), q),
                    [
                        sensors.initial_position_std,
                        PRIOR_VELOCITY_STD,
                        PRIOR_ATTITUDE_STD,
                        sensors.accel_bias.max(1e-9),
                        sensors.gyro_bias.max(1e-9),
                    ],
                    noise,
                    team.gravity(),
                    keep,
                )
            })
            .collect();
        let pl: [f64; 3] = x_hat[lay.load_position()].try_into().expect("3");
        let vl: [f64; 3] = x_hat[lay.load_velocity()].try_into().expect("3");
        let shared = SharedErrors::for_flight(sensors, &air);
        let load = LoadFilter::new(
            0.0,
            pl,
            vl,
            [
                sensors.initial_position_std,
                PRIOR_VELOCITY_STD,
                air.wind_prior,
                air.vertical_wind_prior,
            ],
            keep,
        );
        Self {
            layout: lay,
            masses: team.quads().iter().map(|q| q.mass).collect(),
            lengths: team.cables().iter().map(|c| c.length).collect(),
            stiffness: team.cables().iter().map(|c| c.stiffness).collect(),
            load_mass: team.load().mass,
            gravity: team.gravity(),
            sensors: sensors.clone(),
            quads,
            load: with_blocks(load, shared, lay.n()),
            shared,
            tau,
            air,
            cmd: thrust.to_vec(),
            thrust: thrust.to_vec(),
            t_thrust: 0.0,
            held_thrust: thrust.to_vec(),
            load_accel: [0.0, 0.0, -team.gravity()],
            commanded: false,
            t: None,
            taut: vec![false; lay.n()],
            nis: Vec::new(),
            refused: 0,
            refused_run: 0,
            jump: vec![0.0; lay.n()],
            resets: 0,
        }
    }

    /// The quadrotors' filters.
    pub fn quads(&self) -> &[QuadFilter] {
        &self.quads
    }

    /// The load's filter.
    pub fn load(&self) -> &LoadFilter {
        &self.load
    }

    /// How the load's filter accounts for the errors it shares with the quadrotors'.
    pub fn shared_errors(&self) -> SharedErrors {
        self.shared
    }

    /// Whether each cable was judged taut at the last IMU instant.
    pub fn taut(&self) -> &[bool] {
        &self.taut
    }

    /// The rotor commands sent at `t` (saturated): the thrust model follows them.
    pub fn command(&mut self, t: f64, u: &[f64]) {
        self.advance_thrust(t);
        self.cmd.copy_from_slice(u);
        // Rotors start at their first command (MODEL.md).
        if self.tau.is_none() || !self.commanded {
            self.thrust.copy_from_slice(u);
        }
        self.commanded = true;
    }

    /// The thrust model moved to `t` under the command held since `t_thrust`.
    fn advance_thrust(&mut self, t: f64) {
        let h = t - self.t_thrust;
        if h <= 0.0 {
            return;
        }
        match self.tau {
            Some(tau) => {
                let k = 1.0 - (-h / tau).exp();
                for (f, c) in self.thrust.iter_mut().zip(&self.cmd) {
                    *f += (c - *f) * k;
                }
            }
            None => self.thrust.copy_from_slice(&self.cmd),
        }
        self.t_thrust = t;
    }

    /// Cable `i`'s force on the load, `T_i q_i` (world), as quadrotor `i` feels it: its
    /// thrust less its mass times the felt specific force, turned to the world by its
    /// attitude estimate, plus the drag of the estimated wind on it.
    fn felt(&self, i: usize) -> Felt {
        let f: f64 = self.held_thrust[4 * i..4 * i + 4].iter().sum();
        let m = self.masses[i];
        let (ab, _) = self.quads[i].corrected();
        let body = [-m * ab[0], -m * ab[1], f - m * ab[2]];
        let r = self.quads[i].rotation();
        let mut force = [0, 1, 2].map(|k| r[k][0] * body[0] + r[k][1] * body[1] + r[k][2] * body[2]);
        let (_, v, _, _) = self.quads[i].state_at(self.quads[i].time());
        let (drag, d_w) = drag(self.air.quadrotor_drag, v, self.wind());
        for k in 0..3 {
            force[k] += drag[k];
        }
        let noise = m * m * self.sensors.accel_noise * self.sensors.accel_noise;
        let mut f_c = [0.0; 3 * QUAD_ERROR_LEN];
        let (white, slow) = match self.shared {
            SharedErrors::Counted(_) => {
                let cov = self.quads[i].covariance();
                let diag = |k: usize| {
                    (cov[k * 15 + k] + cov[(k + 1) * 15 + k + 1] + cov[(k + 2) * 15 + k + 2]) / 3.0
                };
                let b2 = body.iter().map(|v| v * v).sum::<f64>();
                // A felt force that jumps between samples (a cable snapping taut) is
                // poorly held over the interval: half the jump counts as white noise.
                let white = noise + self.jump[i] / 4.0;
                // The drag's share: the wind's covariance through the drag's Jacobian.
                let lc = self.load.covariance();
                let mut drag_var = 0.0;
                for a in 0..3 {
                    for b in 0..3 {
                        for c in 0..3 {
                            drag_var += d_w[a * 3 + b] * lc[(6 + b) * 9 + 6 + c] * d_w[a * 3 + c];
                        }
                    }
                }
                let slow = m * m * diag(9) + b2 * diag(6) + (THRUST_STD_REL * f).powi(2) + drag_var / 3.0;
                (white, slow)
            }
            SharedErrors::Consider => {
                // The estimate less the truth in the quadrotor's error (truth less
                // estimate): the attitude error turns the body force, R [body]x dtheta,
                // and the accelerometer bias's error shifts it, -m R db_a.
                let bx = [
                    [0.0, -body[2], body[1]],
                    [body[2], 0.0, -body[0]],
                    [-body[1], body[0], 0.0],
                ];
                let b = QUAD_ERROR_LEN;
                for a in 0..3 {
                    for c in 0..3 {
                        f_c[a * b + 6 + c] = (0..3).map(|k| r[a][k] * bx[k][c]).sum();
                        f_c[a * b + 9 + c] = -m * r[a][c];
                    }
                }
                // A jump the noise does not explain (two independent samples' squared
                // difference is 2 m^2 sigma_a^2 times a chi-square of 3 degrees; beyond
                // JUMP_TEST) counts as white noise in the propagation beyond the noise's
                // mean square, 6 m^2 sigma_a^2: a felt force that moves faster than the
                // trapezoid follows, as a cable snapping taut.
                let jump = self.jump[i];
                let excess = if jump > 2.0 * JUMP_TEST * noise {
                    jump - 6.0 * noise
                } else {
                    0.0
                };
                (noise + excess, 0.0)
            }
        };
        Felt {
            force,
            sample: noise,
            white,
            slow,
            f_w: d_w,
            f_c,
        }
    }

    /// The wind estimate (m/s).
    pub fn wind(&self) -> [f64; 3] {
        let x = self.load.state();
        [x[6], x[7], x[8]]
    }

    /// The load's acceleration from the held samples (gravity, every cable's force as
    /// felt, the load's drag), its Jacobians in the load's velocity, the wind and each
    /// quadrotor's error state (3 x 15 each, for the consider filter), and its variance
    /// per axis from the cables' forces.
    fn load_input(&self) -> LoadInput {
        let x = self.load.state();
        let (dl, dl_w) = drag(self.air.load_drag, [x[3], x[4], x[5]], self.wind());
        let mut a = [0.0, 0.0, -self.gravity];
        let mut a_w = [0.0; 9];
        let mut a_v = [0.0; 9];
        let ml = self.load_mass;
        for k in 0..3 {
            a[k] += dl[k] / ml;
        }
        for (j, (w, v)) in a_w.iter_mut().zip(a_v.iter_mut()).enumerate() {
            *w = dl_w[j] / ml;
            *v = -dl_w[j] / ml;
        }
        let mut var = 0.0;
        // Every cable counts as felt, taut or not: the felt force is the cable's pull
        // plus the felt force's errors either way (a slack cable's pull is zero), where
        // leaving out a cable misjudged slack, as a low pull often is, would drop a
        // newton from the load's acceleration.
        let mut a_c = Vec::new();
        for i in 0..self.layout.n() {
            let felt = self.felt(i);
            for (a, f) in a.iter_mut().zip(&felt.force) {
                *a += f / ml;
            }
            for (w, fw) in a_w.iter_mut().zip(&felt.f_w) {
                *w += fw / ml;
            }
            if self.shared == SharedErrors::Consider {
                // The truth less the estimate: minus the felt force's error.
                a_c.push(felt.f_c.map(|v| -v / ml));
            }
            var += (felt.white + felt.slow) / (ml * ml);
        }
        LoadInput {
            a,
            a_v,
            a_w,
            a_c,
            var,
        }
    }

    /// The IMU samples of every quadrotor at `t`, and the load's cable sensors read at
    /// the same instant (direction and tension per cable, where the load has them).
    pub fn imu(&mut self, t: f64, samples: &[ImuSample], cables: &[(Option<[f64; 3]>, Option<f64>)]) {
        let h = self.t.map_or(0.0, |t0| t - t0);
        let start = (h > 0.0).then(|| self.load_input());
        let consider = self.shared == SharedErrors::Consider;
        if !consider && let Some(input) = &start {
            // The felt forces held over the step.
            self.load.propagate(
                h,
                input.a,
                &input.a_v,
                &input.a_w,
                input.var + LOAD_ACCEL_DENSITY / h,
                self.air.wind_walk * h,
                &[],
            );
        }
        // The quadrotors' covariances at the step's start, for the consider filter's
        // propagation after theirs.
        let start_cov: Vec<Vec<f64>> = if consider && start.is_some() {
            self.quads.iter().map(|q| q.covariance().to_vec()).collect()
        } else {
            Vec::new()
        };
        self.advance_thrust(t);
        self.held_thrust.copy_from_slice(&self.thrust);
        self.t = Some(t);
        let before: Vec<[f64; 3]> = (0..self.layout.n()).map(|i| self.felt(i).force).collect();
        let phis: Vec<[f64; QUAD_ERROR_LEN * QUAD_ERROR_LEN]> = self
            .quads
            .iter_mut()
            .zip(samples)
            .map(|(q, s)| q.imu(t, *s))
            .collect();
        let end = self.load_input();
        if consider && let Some(s0) = &start {
            self.propagate_trapezoid(h, s0, &end, &start_cov, &phis);
        }
        for (i, phi) in phis.iter().enumerate() {
            self.load.carry(i, phi);
        }
        // The felt force's jump over the step; at the first sample there was no felt
        // force before it (the quadrotors held no sample), so nothing jumped.
        for (i, b) in before.iter().enumerate() {
            let f = self.felt(i).force;
            self.jump[i] = if start.is_some() {
                (0..3).map(|k| (f[k] - b[k]).powi(2)).sum()
            } else {
                0.0
            };
        }
        self.load_accel = end.a;
        self.cables(t, cables);
    }

    /// The consider filter's step over `h`: the load's acceleration the mean of the
    /// step's ends (`s0` and `s1`, the trapezoid, as the quadrotors' filters take their
    /// samples), its Jacobian in each quadrotor's error state at the step's start
    /// `(J_0 + J_1 Phi) / 2` (`Phi` that quadrotor's transition, `start_cov` its
    /// covariance then).
    fn propagate_trapezoid(
        &mut self,
        h: f64,
        s0: &LoadInput,
        s1: &LoadInput,
        start_cov: &[Vec<f64>],
        phis: &[[f64; QUAD_ERROR_LEN * QUAD_ERROR_LEN]],
    ) {
        const B: usize = QUAD_ERROR_LEN;
        let mean = |a: &[f64; 9], b: &[f64; 9]| -> [f64; 9] { std::array::from_fn(|k| 0.5 * (a[k] + b[k])) };
        let jacs: Vec<[f64; 3 * B]> = (0..s0.a_c.len())
            .map(|i| {
                let (j0, j1, phi) = (&s0.a_c[i], &s1.a_c[i], &phis[i]);
                std::array::from_fn(|e| {
                    let (r, c) = (e / B, e % B);
                    0.5 * (j0[e] + (0..B).map(|k| j1[r * B + k] * phi[k * B + c]).sum::<f64>())
                })
            })
            .collect();
        let consider: Vec<Consider> = jacs
            .iter()
            .enumerate()
            .map(|(i, jac)| Consider {
                block: i,
                cov: &start_cov[i],
                jac,
            })
            .collect();
        self.load.propagate(
            h,
            std::array::from_fn(|k| 0.5 * (s0.a[k] + s1.a[k])),
            &mean(&s0.a_v, &s1.a_v),
            &mean(&s0.a_w, &s1.a_w),
            0.5 * (s0.var + s1.var),
            self.air.wind_walk * h,
            &consider,
        );
    }

    /// Where each taut cable puts the load: quadrotor `i`'s position estimate minus the
    /// cable's stretched length `L_i + T_i / K_i` along its direction.
    fn cables(&mut self, t: f64, sensed: &[(Option<[f64; 3]>, Option<f64>)]) {
        let n = self.layout.n();
        // A quadrotor's position error (and its attitude's and bias's share of the felt
        // force) changes little between fixes and decays over a few, so successive cable
        // updates share it: the consider filter carries it, or its covariance is counted
        // `cable_share` times (`position` the share of the position's covariance in the
        // noise: the consider filter reads it from the block instead).
        let consider = self.shared == SharedErrors::Consider;
        let (shared, position) = match self.shared {
            SharedErrors::Consider => (1.0, 0.0),
            SharedErrors::Counted(c) => (c, 1.0),
        };
        let (mut accepted, mut refused) = (0, 0);
        let mut placed = [0.0; 3];
        let mut velocity = [0.0; 3];
        let mut refused_at: Vec<[f64; 3]> = Vec::new();
        for i in 0..n {
            let Felt {
                force,
                sample,
                white,
                slow,
                f_w,
                f_c,
            } = self.felt(i);
            // The consider filter's cable update reads the force at this instant: its white
            // error is the sample's noise (a jump between samples is the propagation's).
            let white = if consider { sample } else { white };
            let felt = force.iter().map(|v| v * v).sum::<f64>().sqrt();
            let (dir_sensed, tension_sensed) = sensed
                .get(i)
                .map_or((false, false), |s| (s.0.is_some(), s.1.is_some()));
            let (direction, dir_var_white, dir_var_slow) = match sensed.get(i).and_then(|s| s.0) {
                Some(d) => (
                    d,
                    self.sensors
                        .load
                        .and_then(|l| l.cable_direction_noise)
                        .unwrap_or(0.0)
                        .powi(2),
                    0.0,
                ),
                None if felt > 1e-9 => (
                    force.map(|v| v / felt),
                    white / (felt * felt),
                    slow / (felt * felt),
                ),
                None => ([0.0, 0.0, 1.0], f64::INFINITY, 0.0),
            };
            let (tension, t_var_white, t_var_slow) = match sensed.get(i).and_then(|s| s.1) {
                Some(tn) => (
                    tn,
                    self.sensors
                        .load
                        .and_then(|l| l.tension_noise)
                        .unwrap_or(0.0)
                        .powi(2),
                    0.0,
                ),
                None => (felt, white, slow),
            };
            // The consider filter's felt pull also errs by its quadrotor's error state
            // (the accelerometer bias chiefly, while its filter still finds it): its
            // variance along the pull, `q^T F_c C F_c^T q`, counts in the taut test.
            let t_var_considered = if consider && !tension_sensed {
                let b15 = QUAD_ERROR_LEN;
                let fq: Vec<f64> = (0..b15)
                    .map(|c| (0..3).map(|a| direction[a] * f_c[a * b15 + c]).sum())
                    .collect();
                let cq = self.quads[i].covariance();
                (0..b15)
                    .map(|r| fq[r] * (0..b15).map(|c| cq[r * b15 + c] * fq[c]).sum::<f64>())
                    .sum()
            } else {
                0.0
            };
            let sigma_t = (t_var_white + t_var_slow + t_var_considered).sqrt();
            // Taut: a pull well above the felt force's noise, and the estimates not clearly
            // closer than the cable's length (drag or a gust felt as a pull on a cable
            // slack by more than SLACK_GAP of its length fails the second test; a tighter
            // test would lock a drifting estimate out of the cables that would correct it).
            let (p, _, _, _) = self.quads[i].state_at(t);
            let xl = self.load.state();
            let apart = (0..3).map(|k| (p[k] - xl[k]).powi(2)).sum::<f64>().sqrt();
            let (cq, cl) = (self.quads[i].covariance(), self.load.covariance());
            let spread = ((0..3).map(|k| cq[k * 15 + k] + cl[k * 9 + k]).sum::<f64>() / 3.0).sqrt();
            self.taut[i] = tension > 5.0 * sigma_t
                && tension > 1e-3
                && dir_var_white.is_finite()
                && apart > self.lengths[i] * (1.0 - SLACK_GAP) - 3.0 * spread;
            let len = self.lengths[i] + tension / self.stiffness[i];
            if !self.taut[i] {
                // A cable not judged taut still bounds the load: no farther from its
                // quadrotor than its stretched length. An estimate clearly beyond
                // (3 sigma) is brought back to it.
                let u = [0, 1, 2].map(|k| (xl[k] - p[k]) / apart.max(1e-9));
                let mut var = t_var_white / (self.stiffness[i] * self.stiffness[i]);
                let mut beyond = var;
                for a in 0..3 {
                    for b in 0..3 {
                        var += shared * position * u[a] * cq[a * 15 + b] * u[b];
                        beyond += u[a] * (shared * cq[a * 15 + b] + cl[a * 9 + b]) * u[b];
                    }
                }
                if apart > len + 3.0 * beyond.sqrt() {
                    let block = consider.then(|| (i, self.quads[i].covariance()));
                    self.load.range(p, len, var, f64::INFINITY, block);
                }
                continue;
            }
            // A unit direction from a noisy force lies short of the true one along
            // itself by half its squared angle: of mean `dv` (the direction's variance
            // per perpendicular axis: the sample's noise and the quadrotor's error
            // state through the felt force, `F_c C F_c^T` across the pull, over the
            // pull squared; or the sensor's) and variance `dv^2`. The consider filter's
            // along-cable noise is its most precise, so that bias would sit the load
            // low: it is taken out, and its spread counted. While a quadrotor's filter
            // still finds its accelerometer's bias (0.05 m/s^2 turns a 1.8 N pull by
            // 0.02 rad) its share is the larger. The counted filter's along-cable noise
            // holds the count's slow errors and the thrust model's, far above it, and
            // its other choices were measured without it (BENCHMARKS.md gives both), so
            // it is left as it is.
            // The biases' share `db` of it persists over many updates (a quadrotor's
            // filter finds its accelerometer's bias over a second), so its spread `db^2`
            // counts `shortening_share` times.
            let (dv, db) = match (consider, dir_sensed) {
                (false, _) => (0.0, 0.0),
                (true, true) => (dir_var_white, 0.0),
                (true, false) => {
                    let c = self.quads[i].covariance();
                    let db = 0.5 * across_bias(&f_c, c, direction) / (felt * felt);
                    ((sample + 0.5 * across(&f_c, c, direction)) / (felt * felt), db)
                }
            };
            let shortening_spread = dv * dv + (shortening_share(&self.sensors) - 1.0) * db * db;
            let z = [0, 1, 2].map(|k| p[k] - len * (1.0 - dv) * direction[k]);
            let cov = self.quads[i].covariance();
            let kk = self.stiffness[i] * self.stiffness[i];
            let mut noise = [0.0; 9];
            for a in 0..3 {
                for b in 0..3 {
                    let qq = direction[a] * direction[b];
                    let perp = if a == b { 1.0 } else { 0.0 } - qq;
                    noise[a * 3 + b] = shared
                        * (position * cov[a * 15 + b]
                            + len * len * dir_var_slow * perp
                            + t_var_slow / kk * qq)
                        + len * len * dir_var_white * perp
                        + t_var_white / kk * qq
                        + len * len * shortening_spread * qq;
                }
            }
            // dz/dw = -(d(len q)/dF) dF/dw, d(len q)/dF = q q^T / K + len (I - q q^T) / |F|
            // for the parts the accelerometer gives (a sensor's part does not move with w),
            // and for the consider filter the same through the felt force's error in the
            // quadrotor's error state, beside the position estimate's own: z less the
            // truth is -dp - D dF.
            let mut z_w = [0.0; 9];
            let b15 = QUAD_ERROR_LEN;
            let mut z_c = [0.0; 3 * QUAD_ERROR_LEN];
            for a in 0..3 {
                z_c[a * b15 + a] = -1.0;
            }
            for a in 0..3 {
                for b in 0..3 {
                    let qq = direction[a] * direction[b];
                    let perp = if a == b { 1.0 } else { 0.0 } - qq;
                    let dg = if tension_sensed {
                        0.0
                    } else {
                        qq / self.stiffness[i]
                    } + if dir_sensed {
                        0.0
                    } else {
                        len * perp / felt.max(1e-9)
                    };
                    for c in 0..3 {
                        z_w[a * 3 + c] -= dg * f_w[b * 3 + c];
                    }
                    if consider {
                        for c in 0..b15 {
                            z_c[a * b15 + c] -= dg * f_c[b * b15 + c];
                        }
                    }
                }
            }
            let block = consider.then(|| Consider {
                block: i,
                cov: self.quads[i].covariance(),
                jac: &z_c,
            });
            match self.load.cable(z, &z_w, &noise, CABLE_GATE, block) {
                Some(nis) => {
                    accepted += 1;
                    self.nis.push(NisRecord {
                        t,
                        filter: n,
                        kind: "cable",
                        nis,
                        dof: 3,
                    })
                }
                None => {
                    refused += 1;
                    self.refused += 1;
                    let (_, v, _, _) = self.quads[i].state_at(t);
                    for k in 0..3 {
                        placed[k] += z[k];
                        velocity[k] += v[k];
                    }
                    refused_at.push(z);
                }
            }
        }
        // Every taut cable refused for RESET_AFTER in a row, at least two of them agreeing
        // within RESET_AGREE: the load's estimate is lost (its covariance too small to
        // take the cables back). It restarts where those cables put it, moving with their
        // quadrotors, with a wide prior. One cable alone may be a slack one misjudged.
        let c = refused as f64;
        let mean = placed.map(|v| v / c.max(1.0));
        let agree = refused >= 2
            && refused_at.iter().all(|z: &[f64; 3]| {
                (0..3).map(|k| (z[k] - mean[k]).powi(2)).sum::<f64>().sqrt() < RESET_AGREE
            });
        self.refused_run = if agree && accepted == 0 {
            self.refused_run + 1
        } else {
            0
        };
        if self.refused_run as f64 >= RESET_AFTER * self.sensors.imu_rate {
            let wind = self.wind();
            let fresh = LoadFilter::new(
                t,
                mean,
                velocity.map(|v| v / c),
                [
                    RESET_POSITION_STD,
                    RESET_VELOCITY_STD,
                    self.air.wind_prior.min(RESET_WIND_STD),
                    self.air.vertical_wind_prior.min(RESET_WIND_STD),
                ],
                self.load.keep(),
            )
            .with_wind(wind);
            self.load = with_blocks(fresh, self.shared, n);
            self.refused_run = 0;
            self.resets += 1;
        }
    }

    /// Quadrotor `i`'s fix taken at `t_taken`, arriving now.
    pub fn fix(&mut self, i: usize, t_taken: f64, fix: &Fix) {
        let s = &self.sensors;
        let sigma = [s.fix_position_noise, s.fix_attitude_noise, s.fix_velocity_noise];
        if let Some((nis, dof)) = self.quads[i].fix(t_taken, fix, sigma, self.load.cross_mut(i)) {
            self.nis.push(NisRecord {
                t: t_taken,
                filter: i,
                kind: "fix",
                nis,
                dof,
            });
        }
    }

    /// The load's position fix taken at `t_taken`, arriving now.
    pub fn load_fix(&mut self, t_taken: f64, z: [f64; 3]) {
        let s = self.sensors.load.map_or(1.0, |l| l.fix_position_noise);
        let mut noise = [0.0; 9];
        for k in 0..3 {
            noise[k * 4] = s * s;
        }
        if let Some(nis) = self.load.position(t_taken, z, &noise, f64::INFINITY) {
            self.nis.push(NisRecord {
                t: t_taken,
                filter: self.layout.n(),
                kind: "fix",
                nis,
                dof: 3,
            });
        }
    }

    /// The estimated state at `t` (at or after the last IMU instant: extrapolated with
    /// the held samples), into `x` (a state vector).
    pub fn estimate(&self, t: f64, x: &mut [f64]) {
        let lay = self.layout;
        for (i, f) in self.quads.iter().enumerate() {
            let (p, v, q, w) = f.state_at(t);
            x[lay.quad_position(i)].copy_from_slice(&p);
            x[lay.quad_quaternion(i)].copy_from_slice(&q);
            x[lay.quad_velocity(i)].copy_from_slice(&v);
            x[lay.quad_rate(i)].copy_from_slice(&w);
        }
        let s = self.load.state();
        let dt = (t - self.t.unwrap_or(t)).max(0.0);
        let a = self.load_accel;
        for k in 0..3 {
            x[lay.load_position().start + k] = s[k] + s[3 + k] * dt + 0.5 * a[k] * dt * dt;
            x[lay.load_velocity().start + k] = s[3 + k] + a[k] * dt;
        }
    }

    /// Three standard deviations of every error-state entry (`12 n + 6`, MODEL.md's
    /// error-state order), into `out`; a rate's includes the gyroscope's noise.
    pub fn sigma3(&self, out: &mut [f64]) {
        let n = self.layout.n();
        for (i, f) in self.quads.iter().enumerate() {
            let c = f.covariance();
            let sd = |k: usize| 3.0 * c[k * 15 + k].max(0.0).sqrt();
            for k in 0..3 {
                out[12 * i + k] = sd(k);
                out[12 * i + 3 + k] = sd(6 + k);
                out[12 * i + 6 + k] = sd(3 + k);
                out[12 * i + 9 + k] =
                    3.0 * (c[(12 + k) * 15 + 12 + k].max(0.0) + self.sensors.gyro_noise.powi(2)).sqrt();
            }
        }
        let c = self.load.covariance();
        for k in 0..6 {
            out[12 * n + k] = 3.0 * c[k * LOAD_STATE_LEN + k].max(0.0).sqrt();
        }
    }

    /// Each filter's NEES against the truth `x` and the true biases (`biases(i)`): the
    /// quadrotors' (15 degrees of freedom) then the load's (6).
    pub fn nees(&self, x: &[f64], biases: impl Fn(usize) -> ([f64; 3], [f64; 3])) -> Vec<f64> {
        let lay = self.layout;
        let mut out: Vec<f64> = self
            .quads
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let q: [f64; 4] = x[lay.quad_quaternion(i)].try_into().expect("4");
                let (ba, bg) = biases(i);
                let e = f.error(&x[lay.quad_position(i)], &x[lay.quad_velocity(i)], q, ba, bg);
                f.nees(&e)
            })
            .collect();
        out.push(self.load.nees(&x[lay.load_position()], &x[lay.load_velocity()]));
        out
    }
}

/// The load's acceleration as [`TeamEstimator::load_input`] gives it.
struct LoadInput {
    a: [f64; 3],
    a_v: [f64; 9],
    a_w: [f64; 9],
    a_c: Vec<[f64; 3 * QUAD_ERROR_LEN]>,
    var: f64,
}

/// `load` with a consider block per quadrotor (`n`) when the shared errors are carried.
fn with_blocks(load: LoadFilter, shared: SharedErrors, n: usize) -> LoadFilter {
    match shared {
        SharedErrors::Consider => load.with_consider(n),
        SharedErrors::Counted(_) => load,
    }
}

/// The variance across a unit direction `q` of a force whose error is `F_c e`, `e` of
/// covariance `c` (15 x 15): the trace of `F_c c F_c^T` less its entry along `q` (the
/// sum over the two perpendicular axes).
fn across(f_c: &[f64; 3 * QUAD_ERROR_LEN], c: &[f64], q: [f64; 3]) -> f64 {
    const B: usize = QUAD_ERROR_LEN;
    let mut m = [0.0; 9];
    for a in 0..3 {
        let row: [f64; B] = std::array::from_fn(|j| (0..B).map(|k| f_c[a * B + k] * c[k * B + j]).sum());
        for b in 0..3 {
            m[a * 3 + b] = (0..B).map(|k| row[k] * f_c[b * B + k]).sum();
        }
    }
    let along: f64 = (0..3)
        .map(|a| (0..3).map(|b| q[a] * m[a * 3 + b] * q[b]).sum::<f64>())
        .sum();
    m[0] + m[4] + m[8] - along
}

/// [`across`] for the accelerometer bias's share alone (the error state's `db_a`).
fn across_bias(f_c: &[f64; 3 * QUAD_ERROR_LEN], c: &[f64], q: [f64; 3]) -> f64 {
    let mut bias_only = [0.0; 3 * QUAD_ERROR_LEN];
    for a in 0..3 {
        for k in 9..12 {
            bias_only[a * QUAD_ERROR_LEN + k] = f_c[a * QUAD_ERROR_LEN + k];
        }
    }
    across(&bias_only, c, q)
}

/// A starting estimate drawn about the truth `x0` from the filters' priors: every
/// position off by `N(0, initial_position_std^2)` per axis, velocities by
/// [`PRIOR_VELOCITY_STD`], attitudes by [`PRIOR_ATTITUDE_STD`] (body frame).
pub fn drawn_start(
    layout: Layout,
    sensors: &Sensors,
    x0: &[f64],
    rng: &mut crate::math::SplitMix64,
) -> Vec<f64> {
    use crate::math::normal;
    let mut x = x0.to_vec();
    let mut add = |x: &mut [f64], r: std::ops::Range<usize>, s: f64| {
        for v in &mut x[r] {
            *v += s * normal(rng);
        }
    };
    for i in 0..layout.n() {
        add(&mut x, layout.quad_position(i), sensors.initial_position_std);
        add(&mut x, layout.quad_velocity(i), PRIOR_VELOCITY_STD);
    }
    add(&mut x, layout.load_position(), sensors.initial_position_std);
    add(&mut x, layout.load_velocity(), PRIOR_VELOCITY_STD);
    for i in 0..layout.n() {
        let r = layout.quad_quaternion(i);
        let q: [f64; 4] = x[r.clone()].try_into().expect("4");
        let d = [0; 3].map(|_| PRIOR_ATTITUDE_STD * normal(rng));
        x[r].copy_from_slice(&crate::math::quat_normalize(quat_mul(
            q,
            crate::math::quat_exp(d),
        )));
    }
    x
}
