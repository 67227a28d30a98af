//! The team's clearances in an environment (MODEL.md "Obstacles, clearance and
//! tasks"): every body (quadrotor, cable, load) against every obstacle and inside the
//! bounds, every pair of quadrotors, every cable against every other quadrotor, and
//! every pair of cables tied at different points of a rigid load. Each is exact (see
//! [`super::distance`]) and carries the points that attain it, so its gradient in the
//! configuration follows: `3 n` quadrotor positions, then the load's position, then for
//! a rigid load its attitude as the body-frame rotation `R exp(θ)` of the error state.
//!
//! ```
//! use slung::world::{Environment, least_clearance};
//! let team = slung::Team::open("crazyflie3").unwrap();
//! let eq = slung::symmetric_formation(&team, 0.8, [0.0; 3], 0.0).unwrap();
//! let env = Environment::parse(
//!     "[[obstacle]]\nkind = \"sphere\"\ncenter = [0.0, 0.0, -0.5]\nradius = 0.2\n",
//! )
//! .unwrap();
//! let c = least_clearance(&team, &env, &eq.state).unwrap();
//! // The load (a 0.01 m sphere) 0.5 m above the ball's centre.
//! assert!((c.value - 0.29).abs() < 1e-12);
//! assert_eq!(c.to_string(), "load against obstacle 0: 0.29 m");
//! ```

use super::Environment;
use super::distance::{self, Closest, Solid, closest_on_segment, segment_segment};
use crate::math::{add, cross, norm, quat_to_matrix, scale, sub};
use crate::model::Team;
use crate::numfmt::Num;

/// A body of the team.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Body {
    /// Quadrotor `i`'s sphere.
    Quadrotor(usize),
    /// Cable `i` (quadrotor to attachment), grown by its radius.
    Cable(usize),
    /// The load (a sphere, or its box grown by its radius).
    Load,
}

/// What a body's clearance is taken against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Other {
    /// Obstacle `k` (file order).
    Obstacle(usize),
    /// The workspace box's faces (from inside).
    Bounds,
    /// Quadrotor `j`.
    Quadrotor(usize),
    /// Cable `j`.
    Cable(usize),
}

impl std::fmt::Display for Body {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Body::Quadrotor(i) => write!(f, "quadrotor {i}"),
            Body::Cable(i) => write!(f, "cable {i}"),
            Body::Load => write!(f, "load"),
        }
    }
}

impl std::fmt::Display for Other {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Other::Obstacle(k) => write!(f, "obstacle {k}"),
            Other::Bounds => write!(f, "bounds"),
            Other::Quadrotor(j) => write!(f, "quadrotor {j}"),
            Other::Cable(j) => write!(f, "cable {j}"),
        }
    }
}

/// A point of a body that a clearance moves with.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Anchor {
    /// Quadrotor `i`'s centre of mass.
    Quad(usize),
    /// Cable `i` at parameter `t` (0 at the quadrotor, 1 at the attachment).
    Cable(usize, f64),
    /// The load's point at this body-frame offset from its centre of mass.
    Load([f64; 3]),
}

/// One clearance: the pair, its value (m, negative when the shapes overlap), and the
/// points that attain it with the value's gradient in each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clearance {
    /// The body.
    pub body: Body,
    /// What it is taken against.
    pub other: Other,
    /// Signed distance (m).
    pub value: f64,
    touch: [(Anchor, [f64; 3]); 2],
    touches: usize,
}

impl std::fmt::Display for Clearance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = if self.other == Other::Bounds {
            format!("{} inside the bounds", self.body)
        } else {
            format!("{} against {}", self.body, self.other)
        };
        write!(f, "{what}: {} m", Num(round(self.value)))
    }
}

