//! The configurations the global stage searches: the load's position and a formation
//! that can turn and narrow, each a rest state of the team.
//!
//! A point load's formation is the start's, stretched by `(a, b)` along two horizontal
//! axes at the angle `phi` from the start's x axis and then turned by a heading `psi`
//! about the vertical through the load: quadrotor `i` hangs at `p + (R(psi) R(phi)
//! diag(a, b) R(-phi) c_i, z_i)`, with `c_i` its horizontal offset at the start and `z_i`
//! the height that keeps its cable at its start length. `a = b = 1, psi = 0` is the start
//! formation (whatever `phi`); `b -> 0` lines the team up along the stretch's first axis
//! (the way a team passes a window), and `phi` picks that axis so that no two quadrotors
//! land on one another (a square's diagonal would put two on each point). A rigid load's formation stays
//! fixed to the box (its cables hold its moments only in that shape): the heading turns
//! the box and its team together, `(a, b)` stay 1.

use crate::equilibrium::Equilibrium;
use crate::math::{quat_mul, quat_to_matrix};
use crate::model::Team;
use crate::world::{Environment, least_clearance, rest_formation};

/// A configuration: the load's position (m), the formation's heading (rad) and its
/// stretch along its own two horizontal axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Configuration {
    /// The load's position (its centre of mass) (m).
    pub load: [f64; 3],
    /// The formation's turn about the vertical, from the start's (rad).
    pub heading: f64,
    /// The stretch of the start's horizontal offsets along the stretch's two axes (1: as
    /// at the start; always 1 for a rigid load).
    pub stretch: [f64; 2],
    /// The angle of the stretch's first axis from the start's x axis (rad).
    pub skew: f64,
}

impl Configuration {
    /// The start formation at `load`.
    pub fn at(load: [f64; 3]) -> Self {
        Self {
            load,
            heading: 0.0,
            stretch: [1.0, 1.0],
            skew: 0.0,
        }
    }

    /// The configuration a fraction `s` of the way to `other` (componentwise).
    pub fn lerp(&self, other: &Self, s: f64) -> Self {
        let l = |a: f64, b: f64| a + s * (b - a);
        Self {
            load: std::array::from_fn(|k| l(self.load[k], other.load[k])),
            heading: l(self.heading, other.heading),
            stretch: [
                l(self.stretch[0], other.stretch[0]),
                l(self.stretch[1], other.stretch[1]),
            ],
            skew: l(self.skew, other.skew),
        }
    }
}

/// The start formation's geometry, from which every configuration's quadrotor positions
/// follow.
#[derive(Clone, Debug)]
pub struct Formation {
    team: Team,
    /// Each quadrotor's offset from its attachment point at the start, in the load's
    /// frame for a rigid load (m).
    offsets: Vec<[f64; 3]>,
    /// A rigid load's attitude at the start.
    attitude: Option<[f64; 4]>,
    /// The largest stretch along x and along y that keeps every cable within
    /// [`MAX_CABLE_ANGLE`] of the vertical.
    max_stretch: [f64; 2],
    /// Metric weights: the largest horizontal offset (rotation), and along x and y.
    reach: [f64; 3],
}

/// The steepest a cable may lean from the vertical in a searched formation (rad): 60
/// degrees, where its tension is twice its share of the load's weight.
pub const MAX_CABLE_ANGLE: f64 = std::f64::consts::FRAC_PI_3;

impl Formation {
    /// The formation of `start` (a rest state of `team`).
    pub fn new(team: &Team, start: &Equilibrium) -> Self {
        let lay = team.layout();
        let p: [f64; 3] = std::array::from_fn(|k| start.state[lay.load_position().start + k]);
        let attitude = lay.load_quaternion().map(|r| {
            let q = &start.state[r];
            [q[0], q[1], q[2], q[3]]
        });
        let rot = attitude.map(quat_to_matrix::<f64>);
        let offsets: Vec<[f64; 3]> = (0..team.n())
            .map(|i| {
                let x: [f64; 3] = std::array::from_fn(|k| start.state[lay.quad_position(i).start + k]);
                match (team.rigid_body(), &rot) {
                    (Some(body), Some(r)) => {
                        // Into the load's frame: R^T (x - p) - r_i.
                        let d = crate::math::sub(x, p);
                        std::array::from_fn(|k| {
                            (0..3).map(|j| r[j][k] * d[j]).sum::<f64>() - body.attachments[i][k]
                        })
                    }
                    _ => crate::math::sub(x, p),
                }
            })
            .collect();
        let reach_x = offsets.iter().map(|o| o[0].abs()).fold(0.0, f64::max);
        let reach_y = offsets.iter().map(|o| o[1].abs()).fold(0.0, f64::max);
        let reach_r = match team.rigid_body() {
            // A rigid load turns its box and each quadrotor about its centre.
            Some(body) => {
                let half_diagonal = body.size.map_or(0.0, |s| s[0].hypot(s[1]) / 2.0);
                offsets
                    .iter()
                    .zip(&body.attachments)
                    .map(|(o, a)| (o[0] + a[0]).hypot(o[1] + a[1]))
                    .fold(half_diagonal, f64::max)
            }
            None => offsets.iter().map(|o| o[0].hypot(o[1])).fold(0.0, f64::max),
        };
        // A stretch beyond this along an axis leans some cable beyond the limit whatever
        // the axis: every offset is at most its horizontal length along it.
        let limit = offsets
            .iter()
            .filter(|o| o[0].hypot(o[1]) > 1e-9)
            .map(|o| crate::math::norm(*o) * MAX_CABLE_ANGLE.sin() / o[0].hypot(o[1]))
            .fold(f64::INFINITY, f64::min);
        let rigid = team.rigid_body().is_some();
        // Along one axis a line formation may stretch further (its offsets' components
        // along that axis are shorter): up to twice, checked configuration by configuration.
        let max_stretch = if rigid {
            [1.0, 1.0]
        } else {
            let m = (2.0 * limit).clamp(1.0, 10.0);
            [m, m]
        };
        Self {
            team: team.clone(),
            offsets,
            attitude,
            max_stretch,
            reach: [reach_r, reach_x, reach_y],
        }
    }

