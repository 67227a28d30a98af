//! Attitude paths for a rigid load: through waypoint attitudes,
//! smooth on SO(3) with 6 continuous derivatives, at rest at both ends.
//!
//! Method: one chart for the whole path. With `R_0` the first waypoint's attitude, each
//! waypoint's attitude is the rotation vector `phi_k = log(R_0^T R_k)` (the shortest
//! rotation); `phi(t)` is planned through them by the same minimum-snap planner as the
//! load's position (degree 13, 6 continuous derivatives, rest at both ends), and
//! `R(t) = R_0 exp(phi(t))`. The exponential is smooth, so `R(t)` has every derivative
//! `phi(t)` has; the planner's objective does not depend on where time zero is, so
//! neither does the path. The chart is singular at `|phi| = pi`, so every waypoint must
//! be within [`MAX_TURN`] of the first (refused with the waypoint named: a turn further
//! than that is planned as several moves). Angles are kept as written: the turn to a
//! waypoint is the difference of its Z-Y-X angles from the first waypoint's, never the
//! shortest rotation folded from them. The body rate is
//! `w = J_r(phi) phi'` with the right Jacobian of SO(3).
//!
//! ```
//! use slung::flatness::attitude::plan_attitude;
//! let p = plan_attitude(&[0.0, 2.0, 4.0], &[[0.0; 3], [0.3, -0.2, 1.0], [0.0, 0.0, 1.5]], &Default::default()).unwrap();
//! let w = p.body_rate(4.0);
//! assert!(w.iter().all(|v| v.abs() < 1e-9)); // at rest at the end
//! ```

use crate::math::{cross, dot, quat_conj, quat_exp, quat_log, quat_mul, quat_to_matrix};
use crate::poly::{PiecewisePolynomial, PlanError, PlanSettings, plan};

/// The largest turn from the first waypoint's attitude the chart takes (rad, 170
/// degrees: the rotation vector's chart is singular at 180).
pub const MAX_TURN: f64 = 170.0 * std::f64::consts::PI / 180.0;

/// A planned attitude path.
#[derive(Clone, Debug)]
pub struct AttitudePlan {
    /// The chart's origin `R_0` (the first waypoint's attitude), as a unit quaternion.
    pub origin: [f64; 4],
    /// `phi(t)`, the rotation vector from `R_0` (3 dimensions).
    pub path: PiecewisePolynomial,
}

pub use crate::math::{quat_from_rpy, rpy_from_quat};

/// Plans through `attitudes` (Z-Y-X angles, rad) at `times`; `settings` as the position
/// planner's (rest at both ends by default).
pub fn plan_attitude(
    times: &[f64],
    attitudes: &[[f64; 3]],
    settings: &PlanSettings,
) -> Result<AttitudePlan, PlanError> {
    if attitudes.len() != times.len() {
        return Err(PlanError::Input(format!(
            "{} attitudes for {} waypoint times; give one load_attitude per waypoint",
            attitudes.len(),
            times.len()
        )));
    }
    if let Some(k) = attitudes.iter().position(|a| a.iter().any(|v| !v.is_finite())) {
        return Err(PlanError::Input(format!(
            "waypoint {k}: load_attitude is not finite"
        )));
    }
    let Some(first) = attitudes.first() else {
        return Err(PlanError::Input("no waypoints".into()));
    };
    let origin = quat_from_rpy(*first);
    let mut values = Vec::with_capacity(attitudes.len());
    for (k, a) in attitudes.iter().enumerate() {
        // Angles are kept as written: the turn to a waypoint is the difference of its
        // angles from the first waypoint's, never folded onto the shortest rotation (200
        // degrees is not -160, 360 is not 0). A written turn beyond the chart is refused.
        for (axis, name) in ["roll", "pitch", "yaw"].iter().enumerate() {
            let written = a[axis] - first[axis];
            if written.abs() > MAX_TURN {
                return Err(PlanError::Input(format!(
                    "waypoint {k}: load_attitude's {name} turns {:.1} degrees from the first waypoint's as written; the attitude plan keeps angles as written and its one chart reaches {:.0} degrees from the first waypoint: plan the turn as moves of at most {:.0} degrees each",
                    written.to_degrees(),
                    MAX_TURN.to_degrees(),
                    MAX_TURN.to_degrees()
                )));
            }
        }
        // The shortest rotation: `quat_log` takes the representative with `w >= 0`.
        let phi = quat_log(quat_mul(quat_conj(origin), quat_from_rpy(*a)));
        let turn = dot(phi, phi).sqrt();
        if turn > MAX_TURN {
            return Err(PlanError::Input(format!(
                "waypoint {k}: load_attitude is {:.1} degrees from the first waypoint's; the attitude chart takes at most {:.0}: plan the turn as moves of at most {:.0} degrees each",
                turn.to_degrees(),
                MAX_TURN.to_degrees(),
                MAX_TURN.to_degrees()
            )));
        }
        values.push(phi.to_vec());
    }
    let path = plan(times, &values, settings)?;
    Ok(AttitudePlan { origin, path })
}

