//! The emulator's I/O loop: a std UDP socket in one thread, paced by the wall clock
//! (250 Hz) or, with `lockstep`, by the host's answers.
//!
//! Each period: wait (receiving commands), [`Board::step`], scheduled events (e-stop,
//! reboot, signals), build the sensor packet, pass it through the impaired [`Link`], queue
//! its datagrams, write a log line. Datagrams go to the configured peer and to the address
//! the last well-formed command came from.
//!
//! Waiting: a blocking receive wakes at once on a datagram, but its timeout only has the
//! kernel tick's resolution, so the last few milliseconds before a deadline are polled with
//! short sleeps instead.

use super::board::Board;
use super::link::{Datagram, Link};
use super::log::LogRecord;
use pe_hybrid::hardware::SENSOR_PACKET_LEN;
use serde::Serialize;
use std::io::{self, ErrorKind, Write};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Below this much time left, poll instead of blocking (a kernel tick or more).
const FINE_WINDOW: Duration = Duration::from_millis(6);
/// The poll interval in the fine window.
const FINE_SLICE: Duration = Duration::from_micros(250);
/// The longest a blocking receive waits before the stop flag is checked again.
const MAX_BLOCK: Duration = Duration::from_millis(50);

/// How the loop runs.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// A configured peer that gets every sensor packet.
    pub peer: Option<SocketAddr>,
    /// Advance only when the newest sensor packet is answered (or the timeout passes).
    pub lockstep: bool,
    pub lockstep_timeout: Duration,
    /// Stop after this much run time [s].
    pub duration_s: Option<f64>,
    /// Press the e-stop at this run time [s] ...
    pub estop_at_s: Option<f64>,
    /// ... and release it this much later [s] (default: held).
    pub estop_for_s: Option<f64>,
    /// Reboot the board at this run time [s].
    pub reboot_at_s: Option<f64>,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            peer: None,
            lockstep: false,
            lockstep_timeout: Duration::from_millis(200),
            duration_s: None,
            estop_at_s: None,
            estop_for_s: None,
            reboot_at_s: None,
        }
    }
}

/// Requests from outside the loop (signal handlers, tests).
#[derive(Debug, Clone, Default)]
pub struct Controls {
    stop: Arc<AtomicBool>,
    press: Arc<AtomicBool>,
    release: Arc<AtomicBool>,
}

impl Controls {
    /// Ends the loop within one period (or one blocking slice).
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// Presses the e-stop input at the next period boundary.
    pub fn press_estop(&self) {
        self.press.store(true, Ordering::SeqCst);
    }

    /// Releases the e-stop input at the next period boundary (after a press requested in
    /// the same period, so a quick press-release still latches).
    pub fn release_estop(&self) {
        self.release.store(true, Ordering::SeqCst);
    }

    fn take_press(&self) -> bool {
        self.press.swap(false, Ordering::SeqCst)
    }

    fn take_release(&self) -> bool {
        self.release.swap(false, Ordering::SeqCst)
    }
}

/// What the loop did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct RunCounters {
    pub periods: u64,
    /// Datagrams sent (one per destination).
    pub sent: u64,
    pub send_errors: u64,
    /// Periods that started more than a period late (the schedule was reset).
    pub overruns: u64,
    /// Lockstep waits that ended by the timeout.
    pub lockstep_timeouts: u64,
    /// Lockstep waits that ended because an incoming datagram was dropped by `--loss`.
    pub lockstep_lost: u64,
}

struct Loop<'a, 'w> {
    board: &'a mut Board,
    link: &'a mut Link,
    socket: &'a UdpSocket,
    opts: &'a RunOptions,
    controls: &'a Controls,
    log: Option<&'w mut dyn Write>,
    queue: Vec<(Instant, [u8; SENSOR_PACKET_LEN])>,
    out: Vec<Datagram>,
    learned: Option<SocketAddr>,
    counters: RunCounters,
    blocking: Option<bool>,
    buf: [u8; 2048],
    /// The sensor sequence this period's wait is for (sent valid this period).
    awaited: Option<u32>,
    estop_pressed_by_schedule: bool,
    estop_released_by_schedule: bool,
    rebooted: bool,
}

