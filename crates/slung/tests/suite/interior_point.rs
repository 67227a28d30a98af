//! The dense interior-point method (`opt::dense`, through `Backend::Dense`) on its own:
//! Hock-Schittkowski problems against their published optima, the KKT conditions at the
//! returned point, inertia correction on a nonconvex problem, filter acceptance of a
//! step that raises the objective, starts outside the bounds, degenerate and
//! contradictory constraints. pounce solves the same problems as a second opinion.

use num_dual::HyperDual64;
use slung::math::Scalar;
use slung::opt::{Backend, INF, KKT_LIMIT, Nlp, SolveStatus, SolverSettings, kkt_error, solve, violation};

/// A small problem given by one generic function that returns `f` and fills `c`.
#[derive(Clone)]
struct Problem {
    name: &'static str,
    n: usize,
    m: usize,
    xl: Vec<f64>,
    xu: Vec<f64>,
    cl: Vec<f64>,
    cu: Vec<f64>,
    eval: fn(&[HyperDual64], &mut [HyperDual64]) -> HyperDual64,
}

/// `f` and `c` of a problem for any scalar (f64 values come from `re`).
fn generic<T: Scalar>(name: &str, x: &[T], c: &mut [T]) -> T {
    let k = |v: f64| T::from(v);
    match name {
        // HS 1: Rosenbrock with x2 >= -1.5 (a bound).
        "hs001" => (x[1] - x[0] * x[0]).powi(2) * 100.0 + (k(1.0) - x[0]).powi(2),
        "hs014" => {
            c[0] = x[0] - x[1] * 2.0 + 1.0;
            c[1] = -x[0] * x[0] * 0.25 - x[1] * x[1] + 1.0;
            (x[0] - 2.0).powi(2) + (x[1] - 1.0).powi(2)
        }
        "hs003" => x[1] + (x[1] - x[0]).powi(2) * 1e-5,
        "hs004" => (x[0] + 1.0).powi(3) / 3.0 + x[1],
        "hs005" => (x[0] + x[1]).sin() + (x[0] - x[1]).powi(2) - x[0] * 1.5 + x[1] * 2.5 + 1.0,
        "hs006" => {
            c[0] = (x[1] - x[0] * x[0]) * 10.0;
            (k(1.0) - x[0]).powi(2)
        }
        "hs007" => {
            c[0] = (x[0] * x[0] + 1.0).powi(2) + x[1] * x[1] - 4.0;
            (x[0] * x[0] + 1.0).ln() - x[1]
        }
        "hs010" => {
            c[0] = x[0] * x[0] * (-3.0) + x[0] * x[1] * 2.0 - x[1] * x[1] + 1.0;
            x[0] - x[1]
        }
        "hs011" => {
            c[0] = -x[0] * x[0] + x[1];
            (x[0] - 5.0).powi(2) + x[1] * x[1] - 25.0
        }
        "hs012" => {
            c[0] = k(25.0) - x[0] * x[0] * 4.0 - x[1] * x[1];
            x[0] * x[0] * 0.5 + x[1] * x[1] - x[0] * x[1] - x[0] * 7.0 - x[1] * 7.0
        }
        "hs035" => {
            c[0] = k(3.0) - x[0] - x[1] - x[2] * 2.0;
            k(9.0) - x[0] * 8.0 - x[1] * 6.0 - x[2] * 4.0
                + x[0] * x[0] * 2.0
                + x[1] * x[1] * 2.0
                + x[2] * x[2]
                + x[0] * x[1] * 2.0
                + x[0] * x[2] * 2.0
        }
        "hs039" => {
            c[0] = x[1] - x[0].powi(3) - x[2] * x[2];
            c[1] = x[0] * x[0] - x[1] - x[3] * x[3];
            -x[0]
        }
        "hs040" => {
            c[0] = x[0].powi(3) + x[1] * x[1] - 1.0;
            c[1] = x[0] * x[0] * x[3] - x[2];
            c[2] = x[3] * x[3] - x[1];
            -(x[0] * x[1] * x[2] * x[3])
        }
        "hs043" => {
            let sq = |v: T| v * v;
            c[0] = k(8.0) - sq(x[0]) - sq(x[1]) - sq(x[2]) - sq(x[3]) - x[0] + x[1] - x[2] + x[3];
            c[1] = k(10.0) - sq(x[0]) - sq(x[1]) * 2.0 - sq(x[2]) - sq(x[3]) * 2.0 + x[0] + x[3];
            c[2] = k(5.0) - sq(x[0]) * 2.0 - sq(x[1]) - sq(x[2]) - x[0] * 2.0 + x[1] + x[3];
            sq(x[0]) + sq(x[1]) + sq(x[2]) * 2.0 + sq(x[3]) - x[0] * 5.0 - x[1] * 5.0 - x[2] * 21.0
                + x[3] * 7.0
        }
        "hs071" => {
            c[0] = x[0] * x[1] * x[2] * x[3];
            c[1] = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3];
            x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]
        }
        // Nonconvex: a double well, from a start where the Hessian is negative.
        "well" => x[0].powi(4) * 0.25 - x[0] * x[0] * 0.5,
        "maratos" => {
            c[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
            (x[0] * x[0] + x[1] * x[1] - 1.0) * 2.0 - x[0]
        }
        // The objective must rise: min x subject to x - 1 >= 0 from x = 0.
        "rise" => {
            c[0] = x[0] - 1.0;
            x[0]
        }
        // Degenerate: the same equality twice (a rank-deficient Jacobian).
        "twice" => {
            c[0] = x[0] + x[1] - 1.0;
            c[1] = x[0] + x[1] - 1.0;
            x[0] * x[0] + x[1] * x[1]
        }
        // Degenerate: a bound and a constraint that are the same (multipliers not unique).
        "bound_and_row" => {
            c[0] = x[0] - 1.0;
            x[0] * x[0] + (x[1] - 2.0).powi(2)
        }
        // Contradictory: x1 + x2 = 1 and = 2.
        "contradiction" => {
            c[0] = x[0] + x[1] - 1.0;
            c[1] = x[0] + x[1] - 2.0;
            x[0] * x[0] + x[1] * x[1]
        }
        other => panic!("no problem {other}"),
    }
}

