//! The structured QP solver (`opt::ocp`): seeded random stage-structured QPs
//! against Clarabel on the same program stacked densely, the unconstrained case against
//! the plain Riccati answer, and clear statuses for infeasible, degenerate, non-convex
//! and ill-sized programs.

use faer::Mat;
use slung::math::SplitMix64;
use slung::opt::ocp::{
    OcpQp, OcpSolution, OcpStage, QpMethod, QpSettings, QpStatus, solve_ocp, solve_ocp_in_place,
};
use slung::opt::{Cone, ConicProgram, SolveStatus, solve_conic};

/// A random stage-structured QP: `n` stages of `nx` states and `nu` inputs, convex cost
/// (each stage Hessian `M^T M + 0.1 I`, cross term included), dynamics near the identity,
/// input boxes and (`state_bounds`) a bound on the first state at every stage.
fn random_qp(seed: u64, nx: usize, nu: usize, n: usize, u_box: f64, state_bounds: bool) -> OcpQp {
    let mut rng = SplitMix64(seed);
    let mut m = |r: usize, c: usize, s: f64| Mat::from_fn(r, c, |_, _| s * rng.symmetric());
    let mut stages = Vec::new();
    for k in 0..n {
        let last = k + 1 == n;
        let nu_k = if last { 0 } else { nu };
        let mut st = OcpStage::new(nx, nu_k);
        // The stage Hessian [Q S^T; S R] = M^T M + 0.1 I: convex with a cross term.
        let mh = m(nx + nu_k, nx + nu_k, 1.0);
        let h = mh.transpose() * &mh + Mat::<f64>::identity(nx + nu_k, nx + nu_k) * faer::Scale(0.1);
        st.q = Mat::from_fn(nx, nx, |i, j| h[(i, j)]);
        st.s = Mat::from_fn(nu_k, nx, |i, j| h[(nx + i, j)]);
        st.r = Mat::from_fn(nu_k, nu_k, |i, j| h[(nx + i, nx + j)]);
        st.qv = (0..nx).map(|i| m(1, 1, 1.0)[(0, 0)] + i as f64 * 0.0).collect();
        st.rv = (0..nu_k).map(|_| m(1, 1, 1.0)[(0, 0)]).collect();
        if !last {
            let a = Mat::<f64>::identity(nx, nx) + m(nx, nx, 0.2);
            let b = m(nx, nu_k, 1.0);
            let c: Vec<f64> = (0..nx).map(|_| m(1, 1, 0.1)[(0, 0)]).collect();
            st.dynamics = Some((a, b, c));
        }
        let ng = nu_k + usize::from(state_bounds);
        st.cx = Mat::zeros(ng, nx);
        st.cu = Mat::zeros(ng, nu_k);
        st.lower = vec![-u_box; ng];
        st.upper = vec![u_box; ng];
        for i in 0..nu_k {
            st.cu[(i, i)] = 1.0;
        }
        if state_bounds {
            st.cx[(ng - 1, 0)] = 1.0;
            st.lower[ng - 1] = f64::NEG_INFINITY;
            st.upper[ng - 1] = 0.5;
        }
        stages.push(st);
    }
    let x0 = (0..nx)
        .map(|i| if i == 0 { 0.4 } else { 0.1 * i as f64 })
        .collect();
    OcpQp { x0, stages }
}

