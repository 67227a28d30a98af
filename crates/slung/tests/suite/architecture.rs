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
    "world",
    "export",
    "poly",
    "flatness",
    "trajopt",
    "planner",
    "mpc",
    "sim",
    "estimate",
    "flight",
    "registry",
    "loopcheck",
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
            // A module folder: every file in it, at any depth, belongs to the module.
            let mut dirs = vec![path];
            while let Some(dir) = dirs.pop() {
                for inner in std::fs::read_dir(&dir).unwrap() {
                    let inner = inner.unwrap().path();
                    if inner.is_dir() {
                        dirs.push(inner);
                    } else {
                        files.push((name.clone(), inner));
                    }
                }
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
        for used in crate_paths(&text) {
            let used_rank = ORDER
                .iter()
                .position(|m| *m == used)
                .unwrap_or_else(|| panic!("`crate::{used}` in {}: unknown module", path.display()));
            assert!(
                used_rank <= rank,
                "`{name}` ({}) uses `crate::{used}`, which comes after it",
                path.display()
            );
        }
        checked += 1;
    }
    assert!(checked >= 8, "found only {checked} modules");
}

/// Every module a file names through `crate::`: in `use` lines (braced groups too) and
/// in paths inside the code; comments are skipped, doc examples are not code.
fn crate_paths(text: &str) -> Vec<String> {
    let code: String = text
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let mut out = Vec::new();
    for (i, _) in code.match_indices("crate::") {
        if i > 0 && code.as_bytes()[i - 1].is_ascii_alphanumeric() {
            continue;
        }
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let inner = &group[..group.find('}').unwrap_or(group.len())];
            for item in inner.split(',') {
                let name = item.trim().split([':', ' ']).next().unwrap_or("");
                if !name.is_empty() {
                    out.push(name.to_string());
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

#[test]
fn crate_paths_are_read_in_every_form() {
    let text = "use crate::{math::Jet, model};\nfn f() { crate::limits::check(); } // crate::sim\nuse crate::dynamics::Layout;\n";
    assert_eq!(crate_paths(text), ["math", "model", "limits", "dynamics"]);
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