macro_rules! problem {
    ($name:literal) => {{
        fn eval(x: &[HyperDual64], c: &mut [HyperDual64]) -> HyperDual64 {
            generic($name, x, c)
        }
        eval as fn(&[HyperDual64], &mut [HyperDual64]) -> HyperDual64
    }};
}

impl Problem {
    fn new(
        name: &'static str,
        xl: Vec<f64>,
        xu: Vec<f64>,
        cl: Vec<f64>,
        cu: Vec<f64>,
        eval: fn(&[HyperDual64], &mut [HyperDual64]) -> HyperDual64,
    ) -> Self {
        Self {
            name,
            n: xl.len(),
            m: cl.len(),
            xl,
            xu,
            cl,
            cu,
            eval,
        }
    }

    /// `f`, `c` and their first derivatives along `e_a` (and second along `e_a`, `e_b`).
    fn run(&self, x: &[f64], a: Option<usize>, b: Option<usize>) -> (HyperDual64, Vec<HyperDual64>) {
        let xs: Vec<HyperDual64> = x
            .iter()
            .enumerate()
            .map(|(j, v)| {
                let mut h = HyperDual64::from(*v);
                if Some(j) == a {
                    h.eps1 = 1.0;
                }
                if Some(j) == b {
                    h.eps2 = 1.0;
                }
                h
            })
            .collect();
        let mut c = vec![HyperDual64::from(0.0); self.m];
        let f = (self.eval)(&xs, &mut c);
        (f, c)
    }
}

impl Nlp for Problem {
    fn num_variables(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        self.m
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.xl);
        upper.copy_from_slice(&self.xu);
    }
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.cl);
        upper.copy_from_slice(&self.cu);
    }
    fn objective(&self, x: &[f64]) -> f64 {
        self.run(x, None, None).0.re
    }
    fn gradient(&self, x: &[f64], grad: &mut [f64]) {
        for (j, g) in grad.iter_mut().enumerate() {
            *g = self.run(x, Some(j), None).0.eps1;
        }
    }
    fn constraints(&self, x: &[f64], c: &mut [f64]) {
        for (v, h) in c.iter_mut().zip(self.run(x, None, None).1) {
            *v = h.re;
        }
    }
    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        (0..self.m)
            .flat_map(|r| (0..self.n).map(move |c| (r, c)))
            .collect()
    }
    fn jacobian_values(&self, x: &[f64], values: &mut [f64]) {
        for j in 0..self.n {
            let c = self.run(x, Some(j), None).1;
            for r in 0..self.m {
                values[r * self.n + j] = c[r].eps1;
            }
        }
    }
    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        (0..self.n).flat_map(|i| (0..=i).map(move |j| (i, j))).collect()
    }
    fn hessian_values(&self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        let mut k = 0;
        for i in 0..self.n {
            for j in 0..=i {
                let (f, c) = self.run(x, Some(i), Some(j));
                values[k] =
                    sigma * f.eps1eps2 + c.iter().zip(lambda).map(|(c, l)| l * c.eps1eps2).sum::<f64>();
                k += 1;
            }
        }
    }
}