/// The same program stacked for Clarabel: `z = (x_0, u_0, x_1, u_1, .., x_N)`.
fn stacked(qp: &OcpQp) -> (ConicProgram, Vec<(usize, usize, usize)>) {
    let mut offsets = Vec::new();
    let mut at = 0;
    for st in &qp.stages {
        offsets.push((at, at + st.q.nrows(), st.r.nrows()));
        at += st.q.nrows() + st.r.nrows();
    }
    let mut prog = ConicProgram {
        n: at,
        q: vec![0.0; at],
        // Clarabel to 1e-12, so that the comparison measures the structured solver.
        tolerance: Some(1e-12),
        ..ConicProgram::default()
    };
    let mut row = 0;
    let mut eq_rows = Vec::new();
    let mut ineq_rows = Vec::new();
    for (k, st) in qp.stages.iter().enumerate() {
        let (ox, ou, nu) = offsets[k];
        let nx = st.q.nrows();
        for i in 0..nx {
            for j in i..nx {
                prog.p.push((ox + i, ox + j, st.q[(i, j)]));
            }
            for j in 0..nu {
                prog.p.push((ox + i, ou + j, st.s[(j, i)]));
            }
            prog.q[ox + i] = st.qv[i];
        }
        for i in 0..nu {
            for j in i..nu {
                prog.p.push((ou + i, ou + j, st.r[(i, j)]));
            }
            prog.q[ou + i] = st.rv[i];
        }
        if let Some((a, b, c)) = &st.dynamics {
            let (nx1, _, _) = offsets[k + 1];
            for i in 0..a.nrows() {
                let mut r = vec![(nx1 + i, 1.0)];
                r.extend((0..nx).map(|j| (ox + j, -a[(i, j)])));
                r.extend((0..nu).map(|j| (ou + j, -b[(i, j)])));
                eq_rows.push((r, c[i]));
            }
        }
        for i in 0..st.lower.len() {
            let g: Vec<(usize, f64)> = (0..nx)
                .map(|j| (ox + j, st.cx[(i, j)]))
                .chain((0..nu).map(|j| (ou + j, st.cu[(i, j)])))
                .collect();
            if st.upper[i].is_finite() {
                ineq_rows.push((g.clone(), st.upper[i]));
            }
            if st.lower[i].is_finite() {
                ineq_rows.push((g.iter().map(|(c, v)| (*c, -v)).collect(), -st.lower[i]));
            }
        }
    }
    for i in 0..qp.x0.len() {
        eq_rows.insert(i, (vec![(i, 1.0)], qp.x0[i]));
    }
    let neq = eq_rows.len();
    for (cols, b) in eq_rows.into_iter().chain(ineq_rows.clone()) {
        for (c, v) in cols {
            if v != 0.0 {
                prog.a.push((row, c, v));
            }
        }
        prog.b.push(b);
        row += 1;
    }
    prog.cones = vec![Cone::Zero(neq), Cone::Nonnegative(ineq_rows.len())];
    (prog, offsets)
}

/// Largest difference between the structured solution and Clarabel's (states, inputs).
fn difference(sol: &OcpSolution, z: &[f64], offsets: &[(usize, usize, usize)]) -> f64 {
    let mut worst = 0.0f64;
    for (k, &(ox, ou, nu)) in offsets.iter().enumerate() {
        for (i, v) in sol.x[k].iter().enumerate() {
            worst = worst.max((v - z[ox + i]).abs());
        }
        for i in 0..nu {
            worst = worst.max((sol.u[k][i] - z[ou + i]).abs());
        }
    }
    worst
}

/// Forty seeded programs of three sizes, boxes active at some stages and a state bound:
/// the structured solver and Clarabel agree to 1e-8 (both solve to about 1e-10 in
/// their residuals; the programs are well conditioned, so the solutions agree to that).
#[test]
fn random_programs_match_clarabel() {
    let mut worst = 0.0f64;
    let mut iterations = Vec::new();
    let mut active = 0;
    for seed in 0..40u64 {
        let (nx, nu, n) = [(4, 2, 11), (6, 3, 21), (12, 4, 16)][seed as usize % 3];
        let qp = random_qp(seed, nx, nu, n, 0.5, seed % 2 == 0);
        let sol = solve_ocp(&qp, &QpSettings::default());
        assert_eq!(sol.status, QpStatus::Solved, "seed {seed}: {:?}", sol.residuals);
        let (prog, offsets) = stacked(&qp);
        let reference = solve_conic(&prog);
        assert_eq!(reference.status, SolveStatus::Solved, "seed {seed}");
        let d = difference(&sol, &reference.x, &offsets);
        worst = worst.max(d);
        iterations.push(sol.iterations);
        active += sol.u.iter().flatten().filter(|v| v.abs() > 0.5 - 1e-6).count();
        assert!(
            (sol.objective - reference.objective).abs() <= 1e-8 * (1.0 + reference.objective.abs()),
            "seed {seed}: {} vs {}",
            sol.objective,
            reference.objective
        );
    }
    iterations.sort();
    println!(
        "40 programs: largest difference from Clarabel {worst:.2e}; iterations {}..{} (median {}); {active} inputs at a bound",
        iterations[0], iterations[39], iterations[20]
    );
    assert!(active > 0, "the boxes must be active somewhere");
    assert!(worst < 1e-8, "{worst}");
}

