//! A small sweep is deterministic across thread counts; merged shards
//! equal a single run byte for byte; success is judged by the stated criterion; a run
//! replayed alone is the sweep's run.

use slung::Team;
use slung::control::{LqrController, LqrWeights, lqr};
use slung::pipeline::{
    Perturbation, Sizes, SweepSettings, merge_sweep_csv, replay, shard_runs, sweep, sweep_csv,
};
use slung::sim::SimSettings;
use slung::trajectory::SampledTrajectory;

struct Setup {
    team: Team,
    reference: SampledTrajectory,
    design: slung::control::Lqr,
}

fn setup() -> Setup {
    let team = Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let reference = SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap();
    Setup {
        team,
        reference,
        design,
    }
}

fn settings(runs: usize) -> SweepSettings {
    SweepSettings {
        runs,
        seed: 42,
        perturbation: Perturbation {
            position: 0.2,
            velocity: 0.2,
            attitude: 15f64.to_radians(),
            rate: 0.5,
            load_offset: 0.2,
            slack_rise: 0.0,
            load_attitude: 0.0,
        },
        sim: SimSettings {
            t_final: 6.0,
            ..SweepSettings::default().sim
        },
        ..SweepSettings::default()
    }
}

fn run_csv(s: &Setup, settings: &SweepSettings, runs: &[usize], threads: usize) -> String {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let out = pool
        .install(|| {
            sweep(
                &s.team,
                &s.reference,
                || LqrController::new(&s.design, &s.team),
                settings,
                runs,
                None,
            )
        })
        .unwrap();
    sweep_csv(
        &[format!(
            "slung sweep scenario=paper3 controller=lqr runs={} seed={}",
            settings.runs, settings.seed
        )],
        &out,
    )
}

#[test]
fn deterministic_across_threads_and_shards_merge_exactly() {
    let s = setup();
    let st = settings(9);
    let all: Vec<usize> = (0..st.runs).collect();
    let one = run_csv(&s, &st, &all, 1);
    let two = run_csv(&s, &st, &all, 2);
    assert_eq!(one, two, "the thread count changed the sweep");
    println!("{one}");
    // Three shards, each with its own header line, merged in a shuffled order.
    let parts: Vec<String> = [3, 1, 2]
        .iter()
        .map(|k| {
            let runs = shard_runs(st.runs, *k, 3).unwrap();
            let csv = run_csv(&s, &st, &runs, 2);
            csv.replacen("# slung sweep", &format!("# shard {k}/3\n# slung sweep"), 1)
        })
        .collect();
    let merged = merge_sweep_csv(&parts).unwrap();
    assert_eq!(merged, one, "merged shards differ from the single run");
    // A missing shard, a shard twice, or a shard of another sweep are refused.
    let err = merge_sweep_csv(&parts[..2]).unwrap_err().to_string();
    assert!(err.contains("missing"), "{err}");
    let err = merge_sweep_csv(&[
        parts[0].clone(),
        parts[0].clone(),
        parts[1].clone(),
        parts[2].clone(),
    ])
    .unwrap_err()
    .to_string();
    assert!(err.contains("twice"), "{err}");
    let other = parts[1].replace("seed=42", "seed=7");
    let err = merge_sweep_csv(&[parts[0].clone(), other, parts[2].clone()])
        .unwrap_err()
        .to_string();
    assert!(err.contains("different sweep"), "{err}");
    assert!(shard_runs(10, 0, 3).is_err() && shard_runs(10, 4, 3).is_err());
}

/// The criterion: finite states, and within `tolerance` of the reference at every sample
/// from `settling_time` to the end, for at least `hold` seconds. An unperturbed start
/// settles at t = 0; a small one settles later; an impossible one (cables slack from a
/// 3 m rise and quadrotors upside down) fails; success agrees with the settling time.
#[test]
fn success_follows_the_stated_criterion() {
    let s = setup();
    let zero = SweepSettings {
        perturbation: Perturbation::default(),
        ..settings(1)
    };
    let o = &sweep(
        &s.team,
        &s.reference,
        || LqrController::new(&s.design, &s.team),
        &zero,
        &[0],
        None,
    )
    .unwrap()[0];
    assert!(o.success && o.settling_time == Some(0.0), "{o:?}");
    assert!(o.final_load_error < 1e-9, "{o:?}");

    let mut small = settings(4);
    small.sizes = Sizes::Exact;
    small.perturbation = Perturbation {
        load_offset: 0.1,
        ..Perturbation::default()
    };
    let out = sweep(
        &s.team,
        &s.reference,
        || LqrController::new(&s.design, &s.team),
        &small,
        &[0, 1, 2, 3],
        None,
    )
    .unwrap();
    for o in &out {
        assert!((o.sizes[4] - 0.1).abs() < 1e-15, "exact sizes: {o:?}");
        let t = o.settling_time.unwrap();
        assert!(t > 0.5 && o.success, "{o:?}");
        assert!(o.max_load_error >= 0.1 - 1e-9);
    }

    let mut wild = settings(2);
    wild.sizes = Sizes::Exact;
    wild.perturbation = Perturbation {
        attitude: 3.0,
        slack_rise: 3.0,
        ..Perturbation::default()
    };
    let out = sweep(
        &s.team,
        &s.reference,
        || LqrController::new(&s.design, &s.team),
        &wild,
        &[0, 1],
        None,
    )
    .unwrap();
    for o in &out {
        println!("{o:?}");
        assert!(!o.success, "{o:?}");
        let t_end = wild.sim.t_final;
        assert_eq!(
            o.success,
            o.failure.is_none() && o.settling_time.is_some_and(|t| t <= t_end - wild.hold)
        );
    }
    let mut bad = settings(1);
    bad.tolerance = 0.0;
    assert!(
        sweep(
            &s.team,
            &s.reference,
            || LqrController::new(&s.design, &s.team),
            &bad,
            &[0],
            None
        )
        .is_err()
    );
}

