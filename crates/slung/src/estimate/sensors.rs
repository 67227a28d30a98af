//! The sensors' measurements drawn from the true state (MODEL.md's models): the
//! accelerometer's specific force in the body frame and the gyroscope's rate, both with
//! biases that walk; position fixes; the load's fix, cable directions and tensions.
//! Every sensor of every quadrotor draws from its own stream of the flight's seed.

use super::{FixKind, Sensors};
use crate::dynamics::Layout;
use crate::math::normal;
use crate::math::{SplitMix64, quat_exp, quat_mul, quat_normalize, quat_to_matrix};
use crate::model::Team;

/// One IMU sample of a quadrotor.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuSample {
    /// Specific force in the body frame (m/s^2).
    pub accel: [f64; 3],
    /// Body rate (rad/s).
    pub gyro: [f64; 3],
}

/// A quadrotor's position fix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fix {
    /// Motion capture.
    Mocap {
        /// m.
        position: [f64; 3],
        /// Unit quaternion w x y z.
        attitude: [f64; 4],
    },
    /// GNSS.
    Gnss {
        /// m.
        position: [f64; 3],
        /// m/s, world frame.
        velocity: [f64; 3],
    },
}

/// The streams, one per sensor and quadrotor.
#[derive(Clone, Copy)]
enum Tag {
    Accel = 1,
    Gyro,
    AccelWalk,
    GyroWalk,
    AccelStart,
    GyroStart,
    Fix,
    LoadFix,
    Direction,
    Tension,
    Estimate,
}

/// A seeded stream for `tag` and quadrotor `quad` (separate from the flight's streams).
fn stream(seed: u64, tag: Tag, quad: usize) -> SplitMix64 {
    let mix = seed ^ (0xA5u64 << 56) ^ ((tag as u64) << 48) ^ ((quad as u64 + 1) << 24);
    SplitMix64(SplitMix64(mix).next_u64())
}

fn draw3(rng: &mut SplitMix64, s: f64) -> [f64; 3] {
    [0; 3].map(|_| s * normal(rng))
}

/// The sensors of a run, with their biases and random streams.
#[derive(Clone, Debug)]
pub struct SensorModel {
    sensors: Sensors,
    layout: Layout,
    accel_bias: Vec<[f64; 3]>,
    gyro_bias: Vec<[f64; 3]>,
    rngs: Vec<[SplitMix64; 6]>,
    load_rngs: [SplitMix64; 2],
    estimate_rng: SplitMix64,
    t_walk: f64,
}

impl SensorModel {
    /// The sensors of `sensors` on a team of layout `layout`, drawn from `seed`:
    /// initial biases from their standard deviations.
    pub fn new(sensors: &Sensors, layout: Layout, seed: u64) -> Self {
        let n = layout.n();
        let mut accel_bias = Vec::with_capacity(n);
        let mut gyro_bias = Vec::with_capacity(n);
        let mut rngs = Vec::with_capacity(n);
        for i in 0..n {
            accel_bias.push(draw3(&mut stream(seed, Tag::AccelStart, i), sensors.accel_bias));
            gyro_bias.push(draw3(&mut stream(seed, Tag::GyroStart, i), sensors.gyro_bias));
            rngs.push(
                [
                    Tag::Accel,
                    Tag::Gyro,
                    Tag::AccelWalk,
                    Tag::GyroWalk,
                    Tag::Fix,
                    Tag::Direction,
                ]
                .map(|t| stream(seed, t, i)),
            );
        }
        Self {
            sensors: sensors.clone(),
            layout,
            accel_bias,
            gyro_bias,
            rngs,
            load_rngs: [stream(seed, Tag::LoadFix, n), stream(seed, Tag::Tension, n)],
            estimate_rng: stream(seed, Tag::Estimate, n),
            t_walk: 0.0,
        }
    }

    /// Quadrotor `i`'s true accelerometer and gyroscope biases now.
    pub fn biases(&self, i: usize) -> ([f64; 3], [f64; 3]) {
        (self.accel_bias[i], self.gyro_bias[i])
    }

    /// The stream the estimator's starting error is drawn from.
    pub fn estimate_rng(&mut self) -> &mut SplitMix64 {
        &mut self.estimate_rng
    }

