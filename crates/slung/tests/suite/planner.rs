//! The planner through clutter: the global search's configurations are rest states
//! clear of every obstacle, along every edge too; it narrows the formation for a window;
//! it fails with the named message when no gap exists; it is deterministic; and a small
//! task is planned end to end, clear at every millisecond of the collocation.

use slung::planner::{
    Configuration, Formation, PlanSettings, SearchError, SearchSettings, plan_task, search,
};
use slung::world::{Environment, Task, least_clearance};

fn dynobench(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/dynobench")
        .join(name)
}

fn load_of(task: &Task) -> [f64; 3] {
    let r = task.team.layout().load_position();
    let x = &task.start.state[r];
    [x[0], x[1], x[2]]
}

/// The start configuration is the task's start: the same quadrotor positions, and the
/// rest state built from it equals the task's (both by MODEL.md's construction).
#[test]
fn start_configuration_is_the_task_start() {
    for name in ["window_3robots", "forest_6robots"] {
        let task = Task::open(dynobench(&format!("{name}.task.toml"))).unwrap();
        let f = Formation::new(&task.team, &task.start);
        let c = Configuration::at(load_of(&task));
        let lay = task.team.layout();
        for (i, q) in f.quadrotors(&c).unwrap().iter().enumerate() {
            let want = &task.start.state[lay.quad_position(i)];
            for k in 0..3 {
                assert!((q[k] - want[k]).abs() < 1e-12, "{name}: quadrotor {i}");
            }
        }
        let rest = f.rest(&c).unwrap();
        let worst = rest
            .state
            .iter()
            .zip(&task.start.state)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // The cables are stretched by the same tensions (to the solve's rounding).
        assert!(worst < 1e-9, "{name}: rest state differs by {worst}");
    }
}

/// Checks a path independently: every configuration's rest state exists and every
/// configuration along every edge, 5 mm apart in the metric, is clear of every pair by
/// the margin plus the inflation.
fn check_path(task: &Task, f: &Formation, path: &[Configuration], floor: f64) -> f64 {
    let mut least = f64::INFINITY;
    for w in path.windows(2) {
        assert!(f.rest(&w[0]).is_some() && f.rest(&w[1]).is_some());
        let steps = (f.distance(&w[0], &w[1]) / 0.005).ceil().max(1.0) as usize;
        for k in 0..=steps {
            let c = w[0].lerp(&w[1], k as f64 / steps as f64);
            let x = f.state(&c).unwrap();
            let v = least_clearance(&task.team, &task.environment, &x).map_or(f64::INFINITY, |c| c.value);
            least = least.min(v);
        }
    }
    // The search checks every 1 cm; between its checks no body moves farther than the
    // 5 mm checked here, so a clearance can drop below the floor by at most that.
    assert!(least >= floor - 0.005, "least clearance {least} below {floor}");
    least
}

/// The window for three: the start formation (0.51 m across) cannot pass the 0.4 m gap;
/// the path's formation in the gap is narrower, and the path is clear.
#[test]
fn window_path_narrows_the_formation_and_stays_clear() {
    let task = Task::open(dynobench("window_3robots.task.toml")).unwrap();
    let f = Formation::new(&task.team, &task.start);
    let settings = SearchSettings::default();
    let start = Configuration::at(load_of(&task));
    let goal = Configuration::at(task.goal.load);
    let across = |settings: &SearchSettings| {
        search(&f, &task.environment, task.margin, start, goal, settings).unwrap()
    };
    // The start formation carried straight through the gap hits the boxes.
    let through = Configuration::at([0.5, 0.0, 0.0]);
    assert!(f.clearance(&task.environment, &through).unwrap() < 0.0);
    let path = across(&settings);
    check_path(&task, &f, &path.configurations, task.margin + settings.inflation);
    // Where the load crosses the boxes' middle plane x = 0.5, every quadrotor is within
    // the gap's 0.2 m half-width less its 0.1 m sphere.
    let mut crossed = false;
    for w in path.configurations.windows(2) {
        let (a, b) = (w[0].load[0], w[1].load[0]);
        if (a - 0.5) * (b - 0.5) <= 0.0 && a != b {
            let c = w[0].lerp(&w[1], (0.5 - a) / (b - a));
            let width = f
                .quadrotors(&c)
                .unwrap()
                .iter()
                .map(|q| q[1].abs())
                .fold(0.0, f64::max);
            assert!(width <= 0.1, "a quadrotor {width} m off the gap's centre line");
            crossed = true;
        }
    }
    assert!(crossed, "the path never crosses x = 0.5");
    // Deterministic: the same seed gives the same path, another seed another.
    let again = across(&settings);
    assert_eq!(again.configurations, path.configurations);
    assert_eq!(again.samples, path.samples);
    let other = SearchSettings {
        seed: 2,
        ..settings.clone()
    };
    let other = across(&other);
    assert_ne!(other.configurations, path.configurations);
}