/// A rigid load's sweep: its attitude is perturbed and judged, the file gains the two
/// columns that say so, and shards still merge into the single run.
#[test]
fn rigid_load_sweeps_perturb_and_judge_the_attitude() {
    let team = Team::open("box4").unwrap();
    let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let reference = SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap();
    let mut settings = SweepSettings {
        runs: 6,
        seed: 5,
        perturbation: Perturbation {
            load_offset: 0.1,
            load_attitude: 10f64.to_radians(),
            ..Perturbation::default()
        },
        sizes: Sizes::Exact,
        ..SweepSettings::default()
    };
    let runs: Vec<usize> = (0..6).collect();
    let go = |s: &SweepSettings, runs: &[usize]| {
        sweep(
            &team,
            &reference,
            || LqrController::new(&design, &team),
            s,
            runs,
            None,
        )
        .unwrap()
    };
    let out = go(&settings, &runs);
    for o in &out {
        let (drawn, last) = o.load_attitude.unwrap();
        assert!((drawn - 10f64.to_radians()).abs() < 1e-12, "exact size: {drawn}");
        assert!(o.success && last < settings.attitude_tolerance, "{o:?}");
    }
    let csv = sweep_csv(&["slung sweep scenario=box4 runs=6 seed=5".into()], &out);
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .ends_with("failure,load_attitude_deg,final_load_attitude_error")
    );
    let parts: Vec<String> = (1..=2)
        .map(|k| {
            sweep_csv(
                &["slung sweep scenario=box4 runs=6 seed=5".into()],
                &go(&settings, &shard_runs(6, k, 2).unwrap()),
            )
        })
        .collect();
    assert_eq!(merge_sweep_csv(&parts).unwrap(), csv);
    // The attitude counts: a tolerance the box cannot meet in time fails every run.
    settings.attitude_tolerance = 1e-9;
    assert!(go(&settings, &runs).iter().all(|o| !o.success));
    // A point load has no attitude to perturb.
    let point = Team::open("paper3").unwrap();
    let bad = SweepSettings {
        perturbation: Perturbation {
            load_attitude: 0.1,
            ..Perturbation::default()
        },
        ..SweepSettings::default()
    };
    assert!(bad.check(&point).is_err());
}

/// Run 3 of a sweep under noisy, gusty flight conditions, replayed alone: the same
/// outcome as in the sweep, field for field, and a trace that ends where the outcome
/// says. Every run draws its own start and noise (two runs from one start differ), so a
/// replay that took the sweep's seed instead of the run's, or the flight's seed
/// unchanged, would fly another run.
#[test]
fn a_replayed_run_is_the_sweeps_run() {
    let s = setup();
    let mut settings = settings(5);
    settings.flight = Some(crate::flight::flight(
        &s.team,
        "control_rate = 200.0\nseed = 7\n[flight.noise]\nposition = 0.002\nvelocity = 0.01\n\
         [flight.wind]\nmean = [1.0, 0.0, 0.0]\ngust = 0.5\ngust_time = 2.0\nquadrotor_drag = 0.02\nload_drag = 0.015",
    ));
    settings.sim.t_final = 3.0;
    let make = || LqrController::new(&s.design, &s.team);
    let all = sweep(&s.team, &s.reference, make, &settings, &[0, 1, 2, 3, 4], None).unwrap();
    let (trace, alone) = replay(&s.team, &s.reference, make, &settings, 3).unwrap();
    assert_eq!(alone, all[3]);
    let others: Vec<f64> = [0, 1, 2, 4].map(|k| all[k].final_load_error).to_vec();
    assert!(
        others.iter().all(|e| *e != alone.final_load_error),
        "run 3 is told apart from the others: {others:?} against {}",
        alone.final_load_error
    );
    let trace = trace.unwrap();
    let lay = s.team.layout();
    let end = trace.final_state();
    let mut x_ref = vec![0.0; lay.state_len()];
    slung::trajectory::Trajectory::state(&s.reference, 3.0, &mut x_ref);
    let load: f64 = lay
        .load_position()
        .map(|j| (end[j] - x_ref[j]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert_eq!(load, alone.final_load_error);
    // From the same start, two runs differ by their own noise and gusts alone.
    let still = SweepSettings {
        perturbation: Perturbation::default(),
        ..settings.clone()
    };
    let pair = sweep(&s.team, &s.reference, make, &still, &[0, 1], None).unwrap();
    assert!(
        pair[0].final_load_error != pair[1].final_load_error,
        "each run draws its own flight seed: {pair:?}"
    );
    let err = replay(&s.team, &s.reference, make, &settings, 5)
        .unwrap_err()
        .to_string();
    assert!(err.contains("run 5 is outside 0..5"), "{err}");
}
