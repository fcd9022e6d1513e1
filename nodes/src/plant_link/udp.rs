//! The real arm's I/O board over UDP as a [`PlantDriver`]: the board's sensor packets clock
//! the loop; every sample is answered by one command packet. The protocol is in
//! `docs/hardware-protocol.md`; the packet logic (sequence, calibration, velocity) is the
//! core's [`BoardFrontEnd`], this file only moves datagrams.

use super::{PlantDriver, Sample};
use pe_hybrid::hardware::frontend::{BoardFrontEnd, BoardSample, LinkCounters};
use pe_hybrid::hardware::Calibration;
use pe_hybrid::model::ModelParams;
use pe_hybrid::plant::{Command, PlantError};
use pe_hybrid::safety::{Decision, GuardStatus, Limited, Mode};
use std::net::SocketAddr;
use tokio::net::UdpSocket;

pub struct UdpDriver {
    socket: UdpSocket,
    board: SocketAddr,
    front: BoardFrontEnd,
    latest: Option<BoardSample>,
    /// The sample handed out last: what `apply` answers.
    current: Option<(u32, u64)>,
    buf: Box<[u8; 2048]>,
}

/// The decision that says "outputs off" (announces the host to the board).
const HELLO: Decision = Decision {
    command: Command::SAFE,
    valve: false,
    driver: false,
    status: GuardStatus {
        mode: Mode::Inactive,
        limited: Limited(0),
        refused_pressure: false,
        refused_motor: false,
    },
};

impl UdpDriver {
    /// Binds `bind`, takes datagrams from `board` only (others are counted as foreign and
    /// dropped), and announces itself with outputs off.
    pub async fn connect(
        bind: &str,
        board: &str,
        cal: &Calibration,
        model: &ModelParams,
        velocity_cutoff_hz: f64,
    ) -> Result<Self, String> {
        let board: SocketAddr = board
            .parse()
            .map_err(|e| format!("parameter `board.address` = {board}: {e} (want HOST:PORT)"))?;
        let socket = UdpSocket::bind(bind)
            .await
            .map_err(|e| format!("parameter `board.bind` = {bind}: cannot bind: {e}"))?;
        let mut d = Self {
            socket,
            board,
            front: BoardFrontEnd::new(cal, model, velocity_cutoff_hz),
            latest: None,
            current: None,
            buf: Box::new([0; 2048]),
        };
        d.keepalive();
        Ok(d)
    }

    fn send(&mut self, d: &Decision, answering: Option<(u32, u64)>) -> Result<(), PlantError> {
        let bytes = match answering {
            Some((seq, us)) => self.front.command_for(d, seq, us),
            None => self.front.command(d),
        };
        match self.socket.try_send_to(&bytes, self.board) {
            Ok(_) => Ok(()),
            // A full socket buffer: this command is lost like a dropped packet; the board's
            // watchdog covers it.
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
            Err(e) => Err(PlantError::Link(format!("send to {}: {e}", self.board))),
        }
    }
}

impl PlantDriver for UdpDriver {
    async fn wait(&mut self) -> Result<(), PlantError> {
        loop {
            let (n, from) = self
                .socket
                .recv_from(&mut self.buf[..])
                .await
                .map_err(|e| PlantError::Link(format!("receive from {}: {e}", self.board)))?;
            if from != self.board {
                self.front.foreign();
                continue;
            }
            // Malformed, duplicate and out-of-order datagrams are counted and skipped.
            if let Ok(s) = self.front.accept(&self.buf[..n]) {
                self.latest = Some(s);
                return Ok(());
            }
        }
    }

    fn sample(&mut self) -> Result<Sample, PlantError> {
        let s = self
            .latest
            .take()
            .ok_or_else(|| PlantError::Link("no sensor packet".into()))?;
        self.current = Some((s.sequence, s.board_time_us));
        Ok(Sample {
            measurement: s.measurement,
            snapshot: s.snapshot,
        })
    }

    fn apply(&mut self, decision: &Decision) -> Result<(), PlantError> {
        self.send(decision, self.current)
    }

    fn has_link(&self) -> bool {
        true
    }

    fn keepalive(&mut self) {
        let _ = self.send(&HELLO, None);
    }

    fn link_counters(&self) -> Option<LinkCounters> {
        Some(self.front.counters)
    }

    fn describe(&self) -> String {
        format!(
            "I/O board at {} over UDP (from {})",
            self.board,
            self.socket
                .local_addr()
                .map_or("?".into(), |a| a.to_string())
        )
    }
}
