//! The PAM force map (docs/model.md §3): contraction, tendon spring, the forward model
//! eq. (2), its inverse eq. (6), and the torque r F.
//!
//! Every function that can leave the fitted range clamps and says so in a [`ClampFlags`];
//! none returns NaN.

use super::params::PamParams;

/// What was clamped while evaluating the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClampFlags {
    /// The contraction was below `alpha_min` and was raised to it.
    pub alpha_low: bool,
    /// The contraction was above `alpha_max` and was lowered to it.
    pub alpha_high: bool,
    /// The pressure was below the regulator range.
    pub pressure_low: bool,
    /// The pressure was above the regulator range.
    pub pressure_high: bool,
    /// A negative force (the wire would have to push) was replaced by 0.
    pub force_negative: bool,
    /// An input was NaN or infinite; the safe value was returned.
    pub non_finite_input: bool,
}

impl ClampFlags {
    /// Whether anything was clamped.
    pub fn any(&self) -> bool {
        self.alpha_low
            || self.alpha_high
            || self.pressure_low
            || self.pressure_high
            || self.force_negative
            || self.non_finite_input
    }

    /// A short comma-separated description, empty if nothing was clamped.
    pub fn describe(&self) -> String {
        let names = [
            (self.alpha_low, "contraction below fitted range"),
            (self.alpha_high, "contraction above fitted range"),
            (self.pressure_low, "pressure below regulator range"),
            (self.pressure_high, "pressure above regulator range"),
            (self.force_negative, "negative force (wire cannot push)"),
            (self.non_finite_input, "non-finite input"),
        ];
        names
            .iter()
            .filter(|(on, _)| *on)
            .map(|(_, n)| *n)
            .collect::<Vec<_>>()
            .join(", ")
    }

    fn merge(self, o: Self) -> Self {
        Self {
            alpha_low: self.alpha_low || o.alpha_low,
            alpha_high: self.alpha_high || o.alpha_high,
            pressure_low: self.pressure_low || o.pressure_low,
            pressure_high: self.pressure_high || o.pressure_high,
            force_negative: self.force_negative || o.force_negative,
            non_finite_input: self.non_finite_input || o.non_finite_input,
        }
    }
}

/// A value with the record of what was clamped to produce it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clamped<T> {
    pub value: T,
    pub flags: ClampFlags,
}

/// The PAM force map for one set of parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PamMap {
    p: PamParams,
}

impl PamMap {
    /// Builds the map; the parameters are assumed validated ([`super::ModelParams::validate`]).
    pub fn new(p: &PamParams) -> Self {
        Self { p: *p }
    }

    /// The parameters.
    pub fn params(&self) -> &PamParams {
        &self.p
    }

    /// Geometric contraction, eqs. (5), (7): `alpha = (r theta - sigma) / l_pam` (not clamped).
    #[inline]
    pub fn contraction(&self, theta: f64) -> f64 {
        (self.p.pulley_radius * theta - self.p.laxity) / self.p.rest_length
    }

    /// The muscle's real contraction under tension F, eqs. (8), (9): `alpha* = alpha + F/k`.
    #[inline]
    pub fn loaded_contraction(&self, theta: f64, force: f64) -> f64 {
        let alpha = self.contraction(theta);
        match self.p.tendon_stiffness {
            Some(k) => alpha + force / k,
            None => alpha,
        }
    }

    fn clamp_alpha(&self, alpha: f64) -> (f64, ClampFlags) {
        let mut f = ClampFlags::default();
        if alpha < self.p.alpha_min {
            f.alpha_low = true;
            (self.p.alpha_min, f)
        } else if alpha > self.p.alpha_max {
            f.alpha_high = true;
            (self.p.alpha_max, f)
        } else {
            (alpha, f)
        }
    }

    /// Eq. (2) without any clamping: the force at pressure `pressure` and contraction `alpha`,
    /// times `force_scale`, at `pressure - pressure_offset` (docs/model.md §3).
    #[inline]
    pub fn force_unclamped(&self, pressure: f64, alpha: f64) -> f64 {
        let (fl, fu) = (self.p.fit_lower.eval(alpha), self.p.fit_upper.eval(alpha));
        let pressure = pressure - self.p.pressure_offset;
        self.p.force_scale * ((fu - fl) * pressure + self.p.p_upper * fl - self.p.p_lower * fu)
            / (self.p.p_upper - self.p.p_lower)
    }

    /// d(eq. 2)/d(alpha) at fixed pressure.
    #[inline]
    fn force_slope(&self, pressure: f64, alpha: f64) -> f64 {
        let (dl, du) = (self.p.fit_lower.slope(alpha), self.p.fit_upper.slope(alpha));
        let pressure = pressure - self.p.pressure_offset;
        self.p.force_scale * ((du - dl) * pressure + self.p.p_upper * dl - self.p.p_lower * du)
            / (self.p.p_upper - self.p.p_lower)
    }