fn dense() -> SolverSettings {
    SolverSettings {
        backend: Backend::Dense,
        ..SolverSettings::default()
    }
}

fn pounce() -> SolverSettings {
    SolverSettings {
        backend: Backend::Pounce,
        ..SolverSettings::default()
    }
}

const U: f64 = INF;

/// Hock-Schittkowski problems: the problem, its start and its published optimum.
fn hock_schittkowski() -> Vec<(Problem, Vec<f64>, f64)> {
    let free = |n: usize| (vec![-U; n], vec![U; n]);
    let (f2, f4) = (free(2), free(4));
    vec![
        (
            Problem::new(
                "hs001",
                vec![-U, -1.5],
                vec![U; 2],
                vec![],
                vec![],
                problem!("hs001"),
            ),
            vec![-2.0, 1.0],
            0.0,
        ),
        (
            Problem::new(
                "hs014",
                f2.0.clone(),
                f2.1.clone(),
                vec![0.0, 0.0],
                vec![0.0, U],
                problem!("hs014"),
            ),
            vec![2.0, 2.0],
            9.0 - 2.875 * 7f64.sqrt(),
        ),
        (
            Problem::new(
                "hs003",
                vec![-U, 0.0],
                vec![U; 2],
                vec![],
                vec![],
                problem!("hs003"),
            ),
            vec![10.0, 1.0],
            0.0,
        ),
        (
            Problem::new(
                "hs004",
                vec![1.0, 0.0],
                vec![U; 2],
                vec![],
                vec![],
                problem!("hs004"),
            ),
            vec![1.125, 0.125],
            8.0 / 3.0,
        ),
        (
            Problem::new(
                "hs005",
                vec![-1.5, -3.0],
                vec![4.0, 3.0],
                vec![],
                vec![],
                problem!("hs005"),
            ),
            vec![0.0, 0.0],
            -(3f64.sqrt() / 2.0) - std::f64::consts::PI / 3.0,
        ),
        (
            Problem::new(
                "hs006",
                f2.0.clone(),
                f2.1.clone(),
                vec![0.0],
                vec![0.0],
                problem!("hs006"),
            ),
            vec![-1.2, 1.0],
            0.0,
        ),
        (
            Problem::new(
                "hs007",
                f2.0.clone(),
                f2.1.clone(),
                vec![0.0],
                vec![0.0],
                problem!("hs007"),
            ),
            vec![2.0, 2.0],
            -(3f64.sqrt()),
        ),
        (
            Problem::new(
                "hs010",
                f2.0.clone(),
                f2.1.clone(),
                vec![0.0],
                vec![U],
                problem!("hs010"),
            ),
            vec![-10.0, 10.0],
            -1.0,
        ),
        (
            Problem::new(
                "hs011",
                f2.0.clone(),
                f2.1.clone(),
                vec![0.0],
                vec![U],
                problem!("hs011"),
            ),
            vec![4.9, 0.1],
            -8.498464223,
        ),
        (
            Problem::new(
                "hs012",
                f2.0.clone(),
                f2.1.clone(),
                vec![0.0],
                vec![U],
                problem!("hs012"),
            ),
            vec![0.0, 0.0],
            -30.0,
        ),
        (
            Problem::new(
                "hs035",
                vec![0.0; 3],
                vec![U; 3],
                vec![0.0],
                vec![U],
                problem!("hs035"),
            ),
            vec![0.5; 3],
            1.0 / 9.0,
        ),
        (
            Problem::new(
                "hs039",
                f4.0.clone(),
                f4.1.clone(),
                vec![0.0; 2],
                vec![0.0; 2],
                problem!("hs039"),
            ),
            vec![2.0; 4],
            -1.0,
        ),
        (
            Problem::new(
                "hs040",
                f4.0.clone(),
                f4.1.clone(),
                vec![0.0; 3],
                vec![0.0; 3],
                problem!("hs040"),
            ),
            vec![0.8; 4],
            -0.25,
        ),
        (
            Problem::new(
                "hs043",
                f4.0.clone(),
                f4.1.clone(),
                vec![0.0; 3],
                vec![U; 3],
                problem!("hs043"),
            ),
            vec![0.0; 4],
            -44.0,
        ),
        (
            Problem::new(
                "hs071",
                vec![1.0; 4],
                vec![5.0; 4],
                vec![25.0, 40.0],
                vec![U, 40.0],
                problem!("hs071"),
            ),
            vec![1.0, 5.0, 5.0, 1.0],
            17.0140173,
        ),
    ]
}

