//! `slung demo`: the paper's experiments on `paper3`, end to end, written as one report.

use crate::paths::{OutDir, write_in_stage};
use anyhow::Result;
use serde_json::json;
use slung::Team;
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::flatness::{FlatSettings, Waypoints, plan_flat};
use slung::pipeline::{LqrCatch, PlanTrack, SlackDrop, perturb};
use slung::sim::{SimSettings, simulate};
use slung_report::{Report, Run, Section};
use std::path::Path;
use std::time::Instant;

#[derive(clap::Args)]
pub struct DemoArgs {
    /// Directory for the results.
    #[arg(long, default_value = "slung-demo")]
    out: OutDir,
}

/// Writes a trace as MODEL.md's CSV into the staging directory.
fn write_trace(trace: &slung::sim::Trace, path: &Path) -> Result<()> {
    let mut bytes = Vec::new();
    trace.write_csv(&mut bytes)?;
    write_in_stage(path, &bytes)
}

/// One report section: prints its lines under the experiment's heading, and turns the
/// run (if any) into plots and a replay with the standard summary. `dir` names the
/// section's directory in the report.
fn section(
    team: &Team,
    dir: &str,
    head: &str,
    lines: Vec<String>,
    run: Option<(&slung::sim::Trace, &str, Option<Vec<f64>>)>,
) -> Section {
    lines.iter().for_each(|l| say!("    {l}"));
    let run = run.map(|(trace, label, reference)| {
        let mut r = Run::from_trace(team, trace, label);
        r.reference = reference;
        r.summary = r.standard_summary();
        r
    });
    Section {
        title: head.to_string(),
        dir: dir.to_string(),
        text: lines,
        run,
    }
}

/// The rigid-load analogue of Fig. 4: `box4` raised 0.25 m (every cable slack) and tilted
/// 10 degrees, caught by LQR about its solved equilibrium (the program with the box's
/// pose free).
fn rigid_catch(out: &Path) -> Result<(Section, serde_json::Value)> {
    let head = "Rigid load (box4): a 1.2 kg box on four cables tied to its top edges, raised 0.25 m (every cable slack) and tilted 10 degrees, caught by LQR, 10 s";
    say!("\n[6] {head}");
    let team = Team::open("box4")?;
    let lay = team.layout();
    let caught = slung::pipeline::RigidCatch::default().run(&team)?;
    let (sol, design, trace) = (&caught.solution, &caught.lqr, &caught.trace);
    let eq = &sol.equilibrium;
    write_trace(trace, &out.join("rigid_catch.csv"))?;
    let (pos, att) = (caught.final_position_error, caught.final_attitude_error);
    let lines = vec![
        format!(
            "equilibrium: cost {:.6}, |f(x, u)| = {:.1e}, box level to {:.1e} rad, {:.1} ms",
            sol.cost,
            sol.residual,
            2.0 * eq.state[lay.load_quaternion().expect("rigid")][1..]
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt(),
            sol.wall_time * 1e3
        ),
        format!(
            "error state 12n + 12 = {} (the box's attitude as a body-frame rotation vector); CARE residual {:.1e}, slowest closed-loop mode {:.3} /s",
            lay.error_len(),
            design.care.residual,
            design.care.max_closed_loop_real
        ),
        format!(
            "{} cable switches; after 10 s the load is {pos:.1e} m from its equilibrium position and {att:.1e} rad from its attitude",
            trace.switches.len()
        ),
    ];
    let reference = eq.state[lay.load_position()].repeat(trace.len());
    let figures = json!({
        "equilibrium_cost": sol.cost,
        "equilibrium_residual": sol.residual,
        "care_residual": design.care.residual,
        "switches": trace.switches.len(),
        "final_load_position_error_m": pos,
        "final_load_attitude_error_rad": att,
    });
    Ok((
        section(
            &team,
            "06-rigid-box",
            head,
            lines,
            Some((trace, "box4 caught by LQR", Some(reference))),
        ),
        figures,
    ))
}

