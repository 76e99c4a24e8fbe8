//! Zero-sum matrix games, solved exactly.
//!
//! The row player maximises `min_o sum_a pi(a) M[a][o]`; the column player minimises
//! `max_a sum_o M[a][o] q(o)`. Matrices are row-major `&[f64]` of `rows * cols` entries.
//!
//! Two solvers:
//! - [`solve_small`]: the hot path, for at most [`MAX_ACTIONS`] actions a side. No allocation.
//!   A pure saddle point is detected first (this covers `1 x n`, `m x 1` and constant
//!   matrices), a `2 x 2` game without a saddle point uses the closed form, and anything else
//!   runs a condensed-tableau simplex (Dantzig's rule, Bland's rule after degenerate pivots,
//!   Harris' ratio test) on the matrix rescaled into `[1, 2]`. Its strategies are certified
//!   against `M` (security levels equal to `1e-10` of the range of `M`); the rare game that
//!   fails (near-singular: entries that nearly tie) is re-solved in double-double arithmetic.
//! - [`solve_lp`]: the reference, an LP solved with clarabel, of any size.
//!
//! [`solve`] validates its input and picks one of the two.
//!
//! ```
//! use territory_core::solve::matrix::{solve, solve_small};
//!
//! // Matching pennies.
//! let m = [1.0, -1.0, -1.0, 1.0];
//! let s = solve_small(&m, 2, 2);
//! assert!(s.value.abs() < 1e-12);
//! assert!((s.row[0] - 0.5).abs() < 1e-12 && (s.col[0] - 0.5).abs() < 1e-12);
//! let t = solve(&m, 2, 2).unwrap();
//! assert_eq!(t.row.len(), 2);
//! ```

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// Maximum number of actions of one player in the hot path (the game has at most 5 actions).
pub const MAX_ACTIONS: usize = 5;

/// Solution of a small game, on the stack.
///
/// `row[..rows]` is the maximiser's optimal mixed strategy, `col[..cols]` the minimiser's;
/// entries beyond are 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmallSolution {
    /// Value of the game to the row player.
    pub value: f64,
    /// The row (maximising) player's optimal mixed strategy, padded with zeros.
    pub row: [f64; MAX_ACTIONS],
    /// The column (minimising) player's optimal mixed strategy, padded with zeros.
    pub col: [f64; MAX_ACTIONS],
}

/// Solution of any-size game.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// Value of the game to the row player.
    pub value: f64,
    /// The row (maximising) player's optimal mixed strategy, `rows` entries.
    pub row: Vec<f64>,
    /// The column (minimising) player's optimal mixed strategy, `cols` entries.
    pub col: Vec<f64>,
}

impl Solution {
    /// Converts a [`SmallSolution`] of a `rows x cols` game.
    pub fn from_small(s: &SmallSolution, rows: usize, cols: usize) -> Self {
        Solution {
            value: s.value,
            row: s.row[..rows].to_vec(),
            col: s.col[..cols].to_vec(),
        }
    }
}

/// Why a game could not be solved.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SolveError {
    /// A player has no action.
    #[error("empty matrix: {rows} x {cols}")]
    Empty {
        /// Number of rows given.
        rows: usize,
        /// Number of columns given.
        cols: usize,
    },
    /// The slice does not hold `rows * cols` entries.
    #[error("dimension mismatch: {rows} x {cols} needs {expected} entries, got {got}")]
    DimensionMismatch {
        /// Number of rows given.
        rows: usize,
        /// Number of columns given.
        cols: usize,
        /// `rows * cols` (saturating).
        expected: usize,
        /// Length of the slice.
        got: usize,
    },
    /// An entry is NaN or infinite.
    #[error("non-finite entry {value} at row {row}, column {col}")]
    NonFinite {
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The entry.
        value: f64,
    },
    /// clarabel could not set the problem up.
    #[error("LP solver setup failed: {0}")]
    LpSetup(String),
    /// clarabel finished without `SolverStatus::Solved`.
    #[error("LP solver failed with status {0}")]
    LpStatus(String),
}

/// Checks dimensions and finiteness.
fn validate(m: &[f64], rows: usize, cols: usize) -> Result<(), SolveError> {
    if rows == 0 || cols == 0 {
        return Err(SolveError::Empty { rows, cols });
    }
    let expected = rows.saturating_mul(cols);
    if rows.checked_mul(cols) != Some(m.len()) {
        return Err(SolveError::DimensionMismatch {
            rows,
            cols,
            expected,
            got: m.len(),
        });
    }
    if let Some(i) = m.iter().position(|x| !x.is_finite()) {
        return Err(SolveError::NonFinite {
            row: i / cols,
            col: i % cols,
            value: m[i],
        });
    }
    Ok(())
}

/// Dispatch: validates input, uses [`solve_small`] when both dims are at most
/// [`MAX_ACTIONS`], else [`solve_lp`].
pub fn solve(m: &[f64], rows: usize, cols: usize) -> Result<Solution, SolveError> {
    validate(m, rows, cols)?;
    if rows <= MAX_ACTIONS && cols <= MAX_ACTIONS {
        Ok(Solution::from_small(
            &solve_small(m, rows, cols),
            rows,
            cols,
        ))
    } else {
        solve_lp(m, rows, cols)
    }
}

/// Clamps tiny negative probabilities at 0 and renormalises to sum 1.
fn clean(p: &mut [f64]) {
    let mut sum = 0.0;
    for x in p.iter_mut() {
        if *x < 0.0 {
            *x = 0.0;
        }
        sum += *x;
    }
    if sum > 0.0 {
        let inv = 1.0 / sum;
        for x in p.iter_mut() {
            *x *= inv;
        }
    } else if let Some(first) = p.first_mut() {
        // Cannot happen for a solved game; keep the result a distribution anyway.
        *first = 1.0;
    }
}

