//! Flatness planning benchmarks: the minimum-snap solve, one flat-map
//! evaluation, a whole plan with its margins sampled every 1 ms (point and rigid loads),
//! and the TVLQR design
//! about it. Run with `cargo bench -p slung --bench flatness`.

use divan::{Bencher, black_box};
use slung::control::{LqrWeights, RiccatiSettings, tvlqr};
use slung::flatness::{FlatPlan, FlatSettings, Waypoints, plan_flat};
use slung::poly::{PlanSettings, plan};
use slung::{Scenario, Team, symmetric_formation};

fn main() {
    divan::main();
}

fn team(n: usize) -> Team {
    Scenario::parse(&format!("[team]\ncount = {n}\n"))
        .unwrap()
        .team()
        .unwrap()
}

fn waypoints(count: usize) -> Waypoints {
    let times = (0..count).map(|k| 2.0 * k as f64).collect();
    let load = (0..count)
        .map(|k| {
            let s = k as f64;
            [s, 0.5 * (s * 1.3).sin(), 0.25 * (s * 0.7).sin()]
        })
        .collect();
    Waypoints::new(times, load)
}

fn flat_plan(n: usize) -> (Team, FlatPlan) {
    let team = team(n);
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let plan = plan_flat(&team, &eq, &waypoints(3), &FlatSettings::default()).unwrap();
    (team, plan)
}

/// Minimum snap in 3 dimensions, degree 13, 6 continuous derivatives, rest to rest.
/// Up to 35 segments the KKT system is factored densely (full pivoting); beyond, as a
/// banded matrix (hence 100 and 1000 waypoints: linear growth).
#[divan::bench(args = [3, 10, 30, 100, 1000])]
fn min_snap(bencher: Bencher, count: usize) {
    let w = waypoints(count);
    let values: Vec<Vec<f64>> = w.load.iter().map(|p| p.to_vec()).collect();
    let s = PlanSettings::default();
    bencher.bench_local(|| black_box(plan(black_box(&w.times), &values, &s).unwrap()));
}

/// One evaluation of the flat map (jets to order 6) at a time inside the plan.
#[divan::bench(args = [3, 6, 10])]
fn flat_map_point(bencher: Bencher, n: usize) {
    let (_, plan) = flat_plan(n);
    bencher.bench_local(|| black_box(plan.point(black_box(1.234)).unwrap()));
}

/// A 4 s plan through 3 waypoints with its margins sampled every 1 ms (4001 flat maps).
#[divan::bench(args = [3, 6], sample_count = 20)]
fn plan_with_margins(bencher: Bencher, n: usize) {
    let team = team(n);
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let w = waypoints(3);
    let s = FlatSettings::default();
    bencher.bench_local(|| black_box(plan_flat(&team, &eq, &w, &s).unwrap()));
}

/// TVLQR about the 4 s plan (knots every 10 ms).
#[divan::bench(args = [3], sample_count = 10)]
fn tvlqr_about_plan(bencher: Bencher, n: usize) {
    let (team, plan) = flat_plan(n);
    let w = LqrWeights::paper(team.layout());
    let s = RiccatiSettings::default();
    bencher.bench_local(|| black_box(tvlqr(&team, &plan, &w, None, &s).unwrap()));
}

/// The rigid-load plan beside the point load's: the load carried 2 m in 4 s
/// while it yaws 90 degrees, margins every 1 ms, for `paper4` (point load, no attitude),
/// `box4` with its equilibrium's internal forces held, and `box4` in a tension band
/// (90 % of the equilibrium's smallest tension to twice it).
#[divan::bench(args = ["paper4", "box4-hold", "box4-band"], sample_count = 10)]
fn rigid_plan_with_margins(bencher: Bencher, case: &str) {
    use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
    use slung::flatness::TensionMode;
    use slung::flatness::rigid::TensionBand;
    let team = Team::open(case.split('-').next().unwrap()).unwrap();
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let mut w = Waypoints::new(vec![0.0, 4.0], vec![[0.0; 3], [2.0, 0.0, 0.0]]);
    if team.rigid_body().is_some() {
        w.load_attitude = Some(vec![[0.0; 3], [0.0, 0.0, std::f64::consts::FRAC_PI_2]]);
    }
    let lo = eq.tensions.iter().fold(f64::INFINITY, |a, t| a.min(*t));
    let s = FlatSettings {
        tensions: match case {
            "box4-band" => TensionMode::Band(TensionBand::new(0.9 * lo, 2.0 * lo)),
            _ => TensionMode::Share,
        },
        ..FlatSettings::default()
    };
    bencher.bench_local(|| black_box(plan_flat(&team, &eq, &w, &s).unwrap()));
}
