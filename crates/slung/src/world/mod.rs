//! The world the team flies in (MODEL.md "Obstacles, clearance and tasks"): the
//! environment file (boxes turned by yaw, vertical cylinders, spheres, a workspace box),
//! exact clearances of the team's collision shapes with their gradients
//! ([`clearance`]), and task files ([`task`]).
//!
//! ```
//! let env = slung::world::Environment::parse(
//!     "[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 0.0, 0.0]\nradius = 0.05\nheight = 3.0\n",
//! )
//! .unwrap();
//! assert_eq!(env.obstacles().len(), 1);
//! ```

pub mod check;
pub mod clearance;
pub mod distance;
pub mod task;

pub use check::{
    CLEARANCE_COLUMN, Contact, RunCheck, Tightest, check_run, check_samples, first_contacts, margin_line,
};
pub use clearance::{Body, Clearance, Other, clearances, least_clearance, near_obstacles};
pub use distance::Solid;
pub use task::{Task, TaskError, parse_via, rest_formation};

use crate::limits::MAX_TEXT_BYTES;
use crate::numfmt::Num;
use serde::Deserialize;
use std::path::Path;

/// Obstacles in one environment at most (each is checked against every body).
pub const MAX_OBSTACLES: usize = 100_000;
/// Largest coordinate or size of an obstacle or the bounds (m).
pub const MAX_EXTENT: f64 = 1e6;

/// Why an environment (or a task) was refused.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The TOML text does not parse, or has a key the format does not know.
    #[error("{what} syntax error at line {line}, column {column}: {message}")]
    Syntax {
        /// `environment` or `task`.
        what: &'static str,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A field breaks a rule.
    #[error("invalid {what} field `{field}`: {reason}")]
    Invalid {
        /// `environment` or `task`.
        what: &'static str,
        /// The field (`obstacle[3].size[0]`).
        field: String,
        /// The rule it breaks and how to fix it.
        reason: String,
    },
    /// A file could not be read.
    #[error("cannot read {what} file {path}: {source}")]
    Io {
        /// `environment` or `task`.
        what: &'static str,
        /// The path given.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
}

pub(crate) fn syntax(what: &'static str, text: &str, e: toml::de::Error) -> WorldError {
    let (line, column) = e
        .span()
        .map(|s| {
            let before = &text[..s.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            (line, column)
        })
        .unwrap_or((1, 1));
    WorldError::Syntax {
        what,
        line,
        column,
        message: e.message().trim().to_string(),
    }
}

pub(crate) fn read(what: &'static str, path: &Path) -> Result<String, WorldError> {
    crate::limits::read_text(path, MAX_TEXT_BYTES).map_err(|source| WorldError::Io {
        what,
        path: path.display().to_string(),
        source,
    })
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> WorldError {
    WorldError::Invalid {
        what: "environment",
        field: field.into(),
        reason: reason.into(),
    }
}

/// One obstacle as the file gives it.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Obstacle {
    /// A box: centre, full side lengths, turned by `yaw` (rad) about z.
    Box {
        /// m.
        #[serde(deserialize_with = "crate::model::three")]
        center: [f64; 3],
        /// Full side lengths (m).
        #[serde(deserialize_with = "crate::model::three")]
        size: [f64; 3],
        /// rad, default 0.
        #[serde(default)]
        yaw: f64,
    },
    /// A vertical cylinder from `center.z - height/2` to `center.z + height/2`.
    Cylinder {
        /// m.
        #[serde(deserialize_with = "crate::model::three")]
        center: [f64; 3],
        /// m.
        radius: f64,
        /// Full height (m).
        height: f64,
    },
    /// A sphere.
    Sphere {
        /// m.
        #[serde(deserialize_with = "crate::model::three")]
        center: [f64; 3],
        /// m.
        radius: f64,
    },
}

impl Obstacle {
    /// The solid whose signed distance the clearances take.
    pub fn solid(&self) -> Solid {
        match *self {
            Obstacle::Box { center, size, yaw } => Solid::cuboid(center, size, yaw),
            Obstacle::Cylinder {
                center,
                radius,
                height,
            } => Solid::cylinder(center, radius, height),
            Obstacle::Sphere { center, radius } => Solid::sphere(center, radius),
        }
    }

    /// `box`, `cylinder` or `sphere`.
    pub fn kind(&self) -> &'static str {
        match self {
            Obstacle::Box { .. } => "box",
            Obstacle::Cylinder { .. } => "cylinder",
            Obstacle::Sphere { .. } => "sphere",
        }
    }

    fn check(&self, k: usize) -> Result<(), WorldError> {
        let at = format!("obstacle[{k}]");
        let coordinate = |name: &str, v: &[f64]| -> Result<(), WorldError> {
            for (j, x) in v.iter().enumerate() {
                if !(x.is_finite() && x.abs() <= MAX_EXTENT) {
                    return Err(invalid(
                        format!("{at}.{name}[{j}]"),
                        format!(
                            "is {}; give a finite coordinate of at most {} m",
                            Num(*x),
                            Num(MAX_EXTENT)
                        ),
                    ));
                }
            }
            Ok(())
        };
        let positive = |name: String, x: f64| -> Result<(), WorldError> {
            if !(x.is_finite() && x > 0.0 && x <= MAX_EXTENT) {
                return Err(invalid(
                    name,
                    format!(
                        "is {}; give a positive size of at most {} m",
                        Num(x),
                        Num(MAX_EXTENT)
                    ),
                ));
            }
            Ok(())
        };
        match self {
            Obstacle::Box { center, size, yaw } => {
                coordinate("center", center)?;
                for (j, s) in size.iter().enumerate() {
                    positive(format!("{at}.size[{j}]"), *s)?;
                }
                if !(yaw.is_finite() && yaw.abs() <= 1e3) {
                    return Err(invalid(
                        format!("{at}.yaw"),
                        format!("is {}; give the box's turn about z in radians", Num(*yaw)),
                    ));
                }
            }
            Obstacle::Cylinder {
                center,
                radius,
                height,
            } => {
                coordinate("center", center)?;
                positive(format!("{at}.radius"), *radius)?;
                positive(format!("{at}.height"), *height)?;
            }
            Obstacle::Sphere { center, radius } => {
                coordinate("center", center)?;
                positive(format!("{at}.radius"), *radius)?;
            }
        }
        Ok(())
    }
}

/// The workspace box every body stays inside.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Lower corner (m).
    #[serde(deserialize_with = "crate::model::three")]
    pub min: [f64; 3],
    /// Upper corner (m).
    #[serde(deserialize_with = "crate::model::three")]
    pub max: [f64; 3],
}