    /// Eq. (2) at a given real contraction `alpha_star`: contraction clamped to the fitted
    /// range, negative force (the wire cannot push) replaced by 0.
    pub fn force(&self, pressure: f64, alpha_star: f64) -> Clamped<f64> {
        if !pressure.is_finite() || !alpha_star.is_finite() {
            return Clamped {
                value: 0.0,
                flags: ClampFlags {
                    non_finite_input: true,
                    ..Default::default()
                },
            };
        }
        let (alpha, mut flags) = self.clamp_alpha(alpha_star);
        let f = self.force_unclamped(pressure, alpha);
        if f < 0.0 {
            flags.force_negative = true;
        }
        Clamped {
            value: f.max(0.0),
            flags,
        }
    }

    /// Eq. (6), unclamped: the pressure giving force `force` at contraction `alpha` (the
    /// inverse of [`Self::force_unclamped`], scale and offset included).
    #[inline]
    pub fn pressure_unclamped(&self, force: f64, alpha: f64) -> f64 {
        let (fl, fu) = (self.p.fit_lower.eval(alpha), self.p.fit_upper.eval(alpha));
        let force = force / self.p.force_scale;
        self.p.pressure_offset
            + ((self.p.p_upper - self.p.p_lower) * force
                - (self.p.p_upper * fl - self.p.p_lower * fu))
                / (fu - fl)
    }

    /// `p` clamped to the regulator range, recorded in `flags`.
    fn within_regulator(&self, p: f64, mut flags: ClampFlags) -> Clamped<f64> {
        let value = if p < self.p.regulator_min {
            flags.pressure_low = true;
            self.p.regulator_min
        } else if p > self.p.regulator_max {
            flags.pressure_high = true;
            self.p.regulator_max
        } else {
            p
        };
        Clamped { value, flags }
    }

    /// Eq. (6) at a given real contraction, clamped to the regulator range.
    pub fn pressure(&self, force: f64, alpha_star: f64) -> Clamped<f64> {
        if !force.is_finite() || !alpha_star.is_finite() {
            return Clamped {
                value: self.p.regulator_min,
                flags: ClampFlags {
                    non_finite_input: true,
                    ..Default::default()
                },
            };
        }
        let mut flags = ClampFlags::default();
        let force = if force < 0.0 {
            flags.force_negative = true;
            0.0
        } else {
            force
        };
        let (alpha, af) = self.clamp_alpha(alpha_star);
        flags = flags.merge(af);
        let p = self.pressure_unclamped(force, alpha);
        self.within_regulator(p, flags)
    }

    /// The pressure command for a desired PAM torque at joint angle `theta`: F = tau / r,
    /// evaluated at `alpha* = alpha(theta) + F/k` (laxity and tendon spring included).
    pub fn pressure_for_torque(&self, torque: f64, theta: f64) -> Clamped<f64> {
        let force = torque / self.p.pulley_radius;
        let force_for_stretch = force.max(0.0);
        self.pressure(force, self.loaded_contraction(theta, force_for_stretch))
    }

    /// The wire force at pressure `pressure` and joint angle `theta`, solving
    /// `F = F(P, alpha(theta) + F/k)` by Newton's method when the tendon is elastic.
    pub fn force_at(&self, pressure: f64, theta: f64) -> Clamped<f64> {
        let alpha = self.contraction(theta);
        let Some(k) = self.p.tendon_stiffness else {
            return self.force(pressure, alpha);
        };
        if !pressure.is_finite() || !alpha.is_finite() {
            return self.force(pressure, alpha);
        }
        // g(F) = F - F(P, alpha + F/k); g' = 1 - F_alpha / k > 0 where force falls with
        // contraction, so Newton from F(P, alpha) converges in a few steps.
        let mut f = self.force_unclamped(pressure, alpha.clamp(self.p.alpha_min, self.p.alpha_max));
        for _ in 0..20 {
            let a = (alpha + f.max(0.0) / k).clamp(self.p.alpha_min, self.p.alpha_max);
            let g = f - self.force_unclamped(pressure, a);
            let dg = 1.0 - self.force_slope(pressure, a) / k;
            let step = if dg > 1e-9 { g / dg } else { g };
            f -= step;
            if step.abs() < 1e-10 * (1.0 + f.abs()) {
                break;
            }
        }
        self.force(pressure, alpha + f.max(0.0) / k)
    }

