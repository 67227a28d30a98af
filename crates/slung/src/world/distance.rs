//! Exact signed distances between the world's solids and the team's collision cores,
//! with the gradient in the core's points.
//!
//! Every obstacle is a [`Solid`]: a sphere, or a vertical prism (a box turned by yaw, or
//! a cylinder: a rectangle or a disc in the horizontal plane over a height interval).
//! Its signed distance function `sd(p)` is exact, negative inside (minus the depth to
//! the nearest face), and convex in `p` (as every convex set's is). A body is a core (a
//! point, a segment or a box) grown by a radius; its clearance to a solid is
//! `min over the core of sd(p) - radius`: the exact distance between the shapes when
//! they are apart, and minus the depth of the body's deepest point when they overlap.
//! The least over a segment is a convex problem in one parameter (solved to the last
//! bit of that parameter by bisection on the derivative's sign, or in closed form for a
//! sphere); over a box it is found slice by slice in height (the prisms are vertical),
//! each slice's least a closed form in the plane.
//!
//! ```
//! use slung::world::distance::{Solid, segment};
//! let post = Solid::cylinder([0.0, 0.0, 0.0], 0.05, 3.0);
//! // A horizontal segment passing 0.25 m from the post's axis.
//! let c = segment(&post, [-1.0, 0.25, 0.5], [1.0, 0.25, 0.5]);
//! assert!((c.value - 0.2).abs() < 1e-12);
//! assert!((c.t - 0.5).abs() < 1e-9);
//! ```

use crate::math::{dot, norm, sub};

/// A convex obstacle solid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Solid {
    /// A ball.
    Sphere {
        /// Centre (m).
        center: [f64; 3],
        /// Radius (m).
        radius: f64,
    },
    /// A vertical prism: a horizontal section over `center.z ± half_height`.
    Prism {
        /// Centre (m).
        center: [f64; 3],
        /// `cos yaw`, `sin yaw` of the section's turn about z.
        turn: [f64; 2],
        /// The horizontal section, in the prism's own axes.
        section: Section,
        /// Half the height (m).
        half_height: f64,
    },
}

/// A prism's horizontal section.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Section {
    /// A rectangle of half sides `[hx, hy]` (m).
    Rect([f64; 2]),
    /// A disc of this radius (m).
    Disc(f64),
}

/// A value of a signed distance and its gradient in the point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Signed {
    /// Signed distance (m).
    pub value: f64,
    /// Its gradient in the point (a unit vector wherever the function is smooth).
    pub gradient: [f64; 3],
}

/// A body core's least signed distance to a solid: the value, the core's point that
/// attains it, and the solid's distance gradient there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// The least signed distance over the core (m).
    pub value: f64,
    /// The point of the core (world frame).
    pub point: [f64; 3],
    /// The segment parameter of `point` (0 at the first end; 0 for points and boxes).
    pub t: f64,
    /// The gradient of the solid's signed distance at `point`.
    pub gradient: [f64; 3],
}

impl Solid {
    /// A box of full `size`, turned by `yaw` (rad) about z.
    pub fn cuboid(center: [f64; 3], size: [f64; 3], yaw: f64) -> Self {
        Solid::Prism {
            center,
            turn: [yaw.cos(), yaw.sin()],
            section: Section::Rect([0.5 * size[0], 0.5 * size[1]]),
            half_height: 0.5 * size[2],
        }
    }

    /// A vertical cylinder of `radius` and full `height`.
    pub fn cylinder(center: [f64; 3], radius: f64, height: f64) -> Self {
        Solid::Prism {
            center,
            turn: [1.0, 0.0],
            section: Section::Disc(radius),
            half_height: 0.5 * height,
        }
    }

    /// A ball.
    pub fn sphere(center: [f64; 3], radius: f64) -> Self {
        Solid::Sphere { center, radius }
    }

