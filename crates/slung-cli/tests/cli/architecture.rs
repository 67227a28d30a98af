//! Holds the CLI to the rules that keep its files safe (see `src/paths.rs`): only `paths`
//! touches the file system, and no argument is a bare path, so a subcommand added later
//! gets the same checks (no clobbered input, no partial file, nothing left on failure)
//! without having to remember them; and nothing prints to stdout with `println!`,
//! which panics on a closed pipe.

use std::path::Path;

/// Calls that read or write files; only `paths.rs` may make them.
const FILE_CALLS: &[&str] = &[
    "fs::write",
    "File::create",
    "File::open",
    "OpenOptions",
    "create_dir",
    "read_to_string",
    "fs::read(",
    "fs::rename",
    "fs::copy",
    "remove_file",
    "remove_dir",
];

#[test]
fn only_paths_touches_files_and_no_argument_is_a_bare_path() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut checked = 0;
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if name == "paths.rs" || path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for (k, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for call in FILE_CALLS {
                assert!(
                    !code.contains(call),
                    "{name}:{}: `{call}`: read and write files through paths (InFile, OutFile, OutDir)",
                    k + 1
                );
            }
            // `print!`/`println!` panic when the reader went away (`| head`); `say!`
            // writes and lets the run finish.
            assert!(
                !code
                    .match_indices("println!(")
                    .any(|(i, _)| i == 0 || code.as_bytes()[i - 1] != b'e')
                    && !code.contains(" print!("),
                "{name}:{}: print to stdout with say!, which survives a closed pipe",
                k + 1
            );
            assert!(
                !code.contains("PathBuf"),
                "{name}:{}: a PathBuf argument skips the path checks; use InFile, Spec, OutFile or OutDir",
                k + 1
            );
        }
        checked += 1;
    }
    assert!(checked >= 12, "checked {checked} files");
}

/// The modules several subcommands share; every other module is one subcommand's.
const SHARED: &[&str] = &["main", "paths", "inputs", "progress", "runs", "tasks"];

/// Every module a file names through `crate::` (in `use` lines, braced groups included,
/// and in paths inside the code).
fn crate_paths(text: &str) -> Vec<String> {
    let code: String = text
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let mut out = Vec::new();
    for (i, _) in code.match_indices("crate::") {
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
            out.push(name);
        }
    }
    out
}

#[test]
fn subcommand_modules_name_no_other_subcommand() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let modules: Vec<String> = std::fs::read_dir(&src)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rs"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    let subcommands: Vec<&String> = modules.iter().filter(|m| !SHARED.contains(&m.as_str())).collect();
    assert!(subcommands.len() >= 10, "{subcommands:?}");
    for name in &subcommands {
        let text = std::fs::read_to_string(src.join(format!("{name}.rs"))).unwrap();
        for used in crate_paths(&text) {
            assert!(
                used == **name || !subcommands.iter().any(|s| **s == used),
                "{name}.rs names the subcommand module `{used}`: move what both use into a shared module ({SHARED:?})"
            );
        }
    }
}

#[test]
fn crate_paths_are_read_in_every_form() {
    let text =
        "use crate::{paths::OutFile, inputs};\nfn f() { crate::runs::write_trace(); } // crate::plan\n";
    assert_eq!(crate_paths(text), ["paths", "inputs", "runs"]);
}
