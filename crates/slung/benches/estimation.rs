//! The estimator's cost: one IMU step of the team's estimator for paper3 (three
//! quadrotor filters propagated, the load's filter propagated and corrected by three
//! taut cables) in still air (the load's filter carrying the quadrotors' errors as
//! consider states) and in wind (counting them), and one motion-capture fix. Run with
//! `cargo bench -p slung --bench estimation`.

use divan::{Bencher, black_box};
use slung::estimate::{AirModel, Fix, ImuSample, SensorModel, Sensors, TeamEstimator};
use slung::flight::{Flight, air_model};
use slung::model::{FlightFile, SensorsSpec};
use slung::{Team, symmetric_formation};

fn main() {
    divan::main();
}

/// The estimator at paper3's formation in `air`, its IMU samples the hover's specific
/// force.
fn hovering(air: AirModel) -> (Team, TeamEstimator, Vec<ImuSample>) {
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let sensors = Sensors::new(&SensorsSpec::default(), team.n()).unwrap();
    let mut est = TeamEstimator::new(&team, &sensors, &eq.state, &eq.input, Some(0.02), air);
    est.command(0.0, &eq.input);
    let mut dx = vec![0.0; team.layout().state_len()];
    team.f(&eq.state, &eq.input, &mut dx);
    let samples = SensorModel::new(&sensors, team.layout(), 0).imu(0.0, team.gravity(), &eq.state, &dx);
    (team, est, samples)
}

/// One 500 Hz step in still air: every filter propagated and the cables' updates (the
/// goal: 50 us).
#[divan::bench]
fn imu_step(bencher: Bencher) {
    step(bencher, AirModel::default());
}

/// The same in the outdoor file's air (drag, a wind to estimate, gusts), as its flight
/// gives it to the estimator.
#[divan::bench]
fn imu_step_in_wind(bencher: Bencher) {
    let team = Team::open("paper3").unwrap();
    let file = FlightFile::parse(include_str!("../../../scenarios/flight/outdoor.toml")).unwrap();
    let flight = Flight::new(&file, &team).unwrap();
    step(bencher, air_model(&flight.wind));
}

fn step(bencher: Bencher, air: AirModel) {
    let (team, mut est, samples) = hovering(air);
    let none = vec![(None, None); team.n()];
    est.imu(0.0, &samples, &none);
    est.imu(0.002, &samples, &none);
    assert!(
        est.taut().iter().all(|t| *t),
        "every cable's update is in the step"
    );
    let mut t = 0.002;
    bencher.bench_local(|| {
        t += 0.002;
        est.imu(black_box(t), black_box(&samples), &none);
    });
}

/// One quadrotor's motion-capture fix.
#[divan::bench]
fn mocap_fix(bencher: Bencher) {
    let (team, mut est, samples) = hovering(AirModel::default());
    let none = vec![(None, None); team.n()];
    est.imu(0.0, &samples, &none);
    est.imu(0.002, &samples, &none);
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let fix = Fix::Mocap {
        position: eq.state[lay.quad_position(0)].try_into().unwrap(),
        attitude: eq.state[lay.quad_quaternion(0)].try_into().unwrap(),
    };
    bencher.bench_local(|| est.fix(0, black_box(0.002), black_box(&fix)));
}
