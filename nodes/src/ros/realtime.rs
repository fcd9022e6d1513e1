//! Real-time options for a control loop's thread, as ros2_control's `thread_priority`:
//! SCHED_FIFO priority, CPU affinity, locked memory. Where the OS refuses one, the caller
//! gets one warning line per option and the loop runs on without it.

use serde::{Deserialize, Serialize};

/// `realtime:` parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeParams {
    /// SCHED_FIFO priority of the loop thread, 1 to 99 (ros2_control uses 50); 0: the normal
    /// scheduler.
    pub thread_priority: i32,
    /// Pin the loop thread to this CPU; -1: no pinning.
    pub cpu_affinity: i64,
    /// Lock all current and future memory (mlockall), so that no page fault stalls the loop.
    pub lock_memory: bool,
}

impl Default for RealtimeParams {
    fn default() -> Self {
        Self {
            thread_priority: 0,
            cpu_affinity: -1,
            lock_memory: false,
        }
    }
}

impl RealtimeParams {
    pub fn validate(&self) -> Result<(), String> {
        if !(0..=99).contains(&self.thread_priority) {
            return Err(format!(
                "parameter `realtime.thread_priority` = {} must be in [0, 99] (0: normal scheduling)",
                self.thread_priority
            ));
        }
        if self.cpu_affinity < -1 || self.cpu_affinity >= 1024 {
            return Err(format!(
                "parameter `realtime.cpu_affinity` = {} must be -1 (none) or a CPU number",
                self.cpu_affinity
            ));
        }
        Ok(())
    }

    /// Applies the options to the calling thread. Returns one line per option the OS
    /// refused (empty: all applied, or none asked for).
    pub fn apply(&self) -> Vec<String> {
        let mut refused = Vec::new();
        if self.lock_memory {
            // SAFETY: mlockall takes flags only.
            let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
            if r != 0 {
                refused.push(format!(
                    "realtime.lock_memory: mlockall refused ({}); memory stays pageable",
                    std::io::Error::last_os_error()
                ));
            }
        }
        if self.cpu_affinity >= 0 {
            let cpu = self.cpu_affinity as usize;
            // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET bounds-checks nothing,
            // so the CPU number is checked against the set's size first (validate: < 1024).
            let r = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            if r != 0 {
                refused.push(format!(
                    "realtime.cpu_affinity: pinning to CPU {cpu} refused ({}); the thread may run on any CPU",
                    std::io::Error::last_os_error()
                ));
            }
        }
        if self.thread_priority > 0 {
            let param = libc::sched_param {
                sched_priority: self.thread_priority,
            };
            // SAFETY: pid 0 is the calling thread; param is a valid sched_param.
            let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
            if r != 0 {
                refused.push(format!(
                    "realtime.thread_priority: SCHED_FIFO priority {} refused ({}); running with normal scheduling (needs CAP_SYS_NICE or an rtprio limit)",
                    self.thread_priority,
                    std::io::Error::last_os_error()
                ));
            }
        }
        refused
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_values_are_named_and_nothing_asked_is_nothing_refused() {
        assert!(RealtimeParams::default().apply().is_empty());
        let e = RealtimeParams {
            thread_priority: 100,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("realtime.thread_priority"), "{e}");
        let e = RealtimeParams {
            cpu_affinity: -2,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("realtime.cpu_affinity"), "{e}");
    }

    #[test]
    fn a_cpu_that_does_not_exist_is_refused_with_one_line() {
        let r = RealtimeParams {
            cpu_affinity: 1023,
            ..Default::default()
        }
        .apply();
        assert_eq!(r.len(), 1, "{r:?}");
        assert!(r[0].contains("CPU 1023"), "{r:?}");
    }
}
