//! The forward pass: roll the dynamics out under a control law, clamping every control into
//! its box at the state actually reached.

use super::problem::Problem;
use nalgebra::{SMatrix, SVector};

/// Rolls out `u_k = u_nom_k + alpha kff_k + K_k (x_k - x_nom_k)`, clamped into the box at x_k,
/// into `x_out`/`u_out`; returns the total cost (infinite if the rollout diverges).
#[allow(clippy::too_many_arguments)]
pub fn rollout_with_law<P, const NX: usize, const NU: usize>(
    problem: &P,
    alpha: f64,
    x_nom: &[SVector<f64, NX>],
    u_nom: &[SVector<f64, NU>],
    kff: &[SVector<f64, NU>],
    gains: &[SMatrix<f64, NU, NX>],
    x_out: &mut [SVector<f64, NX>],
    u_out: &mut [SVector<f64, NU>],
) -> f64
where
    P: Problem<NX, NU> + ?Sized,
{
    let n = u_nom.len();
    x_out[0] = problem.initial_state();
    let mut cost = 0.0;
    for k in 0..n {
        let x = x_out[k];
        let raw = u_nom[k] + kff[k] * alpha + gains[k] * (x - x_nom[k]);
        let u = problem.clamp_control(k, &x, &raw);
        u_out[k] = u;
        cost += problem.running_cost(k, &x, &u);
        x_out[k + 1] = problem.step(k, &x, &u);
        if !cost.is_finite() {
            return f64::INFINITY;
        }
    }
    let total = cost + problem.terminal_cost(&x_out[n]);
    if total.is_finite() {
        total
    } else {
        f64::INFINITY
    }
}

/// Rolls out open-loop controls `u`, clamped into their boxes (written back into `u`).
pub fn rollout_open_loop<P, const NX: usize, const NU: usize>(
    problem: &P,
    u: &mut [SVector<f64, NU>],
    x_out: &mut [SVector<f64, NX>],
) -> f64
where
    P: Problem<NX, NU> + ?Sized,
{
    let n = u.len();
    x_out[0] = problem.initial_state();
    let mut cost = 0.0;
    for k in 0..n {
        let x = x_out[k];
        u[k] = problem.clamp_control(k, &x, &u[k]);
        cost += problem.running_cost(k, &x, &u[k]);
        x_out[k + 1] = problem.step(k, &x, &u[k]);
    }
    let total = cost + problem.terminal_cost(&x_out[n]);
    if total.is_finite() {
        total
    } else {
        f64::INFINITY
    }
}
