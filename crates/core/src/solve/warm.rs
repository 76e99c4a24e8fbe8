//! Warm starts for matrix games that change a little at a time: whether a previous
//! solution still solves the changed matrix, checked exactly against it.
//!
//! A learner that updates one entry of a state's matrix and re-solves it (Minimax-Q and
//! its kin do so after every sample) mostly finds the old strategies still optimal: an
//! entry outside the support of both strategies, or one that moved in the direction that
//! cannot hurt the player it favours, leaves the saddle point where it was. Checking the
//! two security levels costs `2 * rows * cols` multiplications, against a simplex.

use super::matrix::{MAX_ACTIONS, SmallSolution, solve_small};

/// The security levels of a strategy pair in `m` (row-major, `rows x cols`): what `row`
/// guarantees the maximiser (`min_o sum_a row[a] m[a][o]`) and what `col` concedes at
/// most (`max_a sum_o m[a][o] col[o]`). The pair is optimal when the two are equal.
#[inline]
pub fn security_pair(m: &[f64], rows: usize, cols: usize, row: &[f64], col: &[f64]) -> (f64, f64) {
    let mut by_col = [0.0f64; MAX_ACTIONS];
    let mut conceded = f64::NEG_INFINITY;
    for a in 0..rows {
        let line = &m[a * cols..(a + 1) * cols];
        let mut against = 0.0;
        for o in 0..cols {
            by_col[o] += row[a] * line[o];
            against += line[o] * col[o];
        }
        conceded = conceded.max(against);
    }
    let guaranteed = by_col[..cols].iter().copied().fold(f64::INFINITY, f64::min);
    (guaranteed, conceded)
}

/// Solves `m`, keeping `previous` when its strategies still certify each other on `m`
/// (security levels within `1e-12` of the range of `m`): then the value is their common
/// level and no simplex runs. Otherwise [`solve_small`].
#[inline]
pub fn solve_warm(m: &[f64], rows: usize, cols: usize, previous: &SmallSolution) -> SmallSolution {
    let (lo, hi) = m[..rows * cols]
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
    let (guaranteed, conceded) =
        security_pair(m, rows, cols, &previous.row[..rows], &previous.col[..cols]);
    if conceded - guaranteed <= 1e-12 * (hi - lo).max(1.0) {
        return SmallSolution {
            value: guaranteed,
            ..*previous
        };
    }
    solve_small(m, rows, cols)
}

/// Re-solves `m` after its entry `(a, o)` moved by `delta`, from the solution `previous`
/// of the matrix before the move. Only column `o` of the maximiser's guarantee and row
/// `a` of the minimiser's concession change, so the old strategies stay optimal, with the
/// same value `v`, when
/// - the maximiser does not play `a`, or the entry rose, or column `o` still pays at least
///   `v` against the old row strategy; and
/// - the minimiser does not play `o`, or the entry fell, or row `a` still costs at most `v`
///   against the old column strategy.
///
/// Both checks are exact (no tolerance) and cost one row or column; otherwise
/// [`solve_small`]. (Checking both whole certificates first costs more than it saves when
/// one entry moved.)
#[inline]
pub fn resolve_entry(
    m: &[f64],
    rows: usize,
    cols: usize,
    at: (usize, usize),
    delta: f64,
    previous: &SmallSolution,
) -> SmallSolution {
    if still_optimal(m, rows, cols, at, delta, previous) {
        *previous
    } else {
        solve_small(m, rows, cols)
    }
}

/// Whether `previous` still solves `m` after its entry `at` moved by `delta` (the checks
/// of [`resolve_entry`]).
#[inline]
pub fn still_optimal(
    m: &[f64],
    rows: usize,
    cols: usize,
    (a, o): (usize, usize),
    delta: f64,
    previous: &SmallSolution,
) -> bool {
    let v = previous.value;
    let row_holds = delta >= 0.0
        || previous.row[a] == 0.0
        || (0..rows)
            .map(|r| previous.row[r] * m[r * cols + o])
            .sum::<f64>()
            >= v;
    row_holds
        && (delta <= 0.0
            || previous.col[o] == 0.0
            || (0..cols)
                .map(|c| m[a * cols + c] * previous.col[c])
                .sum::<f64>()
                <= v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{seeded, unit_f64};

    /// Whatever the previous solution, a warm solve returns strategies whose security
    /// levels on the new matrix meet at its value (the definition of a solution).
    #[test]
    fn warm_solutions_are_solutions_of_the_new_matrix() {
        let mut rng = seeded(3);
        let mut kept = 0;
        for _ in 0..5_000 {
            let (rows, cols) = (
                1 + (unit_f64(&mut rng) * 5.0) as usize,
                1 + (unit_f64(&mut rng) * 5.0) as usize,
            );
            let mut m: Vec<f64> = (0..rows * cols)
                .map(|_| (unit_f64(&mut rng) * 20.0 - 10.0).round())
                .collect();
            let old = solve_small(&m, rows, cols);
            let k = (unit_f64(&mut rng) * (rows * cols) as f64) as usize;
            m[k] += (unit_f64(&mut rng) * 6.0 - 3.0).round();
            let new = solve_warm(&m, rows, cols, &old);
            let fresh = solve_small(&m, rows, cols);
            let (g, c) = security_pair(&m, rows, cols, &new.row[..rows], &new.col[..cols]);
            assert!(
                (g - fresh.value).abs() < 1e-9 && (c - fresh.value).abs() < 1e-9,
                "{m:?}"
            );
            assert!((new.value - fresh.value).abs() < 1e-9);
            kept += (new.row == old.row && new.col == old.col) as u32;
        }
        // The point of the warm start: many single-entry changes keep the solution.
        assert!(kept > 1_000, "kept {kept} of 5000");
    }

    /// The same for a move of one entry from a true solution: `resolve_entry` keeps the
    /// old strategies only where they are still optimal, with the old value.
    #[test]
    fn resolving_one_entry_gives_a_solution_of_the_new_matrix() {
        let mut rng = seeded(4);
        for _ in 0..5_000 {
            let (rows, cols) = (
                1 + (unit_f64(&mut rng) * 5.0) as usize,
                1 + (unit_f64(&mut rng) * 5.0) as usize,
            );
            let mut m: Vec<f64> = (0..rows * cols)
                .map(|_| (unit_f64(&mut rng) * 20.0 - 10.0).round())
                .collect();
            let old = solve_small(&m, rows, cols);
            let (a, o) = (
                (unit_f64(&mut rng) * rows as f64) as usize,
                (unit_f64(&mut rng) * cols as f64) as usize,
            );
            let delta = (unit_f64(&mut rng) * 6.0 - 3.0).round();
            m[a * cols + o] += delta;
            let new = resolve_entry(&m, rows, cols, (a, o), delta, &old);
            let fresh = solve_small(&m, rows, cols);
            let (g, c) = security_pair(&m, rows, cols, &new.row[..rows], &new.col[..cols]);
            assert!(
                (g - fresh.value).abs() < 1e-9 && (c - fresh.value).abs() < 1e-9,
                "{m:?}"
            );
            assert!((new.value - fresh.value).abs() < 1e-9);
        }
    }
}