// ---------------------------------------------------------------------------------------
// Fast exact solver.
// ---------------------------------------------------------------------------------------

/// Tolerance on reduced costs and pivot elements (the tableau is built from entries in [1, 2]).
const EPS: f64 = 1e-11;
/// Infeasibility a basic variable may take on in the ratio test (Harris), in units of
/// the rescaled matrix.
const FEAS: f64 = 1e-12;
/// A pivot whose step is at most this is degenerate.
const TIE: f64 = 1e-12;
/// A simplex result is accepted when the security levels of its strategies are this close,
/// relative to the range of the matrix; otherwise the double-double fallback runs.
const GAP_TOL: f64 = 1e-10;
/// Pivots before giving up (252 = C(10, 5) bases exist at most; Bland's rule visits each
/// at most once).
const MAX_PIVOTS: usize = 300;
/// Label offset of the slack variables (row player's dual variables) in the tableau.
const SLACK: u8 = 8;
/// Tableau side: `MAX_ACTIONS` constraint rows plus the objective row, `MAX_ACTIONS`
/// nonbasic columns plus the right-hand side.
const T: usize = MAX_ACTIONS + 1;

/// How often the double-double fallback ran, and how often its result also missed the
/// certificate tolerance (tests only).
#[cfg(test)]
static FALLBACKS: [std::sync::atomic::AtomicUsize; 2] =
    [const { std::sync::atomic::AtomicUsize::new(0) }; 2];

/// Fast exact solver for `rows, cols` in `1..=MAX_ACTIONS`.
///
/// Panics (debug assertion; in release, a slice index panic or garbage) on bad dimensions;
/// the entries must be finite. No allocation.
///
/// Method: a pure saddle point is returned at once (this covers `1 x n`, `m x 1` and constant
/// matrices); a `2 x 2` game without one has a closed form. Otherwise the matrix is rescaled
/// to `A = (M - min) / (max - min) + 1`, in `[1, 2]`, and a condensed-tableau simplex solves
/// `maximise sum y s.t. A y <= 1, y >= 0` from the slack basis (Dantzig's rule, Bland's rule
/// after a few degenerate pivots). The strategies are then certified against `M` itself: the
/// guaranteed and conceded payoffs must agree to `1e-10` of the range of `M`, else the
/// simplex is rerun in double-double arithmetic (near-singular games only). The returned
/// value is the midpoint of the two security levels.
#[inline]
pub fn solve_small(m: &[f64], rows: usize, cols: usize) -> SmallSolution {
    debug_assert!(
        (1..=MAX_ACTIONS).contains(&rows) && (1..=MAX_ACTIONS).contains(&cols),
        "solve_small: bad dimensions {rows} x {cols}"
    );
    debug_assert_eq!(m.len(), rows * cols, "solve_small: slice length");
    debug_assert!(
        m.iter().all(|x| x.is_finite()),
        "solve_small: non-finite entry"
    );
    let m = &m[..rows * cols];

    // Security levels of pure strategies, and the global range.
    let mut col_max = [f64::NEG_INFINITY; MAX_ACTIONS];
    let mut maximin = f64::NEG_INFINITY;
    let mut best_row = 0;
    let mut lo = f64::INFINITY;
    for a in 0..rows {
        let r = &m[a * cols..(a + 1) * cols];
        let mut rmin = r[0];
        for (o, &x) in r.iter().enumerate() {
            if x < rmin {
                rmin = x;
            }
            if x > col_max[o] {
                col_max[o] = x;
            }
        }
        if rmin > maximin {
            maximin = rmin;
            best_row = a;
        }
        if rmin < lo {
            lo = rmin;
        }
    }
    let mut minimax = col_max[0];
    let mut best_col = 0;
    let mut hi = col_max[0];
    for (o, &x) in col_max.iter().enumerate().take(cols).skip(1) {
        if x < minimax {
            minimax = x;
            best_col = o;
        }
        if x > hi {
            hi = x;
        }
    }

    let mut sol = SmallSolution {
        value: 0.0,
        row: [0.0; MAX_ACTIONS],
        col: [0.0; MAX_ACTIONS],
    };

    // Pure saddle point. maximin <= minimax always holds, and both are exact (no rounding).
    if maximin >= minimax {
        sol.value = maximin;
        sol.row[best_row] = 1.0;
        sol.col[best_col] = 1.0;
        return sol;
    }

    if rows == 2 && cols == 2 {
        // No saddle point: both players mix, and (a - b), (d - c) are nonzero with the same
        // sign, so the denominator does not cancel.
        let (a, b, c, d) = (m[0], m[1], m[2], m[3]);
        let den = (a - b) + (d - c);
        let p = ((d - c) / den).clamp(0.0, 1.0);
        let q = ((d - b) / den).clamp(0.0, 1.0);
        sol.value = c + (a - c) * ((d - c) / den);
        sol.row[0] = p;
        sol.row[1] = 1.0 - p;
        sol.col[0] = q;
        sol.col[1] = 1.0 - q;
        return sol;
    }

    // No saddle point, so hi > lo.
    let range = hi - lo;
    match (rows, cols) {
        // Monomorphised copies with constant bounds, so the loops unroll.
        (2, 3) => simplex_fixed::<2, 3>(m, lo, range, &mut sol),
        (2, 4) => simplex_fixed::<2, 4>(m, lo, range, &mut sol),
        (2, 5) => simplex_fixed::<2, 5>(m, lo, range, &mut sol),
        (3, 2) => simplex_fixed::<3, 2>(m, lo, range, &mut sol),
        (3, 3) => simplex_fixed::<3, 3>(m, lo, range, &mut sol),
        (3, 4) => simplex_fixed::<3, 4>(m, lo, range, &mut sol),
        (3, 5) => simplex_fixed::<3, 5>(m, lo, range, &mut sol),
        (4, 2) => simplex_fixed::<4, 2>(m, lo, range, &mut sol),
        (4, 3) => simplex_fixed::<4, 3>(m, lo, range, &mut sol),
        (4, 4) => simplex_fixed::<4, 4>(m, lo, range, &mut sol),
        (4, 5) => simplex_fixed::<4, 5>(m, lo, range, &mut sol),
        (5, 2) => simplex_fixed::<5, 2>(m, lo, range, &mut sol),
        (5, 3) => simplex_fixed::<5, 3>(m, lo, range, &mut sol),
        (5, 4) => simplex_fixed::<5, 4>(m, lo, range, &mut sol),
        (5, 5) => simplex_fixed::<5, 5>(m, lo, range, &mut sol),
        _ => unreachable!("solve_small: {rows} x {cols} has a saddle point or a closed form"),
    }
    let (lower, upper) = certify_small(m, rows, cols, lo, &mut sol);
    if upper - lower <= GAP_TOL * range {
        sol.value = lo + 0.5 * (lower + upper);
        return sol;
    }
    fallback(m, rows, cols, lo, range, sol, (lower, upper))
}