/// The box carried 2 m in 4 s while it yaws 90 degrees: its pose a flat
/// output, planned and checked, then tracked by TVLQR from a start 5 cm and 5 degrees off.
fn rigid_carry(out: &Path) -> Result<(Section, serde_json::Value)> {
    let head = "Rigid-load planning (box4): the box carried 2 m in 4 s while it yaws 90 degrees, its pose a flat output, tracked by TVLQR";
    say!("\n[9] {head}");
    let team = Team::open("box4")?;
    let carried = slung::pipeline::RigidCarry::default().run(&team)?;
    let (flat, run, violations) = (&carried.plan, &carried.track, &carried.violations);
    let plan_ms = carried.plan_wall * 1e3;
    let m = flat.margins();
    let mut bytes = Vec::new();
    flat.write_csv(&mut bytes, 0.01)?;
    write_in_stage(&out.join("rigid_plan.csv"), &bytes)?;
    write_trace(&run.trace, &out.join("rigid_track.csv"))?;
    let lines = vec![
        format!(
            "planned in {plan_ms:.1} ms (internal forces held at the equilibrium's); margins every 1 ms: tension >= {:.3} N, rotors {:.3} .. {:.3} N, tilt <= {:.1} deg, separation >= {:.3} m, {}",
            m.min_tension.value,
            m.min_rotor.value,
            m.max_rotor.value,
            m.max_tilt.value.to_degrees(),
            m.min_separation.value,
            if violations.is_empty() {
                "every limit met".to_string()
            } else {
                violations.join("; ")
            }
        ),
        format!(
            "dynamics residual of the recovered states and inputs {:.1e} (relative); the box's attitude at the waypoints within {:.1e} rad",
            m.max_residual, m.load_attitude_error
        ),
        format!(
            "TVLQR from the box 5 cm and 5 degrees off: load error RMS {:.2e} m, final {:.2e} m; attitude error RMS {:.2e} rad, final {:.2e} rad; {} slack interval(s)",
            run.rms_load_error,
            run.final_load_error,
            run.attitude_error[0],
            run.attitude_error[2],
            run.slack.len()
        ),
    ];
    let figures = json!({
        "dynamics_residual": m.max_residual,
        "load_attitude_error_rad": m.load_attitude_error,
        "violations": violations,
        "rms_load_error_m": run.rms_load_error,
        "final_load_error_m": run.final_load_error,
        "rms_attitude_error_rad": run.attitude_error[0],
        "final_attitude_error_rad": run.attitude_error[2],
        "slack_intervals": run.slack.len(),
    });
    Ok((
        section(
            &team,
            "09-rigid-carry",
            head,
            lines,
            Some((
                &run.trace,
                "box4 carried and yawed 90 degrees, tracked by TVLQR (5 cm, 5 degrees off)",
                Some(run.reference.clone()),
            )),
        ),
        figures,
    ))
}

/// The outdoor flight of `scenarios/flight/outdoor.toml`.
pub const OUTDOOR: &str = include_str!("../../../scenarios/flight/outdoor.toml");