    /// The state `tau_p` of the valve lag, eq. (10), that a measured pressure stands for at
    /// joint angle `theta`: `r F` of eq. (2) *without* its clamp at 0, so a muscle below the
    /// pressure at which its wire tightens has a negative state. The valve lags the
    /// pressure, and at a fixed contraction eq. (2) is affine in it, so this torque lags
    /// its target with the valve's time constant exactly: a plan started from it waits,
    /// as the arm does, while the muscle fills to where it pulls (docs/model.md §4). Where
    /// the wire is taut it is the delivered torque at the unloaded contraction (the
    /// tendon's stretch left out). The contraction is clamped to the fitted range without
    /// a [`ClampFlags`] record; a non-finite input gives 0.
    pub fn lag_torque(&self, pressure: f64, theta: f64) -> f64 {
        if !pressure.is_finite() || !theta.is_finite() {
            return 0.0;
        }
        let (alpha, _) = self.clamp_alpha(self.contraction(theta));
        self.p.pulley_radius * self.force_unclamped(pressure, alpha)
    }

    /// The pressure command for a planned torque state `torque` at joint angle `theta`,
    /// clamped to the regulator range: [`Self::pressure_for_torque`] for `torque >= 0`,
    /// and below 0 the inverse of [`Self::lag_torque`] (the pressure of a muscle that is
    /// still filling), so that a plan's fill is commanded as planned. The two meet at 0.
    pub fn lag_pressure(&self, torque: f64, theta: f64) -> Clamped<f64> {
        if torque.is_nan() || torque >= 0.0 || !theta.is_finite() {
            return self.pressure_for_torque(torque, theta);
        }
        let (alpha, flags) = self.clamp_alpha(self.contraction(theta));
        let p = self.pressure_unclamped(torque / self.p.pulley_radius, alpha);
        self.within_regulator(p, flags)
    }

