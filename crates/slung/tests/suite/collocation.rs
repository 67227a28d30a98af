//! Direct collocation solves a costed rest-to-rest move with the cables taut,
//! meets its end states, says how good it is on the spline, and can be tracked by TVLQR;
//! bad settings are refused and an impossible move ends with a failed status.

use slung::Team;
use slung::pipeline::PlanTrack;
use slung::trajectory::Trajectory;
use slung::trajopt::{Cost, DircolError, DircolSettings, Duration, Guess, dircol, translated};

fn setup() -> (Team, slung::Equilibrium, slung::Equilibrium) {
    let team = Team::open("paper2").unwrap();
    let start = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let goal = translated(&team, &start, [1.0, 0.0, 0.0]);
    (team, start, goal)
}

fn small() -> DircolSettings {
    DircolSettings {
        knots: 11,
        duration: Duration::Fixed(2.0),
        ..DircolSettings::default()
    }
}

#[test]
fn costed_move_solves_taut_and_is_tracked() {
    let (team, start, goal) = setup();
    let mut costs = Vec::new();
    for guess in [Guess::Paper { seed: Some(3) }, Guess::Flatness { seed: None }] {
        let sol = dircol(&team, &start, &goal, &small(), &guess, None).unwrap();
        let q = sol.quality;
        println!(
            "{guess:?}: {:?}, {} iterations, {:.2} s, cost {:.4}, mismatch max {:.2e} RMS {:.2e}, min tension {:.3} N, |q| drift {:.1e}",
            sol.info.status,
            sol.info.iterations,
            sol.info.wall_time,
            sol.cost,
            q.max_defect,
            q.rms_defect,
            q.min_tension,
            q.quaternion_error
        );
        assert!(sol.info.status.converged(), "{:?}", sol.info.status);
        assert!(
            sol.info.constraint_violation < 1e-7,
            "{}",
            sol.info.constraint_violation
        );
        assert!(!q.slack && q.min_tension > 0.0);
        // The ends are the equilibria (the goal quaternion up to its norm, free to drift).
        let lay = team.layout();
        let (mut x0, mut x1) = (vec![0.0; lay.state_len()], vec![0.0; lay.state_len()]);
        sol.trajectory.state(0.0, &mut x0);
        sol.trajectory.state(sol.trajectory.end(), &mut x1);
        let gap = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(gap(&x0, &start.state) < 1e-9, "start {}", gap(&x0, &start.state));
        assert!(gap(&x1, &goal.state) < 1e-6, "goal {}", gap(&x1, &goal.state));
        assert!((sol.trajectory.end() - 2.0).abs() < 1e-9);
        assert!(q.quaternion_error < 1e-3, "{}", q.quaternion_error);
        // The mismatch is sampled between collocation points, where Hermite-Simpson at
        // 11 knots (steps of 0.2 s) leaves 7.9e-2 of |f| (relative); it is reported,
        // and a solution this coarse is still trackable.
        assert!(q.max_defect > 1e-3 && q.max_defect < 0.15, "{}", q.max_defect);
        costs.push(sol.cost);
    }
    // Both guesses reach the same optimum (the solver's tolerance is 1e-10).
    assert!((costs[0] - costs[1]).abs() < 1e-6 * costs[0], "{costs:?}");
    let sol = dircol(&team, &start, &goal, &small(), &Guess::Paper { seed: None }, None).unwrap();
    let run = PlanTrack::default().run(&team, &sol.trajectory, None).unwrap();
    println!(
        "TVLQR: load error RMS {:.2e} m, max {:.2e} m, final {:.2e} m, slack {:?}",
        run.rms_load_error, run.max_load_error, run.final_load_error, run.slack
    );
    // 8.4e-4 m RMS and 4.0e-4 m at the end seen: the spline's mismatch, not the
    // controller, sets them.
    assert!(
        run.rms_load_error < 2e-3 && run.final_load_error < 1e-3,
        "{} {}",
        run.rms_load_error,
        run.final_load_error
    );
}

#[test]
fn no_cost_solves_and_more_knots_match_the_dynamics_better() {
    let (team, start, goal) = setup();
    let mut s = DircolSettings {
        cost: Cost::none(),
        ..small()
    };
    let coarse = dircol(&team, &start, &goal, &s, &Guess::Paper { seed: None }, None).unwrap();
    assert!(coarse.info.status.converged());
    s.cost = Cost::effort();
    s.knots = 21;
    let fine = dircol(&team, &start, &goal, &s, &Guess::Paper { seed: None }, None).unwrap();
    let s11 = small();
    let base = dircol(&team, &start, &goal, &s11, &Guess::Paper { seed: None }, None).unwrap();
    println!(
        "mismatch RMS: 11 knots {:.2e}, 21 knots {:.2e}",
        base.quality.rms_defect, fine.quality.rms_defect
    );
    assert!(fine.quality.rms_defect < base.quality.rms_defect);
}