/// Fig. 4 outdoors: the catch under the outdoor conditions, by the paper's LQR held at
/// 100 Hz and by the digital controller, over 100 seeds; the flatness plan tracked
/// under the same conditions.
fn outdoor_catch(
    team: &Team,
    eq: &slung::Equilibrium,
    plan: &slung::flatness::FlatPlan,
    out: &Path,
) -> Result<(Section, serde_json::Value)> {
    use slung::flight::Flight;
    let head = "Fig. 4 outdoors: the same catch at 100 Hz on a 10 ms old, noisy estimate, 20 ms motors, a 3 m/s breeze with 1 m/s gusts (scenarios/flight/outdoor.toml), 100 seeds";
    say!("\n[7] {head}");
    let flight = Flight::new(&slung::model::FlightFile::parse(OUTDOOR)?, team)?;
    let experiment = slung::pipeline::OutdoorCatch::new(flight);
    let (runs, tolerance, hold) = (experiment.runs, experiment.tolerance, experiment.hold);
    let outdoor = experiment.run(team, eq, plan)?;
    let t_final = outdoor.t_final;
    let (seeded, held, shown, ideal) = (&outdoor.digital, &outdoor.held, &outdoor.shown, &outdoor.ideal);
    let settled = |v: &[slung::pipeline::SeededCatch]| outdoor.settled(v, hold);
    let worst = slung::pipeline::OutdoorCatchRun::worst;
    let quantile = slung::pipeline::OutdoorCatchRun::settling_quantile;
    write_trace(&shown.trace, &out.join("outdoor_catch.csv"))?;
    let (tv_held, tv_digital) = (&outdoor.plan_held, &outdoor.plan_digital);
    let lines = vec![
        format!(
            "criterion: settled when the load stays within {} cm of its equilibrium for at least the last {hold} s of the {t_final} s run",
            tolerance * 100.0
        ),
        format!(
            "discrete LQR (paper weights, integral action on the load, predicting across the latency): {} of {runs} runs settle; settling time median {:.2} s, 90 % {:.2} s, slowest {:.2} s; worst error over the last {hold} s {:.1} cm",
            settled(seeded),
            quantile(seeded, 0.5),
            quantile(seeded, 0.9),
            quantile(seeded, 1.0),
            worst(seeded) * 100.0
        ),
        format!(
            "the paper's continuous LQR held at 100 Hz: {} of {runs} settle; worst error over the last {hold} s {:.1} cm (the latency alone puts its attitude loops into a limit cycle)",
            settled(held),
            worst(held) * 100.0
        ),
        format!(
            "the plan of section 4 under the same conditions: TVLQR gains held, load error RMS {:.1} cm; discrete TVLQR on the 100 Hz grid, RMS {:.1} cm (no integral action: the breeze's mean push stays)",
            tv_held.rms_load_error * 100.0,
            tv_digital.rms_load_error * 100.0
        ),
        "below: seed 0 of the digital controller, the ideal run's load path dashed as the reference".into(),
    ];
    let lay = team.layout();
    let reference: Vec<f64> = (0..shown.trace.len())
        .flat_map(|k| ideal.trace.state(k.min(ideal.trace.len() - 1))[lay.load_position()].to_vec())
        .collect();
    let figures = json!({
        "runs": runs,
        "settled": settled(seeded),
        "settling_time_median_s": quantile(seeded, 0.5),
        "settling_time_max_s": quantile(seeded, 1.0),
        "worst_load_error_last_2s_m": worst(seeded),
        "paper_lqr_settled": settled(held),
        "paper_lqr_worst_last_2s_m": worst(held),
        "plan_rms_held_tvlqr_m": tv_held.rms_load_error,
        "plan_rms_discrete_tvlqr_m": tv_digital.rms_load_error,
    });
    Ok((
        section(
            team,
            "07-outdoor-catch",
            head,
            lines,
            Some((
                &shown.trace,
                "Fig. 4 outdoors, discrete LQR (seed 0)",
                Some(reference),
            )),
        ),
        figures,
    ))
}

