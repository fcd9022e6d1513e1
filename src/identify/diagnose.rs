//! Where to look when the equation of motion does not fit a run: which recorded signal
//! disagrees with the arm's motion. Each finding is a sentence a lab can act on; none of
//! them changes what was fitted.
//!
//! - **A PAM torque no wire can carry**: the load cell's torque above eq. 11's limit at the
//!   measured angle (a wire carries at most what the joint receives), or far above what
//!   the nominal map gives at the measured pressure.
//! - **A lead or a lag**: the recorded torque correlates best with the motion some periods
//!   earlier or later than its own (a stamp or a command path off by that much).
//! - **A sign or a scale**: the equation fitted with the motor torque negated, or with the
//!   PAM torque's scale free, explains the motion where the recorded one does not.

use super::arm_fit::{regression, MIN_EXPLAINED};
use super::{IdentifySettings, Record};
use crate::model::{ModelParams, PamMap, TorqueLimits};
use nalgebra::{DMatrix, DVector};

/// More than this share of the rows over a bound is reported.
const SHARE: f64 = 0.01;

/// The load cell's torque over eq. 11's limit by more than this [N m] counts.
const OVER_LIMIT: f64 = 1.0;

/// ... or over the nominal map's torque at the measured pressure by this factor and
/// margin [N m] (wide: an arm differs from the map by its own scale and laxity).
const OVER_MAP: (f64, f64) = (1.5, 10.0);

/// Lags tried, each way [periods].
const MAX_LAG: usize = 10;

/// The findings for `record`, whose equation of motion explained too little; empty when
/// nothing stands out.
pub fn arm_mismatch(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
) -> Vec<String> {
    let mut found = vec![];
    found.extend(torque_beyond_the_pressure(record, nominal));
    let edge = (3.0 / (settings.cutoff_hz * record.dt)).ceil() as usize + MAX_LAG + 2;
    let (cols, tau) = regression(record, nominal, settings, 0, edge);
    if cols.len() > 10 * MAX_LAG {
        found.extend(lead_or_lag(&cols, &tau, record.dt));
    }
    found.extend(sign_or_scale(record, nominal, settings, edge));
    found
}

/// Rows whose PAM torque from the load cell is more than a wire can carry.
fn torque_beyond_the_pressure(record: &Record, nominal: &ModelParams) -> Option<String> {
    let map = PamMap::new(&nominal.pam);
    let limits = TorqueLimits::new(&nominal.limits);
    let (mut over, mut worst): (usize, Option<(f64, usize, f64)>) = (0, None);
    for k in 0..record.len() {
        let (theta, tau) = (record.theta[k], record.pam_torque[k]);
        let limit = limits.saturate(f64::INFINITY, theta).value;
        let map_torque = map.torque_at(record.pressure[k], theta).value;
        let bound = (limit + OVER_LIMIT).min(OVER_MAP.0 * map_torque + OVER_MAP.1);
        if tau > bound {
            over += 1;
            if worst.is_none_or(|w| tau - bound > w.0) {
                worst = Some((tau - bound, k, bound));
            }
        }
    }
    let (_, k, bound) = worst?;
    let share = over as f64 / record.len().max(1) as f64;
    (share > SHARE).then(|| {
        format!(
            "the PAM torque from the load cell exceeds what the pressure can give in {:.1} % \
             of the rows (worst {:.1} N m at {:.3} rad and {:.3} MPa, with margin eq. 11 and \
             the map allow {:.1}): check which force the load cell measures, its N per count \
             and the pulley radius",
            100.0 * share,
            record.pam_torque[k],
            record.theta[k],
            record.pressure[k],
            bound
        )
    })
}

/// The shift, in periods, at which the equation of motion fitted to the recorded torque
/// explains the motion best, when it is not 0 and it explains enough there.
fn lead_or_lag(cols: &[[f64; 4]], tau: &[f64], dt: f64) -> Option<String> {
    let n = tau.len();
    let shifted = |lag: isize| {
        let rows = MAX_LAG..n - MAX_LAG;
        let c: Vec<[f64; 4]> = rows
            .clone()
            .map(|k| cols[(k as isize + lag) as usize])
            .collect();
        let t: Vec<f64> = rows.map(|k| tau[k]).collect();
        explained(&c, &t, None)
    };
    let lags = -(MAX_LAG as isize)..=MAX_LAG as isize;
    let (best, r2) = lags
        .map(|l| (l, shifted(l)))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let at_zero = shifted(0);
    (best != 0 && r2 >= MIN_EXPLAINED && 1.0 - r2 < 0.5 * (1.0 - at_zero)).then(|| {
        let (how, by) = if best > 0 {
            ("leads", best)
        } else {
            ("lags", -best)
        };
        format!(
            "the recorded torque {how} the motion by {by} periods ({:.0} ms): shifted back, \
             the equation of motion explains {:.1} % (against {:.1} % as recorded); check \
             the stamps and the command path's latency",
            by as f64 * dt * 1e3,
            100.0 * r2,
            100.0 * at_zero
        )
    })
}