/// Without inequalities the answer is the LQ problem's, found in one Newton step: the
/// first iteration solves it and the second confirms.
#[test]
fn an_unconstrained_program_is_one_riccati_solve() {
    let mut qp = random_qp(7, 6, 3, 21, 0.0, false);
    for st in &mut qp.stages {
        st.cx = Mat::zeros(0, st.q.nrows());
        st.cu = Mat::zeros(0, st.r.nrows());
        st.lower.clear();
        st.upper.clear();
    }
    let sol = solve_ocp(&qp, &QpSettings::default());
    assert_eq!(sol.status, QpStatus::Solved);
    assert!(sol.iterations <= 2, "{}", sol.iterations);
    let (prog, offsets) = stacked(&qp);
    let reference = solve_conic(&prog);
    let d = difference(&sol, &reference.x, &offsets);
    println!("unconstrained: {} iterations, difference {d:.2e}", sol.iterations);
    assert!(d < 1e-8, "{d}");
}

/// Boxes the unconstrained answer stays inside: that answer (one Riccati pass, every
/// multiplier zero), equal to the box-free program's to the last bit. Boxes it crosses:
/// the active set takes over and matches Clarabel; with a state bound as well, the
/// interior point runs and matches it too.
#[test]
fn inactive_bounds_cost_one_riccati_pass() {
    let mut free = random_qp(7, 6, 3, 21, 0.0, false);
    for st in &mut free.stages {
        st.cx = Mat::zeros(0, st.q.nrows());
        st.cu = Mat::zeros(0, st.r.nrows());
        st.lower.clear();
        st.upper.clear();
    }
    let unconstrained = solve_ocp(&free, &QpSettings::default());
    assert_eq!(unconstrained.method, QpMethod::Riccati);
    let largest = unconstrained
        .u
        .iter()
        .flatten()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    for (scale, state_bound) in [(1.01, false), (0.9, false), (0.9, true)] {
        let boxed = random_qp(7, 6, 3, 21, scale * largest, state_bound);
        let sol = solve_ocp(&boxed, &QpSettings::default());
        assert_eq!(sol.status, QpStatus::Solved);
        let reference = solve_conic(&stacked(&boxed).0);
        let d = difference(&sol, &reference.x, &stacked(&boxed).1);
        println!(
            "boxes at {scale} of the largest free input, state bound {state_bound}: {:?}, {} iterations, difference from Clarabel {d:.2e}",
            sol.method, sol.iterations
        );
        assert!(d < 1e-8, "{d}");
        match (scale > 1.0, state_bound) {
            (true, _) => {
                assert_eq!(sol.method, QpMethod::Riccati);
                assert_eq!(sol.iterations, unconstrained.iterations);
                assert_eq!(sol.u, unconstrained.u);
                assert!(
                    sol.lambda
                        .iter()
                        .all(|(l, u)| l.iter().chain(u).all(|v| *v == 0.0))
                );
            }
            (false, false) => assert!(matches!(sol.method, QpMethod::ActiveSet { .. })),
            (false, true) => assert_eq!(sol.method, QpMethod::InteriorPoint),
        }
    }
}

