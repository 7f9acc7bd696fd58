//! Fault injection: packet loss and link freezes on the wire, and the stdin console that
//! injects faults (pilot mode change, battery, GPS, wind) at run time.

use crate::frames::CopterMode;
use nalgebra::Vector3;

/// Faults applied to every datagram, both directions.
#[derive(Clone, Debug)]
pub struct WireFaults {
    loss_pct: f64,
    frozen_from_s: f64,
    frozen_until_s: f64,
    rng: u64,
}

impl WireFaults {
    /// `loss_pct` percent of datagrams dropped at random (deterministic generator).
    pub fn new(loss_pct: f64) -> Self {
        WireFaults {
            loss_pct: loss_pct.clamp(0.0, 100.0),
            frozen_from_s: f64::NEG_INFINITY,
            frozen_until_s: f64::NEG_INFINITY,
            rng: 0x9E37_79B9_7F4A_7C15,
        }
    }

    /// Sets the random loss, percent.
    pub fn set_loss_pct(&mut self, pct: f64) {
        self.loss_pct = pct.clamp(0.0, 100.0);
    }

    /// Random loss now, percent.
    pub fn loss_pct(&self) -> f64 {
        self.loss_pct
    }

    /// Drops all traffic from `now_s` for `seconds`.
    pub fn freeze(&mut self, now_s: f64, seconds: f64) {
        self.frozen_from_s = now_s;
        self.frozen_until_s = now_s + seconds.max(0.0);
    }

    /// Whether the link is frozen at `now_s`.
    pub fn frozen(&self, now_s: f64) -> bool {
        now_s >= self.frozen_from_s && now_s < self.frozen_until_s
    }

    /// Whether a datagram at `now_s` gets through.
    pub fn passes(&mut self, now_s: f64) -> bool {
        if self.frozen(now_s) {
            return false;
        }
        if self.loss_pct <= 0.0 {
            return true;
        }
        // xorshift64*: uniform in [0, 100).
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        let r = self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        (r as f64 / (1u64 << 53) as f64) * 100.0 >= self.loss_pct
    }
}

/// One line of the sim's stdin console.
#[derive(Clone, Debug, PartialEq)]
pub enum ConsoleCommand {
    /// `loss PCT`: random packet loss, percent.
    Loss(f64),
    /// `freeze SECONDS`: drop all traffic both ways for that long.
    Freeze(f64),
    /// `mode NAME`: the pilot flips the mode switch.
    Mode(CopterMode),
    /// `battery PCT`: set the state of charge.
    Battery(f64),
    /// `gps off|on`.
    Gps(bool),
    /// `wind E N U`, m/s.
    Wind(Vector3<f64>),
    /// `sethome`: home moves to where the vehicle is now, as a GCS's DO_SET_HOME
    /// (param1 = 1) does; the EKF origin stays.
    SetHome,
    /// `status`: print one JSON line of state on stdout.
    Status,
    /// `clock manual|wall`: `manual` stops following the wall clock, so sim time moves only
    /// by `advance` (deterministic stepping for the sim's own tests, whatever the scheduler
    /// does); `wall` paces it by the wall clock again from the current sim time (the
    /// default, and what the link and the daemon fly against).
    Clock(SimClock),
    /// `advance SECONDS`: with `clock manual`, run that much sim time (rounded to whole
    /// 2.5 ms steps, up to 60 s), handling the MAVLink traffic and sending the telemetry due
    /// after every step, then print `advanced T` (T the sim time, s) on stdout. With the
    /// wall clock it only prints the line. The truth log's `mono_ns` follows sim time, so
    /// in manual mode it no longer matches other processes' clocks.
    Advance(f64),
    /// `quit`.
    Quit,
}

/// What paces the sim's time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimClock {
    /// Sim time follows the wall clock (default).
    Wall,
    /// Sim time moves only by the console's `advance`.
    Manual,
}

/// Longest single `advance`, s.
pub const MAX_ADVANCE_S: f64 = 60.0;

/// A console line that is not a command.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "console: {reason} in {line:?}; commands: loss PCT, freeze SECONDS, mode NAME, battery PCT, gps off|on, wind E N U, sethome, status, clock manual|wall, advance SECONDS, quit"
)]
pub struct ConsoleError {
    /// The line as typed.
    pub line: String,
    /// What is wrong.
    pub reason: String,
}

