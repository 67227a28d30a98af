//! A rigid load's box kept clear of the obstacles and inside the bounds, exactly, by
//! separating planes.
//!
//! Two convex shapes are at least `delta` apart exactly when some plane `n . y = d` with
//! `|n| <= 1` has every point of one at least `delta / 2` on its side and every point of
//! the other at least `delta / 2` on the other (the plane through the middle of the two
//! nearest points, with `n` their unit direction, is one; conversely, any such plane
//! holds the shapes `delta / |n| >= delta` apart). So each obstacle gets, at every knot and
//! midpoint, four more variables (`n`, `d`) and smooth rows: the box's eight corners
//! `n . (x_L + R(q_L) c_j) - d >= delta / 2`, the obstacle's support on the other side
//! (`d - n . c - r |n|` for a ball; for a vertical cylinder, its two end discs, `d - n .
//! (c +- h/2 e_z) - r |n_xy|`; for a box, its eight corners), and `|n|^2 <= 1`, with
//! `delta` the margin plus the load's radius. Inside the bounds the box is kept by its
//! corners (a box lies in a box when its corners do). Every row is a polynomial (or a
//! norm away from zero) in a handful of variables: first and second derivatives come
//! from dual numbers.

use super::{INF, QUAD_STATE, Transcription};

use crate::math::{Scalar, dual_seeded, hyper_dual_seeded};
use crate::world::Solid;
use crate::world::distance::Section;

/// One row of a point's block: what it constrains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum BoxRow {
    /// Corner `j` of the box on plane `k`'s side.
    Corner { k: usize, j: usize },
    /// Obstacle `k`'s support point `e` on the other side.
    Side { k: usize, e: usize },
    /// Plane `k`'s normal at most unit length.
    Norm { k: usize },
    /// Corner `j`'s coordinate `axis`, inside the bounds.
    Bound { j: usize, axis: usize },
}

/// Local values of a row: the load's position (3) and quaternion (4), the plane's normal
/// (3) and offset (1).
const LOCAL: usize = 11;

impl BoxRow {
    /// The local variables the row depends on.
    fn uses(self) -> std::ops::Range<usize> {
        match self {
            BoxRow::Corner { .. } => 0..11,
            BoxRow::Side { .. } => 7..11,
            BoxRow::Norm { .. } => 7..10,
            BoxRow::Bound { .. } => 0..7,
        }
    }
}

/// How many support rows obstacle `solid` has on its side of a plane.
fn side_rows(solid: &Solid) -> usize {
    match solid {
        Solid::Sphere { .. } => 1,
        Solid::Prism {
            section: Section::Disc(_),
            ..
        } => 2,
        Solid::Prism {
            section: Section::Rect(_),
            ..
        } => 8,
    }
}

/// The box's corner `j` in its own frame.
fn corner(half: [f64; 3], j: usize) -> [f64; 3] {
    std::array::from_fn(|a| if j & (1 << a) != 0 { half[a] } else { -half[a] })
}

impl Transcription {
    /// The box's half sides, when the load is a rigid body with a box and there is an
    /// environment to keep it from.
    fn load_box(&self) -> Option<[f64; 3]> {
        self.settings.clearance.as_ref()?;
        self.team.rigid_body()?.size.map(|s| s.map(|v| 0.5 * v))
    }

    /// The rows of one point's block, in order (kept in `boxes`).
    pub(super) fn box_rows(&self) -> Vec<BoxRow> {
        let Some(_) = self.load_box() else {
            return Vec::new();
        };
        let mut rows = Vec::new();
        for (k, solid) in self.obstacle_solids().iter().enumerate() {
            rows.extend((0..8).map(|j| BoxRow::Corner { k, j }));
            rows.extend((0..side_rows(solid)).map(|e| BoxRow::Side { k, e }));
            rows.push(BoxRow::Norm { k });
        }
        if self.bounds().is_some() {
            for j in 0..8 {
                rows.extend((0..3).map(|axis| BoxRow::Bound { j, axis }));
            }
        }
        rows
    }

    /// The obstacles' solids (without the bounds).
    fn obstacle_solids(&self) -> &[Solid] {
        self.settings
            .clearance
            .as_ref()
            .map_or(&[], |c| c.environment.solids())
    }

    fn bounds(&self) -> Option<&crate::world::Bounds> {
        self.settings.clearance.as_ref()?.environment.bounds()
    }

