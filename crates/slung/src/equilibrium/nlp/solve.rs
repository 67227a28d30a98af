//! Solving the equilibrium program: random starts, the closed-form start, warm starts,
//! restarts and the verification of every answer.

use super::*;

/// Where a start's numbers come from: a seeded generator, or the middle of every range
/// (the deterministic start for a team with no closed-form formation).
enum Draws<'a> {
    Seeded(&'a mut SplitMix64),
    Middle,
}

impl Draws<'_> {
    /// Uniform in `[0, 1)`; 0.5 in the middle.
    fn unit(&mut self) -> f64 {
        match self {
            Draws::Seeded(rng) => rng.unit(),
            Draws::Middle => 0.5,
        }
    }
    /// Uniform in `[-1, 1)`; 0 in the middle.
    fn symmetric(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
}

/// A seeded random start: the load at a random point; each cable at a random direction
/// (azimuth jittered about an even spread, opposite for two cables; angle from vertical
/// between 10 and 70 degrees) and a random tension near its share of the load; each quadrotor where that
/// cable puts it, attitude and thrusts balancing its weight and cable exactly (with a
/// random yaw when yaw is free). Only the load's balance and the spacing are left for
/// the solver to fix.
fn random_start(nlp: &EquilibriumNlp, rng: &mut Draws) -> Vec<f64> {
    let team = &nlp.team;
    let n = team.n();
    let mut z = vec![0.0; QV * n + nlp.lv];
    let pl = [
        0.3 * rng.symmetric(),
        0.3 * rng.symmetric(),
        -0.4 - 0.8 * rng.unit(),
    ];
    z[QV * n..QV * n + 3].copy_from_slice(&pl);
    // A rigid load with spread attachments starts at a random pose (any heading, tilted
    // up to 10 degrees about each horizontal axis) with every cable's line through one point below its centre of
    // mass: the weight's line passes through that point too, so the cables' torques
    // about it vanish whatever their tensions and the start balances the load's torque
    // exactly. Attachments (nearly) at the centre give the point load's random cables.
    let attachments = team.rigid_body().map(|b| b.attachments.clone());
    let spread = attachments
        .as_ref()
        .map_or(0.0, |a| a.iter().map(|r| r[0].hypot(r[1])).fold(0.0, f64::max));
    let (pose, anchors) = if let Some(a) = attachments.as_ref().filter(|_| spread >= 0.05) {
        let heading = crate::math::quat_exp([0.0, 0.0, std::f64::consts::PI * rng.symmetric()]);
        let tilt = 10f64.to_radians();
        let tilt = crate::math::quat_exp([tilt * rng.symmetric(), tilt * rng.symmetric(), 0.0]);
        let q = crate::math::quat_mul(tilt, heading);
        let r = crate::math::quat_to_matrix(q);
        let anchors: Vec<[f64; 3]> = a
            .iter()
            .map(|ri| std::array::from_fn(|k| (0..3).map(|j| r[k][j] * ri[j]).sum()))
            .collect();
        (Some(q), anchors)
    } else {
        (None, attachments.unwrap_or_else(|| vec![[0.0; 3]; n]))
    };
    if nlp.lv == 7 {
        z[QV * n + 3..QV * n + 7].copy_from_slice(&pose.unwrap_or([1.0, 0.0, 0.0, 0.0]));
    }
    let tau = std::f64::consts::TAU;
    let offset = tau * rng.unit();
    // The concurrent cables' meeting point, deep enough that the widest cable leans
    // between 10 and 70 degrees from vertical.
    let depth = match pose {
        Some(_) => spread / (10.0 + 60.0 * rng.unit()).to_radians().tan(),
        None => 0.0,
    };
    let mut dirs = Vec::with_capacity(n);
    let mut shares = Vec::with_capacity(n);
    for anchor in &anchors {
        let i = dirs.len();
        let dir = if pose.is_some() {
            let v = [anchor[0], anchor[1], anchor[2] + depth];
            v.map(|c| c / crate::math::norm(v))
        } else {
            // Two cables can only hold the load in a vertical plane: opposite azimuths.
            let jitter = if n == 2 { 0.0 } else { 0.4 * rng.symmetric() };
            let phi = offset + tau * (i as f64 + jitter) / n as f64;
            let alpha = (10.0 + 60.0 * rng.unit()).to_radians();
            [alpha.sin() * phi.cos(), alpha.sin() * phi.sin(), alpha.cos()]
        };
        shares.push(team.load.mass * team.gravity / (n as f64 * dir[2]) * (0.8 + 0.4 * rng.unit()));
        dirs.push(dir);
    }
    let yaws: Vec<f64> = (0..n)
        .map(|_| {
            nlp.settings
                .yaw
                .unwrap_or_else(|| std::f64::consts::PI * rng.symmetric())
        })
        .collect();
    // Tensions that hold the load exactly along these directions, where they exist.
    let tensions = if nlp.settings.allocate_starts {
        crate::equilibrium::allocate(team, &dirs, nlp.settings.delta).map_or(shares, |a| a.tensions)
    } else {
        shares
    };
    for (i, quad) in team.quads.iter().enumerate() {
        let (cable, q, tension) = (&team.cables[i], dirs[i], tensions[i]);
        let len = cable.length + tension / cable.stiffness;
        for k in 0..3 {
            z[QV * i + k] = pl[k] + anchors[i][k] + len * q[k];
        }
        let f = [
            tension * q[0],
            tension * q[1],
            quad.mass * team.gravity + tension * q[2],
        ];
        let thrust = crate::math::norm(f);
        let r = crate::math::rotation_from_z_yaw(f.map(|v| v / thrust), yaws[i]);
        z[QV * i + 3..QV * i + 7].copy_from_slice(&crate::math::matrix_to_quat(r));
        for k in 7..11 {
            z[QV * i + k] = (thrust / 4.0).min(quad.max_rotor_thrust);
        }
    }
    z
}

