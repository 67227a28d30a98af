//! The limits every run is checked against before it starts, so that no input can
//! exhaust memory or run without bound, and the magnitudes beyond which a state is not
//! physical (a start is refused; a run that gets there has diverged).
//!
//! Every size a user controls (samples, knots, waypoints, horizon, team size, runs,
//! levels) is turned into the work or memory it implies and compared with one of these
//! before any allocation. The figures are chosen for a machine with a few GB of memory;
//! the message of a refused size names the setting, what it implies and the limit.
//!
//! ```
//! use slung::limits::{count, check};
//! let samples = count(1.0, 1e-20);               // 1e20 + 1, computed without overflow
//! let err = check("sample_dt 1e-20 s over 1 s", samples, 1e7, "samples").unwrap_err();
//! assert_eq!(err.to_string(), "sample_dt 1e-20 s over 1 s gives 1e20 samples; the limit is 10000000");
//! assert_eq!(check("a 10 s run at 0.01 s", count(10.0, 0.01), 1e7, "samples").unwrap(), 1001);
//! ```

use crate::numfmt::Num;

/// Most `f64` values one result may hold: a trace, a sampled plan, stored gains
/// (5e7 values, 400 MB).
pub const MAX_VALUES: f64 = 5e7;
/// Most samples of anything sampled: rows of a trace or plan, margin samples of a plan,
/// spline checks of a collocation result (1e7).
pub const MAX_SAMPLES: f64 = 1e7;
/// Most integration steps of one run, whichever integrator (1e8).
pub const MAX_STEPS: f64 = 1e8;
/// Most knots of a stored or propagated Riccati solution (1e6: 10,000 s at 0.01 s).
pub const MAX_KNOTS: f64 = 1e6;
/// Most quadrotors in a team (64). Some algorithms have lower limits of their own
/// (the equilibrium program, direct collocation): see their documentation.
pub const MAX_TEAM: usize = 64;
/// Most bytes read from a scenario, state, equilibrium or waypoint file (16 MiB).
pub const MAX_TEXT_BYTES: u64 = 16 << 20;
/// Most bytes read from a CSV table (512 MiB).
pub const MAX_TABLE_BYTES: u64 = 512 << 20;
/// Largest coordinate of any position in a state (m).
pub const MAX_POSITION: f64 = 1e6;
/// Largest speed of any body (m/s).
pub const MAX_SPEED: f64 = 1e3;
/// Largest body rate (rad/s).
pub const MAX_RATE: f64 = 1e4;

/// A size beyond its limit.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{what} gives {} {unit}; the limit is {}", Num(*size), Num(*limit))]
pub struct TooLarge {
    /// What was asked for, with the values that imply the size.
    pub what: String,
    /// The size implied.
    pub size: f64,
    /// The limit.
    pub limit: f64,
    /// What is counted (`samples`, `values`, `steps`).
    pub unit: &'static str,
}

/// The number of samples `start, start + dt, ..., end` of a span (both ends), as an
/// `f64` so that no span and step can overflow it; infinite or NaN for a bad step.
pub fn count(span: f64, dt: f64) -> f64 {
    (span / dt - 1e-9).ceil().max(0.0) + 1.0
}

/// `size` as a `usize` when it is at most `limit`, else [`TooLarge`]. NaN is too large.
pub fn check(what: impl Into<String>, size: f64, limit: f64, unit: &'static str) -> Result<usize, TooLarge> {
    if size <= limit {
        Ok(size as usize)
    } else {
        Err(TooLarge {
            what: what.into(),
            size,
            limit,
            unit,
        })
    }
}

/// How long a read from a pipe or FIFO waits for its next bytes before it gives up.
pub const PIPE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

