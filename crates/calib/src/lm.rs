//! Levenberg–Marquardt for block-sparse least squares with numerical Jacobians.
//!
//! A calibration problem is a sum over blocks (a view, a robot station) whose residuals depend
//! on a few parameters each (the camera's and that view's pose). Each block's Jacobian is
//! taken by central differences over its own parameters only, and the normal equations are
//! accumulated block by block, so a problem of 50 views costs 50 small Jacobians rather than
//! one dense one. The damping is Marquardt's (`λ diag(JᵀJ)`), so that parameters of very
//! different scales (focal lengths in pixels, distortion coefficients) are damped alike.

use nalgebra::{DMatrix, DVector};

/// A least-squares problem split into blocks of residuals.
pub(crate) trait Problem {
    /// Number of blocks.
    fn blocks(&self) -> usize;
    /// The indices of the parameters block `b` depends on.
    fn block_params(&self, b: usize, out: &mut Vec<usize>);
    /// Block `b`'s residuals at `params` (the full vector), appended to `out`.
    fn block_residuals(&self, b: usize, params: &[f64], out: &mut Vec<f64>);
}

/// The solver's outcome.
#[derive(Debug, Clone)]
pub(crate) struct Solution {
    /// The parameters at the minimum.
    pub params: Vec<f64>,
    /// Sum of squared residuals.
    pub cost: f64,
    /// Number of residuals.
    pub residuals: usize,
    /// `(JᵀJ)⁻¹` over the free parameters (in the order of `free`), when invertible.
    pub covariance: Option<DMatrix<f64>>,
    /// The free parameters' indices.
    pub free: Vec<usize>,
}

/// The full residual vector.
pub(crate) fn residuals<P: Problem>(p: &P, params: &[f64]) -> Vec<f64> {
    let mut r = Vec::new();
    for b in 0..p.blocks() {
        p.block_residuals(b, params, &mut r);
    }
    r
}

fn cost<P: Problem>(p: &P, params: &[f64]) -> f64 {
    let r = residuals(p, params);
    if r.iter().all(|v| v.is_finite()) {
        r.iter().map(|v| v * v).sum()
    } else {
        f64::INFINITY
    }
}

/// `JᵀJ` and `Jᵀr` over the free parameters (`slot[i]` is parameter i's row, or `usize::MAX`).
fn normal_equations<P: Problem>(p: &P, params: &[f64], slot: &[usize], n: usize) -> (DMatrix<f64>, DVector<f64>) {
    let mut jtj = DMatrix::zeros(n, n);
    let mut jtr = DVector::zeros(n);
    let mut idx = Vec::new();
    let mut r0 = Vec::new();
    let mut rp = Vec::new();
    let mut rm = Vec::new();
    let mut x = params.to_vec();
    for b in 0..p.blocks() {
        idx.clear();
        p.block_params(b, &mut idx);
        idx.retain(|&i| slot[i] != usize::MAX);
        r0.clear();
        p.block_residuals(b, params, &mut r0);
        let m = r0.len();
        if m == 0 {
            continue;
        }
        // Columns of this block's Jacobian by central differences.
        let mut cols: Vec<Vec<f64>> = Vec::with_capacity(idx.len());
        for &i in &idx {
            let h = 1e-6 * params[i].abs().max(1e-2);
            x[i] = params[i] + h;
            rp.clear();
            p.block_residuals(b, &x, &mut rp);
            x[i] = params[i] - h;
            rm.clear();
            p.block_residuals(b, &x, &mut rm);
            x[i] = params[i];
            cols.push(rp.iter().zip(&rm).map(|(a, c)| (a - c) / (2.0 * h)).collect());
        }
        for (a, &ia) in idx.iter().enumerate() {
            let sa = slot[ia];
            jtr[sa] += cols[a].iter().zip(&r0).map(|(j, r)| j * r).sum::<f64>();
            for (c, &ic) in idx.iter().enumerate().skip(a) {
                let sc = slot[ic];
                let v: f64 = cols[a].iter().zip(&cols[c]).map(|(u, w)| u * w).sum();
                jtj[(sa, sc)] += v;
                if sa != sc {
                    jtj[(sc, sa)] += v;
                }
            }
        }
    }
    (jtj, jtr)
}

