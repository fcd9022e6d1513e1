//! The figure of a recorded run, from its bag: joint states give the time axis and the angle;
//! the executed plan (the trajectory whose stamp is its start) gives the reference and the
//! planned PAM state; the PAM state, the two commands and the measured pressure are matched
//! to each joint state by stamp (each command carries the stamp of the state it answers).
//! Where a value is missing (no plan running, no command yet) the series holds NaN.

use super::plot::{phase_spans, Series};
use crate::bag::codec::{self, Kind};
use crate::bag::BagReader;
use pe_hybrid::phases::PhaseSpan;
use pe_hybrid_msgs::{HybridTrajectory, JointState, MotorCommand, PamState, PressureCommand};
use std::collections::HashMap;

struct Plan {
    start: i64,
    dt: f64,
    theta_ref: Vec<f64>,
    tau_pam: Vec<f64>,
    span: PhaseSpan,
}

/// The series of the run in `bag`; an error if it holds no joint states, or a message
/// of a known type that does not decode.
pub fn series_from_bag(bag: &mut BagReader) -> Result<Series, String> {
    let mut states: Vec<(i64, f64)> = vec![];
    let mut plans: Vec<Plan> = vec![];
    let mut pam: HashMap<i64, (f64, f64)> = HashMap::new();
    let mut pressure_cmd: HashMap<i64, f64> = HashMap::new();
    let mut motor_cmd: HashMap<i64, f64> = HashMap::new();
    let mut error: Option<String> = None;
    bag.for_each(|topics, m| {
        if error.is_some() {
            return;
        }
        let t = &topics[m.topic];
        let what = |e: String| format!("{} ({}): {e}", t.name, t.type_name);
        let r: Result<(), String> = match Kind::from_type_name(&t.type_name) {
            Some(Kind::JointState) => codec::decode::<JointState>(&m.data).map(|js| {
                if let Some(&p) = js.position.first() {
                    states.push((js.header.stamp.to_nanos(), p));
                }
            }),
            Some(Kind::PamState) => codec::decode::<PamState>(&m.data).map(|s| {
                pam.insert(s.header.stamp.to_nanos(), (s.torque, s.pressure));
            }),
            Some(Kind::PressureCommand) => codec::decode::<PressureCommand>(&m.data).map(|c| {
                pressure_cmd.insert(c.header.stamp.to_nanos(), c.pressure);
            }),
            Some(Kind::MotorCommand) => codec::decode::<MotorCommand>(&m.data).map(|c| {
                motor_cmd.insert(c.header.stamp.to_nanos(), c.torque);
            }),
            Some(Kind::HybridTrajectory) => codec::decode::<HybridTrajectory>(&m.data).map(|h| {
                let start = h.header.stamp.to_nanos();
                if start > 0 && h.dt > 0.0 {
                    plans.push(Plan {
                        start,
                        dt: h.dt,
                        span: PhaseSpan {
                            tracking_start: h.tracking_start as usize,
                            tracking_end: h.tracking_end as usize,
                            hold_at_end: h.hold_at_end,
                        },
                        theta_ref: h.theta_ref,
                        tau_pam: h.tau_pam,
                    });
                }
            }),
            _ => Ok(()),
        };
        if let Err(e) = r {
            error = Some(what(e));
        }
    })
    .map_err(|e| e.to_string())?;
    if let Some(e) = error {
        return Err(format!("a message did not decode: {e}"));
    }
    if states.is_empty() {
        return Err(format!(
            "{}: no sensor_msgs/msg/JointState messages to plot (topics: {})",
            bag.path.display(),
            bag.topics
                .iter()
                .map(|t| t.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    states.sort_by_key(|s| s.0);
    states.dedup_by_key(|s| s.0);
    plans.sort_by_key(|p| p.start);
    let t0 = states[0].0;
    let plan_at = |stamp: i64| -> Option<(f64, f64)> {
        let p = plans.iter().rev().find(|p| p.start <= stamp)?;
        let k = ((stamp - p.start) as f64 * 1e-9 / p.dt).round() as usize;
        Some((
            *p.theta_ref.get(k)?,
            p.tau_pam.get(k).copied().unwrap_or(f64::NAN),
        ))
    };
    let mut s = Series {
        title: format!(
            "bag {}: {} joint states over {:.1} s, {} plan(s)",
            bag.path.file_name().map_or_else(
                || bag.path.display().to_string(),
                |n| n.to_string_lossy().into_owned()
            ),
            states.len(),
            (states[states.len() - 1].0 - t0) as f64 * 1e-9,
            plans.len()
        ),
        phases: plans
            .iter()
            .flat_map(|p| {
                let start = (p.start - t0) as f64 * 1e-9;
                phase_spans(start, p.dt, p.theta_ref.len(), &p.span)
            })
            .collect(),
        ..Series::default()
    };
    for &(stamp, theta) in &states {
        s.t.push((stamp - t0) as f64 * 1e-9);
        s.theta.push(theta);
        let (r, tp) = plan_at(stamp).unwrap_or((f64::NAN, f64::NAN));
        s.theta_ref.push(r);
        s.pam_state.push(tp);
        let (torque, pressure) = pam.get(&stamp).copied().unwrap_or((f64::NAN, f64::NAN));
        s.pam_torque.push(torque);
        s.pressure_measured.push(pressure);
        s.pressure_command
            .push(pressure_cmd.get(&stamp).copied().unwrap_or(f64::NAN));
        s.motor_torque
            .push(motor_cmd.get(&stamp).copied().unwrap_or(f64::NAN));
    }
    Ok(s)
}
