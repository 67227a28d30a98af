//! Figures a run reports are the run's: what the summary counts is what the trace
//! holds.

use slung::flight::Flight;
use slung::{ControllerKind, DesignSettings, Reference, SimSettings, Team};

/// The fraction of (rotor, sample) pairs of a trace at 0 or at its rotor's `u_max`.
fn at_limits(team: &Team, inputs: &[f64]) -> f64 {
    let limits = team.rotor_limits();
    let at = inputs
        .chunks_exact(limits.len())
        .flat_map(|u| u.iter().zip(&limits))
        .filter(|(v, m)| **v == 0.0 || *v == *m)
        .count();
    at as f64 / inputs.len() as f64
}

/// Every feedback controller clamps inside itself; the run's saturated fraction must
/// still count the rotors its commands hold at a limit. A load dropped 1.5 m below its
/// place drives rotors to both limits for every kind.
#[test]
fn saturation_is_counted_where_the_command_leaves_every_controller() {
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let hold = Reference::hold(&team, &eq).unwrap();
    let mut x0 = eq.state.clone();
    for j in lay.load_position() {
        x0[j] += [0.8, -0.6, -1.5][j - lay.load_position().start];
    }
    let settings = SimSettings {
        t_final: 1.0,
        ..SimSettings::default()
    };
    let rated = Flight {
        control_rate: Some(100.0),
        ..Flight::default()
    };
    for kind in ControllerKind::ALL
        .into_iter()
        .filter(|k| k.holds() && k.is_feedback())
    {
        let flight = kind.needs_control_rate().then_some(&rated);
        let design_settings = DesignSettings {
            flight: flight.cloned(),
            ..DesignSettings::default()
        };
        let design = slung::registry::design(kind, &team, &hold, &design_settings).unwrap();
        let trace = slung::run(&team, &*design.build(), &x0, &settings, flight, None).unwrap();
        let in_trace = at_limits(&team, &trace.inputs);
        let reported = trace.stats.saturated_fraction;
        println!("{kind}: {reported:.4} reported, {in_trace:.4} in the trace");
        assert!(in_trace > 0.01, "{kind}: the start should saturate ({in_trace})");
        if flight.is_none() {
            // The ideal run counts the very commands the trace records.
            assert_eq!(reported, in_trace, "{kind}");
        } else {
            // The flight loop counts at its control instants, the trace holds each
            // command until the next: the same 100 Hz commands, sampled at 100 Hz.
            assert!(
                (reported - in_trace).abs() < 0.05 * in_trace + 0.01,
                "{kind}: {reported} against {in_trace}"
            );
        }
    }
}

/// A FIFO is read without blocking on its open: a writer that comes later is waited
/// for (up to `PIPE_TIMEOUT`), and what it writes is read whole.
#[test]
fn a_fifo_is_read_whole_from_a_writer_that_comes_later() {
    let dir = std::env::temp_dir().join(format!("slung-fifo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("scenario.toml");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if !made.is_ok_and(|s| s.success()) {
        println!("no mkfifo here: skipped");
        return;
    }
    let text = "name = \"late\"\n[team]\ncount = 3\n".to_string() + &"# padding\n".repeat(2000);
    let writer = {
        let (fifo, text) = (fifo.clone(), text.clone());
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(200));
            std::fs::write(&fifo, text).unwrap();
        })
    };
    let read = slung::limits::read_text(&fifo, 1 << 20).unwrap();
    writer.join().unwrap();
    assert_eq!(read, text);
    let team = slung::Scenario::parse(&read).unwrap().team().unwrap();
    assert_eq!(team.n(), 3);
}

/// Angles are kept as written: a load attitude's turn is the difference of its angles
/// from the first waypoint's. Turns the planner's chart cannot honour (beyond 170
/// degrees as written) are refused with the waypoint named, never folded onto a
/// shorter rotation (200 flown as -160, 360 as none, 0 -> 160 -> 320 back through 0).
#[test]
fn load_attitudes_are_turned_as_written_or_refused() {
    use slung::flatness::attitude::plan_attitude;
    use slung::poly::PlanSettings;
    let deg = |d: f64| d.to_radians();
    let settings = PlanSettings::default();
    let yaws = |list: &[f64]| -> Vec<[f64; 3]> { list.iter().map(|y| [0.0, 0.0, deg(*y)]).collect() };
    let times = [0.0, 2.0, 4.0];
    let refused = |list: &[f64], waypoint: &str| {
        let e = plan_attitude(&times[..list.len()], &yaws(list), &settings)
            .err()
            .unwrap_or_else(|| panic!("{list:?} was planned"))
            .to_string();
        assert!(e.contains(waypoint) && e.contains("as written"), "{list:?}: {e}");
    };
    refused(&[0.0, 200.0], "waypoint 1");
    refused(&[0.0, 360.0], "waypoint 1");
    refused(&[0.0, 160.0, 320.0], "waypoint 2");
    refused(&[10.0, -170.0], "waypoint 1");
    // Within the chart, the plan reaches what is written.
    let plan = plan_attitude(&times, &yaws(&[0.0, 90.0, 160.0]), &settings).unwrap();
    let end = plan.rotation(4.0);
    let yaw = end[1][0].atan2(end[0][0]);
    assert!((yaw - deg(160.0)).abs() < 1e-9, "{}", yaw.to_degrees());
}