#[test]
fn bad_settings_and_impossible_moves() {
    let (team, start, goal) = setup();
    let bad = DircolSettings { knots: 2, ..small() };
    assert!(matches!(
        dircol(&team, &start, &goal, &bad, &Guess::Paper { seed: None }, None),
        Err(DircolError::Settings(_))
    ));
    let bad = DircolSettings {
        duration: Duration::Fixed(-1.0),
        ..small()
    };
    let err = dircol(&team, &start, &goal, &bad, &Guess::Paper { seed: None }, None).unwrap_err();
    assert!(err.to_string().contains("duration"), "{err}");
    // 30 m in 1 s is beyond the rotors: the solver gives up with a status, not an answer.
    let far = translated(&team, &start, [30.0, 0.0, 0.0]);
    let mut s = DircolSettings {
        duration: Duration::Fixed(1.0),
        ..small()
    };
    s.solver.max_iterations = 40;
    let sol = dircol(&team, &start, &far, &s, &Guess::Paper { seed: None }, None).unwrap();
    println!(
        "impossible move: {:?}, violation {:.2e}",
        sol.info.status, sol.info.constraint_violation
    );
    assert!(!sol.info.status.converged());
    assert!(sol.info.constraint_violation > 1e-3);
}

/// A rigid load: triangle3 moved 1 m in 2 s and turned 30 degrees about the vertical,
/// input effort, every cable tied taut at its attachment point. The solve meets the
/// goal pose (the load's quaternion to the constraint tolerance), keeps every tension
/// positive on the spline, and TVLQR tracks the result in the hybrid simulator.
#[test]
fn a_rigid_load_moves_and_turns_by_collocation() {
    let team = Team::open("triangle3").unwrap();
    let start = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let goal = slung::trajopt::moved(&team, &start, [1.0, 0.0, 0.0], 30f64.to_radians());
    let s = DircolSettings { knots: 21, ..small() };
    let sol = dircol(&team, &start, &goal, &s, &Guess::Paper { seed: Some(1) }, None).unwrap();
    let lay = team.layout();
    let mut end = vec![0.0; lay.state_len()];
    sol.trajectory.state(sol.trajectory.end(), &mut end);
    let q = lay.load_quaternion().unwrap();
    let (a, b) = (&end[q.clone()], &goal.state[q]);
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let turn = 2.0 * (1.0 - dot.abs().min(1.0)).sqrt() * 2f64.sqrt();
    println!(
        "triangle3 rigid move: {:?} in {} iterations, cost {:.4}, mismatch {:.2e}, min tension {:.3} N, quaternion drift {:.1e}, goal attitude within {turn:.1e} rad",
        sol.info.status,
        sol.info.iterations,
        sol.cost,
        sol.quality.max_defect,
        sol.quality.min_tension,
        sol.quality.quaternion_error
    );
    assert!(sol.info.status.converged(), "{:?}", sol.info.status);
    assert!(!sol.quality.slack && sol.quality.min_tension > 0.0);
    // The goal rows hold the quaternion's vector part to the constraint tolerance 1e-8.
    assert!(turn < 1e-6, "{turn}");
    let run = PlanTrack::default().run(&team, &sol.trajectory, None).unwrap();
    println!(
        "tracked: load error RMS {:.2e} m, final {:.2e} m; attitude final {:.2e} rad",
        run.rms_load_error, run.final_load_error, run.attitude_error[2]
    );
    assert!(run.final_load_error < 1e-3 && run.attitude_error[2] < 1e-3);
}

/// The states of a collocation's spline every millisecond, from its start to its end.
fn every_millisecond(t: &impl Trajectory) -> Vec<Vec<f64>> {
    let lay = t.layout();
    let (mut x, mut u) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
    let steps = ((t.end() - t.start()) / 1e-3).round() as usize;
    (0..=steps)
        .map(|k| {
            t.state_input((t.start() + k as f64 * 1e-3).min(t.end()), &mut x, &mut u);
            x.clone()
        })
        .collect()
}