impl Bounds {
    /// Whether `p` lies inside (faces included).
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvironmentFile {
    #[serde(default)]
    bounds: Option<Bounds>,
    #[serde(default, rename = "obstacle")]
    obstacles: Vec<Obstacle>,
}

/// A checked environment: its obstacles (numbered in file order from 0), their solids,
/// and the optional bounds.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Environment {
    bounds: Option<Bounds>,
    obstacles: Vec<Obstacle>,
    solids: Vec<Solid>,
}

impl Environment {
    /// Reads and checks an environment's TOML text.
    pub fn parse(text: &str) -> Result<Self, WorldError> {
        let file: EnvironmentFile = toml::from_str(text).map_err(|e| syntax("environment", text, e))?;
        Self::new(file.obstacles, file.bounds)
    }

    /// Reads and checks an environment file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, WorldError> {
        Self::parse(&read("environment", path.as_ref())?)
    }

    /// An environment from obstacles and bounds, checked as a file's are.
    pub fn new(obstacles: Vec<Obstacle>, bounds: Option<Bounds>) -> Result<Self, WorldError> {
        if obstacles.len() > MAX_OBSTACLES {
            return Err(invalid(
                "obstacle",
                format!(
                    "has {} entries; at most {MAX_OBSTACLES} are supported",
                    obstacles.len()
                ),
            ));
        }
        for (k, o) in obstacles.iter().enumerate() {
            o.check(k)?;
        }
        if let Some(b) = &bounds {
            for k in 0..3 {
                for (name, v) in [("min", b.min[k]), ("max", b.max[k])] {
                    if !(v.is_finite() && v.abs() <= MAX_EXTENT) {
                        return Err(invalid(
                            format!("bounds.{name}[{k}]"),
                            format!(
                                "is {}; give a finite coordinate of at most {} m",
                                Num(v),
                                Num(MAX_EXTENT)
                            ),
                        ));
                    }
                }
                if !(b.min[k] < b.max[k]) {
                    return Err(invalid(
                        format!("bounds.max[{k}]"),
                        format!(
                            "is {} m, not above bounds.min[{k}] = {} m; the workspace box needs min < max on every axis",
                            Num(b.max[k]),
                            Num(b.min[k])
                        ),
                    ));
                }
            }
        }
        let solids: Vec<Solid> = obstacles.iter().map(Obstacle::solid).collect();
        Ok(Self {
            bounds,
            obstacles,
            solids,
        })
    }

    /// The obstacles, in file order.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Their solids, in the same order.
    pub fn solids(&self) -> &[Solid] {
        &self.solids
    }

    /// The workspace box, if any.
    pub fn bounds(&self) -> Option<&Bounds> {
        self.bounds.as_ref()
    }

    /// Whether there is nothing to check against.
    pub fn is_empty(&self) -> bool {
        self.obstacles.is_empty() && self.bounds.is_none()
    }
}

/// Obstacles an optimiser keeps clear of (the NMPC at each predicted node from 1 on,
/// the collocation at every knot and midpoint): every body's clearance to every
/// obstacle and the bounds kept at or above `margin`; the NMPC adds a row where it is
/// below `margin + reach` at the node.
#[derive(Clone, Debug, PartialEq)]
pub struct ClearanceRows {
    /// The environment.
    pub environment: std::sync::Arc<Environment>,
    /// The least clearance kept (m).
    pub margin: f64,
    /// How far beyond the margin a pair gets a row (m). Default in
    /// [`ClearanceRows::new`]: 0.3.
    pub reach: f64,
}

impl ClearanceRows {
    /// Rows for `environment` at `margin`, for pairs within 0.3 m of it.
    pub fn new(environment: std::sync::Arc<Environment>, margin: f64) -> Self {
        Self {
            environment,
            margin,
            reach: 0.3,
        }
    }
}