/// Programs whose rows are input boxes alone, from loose to tight boxes: the active set
/// answers (no interior point) and matches Clarabel in the solution and the objective;
/// the interior point on the same programs (a state row added that never binds) agrees
/// in the inputs and in every multiplier.
#[test]
fn box_programs_are_solved_by_the_active_set() {
    let mut worst = 0.0f64;
    let mut worst_lambda = 0.0f64;
    let mut passes = Vec::new();
    let mut fixed = 0;
    for seed in 0..60u64 {
        let (nx, nu, n) = [(4, 2, 11), (6, 3, 21), (12, 4, 16)][seed as usize % 3];
        let u_box = [0.05, 0.2, 0.5, 1.0][(seed / 3) as usize % 4];
        let qp = random_qp(100 + seed, nx, nu, n, u_box, false);
        let sol = solve_ocp(&qp, &QpSettings::default());
        assert_eq!(sol.status, QpStatus::Solved, "seed {seed}");
        let (prog, offsets) = stacked(&qp);
        let reference = solve_conic(&prog);
        assert_eq!(reference.status, SolveStatus::Solved, "seed {seed}");
        worst = worst.max(difference(&sol, &reference.x, &offsets));
        assert!(
            (sol.objective - reference.objective).abs() <= 1e-8 * (1.0 + reference.objective.abs()),
            "seed {seed}"
        );
        match sol.method {
            QpMethod::ActiveSet { passes: p } => passes.push(p),
            QpMethod::Riccati => {}
            other => panic!("seed {seed}: {other:?}"),
        }
        fixed += sol
            .u
            .iter()
            .flatten()
            .filter(|v| v.abs() >= u_box - 1e-12)
            .count();
        let mut with_state_row = qp.clone();
        for st in &mut with_state_row.stages {
            let nx = st.q.nrows();
            let mut cx = Mat::zeros(st.lower.len() + 1, nx);
            cx.as_mut().subrows_mut(0, st.lower.len()).copy_from(&st.cx);
            cx[(st.lower.len(), 0)] = 1.0;
            let mut cu = Mat::zeros(st.lower.len() + 1, st.r.nrows());
            cu.as_mut().subrows_mut(0, st.lower.len()).copy_from(&st.cu);
            (st.cx, st.cu) = (cx, cu);
            st.lower.push(-1e6);
            st.upper.push(1e6);
        }
        let ip = solve_ocp(&with_state_row, &QpSettings::default());
        let expected = match sol.method {
            QpMethod::Riccati => QpMethod::Riccati,
            _ => QpMethod::InteriorPoint,
        };
        assert_eq!(ip.method, expected, "seed {seed}");
        let d: f64 =
            ip.u.iter()
                .flatten()
                .zip(sol.u.iter().flatten())
                .fold(0.0, |a, (x, y)| a.max((x - y).abs()));
        assert!(d < 1e-8, "seed {seed}: {d}");
        for (k, (l, u)) in sol.lambda.iter().enumerate() {
            for i in 0..l.len() {
                worst_lambda = worst_lambda.max((l[i] - ip.lambda[k].0[i]).abs());
                worst_lambda = worst_lambda.max((u[i] - ip.lambda[k].1[i]).abs());
            }
        }
    }
    passes.sort();
    println!(
        "60 box programs: {} by the active set, passes {}..{} (median {}), {fixed} inputs at a bound; largest difference from Clarabel {worst:.2e}, from the interior point's multipliers {worst_lambda:.2e}",
        passes.len(),
        passes[0],
        passes[passes.len() - 1],
        passes[passes.len() / 2]
    );
    assert!(passes.len() >= 50, "{}", passes.len());
    assert!(worst < 1e-8, "{worst}");
    assert!(worst_lambda < 1e-7, "{worst_lambda}");
}

/// A terminal state no input within the boxes can reach: `Infeasible` (Clarabel agrees),
/// never a silent answer.
#[test]
fn an_unreachable_bound_is_infeasible() {
    let mut qp = random_qp(3, 4, 2, 6, 0.01, false);
    let last = qp.stages.last_mut().unwrap();
    last.cx = Mat::from_fn(1, 4, |_, j| f64::from(j == 0));
    last.cu = Mat::zeros(1, 0);
    last.lower = vec![50.0];
    last.upper = vec![f64::INFINITY];
    let sol = solve_ocp(&qp, &QpSettings::default());
    let reference = solve_conic(&stacked(&qp).0);
    println!(
        "unreachable: {:?} after {} iterations; Clarabel {:?}",
        sol.status, sol.iterations, reference.status
    );
    assert_eq!(sol.status, QpStatus::Infeasible);
    assert_eq!(reference.status, SolveStatus::Infeasible);
}

