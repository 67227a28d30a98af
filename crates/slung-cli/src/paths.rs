//! Every file the CLI reads or writes goes through here, so that no command can clobber
//! its own input, write half a file, or leave litter behind when it fails.
//!
//! - Path arguments are typed: [`InFile`] (read), [`Spec`] (a keyword or a file, such as
//!   `--scenario paper3|FILE`), [`OutFile`] and [`OutDir`] (written). Parsing one
//!   records it in this run's register (`clap` calls the parsers, so a command added
//!   later is covered by using the types; `tests/architecture` in this crate refuses a
//!   `PathBuf` argument).
//! - [`preflight`] runs before any work: an output that is also an input, two outputs
//!   that are one file, an output that is a directory (or a directory output that is a
//!   file), or a location that cannot be written is an error naming the flags.
//! - Outputs are staged: [`OutFile::write`] and [`OutDir::stage`] write into a hidden
//!   staging path beside the nearest existing directory of the target. [`commit`] moves
//!   everything into place by `rename` (atomic per file) when the command has succeeded,
//!   creating missing parent directories then; [`discard`] (on error, or on Ctrl-C via
//!   [`discard_on_signal`]) removes the staging paths. A killed run leaves the old file
//!   or the new one, never a part, and a failed run creates nothing.

use anyhow::{Context, Result, bail};
use std::ffi::OsStr;
use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;

/// What a registered path is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Input,
    OutFile,
    OutDir,
}

struct Entry {
    flag: String,
    path: PathBuf,
    kind: Kind,
}

/// A staged output: where it is being written, and where it goes on commit.
struct Staged {
    flag: String,
    staging: PathBuf,
    target: PathBuf,
}

struct Register {
    entries: Vec<Entry>,
    staged: Vec<Staged>,
    counter: usize,
}

static REGISTER: Mutex<Register> = Mutex::new(Register {
    entries: Vec::new(),
    staged: Vec::new(),
    counter: 0,
});

fn register() -> std::sync::MutexGuard<'static, Register> {
    REGISTER.lock().unwrap_or_else(|e| e.into_inner())
}

fn record(flag: String, path: PathBuf, kind: Kind) {
    register().entries.push(Entry { flag, path, kind });
}

/// The flag an argument was given with, for messages (`--out`, or the positional name).
fn flag_of(arg: Option<&clap::Arg>) -> String {
    match arg {
        Some(a) => match a.get_long() {
            Some(l) => format!("--{l}"),
            None => a.get_id().to_string().to_uppercase(),
        },
        None => "a path".to_string(),
    }
}

fn non_empty(flag: &str, value: &OsStr) -> std::result::Result<PathBuf, clap::Error> {
    if value.is_empty() {
        return Err(clap::Error::raw(
            clap::error::ErrorKind::InvalidValue,
            format!("{flag}: an empty path was given; give a file or directory name\n"),
        ));
    }
    Ok(PathBuf::from(value))
}

macro_rules! path_type {
    ($name:ident, $parser:ident, $kind:expr, $doc:literal) => {
        #[doc = $doc]
        #[derive(Clone, Debug, PartialEq, Eq)]
        pub struct $name {
            path: PathBuf,
            flag: String,
        }

        #[doc = concat!("Parses and registers a [`", stringify!($name), "`].")]
        #[derive(Clone, Copy, Debug, Default)]
        pub struct $parser;

        impl clap::builder::TypedValueParser for $parser {
            type Value = $name;
            fn parse_ref(
                &self,
                _cmd: &clap::Command,
                arg: Option<&clap::Arg>,
                value: &OsStr,
            ) -> std::result::Result<$name, clap::Error> {
                let flag = flag_of(arg);
                let path = non_empty(&flag, value)?;
                record(flag.clone(), path.clone(), $kind);
                Ok($name { path, flag })
            }
        }

        impl clap::builder::ValueParserFactory for $name {
            type Parser = $parser;
            fn value_parser() -> $parser {
                $parser
            }
        }

        impl $name {
            /// The path as given.
            #[allow(dead_code)] // outputs are written through `write`, not read by path
            pub fn path(&self) -> &Path {
                &self.path
            }
            /// The flag it was given with.
            #[allow(dead_code)] // not every kind is named in a message yet
            pub fn flag(&self) -> &str {
                &self.flag
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                self.path.display().fmt(f)
            }
        }
    };
}

