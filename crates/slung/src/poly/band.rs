//! LU factorisation with partial pivoting of a banded matrix (the scheme of LAPACK's
//! `gbtrf`/`gbtrs`): `A = P_0 L_0 P_1 L_1 ... U`, where row interchanges can widen `U`'s
//! upper bandwidth from `ku` to `kl + ku`. Work `O(n kl (kl + ku))`, storage
//! `O(n (2 kl + ku))`: the minimum-snap KKT system of a plan through thousands of
//! waypoints, ordered segment by segment, factors in milliseconds where a dense
//! factorisation would need gigabytes.

/// A factored banded matrix.
pub(crate) struct BandLu {
    n: usize,
    kl: usize,
    ku: usize,
    /// Row `i` holds columns `i - kl ..= i + kl + ku` (width `2 kl + ku + 1`).
    a: Vec<f64>,
    /// The multipliers of column `i`: `l[i * kl + (r - i - 1)]` for rows `r` below it.
    l: Vec<f64>,
    piv: Vec<usize>,
}

impl BandLu {
    /// Factors the `n x n` matrix with the given entries (duplicates are summed; every
    /// entry must lie within the bandwidths the entries themselves imply).
    pub(crate) fn new(n: usize, entries: &[(usize, usize, f64)]) -> Self {
        let kl = entries
            .iter()
            .map(|&(i, j, _)| i.saturating_sub(j))
            .max()
            .unwrap_or(0);
        let ku = entries
            .iter()
            .map(|&(i, j, _)| j.saturating_sub(i))
            .max()
            .unwrap_or(0);
        let w = 2 * kl + ku + 1;
        let mut lu = Self {
            n,
            kl,
            ku,
            a: vec![0.0; n * w],
            l: vec![0.0; n * kl],
            piv: (0..n).collect(),
        };
        for &(i, j, v) in entries {
            let k = lu.idx(i, j);
            lu.a[k] += v;
        }
        lu.factor();
        lu
    }

    fn idx(&self, i: usize, j: usize) -> usize {
        i * (2 * self.kl + self.ku + 1) + (j + self.kl - i)
    }

    fn factor(&mut self) {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        for i in 0..n {
            let last_row = (i + kl).min(n - 1);
            let last_col = (i + kl + ku).min(n - 1);
            let mut p = i;
            for r in i + 1..=last_row {
                if self.a[self.idx(r, i)].abs() > self.a[self.idx(p, i)].abs() {
                    p = r;
                }
            }
            self.piv[i] = p;
            if p != i {
                for j in i..=last_col {
                    let (x, y) = (self.idx(i, j), self.idx(p, j));
                    self.a.swap(x, y);
                }
            }
            let pivot = self.a[self.idx(i, i)];
            if pivot == 0.0 {
                continue;
            }
            for r in i + 1..=last_row {
                let k = self.idx(r, i);
                let m = self.a[k] / pivot;
                self.a[k] = 0.0;
                self.l[i * kl + (r - i - 1)] = m;
                if m != 0.0 {
                    for j in i + 1..=last_col {
                        let (x, y) = (self.idx(r, j), self.idx(i, j));
                        self.a[x] -= m * self.a[y];
                    }
                }
            }
        }
    }

    /// Largest and smallest magnitude on `U`'s diagonal.
    pub(crate) fn pivot_range(&self) -> (f64, f64) {
        (0..self.n).fold((0.0f64, f64::INFINITY), |(big, small), i| {
            let v = self.a[self.idx(i, i)].abs();
            (big.max(v), small.min(v))
        })
    }

    /// Solves `A x = b` in place.
    pub(crate) fn solve(&self, b: &mut [f64]) {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        for i in 0..n {
            b.swap(i, self.piv[i]);
            let bi = b[i];
            if bi != 0.0 {
                let last = (i + kl).min(n - 1);
                for (r, br) in b.iter_mut().enumerate().take(last + 1).skip(i + 1) {
                    *br -= self.l[i * kl + (r - i - 1)] * bi;
                }
            }
        }
        for i in (0..n).rev() {
            let last = (i + kl + ku).min(n - 1);
            let mut s = b[i];
            for (j, bj) in b.iter().enumerate().take(last + 1).skip(i + 1) {
                s -= self.a[self.idx(i, j)] * bj;
            }
            b[i] = s / self.a[self.idx(i, i)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded pseudo-random number in [-1, 1).
    fn rand(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// `A x` for triplets.
    fn apply(entries: &[(usize, usize, f64)], x: &[f64]) -> Vec<f64> {
        let mut b = vec![0.0; x.len()];
        for &(i, j, v) in entries {
            b[i] += v * x[j];
        }
        b
    }

    #[test]
    fn solves_banded_systems_that_need_pivoting_as_a_dense_solve_does() {
        // Seeded random band matrices of several shapes, with a zero or tiny diagonal (as
        // a KKT system's multiplier block has) so that rows are swapped and fill in up to
        // kl + ku above the diagonal; against faer's dense LU of the same matrix.
        let mut state = 7u64;
        let mut worst = 0.0f64;
        for (n, kl, ku) in [
            (40usize, 3usize, 2usize),
            (25, 1, 4),
            (30, 5, 1),
            (12, 2, 2),
            (60, 4, 4),
        ] {
            let mut entries = Vec::new();
            for i in 0..n {
                for j in i.saturating_sub(kl)..=(i + ku).min(n - 1) {
                    let v = if i == j {
                        1e-9 * rand(&mut state)
                    } else {
                        rand(&mut state)
                    };
                    entries.push((i, j, v));
                }
            }
            let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() + 0.1).collect();
            let mut b = apply(&entries, &x);
            let lu = BandLu::new(n, &entries);
            lu.solve(&mut b);
            let dense = faer::Mat::from_fn(n, n, |i, j| {
                entries
                    .iter()
                    .filter(|e| e.0 == i && e.1 == j)
                    .map(|e| e.2)
                    .sum::<f64>()
            });
            let rhs = faer::Mat::from_fn(n, 1, |i, _| apply(&entries, &x)[i]);
            let reference = faer::prelude::Solve::solve(&dense.partial_piv_lu(), &rhs);
            let err = (0..n)
                .map(|i| (b[i] - reference[(i, 0)]).abs())
                .fold(0.0f64, f64::max);
            let to_exact = b
                .iter()
                .zip(&x)
                .map(|(a, c)| (a - c).abs())
                .fold(0.0f64, f64::max);
            worst = worst.max(err);
            println!(
                "n = {n}, kl = {kl}, ku = {ku}: against dense LU {err:.1e}, against the exact answer {to_exact:.1e}"
            );
            let (big, small) = lu.pivot_range();
            assert!(small > 0.0 && big.is_finite());
            // Both factor the same matrix with partial pivoting; the tiny diagonals make
            // some of these matrices ill-conditioned (differences up to 1.1e-11 seen, for
            // answers of order one), so a millionth of that margin is allowed.
            assert!(err < 1e-8 && to_exact < 1e-8, "n = {n}: {err:e}, {to_exact:e}");
        }
        println!("worst difference from the dense solve {worst:.1e}");
    }
}