    /// The PAM torque `r F` at pressure and joint angle (before the torque limit of eq. 11).
    pub fn torque_at(&self, pressure: f64, theta: f64) -> Clamped<f64> {
        let f = self.force_at(pressure, theta);
        Clamped {
            value: f.value * self.p.pulley_radius,
            flags: f.flags,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelParams;
    use proptest::prelude::*;

    fn maps() -> Vec<PamMap> {
        let mut elastic = ModelParams::default().pam;
        elastic.tendon_stiffness = Some(4.0e5);
        elastic.laxity = -0.002;
        let mut weak = elastic;
        weak.force_scale = 0.85;
        weak.pressure_offset = 0.01;
        vec![
            PamMap::new(&ModelParams::default().pam),
            PamMap::new(&elastic),
            PamMap::new(&weak),
        ]
    }

    #[test]
    fn force_scale_and_pressure_offset_act_as_documented() {
        let nominal = PamMap::new(&ModelParams::default().pam);
        let mut p = ModelParams::default().pam;
        p.force_scale = 0.85;
        p.pressure_offset = 0.01;
        let m = PamMap::new(&p);
        for alpha in [0.0, 0.05, 0.12] {
            for pressure in [0.25, 0.4, 0.55] {
                let want = 0.85 * nominal.force_unclamped(pressure - 0.01, alpha);
                assert!((m.force_unclamped(pressure, alpha) - want).abs() < 1e-9);
                let back = m.pressure_unclamped(m.force_unclamped(pressure, alpha), alpha);
                assert!((back - pressure).abs() < 1e-12, "{back} for {pressure}");
            }
        }
    }

    /// The valve lags the pressure (the simulated arm's `dP/dt = (P_c - P)/C`); the planner
    /// lags the torque (eq. 10). Started from `lag_torque` of an empty muscle, eq. (10)'s
    /// torque, clamped at 0 as eq. (12) delivers it, is what the lagging pressure delivers,
    /// step by step, including the time the muscle takes to fill until its wire tightens.
    /// Started from the delivered torque (0) instead, the plan's muscle pulls too early.
    #[test]
    fn the_torque_lag_from_lag_torque_is_the_pressure_lag_delivered() {
        let model = ModelParams::default();
        let m = PamMap::new(&model.pam);
        let beta = crate::model::valve::beta(&model);
        let decay = (-model.dt / model.valve.time_constant).exp();
        for theta in [0.4, 0.9] {
            let (p0, command) = (0.0, 0.18);
            let target = m.lag_torque(command, theta);
            assert!(
                m.lag_torque(p0, theta) < -1.0,
                "an empty muscle is slack at {theta}"
            );
            let (mut pressure, mut tau, mut from_zero) = (p0, m.lag_torque(p0, theta), 0.0f64);
            let mut ahead = 0.0f64;
            for _ in 0..250 {
                pressure = command + (pressure - command) * decay;
                tau += beta * (target - tau);
                from_zero += beta * (target - from_zero);
                let delivered = m.torque_at(pressure, theta).value;
                assert!(
                    (tau.max(0.0) - delivered).abs() < 1e-9,
                    "{tau} vs {delivered}"
                );
                ahead = ahead.max(from_zero - delivered);
            }
            assert!(
                ahead > 1.0,
                "from 0 the lag runs ahead by {ahead} N m at {theta}"
            );
        }
    }

    /// `lag_pressure` inverts `lag_torque` on both sides of the pressure at which the wire
    /// tightens (above it, for the inextensible wire), and the two branches meet there.
    #[test]
    fn lag_pressure_inverts_lag_torque() {
        for m in maps() {
            for theta in [0.0, 0.4, 0.9] {
                for pressure in [0.02, 0.08, 0.15, 0.3, 0.5] {
                    let tau = m.lag_torque(pressure, theta);
                    if tau < 0.0 || m.params().tendon_stiffness.is_none() {
                        let back = m.lag_pressure(tau, theta);
                        assert!(
                            (back.value - pressure).abs() < 1e-9,
                            "{back:?} for {pressure} at {theta} ({tau} N m)"
                        );
                    }
                }
                let below = m.lag_pressure(-1e-9, theta).value;
                let at = m.lag_pressure(0.0, theta).value;
                assert!((below - at).abs() < 1e-6, "{below} vs {at} at {theta}");
            }
        }
    }

    #[test]
    fn fits_are_hit_at_their_pressures() {
        let m = PamMap::new(&ModelParams::default().pam);
        for alpha in [0.0, 0.1, 0.2] {
            let p = m.params();
            assert!((m.force_unclamped(0.2, alpha) - p.fit_lower.eval(alpha)).abs() < 1e-9);
            assert!((m.force_unclamped(0.7, alpha) - p.fit_upper.eval(alpha)).abs() < 1e-9);
        }
    }

    #[test]
    fn inverse_matches_corrected_eq6() {
        // (6) with P_l f_u (the paper prints p_l f_u ambiguously): check by hand at alpha = 0.
        let m = PamMap::new(&ModelParams::default().pam);
        let (fl, fu) = (2031.0, 9839.0);
        let expect = (0.5 * 3000.0 - (0.7 * fl - 0.2 * fu)) / (fu - fl);
        assert!((m.pressure_unclamped(3000.0, 0.0) - expect).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_is_clamped_and_reported_never_nan() {
        let m = PamMap::new(&ModelParams::default().pam);
        let r = m.pressure(1e6, 0.1);
        assert!(r.flags.pressure_high && r.value == 0.6);
        let r = m.pressure(-5.0, 0.1);
        assert!(r.flags.force_negative && r.value.is_finite());
        let r = m.pressure(1000.0, 0.4);
        assert!(r.flags.alpha_high && r.value.is_finite());
        let r = m.force(0.0, 0.0);
        assert!(r.flags.force_negative && r.value == 0.0);
        let r = m.pressure(f64::NAN, 0.1);
        assert!(r.flags.non_finite_input && r.value == 0.0);
        let r = m.force_at(f64::INFINITY, 0.3);
        assert!(r.flags.non_finite_input && r.value == 0.0);
    }

    proptest! {
        /// force -> pressure -> force is the identity inside the valid range, for both an
        /// inextensible and an elastic, lax wire.
        #[test]
        fn force_pressure_force_identity(theta in 0.0f64..1.5, frac in 0.0f64..1.0, which in 0usize..3) {
            let m = maps()[which];
            // The largest force the regulator can give at this angle.
            let fmax = m.force_at(m.params().regulator_max, theta).value;
            let force = frac * fmax;
            let p = m.pressure(force, m.loaded_contraction(theta, force));
            if !p.flags.any() {
                let back = m.force_at(p.value, theta);
                prop_assert!(!back.flags.any());
                prop_assert!((back.value - force).abs() <= 1e-6 * (1.0 + force), "{} vs {}", back.value, force);
            }
        }

        /// Any finite input gives a finite output, clamped into range and reported.
        #[test]
        fn never_nan(force in -1e5f64..1e5, theta in -10.0f64..10.0, pressure in -1.0f64..2.0, which in 0usize..3) {
            let m = maps()[which];
            let p = m.pressure_for_torque(force * m.params().pulley_radius, theta);
            prop_assert!(p.value.is_finite());
            prop_assert!(p.value >= m.params().regulator_min && p.value <= m.params().regulator_max);
            let alpha = m.loaded_contraction(theta, force.max(0.0));
            let outside = alpha < m.params().alpha_min || alpha > m.params().alpha_max;
            prop_assert!(!outside || p.flags.alpha_low || p.flags.alpha_high);
            let f = m.force_at(pressure, theta);
            prop_assert!(f.value.is_finite() && f.value >= 0.0);
        }
    }
}
