//! Watches the link process's `<instance>/vehicle-state` service for `/status`.
//!
//! The link publishes the vehicle state at ≥ 20 Hz; the age of the newest message — its
//! `stamp_ns` against this process's CLOCK_MONOTONIC, as `docs/link.md` ("Is the link
//! alive") prescribes — is how the daemon knows the link is alive: older than 0.2 s means
//! the link is dead or hung, whatever its last message said. A thread of its own polls the
//! iceoryx2 subscriber every 50 ms and keeps the newest message; the API only copies it.

use hal::link::bus;
use hal::msg::{LinkStatus, SafetyState, VehicleStateMsg};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What `/status` shows of the link.
#[derive(Clone, Debug, Serialize)]
pub struct LinkView {
    /// iceoryx2 instance watched.
    pub instance: String,
    /// Whether the newest vehicle state is younger than 0.2 s.
    pub alive: bool,
    /// Age of the newest vehicle state (its stamp to now, CLOCK_MONOTONIC), s (`null`:
    /// none yet).
    pub vehicle_state_age_s: Option<f64>,
    /// Why the daemon cannot watch the link, if it cannot.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub monitor_error: Option<String>,
    /// The newest vehicle state, when one arrived.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub state: Option<LinkState>,
}

/// The fields of the newest vehicle state that tell how the link stands.
#[derive(Clone, Debug, Serialize)]
pub struct LinkState {
    /// `connecting`, `connected` or `link-lost`.
    pub link_status: &'static str,
    /// The link's safety state (`idle`, `streaming`, `hold-stale`, …).
    pub safety_state: &'static str,
    /// Autopilot armed.
    pub armed: bool,
    /// ArduCopter mode number.
    pub custom_mode: u32,
    /// Age of the last autopilot heartbeat, s (`null`: never).
    pub heartbeat_age_s: Option<f64>,
    /// Battery remaining, % (negative: unknown).
    pub battery_remaining_pct: f64,
    /// GPS fix type (GPS_FIX_TYPE).
    pub gps_fix_type: u32,
    /// Whether the autopilot reported home.
    pub home_known: bool,
    /// Whether the autopilot reported its EKF origin.
    pub ekf_origin_known: bool,
    /// MAV_LANDED_STATE (1 on the ground, 2 in the air, 3 taking off, 4 landing).
    pub landed_state: u32,
    /// Setpoints forwarded.
    pub setpoints_sent: u64,
    /// Stale holds.
    pub stale_holds: u64,
    /// Pilot overrides.
    pub pilot_overrides: u64,
    /// Autopilot link losses.
    pub link_losses: u64,
    /// Brakes commanded.
    pub brakes: u64,
    /// MAVLink frames received.
    pub rx_frames: u64,
    /// Inbound frames rejected.
    pub rx_errors: u64,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl LinkState {
    fn of(m: &VehicleStateMsg) -> Self {
        LinkState {
            link_status: match LinkStatus::from_u32(m.link_status) {
                Some(LinkStatus::Connecting) => "connecting",
                Some(LinkStatus::Connected) => "connected",
                Some(LinkStatus::LinkLost) => "link-lost",
                None => "unknown",
            },
            safety_state: SafetyState::from_u32(m.safety_state).map_or("unknown", |s| s.name()),
            armed: m.armed != 0,
            custom_mode: m.custom_mode,
            heartbeat_age_s: finite(m.heartbeat_age_s),
            battery_remaining_pct: m.battery_remaining_pct,
            gps_fix_type: m.gps_fix_type,
            home_known: m.home_age_s.is_finite(),
            ekf_origin_known: m.ekf_origin_age_s.is_finite(),
            landed_state: m.landed_state,
            setpoints_sent: m.setpoints_sent,
            stale_holds: m.stale_holds,
            pilot_overrides: m.pilot_overrides,
            link_losses: m.link_losses,
            brakes: m.brakes,
            rx_frames: m.rx_frames,
            rx_errors: m.rx_errors,
        }
    }
}

#[derive(Default)]
struct Latest {
    msg: Option<(Instant, VehicleStateMsg)>,
    error: Option<String>,
}

/// Where the vehicle is, for the web UI's live view (`GET /vehicle`).
#[derive(Clone, Debug, Serialize)]
pub struct VehicleView {
    /// Age of the newest vehicle state, s (the link is alive below 0.2 s).
    pub age_s: f64,
    /// Whether the link is alive.
    pub alive: bool,
    /// Age of the global position (GLOBAL_POSITION_INT), s (`null`: never received).
    pub position_age_s: Option<f64>,
    /// Latitude, longitude (degrees, WGS84) and altitude above mean sea level (m).
    pub lat_deg: f64,
    /// Degrees.
    pub lon_deg: f64,
    /// m AMSL.
    pub alt_amsl_m: f64,
    /// Height above home, m.
    pub relative_alt_m: f64,
    /// Position ENU about the current (or last) flight's origin — the plan's frame — m;
    /// `null` before a flight has an origin.
    pub position_plan_m: Option<[f64; 3]>,
    /// Velocity, ENU, m/s.
    pub velocity_enu_mps: [f64; 3],
    /// Horizontal and vertical speed, m/s.
    pub speed_horizontal_mps: f64,
    /// m/s, up positive.
    pub speed_vertical_mps: f64,
    /// Yaw, rad, counter-clockwise from east.
    pub yaw_rad: f64,
    /// Gimbal pitch, rad (0 level, negative down).
    pub gimbal_pitch_rad: f64,
    /// Armed.
    pub armed: bool,
    /// MAV_LANDED_STATE (1 on the ground, 2 in the air, 3 taking off, 4 landing).
    pub landed_state: u32,
    /// ArduCopter mode number.
    pub custom_mode: u32,
}

impl VehicleView {
    /// The view of a vehicle state `age_s` old, its position also in the frame about
    /// `plan_origin` (the flight's origin) when given.
    pub fn of(
        m: &VehicleStateMsg,
        age_s: f64,
        plan_origin: Option<planner_core::geo::Geodetic>,
    ) -> VehicleView {
        use planner_core::geo::{Geodetic, LocalFrame};
        let g = Geodetic::new(
            m.position_global.lat_deg,
            m.position_global.lon_deg,
            m.position_global.alt_amsl_m,
        );
        let position_age_s = finite(m.global_position_age_s);
        let position_plan_m = plan_origin
            .filter(|_| position_age_s.is_some())
            .and_then(|o| LocalFrame::new(o).ok())
            .map(|f| f.to_enu(&g).into());
        let v = m.velocity_enu_mps;
        VehicleView {
            age_s,
            alive: age_s < ALIVE_WITHIN_S,
            position_age_s,
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_amsl_m: g.alt_m,
            relative_alt_m: m.relative_alt_m,
            position_plan_m,
            velocity_enu_mps: v,
            speed_horizontal_mps: v[0].hypot(v[1]),
            speed_vertical_mps: v[2],
            yaw_rad: m.attitude_rpy_rad[2],
            gimbal_pitch_rad: m.gimbal_pitch_rad,
            armed: m.armed != 0,
            landed_state: m.landed_state,
            custom_mode: m.custom_mode,
        }
    }
}

/// The watcher; stops its thread when dropped.
pub struct LinkMonitor {
    instance: String,
    latest: Arc<Mutex<Latest>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// A vehicle state older than this means the link is not alive (`docs/link.md`).
const ALIVE_WITHIN_S: f64 = 0.2;

impl LinkMonitor {
    /// Starts watching `<instance>/vehicle-state`.
    pub fn start(instance: &str) -> LinkMonitor {
        let latest = Arc::new(Mutex::new(Latest::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (latest, stop, instance) = (latest.clone(), stop.clone(), instance.to_string());
            std::thread::Builder::new()
                .name("link-monitor".into())
                .spawn(move || {
                    if let Err(e) = watch(&instance, &latest, &stop) {
                        tracing::warn!(instance, error = %e, "cannot watch the link's vehicle state");
                        lock(&latest).error = Some(e);
                    }
                })
                .expect("spawning the link monitor thread")
        };
        LinkMonitor {
            instance: instance.to_string(),
            latest,
            stop,
            thread: Some(thread),
        }
    }

    /// The newest vehicle state and its age (s, as [`LinkMonitor::view`] counts it).
    pub fn latest(&self) -> Option<(f64, VehicleStateMsg)> {
        let latest = lock(&self.latest);
        let now = hal::msg::monotonic_now_ns();
        latest.msg.as_ref().map(|(received, m)| {
            let by_stamp = now.saturating_sub(m.stamp_ns) as f64 * 1e-9;
            (by_stamp.max(received.elapsed().as_secs_f64()), *m)
        })
    }

    /// How the link stands now.
    pub fn view(&self) -> LinkView {
        let latest = lock(&self.latest);
        let now = hal::msg::monotonic_now_ns();
        // A message is at least as old as the time since it arrived, so a stamp from the
        // future cannot make a dead link look alive.
        let age = latest.msg.as_ref().map(|(received, m)| {
            let by_stamp = now.saturating_sub(m.stamp_ns) as f64 * 1e-9;
            by_stamp.max(received.elapsed().as_secs_f64())
        });
        LinkView {
            instance: self.instance.clone(),
            alive: age.is_some_and(|a| a < ALIVE_WITHIN_S),
            vehicle_state_age_s: age,
            monitor_error: latest.error.clone(),
            state: latest.msg.as_ref().map(|(_, m)| LinkState::of(m)),
        }
    }
}

impl Drop for LinkMonitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn lock(m: &Mutex<Latest>) -> std::sync::MutexGuard<'_, Latest> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn watch(instance: &str, latest: &Mutex<Latest>, stop: &AtomicBool) -> Result<(), String> {
    let node = bus::node().map_err(|e| e.to_string())?;
    let service = bus::vehicle_state_service(&node, instance).map_err(|e| e.to_string())?;
    let sub = service
        .subscriber_builder()
        .create()
        .map_err(|e| format!("vehicle-state subscriber: {e:?}"))?;
    while !stop.load(Ordering::Relaxed) {
        let mut newest = None;
        loop {
            match sub.receive() {
                Ok(Some(sample)) => newest = Some(*sample.payload()),
                Ok(None) => break,
                Err(e) => return Err(format!("vehicle-state receive: {e:?}")),
            }
        }
        if let Some(m) = newest.filter(|m| m.version == hal::msg::VEHICLE_STATE_VERSION) {
            lock(latest).msg = Some((Instant::now(), m));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner_core::geo::{Geodetic, LocalFrame};

    #[test]
    fn the_vehicle_is_placed_in_the_flights_frame() {
        let origin = Geodetic::new(37.427475, -122.170251, 32.0);
        let frame = LocalFrame::new(origin).unwrap();
        let at = frame.to_geodetic(&nalgebra::Vector3::new(10.0, -5.0, 7.0));
        let mut m = VehicleStateMsg::unknown();
        m.position_global = hal::msg::GeoOrigin {
            lat_deg: at.lat_deg,
            lon_deg: at.lon_deg,
            alt_amsl_m: at.alt_m,
        };
        m.global_position_age_s = 0.05;
        m.velocity_enu_mps = [3.0, 4.0, -1.0];
        let v = VehicleView::of(&m, 0.01, Some(origin));
        let p = v.position_plan_m.expect("in the plan's frame");
        assert!(
            (p[0] - 10.0).abs() < 1e-6 && (p[1] + 5.0).abs() < 1e-6 && (p[2] - 7.0).abs() < 1e-6
        );
        assert!((v.speed_horizontal_mps - 5.0).abs() < 1e-12);
        assert_eq!(v.speed_vertical_mps, -1.0);
        assert!(v.alive);
        // No flight origin, or no position ever: no plan-frame position.
        assert!(VehicleView::of(&m, 0.01, None).position_plan_m.is_none());
        m.global_position_age_s = hal::msg::NEVER_S;
        let stale = VehicleView::of(&m, 0.5, Some(origin));
        assert!(stale.position_plan_m.is_none() && stale.position_age_s.is_none() && !stale.alive);
    }
}