#[test]
fn hock_schittkowski_problems_reach_their_published_optima() {
    let mut solved = 0;
    for (p, x0, f_star) in hock_schittkowski() {
        for (label, settings) in [("dense", dense()), ("pounce", pounce())] {
            let (info, p) = solve(p.clone(), &x0, &settings);
            let kkt = kkt_error(&p, &info.x, &info.multipliers);
            println!(
                "{} {label}: {:?} in {} iterations, f = {:.10} (published {:.10}), violation {:.1e}, KKT error {:.1e}",
                p.name, info.status, info.iterations, info.objective, f_star, info.constraint_violation, kkt
            );
            if label == "dense" && p.name == "hs039" {
                // The dense method has no restoration phase: from HS 39's start its
                // iterate leaves the constraints far behind and the line search finds
                // no acceptable step. `Backend::Auto` hands the start to pounce.
                assert!(!info.status.converged(), "hs039 dense: {:?}", info.status);
                let (auto, _) = solve(p.clone(), &x0, &SolverSettings::default());
                assert_eq!(auto.status, SolveStatus::Solved);
                assert_eq!(auto.solver, "pounce");
                assert!((auto.objective - f_star).abs() < 1e-8);
                continue;
            }
            assert_eq!(info.status, SolveStatus::Solved, "{} {label}", p.name);
            // The optima are published to 8 to 10 digits; the solver's tolerance is 1e-10.
            assert!(
                (info.objective - f_star).abs() <= 1e-8 * f_star.abs().max(1.0),
                "{} {label}: f = {} against {f_star}",
                p.name,
                info.objective
            );
            assert!(info.constraint_violation <= 1e-9 && violation(&p, &info.x) <= 1e-9);
            // The KKT conditions of the program itself hold at the returned point (the
            // solvers stop at 1e-10 on their scaled versions).
            assert!(kkt <= 1e-8, "{} {label}: KKT error {kkt:e}", p.name);
            assert_eq!(kkt, info.kkt_error);
            solved += 1;
        }
    }
    // 15 problems: the dense method solves 14 (all but HS 39), pounce all 15.
    assert_eq!(solved, 29);
}

#[test]
fn inertia_correction_finds_a_minimum_from_negative_curvature() {
    // f = x^4/4 - x^2/2 has a maximum at 0 and minima at ±1; at x = 0.1 the Hessian is
    // -0.97, so a plain Newton step goes to the maximum. With inertia correction the
    // method must descend to a minimum.
    let p = Problem::new("well", vec![-U], vec![U], vec![], vec![], problem!("well"));
    let (info, _) = solve(p, &[0.1], &dense());
    println!(
        "well: {:?}, x = {:?}, f = {}",
        info.status, info.x, info.objective
    );
    assert_eq!(info.status, SolveStatus::Solved);
    assert!((info.x[0].abs() - 1.0).abs() < 1e-8, "{:?}", info.x);
    assert!((info.objective + 0.25).abs() < 1e-12);
}