/// Verifies a solve: `|f(x, u)|_inf` of the returned (normalised) state, and the
/// constraint violation both at the solver's own point (where the unit-quaternion rows
/// are a real test: `unpack` normalises, so at the returned state they hold exactly)
/// and at the returned state.
fn verify(nlp: &EquilibriumNlp, info: &SolveInfo) -> (Equilibrium, f64, f64) {
    let (x, u) = nlp.unpack(&info.x);
    let lay = nlp.team.layout();
    let mut dx = vec![0.0; lay.state_len()];
    nlp.team.f(&x, &u, &mut dx);
    let residual = dx.iter().fold(
        0.0f64,
        |m, v| if v.is_nan() { f64::INFINITY } else { m.max(v.abs()) },
    );
    let violation = crate::opt::violation(nlp, &info.x).max(crate::opt::violation(nlp, &nlp.pack(&x, &u)));
    let tensions = nlp.team.tensions(&x);
    (
        Equilibrium {
            state: x,
            input: u,
            tensions,
        },
        residual,
        violation,
    )
}

/// Tolerance of the post-solve check on `|f|_inf` and on every constraint.
pub const VERIFY_TOL: f64 = 1e-9;

/// The starting point of `start`: the closed-form formation (at 30 degrees, or the
/// steepest angle the rotors allow), or the `k`-th draw of the seeded generator.
fn start_point(nlp: &EquilibriumNlp, settings: &EquilibriumSettings, start: Start) -> Vec<f64> {
    let team = &nlp.team;
    match start {
        Start::Formation => {
            let yaw = settings.yaw.unwrap_or(0.0);
            let eq = [30.0, 20.0, 10.0, 0.0]
                .iter()
                .find_map(|deg| symmetric_formation(team, f64::to_radians(*deg), [0.0; 3], yaw).ok());
            match eq {
                Some(eq) => nlp.pack(&eq.state, &eq.input),
                None => random_start(nlp, &mut Draws::Middle),
            }
        }
        // `solve_from` has no guess to start from: the formation stands in.
        Start::Warm => start_point(nlp, settings, Start::Formation),
        Start::Random(k) => {
            // Each draw has its own stream, so start k is the same whatever ran before.
            let mut rng = SplitMix64(settings.seed ^ (k as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93));
            random_start(nlp, &mut Draws::Seeded(&mut rng))
        }
    }
}

