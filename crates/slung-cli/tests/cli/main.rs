//! The `slung` binary, one module per subcommand (and `errors` for bad input across
//! them, `minimal` for each subcommand's smallest invocation), `hardening` for hostile
//! input and `architecture` for the rules its source keeps, in one test binary.

pub(crate) use std::path::{Path, PathBuf};
pub(crate) use std::process::{Command, Output};

mod architecture;
mod check_loop;
mod compare;
mod demo;
mod dircol;
mod equilibrium;
mod errors;
mod export;
mod hardening;
mod lqr;
mod minimal;
mod plan;
mod report;
mod roa;
mod sensors;
mod simulate;
mod surfaces;
mod sweep;
mod tasks;
mod world;

pub(crate) fn slung(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slung"))
        .args(args)
        .output()
        .expect("run slung")
}

pub(crate) fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slung-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

pub(crate) fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub(crate) fn model_header(n: usize) -> String {
    let mut h = vec!["t".to_string()];
    for i in 0..n {
        for s in [
            "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
        ] {
            h.push(format!("quad{i}.{s}"));
        }
    }
    for s in ["x", "y", "z", "vx", "vy", "vz"] {
        h.push(format!("load.{s}"));
    }
    for i in 0..n {
        for j in 0..4 {
            h.push(format!("quad{i}.u{j}"));
        }
    }
    for i in 0..n {
        h.push(format!("cable{i}.tension"));
    }
    h.join(",")
}

/// The data rows of a sweep CSV (no comment lines, no header).
pub(crate) fn sweep_rows(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("run,"))
        .map(String::from)
        .collect()
}

/// Rows of a CSV as maps from column name to value.
pub(crate) fn read_table(path: &Path) -> Vec<std::collections::HashMap<String, f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            names
                .iter()
                .cloned()
                .zip(l.split(',').map(|v| v.parse::<f64>().unwrap()))
                .collect()
        })
        .collect()
}

/// A `slung` command line built flag by flag: `cmd("simulate").arg("--t-final",
/// "1").out(&path).ok()` instead of an argument list written out in every test.
pub(crate) struct Cmd {
    args: Vec<String>,
}

/// The command line of subcommand `sub`.
pub(crate) fn cmd(sub: &str) -> Cmd {
    Cmd {
        args: sub.split_whitespace().map(str::to_string).collect(),
    }
}

impl Cmd {
    /// Adds `flag value`.
    pub(crate) fn arg(mut self, flag: &str, value: impl AsRef<std::ffi::OsStr>) -> Self {
        self.args.push(flag.to_string());
        self.args.push(value.as_ref().to_string_lossy().into_owned());
        self
    }

    /// Adds a flag without a value, or several words (`"--start slack-drop 0.3"`).
    pub(crate) fn flag(mut self, words: &str) -> Self {
        self.args.extend(words.split_whitespace().map(str::to_string));
        self
    }

    /// Adds `--out path`.
    pub(crate) fn out(self, path: &Path) -> Self {
        self.arg("--out", path)
    }

    /// Runs it.
    pub(crate) fn run(&self) -> Output {
        let args: Vec<&str> = self.args.iter().map(String::as_str).collect();
        slung(&args)
    }

    /// Runs it and asserts it succeeded (the assertion shows its stderr).
    pub(crate) fn ok(&self) -> Output {
        let o = self.run();
        assert!(
            o.status.success(),
            "slung {}: {}",
            self.args.join(" "),
            stderr(&o)
        );
        o
    }
}
