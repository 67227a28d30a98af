//! `slung export`: the team and its plans in the formats of other tools; `export mjcf`,
//! a MuJoCo model whose dynamics are MODEL.md's, and `export crazyflie`, each
//! quadrotor's planned path as Crazyflie piecewise polynomials.

use crate::inputs::{CABLE_ANGLE, start_state};
use crate::paths::{InFile, OutDir, OutFile, Spec, read_text, write_in_stage};
use anyhow::{Context, Result, bail};
use clap::Subcommand;

#[derive(clap::Args)]
pub struct ExportArgs {
    #[command(subcommand)]
    what: ExportWhat,
}

#[derive(Subcommand)]
enum ExportWhat {
    /// A MuJoCo model (MJCF) of the team: free bodies with their masses and inertias,
    /// rotor motors with the mixer's yaw torque, cables as tendons that only pull, RK4,
    /// obstacles of --env as geoms, a keyframe `start`.
    Mjcf(MjcfArgs),
    /// Each quadrotor's path of a plan (the CSV of `slung plan`, `plan --task` or
    /// `dircol`) as the piecewise polynomials Crazyflie tools upload: DIR/quad{i}.csv,
    /// pieces of degree 7 in x, y, z and yaw, continuous to the jerk, within --tolerance.
    Crazyflie(CrazyflieArgs),
}

#[derive(clap::Args)]
struct CrazyflieArgs {
    /// The plan: a trajectory CSV in MODEL.md's columns.
    #[arg(long)]
    plan: InFile,
    /// The largest distance of the plan's samples from the polynomials (m).
    #[arg(long, default_value_t = 0.001)]
    tolerance: f64,
    /// Directory for quad0.csv, quad1.csv, ...
    #[arg(long)]
    out: OutDir,
}

#[derive(clap::Args)]
struct MjcfArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// Environment TOML: its obstacles become geoms the team's collision shapes touch
    /// (without it every contact is off).
    #[arg(long = "env")]
    env: Option<InFile>,
    /// The keyframe's state, a JSON state file (MODEL.md); its `input`, if any, is the
    /// keyframe's `ctrl`. Default: the closed-form formation at 30 degrees about the
    /// origin with its hover thrusts.
    #[arg(long)]
    start: Option<InFile>,
    /// MuJoCo's time step (s).
    #[arg(long, default_value_t = 0.001)]
    timestep: f64,
    /// Where to write the model (XML).
    #[arg(long)]
    out: OutFile,
}

pub fn export_cmd(a: &ExportArgs) -> Result<()> {
    match &a.what {
        ExportWhat::Mjcf(m) => mjcf_cmd(m),
        ExportWhat::Crazyflie(c) => crazyflie_cmd(c),
    }
}

fn crazyflie_cmd(a: &CrazyflieArgs) -> Result<()> {
    if !(a.tolerance > 0.0 && a.tolerance <= 1.0) {
        bail!("--tolerance must be in (0, 1] m, got {}", a.tolerance);
    }
    let text = read_text("--plan", a.plan.path(), slung::limits::MAX_TABLE_BYTES)?;
    let table = slung::io::Table::parse_csv(&text).with_context(|| format!("--plan {}", a.plan))?;
    let column = |name: &str| {
        table.column(name).with_context(|| {
            format!(
                "--plan {}: no column `{name}` (MODEL.md's trajectory CSV)",
                a.plan
            )
        })
    };
    let times = column("t")?;
    let n = (0..)
        .take_while(|i| table.index(&format!("quad{i}.x")).is_some())
        .count();
    if n == 0 {
        bail!("--plan {}: no quadrotor columns (`quad0.x`, ...)", a.plan);
    }
    let dir = a.out.stage()?;
    for i in 0..n {
        let get = |names: [&str; 3]| -> Result<Vec<[f64; 3]>> {
            let c: Vec<Vec<f64>> = names
                .iter()
                .map(|s| column(&format!("quad{i}.{s}")))
                .collect::<Result<_>>()?;
            Ok((0..times.len()).map(|k| [c[0][k], c[1][k], c[2][k]]).collect())
        };
        let pos = get(["x", "y", "z"])?;
        let vel = get(["vx", "vy", "vz"])?;
        let q: Vec<Vec<f64>> = ["qw", "qx", "qy", "qz"]
            .iter()
            .map(|s| column(&format!("quad{i}.{s}")))
            .collect::<Result<_>>()?;
        let yaw: Vec<f64> = (0..times.len())
            .map(|k| {
                let (w, x, y, z) = (q[0][k], q[1][k], q[2][k], q[3][k]);
                (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
            })
            .collect();
        let c = slung::export::crazyflie_trajectory(&times, &pos, &vel, &yaw, a.tolerance)
            .with_context(|| format!("--plan {}: quadrotor {i}", a.plan))?;
        write_in_stage(&dir.join(format!("quad{i}.csv")), c.csv().as_bytes())?;
        say!(
            "quad{i}: {} pieces (at most {}), {:.2} s, worst distance from the plan {:.2e} m (tolerance {} m)",
            c.pieces.len(),
            slung::export::MEMORY_PIECES,
            c.pieces.iter().map(|p| p.duration).sum::<f64>(),
            c.max_error,
            a.tolerance
        );
    }
    say!("written to {}", a.out.shown(&dir).display());
    Ok(())
}

fn mjcf_cmd(a: &MjcfArgs) -> Result<()> {
    let team = crate::inputs::team(&a.scenario)?;
    let formation = slung::symmetric_formation(&team, CABLE_ANGLE.to_radians(), [0.0; 3], 0.0)
        .context("the closed-form formation (the keyframe's default and its hover thrusts)")?;
    let (x, u) = match &a.start {
        Some(f) => {
            let (x, u) = start_state(&team, "--start", f)?;
            (x, u.unwrap_or_else(|| formation.input.clone()))
        }
        None => (formation.state.clone(), formation.input.clone()),
    };
    let env = a.env.as_ref().map(crate::inputs::environment).transpose()?;
    let settings = slung::export::MjcfSettings { timestep: a.timestep };
    let xml = slung::export::mjcf(&team, env.as_ref(), (&x, &u), &settings).context("export mjcf")?;
    a.out.write_str(&xml)?;
    say!(
        "{} (n = {}): MuJoCo model written to {} (bodies quad0..quad{} and load, tendons cable0.., actuators quad{{i}}.u{{j}}, keyframe `start`{})",
        team.name(),
        team.n(),
        a.out,
        team.n() - 1,
        env.as_ref().map_or(String::new(), |e| format!(
            ", {} obstacle geoms",
            e.obstacles().len()
        ))
    );
    Ok(())
}