/// Cleans the strategies in `sol` and returns their security levels in `M - lo`:
/// `(min_o (pi^T (M - lo))_o, max_a ((M - lo) q)_a)`.
#[inline(always)]
fn certify_small(
    m: &[f64],
    rows: usize,
    cols: usize,
    lo: f64,
    sol: &mut SmallSolution,
) -> (f64, f64) {
    clean(&mut sol.row[..rows]);
    clean(&mut sol.col[..cols]);
    let mut guaranteed = [0.0f64; MAX_ACTIONS];
    let mut upper = f64::NEG_INFINITY;
    for a in 0..rows {
        let r = &m[a * cols..(a + 1) * cols];
        let pa = sol.row[a];
        let mut conceded = 0.0;
        for o in 0..cols {
            let x = r[o] - lo;
            guaranteed[o] += pa * x;
            conceded += x * sol.col[o];
        }
        if conceded > upper {
            upper = conceded;
        }
    }
    let mut lower = guaranteed[0];
    for &g in guaranteed.iter().take(cols).skip(1) {
        if g < lower {
            lower = g;
        }
    }
    (lower, upper)
}

/// The simplex result failed its certificate: rerun in double-double arithmetic and keep
/// the better of the two.
#[cold]
#[inline(never)]
fn fallback(
    m: &[f64],
    rows: usize,
    cols: usize,
    lo: f64,
    range: f64,
    first: SmallSolution,
    first_levels: (f64, f64),
) -> SmallSolution {
    #[cfg(test)]
    FALLBACKS[0].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut t = [[Dd::ZERO; T]; T];
    let range_dd = Dd::of(range);
    for a in 0..rows {
        for o in 0..cols {
            // (x - lo) is exact as a double-double.
            let (s, e) = two_sum(m[a * cols + o], -lo);
            t[a][o] = Dd { hi: s, lo: e } / range_dd + Dd::of(1.0);
        }
    }
    let mut sol = SmallSolution {
        value: 0.0,
        row: [0.0; MAX_ACTIONS],
        col: [0.0; MAX_ACTIONS],
    };
    simplex(&mut t, rows, cols, &mut sol);
    let (lower, upper) = certify_small(m, rows, cols, lo, &mut sol);
    #[cfg(test)]
    if upper - lower > GAP_TOL * range {
        FALLBACKS[1].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
    let (mut best, (l, u)) = if upper - lower <= first_levels.1 - first_levels.0 {
        (sol, (lower, upper))
    } else {
        (first, first_levels)
    };
    best.value = lo + 0.5 * (l + u);
    best
}

/// Builds the scaled tableau and runs [`simplex`] with constant dimensions.
#[inline(never)]
fn simplex_fixed<const M: usize, const N: usize>(
    m: &[f64],
    lo: f64,
    range: f64,
    sol: &mut SmallSolution,
) {
    let m = &m[..M * N];
    let inv = 1.0 / range;
    let mut t = [[0.0f64; T]; T];
    for a in 0..M {
        for o in 0..N {
            t[a][o] = (m[a * N + o] - lo) * inv + 1.0;
        }
    }
    simplex(&mut t, M, N, sol);
}

/// Arithmetic the simplex runs in: `f64` on the hot path, [`Dd`] in the fallback. Pivoting
/// decisions use the leading `f64` ([`Scalar::hi`]).
trait Scalar:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    fn of(x: f64) -> Self;
    fn hi(self) -> f64;
}