path_type!(InFile, InFileParser, Kind::Input, "A file the command reads.");
path_type!(
    OutFile,
    OutFileParser,
    Kind::OutFile,
    "A file the command writes."
);
path_type!(
    OutDir,
    OutDirParser,
    Kind::OutDir,
    "A directory the command writes files into."
);

impl InFile {
    /// The file a [`Spec`] named (registered, if it exists, when the spec was parsed).
    pub fn from_spec(flag: &str, spec: &str) -> InFile {
        InFile {
            path: PathBuf::from(spec),
            flag: flag.to_string(),
        }
    }
}

/// A keyword or a file: `--scenario paper3|FILE`, `--equilibrium formation|solve|FILE`,
/// `--start formation|slack-drop|FILE`. A value naming an existing file is registered as
/// an input, so no output may overwrite it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Spec(pub String);

/// Parses and registers a [`Spec`].
#[derive(Clone, Copy, Debug, Default)]
pub struct SpecParser;

impl clap::builder::TypedValueParser for SpecParser {
    type Value = Spec;
    fn parse_ref(
        &self,
        _cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> std::result::Result<Spec, clap::Error> {
        let text = value.to_str().ok_or_else(|| {
            clap::Error::raw(
                clap::error::ErrorKind::InvalidUtf8,
                format!("{}: the value is not UTF-8\n", flag_of(arg)),
            )
        })?;
        let path = Path::new(text);
        if !text.is_empty() && path.is_file() {
            record(flag_of(arg), path.to_path_buf(), Kind::Input);
        }
        Ok(Spec(text.to_string()))
    }
}

impl clap::builder::ValueParserFactory for Spec {
    type Parser = SpecParser;
    fn value_parser() -> SpecParser {
        SpecParser
    }
}

impl std::ops::Deref for Spec {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for Spec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

/// `path` made absolute and free of `.` and `..`, with the longest existing prefix
/// resolved through symbolic links: two spellings of one file compare equal.
fn resolve(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut clean = PathBuf::new();
    for c in absolute.components() {
        match c {
            Component::ParentDir => {
                clean.pop();
            }
            Component::CurDir => {}
            other => clean.push(other),
        }
    }
    // Resolve the longest prefix that exists.
    let mut existing = clean.clone();
    let mut rest = Vec::new();
    while !existing.exists() {
        match (existing.file_name().map(|s| s.to_os_string()), existing.parent()) {
            (Some(name), Some(parent)) => {
                rest.push(name);
                existing = parent.to_path_buf();
            }
            _ => break,
        }
    }
    let mut out = std::fs::canonicalize(&existing).unwrap_or(existing);
    for name in rest.into_iter().rev() {
        out.push(name);
    }
    out
}

/// The nearest ancestor of `path` (or `path` itself) that exists.
fn nearest_existing(path: &Path) -> PathBuf {
    let absolute = resolve(path);
    let mut dir = absolute.as_path();
    loop {
        if dir.exists() {
            return dir.to_path_buf();
        }
        match dir.parent() {
            Some(p) => dir = p,
            None => return PathBuf::from("/"),
        }
    }
}

/// Checks every registered path before the command does any work (see the module
/// documentation).
pub fn preflight() -> Result<()> {
    let entries: Vec<(String, PathBuf, Kind)> = register()
        .entries
        .iter()
        .map(|e| (e.flag.clone(), e.path.clone(), e.kind))
        .collect();
    let resolved: Vec<PathBuf> = entries.iter().map(|(_, p, _)| resolve(p)).collect();
    for (i, (flag, path, kind)) in entries.iter().enumerate() {
        if *kind == Kind::Input {
            continue;
        }
        for (j, (other_flag, other, other_kind)) in entries.iter().enumerate() {
            if i == j || resolved[i] != resolved[j] {
                continue;
            }
            if *other_kind == Kind::Input {
                bail!(
                    "{flag} {} is also an input ({other_flag} {}); write the output to another file",
                    path.display(),
                    other.display()
                );
            }
            if j < i {
                bail!(
                    "{flag} {} and {other_flag} {} are the same file; give each output its own path",
                    path.display(),
                    other.display()
                );
            }
        }
        let target = &resolved[i];
        if *kind == Kind::OutFile && is_standard_output(path) {
            STDOUT_TAKEN.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        if *kind == Kind::OutFile && is_stream(path) {
            // Written into at commit (opening a FIFO here would wait for its reader).
            continue;
        }
        match kind {
            Kind::OutFile if target.is_dir() => bail!(
                "{flag} {} is a directory; give a file name (for example {})",
                path.display(),
                path.join("out.csv").display()
            ),
            Kind::OutDir if target.exists() && !target.is_dir() => bail!(
                "{flag} {} is a file, not a directory; give a directory for the results",
                path.display()
            ),
            _ => {}
        }
        let base = nearest_existing(target.parent().unwrap_or(Path::new("/")));
        if !base.is_dir() {
            bail!(
                "{flag} {}: {} is a file, so no directory can be made there",
                path.display(),
                base.display()
            );
        }
        // Writable: create and remove a probe file where the staging file will go.
        let probe = base.join(format!(".slung-probe-{}", std::process::id()));
        std::fs::write(&probe, b"").map_err(|e| {
            anyhow::anyhow!(
                "{flag} {}: cannot write in {}: {e}",
                path.display(),
                base.display()
            )
        })?;
        let _ = std::fs::remove_file(&probe);
    }
    Ok(())
}

/// Set by [`preflight`] when an output is this process's standard output.
static STDOUT_TAKEN: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether an output goes to standard output (`--out /dev/stdout`, or a path that is the
/// same pipe or file): the command's report then goes to stderr, so that the data on
/// stdout is the data alone.
pub fn stdout_taken() -> bool {
    STDOUT_TAKEN.load(std::sync::atomic::Ordering::Relaxed)
}

/// Whether `path` is the very file, pipe or terminal this process's stdout is.
fn is_standard_output(path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(path), std::fs::metadata("/proc/self/fd/1")) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Whether `path` names an existing stream or device (`/dev/null`, `/dev/stdout`, a
/// FIFO): something to write into, never to replace by `rename`.
fn is_stream(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir())
}

/// A fresh staging path for `target`, in the nearest existing directory above it (for a
/// stream, in the temporary directory: its directory, `/dev` say, is not ours to write).
fn staging_for(flag: &str, target: &Path) -> PathBuf {
    let (resolved, base) = if is_stream(target) {
        (target.to_path_buf(), std::env::temp_dir())
    } else {
        let resolved = resolve(target);
        let base = nearest_existing(resolved.parent().unwrap_or(Path::new("/")));
        (resolved, base)
    };
    let mut reg = register();
    reg.counter += 1;
    let name = format!(".slung-{}-{}.tmp", std::process::id(), reg.counter);
    let staging = base.join(name);
    reg.staged.push(Staged {
        flag: flag.to_string(),
        staging: staging.clone(),
        target: resolved,
    });
    staging
}

impl OutFile {
    /// Writes the file's whole contents through `fill` into a staging file; the target
    /// is replaced by [`commit`] when the command succeeds.
    pub fn write(&self, fill: impl FnOnce(&mut dyn std::io::Write) -> Result<()>) -> Result<()> {
        let staging = staging_for(&self.flag, &self.path);
        let file = std::fs::File::create(&staging)
            .with_context(|| format!("{} {}: cannot write", self.flag, self.path.display()))?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w).with_context(|| format!("writing {}", self.path.display()))?;
        use std::io::Write;
        w.flush()
            .with_context(|| format!("writing {}", self.path.display()))?;
        Ok(())
    }

    /// Writes `text` as the file's contents (see [`OutFile::write`]).
    pub fn write_str(&self, text: &str) -> Result<()> {
        self.write(|w| Ok(w.write_all(text.as_bytes())?))
    }
}

impl OutDir {
    /// A staging directory to write the results into; [`commit`] moves every file in it
    /// into the target directory (replacing files of the same name).
    pub fn stage(&self) -> Result<PathBuf> {
        let staging = staging_for(&self.flag, &self.path);
        std::fs::create_dir(&staging)
            .with_context(|| format!("{} {}: cannot write", self.flag, self.path.display()))?;
        Ok(staging)
    }

    /// Where a path under the staging directory will be after [`commit`].
    pub fn shown(&self, staged: &Path) -> PathBuf {
        let reg = register();
        for s in &reg.staged {
            if let Ok(rest) = staged.strip_prefix(&s.staging) {
                return self.path.join(rest);
            }
        }
        staged.to_path_buf()
    }
}

/// Writes `bytes` to `path`, a file inside a staging directory from [`OutDir::stage`].
pub fn write_in_stage(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// Every file a staged output will write, with where it goes: the staging file itself,
/// or each file under a staging directory.
fn destinations(staging: &Path, target: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    if !staging.is_dir() {
        out.push(target.to_path_buf());
        return Ok(());
    }
    let entries = std::fs::read_dir(staging).with_context(|| format!("cannot read {}", staging.display()))?;
    for entry in entries {
        let entry = entry?;
        destinations(&entry.path(), &target.join(entry.file_name()), out)?;
    }
    Ok(())
}

/// Refuses a staged output that would replace an input of the run: every file it will
/// write against every input, so a directory output cannot overwrite an input inside it.
fn check_destinations(staged: &[Staged]) -> Result<()> {
    let inputs: Vec<(String, PathBuf, PathBuf)> = register()
        .entries
        .iter()
        .filter(|e| e.kind == Kind::Input)
        .map(|e| (e.flag.clone(), e.path.clone(), resolve(&e.path)))
        .collect();
    for s in staged {
        let mut files = Vec::new();
        destinations(&s.staging, &s.target, &mut files)?;
        for file in files {
            let file = resolve(&file);
            if let Some((flag, path, _)) = inputs.iter().find(|(_, _, r)| *r == file) {
                bail!(
                    "{} {} would replace the input {flag} {} with its {}; nothing was written: \
                     write the output elsewhere or move the input out of it",
                    s.flag,
                    s.target.display(),
                    path.display(),
                    file.file_name()
                        .map_or(String::new(), |n| n.to_string_lossy().into_owned())
                );
            }
        }
    }
    Ok(())
}

/// Moves every staged output into place (see the module documentation), after checking
/// that none of them replaces an input; nothing moves when one would.
pub fn commit() -> Result<()> {
    let staged = std::mem::take(&mut register().staged);
    if let Err(e) = check_destinations(&staged) {
        register().staged = staged;
        return Err(e);
    }
    for s in &staged {
        if let Some(parent) = s.target.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
        }
        if s.staging.is_dir() {
            move_tree(&s.staging, &s.target)?;
            let _ = std::fs::remove_dir_all(&s.staging);
        } else {
            place(&s.staging, &s.target)?;
        }
    }
    Ok(())
}

/// Renames `from` to `to`; across file systems, copies to a temporary file beside `to`
/// and renames that (so `to` is still replaced in one step). A stream or device `to`
/// (`--out /dev/stdout`) is written into instead: renaming over it would replace the
/// device node itself.
fn place(from: &Path, to: &Path) -> Result<()> {
    if is_stream(to) {
        let copied = std::fs::File::open(from).and_then(|mut src| {
            let mut dst = std::fs::OpenOptions::new().write(true).open(to)?;
            std::io::copy(&mut src, &mut dst)
        });
        let _ = std::fs::remove_file(from);
        copied.with_context(|| format!("cannot write the result into {}", to.display()))?;
        return Ok(());
    }
    if std::fs::rename(from, to).is_ok() {
        return Ok(());
    }
    let dir = to.parent().unwrap_or(Path::new("."));
    let temp = dir.join(format!(
        ".slung-{}-{}.tmp",
        std::process::id(),
        to.file_name()
            .map_or("out".into(), |n| n.to_string_lossy().into_owned())
    ));
    std::fs::copy(from, &temp)
        .and_then(|_| std::fs::rename(&temp, to))
        .map_err(|e| {
            let _ = std::fs::remove_file(&temp);
            anyhow::anyhow!("cannot move the result into {}: {e}", to.display())
        })?;
    let _ = std::fs::remove_file(from);
    Ok(())
}

/// Moves the files of `from` into `to` (created if missing), file by file.
fn move_tree(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("cannot create {}", to.display()))?;
    let entries = std::fs::read_dir(from).with_context(|| format!("cannot read {}", from.display()))?;
    for entry in entries {
        let entry = entry?;
        let dest = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            move_tree(&entry.path(), &dest)?;
        } else {
            place(&entry.path(), &dest)?;
        }
    }
    Ok(())
}

/// Removes every staging path: nothing of a failed run is left behind.
pub fn discard() {
    let staged = std::mem::take(&mut register().staged);
    for s in staged {
        if s.staging.is_dir() {
            let _ = std::fs::remove_dir_all(&s.staging);
        } else {
            let _ = std::fs::remove_file(&s.staging);
        }
    }
}

/// On SIGINT, SIGTERM or SIGHUP: [`discard`], then exit with status 130.
pub fn discard_on_signal() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    if let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) {
        std::thread::spawn(move || {
            if signals.forever().next().is_some() {
                discard();
                eprintln!("\ninterrupted: nothing was written");
                std::process::exit(130);
            }
        });
    }
}