/// A cable of `paper4` breaks at t = 3 s in a hover under LQR at 100 Hz: what the LQR
/// alone does, and the supervisor's recovery (and the same for a quadrotor that stops).
fn cable_break(out: &Path) -> Result<(Section, serde_json::Value)> {
    let head = "A lost vehicle: paper4 hovering under LQR at 100 Hz, cable 0 breaks at t = 3 s; alone, and with a supervisor that re-solves the equilibrium of the remaining three and switches to their LQR, 15 s";
    say!("\n[8] {head}");
    let team = Team::open("paper4")?;
    let lay = team.layout();
    let lost_vehicle = slung::pipeline::LostVehicle::default().run(&team)?;
    let eq = &lost_vehicle.equilibrium;
    let off = |trace: &slung::sim::Trace, k: usize, target: &[f64]| {
        let x = &trace.state(k)[lay.load_position()];
        (0..3).map(|j| (x[j] - target[j]).powi(2)).sum::<f64>().sqrt()
    };
    let hover_point = eq.state[lay.load_position()].to_vec();
    let alone = &lost_vehicle.alone;
    let lost = (0..alone.len())
        .find(|&k| off(alone, k, &hover_point) > 0.5)
        .map(|k| alone.times[k]);
    let (recovered, report) = (&lost_vehicle.recovered, &lost_vehicle.report);
    let (Some(rest), Some(eq3)) = (report.team.clone(), report.equilibrium.clone()) else {
        anyhow::bail!("the supervisor did not switch: {:?}", report.failure)
    };
    let target = eq3.state[rest.layout().load_position()].to_vec();
    let last = recovered.len() - 1;
    let peak = (0..recovered.len())
        .map(|k| off(recovered, k, &target))
        .fold(0.0, f64::max);
    let (stopped, stop_report) = (&lost_vehicle.stopped, &lost_vehicle.stopped_report);
    let stop_target = stop_report
        .equilibrium
        .as_ref()
        .zip(stop_report.team.as_ref())
        .map(|(e, t)| e.state[t.layout().load_position()].to_vec());
    let stop_final = stop_target.as_ref().map(|t| off(stopped, stopped.len() - 1, t));
    write_trace(recovered, &out.join("cable_break.csv"))?;
    let lines = vec![
        format!(
            "alone, the LQR of four loses the load: more than 0.5 m off from {}, {:.0} m off at 15 s",
            lost.map_or("never".to_string(), |t| format!("t = {t:.2} s")),
            off(alone, alone.len() - 1, &hover_point)
        ),
        format!(
            "supervised: at t = 3 s the three's equilibrium ({} start) in {:.1} ms and their LQR in {:.1} ms (the control period is 10 ms); the load's new rest point is {:.1} mm from the old",
            if report.warm { "warm" } else { "cold" },
            report.equilibrium_wall * 1e3,
            report.lqr_wall * 1e3,
            1e3 * (0..3)
                .map(|j| (target[j] - hover_point[j]).powi(2))
                .sum::<f64>()
                .sqrt()
        ),
        format!(
            "the load swings up to {:.1} cm from it and settles: {:.1e} m at 15 s; the freed quadrotor, left on its hover thrusts, drifts away",
            peak * 100.0,
            off(recovered, last, &target)
        ),
        format!(
            "a stopped quadrotor instead (it hangs from the load on its cable): the three carry its mass with the load's, equilibrium in {:.1} ms, the load {} from their equilibrium at 15 s (the hanging quadrotor swings)",
            stop_report.equilibrium_wall * 1e3,
            stop_final.map_or("not held".to_string(), |e| format!("{:.1} mm", e * 1e3))
        ),
    ];
    let figures = json!({
        "fault_t": 3.0,
        "alone_lost_after_s": lost,
        "supervised_equilibrium_ms": report.equilibrium_wall * 1e3,
        "supervised_lqr_ms": report.lqr_wall * 1e3,
        "supervised_peak_m": peak,
        "supervised_final_m": off(recovered, last, &target),
        "stopped_final_m": stop_final,
    });
    let reference = target.repeat(recovered.len());
    Ok((
        section(
            &team,
            "08-lost-vehicle",
            head,
            lines,
            Some((
                recovered,
                "paper4, cable 0 breaks at 3 s, supervised",
                Some(reference),
            )),
        ),
        figures,
    ))
}

/// The dynobench window for three Crazyflies: its walls, and the task's start and goal
/// (crates/slung/tests/data/dynobench, MIT, see its README) with the built-in team.
const WINDOW_ENV: &str = include_str!("../../slung/tests/data/dynobench/window_3robots.env.toml");
const WINDOW_TASK: &str = "scenario = \"crazyflie3\"\nmargin = 0.0\n\n[start]\nload = [-0.5, 0, 0]\nquadrotors = [[-0.499784871421, 0.270151067278, 0.420735492404], [-0.229848847066, 0, 0.420735492404], [-0.632444526124, -0.235457199787, 0.420735492404]]\n\n[goal]\nload = [3.5, 0, 0]\n";