    /// The centre and the radius of a ball that holds the solid.
    pub fn bounding_sphere(&self) -> ([f64; 3], f64) {
        match *self {
            Solid::Sphere { center, radius } => (center, radius),
            Solid::Prism {
                center,
                section,
                half_height,
                ..
            } => {
                let planar = match section {
                    Section::Rect([hx, hy]) => len2(hx, hy),
                    Section::Disc(r) => r,
                };
                (center, len2(planar, half_height))
            }
        }
    }

    /// A lower bound of the signed distance at any point within `reach` of `p`: the
    /// larger of the horizontal and the vertical gaps to the solid's bounding cylinder.
    pub fn lower_bound(&self, p: [f64; 3], reach: f64) -> f64 {
        match *self {
            Solid::Sphere { center, radius } => norm(sub(p, center)) - radius - reach,
            Solid::Prism {
                center,
                section,
                half_height,
                ..
            } => {
                let planar = match section {
                    Section::Rect([hx, hy]) => len2(hx, hy),
                    Section::Disc(r) => r,
                };
                let horizontal = len2(p[0] - center[0], p[1] - center[1]) - planar;
                let vertical = (p[2] - center[2]).abs() - half_height;
                horizontal.max(vertical) - reach
            }
        }
    }

    /// Whether a point within `reach` of `p` may have a signed distance below `best`
    /// (`false` only when [`Solid::lower_bound`] is at least `best`; without square
    /// roots, as it is asked of every body and obstacle).
    pub fn may_beat(&self, p: [f64; 3], reach: f64, best: f64) -> bool {
        match *self {
            Solid::Sphere { center, radius } => {
                let gap = best + reach + radius;
                let d = sub(p, center);
                gap > 0.0 && dot(d, d) < gap * gap
            }
            Solid::Prism {
                center,
                section,
                half_height,
                ..
            } => {
                if (p[2] - center[2]).abs() - half_height - reach >= best {
                    return false;
                }
                let planar = match section {
                    Section::Rect([hx, hy]) => len2(hx, hy),
                    Section::Disc(r) => r,
                };
                // |p - c|_xy - planar - reach < best, squared.
                let reach_xy = planar + reach + best;
                let (dx, dy) = (p[0] - center[0], p[1] - center[1]);
                reach_xy > 0.0 && dx * dx + dy * dy < reach_xy * reach_xy
            }
        }
    }

    /// The signed distance from `p` and its gradient.
    pub fn signed(&self, p: [f64; 3]) -> Signed {
        match *self {
            Solid::Sphere { center, radius } => {
                let d = sub(p, center);
                let r = norm(d);
                let gradient = if r > 0.0 {
                    d.map(|v| v / r)
                } else {
                    [0.0, 0.0, 1.0]
                };
                Signed {
                    value: r - radius,
                    gradient,
                }
            }
            Solid::Prism {
                center,
                turn: [c, s],
                section,
                half_height,
            } => {
                let (d, q) = prism_axes(center, [c, s], p);
                let (a, ga) = section_signed(section, q);
                let b = d[2].abs() - half_height;
                let gb = if d[2] >= 0.0 { 1.0 } else { -1.0 };
                let (value, g2, gz) = if a > 0.0 && b > 0.0 {
                    let v = len2(a, b);
                    (v, [ga[0] * a / v, ga[1] * a / v], gb * b / v)
                } else if a > b {
                    (a, ga, 0.0)
                } else {
                    (b, [0.0, 0.0], gb)
                };
                // Back to the world's axes (turned by +yaw).
                Signed {
                    value,
                    gradient: [c * g2[0] - s * g2[1], s * g2[0] + c * g2[1], gz],
                }
            }
        }
    }
}

