//! `slung`: plan, simulate and control a team of quadrotors carrying a slung load.
//!
//! One module per subcommand; `paths` owns every file read and written, `inputs` the
//! arguments several commands share, `progress` the progress bars and spinners.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// `println!` for the commands' reports on stdout, except that a reader who went away
/// (`slung ... | head`, a broken pipe) ends the printing, not the run: outputs are still
/// committed and the exit status is the command's. When an output is stdout itself
/// (`--out /dev/stdout`), the report goes to stderr and the data stays alone.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if crate::paths::stdout_taken() {
            let _ = writeln!(std::io::stderr(), $($arg)*);
        } else {
            let _ = writeln!(std::io::stdout(), $($arg)*);
        }
    }};
}

mod bench_tasks;
mod check_loop;
mod compare;
mod demo;
mod dircol;
mod equilibrium;
mod export;
mod inputs;
mod lqr;
mod paths;
mod plan;
mod progress;
mod report;
mod roa;
mod runs;
mod scaling;
mod simulate;
mod sweep;
mod tasks;

#[derive(Parser)]
#[command(
    name = "slung",
    version,
    about = "Plan, simulate and control a team of quadrotors carrying a slung load"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's experiments on the built-in `paper3` scenario and write the results.
    Demo(demo::DemoArgs),
    /// Simulate a team from a start state under any controller of the registry.
    Simulate(simulate::SimulateArgs),
    /// Find an equilibrium by the paper's nonlinear program and write it as JSON.
    Equilibrium(equilibrium::EquilibriumArgs),
    /// Design an LQR controller about an equilibrium and write A, B, K, S, Q, R as JSON.
    Lqr(lqr::LqrArgs),
    /// Plan through waypoints by differential flatness, or a task through its world
    /// (`--task`), check the margins, and optionally track it with time-varying LQR.
    Plan(plan::PlanArgs),
    /// A move between equilibria by direct collocation (Hermite-Simpson), judged on its
    /// spline, optionally tracked by TVLQR.
    Dircol(dircol::DircolArgs),
    /// Turn a trajectory CSV into plots, a 3D replay and an index page.
    Report(report::ReportArgs),
    /// Many closed-loop runs from seeded random perturbations, in parallel; `sweep merge`
    /// combines shards.
    Sweep(sweep::SweepArgs),
    /// Success rate against perturbation size (or plan speed): table and plot.
    Roa(roa::RoaArgs),
    /// Controllers of the registry (LQR and the geometric cascade by default) on the same
    /// seeded cases: one table, one plot.
    Compare(compare::CompareArgs),
    /// Every task of a directory planned through its world (and flown with --track):
    /// the benchmark table.
    BenchTasks(bench_tasks::BenchTasksArgs),
    /// Whether a controller holds its equilibrium in the loop it flies in (control rate,
    /// latency, motor lag), from the linearisation: spectral radius, least stable mode,
    /// margins.
    CheckLoop(check_loop::CheckLoopArgs),
    /// The team in other tools' formats: `export mjcf`, a MuJoCo model with MODEL.md's
    /// dynamics.
    Export(export::ExportArgs),
    /// Cost of the main computations against team size: table, log-log plot, exponents.
    Scaling(scaling::ScalingArgs),
    /// List the built-in scenarios.
    Scenarios,
}

/// The command line as clap sees it, with negative numbers accepted as values of every
/// subcommand's flags (`--delta -0.01` is then validated, not taken for a flag).
fn command() -> clap::Command {
    fn negative_numbers(cmd: clap::Command) -> clap::Command {
        let names: Vec<String> = cmd.get_subcommands().map(|s| s.get_name().to_string()).collect();
        let mut cmd = cmd.allow_negative_numbers(true);
        for name in names {
            cmd = cmd.mut_subcommand(name, negative_numbers);
        }
        cmd
    }
    negative_numbers(Cli::command())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(args) => demo::demo(&args),
        Command::Simulate(args) => simulate::simulate_cmd(&args),
        Command::Lqr(args) => lqr::lqr_cmd(&args),
        Command::Equilibrium(args) => equilibrium::equilibrium_cmd(&args),
        Command::Plan(args) => plan::plan_cmd(&args),
        Command::Report(args) => report::report_cmd(&args),
        Command::Dircol(args) => dircol::dircol_cmd(&args),
        Command::Sweep(args) => sweep::sweep_cmd(&args),
        Command::Roa(args) => roa::roa_cmd(&args),
        Command::Compare(args) => compare::compare_cmd(&args),
        Command::Scaling(args) => scaling::scaling_cmd(&args),
        Command::BenchTasks(args) => bench_tasks::bench_tasks_cmd(&args),
        Command::CheckLoop(args) => check_loop::check_loop_cmd(&args),
        Command::Export(args) => export::export_cmd(&args),
        Command::Scenarios => {
            for name in slung::model::builtin_names() {
                match slung::Team::open(name) {
                    Ok(team) => match team.rigid_body() {
                        None => say!("{name:10} n = {}, point load {} kg", team.n(), team.load().mass),
                        Some(b) => say!(
                            "{name:10} n = {}, rigid load {} kg{}, cables tied at {:.3?} m (body frame)",
                            team.n(),
                            team.load().mass,
                            b.size.map_or(String::new(), |s| format!(
                                ", box {} x {} x {} m",
                                s[0], s[1], s[2]
                            )),
                            b.attachments
                        ),
                    },
                    Err(e) => say!("{name:10} invalid: {e}"),
                }
            }
            Ok(())
        }
    }
}

/// The error and its causes, each once: a cause whose text the message before it
/// already holds (an OS error quoted by its context) is not repeated.
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

fn main() {
    let matches = command().get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    paths::discard_on_signal();
    let result = match paths::preflight().and_then(|()| run(cli)) {
        // The run finished: its outputs are kept, its failure is the exit status.
        Err(e) if e.is::<RunFailed>() => paths::commit().and(Err(e)),
        r => r.and_then(|()| paths::commit()),
    };
    if let Err(e) = result {
        let failed = e.is::<RunFailed>();
        if !failed {
            paths::discard();
        }
        eprintln!("error: {}", message(&e));
        std::process::exit(if failed { RunFailed::EXIT_STATUS } else { 1 });
    }
}

/// A run that finished and wrote its outputs but whose controller or solver did not do
/// its job (the summary's `failure` field says what): exit status 3, where a run that
/// could not be made exits 1 and writes nothing.
#[derive(Debug)]
pub struct RunFailed(pub String);

impl RunFailed {
    pub const EXIT_STATUS: i32 = 3;
}

impl std::fmt::Display for RunFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RunFailed {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_subcommand_takes_negative_numbers() {
        fn walk(cmd: &clap::Command, seen: &mut usize) {
            assert!(cmd.is_allow_negative_numbers_set(), "{}", cmd.get_name());
            *seen += 1;
            for sub in cmd.get_subcommands() {
                walk(sub, seen);
            }
        }
        let mut seen = 0;
        walk(&command(), &mut seen);
        assert!(seen >= 12, "{seen} commands");
    }

    #[test]
    fn a_cause_already_quoted_is_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::IsADirectory, "Is a directory (os error 21)");
        let e = anyhow::Error::new(io).context("cannot write x: Is a directory (os error 21)");
        assert_eq!(message(&e), "cannot write x: Is a directory (os error 21)");
        let e = anyhow::anyhow!("root").context("outer");
        assert_eq!(message(&e), "outer: root");
    }
}
