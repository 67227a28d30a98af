//! `slung scaling`: the main computations timed against team size, with a table, a
//! log-log plot and the fitted growth exponents.

use crate::paths::OutDir;
use anyhow::{Result, bail};
use slung::control::{LqrController, LqrWeights, lqr};
use slung::flatness::{FlatSettings, plan_flat};
use slung_report::{Axes, Curve, write_curves};
use std::time::Instant;

/// Most repeats per measurement.
const MAX_REPEATS: usize = 1000;

#[derive(clap::Args)]
pub struct ScalingArgs {
    /// Team sizes.
    #[arg(long, value_delimiter = ',', default_value = "2,3,4,6,8,12,16")]
    sizes: Vec<usize>,
    /// Repeats per measurement (the median is kept).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Directory for scaling.csv, scaling.md and the log-log plot.
    #[arg(long)]
    out: OutDir,
}

/// Median wall time (s) of `repeats` calls.
fn median_time(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut t = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let c = Instant::now();
        f()?;
        t.push(c.elapsed().as_secs_f64());
    }
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}

/// Least-squares slope of `ln y` against `ln x`.
fn exponent(points: &[(f64, f64)]) -> f64 {
    let m = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|p| (p.0.ln(), p.1.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / m, ly.iter().sum::<f64>() / m);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

pub fn scaling_cmd(a: &ScalingArgs) -> Result<()> {
    use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
    use slung::ode::Integrator;
    use slung::sim::{SimSettings, simulate};
    let mut distinct = a.sizes.clone();
    distinct.sort_unstable();
    distinct.dedup();
    let most = slung::equilibrium::MAX_TEAM;
    if distinct.len() < 2 || a.sizes.iter().any(|n| !(2..=most).contains(n)) {
        bail!(
            "--sizes needs at least two different team sizes from 2 to {most} (the equilibrium program's limit), got {:?}",
            a.sizes
        );
    }
    if !(1..=MAX_REPEATS).contains(&a.repeats) {
        bail!("--repeats must be from 1 to {MAX_REPEATS}, got {}", a.repeats);
    }
    let dir = a.out.stage()?;
    let names = [
        "equilibrium solve",
        "LQR synthesis",
        "10 s simulation (RK4 1 kHz, hover)",
        "10 s closed loop (RK4 1 kHz, LQR)",
        "flatness plan (4 s, margins every 1 ms)",
    ];
    let mut table: Vec<Vec<(f64, f64)>> = vec![Vec::new(); names.len()];
    let mut csv = "n,equilibrium_s,lqr_s,sim_hover_s,sim_lqr_s,flat_plan_s\n".to_string();
    say!("scaling with team size, median of {} repeats each", a.repeats);
    for &n in &a.sizes {
        let team = slung::Scenario::parse(&format!("[team]\ncount = {n}\n"))?.team()?;
        let lay = team.layout();
        let settings = EquilibriumSettings::default();
        let mut eq = None;
        let t_eq = median_time(a.repeats, || {
            eq = Some(find_equilibrium(&team, &settings)?.equilibrium);
            Ok(())
        })?;
        let eq = eq.expect("solved");
        let w = LqrWeights::paper(lay);
        let mut design = None;
        let t_lqr = median_time(a.repeats, || {
            design = Some(lqr(&team, &eq.state, &eq.input, &w)?);
            Ok(())
        })?;
        let design = design.expect("designed");
        let sim = SimSettings {
            t_final: 10.0,
            integrator: Integrator::Rk4 { dt: 1e-3 },
            sample_dt: 0.01,
        };
        let t_hover = median_time(a.repeats, || {
            simulate(&team, &eq.hover(), &eq.state, &sim, None)?;
            Ok(())
        })?;
        let x0 = slung::pipeline::perturb(&team, &eq, 1, 0.05, 5f64.to_radians());
        let controller = LqrController::new(&design, &team);
        let t_lqr_sim = median_time(a.repeats, || {
            simulate(&team, &controller, &x0, &sim, None)?;
            Ok(())
        })?;
        let (waypoints, _) = crate::inputs::load_waypoints(&team, None)?;
        let t_plan = median_time(a.repeats, || {
            plan_flat(&team, &eq, &waypoints, &FlatSettings::default())?;
            Ok(())
        })?;
        let row = [t_eq, t_lqr, t_hover, t_lqr_sim, t_plan];
        for (k, t) in row.iter().enumerate() {
            table[k].push((n as f64, *t));
        }
        csv.push_str(&format!("{n},{t_eq},{t_lqr},{t_hover},{t_lqr_sim},{t_plan}\n"));
        say!(
            "  n = {n:>2}: equilibrium {:8.2} ms, LQR {:8.2} ms, sim hover {:7.2} ms, sim LQR {:8.2} ms, plan {:7.2} ms",
            t_eq * 1e3,
            t_lqr * 1e3,
            t_hover * 1e3,
            t_lqr_sim * 1e3,
            t_plan * 1e3
        );
    }
    let mut md = "| n |".to_string();
    for name in names {
        md.push_str(&format!(" {name} |"));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(names.len()));
    md.push('\n');
    for (row, n) in a.sizes.iter().enumerate() {
        md.push_str(&format!("| {n} |"));
        for col in &table {
            md.push_str(&format!(" {} |", fmt_time(col[row].1)));
        }
        md.push('\n');
    }
    md.push_str("| growth exponent |");
    let mut curves = Vec::new();
    for (k, col) in table.iter().enumerate() {
        let e = exponent(col);
        md.push_str(&format!(" {e:.2} |"));
        say!("  growth exponent of {}: {e:.2}", names[k]);
        curves.push(Curve {
            label: format!("{} (n^{e:.2})", names[k]),
            points: col.clone(),
        });
    }
    md.push('\n');
    crate::paths::write_in_stage(&dir.join("scaling.csv"), csv.as_bytes())?;
    crate::paths::write_in_stage(&dir.join("scaling.md"), md.as_bytes())?;
    let plot = write_curves(
        &dir,
        "scaling",
        &Axes {
            title: "Cost against team size (median wall time, one core)".into(),
            x: "quadrotors n".into(),
            y: "wall time (s)".into(),
            scale: slung_report::Scale::LogLog,
            x_range: None,
        },
        &curves,
    )?;
    say!("{md}");
    say!(
        "  written: {}, {}, {}",
        a.out.path().join("scaling.csv").display(),
        a.out.path().join("scaling.md").display(),
        a.out.shown(&plot.png).display()
    );
    Ok(())
}

fn fmt_time(t: f64) -> String {
    if t < 1e-3 {
        format!("{:.0} µs", t * 1e6)
    } else if t < 1.0 {
        format!("{:.2} ms", t * 1e3)
    } else {
        format!("{t:.2} s")
    }
}