/// Solves the program once from `start` and checks the answer: `Ok` only when the
/// solver converged and `|f(x, u)|_inf <= 1e-9` and every bound and constraint holds to
/// 1e-9.
pub fn solve_from(
    team: &Team,
    settings: &EquilibriumSettings,
    start: Start,
) -> Result<EquilibriumSolution, EquilibriumError> {
    check(team, settings)?;
    let nlp = EquilibriumNlp::new(team, settings);
    let z0 = start_point(&nlp, settings, start);
    solve_point(team, settings, nlp, z0, start)
}

/// One solve from a given state and thrusts (a warm start: the answer to a nearby
/// problem, say before the load's mass or `d_min` changed), checked and recovered as
/// [`solve_from`] does. The barrier parameter starts small (`1e-6`), as a warm start
/// near the answer allows; the recovery stages use the settings as given.
pub fn solve_warm(
    team: &Team,
    settings: &EquilibriumSettings,
    guess: &Equilibrium,
) -> Result<EquilibriumSolution, EquilibriumError> {
    check(team, settings)?;
    let lay = team.layout();
    if guess.state.len() != lay.state_len() || guess.input.len() != lay.input_len() {
        return Err(EquilibriumError::Settings {
            field: "warm start",
            reason: format!(
                "it has {} state and {} input entries; a team of {} needs {} and {}",
                guess.state.len(),
                guess.input.len(),
                team.n(),
                lay.state_len(),
                lay.input_len()
            ),
        });
    }
    let nlp = EquilibriumNlp::new(team, settings);
    let z0 = nlp.pack(&guess.state, &guess.input);
    let warm = EquilibriumSettings {
        solver: SolverSettings {
            mu_init: Some(1e-6),
            ..settings.solver.clone()
        },
        ..settings.clone()
    };
    solve_point(team, &warm, nlp, z0, Start::Warm)
}

/// Most quadrotors the equilibrium program takes (its dense derivatives and the
/// solver's work grow as n^3 or faster; see README's team-size table).
pub const MAX_TEAM: usize = 32;
/// Most random starts of [`find_equilibrium`].
pub const MAX_RESTARTS: usize = 10_000;

