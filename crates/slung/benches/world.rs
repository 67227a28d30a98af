//! Clearance benchmarks on the field's benchmark scene `forest_6robots` (11 posts, six
//! Crazyflies): the least clearance of one sample (what the trajectory checks and the
//! CSV column cost), every clearance MODEL.md lists, and their gradients; a rigid load's
//! box against the room's posts. Run with `cargo bench -p slung --bench world`.

use divan::{Bencher, black_box};
use slung::world::{Environment, clearances, least_clearance};
use slung::{Team, symmetric_formation};

fn main() {
    divan::main();
}

fn forest() -> (Team, Environment, Vec<f64>) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/dynobench");
    let env = Environment::open(dir.join("forest_6robots.env.toml")).unwrap();
    let team = Team::open("crazyflie6").unwrap();
    // Among the posts, halfway through the forest.
    let eq = symmetric_formation(&team, 0.5, [1.6, 0.3, 0.2], 0.0).unwrap();
    (team, env, eq.state)
}

/// The least clearance of one sample (bounding-ball culling).
#[divan::bench]
fn least_forest6(bencher: Bencher) {
    let (team, env, x) = forest();
    bencher.bench_local(|| black_box(least_clearance(&team, &env, black_box(&x))));
}

/// Every clearance of one sample: 13 bodies against 11 posts and the bounds, 15
/// quadrotor pairs, 30 cable-quadrotor pairs (201 values).
#[divan::bench]
fn all_forest6(bencher: Bencher) {
    let (team, env, x) = forest();
    bencher.bench_local(|| black_box(clearances(&team, &env, black_box(&x))));
}

/// Every clearance and the gradient of each in the 21 configuration coordinates.
#[divan::bench]
fn all_with_gradients_forest6(bencher: Bencher) {
    let (team, env, x) = forest();
    bencher.bench_local(|| {
        let list = clearances(&team, &env, black_box(&x));
        black_box(list.iter().map(|c| c.gradient(&team, &x)).collect::<Vec<_>>())
    });
}

/// box4's rigid load against the example room (two posts, a lamp, the bounds).
#[divan::bench]
fn all_rigid_box4_room(bencher: Bencher) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/env/room.toml");
    let env = Environment::open(path).unwrap();
    let team = Team::open("box4").unwrap();
    let eq = symmetric_formation(&team, 0.5, [1.0, 1.2, 0.0], 0.0).unwrap();
    bencher.bench_local(|| black_box(clearances(&team, &env, black_box(&eq.state))));
}