/// Runs the board on `socket` until the duration passes or a stop is requested.
pub fn run(
    board: &mut Board,
    link: &mut Link,
    socket: &UdpSocket,
    opts: &RunOptions,
    controls: &Controls,
    log: Option<&mut dyn Write>,
) -> io::Result<RunCounters> {
    let mut l = Loop {
        board,
        link,
        socket,
        opts,
        controls,
        log,
        queue: Vec::with_capacity(16),
        out: Vec::with_capacity(4),
        learned: None,
        counters: RunCounters::default(),
        blocking: None,
        buf: [0; 2048],
        awaited: None,
        estop_pressed_by_schedule: false,
        estop_released_by_schedule: false,
        rebooted: false,
    };
    let result = if opts.lockstep {
        l.run_lockstep()
    } else {
        l.run_realtime()
    };
    // The last period's packet goes out before the loop ends (jittered ones still due
    // later are dropped).
    l.flush(Instant::now());
    result.map(|()| l.counters)
}

impl Loop<'_, '_> {
    fn run_realtime(&mut self) -> io::Result<()> {
        let period_us = self.board.period_us();
        let period = Duration::from_micros(period_us);
        let mut period_start = Instant::now();
        self.emit()?;
        loop {
            let deadline = period_start + period;
            loop {
                let now = Instant::now();
                self.flush(now);
                if self.controls.stop_requested() {
                    return Ok(());
                }
                if now >= deadline {
                    break;
                }
                let wake = self.next_release().map_or(deadline, |r| r.min(deadline));
                if let Some((n, from)) = self.recv_until(wake)? {
                    let elapsed = Instant::now().saturating_duration_since(period_start);
                    let into = (elapsed.as_micros() as u64).min(period_us - 1);
                    let now_us = self.board.board_time_us() + into;
                    self.handle(n, from, now_us);
                }
            }
            period_start = deadline;
            if Instant::now() > period_start + period {
                self.counters.overruns += 1;
                period_start = Instant::now();
            }
            if !self.end_period()? {
                return Ok(());
            }
        }
    }

    fn run_lockstep(&mut self) -> io::Result<()> {
        let timeout = self.opts.lockstep_timeout;
        self.emit()?;
        loop {
            let wait_start = Instant::now();
            loop {
                let now = Instant::now();
                self.flush(now);
                if self.controls.stop_requested() {
                    return Ok(());
                }
                // Until a peer is known nothing can be answered: the board's clock waits.
                let reachable = self.has_destination();
                if reachable {
                    if self.awaited.is_none() && self.queue.is_empty() {
                        break; // nothing valid went out this period: no answer to wait for
                    }
                    if self.answered() {
                        break;
                    }
                    if now >= wait_start + timeout {
                        self.counters.lockstep_timeouts += 1;
                        break;
                    }
                }
                let mut wake = if reachable {
                    wait_start + timeout
                } else {
                    now + MAX_BLOCK
                };
                if let Some(r) = self.next_release() {
                    wake = wake.min(r);
                }
                if let Some((n, from)) = self.recv_until(wake)? {
                    let now_us = self.board.board_time_us();
                    if self.handle(n, from, now_us) && reachable {
                        self.counters.lockstep_lost += 1;
                        break; // the answer (or what stood for it) was lost on the way
                    }
                }
            }
            if !self.end_period()? {
                return Ok(());
            }
        }
    }

    /// The step, the events, the next sensor packet and the log line; false when the
    /// duration is over.
    fn end_period(&mut self) -> io::Result<bool> {
        self.board.step();
        self.counters.periods += 1;
        self.events();
        self.emit()?;
        let done = self
            .opts
            .duration_s
            .is_some_and(|d| self.board.run_time_us() >= (d * 1e6).round() as u64);
        Ok(!done)
    }

    /// E-stop requests (signals, then the schedule) and a scheduled reboot.
    fn events(&mut self) {
        if self.controls.take_press() {
            self.board.set_estop(true);
        }
        if self.controls.take_release() {
            self.board.set_estop(false);
        }
        let t = self.board.run_time_us();
        let us = |s: f64| (s * 1e6).round() as u64;
        if let Some(at) = self.opts.estop_at_s {
            if !self.estop_pressed_by_schedule && t >= us(at) {
                self.estop_pressed_by_schedule = true;
                self.board.set_estop(true);
            }
            if let Some(hold) = self.opts.estop_for_s {
                if self.estop_pressed_by_schedule
                    && !self.estop_released_by_schedule
                    && t >= us(at + hold)
                {
                    self.estop_released_by_schedule = true;
                    self.board.set_estop(false);
                }
            }
        }
        if let Some(at) = self.opts.reboot_at_s {
            if !self.rebooted && t >= us(at) {
                self.rebooted = true;
                self.board.reboot();
            }
        }
    }

