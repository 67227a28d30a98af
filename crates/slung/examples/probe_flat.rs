use slung::Team;
use slung::flatness::{FlatSettings, Waypoints, plan_flat, TensionMode};
fn main() {
    for name in ["paper2", "paper3", "paper4", "paper6"] {
        let team = Team::open(name).unwrap();
        let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
        let w = Waypoints::new(vec![0.0, 2.0, 4.0], vec![[0.0; 3], [1.0, 0.5, 0.25], [2.0, 0.0, 0.0]]);
        for mode in [TensionMode::Share, TensionMode::Hold] {
            let clock = std::time::Instant::now();
            let s = FlatSettings { tensions: mode, ..FlatSettings::default() };
            match plan_flat(&team, &eq, &w, &s) {
                Ok(p) => {
                    let el = clock.elapsed().as_secs_f64();
                    let m = p.margins();
                    println!("{name} {mode:?} {:.2} ms samples {} resid {:.2e} Tmin {:.3} umax {:.3} umin {:.3} tilt {:.1} sep {:.3} ({:?})",
                        el*1e3, m.samples, m.max_residual, m.min_tension.value, m.max_rotor.value, m.min_rotor.value, m.max_tilt.value.to_degrees(), m.min_separation.value, m.violations(&s.limits));
                    let clock = std::time::Instant::now();
                    for k in 0..1000 { let _ = p.point(k as f64 * 0.004).unwrap(); }
                    println!("  point: {:.2} us", clock.elapsed().as_secs_f64() * 1e3);
                }
                Err(e) => println!("{name} {mode:?} error {e}"),
            }
        }
    }
}
