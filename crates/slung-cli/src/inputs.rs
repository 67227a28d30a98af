//! Arguments several commands share: the scenario, state and equilibrium files, and
//! checks of numeric flags (each message names the flag and the fix).

use crate::paths::{InFile, Spec, read_text};
use anyhow::{Context, Result, bail};
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::io::StateFile;
use slung::limits::MAX_TEXT_BYTES;
use slung::numfmt::Num;
use slung::{Equilibrium, Team, symmetric_formation};
use std::path::Path;

/// The team of `--scenario NAME|FILE`; its warnings (legal but odd values) go to stderr.
pub fn team(spec: &Spec) -> Result<Team> {
    let team = Team::open(spec).with_context(|| format!("--scenario {spec}"))?;
    for w in team.warnings() {
        eprintln!("warning: --scenario {spec}: {w}");
    }
    Ok(team)
}

/// A state or equilibrium JSON file.
pub fn state_file(flag: &str, path: &Path) -> Result<StateFile> {
    let text = read_text(flag, path, MAX_TEXT_BYTES)?;
    StateFile::parse(&text).with_context(|| format!("{flag} {}", path.display()))
}

/// The state of a state file given with `flag`, checked to be one the team can be in.
pub fn start_state(team: &Team, flag: &str, file: &InFile) -> Result<(Vec<f64>, Option<Vec<f64>>)> {
    let lay = team.layout();
    let f = state_file(flag, file.path())?;
    let x = f
        .state_for(lay)
        .with_context(|| format!("{flag} {file}"))?
        .to_vec();
    lay.check_state(&x)
        .map_err(|e| anyhow::anyhow!("{flag} {file}: the state {e}"))?;
    Ok((x, f.input.clone().filter(|u| u.len() == lay.input_len())))
}

/// The equilibrium named by `flag` (`--equilibrium`, `--from`, `--to`): `formation`
/// (closed form at `cable_angle` degrees), `solve` (the equilibrium program) or a JSON
/// file, checked to be an equilibrium of this team.
pub fn equilibrium(team: &Team, flag: &str, spec: &str, cable_angle: f64) -> Result<Equilibrium> {
    let lay = team.layout();
    if spec == "formation" {
        if !(cable_angle.is_finite() && cable_angle > 0.0 && cable_angle < 90.0) {
            bail!(
                "--cable-angle must be between 0 and 90 degrees, got {}",
                Num(cable_angle)
            );
        }
        return symmetric_formation(team, cable_angle.to_radians(), [0.0; 3], 0.0)
            .with_context(|| format!("{flag} formation (--cable-angle {})", Num(cable_angle)));
    }
    if spec == "solve" {
        let _busy = crate::progress::busy("solving the equilibrium program");
        let sol = find_equilibrium(team, &EquilibriumSettings::default())
            .with_context(|| format!("{flag} solve"))?;
        return Ok(sol.equilibrium);
    }
    let path = Path::new(spec);
    let f = state_file(flag, path)?;
    let ctx = || format!("{flag} {spec}");
    let state = f.state_for(lay).with_context(ctx)?.to_vec();
    let input = f.input_for(lay).with_context(ctx)?.to_vec();
    lay.check_state(&state)
        .map_err(|e| anyhow::anyhow!("{flag} {spec}: the state {e}"))?;
    if let Some(k) = input.iter().position(|v| !v.is_finite()) {
        bail!("{flag} {spec}: input {k} is not finite");
    }
    let mut dx = vec![0.0; lay.state_len()];
    team.f(&state, &input, &mut dx);
    let residual = dx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(residual <= 1e-6) {
        bail!(
            "{flag} {spec}: not an equilibrium of this scenario (|f(x, u)| = {residual:e}; at most 1e-6 allowed)"
        );
    }
    let tensions = team.tensions(&state);
    Ok(Equilibrium {
        state,
        input,
        tensions,
    })
}

/// A flag that must be a positive, finite number.
pub fn positive(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bail!("{flag} must be a positive number, got {}", Num(v))
    }
}

/// A flag that must be a finite, non-negative number.
pub fn non_negative(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        bail!("{flag} must be a finite, non-negative number, got {}", Num(v))
    }
}

/// Flags that must all be finite (a vector such as `--move DX DY DZ`).
pub fn finite(flag: &str, v: &[f64]) -> Result<()> {
    match v.iter().find(|x| !x.is_finite()) {
        None => Ok(()),
        Some(x) => bail!("{flag} must be finite numbers, got {}", Num(*x)),
    }
}

/// The flight conditions of a run: `--flight FILE` if given, else the scenario's
/// `[flight]` table; `None` when neither is there (the ideal simulator runs).
pub fn flight(scenario: &Spec, file: Option<&InFile>, team: &Team) -> Result<Option<slung::flight::Flight>> {
    let (spec, source) = match file {
        Some(f) => {
            let text = read_text("--flight", f.path(), MAX_TEXT_BYTES)?;
            let spec = slung::model::FlightFile::parse(&text).with_context(|| format!("--flight {f}"))?;
            (Some(spec), format!("--flight {f}"))
        }
        None => {
            let s = slung::Scenario::load(scenario).with_context(|| format!("--scenario {scenario}"))?;
            (s.flight, format!("--scenario {scenario}"))
        }
    };
    spec.map(|spec| slung::flight::Flight::new(&spec, team).with_context(|| source))
        .transpose()
}

/// The team a controller designed on `team` flies (`--truth NAME|FILE`): it must have
/// the same number of quadrotors and the same kind of load, so that states and inputs
/// mean the same.
pub fn truth(spec: Option<&Spec>, team: &Team) -> Result<Option<Team>> {
    let Some(spec) = spec else { return Ok(None) };
    let truth = Team::open(spec).with_context(|| format!("--truth {spec}"))?;
    for w in truth.warnings() {
        eprintln!("warning: --truth {spec}: {w}");
    }
    if truth.layout() != team.layout() {
        bail!(
            "--truth {spec}: its team has {} quadrotors and a {:?} load, the --scenario's {} and a {:?} load; the controller can only fly a team of the same size and load kind",
            truth.n(),
            truth.load_kind(),
            team.n(),
            team.load_kind()
        );
    }
    Ok(Some(truth))
}

/// The geometric controller's gains: `--gains FILE` (a `[geometric]` table) or the
/// defaults.
pub fn geometric_gains(file: Option<&InFile>) -> Result<slung::control::geometric::GeometricGains> {
    match file {
        None => Ok(Default::default()),
        Some(f) => {
            let text = read_text("--gains", f.path(), MAX_TEXT_BYTES)?;
            slung::control::geometric::GeometricGains::parse(&text).with_context(|| format!("--gains {f}"))
        }
    }
}