impl Solid {
    /// The Hessian of the signed distance at `p` (where it is twice differentiable: zero
    /// on a box's faces and inside it, the curvature of the distance to an edge, a rim,
    /// a cylinder's side or a sphere elsewhere).
    pub fn hessian(&self, p: [f64; 3]) -> [[f64; 3]; 3] {
        let outer = |g: [f64; 3], scale: f64| -> [[f64; 3]; 3] {
            std::array::from_fn(|i| std::array::from_fn(|j| scale * g[i] * g[j]))
        };
        match *self {
            Solid::Sphere { center, .. } => {
                let d = sub(p, center);
                let r = norm(d);
                if r == 0.0 {
                    return [[0.0; 3]; 3];
                }
                let n = d.map(|v| v / r);
                let mut h = outer(n, -1.0 / r);
                for (i, row) in h.iter_mut().enumerate() {
                    row[i] += 1.0 / r;
                }
                h
            }
            Solid::Prism {
                center,
                turn: [c, s],
                section,
                half_height,
            } => {
                let (d, q) = prism_axes(center, [c, s], p);
                let (a, ga) = section_signed(section, q);
                // The section's own curvature: a disc's side, a rectangle's corner.
                let curved = match section {
                    Section::Disc(_) => len2(q[0], q[1]),
                    Section::Rect([hx, hy]) => {
                        if q[0].abs() > hx && q[1].abs() > hy {
                            a
                        } else {
                            0.0
                        }
                    }
                };
                let mut ha = [[0.0; 2]; 2];
                if curved > 0.0 {
                    for i in 0..2 {
                        for j in 0..2 {
                            ha[i][j] = (f64::from(u8::from(i == j)) - ga[i] * ga[j]) / curved;
                        }
                    }
                }
                let b = d[2].abs() - half_height;
                let gb = if d[2] >= 0.0 { 1.0 } else { -1.0 };
                // In the prism's axes (x, y of the section, then z).
                let mut h = [[0.0; 3]; 3];
                if a > 0.0 && b > 0.0 {
                    let v = len2(a, b);
                    let g = [ga[0] * a / v, ga[1] * a / v, gb * b / v];
                    let (na, nb) = ([ga[0], ga[1], 0.0], [0.0, 0.0, gb]);
                    for i in 0..3 {
                        for j in 0..3 {
                            let hij = if i < 2 && j < 2 { a * ha[i][j] } else { 0.0 };
                            h[i][j] = (na[i] * na[j] + hij + nb[i] * nb[j]) / v - g[i] * g[j] / v;
                        }
                    }
                } else if a > b {
                    for i in 0..2 {
                        for j in 0..2 {
                            h[i][j] = ha[i][j];
                        }
                    }
                }
                // To the world's axes: R h R^T with R the turn by yaw about z.
                let r = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
                std::array::from_fn(|i| {
                    std::array::from_fn(|j| {
                        (0..3)
                            .map(|k| (0..3).map(|l| r[i][k] * h[k][l] * r[j][l]).sum::<f64>())
                            .sum()
                    })
                })
            }
        }
    }
}

/// `p` from a prism's centre (world axes), and its horizontal part in the prism's own
/// axes (turned by -yaw).
fn prism_axes(center: [f64; 3], [c, s]: [f64; 2], p: [f64; 3]) -> ([f64; 3], [f64; 2]) {
    let d = sub(p, center);
    (d, [c * d[0] + s * d[1], -s * d[0] + c * d[1]])
}

/// The section's signed distance at `q` (prism axes) and its gradient.
fn section_signed(section: Section, q: [f64; 2]) -> (f64, [f64; 2]) {
    match section {
        Section::Disc(r) => {
            let rho = len2(q[0], q[1]);
            let g = if rho > 0.0 {
                [q[0] / rho, q[1] / rho]
            } else {
                [1.0, 0.0]
            };
            (rho - r, g)
        }
        Section::Rect([hx, hy]) => {
            let dx = q[0].abs() - hx;
            let dy = q[1].abs() - hy;
            let (sx, sy) = (sign(q[0]), sign(q[1]));
            if dx > 0.0 || dy > 0.0 {
                let (ox, oy) = (dx.max(0.0), dy.max(0.0));
                let v = len2(ox, oy);
                (v, [sx * ox / v, sy * oy / v])
            } else if dx > dy {
                (dx, [sx, 0.0])
            } else {
                (dy, [0.0, sy])
            }
        }
    }
}