/// Reads a text file of at most `max_bytes` bytes (UTF-8, a leading byte-order mark
/// dropped). A longer file, or an endless one (`/dev/zero`), stops at the limit with an
/// error of kind `InvalidData` that says so; so does text that is not UTF-8. A pipe or
/// FIFO is opened without blocking and read until its writer closes it after writing,
/// failing with `TimedOut` when no byte arrives for [`PIPE_TIMEOUT`] (a FIFO nobody
/// writes into): no input can hang a run.
pub fn read_text(path: &std::path::Path, max_bytes: u64) -> std::io::Result<String> {
    use std::io::Read;
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let fifo = std::fs::metadata(path).is_ok_and(|m| m.file_type().is_fifo());
    // O_NONBLOCK (Linux): open returns at once, reads say WouldBlock until data comes.
    const NONBLOCK: i32 = 0o4000;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(if fifo { NONBLOCK } else { 0 })
        .open(path)?;
    if file.metadata()?.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "it is a directory, not a file",
        ));
    }
    let mut bytes = Vec::new();
    if fifo {
        let mut chunk = [0u8; 8192];
        let mut idle = std::time::Instant::now();
        let mut file = file;
        while bytes.len() as u64 <= max_bytes {
            match file.read(&mut chunk) {
                // End of data once some came; before that, no writer has come yet.
                Ok(0) if !bytes.is_empty() => break,
                Ok(0) => {
                    if idle.elapsed() > PIPE_TIMEOUT {
                        return Err(std::io::Error::new(
                            std::io::ErrorKind::TimedOut,
                            format!(
                                "nothing came through the pipe for {} s (no program writes into it); write the input into it, or give a file",
                                PIPE_TIMEOUT.as_secs()
                            ),
                        ));
                    }
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                Ok(k) => {
                    bytes.extend_from_slice(&chunk[..k]);
                    idle = std::time::Instant::now();
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if idle.elapsed() > PIPE_TIMEOUT {
                        return Err(std::io::Error::new(
                            std::io::ErrorKind::TimedOut,
                            format!(
                                "no data arrived for {} s from the pipe; write the input into it, or give a file",
                                PIPE_TIMEOUT.as_secs()
                            ),
                        ));
                    }
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    } else {
        file.take(max_bytes + 1).read_to_end(&mut bytes)?;
    }
    if bytes.len() as u64 > max_bytes {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "it is larger than {} bytes, the limit for this kind of file",
                max_bytes
            ),
        ));
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("it is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })?;
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => text,
    })
}

static INTERRUPT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Asks every long computation in this process to stop at its next check: the
/// interior-point iterations, the equilibrium program's restarts, a sweep's runs and
/// every simulation's samples. A binding calls it on Ctrl-C (the CLI never does: a
/// signal ends the process there); each computation then returns its "interrupted" or
/// failed status, never a partial answer as a whole one.
pub fn interrupt() {
    INTERRUPT.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Clears [`interrupt`]'s request (a binding does so before each call).
pub fn clear_interrupt() {
    INTERRUPT.store(false, std::sync::atomic::Ordering::Relaxed);
}

/// Whether [`interrupt`] was called since the last [`clear_interrupt`].
pub fn interrupted() -> bool {
    INTERRUPT.load(std::sync::atomic::Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_include_both_ends_and_never_overflow() {
        assert_eq!(count(1.0, 0.01), 101.0);
        assert_eq!(count(0.0, 0.01), 1.0);
        assert_eq!(count(1.0, 0.3), 5.0);
        assert!(count(1e300, 1e-300).is_infinite());
        assert!(check("x", count(1.0, 0.0), 10.0, "samples").is_err());
        assert!(check("x", f64::NAN, 10.0, "samples").is_err());
        assert_eq!(check("x", 10.0, 10.0, "samples"), Ok(10));
    }

    #[test]
    fn reads_stop_at_the_limit() {
        let e = read_text(std::path::Path::new("/dev/zero"), 1000).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("larger than 1000 bytes"), "{e}");
        let dir = std::env::temp_dir().join(format!("slung-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bom.csv");
        std::fs::write(&p, "\u{feff}t,x\n0,1\n").unwrap();
        assert_eq!(read_text(&p, 100).unwrap(), "t,x\n0,1\n");
        std::fs::write(&p, [0xff, 0xfe, 0x00]).unwrap();
        assert!(read_text(&p, 100).unwrap_err().to_string().contains("not UTF-8"));
        assert!(
            read_text(&dir, 100)
                .unwrap_err()
                .to_string()
                .contains("directory")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
