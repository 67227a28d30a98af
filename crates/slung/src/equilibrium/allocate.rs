//! The convex part of an equilibrium: given the load position and the cable directions,
//! the tensions and thrust vectors that hold everything still (beyond the paper).

use crate::model::Team;
use crate::opt::{Cone, ConicProgram, SolveInfo, SolveStatus, solve_conic};
use faer::linalg::solvers::Solve;

/// Tensions and thrust vectors of an allocation.
#[derive(Clone, Debug)]
pub struct Allocation {
    /// Cable tensions `T_i` (N).
    pub tensions: Vec<f64>,
    /// Thrust vectors `f_i R_i e3 = m_i g e3 + T_i q_i` (N, world frame).
    pub thrusts: Vec<[f64; 3]>,
    /// Solver diagnostics.
    pub info: SolveInfo,
}

/// Why an allocation failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AllocationError {
    /// The directions are not unit vectors, or their number is not the team's.
    #[error("allocation: {0}")]
    Input(String),
    /// No tensions hold the load with these directions within the rotor limits.
    #[error(
        "no tensions of at least K delta hold the load along these cable directions within the thrust limits ({0:?})"
    )]
    Infeasible(SolveStatus),
}

/// Solves the allocation SOCP for unit cable directions `q_i` (load to quadrotor):
///
/// `min Σ |m_i g e3 + T_i q_i|^2` over tensions `T` s.t. `Σ T_i q_i = m_L g e3` (the load
/// is held), `T_i >= K_i δ` (taut with margin), `|m_i g e3 + T_i q_i| <= 4 u_max_i` (the
/// thrust vector within the rotors' reach). The objective is the sum of squared
/// collective thrusts, `16 x` the paper's `|u|^2` at equal rotors. Solved by Clarabel.
/// With at most three cables whose directions are independent, the balance alone fixes
/// the tensions (the feasible set is one point or empty), and that point is returned
/// without the solver when it meets the limits; [`allocate_conic`] always uses Clarabel.
pub fn allocate(team: &Team, directions: &[[f64; 3]], delta: f64) -> Result<Allocation, AllocationError> {
    check_input(team, directions, delta)?;
    let n = team.n();
    if n <= 3
        && let Some(alloc) = allocate_unique(team, directions, delta)
    {
        return Ok(alloc);
    }
    allocate_conic(team, directions, delta)
}

