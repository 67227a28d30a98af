//! The equilibrium program: the reference costs, verified answers, restarts,
//! larger teams, and infeasible requests that end with a clear error.

use slung::equilibrium::{EquilibriumError, EquilibriumSettings, Start, find_equilibrium, solve_from};
use slung::{Scenario, Team};

fn team(n: usize) -> Team {
    Scenario::parse(&format!("[team]\ncount = {n}\n"))
        .unwrap()
        .team()
        .unwrap()
}

/// Checks an answer against the program's rules independently of the solver.
fn check_answer(team: &Team, s: &EquilibriumSettings, sol: &slung::equilibrium::EquilibriumSolution) {
    let lay = team.layout();
    let (x, u) = (&sol.equilibrium.state, &sol.equilibrium.input);
    let mut dx = vec![0.0; lay.state_len()];
    team.f(x, u, &mut dx);
    let res = dx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(res <= 1e-9 && sol.residual <= 1e-9, "|f| = {res:e}");
    for (i, q) in team.quads().iter().enumerate() {
        for v in &u[lay.quad_input(i)] {
            assert!(*v >= -1e-9 && *v <= q.max_rotor_thrust + 1e-9, "thrust {v}");
        }
        let quat = &x[lay.quad_quaternion(i)];
        // Yaw 0: R10 = 2 (qx qy + qw qz) = 0 and R00 > 0.
        let r10 = 2.0 * (quat[1] * quat[2] + quat[0] * quat[3]);
        assert!(r10.abs() <= 1e-9, "yaw of quad {i}: R10 = {r10:e}");
    }
    for (i, stretch) in team.stretches(x).iter().enumerate() {
        assert!(*stretch >= s.delta - 1e-9, "cable {i} stretch {stretch}");
        assert!(sol.equilibrium.tensions[i] >= team.cables()[i].stiffness * s.delta * (1.0 - 1e-6));
    }
    for i in 0..team.n() {
        for j in i + 1..team.n() {
            let (a, b) = (&x[lay.quad_position(i)], &x[lay.quad_position(j)]);
            let d: f64 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
            assert!(d >= s.d_min - 1e-9, "quads {i} and {j} {d} m apart");
        }
    }
}

#[test]
fn the_best_costs_match_the_independent_values() {
    let s = EquilibriumSettings {
        best_of_all: true,
        restarts: 8,
        ..Default::default()
    };
    for (n, expected) in [(2, 52.007018), (3, 65.777106), (4, 80.408796)] {
        let team = team(n);
        let sol = find_equilibrium(&team, &s).unwrap();
        println!(
            "n = {n}: cost {:.7} from {:?}, {} starts, {:.1} ms",
            sol.cost,
            sol.start,
            sol.starts_tried,
            sol.wall_time * 1e3
        );
        assert!(
            ((sol.cost - expected) / expected).abs() < 1e-6,
            "n = {n}: cost {} vs {expected}",
            sol.cost
        );
        check_answer(&team, &s, &sol);
        // The first verified answer (formation start) is already the best one.
        let first = find_equilibrium(&team, &EquilibriumSettings::default()).unwrap();
        assert_eq!(first.start, Start::Formation);
        assert!(((first.cost - expected) / expected).abs() < 1e-6);
    }
}

#[test]
fn every_one_of_a_hundred_random_starts_solves_for_two_to_eight() {
    let s = EquilibriumSettings::default();
    for n in 2..=8 {
        let team = team(n);
        let mut best = f64::INFINITY;
        for k in 0..100 {
            let sol = solve_from(&team, &s, Start::Random(k))
                .unwrap_or_else(|e| panic!("n = {n}, random start {k}: {e}"));
            check_answer(&team, &s, &sol);
            best = best.min(sol.cost);
        }
        println!("n = {n}: 100 / 100 random starts, best cost {best:.6}");
    }
}