    /// Builds this period's sensor packet (unless stalled), queues what the link makes of
    /// it, and logs the period.
    fn emit(&mut self) -> io::Result<()> {
        let t = self.board.run_time_us();
        self.awaited = None;
        let (sequence, bits) = if self.link.stalled(t) {
            self.link.note_stall();
            let b = &self.board;
            (None, (b.input_bits(), b.status_bits(), b.fault_bits()))
        } else {
            let packet = self.board.sensor_packet();
            self.out.clear();
            self.link.outgoing(&packet, t, &mut self.out);
            let now = Instant::now();
            for d in self.out.drain(..) {
                self.queue
                    .push((now + Duration::from_micros(d.delay_us), d.bytes));
                if d.valid && d.sequence == packet.sequence {
                    self.awaited = Some(packet.sequence);
                }
            }
            (
                Some(packet.sequence),
                (packet.inputs, packet.status, packet.faults),
            )
        };
        if let Some(w) = self.log.as_mut() {
            LogRecord::new(
                self.board,
                self.link.counters(),
                &self.counters,
                sequence,
                bits,
            )
            .write_line(w)?;
        }
        Ok(())
    }

    /// The newest accepted command answers the sensor packet this period waits for.
    fn answered(&self) -> bool {
        match (self.awaited, self.board.last_answers()) {
            (Some(a), Some(l)) => l.wrapping_sub(a) as i32 >= 0,
            _ => false,
        }
    }

    fn has_destination(&self) -> bool {
        self.opts.peer.is_some() || self.learned.is_some()
    }

    fn next_release(&self) -> Option<Instant> {
        self.queue.iter().map(|(at, _)| *at).min()
    }

    /// Sends every queued datagram that is due. With nobody to send to, real time drops
    /// them (as a board would), lockstep keeps them for the first peer.
    fn flush(&mut self, now: Instant) {
        if !self.has_destination() {
            if !self.opts.lockstep {
                self.queue.retain(|(at, _)| *at > now);
            }
            return;
        }
        let mut i = 0;
        while i < self.queue.len() {
            if self.queue[i].0 > now {
                i += 1;
                continue;
            }
            let (_, bytes) = self.queue.remove(i);
            let learned = self.learned.filter(|a| Some(*a) != self.opts.peer);
            for to in self.opts.peer.into_iter().chain(learned) {
                match self.socket.send_to(&bytes, to) {
                    Ok(_) => self.counters.sent += 1,
                    Err(_) => self.counters.send_errors += 1,
                }
            }
        }
    }

    /// Hands a datagram to the board unless the link loses it; true if it was lost. A
    /// well-formed command, accepted or not, makes its sender the learned peer.
    fn handle(&mut self, n: usize, from: SocketAddr, now_us: u64) -> bool {
        if self.link.drop_incoming() {
            return true;
        }
        let well_formed = match self.board.receive(&self.buf[..n], now_us) {
            Ok(()) => true,
            Err(r) => r.is_well_formed(),
        };
        if well_formed {
            self.learned = Some(from);
        }
        false
    }

    fn set_blocking(&mut self, blocking: bool) -> io::Result<()> {
        if self.blocking != Some(blocking) {
            self.socket.set_nonblocking(!blocking)?;
            self.blocking = Some(blocking);
        }
        Ok(())
    }

    /// Receives one datagram before `until`, or none (also when a stop is requested).
    fn recv_until(&mut self, until: Instant) -> io::Result<Option<(usize, SocketAddr)>> {
        loop {
            let left = until.saturating_duration_since(Instant::now());
            let coarse = left > FINE_WINDOW;
            if coarse {
                self.set_blocking(true)?;
                self.socket
                    .set_read_timeout(Some((left - FINE_WINDOW).clamp(FINE_SLICE, MAX_BLOCK)))?;
            } else {
                self.set_blocking(false)?;
            }
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, from)) => return Ok(Some((n, from))),
                Err(e) if is_transient(&e) => {}
                Err(e) => return Err(io::Error::new(e.kind(), format!("udp receive: {e}"))),
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() || self.controls.stop_requested() {
                return Ok(None);
            }
            if !coarse {
                std::thread::sleep(left.min(FINE_SLICE));
            }
        }
    }
}