/// `sqrt(a^2 + b^2)` (the sizes are bounded, so `hypot`'s care against overflow is not
/// needed, and it costs several times more).
fn len2(a: f64, b: f64) -> f64 {
    (a * a + b * b).sqrt()
}

fn sign(v: f64) -> f64 {
    if v >= 0.0 { 1.0 } else { -1.0 }
}

/// A point core: the solid's signed distance at `p`.
pub fn point(solid: &Solid, p: [f64; 3]) -> Closest {
    let s = solid.signed(p);
    Closest {
        value: s.value,
        point: p,
        t: 0.0,
        gradient: s.gradient,
    }
}

/// A segment core from `a` to `b`: the least signed distance over it.
pub fn segment(solid: &Solid, a: [f64; 3], b: [f64; 3]) -> Closest {
    let d = sub(b, a);
    // The far end is `b` itself (not `a + d`, which may differ in the last bit).
    let at = |t: f64| {
        if t >= 1.0 {
            b
        } else {
            [a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]]
        }
    };
    let (t, side) = match *solid {
        Solid::Sphere { center, .. } => (closest_on_segment(a, d, center), None),
        Solid::Prism { .. } => {
            // sd(a + t d) is convex in t: its least is where the derivative's sign turns.
            let slope = |t: f64| dot(solid.signed(at(t)).gradient, d);
            if slope(0.0) >= 0.0 {
                (0.0, None)
            } else if slope(1.0) <= 0.0 {
                (1.0, None)
            } else {
                let (mut lo, mut hi) = (0.0f64, 1.0f64);
                loop {
                    let mid = 0.5 * (lo + hi);
                    if mid <= lo || mid >= hi {
                        break;
                    }
                    if slope(mid) < 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                // The end of the bracket that is lower (they differ in the last bit).
                let (flo, fhi) = (solid.signed(at(lo)).value, solid.signed(at(hi)).value);
                (if flo <= fhi { lo } else { hi }, Some((lo, hi)))
            }
        }
    };
    let p = at(t);
    let s = solid.signed(p);
    let mut gradient = s.gradient;
    if let Some((lo, hi)) = side {
        // Inside a prism the distance is piecewise linear along the segment and its
        // least sits on a kink: there the least's gradient is the combination of the
        // two sides' gradients whose slope along the segment is zero.
        let (glo, ghi) = (solid.signed(at(lo)).gradient, solid.signed(at(hi)).gradient);
        let (slo, shi) = (dot(glo, d), dot(ghi, d));
        if glo != ghi && shi - slo > 0.0 {
            let w = shi / (shi - slo);
            gradient = std::array::from_fn(|k| w * glo[k] + (1.0 - w) * ghi[k]);
        }
    }
    Closest {
        value: s.value,
        point: p,
        t,
        gradient,
    }
}