#[test]
fn dense_and_sparse_interior_point_reach_the_same_optimum() {
    use slung::opt::{Backend, SolverSettings};
    for n in [2, 3, 4] {
        let team = team(n);
        let on = |backend| EquilibriumSettings {
            solver: SolverSettings {
                backend,
                ..SolverSettings::default()
            },
            ..EquilibriumSettings::default()
        };
        let dense = solve_from(&team, &on(Backend::Dense), Start::Formation).unwrap();
        let sparse = solve_from(&team, &on(Backend::Pounce), Start::Formation).unwrap();
        check_answer(&team, &on(Backend::Dense), &dense);
        // Both converge to tol 1e-10 at the same strict local minimum.
        assert!(
            ((dense.cost - sparse.cost) / sparse.cost).abs() < 1e-9,
            "n = {n}: {} vs {}",
            dense.cost,
            sparse.cost
        );
        // The cost does not change when the whole formation turns about the vertical
        // through the load (yaw stays 0, the tilts turn with it), so the minimisers form
        // a circle and the two may sit at different angles on it; what does not turn
        // must agree: tensions, thrusts, the load's position. (With four cables the
        // optimum is a wider family: tensions can shift between opposite cables at the
        // same cost, so only the cost is compared.)
        if n == 4 {
            continue;
        }
        let gap = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        let load = team.layout().load_position();
        let tensions = gap(&dense.equilibrium.tensions, &sparse.equilibrium.tensions);
        let thrusts = gap(&dense.equilibrium.input, &sparse.equilibrium.input);
        let loads = gap(
            &dense.equilibrium.state[load.clone()],
            &sparse.equilibrium.state[load],
        );
        assert!(
            tensions < 1e-6 && thrusts < 1e-6 && loads < 1e-6,
            "n = {n}: tensions {tensions:e}, thrusts {thrusts:e}, load {loads:e} apart"
        );
    }
}

#[test]
fn restarts_find_an_equilibrium_every_time_for_two_to_eight() {
    for n in 2..=8 {
        let team = team(n);
        for seed in 0..3 {
            let s = EquilibriumSettings {
                seed,
                ..Default::default()
            };
            let sol = find_equilibrium(&team, &s).unwrap_or_else(|e| panic!("n = {n}, seed {seed}: {e}"));
            check_answer(&team, &s, &sol);
            // And a purely random start (no formation), resumed by restarts.
            let random_only = (0..10).find_map(|k| solve_from(&team, &s, Start::Random(k)).ok());
            let sol =
                random_only.unwrap_or_else(|| panic!("n = {n}, seed {seed}: no random start succeeded"));
            check_answer(&team, &s, &sol);
        }
    }
}

#[test]
fn larger_teams_and_free_yaw_solve_with_the_same_code() {
    for n in [10, 16] {
        let team = team(n);
        let s = EquilibriumSettings::default();
        let sol = find_equilibrium(&team, &s).unwrap_or_else(|e| panic!("n = {n}: {e}"));
        println!(
            "n = {n}: cost {:.4}, {} starts, {:.0} ms",
            sol.cost,
            sol.starts_tried,
            sol.wall_time * 1e3
        );
        check_answer(&team, &s, &sol);
    }
    let team = Team::open("mixed4").unwrap();
    let s = EquilibriumSettings {
        yaw: None,
        ..Default::default()
    };
    let sol = find_equilibrium(&team, &s).unwrap();
    let lay = team.layout();
    let mut dx = vec![0.0; lay.state_len()];
    team.f(&sol.equilibrium.state, &sol.equilibrium.input, &mut dx);
    assert!(dx.iter().all(|v| v.abs() <= 1e-9));
}

