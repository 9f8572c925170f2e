//! Levenberg-Marquardt over normal equations: the one driver of the circle and cylinder fits.
//!
//! The caller gives the normal equations at a parameter vector x: `(JᵀJ, Jᵀr, Σr²)`. Each step
//! solves `(JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr`; a step that lowers the cost is taken and λ shrinks
//! (×0.3), otherwise λ grows (×10). It stops when the relative decrease is below `tol`, after
//! `max_iter` steps, when λ exceeds 1e12 or when the damped system is singular.

use nalgebra::{Const, DimMin, SMatrix, SVector};

/// Starting damping.
const LAMBDA0: f64 = 1e-3;

/// `(JᵀJ, Jᵀr, Σr²)` at one parameter vector.
pub type Normal<const N: usize> = (SMatrix<f64, N, N>, SVector<f64, N>, f64);

/// Minimises from `x`; returns the last accepted parameters and their cost Σr².
pub fn minimise<const N: usize>(
    mut x: SVector<f64, N>,
    max_iter: usize,
    tol: f64,
    normal: impl Fn(&SVector<f64, N>) -> Normal<N>,
) -> (SVector<f64, N>, f64)
where
    Const<N>: DimMin<Const<N>, Output = Const<N>>,
{
    let mut lambda = LAMBDA0;
    let (mut jtj, mut jtr, mut cost) = normal(&x);
    for _ in 0..max_iter {
        let mut damped = jtj;
        for k in 0..N {
            damped[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
        }
        let Some(step) = damped.lu().solve(&(-jtr)) else {
            break;
        };
        let cand = x + step;
        // a step too small to change x (bit for bit) would evaluate to the same cost: it is
        // rejected without evaluating it
        let same = cand.iter().zip(x.iter()).all(|(a, b)| a.to_bits() == b.to_bits());
        let (j2, r2, c2) = if same { (jtj, jtr, cost) } else { normal(&cand) };
        if c2 < cost {
            let done = (cost - c2) <= tol * cost.max(1e-30);
            (x, jtj, jtr, cost) = (cand, j2, r2, c2);
            lambda = (lambda * 0.3).max(1e-12);
            if done {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    (x, cost)
}
