//! `Q`'s expansion through eq. (12)'s Jacobians with their zeros and ones dropped: the
//! backward pass's hot path for the PE hybrid problem (docs/model.md §8). The dense products
//! cost about 150 multiply-adds a step; written out they cost about 60.

use crate::cost::DiagonalDerivs;
use crate::ilqg::QExpansion;
use crate::model::JacobianEntries;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

/// The expansion of one step (see [`JacobianEntries`] for the Jacobians' layout).
#[inline(always)]
pub fn q_expansion(
    e: &JacobianEntries,
    l: &DiagonalDerivs,
    vx: &Vector3<f64>,
    vxx: &Matrix3<f64>,
) -> QExpansion<3, 2> {
    let JacobianEntries {
        dt: h,
        a,
        b,
        c,
        d,
        k,
        beta,
    } = *e;
    let v = |i: usize, j: usize| vxx[(i, j)];
    // W = Vxx fx, column by column: fx's columns are [1 a 0], [h b 0], [0 c 1].
    let w = [
        [
            v(0, 0) + a * v(0, 1),
            v(1, 0) + a * v(1, 1),
            v(2, 0) + a * v(2, 1),
        ],
        [
            h * v(0, 0) + b * v(0, 1),
            h * v(1, 0) + b * v(1, 1),
            h * v(2, 0) + b * v(2, 1),
        ],
        [
            c * v(0, 1) + v(0, 2),
            c * v(1, 1) + v(1, 2),
            c * v(2, 1) + v(2, 2),
        ],
    ];
    // fx' W: row i of fx' is fx's column i.
    let fxt = |col: &[f64; 3], i: usize| match i {
        0 => col[0] + a * col[1],
        1 => h * col[0] + b * col[1],
        _ => c * col[1] + col[2],
    };
    let qxx = Matrix3::from_fn(|i, j| fxt(&w[j], i) + if i == j { l.lxx[i] } else { 0.0 });
    // fu's columns are [0 d beta] and [0 k 0].
    let qux = Matrix2x3::from_fn(|i, j| {
        if i == 0 {
            d * w[j][1] + beta * w[j][2]
        } else {
            k * w[j][1]
        }
    });
    let vfu0 = [
        d * v(0, 1) + beta * v(0, 2),
        d * v(1, 1) + beta * v(1, 2),
        d * v(2, 1) + beta * v(2, 2),
    ];
    let q01 = k * vfu0[1];
    let quu = Matrix2::new(
        l.luu[0] + d * vfu0[1] + beta * vfu0[2],
        q01,
        q01,
        l.luu[1] + k * k * v(1, 1),
    );
    QExpansion {
        qx: l.lx + Vector3::new(vx[0] + a * vx[1], h * vx[0] + b * vx[1], c * vx[1] + vx[2]),
        qu: l.lu + Vector2::new(d * vx[1] + beta * vx[2], k * vx[1]),
        qxx,
        quu,
        qux,
        fu_fu: Matrix2::new(d * d + beta * beta, d * k, d * k, k * k),
        fu_fx: Matrix2x3::new(d * a, d * b, d * c + beta, k * a, k * b, k * c),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::{TrackingCost, Weights};
    use crate::ilqg::StepDerivs;
    use crate::model::params::{GravitySign, PamTorqueTiming};
    use crate::model::{Control, HybridDynamics, ModelParams, State};

    #[test]
    fn equals_the_dense_expansion_in_every_regime() {
        let mut variants = vec![ModelParams::default()];
        let mut p = ModelParams::default();
        p.conventions.gravity = GravitySign::PaperPrint;
        p.conventions.pam_torque_timing = PamTorqueTiming::BeforeValveUpdate;
        variants.push(p);
        let weights = Weights {
            w_p: 3.0,
            w_v: 0.5,
            w_pn: 0.1,
            w_m: 2.0,
            w_u: 0.01,
            w_d: 7.0,
        };
        let cost = TrackingCost::swing(&weights, 0.004, 100, 0.644, 0.25, 2.0);
        // Inside, clipped at tau_max, clipped at 0, beyond theta_max, negative theta.
        let cases = [
            (0.644, 0.3, 16.0, 5.0, 2.0),
            (0.5, -1.0, 60.0, 400.0, -3.0),
            (0.3, 0.0, 1.0, -300.0, 0.5),
            (2.5, 2.0, 5.0, 1.0, 9.0),
            (-0.2, 0.1, 10.0, 0.0, 0.0),
        ];
        let vx = Vector3::new(1.5, -0.7, 0.02);
        let m = Matrix3::new(2.0, 0.3, -0.1, 0.4, 1.1, 0.05, -0.2, 0.07, 0.01);
        let vxx = m * m.transpose() * 37.0;
        let mut compared = 0;
        for p in variants {
            let dy = HybridDynamics::new(&p);
            for &(t, td, tp, u1, tm) in &cases {
                let (x, u) = (State::new(t, td, tp), Control::new(u1, tm));
                let e = dy.jacobian_entries(&x, &u);
                let l = cost.running_derivs(17, &x, &u);
                let (fx, fu) = dy.jacobians(&x, &u);
                let d = StepDerivs {
                    fx,
                    fu,
                    lx: l.lx,
                    lu: l.lu,
                    lxx: l.lxx,
                    luu: l.luu,
                    lux: l.lux,
                };
                let dense = QExpansion::dense(&d, &vx, &vxx);
                let ours = q_expansion(&e, &cost.running_derivs_diagonal(17, &x, &u), &vx, &vxx);
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()));
                let pairs = [
                    (ours.qx.as_slice(), dense.qx.as_slice()),
                    (ours.qu.as_slice(), dense.qu.as_slice()),
                    (ours.qxx.as_slice(), dense.qxx.as_slice()),
                    (ours.quu.as_slice(), dense.quu.as_slice()),
                    (ours.qux.as_slice(), dense.qux.as_slice()),
                    (ours.fu_fu.as_slice(), dense.fu_fu.as_slice()),
                    (ours.fu_fx.as_slice(), dense.fu_fx.as_slice()),
                ];
                for (a, b) in pairs {
                    for (x1, x2) in a.iter().zip(b) {
                        assert!(close(*x1, *x2), "at {x:?} {u:?}: {x1} vs {x2}");
                        compared += 1;
                    }
                }
            }
        }
        assert_eq!(compared, 2 * 5 * 34);
    }
}