impl Scalar for f64 {
    #[inline(always)]
    fn of(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn hi(self) -> f64 {
        self
    }
}

/// Condensed-tableau simplex for `maximise sum y s.t. A y <= 1, y >= 0` with `A > 0`
/// (entries about 1) in `t[..m][..n]`.
///
/// Rows `0..m` are the constraints (basic variables labelled in `left`), row `m` the
/// objective, column `n` the right-hand side; columns `0..n` the nonbasic variables
/// (labelled in `top`). Labels below `SLACK` are the structural `y_j` (column player),
/// `SLACK + i` the slack of row `i`, whose reduced cost is the row player's dual variable
/// `x_i`. At the optimum, with `z = t[m][n] = sum y = sum x`, the value of `A` is `1 / z`, the
/// column strategy is `y / z` and the row strategy `x / z`.
///
/// Writes the (uncleaned) strategies into `sol`.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // tableau code reads best with indices
fn simplex<F: Scalar>(t: &mut [[F; T]; T], m: usize, n: usize, sol: &mut SmallSolution) {
    let mut top = [0u8; MAX_ACTIONS];
    let mut left = [0u8; MAX_ACTIONS];
    for (j, l) in top.iter_mut().enumerate().take(n) {
        *l = j as u8;
    }
    for (i, l) in left.iter_mut().enumerate().take(m) {
        *l = SLACK + i as u8;
    }
    for row in t.iter_mut().take(m) {
        row[n] = F::of(1.0);
    }
    for j in 0..n {
        t[m][j] = F::of(-1.0);
    }
    t[m][n] = F::of(0.0);

    let mut bland = false;
    let mut degenerate = 0usize;
    for _ in 0..MAX_PIVOTS {
        // Entering column: most negative reduced cost, or (Bland) the smallest label.
        let mut c = usize::MAX;
        let mut best = -EPS;
        let mut best_label = u8::MAX;
        for j in 0..n {
            let d = t[m][j].hi();
            if bland {
                if d < -EPS && top[j] < best_label {
                    best_label = top[j];
                    c = j;
                }
            } else if d < best {
                best = d;
                c = j;
            }
        }
        if c == usize::MAX {
            break; // optimal
        }
        // Leaving row, by Harris' two-pass ratio test: first the largest step `theta_max`
        // that keeps every basic variable above -FEAS; then, among the rows whose ratio is
        // within it, the largest pivot element (Bland: the smallest label).
        let mut theta_max = f64::INFINITY;
        for i in 0..m {
            let e = t[i][c].hi();
            if e > EPS {
                let bound = (t[i][n].hi().max(0.0) + FEAS) / e;
                if bound < theta_max {
                    theta_max = bound;
                }
            }
        }
        let mut r = usize::MAX;
        let mut best_ratio = f64::INFINITY;
        let mut best_pivot = 0.0;
        for i in 0..m {
            let e = t[i][c].hi();
            if e > EPS {
                let ratio = t[i][n].hi().max(0.0) / e;
                if ratio <= theta_max
                    && (r == usize::MAX
                        || if bland {
                            left[i] < left[r]
                        } else {
                            e > best_pivot
                        })
                {
                    best_ratio = ratio;
                    best_pivot = e;
                    r = i;
                }
            }
        }
        if r == usize::MAX {
            // Unbounded: impossible for A > 0 in exact arithmetic.
            break;
        }
        if best_ratio <= TIE {
            degenerate += 1;
            if degenerate > 2 {
                bland = true;
            }
        }
        // A slightly infeasible pivot row would hand the entering variable a negative value,
        // amplified by a small pivot: shift it to the bound instead (a perturbation <= FEAS).
        if t[r][n].hi() < 0.0 {
            t[r][n] = F::of(0.0);
        }
        pivot(t, m, n, r, c);
        std::mem::swap(&mut top[c], &mut left[r]);
    }

    let iz = F::of(1.0) / t[m][n];
    for j in 0..n {
        let l = top[j];
        if l >= SLACK {
            sol.row[(l - SLACK) as usize] = (t[m][j] * iz).hi();
        }
    }
    for i in 0..m {
        let l = left[i];
        if l < SLACK {
            sol.col[l as usize] = (t[i][n] * iz).hi();
        }
    }
}

/// Exchange step on pivot `(r, c)` of the `(m + 1) x (n + 1)` condensed tableau.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn pivot<F: Scalar>(t: &mut [[F; T]; T], m: usize, n: usize, r: usize, c: usize) {
    let ip = F::of(1.0) / t[r][c];
    let mut pr = t[r];
    for x in pr.iter_mut().take(n + 1) {
        *x = *x * ip;
    }
    pr[c] = ip;
    for i in 0..=m {
        if i == r {
            continue;
        }
        let f = t[i][c];
        let row = &mut t[i];
        for j in 0..=n {
            row[j] = row[j] - f * pr[j];
        }
        row[c] = -(f * ip);
    }
    t[r] = pr;
}

/// A double-double number `hi + lo` (about 106 bits), for the fallback.
#[derive(Clone, Copy, Debug)]
struct Dd {
    hi: f64,
    lo: f64,
}

impl Dd {
    const ZERO: Dd = Dd { hi: 0.0, lo: 0.0 };
}

/// `a + b` as an exact pair (Knuth).
#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// `a + b` as a pair, for `|a| >= |b|` (Dekker).
#[inline]
fn quick_two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    Dd {
        hi: s,
        lo: b - (s - a),
    }
}

impl std::ops::Add for Dd {
    type Output = Dd;
    #[inline]
    fn add(self, b: Dd) -> Dd {
        let (s, e) = two_sum(self.hi, b.hi);
        let (t, f) = two_sum(self.lo, b.lo);
        let r = quick_two_sum(s, e + t);
        quick_two_sum(r.hi, r.lo + f)
    }
}

impl std::ops::Neg for Dd {
    type Output = Dd;
    #[inline]
    fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
}

impl std::ops::Sub for Dd {
    type Output = Dd;
    #[inline]
    fn sub(self, b: Dd) -> Dd {
        self + (-b)
    }
}

impl std::ops::Mul for Dd {
    type Output = Dd;
    #[inline]
    fn mul(self, b: Dd) -> Dd {
        let p = self.hi * b.hi;
        let e = self.hi.mul_add(b.hi, -p) + (self.hi * b.lo + self.lo * b.hi);
        quick_two_sum(p, e)
    }
}

impl std::ops::Div for Dd {
    type Output = Dd;
    #[inline]
    fn div(self, b: Dd) -> Dd {
        let q1 = self.hi / b.hi;
        let r = self - b * Dd::of(q1);
        let q2 = r.hi / b.hi;
        let r = r - b * Dd::of(q2);
        let q3 = r.hi / b.hi;
        quick_two_sum(q1, q2) + Dd::of(q3)
    }
}

impl Scalar for Dd {
    #[inline(always)]
    fn of(x: f64) -> Self {
        Dd { hi: x, lo: 0.0 }
    }
    #[inline(always)]
    fn hi(self) -> f64 {
        self.hi
    }
}