    /// Every quadrotor's IMU sample at `t`, from the state `x` and its derivative `dx`
    /// (the true accelerations, cables and drag included); the biases first walk from
    /// the previous sample's time.
    pub fn imu(&mut self, t: f64, gravity: f64, x: &[f64], dx: &[f64]) -> Vec<ImuSample> {
        let h = (t - self.t_walk).max(0.0);
        self.t_walk = t;
        let s = &self.sensors;
        (0..self.layout.n())
            .map(|i| {
                let r = &mut self.rngs[i];
                let wa = draw3(&mut r[2], s.accel_bias_walk * h.sqrt());
                let wg = draw3(&mut r[3], s.gyro_bias_walk * h.sqrt());
                for k in 0..3 {
                    self.accel_bias[i][k] += wa[k];
                    self.gyro_bias[i][k] += wg[k];
                }
                let q = self.layout.quad_quaternion(i);
                let rot = quat_to_matrix([x[q.start], x[q.start + 1], x[q.start + 2], x[q.start + 3]]);
                let dv = &dx[self.layout.quad_velocity(i)];
                let world = [dv[0], dv[1], dv[2] + gravity];
                let na = draw3(&mut r[0], s.accel_noise);
                let ng = draw3(&mut r[1], s.gyro_noise);
                let w = &x[self.layout.quad_rate(i)];
                let accel = [0, 1, 2].map(|k| {
                    rot[0][k] * world[0]
                        + rot[1][k] * world[1]
                        + rot[2][k] * world[2]
                        + self.accel_bias[i][k]
                        + na[k]
                });
                let gyro = [0, 1, 2].map(|k| w[k] + self.gyro_bias[i][k] + ng[k]);
                ImuSample { accel, gyro }
            })
            .collect()
    }

    /// Quadrotor `i`'s fix of the state `x` (dropouts are the caller's).
    pub fn fix(&mut self, i: usize, x: &[f64]) -> Fix {
        let s = &self.sensors;
        let r = &mut self.rngs[i][4];
        let p = &x[self.layout.quad_position(i)];
        let np = draw3(r, s.fix_position_noise);
        let position = [0, 1, 2].map(|k| p[k] + np[k]);
        match s.fix {
            FixKind::Mocap => {
                let q = &x[self.layout.quad_quaternion(i)];
                let attitude = quat_normalize(quat_mul(
                    [q[0], q[1], q[2], q[3]],
                    quat_exp(draw3(r, s.fix_attitude_noise)),
                ));
                Fix::Mocap { position, attitude }
            }
            FixKind::Gnss => {
                let v = &x[self.layout.quad_velocity(i)];
                let nv = draw3(r, s.fix_velocity_noise);
                Fix::Gnss {
                    position,
                    velocity: [0, 1, 2].map(|k| v[k] + nv[k]),
                }
            }
        }
    }

    /// The load's position fix.
    pub fn load_fix(&mut self, x: &[f64]) -> [f64; 3] {
        let noise = self.sensors.load.map_or(0.0, |l| l.fix_position_noise);
        let p = &x[self.layout.load_position()];
        let n = draw3(&mut self.load_rngs[0], noise);
        [0, 1, 2].map(|k| p[k] + n[k])
    }

    /// Cable `i`'s measured direction (unit, from the load to the quadrotor) and
    /// tension, each when the load carries that sensor.
    pub fn cable(
        &mut self,
        team: &Team,
        i: usize,
        x: &[f64],
        tensions: &[f64],
    ) -> (Option<[f64; 3]>, Option<f64>) {
        let Some(load) = self.sensors.load else {
            return (None, None);
        };
        let direction = load.cable_direction_noise.map(|s| {
            let p = &x[self.layout.quad_position(i)];
            let (a, _) = team.anchor(x, i);
            let d = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
            let u = d.map(|v| v / len);
            let q = quat_exp(draw3(&mut self.rngs[i][5], s));
            let r = quat_to_matrix(q);
            [0, 1, 2].map(|k| r[k][0] * u[0] + r[k][1] * u[1] + r[k][2] * u[2])
        });
        let tension = load
            .tension_noise
            .map(|s| tensions[i] + s * normal(&mut self.load_rngs[1]));
        (direction, tension)
    }
}