/// The Hessian of a segment core's least signed distance in its two ends `(a, b)` (6 x 6,
/// `a` first), given the [`segment`] answer `c`. Inside the segment, where the solid's
/// distance is twice differentiable along it, by the implicit function theorem on the
/// least's parameter: `F_qq - F_qt F_tq / F_tt` with `F(t, q) = sd((1 - t) a + t b)`; at
/// an end, that end's point Hessian. Exact where the segment is apart from the solid.
/// Inside, the least sits on a kink of the piecewise distance (`F_tt` zero inside a box,
/// or two pieces meeting): there the value is not twice differentiable and this is one
/// side's curvature, an approximation for an optimiser whose row is broken.
pub fn segment_hessian(solid: &Solid, a: [f64; 3], b: [f64; 3], c: &Closest) -> [[f64; 6]; 6] {
    let h = solid.hessian(c.point);
    let t = c.t;
    let w = [1.0 - t, t];
    let mut out = [[0.0; 6]; 6];
    for (ea, wa) in w.iter().enumerate() {
        for (eb, wb) in w.iter().enumerate() {
            for i in 0..3 {
                for j in 0..3 {
                    out[3 * ea + i][3 * eb + j] = wa * wb * h[i][j];
                }
            }
        }
    }
    if t <= 0.0 || t >= 1.0 {
        return out;
    }
    let d = sub(b, a);
    let hd: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| h[i][j] * d[j]).sum());
    let ftt = dot(d, hd);
    if !(ftt > 1e-12 * dot(d, d)) {
        return out;
    }
    // F_tq: d/dq of g . d = p_q^T H d + (-g, g).
    let g = c.gradient;
    let ftq: [f64; 6] = std::array::from_fn(|k| {
        let (e, i) = (k / 3, k % 3);
        w[e] * hd[i] + if e == 0 { -g[i] } else { g[i] }
    });
    for i in 0..6 {
        for j in 0..6 {
            out[i][j] -= ftq[i] * ftq[j] / ftt;
        }
    }
    out
}

/// The parameter in `[0, 1]` of the point of `a + t d` nearest `c`.
pub fn closest_on_segment(a: [f64; 3], d: [f64; 3], c: [f64; 3]) -> f64 {
    let dd = dot(d, d);
    if dd == 0.0 {
        return 0.0;
    }
    (dot(sub(c, a), d) / dd).clamp(0.0, 1.0)
}

/// The parameters `(s, t)` of the nearest points of segments `a + s d` and `b + t e`
/// (each in `[0, 1]`; the first pair found when the segments are parallel).
pub fn segment_segment(a: [f64; 3], d: [f64; 3], b: [f64; 3], e: [f64; 3]) -> (f64, f64) {
    let r = sub(a, b);
    let (dd, ee, de) = (dot(d, d), dot(e, e), dot(d, e));
    let (dr, er) = (dot(d, r), dot(e, r));
    if dd == 0.0 && ee == 0.0 {
        return (0.0, 0.0);
    }
    if dd == 0.0 {
        return (0.0, (er / ee).clamp(0.0, 1.0));
    }
    if ee == 0.0 {
        return ((-dr / dd).clamp(0.0, 1.0), 0.0);
    }
    let denom = dd * ee - de * de;
    let mut s = if denom > 1e-14 * dd * ee {
        ((de * er - dr * ee) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (de * s + er) / ee;
    if t < 0.0 {
        t = 0.0;
        s = (-dr / dd).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((de - dr) / dd).clamp(0.0, 1.0);
    }
    (s, t)
}

/// A box core: centre `c`, rotation `r` (body to world, rows), half sides `h`: the least
/// signed distance of the solid over it. `point` is the box's point that attains it.
pub fn cuboid(solid: &Solid, c: [f64; 3], r: [[f64; 3]; 3], h: [f64; 3]) -> Closest {
    let world = |s: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|i| c[i] + r[i][0] * s[0] + r[i][1] * s[1] + r[i][2] * s[2])
    };
    let corners: [[f64; 3]; 8] = std::array::from_fn(|k| {
        world([
            if k & 1 == 0 { -h[0] } else { h[0] },
            if k & 2 == 0 { -h[1] } else { h[1] },
            if k & 4 == 0 { -h[2] } else { h[2] },
        ])
    });
    let best = match *solid {
        Solid::Sphere { center, .. } => {
            // The box's point nearest the centre, in the box's axes, clamped.
            let d = sub(center, c);
            let s: [f64; 3] = std::array::from_fn(|j| {
                (r[0][j] * d[0] + r[1][j] * d[1] + r[2][j] * d[2]).clamp(-h[j], h[j])
            });
            world(s)
        }
        Solid::Prism { .. } => {
            let zlo = corners.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
            let zhi = corners.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
            // The least over each height's slice is convex in the height: golden section.
            let slice_best = |z: f64| slice_least(solid, &corners, z);
            let (mut lo, mut hi) = (zlo, zhi);
            let g = 0.5 * (5f64.sqrt() - 1.0);
            let mut x1 = hi - g * (hi - lo);
            let mut x2 = lo + g * (hi - lo);
            let (mut f1, mut f2) = (slice_best(x1), slice_best(x2));
            for _ in 0..200 {
                if hi - lo <= 1e-15 * (1.0 + zlo.abs().max(zhi.abs())) {
                    break;
                }
                if f1.0 <= f2.0 {
                    hi = x2;
                    x2 = x1;
                    f2 = f1;
                    x1 = hi - g * (hi - lo);
                    f1 = slice_best(x1);
                } else {
                    lo = x1;
                    x1 = x2;
                    f1 = f2;
                    x2 = lo + g * (hi - lo);
                    f2 = slice_best(x2);
                }
            }
            let mut pick = if f1.0 <= f2.0 { f1 } else { f2 };
            for end in [zlo, zhi] {
                let f = slice_best(end);
                if f.0 < pick.0 {
                    pick = f;
                }
            }
            pick.1
        }
    };
    let s = solid.signed(best);
    Closest {
        value: s.value,
        point: best,
        t: 0.0,
        gradient: s.gradient,
    }
}