    /// The team.
    pub fn team(&self) -> &Team {
        &self.team
    }

    /// Whether the formation may change shape (a point load's) or only turn.
    pub fn shapeable(&self) -> bool {
        self.attitude.is_none()
    }

    /// The largest stretch along the formation's x and y axes.
    pub fn max_stretch(&self) -> [f64; 2] {
        self.max_stretch
    }

    /// An upper bound of how far any body moves between two configurations (m): the
    /// load's move plus what the turn and the stretch add at the farthest quadrotor.
    pub fn distance(&self, a: &Configuration, b: &Configuration) -> f64 {
        // The stretch's derivative in its axes' angle has norm |a - b|.
        let uneven = (a.stretch[0] - a.stretch[1])
            .abs()
            .max((b.stretch[0] - b.stretch[1]).abs());
        let r = self.reach[0];
        crate::math::norm(crate::math::sub(a.load, b.load))
            + r * (a.heading - b.heading).abs()
            + r * (a.stretch[0] - b.stretch[0]).abs()
            + r * (a.stretch[1] - b.stretch[1]).abs()
            + r * uneven * (a.skew - b.skew).abs()
    }

    /// The load's attitude in configuration `c` (a rigid load's: the start's turned by
    /// the heading about the vertical).
    fn attitude(&self, c: &Configuration) -> Option<[f64; 4]> {
        self.attitude.map(|q0| {
            let (s, co) = (0.5 * c.heading).sin_cos();
            quat_mul([co, 0.0, 0.0, s], q0)
        })
    }

    /// Quadrotor positions of configuration `c`, or `None` where a cable would lean
    /// beyond [`MAX_CABLE_ANGLE`].
    pub fn quadrotors(&self, c: &Configuration) -> Option<Vec<[f64; 3]>> {
        let (s, co) = c.heading.sin_cos();
        match (self.attitude(c), self.team.rigid_body()) {
            (Some(q), Some(body)) => {
                let r = quat_to_matrix::<f64>(q);
                Some(
                    self.offsets
                        .iter()
                        .zip(&body.attachments)
                        .map(|(o, a)| {
                            let local = crate::math::add(*o, *a);
                            std::array::from_fn(|k| {
                                c.load[k] + (0..3).map(|j| r[k][j] * local[j]).sum::<f64>()
                            })
                        })
                        .collect(),
                )
            }
            _ => self
                .offsets
                .iter()
                .map(|o| {
                    let len = crate::math::norm(*o);
                    // Into the stretch's axes, stretched, back, and turned.
                    let (ks, kc) = c.skew.sin_cos();
                    let (u, v) = (kc * o[0] + ks * o[1], -ks * o[0] + kc * o[1]);
                    let (u, v) = (c.stretch[0] * u, c.stretch[1] * v);
                    let (x, y) = (kc * u - ks * v, ks * u + kc * v);
                    let h = [co * x - s * y, s * x + co * y];
                    let horizontal = h[0].hypot(h[1]);
                    if horizontal > len * MAX_CABLE_ANGLE.sin() + 1e-12 {
                        return None;
                    }
                    let z = (len * len - horizontal * horizontal).sqrt();
                    Some([c.load[0] + h[0], c.load[1] + h[1], c.load[2] + z])
                })
                .collect(),
        }
    }

    /// The team's state in configuration `c` for its clearances (positions and a rigid
    /// load's attitude; everything else at rest and level).
    pub fn state(&self, c: &Configuration) -> Option<Vec<f64>> {
        let lay = self.team.layout();
        let mut x = vec![0.0; lay.state_len()];
        for (i, q) in self.quadrotors(c)?.iter().enumerate() {
            x[lay.quad_position(i)].copy_from_slice(q);
            x[lay.quad_quaternion(i).start] = 1.0;
        }
        x[lay.load_position()].copy_from_slice(&c.load);
        if let (Some(r), Some(q)) = (lay.load_quaternion(), self.attitude(c)) {
            x[r].copy_from_slice(&q);
        }
        Some(x)
    }

    /// The least clearance of configuration `c` in `env` (every pair MODEL.md lists),
    /// `None` where the formation cannot be built. Pairs with nothing to check give
    /// infinity.
    pub fn clearance(&self, env: &Environment, c: &Configuration) -> Option<f64> {
        let x = self.state(c)?;
        Some(least_clearance(&self.team, env, &x).map_or(f64::INFINITY, |c| c.value))
    }

    /// The rest state of configuration `c` (tensions balancing the load along these
    /// cables, each positive and within the rotors), as a task's start is built.
    pub fn rest(&self, c: &Configuration) -> Option<Equilibrium> {
        let quads = self.quadrotors(c)?;
        let attitude = self.attitude(c).map(crate::math::rpy_from_quat);
        rest_formation(&self.team, c.load, attitude, &quads, None).ok()
    }
}