/// Reads a text input of at most `max_bytes` (see `slung::limits::read_text`).
pub fn read_text(flag: &str, path: &Path, max_bytes: u64) -> Result<String> {
    slung::limits::read_text(path, max_bytes)
        .map_err(|e| anyhow::anyhow!("{flag} {}: cannot read: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The register is one per process; the tests that stage files take turns.
    static SERIAL: Mutex<()> = Mutex::new(());

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("slung-paths-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn out_file(path: &Path) -> OutFile {
        OutFile {
            path: path.to_path_buf(),
            flag: "--out".into(),
        }
    }

    #[test]
    fn a_write_cut_short_leaves_the_old_file_and_no_staging_file() {
        let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let d = scratch("cut");
        let target = d.join("run.csv");
        std::fs::write(&target, "old\n").unwrap();
        let out = out_file(&target);
        // The writer fails halfway, as a full disk or a killed producer would leave it.
        let r = out.write(|w| {
            w.write_all(b"t,x\n0,")?;
            anyhow::bail!("disk full")
        });
        assert!(r.is_err());
        discard();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "old\n");
        let left: Vec<_> = std::fs::read_dir(&d).unwrap().collect();
        assert_eq!(left.len(), 1, "only the target is left");
        // A whole write replaces it on commit, and only then.
        out.write_str("t,x\n0,1\n").unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "old\n");
        commit().unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "t,x\n0,1\n");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
    }

    #[test]
    fn a_staged_directory_lands_in_missing_parents_on_commit() {
        let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let d = scratch("dir");
        let target = d.join("a").join("report");
        let out = OutDir {
            path: target.clone(),
            flag: "--out".into(),
        };
        let stage = out.stage().unwrap();
        std::fs::create_dir_all(stage.join("01-run")).unwrap();
        write_in_stage(&stage.join("index.html"), b"<html>").unwrap();
        write_in_stage(&stage.join("01-run").join("replay.html"), b"<html>").unwrap();
        assert_eq!(out.shown(&stage.join("index.html")), target.join("index.html"));
        assert!(!d.join("a").exists(), "nothing is made before the commit");
        commit().unwrap();
        assert!(target.join("01-run").join("replay.html").is_file());
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            1,
            "no staging directory left"
        );
    }

    #[test]
    fn two_spellings_of_one_file_resolve_alike() {
        let dir = std::env::temp_dir();
        let a = resolve(&dir.join("x").join("..").join("same.csv"));
        let b = resolve(&dir.join(".").join("same.csv"));
        assert_eq!(a, b);
        assert!(a.is_absolute());
    }
}