/// The least signed distance of a prism over the box's slice at height `z` (corners in
/// the world frame), and the slice's point that attains it.
fn slice_least(solid: &Solid, corners: &[[f64; 3]; 8], z: f64) -> (f64, [f64; 3]) {
    let Solid::Prism {
        center,
        turn: [c, s],
        section,
        ..
    } = *solid
    else {
        unreachable!("slices are taken of prisms only")
    };
    // The slice: where the box's 12 edges cross the plane, in the prism's axes.
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(12);
    let local = |p: [f64; 3]| {
        let d = [p[0] - center[0], p[1] - center[1]];
        [c * d[0] + s * d[1], -s * d[0] + c * d[1]]
    };
    for (i, j) in EDGES {
        let (p, q) = (corners[i], corners[j]);
        let (lo, hi) = (p[2].min(q[2]), p[2].max(q[2]));
        if z < lo || z > hi {
            continue;
        }
        if hi - lo <= 0.0 {
            pts.push(local(p));
            pts.push(local(q));
        } else {
            let t = ((z - p[2]) / (q[2] - p[2])).clamp(0.0, 1.0);
            pts.push(local([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), z]));
        }
    }
    if pts.is_empty() {
        // The plane misses the box by rounding: its nearest corner.
        let k = (0..8)
            .min_by(|&a, &b| (corners[a][2] - z).abs().total_cmp(&(corners[b][2] - z).abs()))
            .unwrap_or(0);
        pts.push(local(corners[k]));
    }
    let hull = convex_hull(pts);
    let (_, q) = polygon_least(section, &hull);
    // Back to the world: the point of the slice, and the prism's distance there.
    let d = [c * q[0] - s * q[1], s * q[0] + c * q[1]];
    let p = [center[0] + d[0], center[1] + d[1], z];
    (solid.signed(p).value, p)
}

/// The box's edges as corner pairs (corner `k` has bit 0, 1, 2 for +x, +y, +z).
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// The convex hull of points in the plane, counter-clockwise (Andrew's monotone chain).
fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross =
        |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The least of the section's signed distance over a convex polygon (prism axes,