/// A state bound at stage 1 at the edge of what the input boxes can reach: just inside
/// it the program is solved (by the interior point, as Clarabel solves it); just outside
/// it is `Infeasible` at once, the row named, without an interior-point iteration
/// (Clarabel agrees). A zero row whose interval leaves out 0 is named the same way.
#[test]
fn a_row_the_boxes_cannot_reach_is_named_at_once() {
    let base = random_qp(5, 4, 2, 8, 0.2, false);
    // x_1[0] = (A x0 + b)[0] + B[0, :] u_0, u_0 within +-0.2: its largest value.
    let (a, b, c) = base.stages[0].dynamics.as_ref().unwrap();
    let centre = c[0] + (0..4).map(|j| a[(0, j)] * base.x0[j]).sum::<f64>();
    let spread = (0..2).map(|j| 0.2 * b[(0, j)].abs()).sum::<f64>();
    // (side, offset beyond the reach's edge, reachable): a lower bound above the
    // largest value, an upper bound below the smallest; within the rounding margin
    // (1e-9 relative) never named.
    let cases = [
        ("lower", -1e-4, true),
        ("lower", 1e-4, false),
        ("upper", -1e-4, true),
        ("upper", 1e-4, false),
        ("lower", 1e-11, true),
    ];
    for (side, offset, reachable) in cases {
        let mut qp = base.clone();
        let st = &mut qp.stages[1];
        let ng = st.lower.len();
        let mut cx = Mat::zeros(ng + 1, 4);
        cx[(ng, 0)] = 1.0;
        let mut cu = Mat::zeros(ng + 1, 2);
        cu.as_mut().subrows_mut(0, ng).copy_from(&st.cu);
        (st.cx, st.cu) = (cx, cu);
        if side == "lower" {
            st.lower.push(centre + spread + offset);
            st.upper.push(f64::INFINITY);
        } else {
            st.lower.push(f64::NEG_INFINITY);
            st.upper.push(centre - spread - offset);
        }
        let sol = solve_ocp(&qp, &QpSettings::default());
        if offset.abs() < 1e-9 {
            // At the edge to rounding: left to the interior point.
            assert_ne!(sol.method, QpMethod::Unreachable { stage: 1, row: ng });
            continue;
        }
        let reference = solve_conic(&stacked(&qp).0);
        println!(
            "{side} bound {offset:+e} beyond the reach: {:?} by {:?}, {} iterations; Clarabel {:?}",
            sol.status, sol.method, sol.iterations, reference.status
        );
        if reachable {
            assert_eq!(sol.status, QpStatus::Solved);
            assert_eq!(sol.method, QpMethod::InteriorPoint);
            assert_eq!(reference.status, SolveStatus::Solved);
            assert!(difference(&sol, &reference.x, &stacked(&qp).1) < 1e-6);
        } else {
            assert_eq!(sol.status, QpStatus::Infeasible);
            assert_eq!(sol.method, QpMethod::Unreachable { stage: 1, row: ng });
            assert_eq!(sol.iterations, 1);
            assert_eq!(reference.status, SolveStatus::Infeasible);
        }
    }
    let mut qp = base.clone();
    let st = &mut qp.stages[6];
    let ng = st.lower.len();
    st.cx = Mat::zeros(ng + 1, 4);
    let mut cu = Mat::zeros(ng + 1, 2);
    cu.as_mut().subrows_mut(0, ng).copy_from(&st.cu);
    st.cu = cu;
    st.lower.push(0.5);
    st.upper.push(1.0);
    let sol = solve_ocp(&qp, &QpSettings::default());
    assert_eq!(sol.status, QpStatus::Infeasible);
    assert_eq!(sol.method, QpMethod::Unreachable { stage: 6, row: ng });
}