#[test]
fn the_filter_accepts_steps_that_raise_the_objective_to_reach_feasibility() {
    // min x subject to x - 1 >= 0, from x = 0: feasible points all have a larger
    // objective than the start, so the filter must take steps that raise f while they
    // cut the infeasibility.
    let p = Problem::new("rise", vec![-U], vec![U], vec![0.0], vec![U], problem!("rise"));
    let iterates = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let log = iterates.clone();
    let progress: slung::opt::Progress = Box::new(move |it: &slung::opt::Iteration| {
        log.lock().unwrap().push((it.objective, it.primal_infeasibility));
    });
    let (info, _) = slung::opt::solve_with_progress(p, &[0.0], &dense(), Some(progress));
    assert_eq!(info.status, SolveStatus::Solved);
    assert!((info.x[0] - 1.0).abs() < 1e-8, "{:?}", info.x);
    let it = iterates.lock().unwrap();
    let raised = it
        .windows(2)
        .filter(|w| w[1].0 > w[0].0 + 1e-12 && w[1].1 < w[0].1)
        .count();
    println!(
        "rise: {} iterations, {raised} raised f and cut the infeasibility",
        it.len()
    );
    assert!(raised >= 1, "{it:?}");
}

#[test]
fn starts_outside_the_bounds_are_pushed_inside() {
    // HS 71 from its published start moved outside the bounds [1, 5] in every
    // coordinate (the problem is nonconvex: far starts find other local minima).
    let (p, _, f_star) = hock_schittkowski()
        .into_iter()
        .find(|(p, _, _)| p.name == "hs071")
        .unwrap();
    let (info, _) = solve(p, &[0.5, 5.5, 5.5, 0.5], &dense());
    assert_eq!(info.status, SolveStatus::Solved);
    assert!((info.objective - f_star).abs() < 1e-7, "{}", info.objective);
}

#[test]
fn degenerate_constraints_are_solved_and_contradictory_ones_refused() {
    let twice = Problem::new(
        "twice",
        vec![-U; 2],
        vec![U; 2],
        vec![0.0; 2],
        vec![0.0; 2],
        problem!("twice"),
    );
    let (info, p) = solve(twice, &[3.0, -1.0], &dense());
    println!("twice: {:?}, x = {:?}", info.status, info.x);
    assert!(info.status.converged(), "{:?}", info.status);
    assert!((info.x[0] - 0.5).abs() < 1e-8 && (info.x[1] - 0.5).abs() < 1e-8);
    assert!(violation(&p, &info.x) < 1e-9);

    let both = Problem::new(
        "bound_and_row",
        vec![1.0, -U],
        vec![U; 2],
        vec![0.0],
        vec![U],
        problem!("bound_and_row"),
    );
    let (info, _) = solve(both, &[3.0, 0.0], &dense());
    println!(
        "bound and row: {:?}, x = {:?}, KKT {:.1e}",
        info.status, info.x, info.kkt_error
    );
    assert!(info.status.converged(), "{:?}", info.status);
    assert!(
        (info.x[0] - 1.0).abs() < 1e-7 && (info.x[1] - 2.0).abs() < 1e-8,
        "{:?}",
        info.x
    );

    let contradiction = Problem::new(
        "contradiction",
        vec![-U; 2],
        vec![U; 2],
        vec![0.0; 2],
        vec![0.0; 2],
        problem!("contradiction"),
    );
    for settings in [dense(), pounce()] {
        let (info, _) = solve(contradiction.clone(), &[0.0, 0.0], &settings);
        println!(
            "contradiction ({:?}): {:?}, violation {:.2e}",
            settings.backend, info.status, info.constraint_violation
        );
        assert!(!info.status.converged(), "{:?}", info.status);
        assert!(info.constraint_violation >= 0.49, "{}", info.constraint_violation);
    }
}

#[test]
fn a_converged_status_needs_the_kkt_conditions_of_the_program() {
    // HS 35 stopped early (two iterations): whatever a solver says, the answer is judged
    // on the program's own KKT conditions, and the limit is what `Solved` means.
    let (p, x0, _) = hock_schittkowski()
        .into_iter()
        .find(|(p, _, _)| p.name == "hs035")
        .unwrap();
    let early = SolverSettings {
        max_iterations: 2,
        ..dense()
    };
    let (info, p) = solve(p, &x0, &early);
    let kkt = kkt_error(&p, &info.x, &info.multipliers);
    println!("hs035 after 2 iterations: {:?}, KKT error {kkt:.1e}", info.status);
    assert!(kkt > KKT_LIMIT, "{kkt:e}");
    assert!(!matches!(info.status, SolveStatus::Solved));
    // Multipliers of the wrong length cannot be judged.
    assert!(kkt_error(&p, &info.x, &slung::opt::Multipliers::default()).is_nan());
}

