//! An execution by receding horizon (docs/model.md §15): the core's [`Mpc`] on a thread of
//! its own, so that a cycle never waits for the node's executor. It takes the newest arm
//! state (older ones that came during a cycle are skipped, and counted), runs a cycle, and
//! hands the policy back to the planner's loop, which publishes it on `~/trajectory` with
//! the execution's plan id: the controllers splice it in at its start and carry their PI
//! integral on. The thread reads the clock only to time its cycles.

use pe_hybrid::control::PlannedTrajectory;
use pe_hybrid::mpc::Mpc;
use pe_hybrid::State;
use std::sync::mpsc;
use std::time::Instant;

/// What the MPC thread hands back.
#[derive(Debug)]
pub enum MpcOutput {
    /// A cycle's policy.
    Policy {
        policy: PlannedTrajectory,
        /// The window's first task step.
        offset: usize,
        /// Wall time of the cycle [s].
        cycle: f64,
        iterations: usize,
        /// States that came during the last cycle and were skipped for a newer one.
        skipped: usize,
    },
    /// The task's end is reached: the last policy covers it.
    Done,
    /// A cycle failed; the last policy runs on to its end.
    Failed(String),
}

/// The outputs of MPC threads, each tagged with its execution's plan id (a thread's last
/// outputs may still be queued when the next execution's thread starts).
pub type MpcOutputs = tokio::sync::mpsc::UnboundedReceiver<(u64, MpcOutput)>;

/// The running MPC thread: send it arm states; its policies come on the [`MpcOutputs`]
/// returned by [`MpcThread::spawn`].
pub struct MpcThread {
    states: Option<mpsc::Sender<(f64, State)>>,
    pub plan_id: u64,
    /// The execution's start: states before it are not sent.
    pub start: f64,
    join: Option<std::thread::JoinHandle<()>>,
}

impl MpcThread {
    /// Starts the loop of `mpc`, whose policies carry `plan_id` from `start` on.
    pub fn spawn(mut mpc: Mpc, plan_id: u64, start: f64) -> std::io::Result<(Self, MpcOutputs)> {
        let (tx, rx) = mpsc::channel::<(f64, State)>();
        let (out, outputs) = tokio::sync::mpsc::unbounded_channel();
        let join = std::thread::Builder::new()
            .name(format!("mpc-{plan_id}"))
            .spawn(move || {
                while let Ok(mut s) = rx.recv() {
                    let mut skipped = 0;
                    while let Ok(newer) = rx.try_recv() {
                        s = newer;
                        skipped += 1;
                    }
                    let t0 = Instant::now();
                    let msg = match mpc.cycle(s.0, s.1) {
                        Ok(Some(c)) => MpcOutput::Policy {
                            policy: c.policy,
                            offset: c.offset,
                            cycle: t0.elapsed().as_secs_f64(),
                            iterations: c.iterations,
                            skipped,
                        },
                        Ok(None) => MpcOutput::Done,
                        Err(e) => MpcOutput::Failed(e.to_string()),
                    };
                    let end = !matches!(msg, MpcOutput::Policy { .. });
                    if out.send((plan_id, msg)).is_err() || end {
                        break;
                    }
                }
            })?;
        Ok((
            Self {
                states: Some(tx),
                plan_id,
                start,
                join: Some(join),
            },
            outputs,
        ))
    }

    /// A new arm state (at or after the start).
    pub fn send(&self, t: f64, x: State) {
        if t + 1e-9 >= self.start {
            if let Some(tx) = &self.states {
                let _ = tx.send((t, x));
            }
        }
    }

    /// Ends the loop after its current cycle, without waiting for it (the caller is the
    /// node's executor). Outputs it queued before, and the one of a cycle still running,
    /// may still be read: they carry its plan id.
    pub fn stop(&mut self) {
        self.states = None;
        // Detached: the thread sees its input closed and ends by itself.
        drop(self.join.take());
    }
}

impl Drop for MpcThread {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Width of a bin of [`CycleStats`] [s].
const BIN: f64 = 10e-6;
/// Bins of [`CycleStats`]: cycles up to 100 ms to 10 us; longer ones in the last.
const BINS: usize = 10_000;

/// The cycle times of an execution, for its report: a histogram of fixed size, so that a
/// long execution's cycles take no more memory than a short one's.
#[derive(Debug, Clone)]
pub struct CycleStats {
    bins: Vec<u32>,
    cycles: u64,
    max: f64,
    pub skipped: usize,
    pub iterations: usize,
}

impl Default for CycleStats {
    fn default() -> Self {
        Self {
            bins: vec![0; BINS],
            cycles: 0,
            max: 0.0,
            skipped: 0,
            iterations: 0,
        }
    }
}

impl CycleStats {
    /// A cycle of `seconds`.
    pub fn push(&mut self, seconds: f64) {
        let bin = ((seconds.max(0.0) / BIN) as usize).min(BINS - 1);
        self.bins[bin] = self.bins[bin].saturating_add(1);
        self.cycles += 1;
        self.max = self.max.max(seconds);
    }