/// A wall across the workspace with no gap: no path, and the message names the samples
/// and the passage that blocked the start's tree.
#[test]
fn wall_without_gap_fails_with_the_narrowest_passage() {
    let task = Task::open(dynobench("window_2robots.task.toml")).unwrap();
    let wall = Environment::parse(
        "[bounds]\nmin = [-1.5, -0.6, -0.5]\nmax = [4.5, 0.6, 1.2]\n\n[[obstacle]]\nkind = \"box\"\ncenter = [0.5, 0, 0]\nsize = [0.2, 1.4, 3]\n",
    )
    .unwrap();
    let f = Formation::new(&task.team, &task.start);
    let settings = SearchSettings {
        max_samples: 2000,
        ..SearchSettings::default()
    };
    let err = search(
        &f,
        &wall,
        0.0,
        Configuration::at(load_of(&task)),
        Configuration::at(task.goal.load),
        &settings,
    )
    .unwrap_err();
    let SearchError::NoPath {
        samples,
        reached,
        gap,
        ..
    } = &err
    else {
        panic!("{err}")
    };
    assert_eq!(*samples, 2000);
    // The start's tree got up to the wall's near face (x = 0.4) but not past it.
    assert!(reached[0] < 0.4 && reached[0] > -0.2, "reached {reached:?}");
    assert!(*gap > 3.0);
    let text = err.to_string();
    assert!(text.starts_with("planner: no path after 2000 samples"), "{text}");
    assert!(text.contains("against obstacle 0"), "{text}");
}

/// A goal inside an obstacle is refused before any search.
#[test]
fn goal_inside_an_obstacle_is_refused() {
    let task = Task::open(dynobench("window_2robots.task.toml")).unwrap();
    let f = Formation::new(&task.team, &task.start);
    let err = search(
        &f,
        &task.environment,
        0.0,
        Configuration::at(load_of(&task)),
        Configuration::at([0.5, 0.4, 0.0]),
        &SearchSettings::default(),
    )
    .unwrap_err();
    assert!(matches!(err, SearchError::End { which: "goal", .. }), "{err}");
}

/// Two Crazyflies past a post 1 cm off their straight line: planned end to end, the
/// collocation converged, its spline within the mismatch bound, every cable taut and
/// every clearance at or above the margin at every millisecond.
#[test]
fn two_robots_past_a_post_end_to_end() {
    let dir = dynobench("");
    let text = "scenario = \"crazyflie2.toml\"\nmargin = 0.0\nenvironment = \"empty_2robots.env.toml\"\n\n[start]\nload = [-0.5, 0, 0]\nquadrotors = [[-0.499784871421, 0.270151067278, 0.420735492404], [-0.500645385191, -0.270150382027, 0.420735492404]]\n\n[goal]\nload = [0.7, 0, 0]\n";
    let mut task = Task::parse(text, &dir).unwrap();
    task.environment = Environment::parse(
        "[[obstacle]]\nkind = \"cylinder\"\ncenter = [0.1, 0.01, 0.0]\nradius = 0.03\nheight = 3.0\n",
    )
    .unwrap();
    let plan = plan_task(&task, &PlanSettings::default(), None).unwrap();
    let s = &plan.summary;
    assert!(s.solved, "{:?}", s.failure);
    let tightest = s.tightest.unwrap();
    assert!(tightest.clearance.value >= 0.0, "{tightest}");
    assert!(s.max_mismatch <= 0.1);
    assert!(s.rotor_margins[0] >= -1e-9 && s.rotor_margins[1] >= -1e-9);
    // The straight move would have put the load's cables through the post.
    let f = Formation::new(&task.team, &task.start);
    assert!(
        f.clearance(&task.environment, &Configuration::at([0.1, 0.0, 0.0]))
            .unwrap()
            < 0.0
    );
}

/// box4 through a door 2.10 m wide (`scenarios/tasks/box4_door.task.toml`): at rest the
/// team is 2.25 m across along the box's long side, which starts and ends across the
/// door, so the door is passed only turned. The search turns the box where it crosses
/// the wall (by about 20 degrees: the quadrotors farthest out are then off the wall's
/// plane); the collocation keeps every clearance at every millisecond; TVLQR flies it
/// without contact to within the benchmark's tolerance of the goal.
#[test]
fn rigid_box_turns_to_pass_a_door() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/tasks/box4_door.task.toml");
    let task = Task::open(path).unwrap();
    let f = Formation::new(&task.team, &task.start);
    // Unturned in the doorway, the team hits the door's posts; a quarter turn clears them.
    let mut door = Configuration::at([0.0, 0.0, 0.0]);
    assert!(f.clearance(&task.environment, &door).unwrap() < 0.0);
    door.heading = std::f64::consts::FRAC_PI_2;
    assert!(f.clearance(&task.environment, &door).unwrap() > 0.05);

    let settings = PlanSettings::default();
    let run = slung::pipeline::run_task(&task, &settings, Some(slung::ControllerKind::Tvlqr), None).unwrap();
    let s = &run.plan.summary;
    assert!(run.solved(), "{:?}", run.failure());
    assert!(s.tightest.unwrap().clearance.value >= 0.0);
    // The global path turns the box where the load crosses the wall's plane y = 0: the
    // same configuration unturned would hit a post.
    let global = &run.plan.path.configurations;
    let mut crossed = false;
    for w in global.windows(2) {
        let (a, b) = (w[0].load[1], w[1].load[1]);
        if a * b <= 0.0 && a != b {
            let c = w[0].lerp(&w[1], -a / (b - a));
            assert!(f.clearance(&task.environment, &c).unwrap() >= task.margin);
            let unturned = Configuration { heading: 0.0, ..c };
            assert!(f.clearance(&task.environment, &unturned).unwrap() < 0.0);
            crossed = true;
        }
    }
    assert!(crossed, "the path never crosses the wall");
    let flight = run.flight.as_ref().unwrap();
    assert!(flight.trace.contacts.is_empty());
    assert!(flight.goal_error <= slung::pipeline::GOAL_TOLERANCE);
}