// ---------------------------------------------------------------------------------------
// Reference LP solver.
// ---------------------------------------------------------------------------------------

/// Reference: the LP solved with clarabel, any size.
///
/// Variables `(pi_1..pi_m, v)`, maximise `v` s.t. `sum_a pi_a B[a][o] >= v` for every column
/// `o`, `sum pi = 1`, `pi >= 0`, where `B = (M - min M) / (max M - min M)` (the game is
/// invariant under this positive affine map, which conditions the LP). The column strategy
/// is the normalised dual of the column constraints. Tiny negative probabilities are clamped
/// and both strategies renormalised; the returned value is the midpoint of the two security
/// levels `min_o (pi^T M)_o` and `max_a (M q)_a` of the cleaned strategies.
pub fn solve_lp(m: &[f64], rows: usize, cols: usize) -> Result<Solution, SolveError> {
    validate(m, rows, cols)?;
    let lo = m.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let range = if hi > lo { hi - lo } else { 1.0 };
    let inv = 1.0 / range;

    let nvar = rows + 1;
    let ncon = 1 + cols + rows;
    // A in CSC form; constraints A x + s = b, s in cones.
    // row 0:           sum_a pi_a = 1                      (zero cone)
    // row 1 + o:       -sum_a B[a][o] pi_a + v <= 0         (nonnegative cone)
    // row 1 + cols + a: -pi_a <= 0                          (nonnegative cone)
    let mut colptr = Vec::with_capacity(nvar + 1);
    let mut rowval = Vec::with_capacity(rows * (cols + 2) + cols);
    let mut nzval = Vec::with_capacity(rows * (cols + 2) + cols);
    colptr.push(0);
    for a in 0..rows {
        rowval.push(0);
        nzval.push(1.0);
        for o in 0..cols {
            let b = (m[a * cols + o] - lo) * inv;
            if b != 0.0 {
                rowval.push(1 + o);
                nzval.push(-b);
            }
        }
        rowval.push(1 + cols + a);
        nzval.push(-1.0);
        colptr.push(rowval.len());
    }
    for o in 0..cols {
        rowval.push(1 + o);
        nzval.push(1.0);
    }
    colptr.push(rowval.len());
    let a_mat = CscMatrix::new(ncon, nvar, colptr, rowval, nzval);
    let p_mat = CscMatrix::<f64>::zeros((nvar, nvar));
    let mut q = vec![0.0; nvar];
    q[rows] = -1.0;
    let mut b = vec![0.0; ncon];
    b[0] = 1.0;
    let cones = [
        SupportedConeT::ZeroConeT(1),
        SupportedConeT::NonnegativeConeT(cols + rows),
    ];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| SolveError::LpSetup(e.to_string()))?;
    let mut solver = DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, settings)
        .map_err(|e| SolveError::LpSetup(e.to_string()))?;
    solver.solve();
    let status = solver.solution.status;
    if status != SolverStatus::Solved {
        return Err(SolveError::LpStatus(format!("{status:?}")));
    }

    let mut row = solver.solution.x[..rows].to_vec();
    let mut col = solver.solution.z[1..1 + cols].to_vec();
    clean(&mut row);
    clean(&mut col);
    let (lower, upper) = security_levels(m, rows, cols, &row, &col);
    Ok(Solution {
        value: 0.5 * (lower + upper),
        row,
        col,
    })
}

