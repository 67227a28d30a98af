//! Each quadrotor's planned path as the piecewise polynomials a Crazyflie flies
//! (Crazyswarm2's `uploadTrajectory`, cflib's trajectory memory): pieces of degree 7 in
//! x, y, z and yaw on local time, one CSV row a piece
//! (`duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7`).
//!
//! A piece is the septic Hermite interpolant of the plan's position, velocity,
//! acceleration and jerk at its two ends. Neighbouring pieces share an end's values, so
//! position, velocity, acceleration and jerk are continuous across pieces. Velocity is
//! the plan's own. Acceleration and jerk come from quadratic fits to the velocity
//! samples. Yaw is unwrapped, and its rates come from quadratic fits too. Pieces are
//! made as long as they can be, greedily: a piece ends at the last sample before which
//! every sample of the plan is within the tolerance of it (3-D position error). A piece
//! between two neighbouring samples meets both exactly, so the fit always ends. The
//! Crazyflie's trajectory memory holds [`MEMORY_PIECES`] pieces; a path that needs more
//! is refused.

use super::ExportError;
use crate::dynamics::Layout;

/// Pieces that fit the Crazyflie 2.x trajectory memory: 4096 bytes at 132 bytes a piece
/// (32 coefficients and a duration, single precision).
pub const MEMORY_PIECES: usize = 31;

/// One piece: its duration (s) and its coefficients in local time `τ ∈ [0, duration]`,
/// lowest power first, for x, y, z (m) and yaw (rad).
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    /// s.
    pub duration: f64,
    /// `[x, y, z, yaw][k]`: the coefficient of `τ^k`.
    pub coefficients: [[f64; 8]; 4],
}

impl Piece {
    /// The `d`-th derivative (0 ..= 7) of axis `a` (0..4: x, y, z, yaw) at local time `τ`.
    pub fn derivative(&self, a: usize, d: usize, tau: f64) -> f64 {
        // Horner's rule on the derivative's coefficients c_k k!/(k-d)!.
        let c = &self.coefficients[a];
        let mut v = 0.0;
        for k in (d..8).rev() {
            let falling: f64 = ((k - d + 1)..=k).map(|m| m as f64).product();
            v = v * tau + c[k] * falling;
        }
        v
    }
}

/// One quadrotor's trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct CrazyflieTrajectory {
    /// Its pieces, in time order.
    pub pieces: Vec<Piece>,
    /// The largest distance of a sample of the plan from the trajectory (m).
    pub max_error: f64,
}

impl CrazyflieTrajectory {
    /// Position and yaw at time `t` from the trajectory's start (clamped to its span).
    pub fn at(&self, t: f64) -> [f64; 4] {
        let mut start = 0.0;
        for (k, p) in self.pieces.iter().enumerate() {
            if t <= start + p.duration || k + 1 == self.pieces.len() {
                let tau = (t - start).clamp(0.0, p.duration);
                return [0, 1, 2, 3].map(|a| p.derivative(a, 0, tau));
            }
            start += p.duration;
        }
        [0.0; 4]
    }

    /// The CSV Crazyflie tools read: a header, then one row a piece.
    pub fn csv(&self) -> String {
        let mut s = String::from("duration");
        for axis in ["x", "y", "z", "yaw"] {
            for k in 0..8 {
                s.push_str(&format!(",{axis}^{k}"));
            }
        }
        s.push('\n');
        for p in &self.pieces {
            s.push_str(&format!("{:?}", p.duration));
            for c in p.coefficients.iter().flatten() {
                s.push_str(&format!(",{c:?}"));
            }
            s.push('\n');
        }
        s
    }
}

