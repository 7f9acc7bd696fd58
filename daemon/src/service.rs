//! systemd's service notifications (`Type=notify`, `systemd/`): READY=1 once the process
//! serves, and WATCHDOG=1 pings at half the unit's `WatchdogSec` while a health check
//! passes, so that systemd restarts a process whose loop is stuck. Outside systemd (no
//! `NOTIFY_SOCKET`, no `WATCHDOG_USEC`) every call does nothing.

use std::time::{Duration, Instant};

/// A health check: `Err(why)` skips the ping.
pub type Health = Box<dyn FnMut() -> Result<(), String> + Send>;

/// Tells systemd the service is ready, with a status line.
pub fn ready(status: &str) {
    let state = [
        sd_notify::NotifyState::Ready,
        sd_notify::NotifyState::Status(status),
    ];
    if let Err(e) = sd_notify::notify(&state) {
        tracing::warn!(error = %e, "sd_notify READY failed");
    }
}

/// Starts the watchdog thread when the unit asks for one (`WATCHDOG_USEC`): every half
/// period it runs `health` and pings when it passes; when it fails the ping is skipped and
/// the reason logged (at most once per 10 s). `false` when the unit has no watchdog.
pub fn start_watchdog(name: &str, mut health: Health) -> bool {
    let Some(period) = sd_notify::watchdog_enabled() else {
        return false;
    };
    let every = (period / 2).max(Duration::from_millis(10));
    let spawned = std::thread::Builder::new()
        .name(format!("{name}-watchdog"))
        .spawn(move || {
            let mut logged: Option<Instant> = None;
            loop {
                match health() {
                    Ok(()) => {
                        let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
                    }
                    Err(why) => {
                        if logged.is_none_or(|t| t.elapsed() >= Duration::from_secs(10)) {
                            tracing::error!(%why, "watchdog: unhealthy, not pinging systemd");
                            logged = Some(Instant::now());
                        }
                    }
                }
                std::thread::sleep(every);
            }
        });
    match spawned {
        Ok(_) => {
            tracing::info!(period_ms = period.as_millis() as u64, "systemd watchdog on");
            true
        }
        Err(e) => {
            tracing::error!(error = %e, "cannot start the watchdog thread");
            false
        }
    }
}

/// A health check that passes while `count` grows between two calls: the loop that
/// counts is still running.
pub fn advancing(
    what: &'static str,
    count: std::sync::Arc<std::sync::atomic::AtomicU64>,
) -> Health {
    let mut last: Option<u64> = None;
    Box::new(move || {
        let now = count.load(std::sync::atomic::Ordering::Relaxed);
        let stuck = last == Some(now);
        last = Some(now);
        if stuck {
            Err(format!("{what} has not advanced since the last check"))
        } else {
            Ok(())
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU64, Ordering};

    #[test]
    fn advancing_passes_only_while_the_count_grows() {
        let c = Arc::new(AtomicU64::new(0));
        let mut h = advancing("the loop", c.clone());
        assert!(h().is_ok(), "the first check has nothing to compare with");
        assert_eq!(
            h().unwrap_err(),
            "the loop has not advanced since the last check"
        );
        c.fetch_add(1, Ordering::Relaxed);
        assert!(h().is_ok());
        assert!(h().is_err());
    }
}