/// The solve, recovery stages and check shared by [`solve_from`] and [`solve_warm`].
fn solve_point(
    team: &Team,
    settings: &EquilibriumSettings,
    nlp: EquilibriumNlp,
    z0: Vec<f64>,
    start: Start,
) -> Result<EquilibriumSolution, EquilibriumError> {
    let clock = std::time::Instant::now();
    let (mut info, mut nlp) = solve(nlp, &z0, &settings.solver);
    let (mut equilibrium, mut residual, mut violation) = verify(&nlp, &info);
    // A solve that stopped near a solution (acceptable level, or a restoration failure
    // at a feasible point) is resumed from where it stopped, at most twice.
    let mut iterations = info.iterations;
    let done =
        |info: &SolveInfo, r: f64, v: f64| info.status.converged() && r <= VERIFY_TOL && v <= VERIFY_TOL;
    // Recovery, in order, until one passes the check: resume a solve that stopped near a
    // solution (acceptable level, or a restoration failure at a feasible point) from
    // where it stopped, at most twice; then a feasibility phase from the start (the same
    // constraints with a nearly flat objective, only a small weight on the thrusts to
    // keep it well posed) followed by the real objective from its answer, resumed the
    // same way; last, the start again under the adaptive barrier rule.
    let flat = EquilibriumSettings {
        weight_quad_position: 0.0,
        weight_load_position: 0.0,
        weight_input: 1e-3,
        ..settings.clone()
    };
    for phase in 0..2 {
        if phase == 1 && !done(&info, residual, violation) {
            let (phase1, _) = solve(EquilibriumNlp::new(team, &flat), &z0, &settings.solver);
            iterations += phase1.iterations;
            if !(phase1.constraint_violation < 1e-4) {
                break;
            }
            let (next, back) = solve(nlp, &phase1.x, &settings.solver);
            nlp = back;
            info = next;
            iterations += info.iterations;
            (equilibrium, residual, violation) = verify(&nlp, &info);
        }
        for _ in 0..2 {
            if done(&info, residual, violation) || !(violation.max(residual) < 1e-4) {
                break;
            }
            let z = info.x.clone();
            let (next, back) = solve(nlp, &z, &settings.solver);
            nlp = back;
            info = next;
            iterations += info.iterations;
            (equilibrium, residual, violation) = verify(&nlp, &info);
        }
    }
    // Last: the same start under the adaptive barrier rule (it solved every start the
    // stages above left: n = 4 start 3, n = 5 start 73, n = 7 start 55 of seed 0).
    // The rule is pounce's (the dense method's first try would repeat the failed
    // monotone solve exactly), so this stage runs on pounce, and not at all when only the
    // dense method is allowed.
    if !done(&info, residual, violation)
        && !settings.solver.adaptive_mu
        && settings.solver.backend != Backend::Dense
    {
        let adaptive = SolverSettings {
            adaptive_mu: true,
            backend: Backend::Pounce,
            ..settings.solver.clone()
        };
        let (next, back) = solve(nlp, &z0, &adaptive);
        nlp = back;
        info = next;
        iterations += info.iterations;
        (equilibrium, residual, violation) = verify(&nlp, &info);
    }
    let _ = &nlp;
    info.iterations = iterations;
    if info.status.converged() && residual <= VERIFY_TOL && violation <= VERIFY_TOL {
        Ok(EquilibriumSolution {
            equilibrium,
            cost: info.objective,
            residual,
            violation,
            start,
            starts_tried: 1,
            info,
            wall_time: clock.elapsed().as_secs_f64(),
        })
    } else {
        Err(EquilibriumError::NotFound {
            tried: 1,
            last: info.status,
            violation: violation.max(residual),
        })
    }
}