/// A convex QP `min x^T P x / 2 + q^T x` s.t. `cl <= G x <= cu`, `xl <= x <= xu`, with
/// exact derivatives, for the dense method; [`BoxQp::conic`] states it for Clarabel.
#[derive(Clone)]
struct BoxQp {
    p: Vec<Vec<f64>>,
    q: Vec<f64>,
    g: Vec<Vec<f64>>,
    xl: Vec<f64>,
    xu: Vec<f64>,
    cl: Vec<f64>,
    cu: Vec<f64>,
}

impl BoxQp {
    fn n(&self) -> usize {
        self.q.len()
    }

    /// The same program for Clarabel: equality rows (`cl = cu`) in the zero cone, each
    /// finite side of a row or a bound as one row of the nonnegative cone.
    fn conic(&self) -> slung::opt::ConicProgram {
        use slung::opt::{Cone, ConicProgram};
        let n = self.n();
        let mut prog = ConicProgram {
            n,
            q: self.q.clone(),
            tolerance: Some(1e-12),
            ..ConicProgram::default()
        };
        for i in 0..n {
            for j in i..n {
                if self.p[i][j] != 0.0 {
                    prog.p.push((i, j, self.p[i][j]));
                }
            }
        }
        // Rows `a^T x <= b` (or `= b`) as `(a, b)`.
        let (mut eq, mut ineq) = (Vec::<(Vec<f64>, f64)>::new(), Vec::<(Vec<f64>, f64)>::new());
        for (k, row) in self.g.iter().enumerate() {
            if self.cl[k] == self.cu[k] {
                eq.push((row.clone(), self.cu[k]));
                continue;
            }
            if self.cu[k] < U {
                ineq.push((row.clone(), self.cu[k]));
            }
            if self.cl[k] > -U {
                ineq.push((row.iter().map(|v| -v).collect(), -self.cl[k]));
            }
        }
        for j in 0..n {
            let e: Vec<f64> = (0..n).map(|i| f64::from(u8::from(i == j))).collect();
            if self.xu[j] < U {
                ineq.push((e.clone(), self.xu[j]));
            }
            if self.xl[j] > -U {
                ineq.push((e.iter().map(|v| -v).collect(), -self.xl[j]));
            }
        }
        prog.cones = vec![Cone::Zero(eq.len()), Cone::Nonnegative(ineq.len())];
        for (r, (row, b)) in eq.into_iter().chain(ineq).enumerate() {
            for (c, v) in row.into_iter().enumerate() {
                if v != 0.0 {
                    prog.a.push((r, c, v));
                }
            }
            prog.b.push(b);
        }
        prog
    }
}

impl Nlp for BoxQp {
    fn num_variables(&self) -> usize {
        self.n()
    }
    fn num_constraints(&self) -> usize {
        self.g.len()
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.xl);
        upper.copy_from_slice(&self.xu);
    }
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.cl);
        upper.copy_from_slice(&self.cu);
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let px: Vec<f64> = self
            .p
            .iter()
            .map(|r| r.iter().zip(x).map(|(a, b)| a * b).sum())
            .collect();
        (0..self.n()).map(|i| 0.5 * x[i] * px[i] + self.q[i] * x[i]).sum()
    }
    fn gradient(&self, x: &[f64], grad: &mut [f64]) {
        for (i, g) in grad.iter_mut().enumerate() {
            *g = self.q[i] + self.p[i].iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        }
    }
    fn constraints(&self, x: &[f64], c: &mut [f64]) {
        for (v, row) in c.iter_mut().zip(&self.g) {
            *v = row.iter().zip(x).map(|(a, b)| a * b).sum();
        }
    }
    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        let n = self.n();
        (0..self.g.len())
            .flat_map(|r| (0..n).map(move |c| (r, c)))
            .collect()
    }
    fn jacobian_values(&self, _x: &[f64], values: &mut [f64]) {
        for (v, g) in values.iter_mut().zip(self.g.iter().flatten()) {
            *v = *g;
        }
    }
    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        (0..self.n()).flat_map(|i| (0..=i).map(move |j| (i, j))).collect()
    }
    fn hessian_values(&self, _x: &[f64], sigma: f64, _lambda: &[f64], values: &mut [f64]) {
        let mut k = 0;
        for i in 0..self.n() {
            for j in 0..=i {
                values[k] = sigma * self.p[i][j];
                k += 1;
            }
        }
    }
}

