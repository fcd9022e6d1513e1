//! The control-limited iLQG solver against reference solutions and its invariants.
#![allow(clippy::needless_range_loop)] // index loops read like the maths here

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, SMatrix, Vector2, Vector3};
use pe_hybrid::ilqg::{Bounds, Problem, QExpansion, Settings, Solver, StepDerivs};
use pe_hybrid::model::ModelParams;
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::task::HybridProblem;

/// x' = A x + B u; cost sum x'Qx + u'Ru + x_N' Qf x_N; a wide constant box.
struct Lq {
    a: Matrix3<f64>,
    b: Matrix3x2<f64>,
    q: Matrix3<f64>,
    r: Matrix2<f64>,
    qf: Matrix3<f64>,
    x0: Vector3<f64>,
    n: usize,
    bound: f64,
}

impl Lq {
    fn new(r_scale: f64, bound: f64) -> Self {
        Self {
            a: Matrix3::new(1.0, 0.05, 0.0, -0.2, 0.98, 0.1, 0.0, 0.0, 0.95),
            b: Matrix3x2::new(0.0, 0.0, 0.0, 0.05, 0.1, 0.0),
            q: Matrix3::from_diagonal(&Vector3::new(2.0, 0.1, 0.01)),
            r: Matrix2::new(0.5, 0.1, 0.1, 0.3) * r_scale,
            qf: Matrix3::from_diagonal(&Vector3::new(50.0, 5.0, 1.0)),
            x0: Vector3::new(1.0, -0.5, 2.0),
            n: 200,
            bound,
        }
    }
}

impl Problem<3, 2> for Lq {
    type Linearization = StepDerivs<3, 2>;
    fn linearize(&self, k: usize, x: &Vector3<f64>, u: &Vector2<f64>) -> StepDerivs<3, 2> {
        self.derivatives(k, x, u)
    }
    fn q_expansion(
        &self,
        d: &StepDerivs<3, 2>,
        vx: &Vector3<f64>,
        vxx: &Matrix3<f64>,
    ) -> QExpansion<3, 2> {
        QExpansion::dense(d, vx, vxx)
    }
    fn horizon(&self) -> usize {
        self.n
    }
    fn initial_state(&self) -> Vector3<f64> {
        self.x0
    }
    fn step(&self, _k: usize, x: &Vector3<f64>, u: &Vector2<f64>) -> Vector3<f64> {
        self.a * x + self.b * u
    }
    fn running_cost(&self, _k: usize, x: &Vector3<f64>, u: &Vector2<f64>) -> f64 {
        x.dot(&(self.q * x)) + u.dot(&(self.r * u))
    }
    fn terminal_cost(&self, x: &Vector3<f64>) -> f64 {
        x.dot(&(self.qf * x))
    }
    fn derivatives(&self, _k: usize, x: &Vector3<f64>, u: &Vector2<f64>) -> StepDerivs<3, 2> {
        StepDerivs {
            fx: self.a,
            fu: self.b,
            lx: 2.0 * self.q * x,
            lu: 2.0 * self.r * u,
            lxx: 2.0 * self.q,
            luu: 2.0 * self.r,
            lux: Matrix2x3::zeros(),
        }
    }
    fn terminal_derivatives(&self, x: &Vector3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
        (2.0 * self.qf * x, 2.0 * self.qf)
    }
    fn bounds(&self, _k: usize, _x: &Vector3<f64>) -> Bounds<3, 2> {
        Bounds::constant(Vector2::repeat(-self.bound), Vector2::repeat(self.bound))
    }
}

