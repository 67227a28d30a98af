//! The world: environment and task files, exact clearances and their gradients.
//!
//! Distances are checked against references computed another way: the nearest point of
//! a solid by clamping in its own axes (not the signed-distance composition the library
//! uses), the least over a segment by dense sampling refined by golden section on that
//! reference, and the distance between a box and a solid by alternating projections
//! (which converge to the nearest pair of two disjoint convex sets).

use slung::Team;
use slung::math::SplitMix64;
use slung::world::distance::{self, Solid};
use slung::world::{Body, Environment, Other, Task, clearances, least_clearance};
use std::path::Path;

fn dynobench(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/dynobench")
        .join(name)
}

/// The nearest point of the solid to `p` (itself when inside), by clamping.
fn nearest(solid: &Solid, p: [f64; 3]) -> [f64; 3] {
    match *solid {
        Solid::Sphere { center, radius } => {
            let d: [f64; 3] = std::array::from_fn(|k| p[k] - center[k]);
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if r <= radius {
                p
            } else {
                std::array::from_fn(|k| center[k] + d[k] * radius / r)
            }
        }
        Solid::Prism {
            center,
            turn: [c, s],
            section,
            half_height,
        } => {
            let d = [p[0] - center[0], p[1] - center[1]];
            let mut q = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
            match section {
                distance::Section::Rect([hx, hy]) => {
                    q = [q[0].clamp(-hx, hx), q[1].clamp(-hy, hy)];
                }
                distance::Section::Disc(r) => {
                    let rho = q[0].hypot(q[1]);
                    if rho > r {
                        q = [q[0] * r / rho, q[1] * r / rho];
                    }
                }
            }
            let z = (p[2] - center[2]).clamp(-half_height, half_height);
            [
                center[0] + c * q[0] - s * q[1],
                center[1] + s * q[0] + c * q[1],
                center[2] + z,
            ]
        }
    }
}

/// The reference signed distance: outside, to the clamped point; inside, minus the
/// least distance to a face.
fn reference(solid: &Solid, p: [f64; 3]) -> f64 {
    let depth = match *solid {
        Solid::Sphere { center, radius } => {
            radius
                - ((p[0] - center[0]).powi(2) + (p[1] - center[1]).powi(2) + (p[2] - center[2]).powi(2))
                    .sqrt()
        }
        Solid::Prism {
            center,
            turn: [c, s],
            section,
            half_height,
        } => {
            let dd = [p[0] - center[0], p[1] - center[1]];
            let q = [c * dd[0] + s * dd[1], -s * dd[0] + c * dd[1]];
            let planar = match section {
                distance::Section::Rect([hx, hy]) => (hx - q[0].abs()).min(hy - q[1].abs()),
                distance::Section::Disc(r) => r - q[0].hypot(q[1]),
            };
            planar.min(half_height - (p[2] - center[2]).abs())
        }
    };
    if depth >= 0.0 {
        return -depth;
    }
    let q = nearest(solid, p);
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}

fn random_solid(rng: &mut SplitMix64) -> Solid {
    let c = [rng.symmetric(), rng.symmetric(), rng.symmetric()];
    match rng.next_u64() % 3 {
        0 => Solid::cuboid(
            c,
            [0.1 + rng.unit(), 0.1 + rng.unit(), 0.1 + rng.unit()],
            3.0 * rng.symmetric(),
        ),
        1 => Solid::cylinder(c, 0.05 + 0.5 * rng.unit(), 0.1 + 2.0 * rng.unit()),
        _ => Solid::sphere(c, 0.05 + 0.5 * rng.unit()),
    }
}

/// A point about the solid's centre, within `spread` of it on each axis.
fn random_point(rng: &mut SplitMix64, solid: &Solid, spread: f64) -> [f64; 3] {
    let c = solid.bounding_sphere().0;
    [
        c[0] + spread * rng.symmetric(),
        c[1] + spread * rng.symmetric(),
        c[2] + spread * rng.symmetric(),
    ]
}