    /// The planes' variables: four per obstacle per point when the box has rows.
    pub(super) fn plane_variables(&self) -> usize {
        if self.load_box().is_none() {
            return 0;
        }
        4 * self.points() * self.obstacle_solids().len()
    }

    /// The first plane variable: after every knot, midpoint and interval length.
    pub(super) fn planes_start(&self) -> usize {
        self.knots * self.p() + (self.knots - 1) * (self.p() + 1)
    }

    /// First of plane `k`'s four variables at point `pt` (`n`, then `d`).
    fn plane(&self, pt: usize, k: usize) -> usize {
        self.planes_start() + 4 * (pt * self.obstacle_solids().len() + k)
    }

    /// Global indices of a row's local values at point `pt` (`usize::MAX` where the row
    /// has no plane).
    fn box_vars(&self, pt: usize, row: BoxRow) -> [usize; LOCAL] {
        let ls = self.point_base(pt) + QUAD_STATE * self.team.n();
        let k = match row {
            BoxRow::Corner { k, .. } | BoxRow::Side { k, .. } | BoxRow::Norm { k } => Some(k),
            BoxRow::Bound { .. } => None,
        };
        std::array::from_fn(|a| match (a, k) {
            (0..7, _) => ls + a,
            (_, Some(k)) => self.plane(pt, k) + a - 7,
            (_, None) => usize::MAX,
        })
    }

    /// The row's value at local values `v`.
    fn box_row<T: Scalar>(&self, row: BoxRow, v: &[T; LOCAL]) -> T {
        let half = self.load_box().expect("a box");
        let at = |j: usize| {
            let r = crate::math::quat_to_matrix([v[3], v[4], v[5], v[6]]);
            crate::math::add(
                [v[0], v[1], v[2]],
                crate::dynamics::mat_vec(&r, corner(half, j).map(T::from)),
            )
        };
        let n = [v[7], v[8], v[9]];
        let dot = |p: [f64; 3]| n[0] * p[0] + n[1] * p[1] + n[2] * p[2];
        match row {
            BoxRow::Corner { j, .. } => {
                let y = at(j);
                n[0] * y[0] + n[1] * y[1] + n[2] * y[2] - v[10]
            }
            BoxRow::Side { k, e } => match self.obstacle_solids()[k] {
                Solid::Sphere { center, radius } => {
                    v[10] - dot(center) - (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() * radius
                }
                Solid::Prism {
                    center,
                    turn,
                    section,
                    half_height,
                } => {
                    let z = if e % 2 == 0 { -half_height } else { half_height };
                    match section {
                        Section::Disc(r) => {
                            let end = [center[0], center[1], center[2] + z];
                            v[10] - dot(end) - (n[0] * n[0] + n[1] * n[1]).sqrt() * r
                        }
                        Section::Rect([a, b]) => {
                            let (u, w) = (if e & 2 != 0 { a } else { -a }, if e & 4 != 0 { b } else { -b });
                            let p = [
                                center[0] + turn[0] * u - turn[1] * w,
                                center[1] + turn[1] * u + turn[0] * w,
                                center[2] + z,
                            ];
                            v[10] - dot(p)
                        }
                    }
                }
            },
            BoxRow::Norm { .. } => n[0] * n[0] + n[1] * n[1] + n[2] * n[2],
            BoxRow::Bound { j, axis } => at(j)[axis],
        }
    }

    fn box_local(&self, x: &[f64], vars: &[usize; LOCAL]) -> [f64; LOCAL] {
        vars.map(|i| if i == usize::MAX { 0.0 } else { x[i] })
    }

    /// The bounds of a row: `delta / 2` (or the bounds less `delta`) below, `|n|^2 <= 1`.
    fn box_row_bounds(&self, row: BoxRow) -> (f64, f64) {
        let c = self.settings.clearance.as_ref().expect("an environment");
        let delta = c.margin + self.team.load().collision_radius;
        match row {
            BoxRow::Corner { .. } | BoxRow::Side { .. } => (0.5 * delta, INF),
            BoxRow::Norm { .. } => (-INF, 1.0),
            BoxRow::Bound { axis, .. } => {
                let b = self.bounds().expect("bounds");
                (b.min[axis] + delta, b.max[axis] - delta)
            }
        }
    }

    /// Appends the box rows' Jacobian entries and registers their Hessian pairs.
    pub(super) fn box_structure(&self, jac: &mut Vec<(usize, usize)>, add: &mut dyn FnMut(usize, usize)) {
        let rows = &self.boxes;
        for pt in 0..self.points() {
            for (q, &row) in rows.iter().enumerate() {
                let vars = self.box_vars(pt, row);
                let r = self.rows.boxes + pt * rows.len() + q;
                for a in row.uses() {
                    jac.push((r, vars[a]));
                    for b in row.uses() {
                        if vars[a] >= vars[b] {
                            add(vars[a], vars[b]);
                        }
                    }
                }
            }
        }
    }

    pub(super) fn box_constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        let rows = &self.boxes;
        for pt in 0..self.points() {
            for (q, &row) in rows.iter().enumerate() {
                let r = self.rows.boxes + pt * rows.len() + q;
                (lower[r], upper[r]) = self.box_row_bounds(row);
            }
        }
    }