/// The finite-horizon Riccati recursion: gains u_k = -K_k x_k and the optimal rollout.
fn riccati(p: &Lq) -> (Vec<SMatrix<f64, 2, 3>>, Vec<Vector2<f64>>, f64) {
    let mut s = p.qf;
    let mut gains = vec![SMatrix::<f64, 2, 3>::zeros(); p.n];
    for k in (0..p.n).rev() {
        let m = (p.r + p.b.transpose() * s * p.b).try_inverse().unwrap();
        let kk = m * p.b.transpose() * s * p.a;
        s = p.q + p.a.transpose() * s * (p.a - p.b * kk);
        gains[k] = kk;
    }
    let mut x = p.x0;
    let mut us = vec![];
    let mut cost = 0.0;
    for k in 0..p.n {
        let u = -gains[k] * x;
        cost += p.running_cost(k, &x, &u);
        us.push(u);
        x = p.step(k, &x, &u);
    }
    cost += p.terminal_cost(&x);
    (gains, us, cost)
}

#[test]
fn reproduces_the_riccati_solution_on_a_linear_quadratic_problem() {
    let p = Lq::new(1.0, 1e6);
    let (gains, us, cost) = riccati(&p);
    // Tight tolerances: the point is that the solver's fixed point is the Riccati solution.
    let settings = Settings {
        tol_cost: 1e-14,
        tol_grad: 1e-10,
        ..Default::default()
    };
    let mut s = Solver::new(settings, &p, &vec![Vector2::zeros(); p.n]).unwrap();
    let sol = s.solve(&p, |_| {});
    assert!(sol.stop.converged(), "{:?}", sol.stop);
    assert!(
        (sol.cost - cost).abs() < 1e-8 * cost,
        "{} vs {}",
        sol.cost,
        cost
    );
    for k in 0..p.n {
        assert!(
            (sol.controls[k] - us[k]).norm() < 1e-6,
            "u at {k}: {} vs {}",
            sol.controls[k],
            us[k]
        );
        // iLQG's L_k is the feedback on dx: L = -K.
        assert!(
            (sol.gains[k] + gains[k]).norm() < 1e-6,
            "gain at {k}: {} vs {}",
            sol.gains[k],
            -gains[k]
        );
    }
}

#[test]
fn box_limited_lq_respects_the_box_and_beats_clamped_riccati() {
    let p = Lq::new(0.01, 0.3);
    let mut s = Solver::new(Settings::default(), &p, &vec![Vector2::zeros(); p.n]).unwrap();
    let sol = s.solve(&p, |_| {});
    assert!(sol
        .controls
        .iter()
        .all(|u| u.iter().all(|v| v.abs() <= 0.3 + 1e-12)));
    assert!(
        sol.controls
            .iter()
            .any(|u| u.iter().any(|v| (v.abs() - 0.3).abs() < 1e-12)),
        "the box never binds"
    );
    // The Riccati law clamped afterwards is feasible but worse.
    let (gains, _, _) = riccati(&p);
    let mut x = p.x0;
    let mut clamped_cost = 0.0;
    for k in 0..p.n {
        let u = (-gains[k] * x).map(|v| v.clamp(-0.3, 0.3));
        clamped_cost += p.running_cost(k, &x, &u);
        x = p.step(k, &x, &u);
    }
    clamped_cost += p.terminal_cost(&x);
    assert!(sol.cost < clamped_cost, "{} !< {}", sol.cost, clamped_cost);
}

/// A problem whose control Hessian is negative definite: Quu is not PD at the start.
struct Concave(Lq);