    /// The cycles' time at quantile `q` [s]: the upper edge of its bin.
    fn quantile(&self, q: f64) -> f64 {
        let rank = ((self.cycles - 1) as f64 * q).round() as u64;
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen > rank {
                return ((i + 1) as f64 * BIN).min(self.max);
            }
        }
        self.max
    }

    /// `cycles, p50, p99, max` [ms], and how many took longer than `period` [s].
    pub fn summary(&self, period: f64) -> String {
        if self.cycles == 0 {
            return "no MPC cycle ran".into();
        }
        // Cycles in bins that end at or below the period are within it.
        let within: u64 = self.bins[..((period / BIN).round() as usize).min(BINS)]
            .iter()
            .map(|&n| u64::from(n))
            .sum();
        let misses = self.cycles - within;
        format!(
            "{} MPC cycles ({:.1} iterations each): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; {misses} over the {:.1} ms period; {} joint states skipped while a cycle ran",
            self.cycles,
            self.iterations as f64 / self.cycles as f64,
            1e3 * self.quantile(0.5),
            1e3 * self.quantile(0.99),
            1e3 * self.max,
            period * 1e3,
            self.skipped
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pe_hybrid::model::ModelParams;
    use pe_hybrid::mpc::MpcSettings;
    use pe_hybrid::phases::PhaseSettings;
    use pe_hybrid::plan::plan;
    use pe_hybrid::preset::{Overrides, Preset};

    #[test]
    fn the_thread_plans_from_the_newest_state_and_stops_when_told() {
        let model = ModelParams::default();
        let p = Preset::builtin("paper-deg").unwrap();
        let spec = p
            .to_spec(&Overrides {
                duration: Some(2.0),
                ..Default::default()
            })
            .unwrap()
            .executed_from(State::zeros(), PhaseSettings::default());
        let planned = plan(&model, &spec, &p.solver, |_| {}).unwrap();
        let mpc = Mpc::new(&model, &planned, 7, 10.0, MpcSettings::default(), p.solver).unwrap();
        let (mut th, mut outputs) = MpcThread::spawn(mpc, 7, 10.0).unwrap();
        // Before the start: not sent.
        th.send(9.0, State::zeros());
        th.send(10.0, State::zeros());
        let got = outputs.blocking_recv().unwrap();
        let (7, MpcOutput::Policy { policy, offset, .. }) = got else {
            panic!("{got:?}")
        };
        assert_eq!((policy.plan_id, offset), (7, 0));
        assert!((policy.start - 10.0).abs() < 1e-12);
        th.send(10.4, State::zeros());
        let (_, MpcOutput::Policy { policy, offset, .. }) = outputs.blocking_recv().unwrap() else {
            panic!()
        };
        assert_eq!(offset, 100);
        assert!((policy.start - 10.4).abs() < 1e-9);
        th.stop();
        th.send(10.8, State::zeros());
        // The thread has ended: its sender is gone and nothing more comes.
        assert!(outputs.blocking_recv().is_none());
    }

    #[test]
    fn cycle_stats_take_the_same_memory_for_any_number_of_cycles_and_keep_their_quantiles() {
        let mut s = CycleStats::default();
        let cap = s.bins.capacity();
        // 1000 cycles of 0.50 .. 1.499 ms, one of 150 ms (beyond the last bin).
        for k in 0..1000 {
            s.push(0.5e-3 + k as f64 * 1e-6);
        }
        s.push(0.150);
        assert_eq!(s.bins.capacity(), cap);
        let text = s.summary(0.004);
        assert!(text.starts_with("1001 MPC cycles"), "{text}");
        // Quantiles to the bin's 10 us.
        assert!(
            (s.quantile(0.5) - 1.0e-3).abs() <= 11e-6,
            "{}",
            s.quantile(0.5)
        );
        assert!(
            (s.quantile(0.99) - 1.49e-3).abs() <= 11e-6,
            "{}",
            s.quantile(0.99)
        );
        assert!(
            text.contains("max 150.000 ms") && text.contains("1 over the 4.0 ms period"),
            "{text}"
        );
    }
}