/// A value for messages: to a micrometre.
fn round(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

impl Clearance {
    /// The point of the body's core (a quadrotor's centre, a cable's axis, the load's
    /// centre or a point of its box) where the clearance is attained, at state `x`.
    pub fn point(&self, team: &Team, x: &[f64]) -> [f64; 3] {
        let lay = team.layout();
        let quad = |i: usize| -> [f64; 3] { x[lay.quad_position(i)].try_into().expect("3") };
        let load: [f64; 3] = x[lay.load_position()].try_into().expect("3");
        match self.touch[0].0 {
            Anchor::Quad(i) => quad(i),
            Anchor::Cable(i, t) => {
                let (a, b) = (quad(i), team.anchor(x, i).0);
                std::array::from_fn(|k| (1.0 - t) * a[k] + t * b[k])
            }
            Anchor::Load(s) => match load_rotation(team, x) {
                Some(r) => {
                    let rs: [f64; 3] =
                        std::array::from_fn(|k| r[k][0] * s[0] + r[k][1] * s[1] + r[k][2] * s[2]);
                    add(load, rs)
                }
                None => load,
            },
        }
    }

    /// The value's gradient in the configuration: `3 n` quadrotor positions, the load's
    /// position, and for a rigid load the body-frame attitude error (length `3 n + 3`,
    /// or `3 n + 6`).
    pub fn gradient(&self, team: &Team, x: &[f64]) -> Vec<f64> {
        let n = team.n();
        let rigid = team.rigid_body().is_some();
        let mut g = vec![0.0; 3 * n + if rigid { 6 } else { 3 }];
        let rot = load_rotation(team, x);
        let mut add_at = |at: usize, v: [f64; 3]| {
            for k in 0..3 {
                g[at + k] += v[k];
            }
        };
        for (anchor, grad) in &self.touch[..self.touches] {
            // A load point p_L + R s moves with p_L, and with theta by s x (R^T g).
            let load_point = |w: f64, s: [f64; 3], add_at: &mut dyn FnMut(usize, [f64; 3])| {
                add_at(3 * n, scale(*grad, w));
                if let Some(r) = rot {
                    let body = transpose_times(&r, *grad);
                    add_at(3 * n + 3, scale(cross(s, body), w));
                }
            };
            match *anchor {
                Anchor::Quad(i) => add_at(3 * i, *grad),
                Anchor::Cable(i, t) => {
                    add_at(3 * i, scale(*grad, 1.0 - t));
                    let s = team.rigid_body().map_or([0.0; 3], |b| b.attachments[i]);
                    load_point(t, s, &mut add_at);
                }
                Anchor::Load(s) => load_point(1.0, s, &mut add_at),
            }
        }
        g
    }
}

fn transpose_times(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|j| r[0][j] * v[0] + r[1][j] * v[1] + r[2][j] * v[2])
}

fn load_rotation(team: &Team, x: &[f64]) -> Option<[[f64; 3]; 3]> {
    let q = team.layout().load_quaternion()?;
    Some(quat_to_matrix::<f64>(x[q].try_into().expect("4")))
}

/// The team's shapes at one state, gathered once.
struct Pose {
    quads: Vec<[f64; 3]>,
    anchors: Vec<[f64; 3]>,
    load: [f64; 3],
    /// A rigid load with a box: its rotation and half sides.
    cuboid: Option<([[f64; 3]; 3], [f64; 3])>,
    quad_radius: Vec<f64>,
    cable_radius: Vec<f64>,
    load_radius: f64,
}

impl Pose {
    fn new(team: &Team, x: &[f64]) -> Self {
        let lay = team.layout();
        let n = team.n();
        let quads = (0..n)
            .map(|i| x[lay.quad_position(i)].try_into().expect("3"))
            .collect();
        let anchors = (0..n).map(|i| team.anchor(x, i).0).collect();
        let load = x[lay.load_position()].try_into().expect("3");
        let cuboid = match (load_rotation(team, x), team.rigid_body().and_then(|b| b.size)) {
            (Some(r), Some(size)) => Some((r, size.map(|s| 0.5 * s))),
            _ => None,
        };
        Self {
            quads,
            anchors,
            load,
            cuboid,
            quad_radius: team.quads().iter().map(|q| q.collision_radius).collect(),
            cable_radius: team.cables().iter().map(|c| c.collision_radius).collect(),
            load_radius: team.load().collision_radius,
        }
    }

    /// Each body's core's bounding ball (centre, radius) and its own radius.
    fn ball(&self, body: Body) -> ([f64; 3], f64, f64) {
        match body {
            Body::Quadrotor(i) => (self.quads[i], 0.0, self.quad_radius[i]),
            Body::Cable(i) => {
                let (a, b) = (self.quads[i], self.anchors[i]);
                (scale(add(a, b), 0.5), 0.5 * norm(sub(b, a)), self.cable_radius[i])
            }
            Body::Load => {
                let core = self.cuboid.map_or(0.0, |(_, h)| norm(h));
                (self.load, core, self.load_radius)
            }
        }
    }

    fn against_solid(&self, body: Body, k: usize, solid: &Solid) -> Clearance {
        let (c, anchor) = match body {
            Body::Quadrotor(i) => (distance::point(solid, self.quads[i]), Anchor::Quad(i)),
            Body::Cable(i) => {
                let c = distance::segment(solid, self.quads[i], self.anchors[i]);
                (c, Anchor::Cable(i, c.t))
            }
            Body::Load => match self.cuboid {
                Some((r, h)) => {
                    let c = distance::cuboid(solid, self.load, r, h);
                    let s = transpose_times(&r, sub(c.point, self.load));
                    (c, Anchor::Load(s))
                }
                None => (distance::point(solid, self.load), Anchor::Load([0.0; 3])),
            },
        };
        let radius = self.ball(body).2;
        one(body, Other::Obstacle(k), c, anchor, radius)
    }