/// Finds an equilibrium by the paper's program: first from the closed-form formation,
/// then from up to `restarts` seeded random starts, until a solve converges and passes
/// the check of [`solve_from`]; with `best_of_all`, every start runs and the cheapest
/// verified answer wins.
pub fn find_equilibrium(
    team: &Team,
    settings: &EquilibriumSettings,
) -> Result<EquilibriumSolution, EquilibriumError> {
    check(team, settings)?;
    let clock = std::time::Instant::now();
    let mut best: Option<EquilibriumSolution> = None;
    let mut last = SolveStatus::Failed("no start tried".into());
    let mut smallest_violation = f64::INFINITY;
    let total = settings.restarts + 1;
    for k in 0..total {
        if crate::limits::interrupted() {
            last = SolveStatus::Failed("interrupted".into());
            break;
        }
        let start = if k == 0 {
            Start::Formation
        } else {
            Start::Random(k - 1)
        };
        match solve_from(team, settings, start) {
            Ok(mut sol) => {
                sol.starts_tried = k + 1;
                if best
                    .as_ref()
                    .is_none_or(|b| sol.cost < b.cost - 1e-12 * sol.cost.abs())
                {
                    best = Some(sol);
                }
                if !settings.best_of_all {
                    break;
                }
            }
            Err(EquilibriumError::NotFound {
                last: status,
                violation,
                ..
            }) => {
                last = status;
                smallest_violation = smallest_violation.min(violation);
            }
            Err(e) => return Err(e),
        }
    }
    match best {
        Some(mut b) => {
            if settings.best_of_all {
                b.starts_tried = total;
            }
            b.wall_time = clock.elapsed().as_secs_f64();
            Ok(b)
        }
        None => Err(EquilibriumError::NotFound {
            tried: total,
            last,
            violation: smallest_violation,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verification_sees_a_quaternion_that_is_not_unit() {
        let team = Team::open("paper3").unwrap();
        let settings = EquilibriumSettings::default();
        let sol = find_equilibrium(&team, &settings).unwrap();
        let nlp = EquilibriumNlp::new(&team, &settings);
        let mut z = nlp.pack(&sol.equilibrium.state, &sol.equilibrium.input);
        let info = |z: Vec<f64>| SolveInfo {
            status: SolveStatus::Solved,
            objective: 0.0,
            x: z,
            constraint_violation: 0.0,
            iterations: 0,
            wall_time: 0.0,
            solver: "test",
            multipliers: Default::default(),
            kkt_error: f64::NAN,
        };
        let (_, _, clean) = verify(&nlp, &info(z.clone()));
        assert!(clean <= VERIFY_TOL, "{clean:e}");
        // The same point with quadrotor 1's quaternion 10 % long: the state the check
        // returns is normalised, but the solver's point breaks the norm row by 0.21.
        z[QV + 3..QV + 7].iter_mut().for_each(|v| *v *= 1.1);
        let (_, _, broken) = verify(&nlp, &info(z));
        assert!((broken - 0.21).abs() < 1e-12, "{broken}");
    }

    /// Dense `(rows, cols)` matrix of triplets.
    fn dense(entries: &[(usize, usize)], values: &[f64], rows: usize, cols: usize) -> Vec<Vec<f64>> {
        let mut m = vec![vec![0.0; cols]; rows];
        for (&(r, c), v) in entries.iter().zip(values) {
            m[r][c] += v;
        }
        m
    }

    /// The balance rows are the simulator's equations at rest: `m_i dv_i/dt` and
    /// `J dω_i/dt` from [`Team::quad_rhs`] with zero velocities and rates and the cable
    /// taut, and the same cable force on the load, at random points (not equilibria).
    #[test]
    fn balance_rows_are_the_simulators_equations_at_rest() {
        let team = crate::model::Scenario::parse("[team]\ncount = 3\n")
            .unwrap()
            .team()
            .unwrap();
        let mut rng = SplitMix64(5);
        let mut worst = 0.0f64;
        for _ in 0..50 {
            let i = (rng.unit() * 3.0) as usize % 3;
            let mut z: [f64; GV] = std::array::from_fn(|_| rng.symmetric());
            z[2] += 1.5; // the quadrotor above the load, the cable stretched
            for v in &mut z[7..11] {
                *v = 1.0 + rng.unit();
            }
            let mut rows = vec![0.0; 10];
            let force = quad_rows(&team, i, Some(0.0), &z, &mut rows);
            let mut state = [0.0; crate::dynamics::QUAD_STATE];
            state[..7].copy_from_slice(&z[..7]);
            let mut rate = [0.0; crate::dynamics::QUAD_STATE];
            let u = [z[7], z[8], z[9], z[10]];
            let sim = team.quad_rhs(
                i,
                &state,
                &u,
                [z[11], z[12], z[13]],
                [0.0; 3],
                Some(true),
                &mut rate,
            );
            let quad = &team.quads()[i];
            for k in 0..3 {
                let scale = rows[k].abs().max(rows[3 + k].abs()).max(1.0);
                worst = worst.max((rows[k] - quad.mass * rate[7 + k]).abs() / scale);
                worst = worst.max((rows[3 + k] - quad.inertia[k] * rate[10 + k]).abs() / scale);
                worst = worst.max((force[k] - sim[k]).abs() / force[k].abs().max(1.0));
            }
        }
        // The same arithmetic up to the mass and inertia divided out and back in.
        assert!(worst < 1e-13, "rows and simulator differ by {worst:e}");
    }

    /// With the yaw free, random starts draw every quadrotor's yaw uniformly over the
    /// circle: of 300 starting yaws (100 starts of three), each quarter of the circle
    /// holds at least 15 % (uniform: 25 %; a draw over one radian about pi leaves two
    /// quarters empty).
    #[test]
    fn free_yaw_starts_draw_yaws_over_the_whole_circle() {
        let team = crate::model::Scenario::parse("[team]\ncount = 3\n")
            .unwrap()
            .team()
            .unwrap();
        let settings = EquilibriumSettings {
            yaw: None,
            ..Default::default()
        };
        let nlp = EquilibriumNlp::new(&team, &settings);
        let mut quarters = [0usize; 4];
        for k in 0..100 {
            let z = random_start(&nlp, &mut Draws::Seeded(&mut SplitMix64(k)));
            for i in 0..3 {
                let q: [f64; 4] = z[QV * i + 3..QV * i + 7].try_into().unwrap();
                let r = crate::math::quat_to_matrix(q);
                let yaw = r[1][0].atan2(r[0][0]);
                let quarter = ((yaw + std::f64::consts::PI) / std::f64::consts::FRAC_PI_2) as usize;
                quarters[quarter.min(3)] += 1;
            }
        }
        assert!(quarters.iter().all(|&c| c >= 45), "yaws per quarter {quarters:?}");
    }

    /// A rigid load's random starts keep the load's body z axis within the tilt they
    /// draw (up to 10 degrees about each horizontal axis, so at most
    /// `acos(cos^2 10°)`, 14.1 degrees, from vertical), over every heading.
    #[test]
    fn rigid_starts_are_tilted_at_most_ten_degrees_about_each_axis() {
        let team = Team::open("box4").unwrap();
        let nlp = EquilibriumNlp::new(&team, &EquilibriumSettings::default());
        let mut rng = SplitMix64(21);
        let n = team.n();
        let limit = (10f64.to_radians().cos().powi(2)).acos();
        let mut largest = 0.0f64;
        for _ in 0..200 {
            let z = random_start(&nlp, &mut Draws::Seeded(&mut rng));
            let q: [f64; 4] = z[QV * n + 3..QV * n + 7].try_into().unwrap();
            let tilt = crate::math::quat_z_axis(q)[2].clamp(-1.0, 1.0).acos();
            largest = largest.max(tilt);
        }
        assert!(largest <= limit + 1e-12, "{} degrees", largest.to_degrees());
        assert!(largest > 0.5 * limit, "{} degrees", largest.to_degrees());
    }

    /// A rigid load's rows are its equations at rest: at random points (not
    /// equilibria) with every velocity and rate zero, the force rows are `m_L dv_L/dt`
    /// and the torque rows `J_L dω_L/dt` of [`Team::f`].
    #[test]
    fn rigid_load_rows_are_its_equations_at_rest() {
        let team = Team::open("box4").unwrap();
        let body = team.rigid_body().unwrap().clone();
        let settings = EquilibriumSettings::default();
        let nlp = EquilibriumNlp::new(&team, &settings);
        let lay = team.layout();
        let mut rng = SplitMix64(9);
        let mut worst = 0.0f64;
        for _ in 0..20 {
            // Off the balanced start by up to 0.1 in every entry, then each quadrotor
            // moved along its cable to stretch it by 1 to 5 %: taut, but not balanced.
            let n = team.n();
            let mut z = random_start(&nlp, &mut Draws::Seeded(&mut rng));
            z.iter_mut().for_each(|v| *v += 0.1 * rng.symmetric());
            for start in (0..n).map(|i| QV * i + 3).chain([QV * n + 3]) {
                let q: [f64; 4] = z[start..start + 4].try_into().unwrap();
                z[start..start + 4].copy_from_slice(&quat_normalize(q));
            }
            let r = crate::math::quat_to_matrix([z[QV * n + 3], z[QV * n + 4], z[QV * n + 5], z[QV * n + 6]]);
            for (i, ri) in body.attachments.iter().enumerate() {
                let anchor: [f64; 3] =
                    std::array::from_fn(|k| z[QV * n + k] + (0..3).map(|j| r[k][j] * ri[j]).sum::<f64>());
                let d: [f64; 3] = std::array::from_fn(|k| z[QV * i + k] - anchor[k]);
                let len = team.cables[i].length * (1.01 + 0.04 * rng.unit()) / crate::math::norm(d);
                for k in 0..3 {
                    z[QV * i + k] = anchor[k] + len * d[k];
                }
            }
            let mut rows = vec![0.0; nlp.num_constraints()];
            nlp.constraints(&z, &mut rows);
            let (x, u) = nlp.unpack(&z);
            assert!(team.stretches(&x).iter().all(|s| *s > 0.0));
            let mut dx = vec![0.0; lay.state_len()];
            team.f(&x, &u, &mut dx);
            let load = &rows[nlp.rows * team.n()..];
            let (dv, dw) = (&dx[lay.load_velocity()], &dx[lay.load_rate().unwrap()]);
            for k in 0..3 {
                worst = worst.max((load[k] - team.load.mass * dv[k]).abs() / load[k].abs().max(1.0));
                worst = worst.max((load[3 + k] - body.inertia[k] * dw[k]).abs() / load[3 + k].abs().max(1.0));
            }
        }
        assert!(worst < 1e-12, "rows and simulator differ by {worst:e}");
    }

    /// The Jacobian and the Lagrangian Hessian (with every structurally left-out entry)
    /// against central differences of the constraints and of the Lagrangian gradient.
    #[test]
    fn derivatives_match_central_differences() {
        let point = crate::model::Scenario::parse("[team]\ncount = 3\n")
            .unwrap()
            .team()
            .unwrap();
        let rigid = Team::open("box4").unwrap();
        for (team, yaw) in [
            (&point, Some(0.3)),
            (&point, None),
            (&rigid, Some(0.3)),
            (&rigid, None),
        ] {
            let settings = EquilibriumSettings {
                yaw,
                ..EquilibriumSettings::default()
            };
            let nlp = EquilibriumNlp::new(team, &settings);
            let mut rng = SplitMix64(11);
            // A random start, moved off its balanced point (and the load's quaternion
            // off unit length) so no row is at a special value.
            let mut z = random_start(&nlp, &mut Draws::Seeded(&mut rng));
            z.iter_mut().for_each(|v| *v += 0.05 * rng.symmetric());
            let (nv, m) = (nlp.num_variables(), nlp.num_constraints());
            let lambda: Vec<f64> = (0..m).map(|_| rng.symmetric()).collect();
            let sigma = 0.7;
            let mut jv = vec![0.0; nlp.jac.len()];
            nlp.jacobian_values(&z, &mut jv);
            let jac = dense(&nlp.jac, &jv, m, nv);
            let mut hv = vec![0.0; nlp.hess.len()];
            nlp.hessian_values(&z, sigma, &lambda, &mut hv);
            let hess = dense(&nlp.hess, &hv, nv, nv);
            let lagrangian_gradient = |z: &[f64]| {
                let mut g = vec![0.0; nv];
                nlp.gradient(z, &mut g);
                let mut jv = vec![0.0; nlp.jac.len()];
                nlp.jacobian_values(z, &mut jv);
                let mut out: Vec<f64> = g.iter().map(|v| sigma * v).collect();
                for (&(r, c), v) in nlp.jac.iter().zip(&jv) {
                    out[c] += lambda[r] * v;
                }
                out
            };
            let h = 1e-6;
            let (mut jac_err, mut hess_err) = (0.0f64, 0.0f64);
            for v in 0..nv {
                let (mut zp, mut zm) = (z.clone(), z.clone());
                zp[v] += h;
                zm[v] -= h;
                let (mut cp, mut cm) = (vec![0.0; m], vec![0.0; m]);
                nlp.constraints(&zp, &mut cp);
                nlp.constraints(&zm, &mut cm);
                for r in 0..m {
                    let fd = (cp[r] - cm[r]) / (2.0 * h);
                    jac_err = jac_err.max((fd - jac[r][v]).abs() / fd.abs().max(1.0));
                }
                let (gp, gm) = (lagrangian_gradient(&zp), lagrangian_gradient(&zm));
                for w in 0..nv {
                    let fd = (gp[w] - gm[w]) / (2.0 * h);
                    let exact = if w >= v { hess[w][v] } else { hess[v][w] };
                    hess_err = hess_err.max((fd - exact).abs() / fd.abs().max(1.0));
                }
            }
            // Central differences with h = 1e-6: truncation ~h^2, rounding ~1e-16 / h.
            let name = team.name();
            assert!(jac_err < 1e-6, "{name}, yaw {yaw:?}: Jacobian error {jac_err:e}");
            assert!(hess_err < 1e-6, "{name}, yaw {yaw:?}: Hessian error {hess_err:e}");
        }
    }
}