/// Minimises the sum of squared residuals over the parameters not marked `fixed`.
pub(crate) fn minimize<P: Problem>(p: &P, start: &[f64], fixed: &[bool], max_iterations: usize) -> Solution {
    let free: Vec<usize> = (0..start.len()).filter(|&i| !fixed.get(i).copied().unwrap_or(false)).collect();
    let mut slot = vec![usize::MAX; start.len()];
    for (k, &i) in free.iter().enumerate() {
        slot[i] = k;
    }
    let n = free.len();
    let mut x = start.to_vec();
    let mut c = cost(p, &x);
    let mut lambda = 1e-3;
    for _ in 0..max_iterations {
        let (jtj, jtr) = normal_equations(p, &x, &slot, n);
        let mut improved = false;
        for _ in 0..12 {
            let mut a = jtj.clone();
            for k in 0..n {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = chol.solve(&(-&jtr));
            let mut y = x.clone();
            for (k, &i) in free.iter().enumerate() {
                y[i] += delta[k];
            }
            let cy = cost(p, &y);
            if cy < c {
                let gain = (c - cy) / c.max(1e-300);
                let step = delta.norm() / (free.iter().map(|&i| x[i] * x[i]).sum::<f64>().sqrt() + 1e-12);
                x = y;
                c = cy;
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                if gain < 1e-12 || step < 1e-12 {
                    return finish(p, x, c, free, &slot);
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    finish(p, x, c, free, &slot)
}

fn finish<P: Problem>(p: &P, x: Vec<f64>, cost: f64, free: Vec<usize>, slot: &[usize]) -> Solution {
    let (jtj, _) = normal_equations(p, &x, slot, free.len());
    let covariance = jtj.try_inverse().filter(|m| m.iter().all(|v| v.is_finite()));
    let residuals = residuals(p, &x).len();
    Solution { params: x, cost, residuals, covariance, free }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fits y = a exp(b t) in blocks of 5 samples.
    struct Exp {
        t: Vec<f64>,
        y: Vec<f64>,
    }

    impl Problem for Exp {
        fn blocks(&self) -> usize {
            self.t.len() / 5
        }
        fn block_params(&self, _b: usize, out: &mut Vec<usize>) {
            out.extend([0, 1]);
        }
        fn block_residuals(&self, b: usize, p: &[f64], out: &mut Vec<f64>) {
            for k in b * 5..b * 5 + 5 {
                out.push(p[0] * (p[1] * self.t[k]).exp() - self.y[k]);
            }
        }
    }

    #[test]
    fn fits_an_exponential() {
        let t: Vec<f64> = (0..40).map(|k| k as f64 * 0.1).collect();
        let y = t.iter().map(|t| 2.5 * (-0.7 * t).exp()).collect();
        let s = minimize(&Exp { t, y }, &[1.0, 0.0], &[false, false], 100);
        assert!((s.params[0] - 2.5).abs() < 1e-8 && (s.params[1] + 0.7).abs() < 1e-8, "{:?}", s.params);
        assert!(s.cost < 1e-16);
        // A fixed parameter stays where it was.
        let t: Vec<f64> = (0..40).map(|k| k as f64 * 0.1).collect();
        let y = t.iter().map(|t| 2.5 * (-0.7 * t).exp()).collect();
        let s = minimize(&Exp { t, y }, &[2.5, 0.0], &[true, false], 100);
        assert_eq!(s.params[0], 2.5);
        assert!((s.params[1] + 0.7).abs() < 1e-8);
    }
}