#[test]
fn point_distances_match_the_nearest_point_with_signs_inside_and_out() {
    let mut rng = SplitMix64(11);
    let (mut inside, mut outside) = (0, 0);
    for _ in 0..4000 {
        let solid = random_solid(&mut rng);
        let p = random_point(&mut rng, &solid, 1.0);
        let s = solid.signed(p);
        let r = reference(&solid, p);
        assert!(
            (s.value - r).abs() <= 1e-12,
            "{solid:?} at {p:?}: {} vs {r}",
            s.value
        );
        if r < 0.0 {
            inside += 1;
        } else {
            outside += 1;
        }
        // The gradient is a unit vector, and points away from the nearest point outside.
        let g = s.gradient;
        assert!(((g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt() - 1.0).abs() < 1e-12);
        if r > 1e-9 {
            let q = nearest(&solid, p);
            for k in 0..3 {
                assert!((g[k] - (p[k] - q[k]) / r).abs() < 1e-9);
            }
        }
    }
    assert!(
        inside > 100 && outside > 2000,
        "{inside} inside, {outside} outside"
    );
}

#[test]
fn edges_corners_and_faces_are_exact() {
    // A unit cube at the origin, turned by 30 degrees.
    let yaw = 30f64.to_radians();
    let cube = Solid::cuboid([0.0; 3], [1.0; 3], yaw);
    let turn = |x: f64, y: f64| [x * yaw.cos() - y * yaw.sin(), x * yaw.sin() + y * yaw.cos()];
    // The centre is half a side deep; a face point is on the surface.
    assert_eq!(cube.signed([0.0; 3]).value, -0.5);
    let f = turn(0.5, 0.1);
    assert!(cube.signed([f[0], f[1], 0.2]).value.abs() < 1e-15);
    // Out from a corner along the diagonal.
    let c = turn(0.5 + 0.3, 0.5 + 0.4);
    assert!((cube.signed([c[0], c[1], 0.5 + 1.2]).value - 1.3).abs() < 1e-14);
    // A segment that touches the edge at x = y = 0.5 (cube axes) from outside, crossing
    // it at 45 degrees, has clearance 0; moved out by 1 mm along the diagonal, 1 mm.
    for (gap, want) in [(0.0, 0.0), (1e-3, 1e-3)] {
        let o = 0.5 + gap / 2f64.sqrt();
        let a = turn(o + 0.5, o - 0.5);
        let b = turn(o - 0.5, o + 0.5);
        let seg = distance::segment(&cube, [a[0], a[1], 0.2], [b[0], b[1], 0.2]);
        assert!((seg.value - want).abs() < 1e-15, "gap {gap}: {}", seg.value);
        assert!((seg.t - 0.5).abs() < 1e-9);
    }
    // A segment through the cube: the deepest point is its middle (half a side).
    let a = turn(-2.0, 0.0);
    let b = turn(2.0, 0.0);
    assert!((distance::segment(&cube, [a[0], a[1], 0.0], [b[0], b[1], 0.0]).value + 0.5).abs() < 1e-15);
    // A post's side, top rim and top face.
    let post = Solid::cylinder([1.0, 1.0, 0.0], 0.1, 2.0);
    assert!((post.signed([1.3, 1.0, 0.5]).value - 0.2).abs() < 1e-15);
    assert!((post.signed([1.4, 1.0, 1.4]).value - 0.5).abs() < 1e-15);
    assert!((post.signed([1.05, 1.0, 1.25]).value - 0.25).abs() < 1e-15);
    assert!((post.signed([1.0, 1.0, 0.0]).value + 0.1).abs() < 1e-15);
}

/// The least of the reference over a segment: 2001 samples, then golden section about
/// the best (the reference is convex along the segment).
fn segment_reference(solid: &Solid, a: [f64; 3], b: [f64; 3]) -> f64 {
    let at = |t: f64| std::array::from_fn(|k| a[k] + t * (b[k] - a[k]));
    let f = |t: f64| reference(solid, at(t));
    let m = 2000;
    let k = (0..=m)
        .min_by(|&i, &j| f(i as f64 / m as f64).total_cmp(&f(j as f64 / m as f64)))
        .unwrap();
    let (mut lo, mut hi) = (
        ((k as f64) - 1.0).max(0.0) / m as f64,
        ((k as f64) + 1.0).min(m as f64) / m as f64,
    );
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..100 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(x1) <= f(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    f(0.5 * (lo + hi)).min(f(0.0)).min(f(1.0))
}

#[test]
fn segment_distances_match_sampling_to_1e_9() {
    let mut rng = SplitMix64(12);
    let mut overlapping = 0;
    for _ in 0..600 {
        let solid = random_solid(&mut rng);
        let a = random_point(&mut rng, &solid, 1.5);
        let b = random_point(&mut rng, &solid, 1.5);
        let c = distance::segment(&solid, a, b);
        let r = segment_reference(&solid, a, b);
        assert!(
            (c.value - r).abs() < 1e-9,
            "{solid:?} {a:?} {b:?}: {} vs {r}",
            c.value
        );
        overlapping += (r < 0.0) as usize;
    }
    assert!(overlapping > 60, "{overlapping}");
}

/// Alternating projections between a box (clamped in its own axes) and a solid: the
/// distance of two disjoint convex sets.
fn box_reference(solid: &Solid, c: [f64; 3], r: [[f64; 3]; 3], h: [f64; 3]) -> f64 {
    let into_box = |p: [f64; 3]| -> [f64; 3] {
        let d: [f64; 3] = std::array::from_fn(|k| p[k] - c[k]);
        let s: [f64; 3] =
            std::array::from_fn(|j| (r[0][j] * d[0] + r[1][j] * d[1] + r[2][j] * d[2]).clamp(-h[j], h[j]));
        std::array::from_fn(|i| c[i] + r[i][0] * s[0] + r[i][1] * s[1] + r[i][2] * s[2])
    };
    let mut p = c;
    let mut q = nearest(solid, p);
    for _ in 0..200_000 {
        p = into_box(q);
        let next = nearest(solid, p);
        let moved = (0..3).map(|k| (next[k] - q[k]).abs()).fold(0.0, f64::max);
        q = next;
        if moved < 1e-16 {
            break;
        }
    }
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}

fn random_rotation(rng: &mut SplitMix64) -> [[f64; 3]; 3] {
    let v = [
        2.0 * rng.symmetric(),
        2.0 * rng.symmetric(),
        2.0 * rng.symmetric(),
    ];
    slung::math::quat_to_matrix(slung::math::quat_exp(v))
}

#[test]
fn box_distances_match_alternating_projections_and_sampling() {
    let mut rng = SplitMix64(13);
    let (mut apart, mut overlapping) = (0, 0);
    for _ in 0..300 {
        let solid = random_solid(&mut rng);
        let c = random_point(&mut rng, &solid, 1.2);
        let r = random_rotation(&mut rng);
        let h = [
            0.05 + 0.4 * rng.unit(),
            0.05 + 0.4 * rng.unit(),
            0.05 + 0.4 * rng.unit(),
        ];
        let got = distance::cuboid(&solid, c, r, h);
        // The point it names lies in the box and has the value it reports.
        let d: [f64; 3] = std::array::from_fn(|k| got.point[k] - c[k]);
        for j in 0..3 {
            let s = r[0][j] * d[0] + r[1][j] * d[1] + r[2][j] * d[2];
            assert!(s.abs() <= h[j] + 1e-12);
        }
        assert!((reference(&solid, got.point) - got.value).abs() < 1e-12);
        // No sample of the box does better.
        let m = 12;
        let mut sampled = f64::INFINITY;
        for i in 0..=m {
            for j in 0..=m {
                for k in 0..=m {
                    let s = [i, j, k].map(|v| 2.0 * v as f64 / m as f64 - 1.0);
                    let s = [s[0] * h[0], s[1] * h[1], s[2] * h[2]];
                    let p: [f64; 3] =
                        std::array::from_fn(|a| c[a] + r[a][0] * s[0] + r[a][1] * s[1] + r[a][2] * s[2]);
                    sampled = sampled.min(reference(&solid, p));
                }
            }
        }
        assert!(
            got.value <= sampled + 1e-12,
            "{solid:?}: {} above a sample's {sampled}",
            got.value
        );
        let want = box_reference(&solid, c, r, h);
        if want > 1e-6 {
            assert!(
                (got.value - want).abs() < 1e-9,
                "{solid:?} {c:?}: {} vs {want}",
                got.value
            );
            apart += 1;
        } else {
            // Overlapping: negative, and within the samples' spacing of the best sample.
            assert!(got.value < 1e-9, "{} where the sets meet", got.value);
            let spacing = 2.0 * h.iter().fold(0.0f64, |a, b| a.max(*b)) / m as f64 * 3f64.sqrt();
            assert!(got.value >= sampled - spacing, "{} vs {sampled}", got.value);
            overlapping += 1;
        }
    }
    assert!(
        apart > 100 && overlapping > 30,
        "{apart} apart, {overlapping} overlapping"
    );
}

/// A configuration's state with quadrotors, the load and (rigid) its attitude moved by
/// `dq` (3 n + 3 or 3 n + 6: positions, then the body-frame rotation of the load).
fn moved(team: &Team, x: &[f64], dq: &[f64]) -> Vec<f64> {
    let lay = team.layout();
    let n = team.n();
    let mut y = x.to_vec();
    for i in 0..n {
        for k in 0..3 {
            y[lay.quad_position(i).start + k] += dq[3 * i + k];
        }
    }
    for k in 0..3 {
        y[lay.load_position().start + k] += dq[3 * n + k];
    }
    if let Some(qr) = lay.load_quaternion() {
        let q: [f64; 4] = y[qr.clone()].try_into().unwrap();
        let e = slung::math::quat_exp([dq[3 * n + 3], dq[3 * n + 4], dq[3 * n + 5]]);
        y[qr].copy_from_slice(&slung::math::quat_mul(q, e));
    }
    y
}

fn clutter() -> Environment {
    Environment::parse(
        r#"
[bounds]
min = [-3.0, -3.0, -1.5]
max = [3.0, 3.0, 2.5]
[[obstacle]]
kind = "box"
center = [0.55, 0.2, 0.3]
size = [0.3, 0.2, 3.0]
yaw = 0.4
[[obstacle]]
kind = "cylinder"
center = [-0.5, 0.45, 0.6]
radius = 0.08
height = 2.0
[[obstacle]]
kind = "sphere"
center = [0.1, -0.6, 0.4]
radius = 0.2
"#,
    )
    .unwrap()
}

#[test]
fn clearance_gradients_match_central_differences() {
    let env = clutter();
    for name in ["crazyflie3", "triangle3", "box4"] {
        let team = Team::open(name).unwrap();
        let eq = slung::symmetric_formation(&team, 0.6, [0.0, 0.0, 0.0], 0.0).unwrap();
        let mut rng = SplitMix64(21);
        let dim = 3 * team.n() + if team.rigid_body().is_some() { 6 } else { 3 };
        let mut checked = 0;
        for _ in 0..20 {
            let jiggle: Vec<f64> = (0..dim).map(|_| 0.15 * rng.symmetric()).collect();
            let x = moved(&team, &eq.state, &jiggle);
            let list = clearances(&team, &env, &x);
            let grads: Vec<Vec<f64>> = list.iter().map(|c| c.gradient(&team, &x)).collect();
            let h = 1e-6;
            for k in 0..dim {
                let mut e = vec![0.0; dim];
                e[k] = h;
                let up = clearances(&team, &env, &moved(&team, &x, &e));
                e[k] = -h;
                let down = clearances(&team, &env, &moved(&team, &x, &e));
                for (m, c) in list.iter().enumerate() {
                    // A box overlapping a prism has its least on a corner of a piecewise
                    // linear function, where the value is not differentiable in the pose.
                    if c.body == Body::Load
                        && team.rigid_body().is_some()
                        && c.value < 0.0
                        && matches!(c.other, Other::Obstacle(_))
                    {
                        continue;
                    }
                    let fd = (up[m].value - down[m].value) / (2.0 * h);
                    // Central differences of a smooth function: error ~ h^2 f''' plus
                    // rounding 1e-16 / h; kinks (a nearest feature changing) are rare.
                    assert!(
                        (fd - grads[m][k]).abs() < 2e-6,
                        "{name} {c}: d/dq[{k}] {} vs {fd}",
                        grads[m][k]
                    );
                    checked += (k == 0) as usize;
                }
            }
        }
        assert!(checked > 200, "{name}: {checked}");
    }
}

#[test]
fn the_least_clearance_is_the_least_of_the_list() {
    let env = Environment::open(dynobench("forest_6robots.env.toml")).unwrap();
    let team = Team::open("crazyflie6").unwrap();
    let mut rng = SplitMix64(31);
    for _ in 0..200 {
        let p = [
            1.0 + 1.5 * rng.symmetric(),
            rng.symmetric(),
            0.3 * rng.symmetric(),
        ];
        let eq = slung::symmetric_formation(&team, 0.4 + 0.5 * rng.unit(), p, 0.0).unwrap();
        let list = clearances(&team, &env, &eq.state);
        let least = least_clearance(&team, &env, &eq.state).unwrap();
        let min = list.iter().map(|c| c.value).fold(f64::INFINITY, f64::min);
        assert_eq!(least.value, min);
        assert!(
            list.iter()
                .any(|c| c.body == least.body && c.other == least.other && c.value == min)
        );
    }
    // 13 bodies against 11 posts and the bounds, 15 quadrotor pairs, 30 cable-quadrotor pairs.
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    assert_eq!(clearances(&team, &env, &eq.state).len(), 13 * 11 + 13 + 15 + 30);
}

#[test]
fn pairs_are_the_ones_model_md_lists() {
    let team = Team::open("box4").unwrap();
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let list = clearances(&team, &Environment::default(), &eq.state);
    // 6 quadrotor pairs, 12 cable-quadrotor pairs, and 6 cable pairs (box4's attachments differ).
    assert_eq!(
        list.iter()
            .filter(|c| matches!(c.other, Other::Quadrotor(_)) && matches!(c.body, Body::Quadrotor(_)))
            .count(),
        6
    );
    assert_eq!(
        list.iter()
            .filter(|c| matches!(c.body, Body::Cable(_)) && matches!(c.other, Other::Quadrotor(_)))
            .count(),
        12
    );
    assert_eq!(
        list.iter().filter(|c| matches!(c.other, Other::Cable(_))).count(),
        6
    );
    // Quadrotor spheres: |x_i - x_j| - r_i - r_j.
    let lay = team.layout();
    let x0: [f64; 3] = eq.state[lay.quad_position(0)].try_into().unwrap();
    let x1: [f64; 3] = eq.state[lay.quad_position(1)].try_into().unwrap();
    let d = ((x0[0] - x1[0]).powi(2) + (x0[1] - x1[1]).powi(2) + (x0[2] - x1[2]).powi(2)).sqrt();
    let r = team.quads()[0].collision_radius;
    assert_eq!(r, 1.5 * team.quads()[0].arm_length);
    let c = list
        .iter()
        .find(|c| c.body == Body::Quadrotor(0) && c.other == Other::Quadrotor(1))
        .unwrap();
    assert!((c.value - (d - 2.0 * r)).abs() < 1e-15);
}

#[test]
fn collision_radii_are_read_with_their_defaults_and_overrides() {
    let team = slung::Scenario::parse(
        "[quadrotor]\narm_length = 0.2\n[team]\ncount = 3\n[[team.override]]\nindex = 1\nquadrotor = { arm_length = 0.1 }\ncable = { collision_radius = 0.02 }\n[[team.override]]\nindex = 2\nquadrotor = { collision_radius = 0.5 }\n",
    )
    .unwrap()
    .team()
    .unwrap();
    let radii: Vec<f64> = team.quads().iter().map(|q| q.collision_radius).collect();
    assert_eq!(radii, vec![1.5 * 0.2, 1.5 * 0.1, 0.5]);
    assert_eq!(team.cables()[1].collision_radius, 0.02);
    assert_eq!(team.cables()[0].collision_radius, 0.0);
    assert_eq!(team.load().collision_radius, 0.0);
    let bad = slung::Scenario::parse("[cable]\ncollision_radius = -0.1\n[team]\ncount = 2\n")
        .unwrap()
        .team();
    assert!(bad.unwrap_err().to_string().contains("cable.collision_radius"));
}

#[test]
fn crazyflie_teams_are_built_in_and_equal_the_benchmark_files() {
    for n in 2..=6 {
        let name = format!("crazyflie{n}");
        assert!(slung::model::builtin_names().contains(&name.as_str()));
        let built_in = Team::open(&name).unwrap();
        let file = Team::open(&dynobench(&format!("{name}.toml")).to_string_lossy()).unwrap();
        assert_eq!(built_in, file);
        assert_eq!(built_in.n(), n);
        assert_eq!(built_in.quads()[0].collision_radius, 0.1);
        assert_eq!(built_in.load().collision_radius, 0.01);
    }
}

#[test]
fn every_benchmark_task_reads_and_its_start_is_at_rest() {
    let mut read = 0;
    for scene in ["empty", "forest", "window", "maze"] {
        for n in 2..=6 {
            let path = dynobench(&format!("{scene}_{n}robots.task.toml"));
            let task = Task::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(task.team.n(), n);
            // At rest: the dynamics vanish at the start (velocities zero, forces balanced).
            let mut dx = vec![0.0; task.start.state.len()];
            task.team.f(&task.start.state, &task.start.input, &mut dx);
            let worst = dx.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            assert!(worst < 1e-9, "{scene} {n}: |f| = {worst}");
            // The tensions are the cable law's at those positions.
            let t = task.team.tensions(&task.start.state);
            for (a, b) in t.iter().zip(&task.start.tensions) {
                assert!((a - b).abs() < 1e-12 * b.max(1.0));
            }
            assert!(
                least_clearance(&task.team, &task.environment, &task.start.state)
                    .unwrap()
                    .value
                    >= task.margin
            );
            read += 1;
        }
    }
    assert_eq!(read, 20);
}

#[test]
fn bad_environments_and_tasks_are_refused_by_name() {
    let env = |text: &str| Environment::parse(text).unwrap_err().to_string();
    let cases: &[(&str, &[&str])] = &[
        (
            "[[obstacle]]\nkind = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, -1.0, 1.0]\n",
            &["obstacle[0].size[1]", "positive"],
        ),
        (
            "[[obstacle]]\nkind = \"sphere\"\ncenter = [0.0, nan, 0.0]\nradius = 1.0\n",
            &["obstacle[0].center[1]", "finite"],
        ),
        (
            "[[obstacle]]\nkind = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nsize = 2.0\n",
            &["unknown field `size`"],
        ),
        (
            "[[obstacle]]\nkind = \"cone\"\ncenter = [0.0, 0.0, 0.0]\n",
            &["unknown variant `cone`"],
        ),
        (
            "[[obstacle]]\nkind = \"box\"\ncenter = [0.0, 0.0]\nsize = [1.0, 1.0, 1.0]\n",
            &["exactly 3 numbers"],
        ),
        (
            "[bounds]\nmin = [0.0, 0.0, 0.0]\nmax = [1.0, 0.0, 1.0]\n",
            &["bounds.max[1]", "min < max"],
        ),
        ("[wall]\nx = 1\n", &["unknown field `wall`"]),
    ];
    for (text, needles) in cases {
        let e = env(text);
        for needle in *needles {
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
    let dir = std::env::temp_dir().join(format!("slung-world-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("post.toml"),
        "[bounds]\nmin = [-2.0, -2.0, -1.0]\nmax = [2.0, 2.0, 2.0]\n[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 0.0, 0.0]\nradius = 0.1\nheight = 3.0\n",
    )
    .unwrap();
    let task = |body: &str| {
        Task::parse(
            &format!("scenario = \"crazyflie3\"\nenvironment = \"post.toml\"\n{body}"),
            &dir,
        )
        .map(|_| ())
        .unwrap_err()
        .to_string()
    };
    let cases: &[(&str, &[&str])] = &[
        // The post swallows the start's load.
        (
            "[start]\nload = [1.0, 0.0, 0.0]\n[goal]\nload = [-1.0, 0.0, 0.0]\n",
            &["start", "is not clear", "obstacle 0"],
        ),
        (
            "[start]\nload = [-1.0, 0.0, 0.0]\n[goal]\nload = [3.0, 0.0, 0.0]\n",
            &["goal.load", "outside the bounds"],
        ),
        (
            "[start]\nload = [-1.0, 0.0, 0.0]\n[goal]\nload = [1.0, 0.05, 0.0]\n",
            &["goal.load", "obstacle 0"],
        ),
        // A quadrotor below the load would need a negative tension.
        (
            "[start]\nload = [-1.0, 0.0, 0.0]\nquadrotors = [[-1.0, 0.3, 0.4], [-1.0, -0.3, 0.4], [-1.0, 0.0, -0.5]]\n[goal]\nload = [0.0, 0.0, 0.0]\n",
            &["start.quadrotors[2]", "tension", "only pulls"],
        ),
        (
            "[start]\nload = [-1.0, 0.0, 0.0]\nquadrotors = [[-1.0, 0.3, 0.4], [-1.0, -0.3, 0.4]]\n[goal]\nload = [0.0, 0.0, 0.0]\n",
            &["start.quadrotors", "2 positions for a team of 3"],
        ),
        (
            "[start]\nload = [-1.0, 0.0, 0.0]\nquadrotors = [[-1.0, 0.3, 0.4], [-1.0, -0.3, 0.4], [-0.2, 0.0, 0.9]]\n[goal]\nload = [0.0, 0.0, 0.0]\n",
            &["start.quadrotors[2]", "cable is 0.5 m long"],
        ),
        (
            "margin = -1.0\n[start]\nload = [-1.0, 0.0, 0.0]\n[goal]\nload = [0.0, 0.0, 0.0]\n",
            &["margin"],
        ),
        (
            "[start]\nload = [-1.0, 0.0, 0.0]\nload_attitude = [0.0, 0.0, 0.1]\n[goal]\nload = [0.0, 0.0, 0.0]\n",
            &["start.load_attitude", "rigid"],
        ),
        (
            "[start]\nload = [-1.0, 0.0, 0.0]\n[goal]\nload = [0.0, 0.0, 0.0]\nspeed = 1.0\n",
            &["unknown field `speed`"],
        ),
    ];
    for (body, needles) in cases {
        let e = task(body);
        for needle in *needles {
            assert!(e.contains(needle), "{body}: {e}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn signed_distance_hessians_match_differences_of_the_gradient() {
    let mut rng = SplitMix64(41);
    let (mut curved, mut checked, mut off) = (0, 0, 0);
    for _ in 0..3000 {
        let solid = random_solid(&mut rng);
        let p = random_point(&mut rng, &solid, 1.0);
        let h = solid.hessian(p);
        let step = 1e-6;
        for j in 0..3 {
            let mut up = p;
            let mut down = p;
            up[j] += step;
            down[j] -= step;
            let (gu, gd) = (solid.signed(up).gradient, solid.signed(down).gradient);
            for i in 0..3 {
                let fd = (gu[i] - gd[i]) / (2.0 * step);
                checked += 1;
                // A difference that straddles a kink (a face meeting an edge's region,
                // a medial plane inside) is no second derivative: such points are rare.
                off += usize::from((fd - h[i][j]).abs() > 1e-5 * (1.0 + fd.abs()));
            }
        }
        curved += usize::from(h.iter().flatten().any(|v| v.abs() > 1e-9));
    }
    assert!(curved > 1000, "{curved} curved");
    assert!(off * 1000 < checked, "{off} of {checked} entries off");
}

/// A segment's least signed distance: its Hessian in the two ends against differences
/// of its gradient `((1 - t) g, t g)`, where the segment is apart from the solid (there
/// the least is smooth in the ends; inside, its least sits on a kink of the piecewise
/// distance and the Hessian is one side's curvature, which the optimisers take as an
/// approximation while a row is broken).
#[test]
fn segment_hessians_match_differences_of_the_gradient() {
    let mut rng = SplitMix64(43);
    let grad = |solid: &Solid, a: [f64; 3], b: [f64; 3]| -> [f64; 6] {
        let c = distance::segment(solid, a, b);
        std::array::from_fn(|k| {
            if k < 3 {
                (1.0 - c.t) * c.gradient[k]
            } else {
                c.t * c.gradient[k - 3]
            }
        })
    };
    let (mut checked, mut off, mut interior) = (0, 0, 0);
    for _ in 0..1500 {
        let solid = random_solid(&mut rng);
        let a = random_point(&mut rng, &solid, 1.5);
        let b = random_point(&mut rng, &solid, 1.5);
        let c = distance::segment(&solid, a, b);
        if c.value <= 1e-3 {
            continue;
        }
        let h = distance::segment_hessian(&solid, a, b, &c);
        interior += usize::from(c.t > 0.0 && c.t < 1.0);
        let step = 1e-6;
        for j in 0..6 {
            let (mut au, mut bu, mut ad, mut bd) = (a, b, a, b);
            if j < 3 {
                au[j] += step;
                ad[j] -= step;
            } else {
                bu[j - 3] += step;
                bd[j - 3] -= step;
            }
            let (gu, gd) = (grad(&solid, au, bu), grad(&solid, ad, bd));
            for i in 0..6 {
                let fd = (gu[i] - gd[i]) / (2.0 * step);
                checked += 1;
                off += usize::from((fd - h[i][j]).abs() > 1e-4 * (1.0 + fd.abs()));
            }
        }
    }
    assert!(interior > 300, "{interior}");
    // A difference that straddles a change of the nearest feature is no derivative.
    assert!(off * 1000 < checked, "{off} of {checked} entries off");
}

/// MODEL.md's example environment and task, as written there, read and checked.
#[test]
fn model_md_examples_are_read() {
    let env_text = "[bounds]\nmin = [-1.0, -1.5, -1.0]\nmax = [ 4.5,  1.5,  2.0]\n\n\
        [[obstacle]]\nkind = \"box\"\ncenter = [0.5, 0.4, 0.0]\nsize = [0.4, 0.4, 3.0]\nyaw = 0.0\n\n\
        [[obstacle]]\nkind = \"cylinder\"\ncenter = [2.0, 0.8, 0.0]\nradius = 0.05\nheight = 3.0\n\n\
        [[obstacle]]\nkind = \"sphere\"\ncenter = [3.0, -0.5, 0.5]\nradius = 0.2\n";
    let env = Environment::parse(env_text).unwrap();
    assert_eq!(env.obstacles().len(), 3);
    assert_eq!(env.bounds().unwrap().max, [4.5, 1.5, 2.0]);
    let dir = std::env::temp_dir().join(format!("slung-model-md-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("window.toml"), env_text).unwrap();
    let task_text = "scenario = \"crazyflie3\"\nenvironment = \"window.toml\"\nmargin = 0.0\n\n\
        [start]\nload = [-0.5, 0.0, 0.0]\n\n[goal]\nload = [3.5, 0.0, 0.0]\n";
    std::fs::write(dir.join("task.toml"), task_text).unwrap();
    let task = Task::open(dir.join("task.toml")).unwrap();
    assert_eq!(task.team.n(), 3);
    assert_eq!(task.environment.obstacles().len(), 3);
    assert_eq!(task.goal.load, [3.5, 0.0, 0.0]);
    // Without quadrotors: the symmetric formation at rest about the load.
    let lay = task.team.layout();
    assert_eq!(&task.start.state[lay.load_position()], &[-0.5, 0.0, 0.0]);
    let mut f = vec![0.0; lay.state_len()];
    task.team.f(&task.start.state, &task.start.input, &mut f);
    assert!(f.iter().all(|v| v.abs() < 1e-9), "{f:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