impl Problem<3, 2> for Concave {
    type Linearization = StepDerivs<3, 2>;
    fn linearize(&self, k: usize, x: &Vector3<f64>, u: &Vector2<f64>) -> StepDerivs<3, 2> {
        self.derivatives(k, x, u)
    }
    fn q_expansion(
        &self,
        d: &StepDerivs<3, 2>,
        vx: &Vector3<f64>,
        vxx: &Matrix3<f64>,
    ) -> QExpansion<3, 2> {
        QExpansion::dense(d, vx, vxx)
    }
    fn horizon(&self) -> usize {
        self.0.n
    }
    fn initial_state(&self) -> Vector3<f64> {
        self.0.x0
    }
    fn step(&self, k: usize, x: &Vector3<f64>, u: &Vector2<f64>) -> Vector3<f64> {
        self.0.step(k, x, u)
    }
    fn running_cost(&self, k: usize, x: &Vector3<f64>, u: &Vector2<f64>) -> f64 {
        self.0.running_cost(k, x, u) - 2.0 * u.dot(&(self.0.r * u))
    }
    fn terminal_cost(&self, x: &Vector3<f64>) -> f64 {
        self.0.terminal_cost(x)
    }
    fn derivatives(&self, k: usize, x: &Vector3<f64>, u: &Vector2<f64>) -> StepDerivs<3, 2> {
        let mut d = self.0.derivatives(k, x, u);
        d.lu -= 4.0 * self.0.r * u;
        d.luu -= 4.0 * self.0.r;
        d
    }
    fn terminal_derivatives(&self, x: &Vector3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
        self.0.terminal_derivatives(x)
    }
    fn bounds(&self, k: usize, x: &Vector3<f64>) -> Bounds<3, 2> {
        self.0.bounds(k, x)
    }
}

#[test]
fn non_positive_definite_quu_raises_the_regularizer_instead_of_failing() {
    let p = Concave(Lq::new(1.0, 0.5));
    let settings = Settings {
        lambda_init: 1e-3,
        ..Default::default()
    };
    let mut s = Solver::new(settings, &p, &vec![Vector2::zeros(); p.0.n]).unwrap();
    let first = s.iterate(&p);
    assert!(
        first.backward_failures > 0,
        "Quu was PD: the test problem is wrong"
    );
    assert!(
        first.lambda > 1e-3,
        "the regularizer was not raised: {}",
        first.lambda
    );
    let mut costs = vec![first.cost];
    let sol = s.solve(&p, |i| costs.push(i.cost));
    assert!(sol.cost.is_finite() && sol.cost < costs[0] + 1e-12);
    assert!(sol
        .controls
        .iter()
        .all(|u| u.iter().all(|v| v.abs() <= 0.5 + 1e-12)));
}

fn paper_problem(preset: &str, overrides: Overrides) -> (HybridProblem, Settings) {
    let p = Preset::builtin(preset).unwrap();
    let spec = p.to_spec(&overrides).unwrap();
    (HybridProblem::new(&ModelParams::default(), &spec), p.solver)
}

#[test]
fn paper_tasks_never_break_a_bound_and_the_cost_never_rises() {
    let cases = [
        ("paper-deg", Some(2.0)),
        ("paper-deg", Some(4.0)),
        ("paper-rad", Some(2.0)),
        ("paper-swing-up", None),
    ];
    for (name, freq) in cases {
        let (p, settings) = paper_problem(
            name,
            Overrides {
                frequency: freq,
                ..Default::default()
            },
        );
        let mut s = Solver::new(settings, &p, &p.initial_controls()).unwrap();
        let mut history = vec![s.cost()];
        let sol = s.solve(&p, |i| history.push(i.cost));
        for w in history.windows(2) {
            assert!(w[1] <= w[0], "{name}: cost rose from {} to {}", w[0], w[1]);
        }
        assert!(history.last().unwrap() < &history[0], "{name}: no progress");
        for (k, (x, u)) in sol.states.iter().zip(&sol.controls).enumerate() {
            let b = p.bounds(k, x);
            for i in 0..2 {
                assert!(
                    u[i] >= b.lower[i] - 1e-12 && u[i] <= b.upper[i] + 1e-12,
                    "{name}: u[{i}] = {} outside [{}, {}] at step {k}",
                    u[i],
                    b.lower[i],
                    b.upper[i]
                );
            }
            // The PAM torque state never leaves [0, tau_max] either.
            assert!(x[2] >= -1e-9, "{name}: tau_p {} < 0 at {k}", x[2]);
        }
        // The returned trajectory is the rollout of the returned controls.
        let mut x = p.initial_state();
        for (k, u) in sol.controls.iter().enumerate() {
            assert!((x - sol.states[k]).norm() < 1e-9);
            x = p.step(k, &x, u);
        }
    }
}