/// counter-clockwise; one or two points are a point or a segment), and where.
fn polygon_least(section: Section, poly: &[[f64; 2]]) -> (f64, [f64; 2]) {
    let f = |q: [f64; 2]| section_signed(section, q).0;
    let mut best = (f64::INFINITY, poly[0]);
    let mut take = |q: [f64; 2]| {
        let v = f(q);
        if v < best.0 {
            best = (v, q);
        }
    };
    let m = poly.len();
    let edges = || (0..m).map(move |k| (poly[k], poly[(k + 1) % m]));
    let nearest_on = |q: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        let d = [b[0] - a[0], b[1] - a[1]];
        let dd = d[0] * d[0] + d[1] * d[1];
        let t = if dd > 0.0 {
            (((q[0] - a[0]) * d[0] + (q[1] - a[1]) * d[1]) / dd).clamp(0.0, 1.0)
        } else {
            0.0
        };
        [a[0] + t * d[0], a[1] + t * d[1]]
    };
    for &v in poly {
        take(v);
    }
    // Points of the polygon nearest each of the section's own special points: the
    // disc's centre, the rectangle's corners and the ends of its medial segment.
    let mut specials: Vec<[f64; 2]> = Vec::with_capacity(6);
    match section {
        Section::Disc(_) => specials.push([0.0, 0.0]),
        Section::Rect([hx, hy]) => {
            for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
                specials.push([sx * hx, sy * hy]);
            }
            let m = (hx - hy).abs();
            if hx >= hy {
                specials.extend([[m, 0.0], [-m, 0.0]]);
            } else {
                specials.extend([[0.0, m], [0.0, -m]]);
            }
        }
    }
    for &sp in &specials {
        if inside(poly, sp) {
            take(sp);
        }
        if m >= 2 {
            for (a, b) in edges() {
                take(nearest_on(sp, a, b));
            }
        }
    }
    // Where the polygon's edges cross the rectangle's ridges (its medial line and the
    // four diagonals from the medial segment's ends to the corners): the signed
    // distance is piecewise linear inside, so its least is at one of these points.
    if let Section::Rect([hx, hy]) = section
        && m >= 2
    {
        let mm = (hx - hy).abs();
        // Lines as (normal, offset): n . q = o.
        let lines: [([f64; 2], f64); 5] = if hx >= hy {
            [
                ([0.0, 1.0], 0.0),
                ([1.0, -1.0], mm),
                ([1.0, 1.0], mm),
                ([1.0, 1.0], -mm),
                ([1.0, -1.0], -mm),
            ]
        } else {
            [
                ([1.0, 0.0], 0.0),
                ([-1.0, 1.0], mm),
                ([1.0, 1.0], mm),
                ([1.0, 1.0], -mm),
                ([-1.0, 1.0], -mm),
            ]
        };
        for (a, b) in edges() {
            for (n, o) in lines {
                let (fa, fb) = (n[0] * a[0] + n[1] * a[1] - o, n[0] * b[0] + n[1] * b[1] - o);
                if (fa <= 0.0 && fb >= 0.0) || (fa >= 0.0 && fb <= 0.0) {
                    let t = if fa == fb { 0.0 } else { fa / (fa - fb) };
                    take([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
                }
            }
        }
    }
    best
}

/// Whether `q` lies in the convex counter-clockwise polygon (on its boundary counts).
fn inside(poly: &[[f64; 2]], q: [f64; 2]) -> bool {
    let m = poly.len();
    if m < 3 {
        return false;
    }
    (0..m).all(|k| {
        let (a, b) = (poly[k], poly[(k + 1) % m]);
        (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]) >= 0.0
    })
}

/// A point's signed distance to the inside of an axis-aligned box `[lo, hi]`: how far
/// it is from the nearest face, positive inside, negative outside; and its gradient.
pub fn inside_box(lo: [f64; 3], hi: [f64; 3], p: [f64; 3]) -> Signed {
    let center: [f64; 3] = std::array::from_fn(|k| 0.5 * (lo[k] + hi[k]));
    let size: [f64; 3] = std::array::from_fn(|k| hi[k] - lo[k]);
    let s = Solid::Prism {
        center,
        turn: [1.0, 0.0],
        section: Section::Rect([0.5 * size[0], 0.5 * size[1]]),
        half_height: 0.5 * size[2],
    }
    .signed(p);
    Signed {
        value: -s.value,
        gradient: s.gradient.map(|g| -g),
    }
}
