//! The sensors and the estimator inside the flight loop: IMU instants, fixes taken
//! and delivered a latency later, dropouts, the estimate the controller reads, and the
//! estimator's record at every sample.

use super::{Flight, Wind};
use crate::estimate::{AirModel, Fix, FixKind, SensorModel, Sensors, TeamEstimator, drawn_start};
use crate::model::Team;
use crate::sim::{EstimateLog, Measurement};
use std::collections::VecDeque;

/// A fix in flight to the estimator.
enum Pending {
    Quad(usize, Fix),
    Load([f64; 3]),
}

pub(super) struct Sensing {
    model: SensorModel,
    est: TeamEstimator,
    sensors: Sensors,
    k_imu: u64,
    k_fix: u64,
    k_load: u64,
    /// `(delivery time, time taken, fix)`, in delivery order (one latency for all).
    pending: VecDeque<(f64, f64, Pending)>,
    log: EstimateLog,
    t_final: f64,
}

/// How much faster than the gusts the load's filter lets its wind estimate wander. The
/// wind state also takes up what the drag model misses (a gust's share on each
/// quadrotor, the quadratic law's linearisation); over 100 outdoor catches
/// (scenarios/flight/outdoor.toml's wind, the digital LQR with integral action) the
/// factor gave 51 % caught at 1, 71 % at 16, 88 % at 64, 92 % at 256 and 1 % at 1024;
/// 64 keeps a factor of 16 from the cliff.
pub const WIND_WALK_FACTOR: f64 = 64.0;

/// What the estimator knows of a flight's air: its drag coefficients; the wind's random
/// walk from its gusts (an Ornstein-Uhlenbeck gust of deviation `s` and time `T`
/// diffuses at `2 s^2 / T`, at least 0.01 (m/s)^2/s) times [`WIND_WALK_FACTOR`]; a 5 m/s prior on each horizontal
/// axis of the wind itself, which the load's filter estimates, and the gusts' deviation
/// (at least 0.5 m/s) on the vertical one, where wind has no mean. No drag: no wind to
/// know.
pub fn air_model(wind: &Wind) -> AirModel {
    if wind.quadrotor_drag == 0.0 && wind.load_drag == 0.0 {
        return AirModel::default();
    }
    let walk = if wind.gust > 0.0 {
        2.0 * wind.gust * wind.gust / wind.gust_time
    } else {
        0.0
    };
    AirModel {
        quadrotor_drag: wind.quadrotor_drag,
        load_drag: wind.load_drag,
        wind_walk: WIND_WALK_FACTOR * walk.max(0.01),
        wind_prior: 5.0,
        vertical_wind_prior: wind.gust.max(0.5),
        gusts: wind.gust > 0.0,
    }
}

fn eps(t: f64) -> f64 {
    1e-12 * (1.0 + t.abs())
}

impl Sensing {
    /// The sensors of `flight` on `team` from the true start `x0`; the estimate starts
    /// drawn about it from the filters' priors.
    pub(super) fn new(team: &Team, sensors: &Sensors, flight: &Flight, x0: &[f64], t_final: f64) -> Self {
        let lay = team.layout();
        let mut model = SensorModel::new(sensors, lay, flight.seed);
        let start = drawn_start(lay, sensors, x0, model.estimate_rng());
        let est = TeamEstimator::new(
            team,
            sensors,
            &start,
            &vec![0.0; lay.input_len()],
            flight.motor_time_constant,
            air_model(&flight.wind),
        );
        Self {
            model,
            est,
            sensors: sensors.clone(),
            k_imu: 0,
            k_fix: 0,
            k_load: 0,
            pending: VecDeque::new(),
            log: EstimateLog::default(),
            t_final,
        }
    }

    fn imu_time(&self, k: u64) -> f64 {
        k as f64 / self.sensors.imu_rate
    }
    fn fix_time(&self, k: u64) -> f64 {
        k as f64 / self.sensors.fix_rate
    }
    fn load_time(&self, k: u64) -> f64 {
        match self.sensors.load {
            Some(l) if l.fix_rate > 0.0 => k as f64 / l.fix_rate,
            _ => f64::INFINITY,
        }
    }

    /// The next instant the sensors need the integrator to stop at.
    pub(super) fn next_stop(&self) -> f64 {
        let within = |t: f64| {
            if t <= self.t_final + eps(self.t_final) {
                t
            } else {
                f64::INFINITY
            }
        };
        [
            within(self.imu_time(self.k_imu)),
            within(self.fix_time(self.k_fix)),
            within(self.load_time(self.k_load)),
            self.pending.front().map_or(f64::INFINITY, |p| p.0),
        ]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
    }

    fn record(&mut self, t: f64, sensor: &'static str, quad: Option<usize>, values: Vec<f64>) {
        if self.sensors.log {
            self.log.measurements.push(Measurement {
                t,
                sensor,
                quad,
                values,
            });
        }
    }

