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

    #[test]
    fn solves_a_banded_system_that_needs_pivoting() {
        // Zero diagonal (as a KKT system's multiplier block has), kl = 3, ku = 2.
        let n: usize = 40;
        let mut state = 7u64;
        let mut entries = Vec::new();
        for i in 0..n {
            for j in i.saturating_sub(3)..=(i + 2).min(n - 1) {
                if i != j || i % 2 == 0 {
                    entries.push((i, j, if i == j { 0.0 } else { rand(&mut state) }));
                }
            }
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b = vec![0.0; n];
        for &(i, j, v) in &entries {
            b[i] += v * x[j];
        }
        let lu = BandLu::new(n, &entries);
        lu.solve(&mut b);
        let err = b
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, f64::max);
        let (big, small) = lu.pivot_range();
        assert!(small > 0.0 && big.is_finite());
        // The matrix's condition number here is about 1e3: 1e3 eps is the honest bound.
        assert!(err < 1e3 * f64::EPSILON, "error {err:e}");
    }
}