/// Degenerate programs: every input box given twice (dependent constraints), and no
/// cost on the inputs at all (`R = 0`, the inputs bounded by their boxes alone, an LP in
/// `u`): solved, and Clarabel's answer.
#[test]
fn degenerate_programs_are_solved() {
    for case in ["duplicated rows", "no input cost"] {
        let mut qp = random_qp(11, 4, 2, 11, 0.3, false);
        for st in &mut qp.stages {
            match case {
                "duplicated rows" => {
                    let ng = st.lower.len();
                    let (nx, nu) = (st.q.nrows(), st.r.nrows());
                    let cx = st.cx.clone();
                    let cu = st.cu.clone();
                    st.cx = Mat::from_fn(2 * ng, nx, |i, j| cx[(i % ng.max(1), j)]);
                    st.cu = Mat::from_fn(2 * ng, nu, |i, j| cu[(i % ng.max(1), j)]);
                    st.lower = [st.lower.clone(), st.lower.clone()].concat();
                    st.upper = [st.upper.clone(), st.upper.clone()].concat();
                }
                _ => {
                    st.r = Mat::zeros(st.r.nrows(), st.r.nrows());
                    st.s = Mat::zeros(st.s.nrows(), st.s.ncols());
                }
            }
        }
        let sol = solve_ocp(&qp, &QpSettings::default());
        let (prog, offsets) = stacked(&qp);
        let reference = solve_conic(&prog);
        let d = difference(&sol, &reference.x, &offsets);
        println!(
            "{case}: {:?} in {} iterations, difference from Clarabel {d:.2e}",
            sol.status, sol.iterations
        );
        assert_eq!(sol.status, QpStatus::Solved, "{case}");
        assert!(d < 1e-8, "{case}: {d}");
    }
}

/// A concave input cost is refused with the stage, and sizes that do not fit are named.
#[test]
fn non_convex_and_ill_sized_programs_are_refused() {
    let mut qp = random_qp(5, 4, 2, 6, 1.0, false);
    qp.stages[2].r = Mat::<f64>::identity(2, 2) * faer::Scale(-50.0);
    let sol = solve_ocp(&qp, &QpSettings::default());
    assert!(
        matches!(sol.status, QpStatus::NotConvex { .. }),
        "{:?}",
        sol.status
    );
    let mut bad = random_qp(5, 4, 2, 6, 1.0, false);
    bad.x0.pop();
    match solve_ocp(&bad, &QpSettings::default()).status {
        QpStatus::BadInput(m) => assert!(m.contains("x0 has 3 entries"), "{m}"),
        other => panic!("{other:?}"),
    }
    let mut bad = random_qp(5, 4, 2, 6, 1.0, false);
    bad.stages[1].lower[0] = 2.0;
    bad.stages[1].upper[0] = 1.0;
    match solve_ocp(&bad, &QpSettings::default()).status {
        QpStatus::BadInput(m) => assert!(m.contains("not an interval"), "{m}"),
        other => panic!("{other:?}"),
    }
    // A non-finite entry anywhere in a cost or a row, in a program with rows and in one
    // without, by both entry points.
    for rows in [true, false] {
        for (stage, entry) in [(0, 0), (3, 1), (5, 5)] {
            let mut bad = random_qp(5, 4, 2, 6, 1.0, false);
            if !rows {
                for st in &mut bad.stages {
                    st.cx = Mat::zeros(0, st.cx.ncols());
                    st.cu = Mat::zeros(0, st.cu.ncols());
                    st.lower.clear();
                    st.upper.clear();
                }
            }
            bad.stages[stage].q[(entry % 4, entry / 4)] = f64::NAN;
            for status in [
                solve_ocp(&bad, &QpSettings::default()).status,
                solve_ocp_in_place(&mut bad, &QpSettings::default()).status,
            ] {
                match status {
                    QpStatus::BadInput(m) => {
                        assert!(m.contains(&format!("stage {stage}: a cost")), "{m}")
                    }
                    other => panic!("rows {rows}, stage {stage}: {other:?}"),
                }
            }
        }
    }
}

