//! MODEL.md's interchange files: the state/equilibrium JSON and the trajectory CSV
//! (writing lives on [`crate::sim::Trace::write_csv`]; reading, by column name, here).

use crate::dynamics::Layout;
use serde::{Deserialize, Serialize};

/// `{"state": [...], "input": [...]}`; either may be absent, unknown fields are ignored.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StateFile {
    /// State, `13 n + 6` (point load) or `13 n + 13` (rigid load).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<Vec<f64>>,
    /// Rotor thrusts, `4 n`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<Vec<f64>>,
}

/// Why an interchange file was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FormatError {
    /// Not JSON, or not of the expected shape.
    #[error("JSON error at line {line}, column {column}: {message}")]
    Json {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A required field is missing.
    #[error(
        "field `{field}` is missing; MODEL.md's format is {{\"state\": [13n+6 numbers, 13n+13 for a rigid load], \"input\": [4n numbers]}}"
    )]
    Missing {
        /// The field.
        field: &'static str,
    },
    /// A vector of the wrong length.
    #[error("field `{field}` has {got} numbers, but a team of {n} needs {expected}")]
    Length {
        /// The field.
        field: &'static str,
        /// Team size.
        n: usize,
        /// Length expected.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// TOML that does not parse, or a key this format does not have.
    #[error("TOML error at line {line}, column {column}: {message}")]
    Toml {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A CSV line that does not parse.
    #[error("CSV line {line}: {message}")]
    Csv {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

impl StateFile {
    /// Parses the JSON text.
    pub fn parse(text: &str) -> Result<Self, FormatError> {
        serde_json::from_str(text).map_err(|e| FormatError::Json {
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })
    }

    /// The state, checked against the layout.
    pub fn state_for(&self, layout: Layout) -> Result<&[f64], FormatError> {
        let s = self
            .state
            .as_deref()
            .ok_or(FormatError::Missing { field: "state" })?;
        check_len("state", s, layout.n(), layout.state_len())?;
        Ok(s)
    }

    /// The input, checked against the layout.
    pub fn input_for(&self, layout: Layout) -> Result<&[f64], FormatError> {
        let u = self
            .input
            .as_deref()
            .ok_or(FormatError::Missing { field: "input" })?;
        check_len("input", u, layout.n(), layout.input_len())?;
        Ok(u)
    }
}

fn check_len(field: &'static str, v: &[f64], n: usize, expected: usize) -> Result<(), FormatError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(FormatError::Length {
            field,
            n,
            expected,
            got: v.len(),
        })
    }
}

/// MODEL.md's waypoint file: `[[waypoint]]` tables with `t`, `load`, and optionally `yaw`
/// (one per quadrotor) and `tensions` (`F_1 .. F_{n-1}`, N, world frame).
///
/// ```
/// let w = slung::io::WaypointFile::parse("[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n").unwrap();
/// assert_eq!(w.waypoint[0].load, [0.0; 3]);
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointFile {
    /// The waypoints, in time order.
    pub waypoint: Vec<WaypointSpec>,
}

/// One waypoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointSpec {
    /// Time (s).
    pub t: f64,
    /// Load position (m).
    #[serde(deserialize_with = "crate::model::three")]
    pub load: [f64; 3],
    /// Yaw of every quadrotor (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw: Option<Vec<f64>>,
    /// Tension vectors `F_1 .. F_{n-1}` (N).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::model::threes"
    )]
    pub tensions: Option<Vec<[f64; 3]>>,
    /// A rigid load's attitude as Z-Y-X angles `[roll, pitch, yaw]` (rad); absent: level,
    /// yaw 0.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::model::three_opt"
    )]
    pub load_attitude: Option<[f64; 3]>,
    /// A rigid load's cable forces `f_0 .. f_{n-1}` in its body frame (N), for the
    /// internal-force waypoint mode: only their internal part `N^T f` is used, the rest
    /// is what the motion needs.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::model::threes"
    )]
    pub cable_forces: Option<Vec<[f64; 3]>>,
}

impl WaypointFile {
    /// Parses waypoint TOML; syntax errors and unknown keys name the line and column.
    pub fn parse(text: &str) -> Result<Self, FormatError> {
        toml::from_str(text).map_err(|e| {
            let (line, column) = e
                .span()
                .map(|s| crate::model::line_column(text, s.start))
                .unwrap_or((1, 1));
            FormatError::Toml {
                line,
                column,
                message: e.message().to_string(),
            }
        })
    }
}

/// MODEL.md's trajectory CSV header: `t`, the state, the inputs, then `cable{i}.tension`.
pub fn trajectory_header(layout: Layout) -> Vec<String> {
    let mut h = vec!["t".to_string()];
    h.extend(layout.state_names());
    h.extend(layout.input_names());
    h.extend((0..layout.n()).map(|i| format!("cable{i}.tension")));
    h
}

/// A numeric CSV table with a header row, read by column name.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Column names.
    pub names: Vec<String>,
    /// Rows of numbers.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Parses comma-separated text with a header row.
    pub fn parse_csv(text: &str) -> Result<Self, FormatError> {
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or(FormatError::Csv {
            line: 1,
            message: "empty file: expected a header row".into(),
        })?;
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        let mut rows = Vec::new();
        for (i, line) in lines {
            let row: Result<Vec<f64>, _> = line.split(',').map(|s| s.trim().parse::<f64>()).collect();
            let row = row.map_err(|e| FormatError::Csv {
                line: i + 1,
                message: format!("not a number ({e})"),
            })?;
            if row.len() != names.len() {
                return Err(FormatError::Csv {
                    line: i + 1,
                    message: format!("{} fields, but the header has {}", row.len(), names.len()),
                });
            }
            rows.push(row);
        }
        Ok(Self { names, rows })
    }

    /// Index of a column.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The values of a column.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let j = self.index(name)?;
        Some(self.rows.iter().map(|r| r[j]).collect())
    }
}

/// Writes `bytes` to `path` whole or not at all: into a temporary file beside it, renamed
/// over `path` once complete (removed if anything fails). A stream or device `path`
/// (`/dev/stdout`, `/dev/null`, a FIFO) is written into instead: renaming over it would
/// replace the device node itself.
pub fn write_whole(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        return std::fs::OpenOptions::new()
            .write(true)
            .open(path)?
            .write_all(bytes);
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map_or("out".into(), |n| n.to_string_lossy().into_owned());
    let temp = dir.join(format!(".slung-{}-{name}.tmp", std::process::id()));
    let written = std::fs::File::create(&temp)
        .and_then(|mut f| f.write_all(bytes).and_then(|_| f.sync_all()))
        .and_then(|_| std::fs::rename(&temp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::write_whole;

    #[test]
    fn a_whole_write_replaces_a_file_and_writes_into_a_device() {
        let dir = std::env::temp_dir().join(format!("slung-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("out.csv");
        std::fs::write(&p, "old").unwrap();
        write_whole(&p, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        // Nothing is left beside it.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        // A directory that does not exist: an error, and no file.
        assert!(write_whole(&dir.join("missing/out.csv"), b"x").is_err());
        // /dev/null stays a device.
        write_whole(std::path::Path::new("/dev/null"), b"x").unwrap();
        assert!(!std::fs::metadata("/dev/null").unwrap().is_file());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