/// The dense method's active sets from both sides, against Clarabel (to 1e-12) on one
/// convex QP in three variables (coupled Hessian, the free minimum at `(1, -0.5, 0.8)`):
/// nothing active, each kind of bound active alone (a variable's lower and upper
/// bound, a row's lower and upper side), an equality row with a bound, several
/// together, and the linear term swept so that a bound turns active and inactive
/// again. The dense method stops at a scaled KKT error of 1e-10 with the barrier at
/// 1e-11, so with the Hessian's least eigenvalue near 0.5 the answers agree to about
/// 2e-10 (4e-11 measured; asserted 1e-9); a bound counts as active within 1e-7 of it.
#[test]
fn the_dense_methods_active_sets_match_clarabel() {
    let p = vec![vec![2.0, 0.5, 0.0], vec![0.5, 1.0, 0.2], vec![0.0, 0.2, 1.5]];
    let free = [1.0, -0.5, 0.8];
    let q: Vec<f64> = p
        .iter()
        .map(|r| -r.iter().zip(&free).map(|(a, b)| a * b).sum::<f64>())
        .collect();
    let wide = BoxQp {
        p,
        q,
        g: vec![vec![1.0, 1.0, 1.0]],
        xl: vec![-5.0; 3],
        xu: vec![5.0; 3],
        cl: vec![-10.0],
        cu: vec![10.0],
    };
    // Which bounds an answer sits on: per variable -1 (lower), 1 (upper) or 0, then
    // the row's side (an equality row's is -1).
    let sides = |qp: &BoxQp, x: &[f64]| -> Vec<i8> {
        let at = |v: f64, l: f64, u: f64| {
            if (v - l).abs() < 1e-7 {
                -1
            } else if (v - u).abs() < 1e-7 {
                1
            } else {
                0
            }
        };
        let row: f64 = qp.g[0].iter().zip(x).map(|(a, b)| a * b).sum();
        (0..3)
            .map(|j| at(x[j], qp.xl[j], qp.xu[j]))
            .chain([at(row, qp.cl[0], qp.cu[0])])
            .collect()
    };
    let compare = |name: &str, qp: &BoxQp| -> Vec<i8> {
        let reference = slung::opt::solve_conic(&qp.conic());
        assert_eq!(reference.status, SolveStatus::Solved, "{name}: Clarabel");
        let (info, _) = solve(qp.clone(), &[0.0; 3], &dense());
        assert_eq!(info.status, SolveStatus::Solved, "{name}");
        let d = info
            .x
            .iter()
            .zip(&reference.x)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let (mine, theirs) = (sides(qp, &info.x), sides(qp, &reference.x));
        println!(
            "{name}: {mine:?} in {} iterations, within {d:.1e} of Clarabel",
            info.iterations
        );
        assert!(d < 1e-9, "{name}: {d:e}");
        assert_eq!(mine, theirs, "{name}");
        mine
    };
    let with = |f: &dyn Fn(&mut BoxQp)| {
        let mut qp = wide.clone();
        f(&mut qp);
        qp
    };
    for (name, qp, expect) in [
        ("nothing active", wide.clone(), [0, 0, 0, 0]),
        ("a lower bound", with(&|qp| qp.xl[0] = 1.5), [-1, 0, 0, 0]),
        ("an upper bound", with(&|qp| qp.xu[1] = -0.8), [0, 1, 0, 0]),
        ("a row's lower side", with(&|qp| qp.cl[0] = 2.0), [0, 0, 0, -1]),
        ("a row's upper side", with(&|qp| qp.cu[0] = 0.5), [0, 0, 0, 1]),
        (
            "an equality row and a bound",
            with(&|qp| {
                qp.cl[0] = 0.5;
                qp.cu[0] = 0.5;
                qp.xl[2] = 0.9;
            }),
            [0, 0, -1, -1],
        ),
        (
            "several together",
            with(&|qp| {
                qp.xl[0] = 1.5;
                qp.xu[2] = 0.3;
                qp.cl[0] = 1.6;
            }),
            [-1, 0, 1, -1],
        ),
    ] {
        assert_eq!(compare(name, &qp), expect, "{name}");
    }
    // The free minimum's first coordinate swept from 0 to 3 and back across an upper
    // bound of 2.
    let mut seen: Vec<i8> = Vec::new();
    for s in (0..=12).chain((0..12).rev()) {
        let mut qp = with(&|qp| qp.xu[0] = 2.0);
        qp.q[0] = wide.q[0] - 2.0 * (0.25 * s as f64 - 1.0);
        let sides = compare(&format!("swept to {}", 0.25 * s as f64), &qp);
        if seen.last() != Some(&sides[0]) {
            seen.push(sides[0]);
        }
    }
    println!("x0's upper bound over the sweep: {seen:?}");
    assert_eq!(seen, [0, 1, 0]);
}