/// Every quadrotor's trajectory from a sampled plan: `times` (increasing, at least 2)
/// and the states at them in MODEL.md's layout, row after row.
pub fn crazyflie_trajectories(
    layout: Layout,
    times: &[f64],
    states: &[f64],
    tolerance: f64,
) -> Result<Vec<CrazyflieTrajectory>, ExportError> {
    let d = layout.state_len();
    if states.len() != times.len() * d {
        return Err(ExportError::Invalid(format!(
            "{} state entries for {} samples of {d}",
            states.len(),
            times.len()
        )));
    }
    (0..layout.n())
        .map(|i| {
            let row = |k: usize| &states[k * d..(k + 1) * d];
            let pos: Vec<[f64; 3]> = (0..times.len())
                .map(|k| three(&row(k)[layout.quad_position(i)]))
                .collect();
            let vel: Vec<[f64; 3]> = (0..times.len())
                .map(|k| three(&row(k)[layout.quad_velocity(i)]))
                .collect();
            let yaw: Vec<f64> = (0..times.len())
                .map(|k| {
                    let q = &row(k)[layout.quad_quaternion(i)];
                    (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
                })
                .collect();
            crazyflie_trajectory(times, &pos, &vel, &yaw, tolerance)
                .map_err(|e| ExportError::Invalid(format!("quadrotor {i}: {e}")))
        })
        .collect()
}

fn three(v: &[f64]) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

/// One quadrotor's trajectory through sampled positions, velocities and yaws.
pub fn crazyflie_trajectory(
    times: &[f64],
    positions: &[[f64; 3]],
    velocities: &[[f64; 3]],
    yaws: &[f64],
    tolerance: f64,
) -> Result<CrazyflieTrajectory, ExportError> {
    let n = times.len();
    if n < 2 || positions.len() != n || velocities.len() != n || yaws.len() != n {
        return Err(ExportError::Invalid(
            "a trajectory needs at least two samples of position, velocity and yaw".into(),
        ));
    }
    if !(tolerance > 0.0 && tolerance.is_finite()) {
        return Err(ExportError::Invalid(format!(
            "the tolerance must be positive, got {tolerance} m"
        )));
    }
    if let Some(k) = (1..n).find(|&k| !(times[k] > times[k - 1])) {
        return Err(ExportError::Invalid(format!(
            "the times must increase: sample {k} is at {} s after {} s",
            times[k],
            times[k - 1]
        )));
    }
    let bad = positions
        .iter()
        .chain(velocities)
        .flatten()
        .chain(yaws)
        .chain(times)
        .any(|v| !v.is_finite());
    if bad {
        return Err(ExportError::Invalid(
            "the plan holds a value that is not finite".into(),
        ));
    }
    // Yaw unwrapped onto a continuous angle.
    let mut yaw = yaws.to_vec();
    for k in 1..n {
        let step = yaw[k] - yaw[k - 1];
        yaw[k] -= std::f64::consts::TAU * (step / std::f64::consts::TAU).round();
    }
    // Per sample and axis: value, first, second and third derivative.
    let mut jets = vec![[[0.0; 4]; 4]; n];
    for a in 0..3 {
        let v: Vec<f64> = velocities.iter().map(|v| v[a]).collect();
        let (acc, jerk) = fitted_derivatives(times, &v);
        for k in 0..n {
            jets[k][a] = [positions[k][a], v[k], acc[k], jerk[k]];
        }
    }
    let (rate, rate_dot) = fitted_derivatives(times, &yaw);
    let (rate_ddot, _) = fitted_derivatives(times, &rate_dot);
    for k in 0..n {
        jets[k][3] = [yaw[k], rate[k], rate_dot[k], rate_ddot[k]];
    }
    let error_of = |a: usize, b: usize| -> (Piece, f64) {
        let piece = hermite(times[b] - times[a], &jets[a], &jets[b]);
        let mut worst = 0.0f64;
        for k in a..=b {
            let tau = times[k] - times[a];
            let e2: f64 = (0..3)
                .map(|ax| (piece.derivative(ax, 0, tau) - positions[k][ax]).powi(2))
                .sum();
            worst = worst.max(e2.sqrt());
        }
        (piece, worst)
    };
    let mut pieces = Vec::new();
    let mut max_error = 0.0f64;
    let mut a = 0;
    while a + 1 < n {
        // The farthest end that keeps the piece within the tolerance: doubled, then
        // bisected (a piece over one sample interval meets both samples exactly).
        let (mut good, mut step) = (a + 1, 1);
        while good + step < n && error_of(a, good + step).1 <= tolerance {
            good += step;
            step *= 2;
        }
        // `good` holds; `hi` failed, or is past the last sample.
        let (mut lo, mut hi) = (good, (good + step).min(n));
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if error_of(a, mid).1 <= tolerance {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (piece, e) = error_of(a, lo);
        max_error = max_error.max(e);
        pieces.push(piece);
        a = lo;
    }
    if pieces.len() > MEMORY_PIECES {
        return Err(ExportError::Unsupported(format!(
            "the path needs {} pieces to stay within {tolerance} m, and a Crazyflie's trajectory memory holds {MEMORY_PIECES} (4 kB at 132 bytes a piece): loosen the tolerance, or plan a slower or shorter motion",
            pieces.len()
        )));
    }
    Ok(CrazyflieTrajectory { pieces, max_error })
}

/// The first and second derivatives of samples `v` at every sample: those of the
/// quadratic through it and its neighbours (the nearest three at the ends).
fn fitted_derivatives(t: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = t.len();
    if n < 3 {
        let slope = (v[n - 1] - v[0]) / (t[n - 1] - t[0]);
        return (vec![slope; n], vec![0.0; n]);
    }
    (0..n)
        .map(|k| {
            let c = k.clamp(1, n - 2);
            let (t0, t1, t2) = (t[c - 1], t[c], t[c + 1]);
            let (v0, v1, v2) = (v[c - 1], v[c], v[c + 1]);
            // Newton form: v0 + d01 (s - t0) + d012 (s - t0)(s - t1).
            let d01 = (v1 - v0) / (t1 - t0);
            let d12 = (v2 - v1) / (t2 - t1);
            let d012 = (d12 - d01) / (t2 - t0);
            let s = t[k];
            (d01 + d012 * ((s - t0) + (s - t1)), 2.0 * d012)
        })
        .unzip()
}

/// The septic on `[0, duration]` with the jets (value and three derivatives, per axis)
/// `start` at 0 and `end` at `duration`.
fn hermite(duration: f64, start: &[[f64; 4]; 4], end: &[[f64; 4]; 4]) -> Piece {
    let t = duration;
    // On s = τ / t the end conditions of the top four coefficients are the rows of
    // falling factorials k!/(k-d)! at s = 1, for k = 4..7 and d = 0..3.
    let m = [
        [1.0, 1.0, 1.0, 1.0],
        [4.0, 5.0, 6.0, 7.0],
        [12.0, 20.0, 30.0, 42.0],
        [24.0, 60.0, 120.0, 210.0],
    ];
    let mut coefficients = [[0.0; 8]; 4];
    for a in 0..4 {
        let (p, q) = (start[a], end[a]);
        // Low coefficients on s: b_k = t^k p^(k)(0) / k!.
        let low = [p[0], p[1] * t, p[2] * t * t / 2.0, p[3] * t * t * t / 6.0];
        let target = [q[0], q[1] * t, q[2] * t * t, q[3] * t * t * t];
        let mut rhs = [0.0; 4];
        for d in 0..4 {
            let from_low: f64 = (d..4)
                .map(|k| low[k] * ((k - d + 1)..=k).map(|x| x as f64).product::<f64>())
                .sum();
            rhs[d] = target[d] - from_low;
        }
        let high = solve4(m, rhs);
        let b = [low[0], low[1], low[2], low[3], high[0], high[1], high[2], high[3]];
        for k in 0..8 {
            coefficients[a][k] = b[k] / t.powi(k as i32);
        }
    }
    Piece {
        duration,
        coefficients,
    }
}

/// `m x = r` by Gaussian elimination with partial pivoting (a fixed, well-conditioned
/// 4-by-4 here).
fn solve4(mut m: [[f64; 4]; 4], mut r: [f64; 4]) -> [f64; 4] {
    for c in 0..4 {
        let p = (c..4)
            .max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))
            .expect("rows remain");
        m.swap(c, p);
        r.swap(c, p);
        for i in c + 1..4 {
            let f = m[i][c] / m[c][c];
            let pivot = m[c];
            for (mij, mcj) in m[i].iter_mut().zip(pivot).skip(c) {
                *mij -= f * mcj;
            }
            r[i] -= f * r[c];
        }
    }
    let mut x = [0.0; 4];
    for i in (0..4).rev() {
        let s: f64 = (i + 1..4).map(|j| m[i][j] * x[j]).sum();
        x[i] = (r[i] - s) / m[i][i];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The septic meets both jets exactly, and a septic is its own interpolant.
    #[test]
    fn the_hermite_piece_meets_its_end_jets() {
        let start = [
            [0.3, -1.2, 2.0, 5.0],
            [1.0, 0.0, 0.0, 0.0],
            [-2.0, 0.5, -0.25, 3.0],
            [0.1, 0.2, 0.3, 0.4],
        ];
        let end = [
            [1.1, 0.7, -3.0, 1.0],
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
            [2.0, -1.0, 0.5, -0.5],
        ];
        let p = hermite(0.8, &start, &end);
        for a in 0..4 {
            for d in 0..4 {
                assert!((p.derivative(a, d, 0.0) - start[a][d]).abs() < 1e-12 * (1.0 + start[a][d].abs()));
                let e = p.derivative(a, d, 0.8);
                assert!(
                    (e - end[a][d]).abs() < 1e-10 * (1.0 + end[a][d].abs()),
                    "axis {a}, d {d}: {e}"
                );
            }
        }
    }

    /// A cubic's samples are fitted by one piece to rounding (its jerk is constant, and
    /// the quadratic fits to its velocity are exact).
    #[test]
    fn a_cubic_path_is_one_piece() {
        let times: Vec<f64> = (0..=200).map(|k| k as f64 * 0.01).collect();
        let f = |t: f64| [t * t * t - t, 0.5 * t * t, 2.0 - t];
        let df = |t: f64| [3.0 * t * t - 1.0, t, -1.0];
        let pos: Vec<[f64; 3]> = times.iter().map(|&t| f(t)).collect();
        let vel: Vec<[f64; 3]> = times.iter().map(|&t| df(t)).collect();
        let yaw: Vec<f64> = times.iter().map(|&t| 0.3 * t).collect();
        let c = crazyflie_trajectory(&times, &pos, &vel, &yaw, 1e-9).unwrap();
        assert_eq!(c.pieces.len(), 1);
        assert!(c.max_error < 1e-12, "{}", c.max_error);
    }
}