    fn inside_bounds(&self, body: Body, lo: [f64; 3], hi: [f64; 3]) -> Clearance {
        // The inside distance is concave, so its least over a core is at a vertex.
        let mut best: Option<(distance::Signed, Anchor)> = None;
        let mut take = |p: [f64; 3], a: Anchor| {
            let s = distance::inside_box(lo, hi, p);
            if best.as_ref().is_none_or(|(b, _)| s.value < b.value) {
                best = Some((s, a));
            }
        };
        match body {
            Body::Quadrotor(i) => take(self.quads[i], Anchor::Quad(i)),
            Body::Cable(i) => {
                take(self.quads[i], Anchor::Cable(i, 0.0));
                take(self.anchors[i], Anchor::Cable(i, 1.0));
            }
            Body::Load => match self.cuboid {
                Some((r, h)) => {
                    for k in 0..8 {
                        let s = [
                            if k & 1 == 0 { -h[0] } else { h[0] },
                            if k & 2 == 0 { -h[1] } else { h[1] },
                            if k & 4 == 0 { -h[2] } else { h[2] },
                        ];
                        let p: [f64; 3] = std::array::from_fn(|i| {
                            self.load[i] + r[i][0] * s[0] + r[i][1] * s[1] + r[i][2] * s[2]
                        });
                        take(p, Anchor::Load(s));
                    }
                }
                None => take(self.load, Anchor::Load([0.0; 3])),
            },
        }
        let (s, anchor) = best.expect("every core has a point");
        Clearance {
            body,
            other: Other::Bounds,
            value: s.value - self.ball(body).2,
            touch: [(anchor, s.gradient), (anchor, [0.0; 3])],
            touches: 1,
        }
    }

    /// Two bodies' points `p` (on `a`) and `q` (on `b`): `|q - p| - ra - rb`.
    fn between(
        &self,
        body: Body,
        other: Other,
        (p, a): ([f64; 3], Anchor),
        (q, b): ([f64; 3], Anchor),
        radii: f64,
    ) -> Clearance {
        let d = sub(q, p);
        let r = norm(d);
        let n = if r > 0.0 {
            scale(d, 1.0 / r)
        } else {
            [0.0, 0.0, 1.0]
        };
        Clearance {
            body,
            other,
            value: r - radii,
            touch: [(a, scale(n, -1.0)), (b, n)],
            touches: 2,
        }
    }

    fn quad_pair(&self, i: usize, j: usize) -> Clearance {
        self.between(
            Body::Quadrotor(i),
            Other::Quadrotor(j),
            (self.quads[i], Anchor::Quad(i)),
            (self.quads[j], Anchor::Quad(j)),
            self.quad_radius[i] + self.quad_radius[j],
        )
    }

    fn cable_quad(&self, i: usize, j: usize) -> Clearance {
        let (a, b) = (self.quads[i], self.anchors[i]);
        let t = closest_on_segment(a, sub(b, a), self.quads[j]);
        let p = add(a, scale(sub(b, a), t));
        self.between(
            Body::Cable(i),
            Other::Quadrotor(j),
            (p, Anchor::Cable(i, t)),
            (self.quads[j], Anchor::Quad(j)),
            self.cable_radius[i] + self.quad_radius[j],
        )
    }

    fn cable_pair(&self, i: usize, j: usize) -> Clearance {
        let (a, b) = (self.quads[i], self.anchors[i]);
        let (c, d) = (self.quads[j], self.anchors[j]);
        let (s, t) = segment_segment(a, sub(b, a), c, sub(d, c));
        let p = add(a, scale(sub(b, a), s));
        let q = add(c, scale(sub(d, c), t));
        self.between(
            Body::Cable(i),
            Other::Cable(j),
            (p, Anchor::Cable(i, s)),
            (q, Anchor::Cable(j, t)),
            self.cable_radius[i] + self.cable_radius[j],
        )
    }
}

fn one(body: Body, other: Other, c: Closest, anchor: Anchor, radius: f64) -> Clearance {
    Clearance {
        body,
        other,
        value: c.value - radius,
        touch: [(anchor, c.gradient), (anchor, [0.0; 3])],
        touches: 1,
    }
}