impl ConsoleCommand {
    /// Parses one console line; `Ok(None)` for a blank line.
    pub fn parse(line: &str) -> Result<Option<Self>, ConsoleError> {
        let err = |reason: &str| ConsoleError {
            line: line.to_string(),
            reason: reason.to_string(),
        };
        let mut words = line.split_whitespace();
        let Some(cmd) = words.next() else {
            return Ok(None);
        };
        let args: Vec<&str> = words.collect();
        let number = |s: &str| -> Result<f64, ConsoleError> {
            s.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err("expected a finite number"))
        };
        let one = || -> Result<&str, ConsoleError> {
            match args.as_slice() {
                [a] => Ok(*a),
                _ => Err(err("expected exactly one argument")),
            }
        };
        let c = match cmd.to_ascii_lowercase().as_str() {
            "loss" => ConsoleCommand::Loss(number(one()?)?),
            "freeze" => ConsoleCommand::Freeze(number(one()?)?),
            "mode" => ConsoleCommand::Mode(
                one()?
                    .parse()
                    .map_err(|e: crate::frames::UnknownModeError| err(&e.to_string()))?,
            ),
            "battery" => ConsoleCommand::Battery(number(one()?)?),
            "gps" => match one()?.to_ascii_lowercase().as_str() {
                "on" => ConsoleCommand::Gps(true),
                "off" => ConsoleCommand::Gps(false),
                _ => return Err(err("gps takes on or off")),
            },
            "wind" => match args.as_slice() {
                [e, n, u] => ConsoleCommand::Wind(Vector3::new(number(e)?, number(n)?, number(u)?)),
                _ => return Err(err("wind takes three numbers E N U")),
            },
            "status" => ConsoleCommand::Status,
            "clock" => match one()?.to_ascii_lowercase().as_str() {
                "manual" => ConsoleCommand::Clock(SimClock::Manual),
                "wall" => ConsoleCommand::Clock(SimClock::Wall),
                _ => return Err(err("clock takes manual or wall")),
            },
            "advance" => {
                let s = number(one()?)?;
                if !(0.0..=MAX_ADVANCE_S).contains(&s) {
                    return Err(err("advance takes 0..=60 seconds"));
                }
                ConsoleCommand::Advance(s)
            }
            "sethome" => ConsoleCommand::SetHome,
            "quit" | "exit" => ConsoleCommand::Quit,
            _ => return Err(err("unknown command")),
        };
        Ok(Some(c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_clock_commands() {
        assert_eq!(
            ConsoleCommand::parse("clock manual").unwrap(),
            Some(ConsoleCommand::Clock(SimClock::Manual))
        );
        assert_eq!(
            ConsoleCommand::parse("clock WALL").unwrap(),
            Some(ConsoleCommand::Clock(SimClock::Wall))
        );
        assert_eq!(
            ConsoleCommand::parse("advance 0.02").unwrap(),
            Some(ConsoleCommand::Advance(0.02))
        );
        for bad in [
            "clock",
            "clock fast",
            "advance",
            "advance -1",
            "advance 61",
            "advance x",
        ] {
            assert!(ConsoleCommand::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn parses_every_console_command() {
        assert_eq!(
            ConsoleCommand::parse("loss 20").unwrap(),
            Some(ConsoleCommand::Loss(20.0))
        );
        assert_eq!(
            ConsoleCommand::parse("freeze 2").unwrap(),
            Some(ConsoleCommand::Freeze(2.0))
        );
        assert_eq!(
            ConsoleCommand::parse("mode loiter").unwrap(),
            Some(ConsoleCommand::Mode(CopterMode::Loiter))
        );
        assert_eq!(
            ConsoleCommand::parse("battery 12.5").unwrap(),
            Some(ConsoleCommand::Battery(12.5))
        );
        assert_eq!(
            ConsoleCommand::parse("gps off").unwrap(),
            Some(ConsoleCommand::Gps(false))
        );
        assert_eq!(
            ConsoleCommand::parse("wind 1 -2 0.5").unwrap(),
            Some(ConsoleCommand::Wind(Vector3::new(1.0, -2.0, 0.5)))
        );
        assert_eq!(
            ConsoleCommand::parse(" status ").unwrap(),
            Some(ConsoleCommand::Status)
        );
        assert_eq!(
            ConsoleCommand::parse("quit").unwrap(),
            Some(ConsoleCommand::Quit)
        );
        assert_eq!(
            ConsoleCommand::parse("sethome").unwrap(),
            Some(ConsoleCommand::SetHome)
        );
        assert_eq!(ConsoleCommand::parse("   ").unwrap(), None);
        assert!(
            ConsoleCommand::parse("mode HOVER")
                .unwrap_err()
                .reason
                .contains("HOVER")
        );
        assert!(ConsoleCommand::parse("loss lots").is_err());
        assert!(ConsoleCommand::parse("wind 1 2").is_err());
        assert!(ConsoleCommand::parse("jump").is_err());
    }

    #[test]
    fn loss_drops_about_the_asked_fraction_and_freeze_drops_everything() {
        let mut f = WireFaults::new(30.0);
        let passed = (0..10_000).filter(|_| f.passes(0.0)).count();
        assert!((6_700..7_300).contains(&passed), "{passed}");
        let mut g = WireFaults::new(0.0);
        g.freeze(10.0, 2.0);
        assert!(g.passes(9.9));
        assert!(!g.passes(10.0) && !g.passes(11.9));
        assert!(g.passes(12.0));
    }
}