/// The structured solver's active sets from both sides, against Clarabel: one program
/// (6 states, 3 inputs, 21 stages, input boxes and a bound on the first state) whose
/// rows are first all slack, then cut 0.05 inside its free answer one kind at a time
/// (an input's lower side, an input's upper side, the state bound), all three
/// together, and one input's upper side moved from 0.11 outside the free answer to 0.09
/// inside and back (not onto it: at a weakly active bound Clarabel's answer is 4e-7 off). The answer agrees with Clarabel's to 1e-8 every time, and the rows
/// with a multiplier above 1e-6 are exactly the rows cut.
#[test]
fn each_kind_of_bound_binds_alone_and_together() {
    let mut wide = random_qp(7, 6, 3, 21, 100.0, true);
    for st in &mut wide.stages {
        if let Some(last) = st.upper.last_mut()
            && st.lower.last() == Some(&f64::NEG_INFINITY)
        {
            *last = 100.0;
        }
    }
    let free = solve_ocp(&wide, &QpSettings::default());
    assert_eq!(free.status, QpStatus::Solved);
    // (stage, row, upper side?) of the rows with a multiplier.
    let active = |sol: &OcpSolution| -> Vec<(usize, usize, bool)> {
        let mut rows = Vec::new();
        for (k, (l, u)) in sol.lambda.iter().enumerate() {
            for (r, v) in l.iter().enumerate() {
                if *v > 1e-6 {
                    rows.push((k, r, false));
                }
            }
            for (r, v) in u.iter().enumerate() {
                if *v > 1e-6 {
                    rows.push((k, r, true));
                }
            }
        }
        rows
    };
    let check = |name: &str, qp: &OcpQp| -> Vec<(usize, usize, bool)> {
        let sol = solve_ocp(qp, &QpSettings::default());
        assert_eq!(sol.status, QpStatus::Solved, "{name}");
        let (prog, offsets) = stacked(qp);
        let reference = solve_conic(&prog);
        assert_eq!(reference.status, SolveStatus::Solved, "{name}");
        let d = difference(&sol, &reference.x, &offsets);
        let rows = active(&sol);
        println!(
            "{name}: rows {rows:?} active, {} iterations, within {d:.1e} of Clarabel",
            sol.iterations
        );
        assert!(d < 1e-8, "{name}: {d:e}");
        rows
    };
    assert!(check("all slack", &wide).is_empty());
    let state_row = 3;
    let lower = (5, 0, false, free.u[5][0] + 0.05);
    let upper = (8, 1, true, free.u[8][1] - 0.05);
    let state = (10, state_row, true, free.x[10][0] - 0.05);
    let cut = |rows: &[(usize, usize, bool, f64)]| {
        let mut qp = wide.clone();
        for &(k, r, up, v) in rows {
            if up {
                qp.stages[k].upper[r] = v;
            } else {
                qp.stages[k].lower[r] = v;
            }
        }
        qp
    };
    let key = |rows: &[(usize, usize, bool, f64)]| -> Vec<(usize, usize, bool)> {
        rows.iter().map(|&(k, r, up, _)| (k, r, up)).collect()
    };
    for (name, rows) in [
        ("an input's lower side", vec![lower]),
        ("an input's upper side", vec![upper]),
        ("the state bound", vec![state]),
        ("all three", vec![lower, upper, state]),
    ] {
        assert_eq!(check(name, &cut(&rows)), key(&rows), "{name}");
    }
    let mut seen = Vec::new();
    for s in (0..=8).chain((0..8).rev()) {
        let delta = 0.1125 - 0.025 * s as f64;
        let qp = cut(&[(8, 1, true, free.u[8][1] + delta)]);
        let on = !check(&format!("upper side {delta:+.3} from the free answer"), &qp).is_empty();
        assert_eq!(on, delta < 0.0, "{delta}");
        if seen.last() != Some(&on) {
            seen.push(on);
        }
    }
    assert_eq!(seen, [false, true, false]);
}

/// The solver keeps its factorisation buffers per thread between solves: a program of
/// another shape with the same number of stages (4 states and 2 inputs, then 6 and 3,
/// both 11 stages, boxes active) is solved as on a fresh thread, to the bit.
#[test]
fn buffers_follow_the_programs_shape() {
    let small = random_qp(3, 4, 2, 11, 0.3, true);
    let large = random_qp(4, 6, 3, 11, 0.3, true);
    let fresh = std::thread::spawn({
        let large = large.clone();
        move || solve_ocp(&large, &QpSettings::default())
    })
    .join()
    .unwrap();
    let after = std::thread::spawn(move || {
        assert_eq!(solve_ocp(&small, &QpSettings::default()).status, QpStatus::Solved);
        solve_ocp(&large, &QpSettings::default())
    })
    .join()
    .unwrap();
    assert_eq!(fresh.status, QpStatus::Solved);
    assert!(fresh.iterations > 1, "the boxes must be active");
    assert_eq!((after.x, after.u), (fresh.x, fresh.u));
}