/// A 2 m move past a short post 10 cm from the load's straight line (paper3, the CLI's
/// defaults: 21 knots over 3 s, effort cost). Without clearance rows the answer runs the
/// load's cables through the post; with them (quadrotors, the load and every cable kept
/// 3 cm clear at every knot and midpoint) it goes around, clear at every 1 ms sample of
/// the spline, for a slightly higher cost. (With 1 cm the spline between two points cut
/// 1.6 cm into the post: a thin obstacle needs a margin of the motion between points.)
#[test]
fn a_move_past_a_post_keeps_clear() {
    use slung::world::{ClearanceRows, Environment, least_clearance};
    let team = Team::open("paper3").unwrap();
    let start = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let goal = translated(&team, &start, [2.0, 0.0, 0.0]);
    let env = std::sync::Arc::new(
        Environment::parse(
            "[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 0.1, 0.0]\nradius = 0.05\nheight = 0.6\n",
        )
        .unwrap(),
    );
    let solve = |rows: bool| {
        let s = DircolSettings {
            clearance: rows.then(|| ClearanceRows::new(env.clone(), 0.03)),
            min_spacing: rows.then_some(0.46),
            ..DircolSettings::default()
        };
        let sol = dircol(&team, &start, &goal, &s, &Guess::Paper { seed: None }, None).unwrap();
        assert!(sol.info.status.converged(), "{:?}", sol.info.status);
        let least = every_millisecond(&sol.trajectory)
            .iter()
            .map(|x| least_clearance(&team, &env, x).unwrap())
            .min_by(|a, b| a.value.total_cmp(&b.value))
            .unwrap();
        println!("  {least}");
        (least.value, sol.cost)
    };
    let (free, free_cost) = solve(false);
    let (kept, cost) = solve(true);
    println!(
        "past a post: least clearance {free:.4} m without rows (cost {free_cost:.3}), {kept:.4} m with them (cost {cost:.3})"
    );
    assert!(free < 0.0, "{free}");
    assert!(kept >= 0.0, "{kept}");
    assert!(cost >= free_cost, "{cost} vs {free_cost}");
}

/// dynobench's window_3robots: the start formation (quadrotors 0.5 m apart, 0.1 m
/// spheres) is too wide for the 0.4 m gap between the two boxes, so the straight move
/// touches them. Given a guess through a line formation in the gap (the cables in the
/// x-z plane), the collocation converges to a move that narrows the formation, passes,
/// and opens it again, clear of both boxes at every 1 ms sample of the spline.
#[test]
fn a_formation_narrows_through_the_window() {
    use slung::world::{ClearanceRows, Task, least_clearance, rest_formation};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/dynobench");
    let task = Task::open(dir.join("window_3robots.task.toml")).unwrap();
    let team = &task.team;
    let start = &task.start;
    let lay = team.layout();
    let load0: [f64; 3] = start.state[lay.load_position()].try_into().unwrap();
    // Through the window and 0.8 m beyond it (the task's goal is 2 m further on open
    // ground).
    let goal = slung::trajopt::moved(team, start, [1.5 - load0[0], 0.0, 0.0], 0.0);
    let env = std::sync::Arc::new(task.environment.clone());
    // The line formation: quadrotor 1 ahead, 0 in the middle, 2 behind, 40 degrees apart.
    let line = |x: f64| {
        let l = team.cables()[0].length;
        let a = 40f64.to_radians();
        let quads = [
            [x, 0.0, l],
            [x + l * a.sin(), 0.0, l * a.cos()],
            [x - l * a.sin(), 0.0, l * a.cos()],
        ];
        rest_formation(team, [x, 0.0, 0.0], None, &quads, None).unwrap()
    };
    let via = vec![line(0.0), line(0.5), line(1.0)];
    let s = DircolSettings {
        knots: 31,
        duration: slung::trajopt::Duration::Fixed(2.5),
        clearance: Some(ClearanceRows::new(env.clone(), task.margin + 0.03)),
        min_spacing: Some(0.21),
        taut_margin: Some(2e-4),
        ..DircolSettings::default()
    };
    // The default 60 s wall bound is a user's; on a loaded or slower machine this solve
    // can pass it, so the test bounds it at 300 s instead.
    let s = DircolSettings {
        solver: slung::opt::SolverSettings {
            max_wall_time: 300.0,
            ..s.solver.clone()
        },
        ..s
    };
    let sol = dircol(team, start, &goal, &s, &Guess::Through { via, seed: None }, None).unwrap();
    println!(
        "{:?} in {} iterations, {:.2} s, cost {:.4}",
        sol.info.status, sol.info.iterations, sol.wall_time, sol.cost
    );
    assert!(sol.info.status.converged(), "{:?}", sol.info.status);
    let states = every_millisecond(&sol.trajectory);
    let least = states
        .iter()
        .map(|x| least_clearance(team, &env, x).unwrap())
        .min_by(|a, b| a.value.total_cmp(&b.value))
        .unwrap();
    // Across the quadrotors' y: 0.5 m at the start, under the gap's 0.2 m (the gap less
    // a sphere each side) where the load passes the boxes.
    let spread = |x: &[f64]| {
        let y: Vec<f64> = (0..3).map(|i| x[lay.quad_position(i).start + 1]).collect();
        y.iter().fold(f64::NEG_INFINITY, |a, b| a.max(*b)) - y.iter().fold(f64::INFINITY, |a, b| a.min(*b))
    };
    let wide = spread(&states[0]);
    let narrow = states
        .iter()
        .filter(|x| (x[lay.load_position().start] - 0.5).abs() <= 0.2)
        .map(|x| spread(x))
        .fold(0.0f64, f64::max);
    println!(
        "window: least clearance on the spline {least}; formation {wide:.3} m across at the start, at most {narrow:.3} m in the gap; max mismatch {:.3}",
        sol.quality.max_defect
    );
    assert!(least.value >= 0.0, "{least}");
    assert!(wide > 0.5 && narrow < 0.2, "{wide} {narrow}");
    assert!(sol.quality.max_defect < 0.1, "{}", sol.quality.max_defect);
    // The straight move with the start formation touches a box.
    let straight = (0..=100)
        .map(|k| {
            let s = k as f64 / 100.0;
            let x: Vec<f64> = start
                .state
                .iter()
                .zip(&goal.state)
                .map(|(a, b)| (1.0 - s) * a + s * b)
                .collect();
            least_clearance(team, &env, &x).unwrap().value
        })
        .fold(f64::INFINITY, f64::min);
    assert!(straight < 0.0, "{straight}");
}

