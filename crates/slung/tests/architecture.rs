//! Holds the library to ARCHITECTURE.md: each module uses only modules above it, and
//! the library depends on no CLI or plotting crate.

use std::path::Path;

/// Modules in dependency order (ARCHITECTURE.md); a module may use only those before it.
const ORDER: &[&str] = &[
    "numfmt",
    "limits",
    "math",
    "model",
    "dynamics",
    "io",
    "linearize",
    "trajectory",
    "ode",
    "control",
    "opt",
    "equilibrium",
    "poly",
    "flatness",
    "trajopt",
    "mpc",
    "sim",
    "flight",
    "pipeline",
];

#[test]
fn modules_use_only_those_above_them() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut checked = 0;
    let mut files = Vec::new();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap().to_string();
        if path.is_dir() {
            // A module folder: every file in it belongs to the module.
            for inner in std::fs::read_dir(&path).unwrap() {
                files.push((name.clone(), inner.unwrap().path()));
            }
        } else if path.extension().is_some_and(|e| e == "rs") && name != "lib" {
            files.push((name, path));
        }
    }
    for (name, path) in files {
        let rank = ORDER
            .iter()
            .position(|m| *m == name)
            .unwrap_or_else(|| panic!("module `{name}` is not in ORDER"));
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text
            .lines()
            .map(str::trim)
            .filter(|l| l.starts_with("use crate::"))
        {
            let used = line["use crate::".len()..].split([':', ';', ' ']).next().unwrap();
            let used_rank = ORDER
                .iter()
                .position(|m| *m == used)
                .unwrap_or_else(|| panic!("`{line}` in {name}: unknown module"));
            assert!(
                used_rank <= rank,
                "`{name}` uses `{used}`, which comes after it: `{line}`"
            );
        }
        checked += 1;
    }
    assert!(checked >= 8, "found only {checked} modules");
}

#[test]
fn library_has_no_cli_or_plotting_dependencies() {
    let manifest = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml")).unwrap();
    let deps = manifest
        .split("[dependencies]")
        .nth(1)
        .unwrap()
        .split("\n[")
        .next()
        .unwrap();
    for banned in ["clap", "anyhow", "indicatif", "plotters", "rerun"] {
        assert!(
            !deps.lines().any(|l| l.trim_start().starts_with(banned)),
            "the library depends on {banned}"
        );
    }
}