#[test]
fn infeasible_requests_end_with_a_clear_error() {
    let three = team(3);
    // More spacing than any cable allows: refused before solving.
    let s = EquilibriumSettings {
        d_min: 5.0,
        ..Default::default()
    };
    match find_equilibrium(&three, &s) {
        Err(e @ EquilibriumError::Settings { field: "d_min", .. }) => {
            assert!(e.to_string().contains("apart"))
        }
        other => panic!("{other:?}"),
    }
    // Three quadrotors 2.1 m apart within 1.08 m of one load cannot be (at most
    // sqrt(3) x 1.08 = 1.87 m): every start fails, and the error says so.
    let s = EquilibriumSettings {
        d_min: 2.1,
        restarts: 2,
        ..Default::default()
    };
    match find_equilibrium(&three, &s) {
        Err(e @ EquilibriumError::NotFound { tried: 3, .. }) => assert!(e.to_string().contains("infeasible")),
        other => panic!("{other:?}"),
    }
    // A quadrotor that cannot lift itself.
    let weak = Scenario::parse(
        "[team]\ncount = 3\n[[team.override]]\nindex = 1\nquadrotor = { max_rotor_thrust = 1.5 }\n",
    )
    .unwrap()
    .team()
    .unwrap();
    match find_equilibrium(&weak, &EquilibriumSettings::default()) {
        Err(EquilibriumError::Settings {
            field: "max_rotor_thrust",
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    let s = EquilibriumSettings {
        delta: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        find_equilibrium(&three, &s),
        Err(EquilibriumError::Settings { field: "delta", .. })
    ));
}

/// A warm start from the answer to a nearby problem (a 10 % heavier load) reaches the
/// same verified optimum as a cold solve; a guess of the wrong size is refused.
#[test]
fn warm_start_reaches_the_cold_optimum() {
    use slung::equilibrium::{EquilibriumSettings, find_equilibrium, solve_warm};
    let s = EquilibriumSettings::default();
    for n in [3, 6] {
        let light = slung::Scenario::parse(&format!("[team]\ncount = {n}\n"))
            .unwrap()
            .team()
            .unwrap();
        let heavy = slung::Scenario::parse(&format!("[team]\ncount = {n}\n[load]\nmass = 0.55\n"))
            .unwrap()
            .team()
            .unwrap();
        let guess = find_equilibrium(&light, &s).unwrap().equilibrium;
        let warm = solve_warm(&heavy, &s, &guess).unwrap();
        let cold = find_equilibrium(&heavy, &s).unwrap();
        println!(
            "n = {n}: warm {:.6} in {} iterations, cold {:.6} in {} iterations",
            warm.cost, warm.info.iterations, cold.cost, cold.info.iterations
        );
        assert!(warm.residual <= 1e-9 && warm.violation <= 1e-9);
        // What a warm start is for (5 against 8 and 7 against 55 seen).
        assert!(
            warm.info.iterations < cold.info.iterations,
            "warm {} vs cold {} iterations",
            warm.info.iterations,
            cold.info.iterations
        );
        assert!(
            ((warm.cost - cold.cost) / cold.cost).abs() < 1e-6,
            "{} vs {}",
            warm.cost,
            cold.cost
        );
        let wrong = slung::Equilibrium {
            state: vec![0.0; 3],
            input: vec![],
            tensions: vec![],
        };
        assert!(solve_warm(&heavy, &s, &wrong).is_err());
        // A guess whose state fits but whose input does not is refused too.
        let half = slung::Equilibrium {
            input: guess.input[..2].to_vec(),
            ..guess.clone()
        };
        let err = solve_warm(&heavy, &s, &half).unwrap_err();
        assert!(err.to_string().contains("input entries"), "{err}");
    }
}

/// With `best_of_all` every start runs and the cheapest verified answer is kept: for
/// n = 7 a random start beats the formation's (BENCHMARKS: 125.734021 against 125.817846).
#[test]
fn best_of_all_keeps_the_cheapest_start() {
    let team = team(7);
    let first = find_equilibrium(&team, &EquilibriumSettings::default()).unwrap();
    let all = find_equilibrium(
        &team,
        &EquilibriumSettings {
            best_of_all: true,
            restarts: 12,
            ..Default::default()
        },
    )
    .unwrap();
    println!(
        "n = 7: first verified {:.6} ({:?}), best of {} starts {:.6} ({:?})",
        first.cost, first.start, all.starts_tried, all.cost, all.start
    );
    assert!(all.cost < first.cost - 1e-6, "{} vs {}", all.cost, first.cost);
    assert_eq!(all.starts_tried, 13);
    // The kept answer is the cheapest of the thirteen solved one by one; of answers
    // equal to within 1e-12 (the twelve random starts reach one optimum to about 4e-13 of
    // it), the first tried.
    let costs: Vec<(Start, f64)> = std::iter::once(Start::Formation)
        .chain((0..12).map(Start::Random))
        .filter_map(|start| {
            solve_from(&team, &EquilibriumSettings::default(), start)
                .ok()
                .map(|s| (start, s.cost))
        })
        .collect();
    let cheapest = costs.iter().map(|c| c.1).fold(f64::INFINITY, f64::min);
    let first_cheapest = costs.iter().find(|c| c.1 <= cheapest * (1.0 + 1e-12)).unwrap();
    assert_eq!(all.start, first_cheapest.0, "{costs:?}");
    assert!((all.cost - first_cheapest.1).abs() <= 1e-12 * cheapest);
}

/// With the yaw free, random starts draw every quadrotor's yaw over the whole circle,
/// and the program (whose cost does not depend on yaw) keeps them.
#[test]
fn free_yaw_starts_cover_the_circle() {
    let team = team(3);
    let s = EquilibriumSettings {
        yaw: None,
        ..Default::default()
    };
    let mut yaws = Vec::new();
    for k in 0..8 {
        let sol = slung::equilibrium::solve_from(&team, &s, Start::Random(k)).unwrap();
        let lay = team.layout();
        for i in 0..3 {
            let q: [f64; 4] = sol.equilibrium.state[lay.quad_quaternion(i)].try_into().unwrap();
            let r = slung::math::quat_to_matrix(q);
            yaws.push(r[1][0].atan2(r[0][0]));
        }
    }
    let near_zero = yaws.iter().filter(|y| y.abs() < 1.5).count();
    let far = yaws.iter().filter(|y| y.abs() > 1.5).count();
    println!(
        "free-yaw starts: {near_zero} of {} yaws within 1.5 rad of 0, {far} beyond",
        yaws.len()
    );
    assert!(near_zero > 0 && far > 0, "{yaws:?}");
}