/// `J_r(phi) v = v - (1 - cos t) / t^2 phi x v + (t - sin t) / t^3 phi x (phi x v)`, with
/// `t = |phi|` (series below `t^2 = 1e-8`).
fn right_jacobian_times(phi: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    let t2 = dot(phi, phi);
    let (a, b) = if t2 < 1e-8 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let c1 = cross(phi, v);
    let c2 = cross(phi, c1);
    std::array::from_fn(|j| v[j] - a * c1[j] + b * c2[j])
}

impl AttitudePlan {
    /// The attitude at `t` as a unit quaternion (held at the ends).
    pub fn quaternion(&self, t: f64) -> [f64; 4] {
        let phi = self.path.value(t);
        quat_mul(self.origin, quat_exp([phi[0], phi[1], phi[2]]))
    }
    /// The attitude at `t` (body to world).
    pub fn rotation(&self, t: f64) -> [[f64; 3]; 3] {
        quat_to_matrix(self.quaternion(t))
    }
    /// The body angular velocity at `t` (rad/s): `J_r(phi) phi'`.
    pub fn body_rate(&self, t: f64) -> [f64; 3] {
        let phi = self.path.value(t);
        let d = self.path.derivative(t, 1);
        right_jacobian_times([phi[0], phi[1], phi[2]], [d[0], d[1], d[2]])
    }
    /// First time (s).
    pub fn start(&self) -> f64 {
        self.path.start()
    }
    /// Last time (s).
    pub fn end(&self) -> f64 {
        self.path.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The right Jacobian's series below `|phi|^2 = 1e-8` against its closed form in a
    /// form free of cancellation (`(1 - cos t) / t^2 = 2 sin^2(t / 2) / t^2`, and the
    /// cubic coefficient's series to `t^4`): equal to rounding below the switch (the
    /// series' own error is `t^4 / 720` of the product), and to the closed form's
    /// cancellation (`eps / t^2` of `|phi x v|`, below 1e-12 here) just above it.
    #[test]
    fn the_right_jacobian_series_meets_its_closed_form() {
        let v = [0.3, -0.7, 0.5];
        for (scale, tol) in [(5e-5f64, 2e-16), (7.2e-5, 2e-16), (7.4e-5, 1e-12)] {
            let phi = [scale, -0.5 * scale, 0.8 * scale];
            let t2 = dot(phi, phi);
            let t = t2.sqrt();
            let a = 2.0 * (0.5 * t).sin().powi(2) / t2;
            let b = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0;
            let (c1, c2) = (cross(phi, v), cross(phi, cross(phi, v)));
            let exact: [f64; 3] = std::array::from_fn(|j| v[j] - a * c1[j] + b * c2[j]);
            let got = right_jacobian_times(phi, v);
            for j in 0..3 {
                assert!(
                    (got[j] - exact[j]).abs() < tol,
                    "|phi|^2 = {t2:e}, axis {j}: {} vs {}",
                    got[j],
                    exact[j]
                );
            }
        }
    }
}