    pub(super) fn box_constraints(&self, x: &[f64], c: &mut [f64]) {
        let rows = &self.boxes;
        for pt in 0..self.points() {
            for (q, &row) in rows.iter().enumerate() {
                let v = self.box_local(x, &self.box_vars(pt, row));
                c[self.rows.boxes + pt * rows.len() + q] = self.box_row(row, &v);
            }
        }
    }

    pub(super) fn box_jacobian(&self, x: &[f64], push: &mut dyn FnMut(f64)) {
        let rows = &self.boxes;
        for pt in 0..self.points() {
            for &row in rows {
                let v = self.box_local(x, &self.box_vars(pt, row));
                for a in row.uses() {
                    push(self.box_row(row, &dual_seeded(&v, a)).eps);
                }
            }
        }
    }

    pub(super) fn box_hessian(
        &self,
        x: &[f64],
        lambda: &[f64],
        values: &mut [f64],
        idx: &dyn Fn(usize, usize) -> usize,
    ) {
        let rows = &self.boxes;
        for pt in 0..self.points() {
            for (q, &row) in rows.iter().enumerate() {
                let lam = lambda[self.rows.boxes + pt * rows.len() + q];
                if lam == 0.0 {
                    continue;
                }
                let vars = self.box_vars(pt, row);
                let v = self.box_local(x, &vars);
                for a in row.uses() {
                    for b in row.uses() {
                        if vars[a] >= vars[b] {
                            let h = self.box_row(row, &hyper_dual_seeded(&v, a, b)).eps1eps2;
                            values[idx(vars[a], vars[b])] += lam * h;
                        }
                    }
                }
            }
        }
    }

    /// Each plane's start: the unit direction from the obstacle's centre to the box's,
    /// and the offset halfway between the box's lowest corner and the obstacle's highest
    /// support point along it.
    pub(crate) fn init_planes(&self, z: &mut [f64]) {
        if self.plane_variables() == 0 {
            return;
        }
        let rows = &self.boxes;
        for pt in 0..self.points() {
            for (k, solid) in self.obstacle_solids().iter().enumerate() {
                let ls = self.point_base(pt) + QUAD_STATE * self.team.n();
                let centre = match *solid {
                    Solid::Sphere { center, .. } | Solid::Prism { center, .. } => center,
                };
                let dir: [f64; 3] = std::array::from_fn(|a| z[ls + a] - centre[a]);
                let len = crate::math::norm(dir);
                let n = if len > 1e-9 {
                    dir.map(|v| v / len)
                } else {
                    [0.0, 0.0, 1.0]
                };
                let p = self.plane(pt, k);
                z[p..p + 3].copy_from_slice(&n);
                z[p + 3] = 0.0;
                let value =
                    |row: BoxRow, z: &[f64]| self.box_row(row, &self.box_local(z, &self.box_vars(pt, row)));
                // With d = 0: corners give n . y, sides give -support.
                let low = rows
                    .iter()
                    .filter(|r| matches!(r, BoxRow::Corner { k: c, .. } if *c == k))
                    .map(|&r| value(r, z))
                    .fold(INF, f64::min);
                let high = rows
                    .iter()
                    .filter(|r| matches!(r, BoxRow::Side { k: c, .. } if *c == k))
                    .map(|&r| -value(r, z))
                    .fold(-INF, f64::max);
                z[p + 3] = 0.5 * (low + high);
            }
        }
    }
}