/// The team's bodies, in the order clearances list them.
fn bodies(n: usize) -> impl Iterator<Item = Body> {
    // The load before the cables: a cable's end is the load's point, and a tie goes to
    // the load.
    (0..n)
        .map(Body::Quadrotor)
        .chain(std::iter::once(Body::Load))
        .chain((0..n).map(Body::Cable))
}

/// Which cable pairs are checked: those tied at different points of a rigid load.
fn cable_pairs(team: &Team) -> Vec<(usize, usize)> {
    let Some(body) = team.rigid_body() else {
        return Vec::new();
    };
    let n = team.n();
    let mut pairs = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if body.attachments[i] != body.attachments[j] {
                pairs.push((i, j));
            }
        }
    }
    pairs
}

/// Every clearance MODEL.md lists, at state `x`: bodies against obstacles (body by
/// body: quadrotors, the load, cables; obstacles in file order), inside the bounds, quadrotor pairs, cables against
/// other quadrotors, cable pairs.
pub fn clearances(team: &Team, env: &Environment, x: &[f64]) -> Vec<Clearance> {
    let pose = Pose::new(team, x);
    let n = team.n();
    let mut out = Vec::new();
    for body in bodies(n) {
        for (k, solid) in env.solids().iter().enumerate() {
            out.push(pose.against_solid(body, k, solid));
        }
    }
    if let Some(b) = env.bounds() {
        for body in bodies(n) {
            out.push(pose.inside_bounds(body, b.min, b.max));
        }
    }
    push_pairs(team, &pose, &mut out, None);
    out
}

fn push_pairs(team: &Team, pose: &Pose, out: &mut Vec<Clearance>, mut best: Option<&mut Option<Clearance>>) {
    let n = team.n();
    let mut emit = |c: Clearance, out: &mut Vec<Clearance>| match best.as_deref_mut() {
        Some(b) => {
            if b.is_none_or(|b| c.value < b.value) {
                *b = Some(c);
            }
        }
        None => out.push(c),
    };
    for i in 0..n {
        for j in i + 1..n {
            emit(pose.quad_pair(i, j), out);
        }
    }
    for i in 0..n {
        for j in 0..n {
            if i != j {
                emit(pose.cable_quad(i, j), out);
            }
        }
    }
    for (i, j) in cable_pairs(team) {
        emit(pose.cable_pair(i, j), out);
    }
}

/// The least of [`clearances`] (the first of equal ones), `None` when there is nothing
/// to check. Pairs whose lower bound (a body's ball against an obstacle's bounding
/// cylinder) is above the least found so far are skipped, so this costs much less than the whole list.
pub fn least_clearance(team: &Team, env: &Environment, x: &[f64]) -> Option<Clearance> {
    let pose = Pose::new(team, x);
    let n = team.n();
    let mut best: Option<Clearance> = None;
    push_pairs(team, &pose, &mut Vec::new(), Some(&mut best));
    if let Some(b) = env.bounds() {
        for body in bodies(n) {
            let c = pose.inside_bounds(body, b.min, b.max);
            if best.is_none_or(|b| c.value < b.value) {
                best = Some(c);
            }
        }
    }
    for body in bodies(n) {
        let (centre, core, radius) = pose.ball(body);
        for (k, solid) in env.solids().iter().enumerate() {
            // A lower bound: the gap from the core's ball to the solid's bounding
            // cylinder (a prism's signed distance is at least its section's, and at
            // least its height interval's).
            if best.is_some_and(|b| !solid.may_beat(centre, core + radius, b.value)) {
                continue;
            }
            let c = pose.against_solid(body, k, solid);
            if best.is_none_or(|b| c.value < b.value) {
                best = Some(c);
            }
        }
    }
    best
}

/// The clearances of bodies against obstacles and the bounds that are below `limit` at
/// `x` (body by body, obstacles in file order, then the bounds): the rows an optimiser
/// keeps. Obstacles whose bounding cylinder is further than `limit` are skipped.
pub fn near_obstacles(team: &Team, env: &Environment, x: &[f64], limit: f64) -> Vec<Clearance> {
    let pose = Pose::new(team, x);
    let mut out = Vec::new();
    for body in bodies(team.n()) {
        let (centre, core, radius) = pose.ball(body);
        for (k, solid) in env.solids().iter().enumerate() {
            if !solid.may_beat(centre, core + radius, limit) {
                continue;
            }
            let c = pose.against_solid(body, k, solid);
            if c.value < limit {
                out.push(c);
            }
        }
        if let Some(b) = env.bounds() {
            let c = pose.inside_bounds(body, b.min, b.max);
            if c.value < limit {
                out.push(c);
            }
        }
    }
    out
}