/// Planning through clutter: dynobench's `window_3robots`, three Crazyflies whose hover
/// formation is wider than the window, planned (search, then flatness), flown by TVLQR
/// and checked against the walls.
fn window_task(out: &Path) -> Result<(Section, serde_json::Value)> {
    let head = "Through a window (dynobench window_3robots): three Crazyflies carry a 5.4 g load 4 m through a 0.4 m gap narrower than their 0.51 m formation, planned by the search over load and formation, then flatness; flown by TVLQR";
    say!("\n[10] {head}");
    let env = slung::world::Environment::parse(WINDOW_ENV)?;
    let task = slung::world::Task::parse(WINDOW_TASK, Path::new("."))?.in_environment(env)?;
    let settings = slung::planner::PlanSettings::default();
    let run = slung::pipeline::run_task(&task, &settings, Some(slung::ControllerKind::Tvlqr), None)?;
    let (s, p) = (&run.plan.summary, &run.plan.path);
    let Some(flight) = run.flight.as_ref().filter(|_| run.solved()) else {
        anyhow::bail!(
            "window_3robots was not solved: {}",
            run.failure().unwrap_or_default()
        )
    };
    write_trace(&flight.trace, &out.join("window_track.csv"))?;
    // The formation's width across the gap (y) where the load crosses the walls' plane.
    let lay = task.team.layout();
    let (wall_x, mut width) = (0.5, f64::NAN);
    for k in 1..flight.trace.len() {
        let (a, b) = (flight.trace.state(k - 1), flight.trace.state(k));
        let (xa, xb) = (a[lay.load_position()][0], b[lay.load_position()][0]);
        if (xa - wall_x) * (xb - wall_x) <= 0.0 && xa != xb {
            let ys = (0..task.team.n()).map(|i| b[lay.quad_position(i)][1]);
            let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), y| {
                (l.min(y), h.max(y))
            });
            width = hi - lo;
            break;
        }
    }
    let tightest = s.tightest.map_or(f64::NAN, |t| t.clearance.value);
    let lines = vec![
        format!(
            "searched in {:.2} s ({} samples, {} configurations after shortcutting); a flatness plan through the path's rest states in {:.2} s; motion {:.1} s",
            s.search_time,
            p.samples,
            p.configurations.len(),
            s.local_time,
            s.duration
        ),
        format!(
            "the quadrotors {:.3} m apart across the gap where the load passes the walls (at rest {:.3} m); least clearance of the plan at every 1 ms {:.4} m; least tension {:.4} N; rotors {:.4} N below u_max at the least",
            width,
            {
                let ys: Vec<f64> = (0..task.team.n())
                    .map(|i| task.start.state[lay.quad_position(i)][1])
                    .collect();
                ys.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                    - ys.iter().copied().fold(f64::INFINITY, f64::min)
            },
            tightest,
            s.min_tension,
            s.rotor_margins[1]
        ),
        format!(
            "TVLQR in the hybrid simulator: load error RMS {:.1e} m, {:.1e} m from the goal at the end, {} contact(s)",
            flight.rms_load_error,
            flight.goal_error,
            flight.trace.contacts.len()
        ),
    ];
    let figures = json!({
        "search_s": s.search_time,
        "local_s": s.local_time,
        "duration_s": s.duration,
        "width_in_gap_m": width,
        "least_clearance_m": tightest,
        "rms_load_error_m": flight.rms_load_error,
        "goal_error_m": flight.goal_error,
        "contacts": flight.trace.contacts.len(),
    });
    let mut section = section(
        &task.team,
        "10-window",
        head,
        lines,
        Some((
            &flight.trace,
            "window_3robots, planned and tracked by TVLQR",
            Some(flight.reference.clone()),
        )),
    );
    if let Some(r) = section.run.as_mut() {
        r.set_world(&task.environment);
        r.summary = r.standard_summary();
    }
    Ok((section, figures))
}

