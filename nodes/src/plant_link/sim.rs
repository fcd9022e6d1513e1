//! The simulated arm as a [`PlantDriver`]: it paces itself with a ticker in real time, or
//! not at all in lockstep (the bridge then asks for the next sample once the commands are in).

use super::{PlantDriver, Sample};
use pe_hybrid::plant::{Plant, PlantError, SimPlant};
use pe_hybrid::safety::{Decision, SensorSnapshot};
use std::time::Duration;
use tokio::time::{Interval, MissedTickBehavior};

pub struct SimDriver {
    plant: SimPlant,
    dt: f64,
    /// `None`: lockstep.
    ticker: Option<Interval>,
    started: bool,
}

impl SimDriver {
    /// `lockstep`: no pacing. Real time: after a stall the plant catches up (burst), so plant
    /// time keeps pace with the wall clock.
    pub fn new(plant: SimPlant, dt: f64, lockstep: bool) -> Self {
        let ticker = (!lockstep).then(|| {
            let mut t = tokio::time::interval(Duration::from_secs_f64(dt));
            t.set_missed_tick_behavior(MissedTickBehavior::Burst);
            t
        });
        Self {
            plant,
            dt,
            ticker,
            started: false,
        }
    }
}

impl PlantDriver for SimDriver {
    async fn wait(&mut self) -> Result<(), PlantError> {
        if let Some(t) = self.ticker.as_mut() {
            t.tick().await;
        }
        Ok(())
    }

    fn sample(&mut self) -> Result<Sample, PlantError> {
        if self.started {
            self.plant.advance(self.dt)?;
        }
        self.started = true;
        let m = self.plant.read()?;
        Ok(Sample {
            measurement: m,
            snapshot: SensorSnapshot {
                time: m.time,
                theta: m.theta,
                theta_dot: m.theta_dot,
                ..SensorSnapshot::default()
            },
        })
    }

    fn apply(&mut self, decision: &Decision) -> Result<(), PlantError> {
        self.plant.write(&decision.command)
    }

    fn lockstep(&self) -> bool {
        self.ticker.is_none()
    }

    fn describe(&self) -> String {
        format!(
            "simulated arm at {} Hz, {}",
            1.0 / self.dt,
            if self.ticker.is_some() {
                "real time"
            } else {
                "lockstep"
            }
        )
    }
}