    /// Fixes taken at `t` from the true state `x` (queued), then every fix due by `t`
    /// handed to the estimator.
    pub(super) fn fixes(&mut self, t: f64, x: &[f64]) {
        let latency = self.sensors.fix_latency;
        while self.fix_time(self.k_fix) <= t + eps(t) {
            for i in 0..self.est.quads().len() {
                if self.sensors.dropped(i, t) {
                    continue;
                }
                let fix = self.model.fix(i, x);
                let values = match fix {
                    Fix::Mocap { position, attitude } => position.iter().chain(&attitude).copied().collect(),
                    Fix::Gnss { position, velocity } => position.iter().chain(&velocity).copied().collect(),
                };
                let name = match self.sensors.fix {
                    FixKind::Mocap => "mocap",
                    FixKind::Gnss => "gnss",
                };
                self.record(t, name, Some(i), values);
                self.pending.push_back((t + latency, t, Pending::Quad(i, fix)));
            }
            self.k_fix += 1;
        }
        while self.load_time(self.k_load) <= t + eps(t) {
            let z = self.model.load_fix(x);
            self.record(t, "load_fix", None, z.to_vec());
            self.pending.push_back((t + latency, t, Pending::Load(z)));
            self.k_load += 1;
        }
        while self.pending.front().is_some_and(|p| p.0 <= t + eps(t)) {
            let (_, taken, fix) = self.pending.pop_front().expect("checked");
            match fix {
                Pending::Quad(i, f) => self.est.fix(i, taken, &f),
                Pending::Load(z) => self.est.load_fix(taken, z),
            }
        }
    }

    /// Whether an IMU sample is due at `t`.
    pub(super) fn imu_due(&self, t: f64) -> bool {
        self.imu_time(self.k_imu) <= t + eps(t)
    }

    /// The IMU samples at `t` from the true state `x`, its derivative `dx` and the
    /// cables' tensions, with the load's cable sensors read at the same instant.
    pub(super) fn imu(&mut self, t: f64, team: &Team, x: &[f64], dx: &[f64], tensions: &[f64]) {
        let samples = self.model.imu(t, team.gravity(), x, dx);
        let cables: Vec<_> = (0..team.n())
            .map(|i| self.model.cable(team, i, x, tensions))
            .collect();
        if self.sensors.log {
            for (i, s) in samples.iter().enumerate() {
                self.record(
                    t,
                    "imu",
                    Some(i),
                    s.accel.iter().chain(&s.gyro).copied().collect(),
                );
            }
            for (i, (d, tn)) in cables.iter().enumerate() {
                if let Some(d) = d {
                    self.record(t, "cable_direction", Some(i), d.to_vec());
                }
                if let Some(tn) = tn {
                    self.record(t, "tension", Some(i), vec![*tn]);
                }
            }
        }
        self.est.imu(t, &samples, &cables);
        self.k_imu += 1;
    }

    /// The estimate at `t`, into `z`.
    pub(super) fn estimate(&self, t: f64, z: &mut [f64]) {
        self.est.estimate(t, z);
    }

    /// The command sent at `t`.
    pub(super) fn command(&mut self, t: f64, u: &[f64]) {
        self.est.command(t, u);
    }

    /// The sample at `t` of the true state `x`: the estimate, its 3-sigma bounds, and
    /// each filter's NEES (NaN when `t` is not an IMU instant, where the filters are).
    pub(super) fn sample(&mut self, t: f64, team: &Team, x: &[f64]) {
        let lay = team.layout();
        let mut z = vec![0.0; lay.state_len()];
        self.est.estimate(t, &mut z);
        self.log.estimates.extend_from_slice(&z);
        let mut s = vec![0.0; lay.error_len()];
        self.est.sigma3(&mut s);
        self.log.sigma3.extend_from_slice(&s);
        self.log.wind.push(self.est.wind());
        let at_filter = self
            .est
            .quads()
            .first()
            .is_some_and(|q| (q.time() - t).abs() <= eps(t));
        if at_filter {
            let nees = self.est.nees(x, |i| self.model.biases(i));
            self.log.nees.extend(nees);
        } else {
            self.log.nees.extend(std::iter::repeat_n(f64::NAN, lay.n() + 1));
        }
    }

    /// The estimator's record of the run.
    pub(super) fn finish(self) -> EstimateLog {
        let final_biases = (0..self.est.quads().len())
            .map(|i| {
                let (ba, bg) = self.model.biases(i);
                let (ea, eg) = self.est.quads()[i].biases();
                [ba, bg, ea, eg]
            })
            .collect();
        EstimateLog {
            nis: self.est.nis,
            refused: self.est.refused,
            final_biases,
            ..self.log
        }
    }
}