pub fn demo(args: &DemoArgs) -> Result<()> {
    let clock = Instant::now();
    let team = Team::open("paper3")?;
    let intro = format!(
        "Scenario paper3: {} quadrotors ({} kg each), load {} kg, cables {} m at {} N/m, u_max {} N per rotor.",
        team.n(),
        team.quads()[0].mass,
        team.load().mass,
        team.cables()[0].length,
        team.cables()[0].stiffness,
        team.quads()[0].max_rotor_thrust
    );
    say!("slung demo: {intro}");
    let out = &args.out.stage()?;
    let mut sections = Vec::new();
    // The key figure of every experiment, written as demo.json (tests read it).
    let mut figures = serde_json::Map::new();
    let fmt = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("t = {t:.4} s"));

    // Experiment 1: the slack-start drop under hover feedforward.
    let drop = SlackDrop::default();
    let head = format!(
        "Slack start: formation at {:.0} degrees, load raised {} m (every cable slack), hover thrusts held open loop, {} s",
        drop.cable_angle.to_degrees(),
        drop.rise,
        drop.settings.t_final
    );
    say!("\n[1] {head}");
    let run = drop.run(&team, None)?;
    write_trace(&run.trace, &out.join("slack_drop.csv"))?;
    let st = run.trace.stats;
    let located = run
        .trace
        .switches
        .iter()
        .map(|s| s.uncertainty)
        .fold(0.0f64, f64::max);
    let lines = vec![
        format!("all cables first taut {}", fmt(run.first_all_taut)),
        format!(
            "{} cable switches, each located within {located:.1e} s; peak tension {:.3} N ({:.2}x the formation's {:.3} N)",
            run.trace.switches.len(),
            run.max_tension,
            run.max_tension / run.equilibrium_tension,
            run.equilibrium_tension
        ),
        format!(
            "{} steps, {} derivative evaluations, {:.1} ms wall",
            st.ode.steps,
            st.ode.evals,
            st.wall_time * 1e3
        ),
    ];
    figures.insert(
        "slack_drop".into(),
        json!({
            "switches": run.trace.switches.len(),
            "widest_switch_bracket_s": located,
            "first_all_taut_s": run.first_all_taut,
            "max_tension_n": run.max_tension,
            "steps": st.ode.steps,
        }),
    );
    sections.push(section(
        &team,
        "01-slack-drop",
        &head,
        lines,
        Some((&run.trace, "slack drop, hover feedforward", None)),
    ));

    // Experiment 2: the equilibrium program (section IV-A).
    let head = "Equilibrium program (paper IV-A): f(x, u) = 0, 0 <= u <= u_max, cables taut by 2 mm, quadrotors 0.8 m apart";
    say!("\n[2] {head}");
    let sol = find_equilibrium(&team, &EquilibriumSettings::default())?;
    let eq = sol.equilibrium.clone();
    write_in_stage(
        &out.join("equilibrium.json"),
        serde_json::to_string_pretty(
            &json!({"state": eq.state, "input": eq.input, "cost": sol.cost, "tensions": eq.tensions}),
        )?
        .as_bytes(),
    )?;
    let hold = simulate(
        &team,
        &eq.hover(),
        &eq.state,
        &SimSettings {
            t_final: 2.0,
            ..SimSettings::default()
        },
        None,
    )?;
    let lay = team.layout();
    let positions: Vec<usize> = (0..team.n())
        .flat_map(|i| lay.quad_position(i))
        .chain(lay.load_position())
        .collect();
    let mut drift = 0.0f64;
    for k in 0..hold.len() {
        for &j in &positions {
            drift = drift.max((hold.state(k)[j] - eq.state[j]).abs());
        }
    }
    let start = match sol.start {
        slung::equilibrium::Start::Formation => "closed-form formation".to_string(),
        slung::equilibrium::Start::Random(k) => format!("random {k}"),
        slung::equilibrium::Start::Warm => "warm".to_string(),
    };
    let lines = vec![
        format!(
            "cost {:.6} (sum |x_i|^2 + |x_L|^2 + |u|^2), |f(x, u)| = {:.1e}, from the {start} start, {} iterations ({} solver), {:.1} ms",
            sol.cost,
            sol.residual,
            sol.info.iterations,
            sol.info.solver,
            sol.wall_time * 1e3
        ),
        format!("tensions {:.4?} N", eq.tensions),
        format!("held by its own thrusts for 2 s below: positions drift by at most {drift:.1e} m"),
    ];
    figures.insert(
        "equilibrium".into(),
        json!({"cost": sol.cost, "residual": sol.residual, "violation": sol.violation, "iterations": sol.info.iterations, "hold_drift_m": drift}),
    );
    sections.push(section(
        &team,
        "02-equilibrium",
        head,
        lines,
        Some((&hold, "equilibrium, hover feedforward", None)),
    ));

    // Experiment 3: the paper's Fig. 4, LQR catching the dropped load.
    let head = "Fig. 4: infinite-horizon LQR (paper weights) about that equilibrium catches the load dropped from 0.3 m, 10 s";
    say!("\n[3] {head}");
    let mut x0 = eq.state.clone();
    x0[team.layout().load_position().start + 2] += drop.rise;
    let run = LqrCatch::default().run(&team, &eq, &x0)?;
    write_trace(&run.trace, &out.join("lqr_catch.csv"))?;
    let c = &run.lqr.care;
    let mut finals = Vec::new();
    for seed in 0..5 {
        let x0 = perturb(&team, &eq, seed, 0.2, 15f64.to_radians());
        finals.push(LqrCatch::default().run(&team, &eq, &x0)?.final_load_error);
    }
    figures.insert(
        "lqr_catch".into(),
        json!({
            "care_residual": c.residual,
            "max_closed_loop_real": c.max_closed_loop_real,
            "final_load_error_m": run.final_load_error,
            "stays_taut_from_s": run.stays_taut_from,
            "saturated_fraction": run.trace.stats.saturated_fraction,
            "seeded_final_load_errors_m": finals,
        }),
    );
    let finals: Vec<String> = finals.iter().map(|e| format!("{e:.1e}")).collect();
    let lines = vec![
        format!(
            "CARE residual {:.1e}, closed loop stable (max Re = {:.3} /s), {} sign iterations",
            c.residual, c.max_closed_loop_real, c.sign_iterations
        ),
        format!(
            "all cables first taut {}, taut for good from {}; final load error {:.2e} m, saturated fraction {:.4}",
            fmt(run.first_all_taut),
            fmt(run.stays_taut_from),
            run.final_load_error,
            run.trace.stats.saturated_fraction
        ),
        format!(
            "5 seeded random starts (positions up to 0.2 m, attitudes up to 15 degrees), final load errors: {} m",
            finals.join(" ")
        ),
    ];
    let reference = eq.state[team.layout().load_position()].repeat(run.trace.len());
    sections.push(section(
        &team,
        "03-lqr-catch",
        head,
        lines,
        Some((&run.trace, "LQR catch", Some(reference))),
    ));

    // Experiment 4: the paper's Fig. 6, a flatness plan through waypoints tracked by TVLQR.
    let head = "Fig. 6: flatness plan (paper IV-C) through three waypoints, minimum snap, tensions shared, tracked by TVLQR";
    say!("\n[4] {head}");
    let waypoints = Waypoints::parse(slung::flatness::EXAMPLE_WAYPOINTS, team.n())?;
    let started = Instant::now();
    let flat = plan_flat(&team, &eq, &waypoints, &FlatSettings::default())?;
    let plan_ms = started.elapsed().as_secs_f64() * 1e3;
    let m = flat.margins();
    let mut bytes = Vec::new();
    flat.write_csv(&mut bytes, 0.01)?;
    write_in_stage(&out.join("flat_plan.csv"), &bytes)?;
    let mut lines = vec![
        format!(
            "planned in {plan_ms:.1} ms; margins every 1 ms: tension >= {:.3} N, rotors {:.3} .. {:.3} N, tilt <= {:.1} deg, separation >= {:.3} m",
            m.min_tension.value,
            m.min_rotor.value,
            m.max_rotor.value,
            m.max_tilt.value.to_degrees(),
            m.min_separation.value
        ),
        format!(
            "dynamics residual of the recovered states and inputs: {:.1e} (relative)",
            m.max_residual
        ),
    ];
    let mut tracked = None;
    let mut flat_figures = json!({
        "dynamics_residual": m.max_residual,
        "min_tension_n": m.min_tension.value,
        "max_tilt_deg": m.max_tilt.value.to_degrees(),
    });
    for (label, offset) in [("exact start", [0.0; 3]), ("load 5 cm off", [0.05, 0.0, 0.0])] {
        let run = PlanTrack::default().run_offset(&team, &flat, Some(&offset), None)?;
        let key = if offset[0] == 0.0 {
            "exact_start"
        } else {
            "load_5cm_off"
        };
        flat_figures[key] = json!({
            "rms_load_error_m": run.rms_load_error,
            "max_load_error_m": run.max_load_error,
            "final_load_error_m": run.final_load_error,
            "slack_intervals": run.slack.len(),
        });
        lines.push(format!(
            "TVLQR from the {label}: load error RMS {:.2e} m, max {:.2e} m, final {:.2e} m, {} slack interval(s)",
            run.rms_load_error,
            run.max_load_error,
            run.final_load_error,
            run.slack.len()
        ));
        if offset[0] != 0.0 {
            tracked = Some(run);
        }
    }
    let run = tracked.expect("the perturbed run");
    figures.insert("flatness".into(), flat_figures);
    write_trace(&run.trace, &out.join("flat_track.csv"))?;
    sections.push(section(
        &team,
        "04-flatness-tvlqr",
        head,
        lines,
        Some((
            &run.trace,
            "flatness plan tracked by TVLQR (load 5 cm off)",
            Some(run.reference.clone()),
        )),
    ));

    // Experiment 5: direct collocation (paper IV-B), the costed move the paper could not solve.
    let head = "Direct collocation (paper IV-B): load moved 2 m in 3 s between equilibria, input-effort cost, cables taut, tracked by TVLQR";
    say!("\n[5] {head}");
    let goal = slung::trajopt::translated(&team, &eq, [2.0, 0.0, 0.0]);
    let settings = slung::trajopt::DircolSettings::default();
    let sol = slung::trajopt::dircol(
        &team,
        &eq,
        &goal,
        &settings,
        &slung::trajopt::Guess::Paper { seed: None },
        None,
    )?;
    let q = sol.quality;
    let mut dircol_figures = json!({
        "status": format!("{:?}", sol.info.status),
        "iterations": sol.info.iterations,
        "cost": sol.cost,
        "max_dynamics_mismatch": q.max_defect,
        "rms_dynamics_mismatch": q.rms_defect,
        "min_tension_n": q.min_tension,
        "slack": q.slack,
    });
    let mut lines = vec![
        format!(
            "{} knots, Hermite-Simpson, uniform steps: {:?} in {} iterations, {:.2} s; effort {:.4}",
            settings.knots, sol.info.status, sol.info.iterations, sol.wall_time, sol.cost
        ),
        format!(
            "on the spline (not only at collocation points): dynamics mismatch max {:.2e}, RMS {:.2e} (relative); min tension {:.3} N; {}",
            q.max_defect,
            q.rms_defect,
            q.min_tension,
            if q.slack {
                "a cable goes slack"
            } else {
                "no cable slack"
            }
        ),
    ];
    if sol.info.status.converged() {
        let run = slung::pipeline::PlanTrack::default().run(&team, &sol.trajectory, None)?;
        lines.push(format!(
            "TVLQR tracking in the hybrid simulator: load error RMS {:.2e} m, max {:.2e} m, final {:.2e} m, {} slack interval(s)",
            run.rms_load_error,
            run.max_load_error,
            run.final_load_error,
            run.slack.len()
        ));
        dircol_figures["tracking"] = json!({
            "rms_load_error_m": run.rms_load_error,
            "max_load_error_m": run.max_load_error,
            "final_load_error_m": run.final_load_error,
            "slack_intervals": run.slack.len(),
        });
        write_trace(&run.trace, &out.join("dircol_track.csv"))?;
        sections.push(section(
            &team,
            "05-collocation",
            head,
            lines,
            Some((
                &run.trace,
                "direct collocation tracked by TVLQR",
                Some(run.reference.clone()),
            )),
        ));
    } else {
        sections.push(section(&team, "05-collocation", head, lines, None));
    }

    figures.insert("collocation".into(), dircol_figures);

    // Experiment 6: a rigid load, the Fig. 4 catch for a box on four cables.
    let (box_section, box_figures) = rigid_catch(out)?;
    sections.push(box_section);
    figures.insert("rigid_catch".into(), box_figures);

    // Experiments 7 and 8: flight conditions.
    let (outdoor_section, outdoor_figures) = outdoor_catch(&team, &eq, &flat, out)?;
    sections.push(outdoor_section);
    figures.insert("outdoor_catch".into(), outdoor_figures);
    let (break_section, break_figures) = cable_break(out)?;
    sections.push(break_section);
    figures.insert("cable_break".into(), break_figures);
    // Experiment 9: planning for a rigid load.
    let (carry_section, carry_figures) = rigid_carry(out)?;
    sections.push(carry_section);
    figures.insert("rigid_carry".into(), carry_figures);
    // Experiment 10: planning through clutter.
    let (window_section, window_figures) = window_task(out)?;
    sections.push(window_section);
    figures.insert("window".into(), window_figures);
    write_in_stage(
        &out.join("demo.json"),
        serde_json::to_string_pretty(&serde_json::Value::Object(figures))?.as_bytes(),
    )?;
    let report = Report {
        title: "slung demo: the paper's experiments on paper3, a rigid load, and a window".into(),
        intro: vec![
            intro,
            "Each section has its numbers, a 3D replay (cables coloured by tension, dashed magenta when slack) and plots. The CSV files beside this page hold every run in MODEL.md's columns.".into(),
        ],
        sections,
    };
    let files = report.write(out)?;
    say!(
        "\nReport: {} ({} replays, {} plots); CSV and JSON beside it. {:.1} s in all.",
        args.out.shown(&files.index).display(),
        files.replays.len(),
        files.plots.len(),
        clock.elapsed().as_secs_f64()
    );
    Ok(())
}