/// `(min_o (pi^T M)_o, max_a (M q)_a)`: what `row` guarantees the maximiser and what `col`
/// concedes at most. Both strategies are optimal iff the two are equal.
pub fn security_levels(
    m: &[f64],
    rows: usize,
    cols: usize,
    row: &[f64],
    col: &[f64],
) -> (f64, f64) {
    let mut lower = f64::INFINITY;
    for o in 0..cols {
        let s: f64 = (0..rows).map(|a| row[a] * m[a * cols + o]).sum();
        lower = lower.min(s);
    }
    let mut upper = f64::NEG_INFINITY;
    for a in 0..rows {
        let s: f64 = (0..cols).map(|o| m[a * cols + o] * col[o]).sum();
        upper = upper.max(s);
    }
    (lower, upper)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    /// Asserts that `row`, `col` are distributions and optimal strategies with value `value`.
    fn certify(
        m: &[f64],
        rows: usize,
        cols: usize,
        value: f64,
        row: &[f64],
        col: &[f64],
        tol: f64,
    ) {
        assert_eq!(row.len(), rows);
        assert_eq!(col.len(), cols);
        for p in row.iter().chain(col) {
            assert!(
                *p >= -1e-12,
                "negative probability {p} in {m:?} ({rows}x{cols})"
            );
        }
        let (sr, sc): (f64, f64) = (row.iter().sum(), col.iter().sum());
        assert!((sr - 1.0).abs() <= 1e-9, "row sums to {sr}: {m:?}");
        assert!((sc - 1.0).abs() <= 1e-9, "col sums to {sc}: {m:?}");
        let (lower, upper) = security_levels(m, rows, cols, row, col);
        assert!(
            lower >= value - tol,
            "row strategy {row:?} guarantees {lower} < value {value} in {m:?} ({rows}x{cols})"
        );
        assert!(
            upper <= value + tol,
            "col strategy {col:?} concedes {upper} > value {value} in {m:?} ({rows}x{cols})"
        );
    }

    /// Solves with both solvers, certifies both, compares values; returns the fast solution.
    fn check(m: &[f64], rows: usize, cols: usize) -> SmallSolution {
        let fast = solve_small(m, rows, cols);
        certify(
            m,
            rows,
            cols,
            fast.value,
            &fast.row[..rows],
            &fast.col[..cols],
            1e-7,
        );
        assert!(fast.row[rows..].iter().all(|&x| x == 0.0));
        assert!(fast.col[cols..].iter().all(|&x| x == 0.0));
        let lp = solve_lp(m, rows, cols).unwrap_or_else(|e| panic!("{e} on {m:?} ({rows}x{cols})"));
        certify(m, rows, cols, lp.value, &lp.row, &lp.col, 1e-6);
        assert!(
            (fast.value - lp.value).abs() <= 1e-6,
            "fast {} vs lp {} on {m:?} ({rows}x{cols})",
            fast.value,
            lp.value
        );
        let via = solve(m, rows, cols).unwrap();
        assert_eq!(via, Solution::from_small(&fast, rows, cols));
        fast
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12
    }

    #[test]
    fn matching_pennies() {
        let s = check(&[1.0, -1.0, -1.0, 1.0], 2, 2);
        assert!(close(s.value, 0.0));
        assert!(close(s.row[0], 0.5) && close(s.row[1], 0.5));
        assert!(close(s.col[0], 0.5) && close(s.col[1], 0.5));
    }

    #[test]
    fn rock_paper_scissors() {
        let m = [0.0, -1.0, 1.0, 1.0, 0.0, -1.0, -1.0, 1.0, 0.0];
        let s = check(&m, 3, 3);
        assert!(close(s.value, 0.0), "{}", s.value);
        for k in 0..3 {
            assert!(
                close(s.row[k], 1.0 / 3.0) && close(s.col[k], 1.0 / 3.0),
                "{s:?}"
            );
        }
    }

    #[test]
    fn saddle_point() {
        // Row 1 / column 0 is a saddle: 3 is the minimum of its row and maximum of its column.
        let m = [1.0, 5.0, 2.0, 3.0, 4.0, 6.0, 0.0, 7.0, -1.0];
        let s = check(&m, 3, 3);
        assert_eq!(s.value, 3.0);
        assert_eq!(s.row, [0.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.col, [1.0, 0.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn symmetric_two_by_two() {
        let s = check(&[-9.0, 1.0, 1.0, -9.0], 2, 2);
        assert!(close(s.value, -4.0));
        assert!(close(s.row[0], 0.5) && close(s.row[1], 0.5));
        assert!(close(s.col[0], 0.5) && close(s.col[1], 0.5));
    }

    #[test]
    fn one_row() {
        let s = check(&[3.0, -2.0, 5.0, -2.0], 1, 4);
        assert_eq!(s.value, -2.0);
        assert_eq!(s.row[0], 1.0);
        assert!(s.col[1] == 1.0 || s.col[3] == 1.0);
    }

    #[test]
    fn one_column() {
        let s = check(&[3.0, -2.0, 5.0, 5.0, 1.0], 5, 1);
        assert_eq!(s.value, 5.0);
        assert_eq!(s.col[0], 1.0);
        assert!(s.row[2] == 1.0 || s.row[3] == 1.0);
    }

    #[test]
    fn one_by_one() {
        let s = check(&[-7.5], 1, 1);
        assert_eq!(s.value, -7.5);
        assert_eq!(s.row[0], 1.0);
        assert_eq!(s.col[0], 1.0);
    }

    #[test]
    fn all_equal() {
        let s = check(&[2.5; 9], 3, 3);
        assert_eq!(s.value, 2.5);
        let s = check(&[0.0; 25], 5, 5);
        assert_eq!(s.value, 0.0);
    }

    #[test]
    fn dominated_row() {
        // Row 2 is dominated by row 0; the rest is matching pennies shifted by 1.
        let m = [2.0, 0.0, 0.0, 2.0, 1.5, -1.0];
        let s = check(&m, 3, 2);
        assert!(close(s.value, 1.0), "{}", s.value);
        assert!(close(s.row[2], 0.0));
        assert!(close(s.row[0], 0.5) && close(s.row[1], 0.5));
        assert!(close(s.col[0], 0.5) && close(s.col[1], 0.5));
    }

    #[test]
    fn degenerate_cases() {
        // Many ties and zero ratios.
        let cases: &[(&[f64], usize, usize)] = &[
            (&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], 3, 3),
            (&[0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0], 3, 3),
            (&[1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0], 2, 4),
            (&[1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0], 4, 2),
            (&[1.0, -1.0, 1.0, -1.0, -1.0, 1.0, -1.0, 1.0], 2, 4),
            (
                &[
                    0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.0,
                ],
                4,
                4,
            ),
        ];
        for &(m, r, c) in cases {
            check(m, r, c);
        }
    }

    const FAMILIES: usize = 8;

    /// Near-singular games that once broke the simplex (a ratio-test tie tolerance that did
    /// not scale with the pivot; an infeasible pivot row divided by a tiny pivot).
    #[test]
    fn near_singular_regressions() {
        let cases: &[(&[f64], usize, usize)] = &[
            (
                &[
                    -1.0,
                    1.0,
                    -1.0,
                    0.999999999,
                    -0.999999999,
                    -1.000000001,
                    0.999999999,
                    -1.000000001,
                    1e-9,
                    1.000000001,
                    -1.0,
                    -1.0,
                    -1.0,
                    -0.999999999,
                    1.0,
                    1.0,
                    1e-9,
                    1e-9,
                    1e-9,
                    0.0,
                ],
                4,
                5,
            ),
            (
                &[
                    1.000001, 0.999998, -1.000001, 1e-6, 0.0, 1.000001, 1.000001, 1.0,
                ],
                4,
                2,
            ),
            (
                &[
                    -1.0, 1.0, -0.999999, 0.0, -0.999998, -2e-6, 1.000001, 0.0, -1e-6, 1.000002,
                    -1e-6, 0.0, 1.000002, -1e-6, 0.0,
                ],
                5,
                3,
            ),
        ];
        for &(m, r, c) in cases {
            let s = check(m, r, c);
            // Far tighter than `check`: the certificate tolerance of `solve_small` itself.
            let (lower, upper) = security_levels(m, r, c, &s.row[..r], &s.col[..c]);
            assert!(upper - lower <= 1e-9, "gap {} on {m:?}", upper - lower);
        }
    }

    /// The double-double fallback on its own solves near-singular games.
    #[test]
    fn fallback_alone() {
        let mut rng = Pcg64Mcg::seed_from_u64(99);
        for _ in 0..2000 {
            let rows = rng.random_range(2..=MAX_ACTIONS);
            let cols = rng.random_range(2..=MAX_ACTIONS);
            let m = random_matrix(&mut rng, 6, rows, cols);
            let lo = m.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if hi == lo {
                continue;
            }
            let bad = SmallSolution {
                value: 0.0,
                row: [0.0; MAX_ACTIONS],
                col: [0.0; MAX_ACTIONS],
            };
            let s = fallback(
                &m,
                rows,
                cols,
                lo,
                hi - lo,
                bad,
                (f64::NEG_INFINITY, f64::INFINITY),
            );
            certify(
                &m,
                rows,
                cols,
                s.value,
                &s.row[..rows],
                &s.col[..cols],
                1e-9 * (hi - lo),
            );
        }
    }

    /// A random matrix from one of several families, entries in [-10, 10].
    fn random_matrix(rng: &mut Pcg64Mcg, family: usize, rows: usize, cols: usize) -> Vec<f64> {
        let n = rows * cols;
        let mut m: Vec<f64> = match family {
            // Q-values.
            0 => (0..n).map(|_| rng.random_range(-10.0..=10.0)).collect(),
            // Small integers: many ties.
            1 => (0..n).map(|_| rng.random_range(-2i32..=2) as f64).collect(),
            // Binary.
            2 => (0..n).map(|_| rng.random_range(0i32..=1) as f64).collect(),
            // All equal.
            3 => vec![rng.random_range(-10i32..=10) as f64; n],
            // Q-values rounded to halves.
            4 => (0..n)
                .map(|_| (rng.random_range(-10.0f64..=10.0) * 2.0).round() / 2.0)
                .collect(),
            // Tiny scale.
            5 => (0..n).map(|_| rng.random_range(-1e-3..=1e-3)).collect(),
            // Near ties: small integers plus tiny perturbations (converging Q-values).
            6 => {
                let scale = [1e-6, 1e-9, 1e-12, 1e-15][rng.random_range(0..4usize)];
                (0..n)
                    .map(|_| {
                        rng.random_range(-1i32..=1) as f64
                            + scale * rng.random_range(-2i32..=2) as f64
                    })
                    .collect()
            }
            // Sparse: mostly zero, a few +-1 (typical terminal rewards).
            _ => (0..n)
                .map(|_| match rng.random_range(0u32..6) {
                    0 => 1.0,
                    1 => -1.0,
                    _ => 0.0,
                })
                .collect(),
        };
        // Degenerate structure on top.
        match rng.random_range(0u32..4) {
            // Duplicate a row.
            0 if rows > 1 => {
                let (s, d) = (rng.random_range(0..rows), rng.random_range(0..rows));
                for o in 0..cols {
                    m[d * cols + o] = m[s * cols + o];
                }
            }
            // Duplicate a column.
            1 if cols > 1 => {
                let (s, d) = (rng.random_range(0..cols), rng.random_range(0..cols));
                for a in 0..rows {
                    m[a * cols + d] = m[a * cols + s];
                }
            }
            // Dominated row: copy of another, lowered in some entries.
            2 if rows > 1 => {
                let (s, d) = (rng.random_range(0..rows), rng.random_range(0..rows));
                for o in 0..cols {
                    let drop = if rng.random_range(0u32..2) == 0 {
                        0.0
                    } else {
                        1.0
                    };
                    m[d * cols + o] = (m[s * cols + o] - drop).max(-10.0);
                }
            }
            _ => {}
        }
        m
    }

    /// What `run_random` saw of one family's games.
    #[derive(Clone, Copy, Debug, Default)]
    struct Fallbacks {
        /// Games that reached the simplex: no pure saddle point and not `2 x 2`.
        simplex: usize,
        /// Games whose fast result failed its certificate, so the double-double ran.
        fallback: usize,
    }

    /// Whether `m` reaches the simplex in `solve_small`: no pure saddle point (maximin <
    /// minimax) and not `2 x 2` (a closed form).
    fn reaches_simplex(m: &[f64], rows: usize, cols: usize) -> bool {
        let maximin = (0..rows)
            .map(|a| {
                m[a * cols..(a + 1) * cols]
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let minimax = (0..cols)
            .map(|o| {
                (0..rows)
                    .map(|a| m[a * cols + o])
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .fold(f64::INFINITY, f64::min);
        maximin < minimax && (rows, cols) != (2, 2)
    }

    /// Whether `solve_small` runs the fallback on `m`. `FALLBACKS` is shared by every test
    /// of the binary, and the others run at the same time (`fallback_alone` alone calls the
    /// fallback 2,000 times), so one solve that moves it proves nothing: a game counts only
    /// if each of three solves in a row moved it. The fallback is deterministic, so a game
    /// that takes it moves the counter every time; another test would have to land a
    /// fallback inside each of three windows of a microsecond or so.
    fn falls_back(m: &[f64], rows: usize, cols: usize) -> bool {
        (0..3).all(|_| {
            let before = FALLBACKS[0].load(std::sync::atomic::Ordering::Relaxed);
            std::hint::black_box(solve_small(m, rows, cols));
            FALLBACKS[0].load(std::sync::atomic::Ordering::Relaxed) != before
        })
    }

    /// Checks `count` random games of all families against clarabel; returns, per family,
    /// how many reached the simplex and how many of those needed the fallback.
    fn run_random(seed: u64, count: usize) -> [Fallbacks; FAMILIES] {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let mut seen = [Fallbacks::default(); FAMILIES];
        for k in 0..count {
            let rows = rng.random_range(1..=MAX_ACTIONS);
            let cols = rng.random_range(1..=MAX_ACTIONS);
            let family = k % FAMILIES;
            let m = random_matrix(&mut rng, family, rows, cols);
            check(&m, rows, cols);
            let simplex = reaches_simplex(&m, rows, cols);
            let fallback = falls_back(&m, rows, cols);
            assert!(
                simplex || !fallback,
                "a game with a saddle point or a closed form fell back: {m:?} ({rows}x{cols})"
            );
            seen[family].simplex += usize::from(simplex);
            seen[family].fallback += usize::from(fallback);
        }
        seen
    }

    /// Random games of every family agree with clarabel, and the double-double fallback
    /// stays the exception it is meant to be.
    ///
    /// The fast simplex runs in `f64` on a tableau with entries in `[1, 2]`, a handful of
    /// pivots, so its strategies carry rounding errors of about `1e-16` times the condition
    /// of the final basis; the certificate only sends a game to the fallback when the gap
    /// of the two security levels exceeds `1e-10` of the range, which needs a basis whose
    /// condition exceeds about `1e6`. Random games are that ill-conditioned only when their
    /// entries nearly tie, which is what family 6 (integers plus perturbations of `1e-6` to
    /// `1e-15`) is built to do. So: in the other families fewer than 1 in 100 of the games
    /// that reach the simplex fall back (none did, over four seeds); in family 6 fewer than
    /// 1 in 20 (4 to 10 of about 720, over four seeds), and at least one does, so that the
    /// fallback is reached through `solve_small`; family 3 (all entries equal) always has a
    /// saddle point and never reaches the simplex. A fast path that always failed its
    /// certificate would send every game that reaches the simplex to the fallback, and each
    /// family but 3 has over a hundred of those.
    #[test]
    fn random_against_clarabel() {
        // 16,000 games, 2,000 of each family.
        let seen = run_random(0x5eed_2010, 16_000);
        eprintln!("games that reached the simplex, and fell back, by family: {seen:?}");
        for (family, f) in seen.iter().enumerate() {
            if family == 3 {
                assert_eq!(
                    f.simplex, 0,
                    "all-equal games have a saddle point: {seen:?}"
                );
                continue;
            }
            assert!(
                f.simplex >= 100,
                "family {family}: too few games reached the simplex to say anything: {seen:?}"
            );
            let (most, of) = if family == 6 { (1, 20) } else { (1, 100) };
            assert!(
                f.fallback * of < f.simplex * most,
                "family {family}: {} of {} games that reached the simplex fell back, \
                 {most} in {of} at most: {seen:?}",
                f.fallback,
                f.simplex
            );
        }
        assert!(
            seen[6].fallback > 0,
            "no near tie reached the fallback, so this says nothing of it: {seen:?}"
        );
    }

    /// Larger games go through clarabel in `solve`.
    #[test]
    fn large_games_use_lp() {
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        for &(rows, cols) in &[(6, 6), (8, 3), (2, 9), (12, 12)] {
            let m: Vec<f64> = (0..rows * cols)
                .map(|_| rng.random_range(-10.0..=10.0))
                .collect();
            let s = solve(&m, rows, cols).unwrap();
            certify(&m, rows, cols, s.value, &s.row, &s.col, 1e-6);
        }
        // Rock-paper-scissors with each action duplicated: 6 x 6.
        let rps = [0.0, -1.0, 1.0, 1.0, 0.0, -1.0, -1.0, 1.0, 0.0];
        let m: Vec<f64> = (0..36)
            .map(|k| rps[(k / 6 % 3) * 3 + (k % 6) % 3])
            .collect();
        let s = solve(&m, 6, 6).unwrap();
        assert!(s.value.abs() <= 1e-7);
        certify(&m, 6, 6, s.value, &s.row, &s.col, 1e-6);
    }

    #[test]
    fn solve_rejects_bad_input() {
        assert_eq!(
            solve(&[], 0, 3),
            Err(SolveError::Empty { rows: 0, cols: 3 })
        );
        assert_eq!(
            solve(&[], 2, 0),
            Err(SolveError::Empty { rows: 2, cols: 0 })
        );
        assert_eq!(
            solve(&[1.0, 2.0, 3.0], 2, 2),
            Err(SolveError::DimensionMismatch {
                rows: 2,
                cols: 2,
                expected: 4,
                got: 3
            })
        );
        assert!(matches!(
            solve(&[1.0; 3], usize::MAX, 2),
            Err(SolveError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            solve(&[1.0, f64::NAN, 0.0, 1.0], 2, 2),
            Err(SolveError::NonFinite { row: 0, col: 1, .. })
        ));
        assert!(matches!(
            solve(&[1.0, 0.0, f64::INFINITY, 1.0], 2, 2),
            Err(SolveError::NonFinite { row: 1, col: 0, .. })
        ));
        assert!(matches!(
            solve_lp(&[f64::NAN; 49], 7, 7),
            Err(SolveError::NonFinite { .. })
        ));
        assert!(matches!(solve_lp(&[], 0, 0), Err(SolveError::Empty { .. })));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        #[test]
        fn prop_fast_matches_lp(
            (rows, cols, m) in (1..=MAX_ACTIONS, 1..=MAX_ACTIONS).prop_flat_map(|(r, c)| {
                (Just(r), Just(c), prop::collection::vec(
                    prop_oneof![(-3i32..=3).prop_map(f64::from), -10.0f64..=10.0], r * c))
            })
        ) {
            check(&m, rows, cols);
        }
    }
}
