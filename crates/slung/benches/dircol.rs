//! Direct collocation benchmarks: the costed rest-to-rest move of the paper
//! (2 m in 3 s, input effort, cables taut, the paper's guess perturbed by seed 0) for
//! n = 3, and its scaling with knots and
//! with n, and a rigid load beside a point load. One solve takes seconds, so few samples; the success-rate study is
//! `slung dircol --move 2 0 0 --duration 3 --taut --study 10` (BENCHMARKS.md).
//! Run with `cargo bench -p slung --bench dircol`.

use divan::{Bencher, black_box};
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::trajopt::{DircolSettings, Duration, Guess, dircol, moved, translated};
use slung::{Equilibrium, Scenario, Team};

fn main() {
    divan::main();
}

fn setup(n: usize) -> (Team, Equilibrium, Equilibrium) {
    let team = Scenario::parse(&format!("[team]\ncount = {n}\n"))
        .unwrap()
        .team()
        .unwrap();
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let goal = translated(&team, &eq, [2.0, 0.0, 0.0]);
    (team, eq, goal)
}

fn solve(team: &Team, start: &Equilibrium, goal: &Equilibrium, knots: usize) -> f64 {
    let s = DircolSettings {
        knots,
        duration: Duration::Fixed(3.0),
        ..DircolSettings::default()
    };
    let sol = dircol(team, start, goal, &s, &Guess::Paper { seed: Some(0) }, None).unwrap();
    if !sol.info.status.converged() {
        eprintln!("n = {}, {knots} knots: {:?}", team.n(), sol.info.status);
        return f64::NAN;
    }
    sol.cost
}

/// The paper's costed case for n = 3, 21 knots.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn costed_n3(bencher: Bencher) {
    let (team, start, goal) = setup(3);
    bencher.bench_local(|| black_box(solve(&team, &start, &goal, 21)));
}

/// Scaling with knots (n = 3).
#[divan::bench(args = [20, 40, 80], sample_count = 1, sample_size = 1)]
fn knots(bencher: Bencher, knots: usize) {
    let (team, start, goal) = setup(3);
    bencher.bench_local(|| black_box(solve(&team, &start, &goal, knots)));
}

/// Scaling with team size (21 knots).
#[divan::bench(args = [2, 3, 4, 6], sample_count = 1, sample_size = 1)]
fn team_size(bencher: Bencher, n: usize) {
    let (team, start, goal) = setup(n);
    bencher.bench_local(|| black_box(solve(&team, &start, &goal, 21)));
}

/// The rigid-load move beside the point-load one: the load moved 2 m in 4 s
/// and turned 45 degrees, input effort, cables taut, 21 knots, the paper's guess
/// perturbed by seed 0, for `paper4` (point load) and `box4` (a box on the same four
/// quadrotors).
#[divan::bench(args = ["paper4", "box4"], sample_count = 3, sample_size = 1)]
fn point_against_rigid(bencher: Bencher, scenario: &str) {
    let team = Team::open(scenario).unwrap();
    let start = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let goal = moved(&team, &start, [2.0, 0.0, 0.0], 45f64.to_radians());
    let s = DircolSettings {
        duration: Duration::Fixed(4.0),
        ..DircolSettings::default()
    };
    bencher.bench_local(|| {
        let sol = dircol(&team, &start, &goal, &s, &Guess::Paper { seed: Some(0) }, None).unwrap();
        assert!(sol.info.status.converged(), "{scenario}: {:?}", sol.info.status);
        black_box(sol.cost)
    });
}

/// The 2 m move past a short post 10 cm beside the load's straight line (paper3's
/// symmetric formation, 21 knots over 3 s, effort cost), with and without the clearance
/// rows (quadrotors, the load and its cables 3 cm clear at every point; the quadrotors
/// 0.46 m apart).
#[divan::bench(args = [false, true], sample_count = 5, sample_size = 1)]
fn past_a_post(bencher: Bencher, rows: bool) {
    let team = Team::open("paper3").unwrap();
    let start = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let goal = translated(&team, &start, [2.0, 0.0, 0.0]);
    let env = std::sync::Arc::new(
        slung::world::Environment::parse(
            "[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 0.1, 0.0]\nradius = 0.05\nheight = 0.6\n",
        )
        .unwrap(),
    );
    let s = DircolSettings {
        clearance: rows.then(|| slung::world::ClearanceRows::new(env.clone(), 0.03)),
        min_spacing: rows.then_some(0.46),
        ..DircolSettings::default()
    };
    bencher.bench_local(|| {
        let sol = dircol(&team, &start, &goal, &s, &Guess::Paper { seed: None }, None).unwrap();
        assert!(sol.info.status.converged());
        black_box(sol.cost)
    });
}

/// dynobench's window_3robots, through the window and 0.8 m beyond (31 knots over
/// 2.5 s, cables taut by 0.2 mm, 3 cm clear of the boxes): from the guess through a line
/// formation (`scenarios/via/window3_line.toml`) and from the paper's straight guess.
#[divan::bench(args = ["through a line formation", "straight"], sample_count = 3, sample_size = 1)]
fn through_the_window(bencher: Bencher, guess: &str) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let task = slung::world::Task::open(root.join("tests/data/dynobench/window_3robots.task.toml")).unwrap();
    let text = std::fs::read_to_string(root.join("../../scenarios/via/window3_line.toml")).unwrap();
    let via = slung::world::parse_via(&task.team, &text).unwrap();
    let goal = slung::trajopt::moved(&task.team, &task.start, [2.0, 0.0, 0.0], 0.0);
    let s = DircolSettings {
        knots: 31,
        duration: slung::trajopt::Duration::Fixed(2.5),
        taut_margin: Some(2e-4),
        min_spacing: Some(0.21),
        clearance: Some(slung::world::ClearanceRows::new(
            std::sync::Arc::new(task.environment.clone()),
            0.03,
        )),
        ..DircolSettings::default()
    };
    let guess = match guess {
        "straight" => Guess::Paper { seed: None },
        _ => Guess::Through { via, seed: None },
    };
    bencher.bench_local(|| {
        let sol = dircol(&task.team, &task.start, &goal, &s, &guess, None).unwrap();
        assert!(sol.info.status.converged());
        black_box(sol.cost)
    });
}

/// box4 carried 2 m past two short posts (one in cable 1's way above the box, one low
/// beside the box's path), 21 knots over 3 s: without the clearance rows, and with them
/// (quadrotors and cables 3 cm clear, the box by a separating plane per post).
#[divan::bench(args = [false, true], sample_count = 3, sample_size = 1)]
fn rigid_past_two_posts(bencher: Bencher, rows: bool) {
    let team = Team::open("box4").unwrap();
    let start = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let goal = translated(&team, &start, [2.0, 0.0, 0.0]);
    let env = std::sync::Arc::new(
        slung::world::Environment::parse(
            "[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 0.333, -0.27]\nradius = 0.15\nheight = 0.3\n\
             [[obstacle]]\nkind = \"cylinder\"\ncenter = [0.6, 0.28, -0.87]\nradius = 0.05\nheight = 0.2\n",
        )
        .unwrap(),
    );
    let s = DircolSettings {
        clearance: rows.then(|| slung::world::ClearanceRows::new(env.clone(), 0.03)),
        ..DircolSettings::default()
    };
    bencher.bench_local(|| {
        let sol = dircol(&team, &start, &goal, &s, &Guess::Paper { seed: None }, None).unwrap();
        assert!(sol.info.status.converged());
        black_box(sol.cost)
    });
}