/// Errors a receive loop just retries: nothing yet, a signal, an ICMP error from a peer
/// that went away.
fn is_transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::WouldBlock
            | ErrorKind::TimedOut
            | ErrorKind::Interrupted
            | ErrorKind::ConnectionRefused
            | ErrorKind::ConnectionReset
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emulator::board::BoardConfig;
    use crate::emulator::link::LinkConfig;
    use pe_hybrid::hardware::{enable, status, Calibration, CommandPacket, SensorPacket};
    use pe_hybrid::model::ModelParams;
    use pe_hybrid::plant::SimConfig;

    fn board() -> Board {
        Board::new(
            &ModelParams::default(),
            &SimConfig::default(),
            &Calibration::default(),
            &BoardConfig::default(),
        )
    }

    /// A host over real UDP on localhost: it says hello, then answers every sensor packet;
    /// in lockstep the board takes exactly one step per answer.
    #[test]
    fn lockstep_over_udp() {
        let board_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = board_socket.local_addr().unwrap();
        let host = UdpSocket::bind("127.0.0.1:0").unwrap();
        host.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let controls = Controls::default();
        let opts = RunOptions {
            lockstep: true,
            lockstep_timeout: Duration::from_secs(5),
            duration_s: Some(0.2),
            ..Default::default()
        };
        let worker = std::thread::spawn(move || {
            let mut b = board();
            let mut link = Link::new(&LinkConfig::default());
            let mut log = Vec::new();
            let counters = run(
                &mut b,
                &mut link,
                &board_socket,
                &opts,
                &controls,
                Some(&mut log),
            )
            .unwrap();
            (b, counters, log)
        });
        let cal = Calibration::default();
        let mut seq = 0u32;
        let mut command = |answers: &SensorPacket, enable: u8| {
            seq += 1;
            CommandPacket {
                sequence: seq,
                board_time_us: answers.board_time_us,
                regulator_dac: cal.regulator_dac(0.3).code,
                motor_dac: cal.motor_dac(2.0).code,
                enable,
                answers: answers.sequence,
            }
            .encode()
        };
        // Hello: answers packet 0 with enables off (re-arms the freshly booted board).
        host.send_to(&command(&SensorPacket::default(), 0), addr)
            .unwrap();
        let mut buf = [0u8; 128];
        let mut packets = Vec::new();
        while let Ok((n, _)) = host.recv_from(&mut buf) {
            let p = SensorPacket::decode(&buf[..n]).unwrap();
            packets.push(p);
            let en = enable::VALVE | enable::DRIVER;
            host.send_to(&command(&p, en), addr).unwrap();
            if p.board_time_us >= 200_000 {
                break;
            }
        }
        let (b, counters, log) = worker.join().unwrap();
        assert_eq!(counters.periods, 50);
        assert_eq!(counters.lockstep_timeouts, 0);
        // Packets 0 ..= 50, each once, 4 ms apart.
        for (k, p) in packets.iter().enumerate() {
            assert_eq!(p.sequence, k as u32);
            assert_eq!(p.board_time_us, 4000 * k as u64);
            assert_ne!(p.status & status::EMULATED, 0);
        }
        assert_eq!(packets.len(), 51);
        assert_eq!(packets[0].status & status::BOOTED, status::BOOTED);
        assert_eq!(packets[50].status & status::BOOTED, 0);
        assert_ne!(packets[50].status & status::VALVE_ENABLED, 0);
        assert_eq!(b.outputs().enable, enable::VALVE | enable::DRIVER);
        assert!((b.outputs().pressure - 0.3).abs() < 1e-4);
        assert_eq!(b.counters().watchdog_trips, 0);
        let text = String::from_utf8(log).unwrap();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 51);
        assert_eq!(lines[50]["sequence"], 50);
        assert_eq!(lines[50]["enable"], 3);
        assert!(lines[50]["board"]["accepted"].as_u64().unwrap() >= 50);
    }

    /// Real time with nobody listening: the loop paces itself and stops on request.
    #[test]
    fn realtime_paces_and_stops() {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        let controls = Controls::default();
        let stopper = controls.clone();
        let t0 = Instant::now();
        let worker = std::thread::spawn(move || {
            let mut b = board();
            let mut link = Link::new(&LinkConfig::default());
            let c = run(
                &mut b,
                &mut link,
                &socket,
                &RunOptions::default(),
                &controls,
                None,
            )
            .unwrap();
            (b, c)
        });
        std::thread::sleep(Duration::from_millis(200));
        stopper.request_stop();
        let (b, c) = worker.join().unwrap();
        let wall = t0.elapsed().as_secs_f64();
        // About 50 periods in 0.2 s (a loaded machine may fall behind, never ahead).
        assert!(
            c.periods <= (wall * 250.0).ceil() as u64 + 1,
            "{c:?} in {wall}"
        );
        assert!(c.periods >= 10, "{c:?}");
        assert_eq!(c.sent, 0);
        assert!(b.watchdog_latched());
    }
}
