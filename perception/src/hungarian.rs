//! Minimum-cost assignment (the Hungarian method, shortest augmenting paths with potentials,
//! O(n² m) for an n × m matrix). Buffers are kept between calls: no allocation once warm.

/// Reusable solver.
#[derive(Debug, Default, Clone)]
pub struct Hungarian {
    u: Vec<f64>,
    v: Vec<f64>,
    p: Vec<usize>,
    way: Vec<usize>,
    minv: Vec<f64>,
    used: Vec<bool>,
    transposed: Vec<f64>,
}

impl Hungarian {
    /// A solver with no buffers yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// A solver whose buffers hold problems of up to `n` rows and columns without growing.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            u: Vec::with_capacity(n + 1),
            v: Vec::with_capacity(n + 1),
            p: Vec::with_capacity(n + 1),
            way: Vec::with_capacity(n + 1),
            minv: Vec::with_capacity(n + 1),
            used: Vec::with_capacity(n + 1),
            transposed: Vec::with_capacity(n * n),
        }
    }

    /// Assigns rows to columns minimising the total cost of `cost` (row-major, `rows × cols`).
    /// `out[r]` is the column of row `r`, or `None` when there are more rows than columns and
    /// `r` is left out. Every row gets a column when `rows <= cols`.
    pub fn solve(&mut self, cost: &[f64], rows: usize, cols: usize, out: &mut Vec<Option<usize>>) {
        out.clear();
        out.resize(rows, None);
        if rows == 0 || cols == 0 {
            return;
        }
        debug_assert_eq!(cost.len(), rows * cols);
        if rows <= cols {
            self.run(cost, rows, cols);
            for j in 1..=cols {
                if self.p[j] != 0 {
                    out[self.p[j] - 1] = Some(j - 1);
                }
            }
        } else {
            let mut t = std::mem::take(&mut self.transposed);
            t.clear();
            for c in 0..cols {
                for r in 0..rows {
                    t.push(cost[r * cols + c]);
                }
            }
            self.run(&t, cols, rows);

            self.transposed = t;
            // p[j] (a row of the transposed problem = an original column) took column j - 1.
            for j in 1..=rows {
                if self.p[j] != 0 {
                    out[j - 1] = Some(self.p[j] - 1);
                }
            }
        }
    }

    fn run(&mut self, a: &[f64], n: usize, m: usize) {
        const INF: f64 = f64::INFINITY;
        self.u.clear();
        self.u.resize(n + 1, 0.0);
        self.v.clear();
        self.v.resize(m + 1, 0.0);
        self.p.clear();
        self.p.resize(m + 1, 0);
        self.way.clear();
        self.way.resize(m + 1, 0);
        self.minv.resize(m + 1, INF);
        self.used.resize(m + 1, false);
        for i in 1..=n {
            self.p[0] = i;
            let mut j0 = 0usize;
            self.minv.fill(INF);
            self.used.fill(false);
            loop {
                self.used[j0] = true;
                let i0 = self.p[j0];
                let mut delta = INF;
                let mut j1 = 0usize;
                let row = &a[(i0 - 1) * m..i0 * m];
                for j in 1..=m {
                    if !self.used[j] {
                        let cur = row[j - 1] - self.u[i0] - self.v[j];
                        if cur < self.minv[j] {
                            self.minv[j] = cur;
                            self.way[j] = j0;
                        }
                        if self.minv[j] < delta {
                            delta = self.minv[j];
                            j1 = j;
                        }
                    }
                }
                for j in 0..=m {
                    if self.used[j] {
                        self.u[self.p[j]] += delta;
                        self.v[j] -= delta;
                    } else {
                        self.minv[j] -= delta;
                    }
                }
                j0 = j1;
                if self.p[j0] == 0 {
                    break;
                }
            }
            loop {
                let j1 = self.way[j0];
                self.p[j0] = self.p[j1];
                j0 = j1;
                if j0 == 0 {
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(cost: &[f64], rows: usize, cols: usize) -> f64 {
        // Every injective map of the smaller side into the larger.
        fn rec(
            cost: &[f64],
            rows: usize,
            cols: usize,
            r: usize,
            used: &mut Vec<bool>,
            acc: f64,
            best: &mut f64,
        ) {
            if r == rows {
                *best = best.min(acc);
                return;
            }
            for c in 0..cols {
                if !used[c] {
                    used[c] = true;
                    rec(cost, rows, cols, r + 1, used, acc + cost[r * cols + c], best);
                    used[c] = false;
                }
            }
        }
        let mut best = f64::INFINITY;
        if rows <= cols {
            rec(cost, rows, cols, 0, &mut vec![false; cols], 0.0, &mut best);
        } else {
            let t: Vec<f64> =
                (0..cols).flat_map(|c| (0..rows).map(move |r| cost[r * cols + c])).collect();
            rec(&t, cols, rows, 0, &mut vec![false; rows], 0.0, &mut best);
        }
        best
    }

    #[test]
    fn matches_brute_force_on_random_matrices() {
        let mut h = Hungarian::new();
        let mut out = Vec::new();
        let mut state = 12345u64;
        let mut rnd = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % 1000) as f64 / 100.0
        };
        for (rows, cols) in [(1, 1), (2, 3), (3, 2), (4, 4), (5, 3), (3, 6), (6, 6)] {
            for _ in 0..20 {
                let cost: Vec<f64> = (0..rows * cols).map(|_| rnd()).collect();
                h.solve(&cost, rows, cols, &mut out);
                let total: f64 =
                    out.iter().enumerate().filter_map(|(r, c)| c.map(|c| cost[r * cols + c])).sum();
                assert!((total - brute(&cost, rows, cols)).abs() < 1e-9, "{rows}x{cols}");
                let assigned: Vec<usize> = out.iter().flatten().copied().collect();
                assert_eq!(assigned.len(), rows.min(cols));
                let mut s = assigned.clone();
                s.sort_unstable();
                s.dedup();
                assert_eq!(s.len(), assigned.len(), "columns used twice");
            }
        }
    }

    #[test]
    fn empty_inputs() {
        let mut h = Hungarian::new();
        let mut out = vec![Some(3)];
        h.solve(&[], 0, 5, &mut out);
        assert!(out.is_empty());
        h.solve(&[], 2, 0, &mut out);
        assert_eq!(out, vec![None, None]);
    }
}
