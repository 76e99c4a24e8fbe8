//! Bradley-Terry ratings for a two-role game with a continuous payoff.
//!
//! An episode is a game between a defender and an invader. The defender *wins* it when its
//! terminal distance exceeds the mean distance that exact Nash play reaches from the start
//! (the threshold), the invader wins when it is below, and a tie counts half to each
//! (distances are integers, so ties are common when the threshold is one). Defender `a`
//! beats invader `b` with probability `sigmoid(d_a - v_b)`: `d` are the defender ratings,
//! `v` the invader ratings, both in logits, higher is better in each role.
//!
//! The ratings are the maximum a posteriori estimate under an independent normal prior
//! `N(0, PRIOR_SD^2)` on every rating: without it, a side that wins every episode (the
//! Nash defender against a random invader, say) would have an infinite estimate, and the
//! common level of the two roles would be unidentified. The prior is weak: with a few
//! hundred episodes a pairing, the data decide.
//!
//! Only differences `d_a - v_b` are identified: adding one constant to every rating of
//! both roles changes no probability. The prior settles that constant so that all
//! ratings sum to zero (the likelihood is flat along it, so the prior's pull is the only
//! one), and the standard errors are taken in the same gauge: the covariance is the
//! inverse of the negative Hessian of the log posterior at the estimate (the Laplace
//! approximation), projected onto the ratings that sum to zero. So a rating's standard
//! error says how well it is known relative to the others, not the arbitrary level.

/// The prior's standard deviation, in logits.
pub const PRIOR_SD: f64 = 3.0;

/// The results of one pairing: `defender_wins` (ties count half) out of `total`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Game {
    /// The defending entrant.
    pub defender: usize,
    /// The invading entrant.
    pub invader: usize,
    /// The defender's wins, ties counting half.
    pub defender_wins: f64,
    /// Episodes.
    pub total: f64,
}

/// Fitted ratings, by entrant.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// Defender ratings.
    pub defender: Vec<f64>,
    /// Invader ratings.
    pub invader: Vec<f64>,
    /// Standard errors of the defender ratings.
    pub defender_se: Vec<f64>,
    /// Standard errors of the invader ratings.
    pub invader_se: Vec<f64>,
    /// Newton steps taken.
    pub iterations: usize,
}

fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// `log(sigmoid(x))`, stable for large `|x|`.
fn log_sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        -(-x).exp().ln_1p()
    } else {
        x - x.exp().ln_1p()
    }
}

/// The log posterior (up to a constant) at `theta` = defenders then invaders.
fn objective(n: usize, games: &[Game], theta: &[f64]) -> f64 {
    let mut f = -theta.iter().map(|t| t * t).sum::<f64>() / (2.0 * PRIOR_SD * PRIOR_SD);
    for g in games {
        let x = theta[g.defender] - theta[n + g.invader];
        f += g.defender_wins * log_sigmoid(x) + (g.total - g.defender_wins) * log_sigmoid(-x);
    }
    f
}

/// Fits the ratings of `n` entrants in both roles; `None` when there are no games.
pub fn fit(n: usize, games: &[Game]) -> Option<Fit> {
    if n == 0 || games.iter().all(|g| g.total <= 0.0) {
        return None;
    }
    let m = 2 * n;
    let mut theta = vec![0.0; m];
    let mut iterations = 0;
    let mut hessian = vec![0.0; m * m];
    loop {
        // Gradient and negative Hessian of the log posterior.
        let mut grad: Vec<f64> = theta.iter().map(|t| -t / (PRIOR_SD * PRIOR_SD)).collect();
        hessian.fill(0.0);
        for k in 0..m {
            hessian[k * m + k] = 1.0 / (PRIOR_SD * PRIOR_SD);
        }
        for g in games {
            let (a, b) = (g.defender, n + g.invader);
            let p = sigmoid(theta[a] - theta[b]);
            let r = g.defender_wins - g.total * p;
            grad[a] += r;
            grad[b] -= r;
            let w = g.total * p * (1.0 - p);
            hessian[a * m + a] += w;
            hessian[b * m + b] += w;
            hessian[a * m + b] -= w;
            hessian[b * m + a] -= w;
        }
        if iterations >= 100 || grad.iter().all(|g| g.abs() < 1e-10) {
            break;
        }
        iterations += 1;
        let step = solve_spd(&hessian, &grad, m)?;
        // Backtracking keeps every step an ascent (the posterior is strictly concave).
        let before = objective(n, games, &theta);
        let mut scale = 1.0;
        loop {
            let next: Vec<f64> = theta
                .iter()
                .zip(&step)
                .map(|(t, s)| t + scale * s)
                .collect();
            if objective(n, games, &next) >= before - 1e-12 || scale < 1e-6 {
                theta = next;
                break;
            }
            scale *= 0.5;
        }
        if step.iter().all(|s| (scale * s).abs() < 1e-12) {
            break;
        }
    }
    let cov = inverse(&hessian, m)?;
    // Project onto sum-zero ratings: C' = P C P with P = I - 11'/m, whose diagonal is
    // C_kk - 2 mean_j C_kj + mean_jl C_jl.
    let row_means: Vec<f64> = (0..m)
        .map(|k| cov[k * m..(k + 1) * m].iter().sum::<f64>() / m as f64)
        .collect();
    let grand = row_means.iter().sum::<f64>() / m as f64;
    let se: Vec<f64> = (0..m)
        .map(|k| {
            (cov[k * m + k] - 2.0 * row_means[k] + grand)
                .max(0.0)
                .sqrt()
        })
        .collect();
    Some(Fit {
        defender: theta[..n].to_vec(),
        invader: theta[n..].to_vec(),
        defender_se: se[..n].to_vec(),
        invader_se: se[n..].to_vec(),
        iterations,
    })
}

/// The Cholesky factor `L` (row-major, lower) of a symmetric positive definite matrix.
fn cholesky(a: &[f64], m: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; m * m];
    for i in 0..m {
        for j in 0..=i {
            let mut s = a[i * m + j];
            for k in 0..j {
                s -= l[i * m + k] * l[j * m + k];
            }
            if i == j {
                if s <= 0.0 {
                    return None;
                }
                l[i * m + i] = s.sqrt();
            } else {
                l[i * m + j] = s / l[j * m + j];
            }
        }
    }
    Some(l)
}

fn solve_with(l: &[f64], b: &[f64], m: usize) -> Vec<f64> {
    let mut y = b.to_vec();
    for i in 0..m {
        for k in 0..i {
            y[i] -= l[i * m + k] * y[k];
        }
        y[i] /= l[i * m + i];
    }
    for i in (0..m).rev() {
        for k in i + 1..m {
            y[i] -= l[k * m + i] * y[k];
        }
        y[i] /= l[i * m + i];
    }
    y
}

fn solve_spd(a: &[f64], b: &[f64], m: usize) -> Option<Vec<f64>> {
    Some(solve_with(&cholesky(a, m)?, b, m))
}

/// The inverse of a symmetric positive definite matrix (row-major).
fn inverse(a: &[f64], m: usize) -> Option<Vec<f64>> {
    let l = cholesky(a, m)?;
    let mut out = vec![0.0; m * m];
    for k in 0..m {
        let mut e = vec![0.0; m];
        e[k] = 1.0;
        for (j, v) in solve_with(&l, &e, m).into_iter().enumerate() {
            out[j * m + k] = v;
        }
    }
    Some(out)
}