/// The input rules of [`allocate`] and [`allocate_conic`].
fn check_input(team: &Team, directions: &[[f64; 3]], delta: f64) -> Result<(), AllocationError> {
    let n = team.n();
    if directions.len() != n {
        return Err(AllocationError::Input(format!(
            "{} directions for {n} cables",
            directions.len()
        )));
    }
    if let Some(i) = directions
        .iter()
        .position(|q| ((q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt() - 1.0).abs() > 1e-9)
    {
        return Err(AllocationError::Input(format!(
            "direction {i} is not a unit vector"
        )));
    }
    if !(delta.is_finite() && delta >= 0.0) {
        return Err(AllocationError::Input(format!(
            "delta is {}; it must be non-negative",
            crate::numfmt::Num(delta)
        )));
    }
    Ok(())
}

/// With at most three cables whose directions are independent, the load's balance
/// `Σ T_i q_i = m_L g e3` fixes the tensions: the feasible set is one point or empty,
/// and the point, when it meets the other constraints, is the SOCP's answer. Solved by
/// the normal equations; `None` (leave it to the SOCP) when the directions are
/// dependent, the balance has no exact solution or a limit is broken.
fn allocate_unique(team: &Team, directions: &[[f64; 3]], delta: f64) -> Option<Allocation> {
    let clock = std::time::Instant::now();
    let n = directions.len();
    let g = team.gravity;
    let b = [0.0, 0.0, team.load.mass * g];
    let gram = faer::Mat::<f64>::from_fn(n, n, |i, j| crate::math::dot(directions[i], directions[j]));
    let atb = faer::Mat::<f64>::from_fn(n, 1, |i, _| crate::math::dot(directions[i], b));
    // Independent unit directions: the Gram matrix is positive definite, well so
    // unless two are nearly parallel.
    let llt = gram.llt(faer::Side::Lower).ok()?;
    let rcond = (0..n).map(|i| llt.L()[(i, i)]).fold(f64::INFINITY, f64::min);
    if rcond < 1e-4 {
        return None;
    }
    let solution = llt.solve(&atb);
    let tensions: Vec<f64> = (0..n).map(|i| solution[(i, 0)]).collect();
    let mut residual = 0.0f64;
    for k in 0..3 {
        let held: f64 = directions.iter().zip(&tensions).map(|(q, t)| t * q[k]).sum();
        residual = residual.max((held - b[k]).abs());
    }
    if residual > 1e-12 * b[2].max(1.0) {
        return None;
    }
    let mut thrusts = Vec::with_capacity(n);
    for ((q, t), (quad, cable)) in directions
        .iter()
        .zip(&tensions)
        .zip(team.quads.iter().zip(&team.cables))
    {
        let f = [t * q[0], t * q[1], quad.mass * g + t * q[2]];
        if *t < cable.stiffness * delta || crate::math::norm(f) > 4.0 * quad.max_rotor_thrust {
            return None;
        }
        thrusts.push(f);
    }
    // The SOCP's objective (its constant part, Σ (m_i g)^2, left out).
    let objective = directions
        .iter()
        .zip(&tensions)
        .zip(&team.quads)
        .map(|((q, t), quad)| t * t + 2.0 * quad.mass * g * q[2] * t)
        .sum();
    Some(Allocation {
        info: SolveInfo {
            status: SolveStatus::Solved,
            x: tensions.clone(),
            objective,
            constraint_violation: residual,
            iterations: 0,
            wall_time: clock.elapsed().as_secs_f64(),
            solver: "closed form",
            multipliers: crate::opt::Multipliers::default(),
            // The feasible set is this one point: nothing to be optimal against.
            kkt_error: 0.0,
        },
        tensions,
        thrusts,
    })
}

/// [`allocate`] by the SOCP on Clarabel whatever the number of cables (no closed-form
/// shortcut).
pub fn allocate_conic(
    team: &Team,
    directions: &[[f64; 3]],
    delta: f64,
) -> Result<Allocation, AllocationError> {
    check_input(team, directions, delta)?;
    let n = team.n();
    let g = team.gravity;
    let mut prog = ConicProgram {
        n,
        q: vec![0.0; n],
        ..Default::default()
    };
    for (i, q) in directions.iter().enumerate() {
        prog.p.push((i, i, 2.0));
        prog.q[i] = 2.0 * team.quads[i].mass * g * q[2];
    }
    // Load balance (3 equalities).
    for k in 0..3 {
        for (i, q) in directions.iter().enumerate() {
            prog.a.push((k, i, q[k]));
        }
    }
    prog.b.extend([0.0, 0.0, team.load.mass * g]);
    prog.cones.push(Cone::Zero(3));
    // Taut with margin.
    for i in 0..n {
        prog.a.push((3 + i, i, -1.0));
        prog.b.push(-team.cables[i].stiffness * delta);
    }
    prog.cones.push(Cone::Nonnegative(n));
    // Thrust within reach: (4 u_max, m g e3 + T q) in the second-order cone.
    for (i, q) in directions.iter().enumerate() {
        let row = 3 + n + 4 * i;
        for (k, qk) in q.iter().enumerate() {
            prog.a.push((row + 1 + k, i, -qk));
        }
        let quad = &team.quads[i];
        prog.b
            .extend([4.0 * quad.max_rotor_thrust, 0.0, 0.0, quad.mass * g]);
        prog.cones.push(Cone::SecondOrder(4));
    }
    let info = solve_conic(&prog);
    if !info.status.converged() {
        return Err(AllocationError::Infeasible(info.status));
    }
    let tensions = info.x.clone();
    let thrusts = directions
        .iter()
        .zip(&tensions)
        .zip(&team.quads)
        .map(|((q, t), quad)| [t * q[0], t * q[1], quad.mass * g + t * q[2]])
        .collect();
    Ok(Allocation {
        tensions,
        thrusts,
        info,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_directions_share_the_load_equally() {
        let team = Team::open("paper3").unwrap();
        let a = 0.5f64;
        let dirs: Vec<[f64; 3]> = (0..3)
            .map(|i| {
                let phi = std::f64::consts::TAU * i as f64 / 3.0;
                [a.sin() * phi.cos(), a.sin() * phi.sin(), a.cos()]
            })
            .collect();
        let alloc = allocate(&team, &dirs, 0.002).unwrap();
        let expected = 0.5 * 9.81 / (3.0 * a.cos());
        for t in &alloc.tensions {
            assert!((t - expected).abs() < 1e-6, "{t} vs {expected}");
        }
        // All on one side cannot hold the load.
        let one_side = vec![[0.6, 0.0, 0.8]; 3];
        assert!(matches!(
            allocate(&team, &one_side, 0.002),
            Err(AllocationError::Infeasible(_))
        ));
        assert!(matches!(
            allocate(&team, &dirs[..2], 0.002),
            Err(AllocationError::Input(_))
        ));
    }

    #[test]
    fn the_unique_tensions_of_three_cables_are_the_socp_answer() {
        let mut rng = crate::math::SplitMix64(7);
        let (mut direct, mut both_refused, mut agreed) = (0, 0, 0);
        for n in [2, 3] {
            let team = crate::model::Scenario::parse(&format!("[team]\ncount = {n}\n"))
                .unwrap()
                .team()
                .unwrap();
            for _ in 0..50 {
                let offset = std::f64::consts::TAU * rng.unit();
                let dirs: Vec<[f64; 3]> = (0..n)
                    .map(|i| {
                        let jitter = if n == 2 { 0.0 } else { 0.4 * rng.symmetric() };
                        let phi = offset + std::f64::consts::TAU * (i as f64 + jitter) / n as f64;
                        let a = (10.0 + 60.0 * rng.unit()).to_radians();
                        [a.sin() * phi.cos(), a.sin() * phi.sin(), a.cos()]
                    })
                    .collect();
                let conic = allocate_conic(&team, &dirs, 0.002);
                let fast = allocate(&team, &dirs, 0.002);
                match (fast, conic) {
                    (Ok(f), Ok(c)) => {
                        agreed += 1;
                        direct += usize::from(f.info.iterations == 0);
                        // Clarabel's default accuracy is about 1e-8.
                        for (a, b) in f.tensions.iter().zip(&c.tensions) {
                            assert!((a - b).abs() < 1e-6 * b.max(1.0), "n = {n}: {a} vs {b}");
                        }
                        assert!((f.info.objective - c.info.objective).abs() < 1e-6 * c.info.objective.abs());
                    }
                    // Both find the draw infeasible (a tension limit it cannot meet).
                    (Err(_), Err(_)) => both_refused += 1,
                    (f, c) => panic!("n = {n}: direct {f:?}, conic {c:?}"),
                }
            }
        }
        println!("allocation: {agreed} agreed, {both_refused} refused by both, {direct} without the solver");
        // Counted, not skipped: the draws are seeded, and every one either agrees or is
        // refused by both; most are settled without the solver.
        // (Of these 100 draws, 18 ask a cable for less than the tautness margin allows.)
        assert_eq!((agreed, both_refused), (82, 18));
        assert!(direct >= 50, "{direct} of 100 direct");
    }
}
