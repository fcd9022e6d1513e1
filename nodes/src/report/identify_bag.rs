//! A recorded run as the identification's [`Record`]: one row per joint state, with the PAM
//! state of the same stamp; the commands each row's period applied are read from the next
//! row (the bridge reports what it applied: `PamState.pressure_command`, and the motor
//! torque inside `JointState.effort = PAM torque + motor torque`), so whatever the safety
//! layer clamped is what the fit sees.
//!
//! Rows are kept where a plan was being executed (a motor command with a plan id), unless
//! `all_rows`; contiguous runs of at least `MIN_SPAN` rows are joined end to end.

use crate::bag::codec::{self, Kind};
use crate::bag::BagReader;
use pe_hybrid::identify::Record;
use pe_hybrid_msgs::{JointState, MotorCommand, PamState};
use std::collections::HashMap;

/// The shortest contiguous run kept [rows] (4 s at 250 Hz).
pub const MIN_SPAN: usize = 1000;

/// What one bag gave.
#[derive(Debug, Clone)]
pub struct BagRecord {
    pub record: Record,
    /// Contiguous runs joined.
    pub spans: usize,
    /// Joint states in the bag.
    pub joint_states: usize,
    /// Joint states with a stamp seen before (a replayed message), left out.
    pub duplicates: usize,
}

/// The record of the run in `bag`; an error naming what is missing.
pub fn record_from_bag(bag: &mut BagReader, all_rows: bool) -> Result<BagRecord, String> {
    let mut states: Vec<(i64, f64, f64)> = vec![];
    let mut pam: HashMap<i64, PamState> = HashMap::new();
    let mut driven: HashMap<i64, bool> = HashMap::new();
    let mut error: Option<String> = None;
    bag.for_each(|topics, m| {
        if error.is_some() {
            return;
        }
        let t = &topics[m.topic];
        let r: Result<(), String> = match Kind::from_type_name(&t.type_name) {
            Some(Kind::JointState) => codec::decode::<JointState>(&m.data).map(|js| {
                if let (Some(&p), Some(&e)) = (js.position.first(), js.effort.first()) {
                    states.push((js.header.stamp.to_nanos(), p, e));
                }
            }),
            Some(Kind::PamState) => codec::decode::<PamState>(&m.data).map(|s| {
                pam.insert(s.header.stamp.to_nanos(), s);
            }),
            Some(Kind::MotorCommand) => codec::decode::<MotorCommand>(&m.data).map(|c| {
                driven.insert(c.header.stamp.to_nanos(), c.plan_id != 0);
            }),
            _ => Ok(()),
        };
        if let Err(e) = r {
            error = Some(format!("{} ({}): {e}", t.name, t.type_name));
        }
    })
    .map_err(|e| e.to_string())?;
    if let Some(e) = error {
        return Err(format!("a message did not decode: {e}"));
    }
    for kind in [Kind::JointState, Kind::PamState, Kind::MotorCommand] {
        let named: Vec<&str> = bag
            .topics
            .iter()
            .filter(|t| Kind::from_type_name(&t.type_name) == Some(kind))
            .map(|t| t.name.as_str())
            .collect();
        if named.len() > 1 {
            return Err(format!(
                "several {} topics ({}): record only the plant bridge's (the recorder's `topics` parameter)",
                kind.type_name(),
                named.join(", ")
            ));
        }
    }
    let topics = || {
        bag.topics
            .iter()
            .map(|t| format!("{} ({})", t.name, t.type_name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if states.is_empty() {
        return Err(format!(
            "no sensor_msgs/msg/JointState with a position and an effort (the plant \
             bridge's joint_states); topics: {}",
            topics()
        ));
    }
    if pam.is_empty() {
        return Err(format!(
            "no pe_hybrid_msgs/msg/PamState (the plant bridge's pam/state: load cell and \
             pressure); topics: {}",
            topics()
        ));
    }
    if !all_rows && driven.is_empty() {
        return Err(format!(
            "no pe_hybrid_msgs/msg/MotorCommand, so no way to tell when a plan ran (pass \
             --all-rows to use every row); topics: {}",
            topics()
        ));
    }
    states.sort_by_key(|s| s.0);
    let before = states.len();
    states.dedup_by_key(|s| s.0);
    let duplicates = before - states.len();
    let dt = median_step(&states);
    let joint_states = states.len();
    // Contiguous runs of usable rows: row k needs its PAM state and row k+1 (its commands).
    let mut runs: Vec<Record> = vec![];
    let mut cur = Record {
        dt,
        ..Default::default()
    };
    let flush = |cur: &mut Record, runs: &mut Vec<Record>| {
        if cur.len() >= MIN_SPAN {
            runs.push(std::mem::take(cur));
        } else {
            cur.theta.clear();
            cur.pressure.clear();
            cur.pressure_command.clear();
            cur.force.clear();
            cur.pam_torque.clear();
            cur.motor_torque.clear();
        }
        cur.dt = dt;
    };
    let step_ns = (dt * 1e9).round() as i64;
    for w in states.windows(2) {
        let ((s0, theta, _), (s1, _, effort1)) = (w[0], w[1]);
        let usable = (s1 - s0 - step_ns).abs() <= step_ns / 4
            && (all_rows || driven.get(&s0).copied().unwrap_or(false));
        match (usable, pam.get(&s0), pam.get(&s1)) {
            (true, Some(p0), Some(p1)) => {
                cur.theta.push(theta);
                cur.pressure.push(p0.pressure);
                cur.force.push(p0.force);
                cur.pam_torque.push(p0.torque);
                cur.pressure_command.push(p1.pressure_command);
                cur.motor_torque.push(effort1 - p1.torque);
            }
            _ => flush(&mut cur, &mut runs),
        }
    }
    flush(&mut cur, &mut runs);
    if runs.is_empty() {
        return Err(format!(
            "no run of {MIN_SPAN} consecutive rows{} with PAM states ({} joint states, \
             {} PAM states)",
            if all_rows { "" } else { " while a plan ran" },
            joint_states,
            pam.len()
        ));
    }
    let spans = runs.len();
    let record = Record::concat(&runs).map_err(|e| e.to_string())?;
    Ok(BagRecord {
        record,
        spans,
        joint_states,
        duplicates,
    })
}

/// The median spacing of the stamps [s].
fn median_step(states: &[(i64, f64, f64)]) -> f64 {
    let mut d: Vec<i64> = states.windows(2).map(|w| w[1].0 - w[0].0).collect();
    if d.is_empty() {
        return 0.004;
    }
    d.sort_unstable();
    d[d.len() / 2] as f64 * 1e-9
}