/// The equation of motion refitted with the motor torque negated, and with a free scale on
/// the PAM torque: what explains the motion where the record as it is does not.
fn sign_or_scale(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
    edge: usize,
) -> Vec<String> {
    let mut found = vec![];
    let mut negated = record.clone();
    negated.motor_torque.iter_mut().for_each(|u| *u = -*u);
    let (cols, tau) = regression(&negated, nominal, settings, 0, edge);
    let r2 = explained(&cols, &tau, None);
    if r2 >= MIN_EXPLAINED {
        found.push(format!(
            "the motor torque's sign looks reversed: negated, the equation of motion explains \
             {:.1} % of the motion",
            100.0 * r2
        ));
    }
    // The PAM torque as its own column: tau_motor = I a + mu v + mgl s - c tau_pam.
    let mut motor_only = record.clone();
    motor_only.pam_torque.iter_mut().for_each(|p| *p = 0.0);
    let (cols, tau) = regression(&motor_only, nominal, settings, 0, edge);
    let mut pam_only = record.clone();
    pam_only.motor_torque.iter_mut().for_each(|u| *u = 0.0);
    let (_, pam) = regression(&pam_only, nominal, settings, 0, edge);
    if let Some((r2, c)) = explained_with_pam_scale(&cols, &tau, &pam) {
        if r2 >= MIN_EXPLAINED && !(0.8..=1.25).contains(&c) {
            found.push(format!(
                "the PAM torque from the load cell fits at {c:.2} times its value (the equation \
                 of motion then explains {:.1} %): check the load cell's scale and which \
                 force it measures",
                100.0 * r2
            ));
        }
    }
    found
}

/// R^2 of the least-squares fit of `tau` on the columns `[a, v, s]` (and `extra`).
fn explained(cols: &[[f64; 4]], tau: &[f64], extra: Option<&[f64]>) -> f64 {
    fit(cols, tau, extra).map_or(0.0, |(r2, _)| r2)
}

/// The fit of the motor torque with the PAM torque's coefficient free: (R^2, its scale).
fn explained_with_pam_scale(cols: &[[f64; 4]], motor: &[f64], pam: &[f64]) -> Option<(f64, f64)> {
    let (r2, x) = fit(cols, motor, Some(pam))?;
    // motor = ... - c pam: the fitted coefficient is -c.
    Some((r2, -x[3]))
}

fn fit(cols: &[[f64; 4]], tau: &[f64], extra: Option<&[f64]>) -> Option<(f64, DVector<f64>)> {
    let p = 3 + usize::from(extra.is_some());
    if cols.len() <= p + 1 {
        return None;
    }
    let a = DMatrix::from_fn(cols.len(), p, |i, j| match (j, extra) {
        (3, Some(e)) => e[i],
        _ => cols[i][j],
    });
    let b = DVector::from_column_slice(tau);
    let x = a.clone().svd(true, true).solve(&b, 1e-12).ok()?;
    let residual = &b - &a * &x;
    let m = mean(tau);
    let total: f64 = tau.iter().map(|v| (v - m) * (v - m)).sum();
    Some((1.0 - residual.norm_squared() / total.max(1e-300), x))
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::excite::{run_on, Excitation, ExciteSettings};
    use crate::plant::{SimConfig, SimPlant};

    /// An excitation run on the arm of params/arms/mismatched.yaml, and the nominal model.
    fn run() -> (Record, ModelParams) {
        let nominal = ModelParams::default();
        let truth =
            ModelParams::from_yaml(include_str!("../../params/arms/mismatched.yaml")).unwrap();
        let s = ExciteSettings {
            duration: 30.0,
            ..Default::default()
        };
        let e = Excitation::new(&s, &nominal).unwrap();
        let mut plant = SimPlant::new(
            &truth,
            &SimConfig {
                initial_angle: s.center,
                ..Default::default()
            },
        );
        let samples = run_on(&mut plant, &e, nominal.dt, |m| m).unwrap();
        (Record::from_samples(nominal.dt, &samples), nominal)
    }

    fn findings(r: &Record, m: &ModelParams) -> Vec<String> {
        arm_mismatch(r, m, &IdentifySettings::default())
    }

    #[test]
    fn a_record_that_fits_says_nothing() {
        let (r, m) = run();
        assert!(findings(&r, &m).is_empty(), "{:?}", findings(&r, &m));
    }

    #[test]
    fn a_load_cell_reading_twice_the_force_is_named() {
        let (mut r, m) = run();
        r.pam_torque.iter_mut().for_each(|p| *p *= 2.0);
        let f = findings(&r, &m);
        assert!(
            f.iter()
                .any(|s| s.contains("exceeds what the pressure can give")),
            "{f:?}"
        );
        assert!(f.iter().any(|s| s.contains("fits at 0.50 times")), "{f:?}");
    }

    #[test]
    fn a_torque_three_periods_late_is_named() {
        let (mut r, m) = run();
        let n = r.len();
        for column in [&mut r.pam_torque, &mut r.motor_torque] {
            let shifted: Vec<f64> = (0..n).map(|k| column[k.saturating_sub(3)]).collect();
            *column = shifted;
        }
        let f = findings(&r, &m);
        assert!(
            f.iter().any(|s| s.contains("lags the motion by 3 periods")),
            "{f:?}"
        );
    }

    #[test]
    fn a_reversed_motor_is_named() {
        let (mut r, m) = run();
        r.motor_torque.iter_mut().for_each(|u| *u = -*u);
        let f = findings(&r, &m);
        assert!(f.iter().any(|s| s.contains("sign looks reversed")), "{f:?}");
    }
}
