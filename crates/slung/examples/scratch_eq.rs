use slung::equilibrium::{EquilibriumSettings, Start, solve_from};
use slung::Scenario;
fn main() {
    for n in [2usize, 3, 4, 5, 6, 7, 8] {
        let team = Scenario::parse(&format!("[team]\ncount = {n}\n")).unwrap().team().unwrap();
        let s = EquilibriumSettings::default();
        let t = std::time::Instant::now();
        let mut ok = 0;
        let mut best = f64::INFINITY;
        let mut times = vec![];
        let mut fails = vec![];
        for k in 0..100 {
            match solve_from(&team, &s, Start::Random(k)) {
                Ok(sol) => { ok += 1; best = best.min(sol.cost); times.push(sol.wall_time); }
                Err(e) => fails.push(format!("{k}: {e}")),
            }
        }
        times.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let f = solve_from(&team, &s, Start::Formation).unwrap();
        println!("n={n}: {ok}/100 best {best:.6} median {:.2} ms total {:?}; formation cost {:.6} {:.2} ms iters {}", times.get(times.len()/2).copied().unwrap_or(0.0)*1e3, t.elapsed(), f.cost, f.wall_time*1e3, f.info.iterations);
        for x in fails.iter().take(2) { println!("   {x}"); }
    }
}