/// A rigid load kept clear, cables and box: box4 carried 2 m past two short posts, one
/// hanging in cable 1's way above the box, one low beside the path that the box's side
/// would cut 2 cm into. Without the rows both are hit; with them (quadrotors and cables 3
/// cm clear at every knot and midpoint, the cables' ends turning with the box, the box
/// held off each post by a separating plane) the move is clear of both at every 1 ms
/// sample of the spline.
#[test]
fn a_rigid_load_carried_past_two_posts_keeps_cables_and_box_clear() {
    use slung::world::{Body, ClearanceRows, Environment, Other, clearances};
    let team = Team::open("box4").unwrap();
    let start = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let goal = translated(&team, &start, [2.0, 0.0, 0.0]);
    // Cable 1 rises from the box's side at y = 0.25 to its quadrotor at y = 0.42; the
    // first post spans its middle third (the box's top is at z = -0.77, the quadrotors at
    // 0.23). The second stands beside the box (its side at y = 0.25, 0.2 m tall about
    // z = -0.87), its surface at y = 0.23.
    let env = std::sync::Arc::new(
        Environment::parse(
            "[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 0.333, -0.27]\nradius = 0.15\nheight = 0.3\n\
             [[obstacle]]\nkind = \"cylinder\"\ncenter = [0.6, 0.28, -0.87]\nradius = 0.05\nheight = 0.2\n",
        )
        .unwrap(),
    );
    let solve = |rows: bool| {
        let s = DircolSettings {
            clearance: rows.then(|| ClearanceRows::new(env.clone(), 0.03)),
            ..DircolSettings::default()
        };
        let sol = dircol(&team, &start, &goal, &s, &Guess::Paper { seed: None }, None).unwrap();
        assert!(sol.info.status.converged(), "{:?}", sol.info.status);
        // The least clearance to each post over the spline.
        let mut least = [None::<slung::world::Clearance>; 2];
        for x in every_millisecond(&sol.trajectory) {
            for c in clearances(&team, &env, &x) {
                if let Other::Obstacle(post) = c.other
                    && least[post].is_none_or(|l| c.value < l.value)
                {
                    least[post] = Some(c);
                }
            }
        }
        let least = least.map(Option::unwrap);
        println!(
            "  {}; {} ({} iterations, {:.2} s)",
            least[0], least[1], sol.info.iterations, sol.wall_time
        );
        (least, sol.cost)
    };
    let (free, free_cost) = solve(false);
    let (kept, cost) = solve(true);
    println!(
        "box4 past two posts: least clearances {:.4} and {:.4} m without rows (cost {free_cost:.3}), {:.4} and {:.4} m with them (cost {cost:.3})",
        free[0].value, free[1].value, kept[0].value, kept[1].value
    );
    assert!(
        free[0].value < 0.0 && matches!(free[0].body, Body::Cable(_)),
        "{}",
        free[0]
    );
    assert!(free[1].value < 0.0 && free[1].body == Body::Load, "{}", free[1]);
    assert!(kept.iter().all(|c| c.value >= 0.0), "{} {}", kept[0], kept[1]);
    assert!(cost >= free_cost, "{cost} vs {free_cost}");
}