/// Each iterate's objective and primal infeasibility, from the progress callback.
fn iterates(p: impl Nlp + Send + 'static, x0: &[f64]) -> (slung::opt::SolveInfo, Vec<(f64, f64)>) {
    let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let sink = log.clone();
    let progress: slung::opt::Progress = Box::new(move |it: &slung::opt::Iteration| {
        sink.lock().unwrap().push((it.objective, it.primal_infeasibility));
    });
    let (info, _) = slung::opt::solve_with_progress(p, x0, &dense(), Some(progress));
    let it = log.lock().unwrap().clone();
    (info, it)
}

/// The start is pushed inside its bounds by Ipopt's rule, `min(κ max(|bound|, 1), κ
/// width)` with `κ = 0.01`: read from the first iterate's objective (`f = x`) for a
/// start on a far lower bound (pushed by its magnitude, 1), on the lower bound of a
/// narrow box (by its width, 0.005), beyond an upper bound alone (by 2), and a row's
/// slack, whose start is the row's value pushed inside its side (the infeasibility of
/// `x >= 5` from `x = 0` is 5.05).
#[test]
fn a_start_on_its_bounds_is_pushed_inside_by_ipopts_rule() {
    let linear = |xl: f64, xu: f64, rows: Vec<(f64, f64)>| BoxQp {
        p: vec![vec![0.0]],
        q: vec![1.0],
        g: rows.iter().map(|_| vec![1.0]).collect(),
        xl: vec![xl],
        xu: vec![xu],
        cl: rows.iter().map(|r| r.0).collect(),
        cu: rows.iter().map(|r| r.1).collect(),
    };
    for (name, qp, x0, first) in [
        ("far lower bound", linear(100.0, 1000.0, vec![]), 100.0, 101.0),
        ("narrow box", linear(0.0, 0.5, vec![]), 0.0, 0.005),
        ("beyond an upper bound", linear(-U, -200.0, vec![]), 0.0, -202.0),
    ] {
        let (_, it) = iterates(qp, &[x0]);
        println!("{name}: first iterate {}", it[0].0);
        assert!(
            (it[0].0 - first).abs() < 1e-12 * first.abs(),
            "{name}: {}",
            it[0].0
        );
    }
    let (_, it) = iterates(linear(-U, U, vec![(5.0, U)]), &[0.0]);
    println!("row x >= 5 from 0: first infeasibility {}", it[0].1);
    assert!((it[0].1 - 5.05).abs() < 1e-12, "{}", it[0].1);
}

/// The Maratos effect: `min 2 (x^2 + y^2 - 1) - x` on the unit circle. Near the
/// circle the full Newton step raises both the objective and the infeasibility (the
/// constraint's curvature), so a filter cuts steps it should take; the second-order
/// correction saves them. From four starts (angle, radius) it reaches (1, 0) in 6, 8,
/// 10 and 5 iterations; without the correction 7, 11, 13 and 7 (measured by removing
/// it).
#[test]
fn the_second_order_correction_keeps_full_steps_on_the_maratos_problem() {
    let p = Problem::new(
        "maratos",
        vec![-U; 2],
        vec![U; 2],
        vec![0.0],
        vec![0.0],
        problem!("maratos"),
    );
    for (angle, radius, most) in [(0.2f64, 0.9, 6), (1.2, 0.9, 8), (2.0, 1.1, 10), (0.8, 1.1, 5)] {
        let (info, _) = iterates(p.clone(), &[radius * angle.cos(), radius * angle.sin()]);
        println!(
            "Maratos from {angle} rad, radius {radius}: {:?} in {} iterations",
            info.status, info.iterations
        );
        assert_eq!(info.status, SolveStatus::Solved);
        assert!(
            (info.x[0] - 1.0).abs() < 1e-9 && info.x[1].abs() < 1e-9,
            "{:?}",
            info.x
        );
        assert!(info.iterations <= most, "{angle} {radius}: {}", info.iterations);
    }
}
