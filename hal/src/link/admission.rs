//! Which received setpoints the link accepts at all, before the safety rules decide what
//! to send: the contract ([`Setpoint::validate`]), the clock (no stamps from the future),
//! the session (only the engaged one), and the limits of the configuration (speed,
//! acceleration, yaw rate, an altitude floor above home, and a first setpoint close to the
//! vehicle).
//! Pure: `check(setpoint, context) -> Result<(), RejectReason>`, no I/O, no allocation.

use crate::frames::FrameLink;
use crate::msg::{GeoOrigin, RejectReason, Setpoint};
use nalgebra::Vector3;
use planner_core::geo::Geodetic;

/// Limits a setpoint must respect. Defaults are conservative for a camera drone; set them
/// from the vehicle's config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmissionConfig {
    /// A stamp more than this ahead of the link's CLOCK_MONOTONIC is rejected, s.
    /// Default 0.005 (the two processes read the same clock; only a publisher on another
    /// clock, CLOCK_REALTIME say, is that far ahead).
    pub future_tolerance_s: f64,
    /// The first setpoint of a session must lie within this distance of the vehicle, m.
    /// Default 2.0.
    pub engage_max_distance_m: f64,
    /// Largest velocity feed-forward, m/s. Default 15.
    pub max_speed_mps: f64,
    /// Largest acceleration feed-forward, m/s². Default 10.
    pub max_acceleration_mps2: f64,
    /// Lowest setpoint altitude above home, m. Default 2.
    pub min_altitude_m: f64,
    /// Largest yaw-rate feed-forward (sent in SET_POSITION_TARGET_*), rad/s. Default π
    /// (180°/s). A sanity bound on the publisher: ArduCopter integrates the rate into its
    /// yaw target between setpoints and slews the heading at most ATC_RATE_Y_MAX, or
    /// ATC_SLEW_YAW (60°/s by default) when that is 0; a plan asking for more than π is
    /// broken.
    pub max_yaw_rate_radps: f64,
}

impl Default for AdmissionConfig {
    fn default() -> Self {
        AdmissionConfig {
            future_tolerance_s: 0.005,
            engage_max_distance_m: 2.0,
            max_speed_mps: 15.0,
            max_acceleration_mps2: 10.0,
            min_altitude_m: 2.0,
            max_yaw_rate_radps: std::f64::consts::PI,
        }
    }
}

impl AdmissionConfig {
    /// Checks that every limit is a finite, positive number (the altitude floor may be 0
    /// or negative, never NaN).
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("future_tolerance_s", self.future_tolerance_s),
            ("engage_max_distance_m", self.engage_max_distance_m),
            ("max_speed_mps", self.max_speed_mps),
            ("max_acceleration_mps2", self.max_acceleration_mps2),
            ("max_yaw_rate_radps", self.max_yaw_rate_radps),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a finite number > 0, got {v}"));
            }
        }
        if !self.min_altitude_m.is_finite() {
            return Err(format!(
                "min_altitude_m must be finite, got {}",
                self.min_altitude_m
            ));
        }
        Ok(())
    }
}

/// What the check needs to know besides the setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmissionContext {
    /// CLOCK_MONOTONIC when the setpoint was received, ns.
    pub received_ns: u64,
    /// The engaged session, `None` when none.
    pub session: Option<u64>,
    /// No setpoint of this session was accepted yet: the distance rule applies.
    pub first_of_session: bool,
    /// `trigger_count` of the last accepted setpoint of this session.
    pub last_trigger_count: u64,
    /// The EKF origin (LOCAL_POSITION_NED's origin), if known.
    pub ekf_origin: Option<GeoOrigin>,
    /// Home (relative altitudes), if known.
    pub home: Option<GeoOrigin>,
    /// The vehicle's position, ENU about the EKF origin, m (LOCAL_POSITION_NED), if
    /// fresh.
    pub vehicle_enu_m: Option<Vector3<f64>>,
}

fn geodetic(o: &GeoOrigin) -> Geodetic {
    Geodetic::new(o.lat_deg, o.lon_deg, o.alt_amsl_m)
}

/// The checker; it caches the frame conversion per (setpoint origin, EKF origin).
#[derive(Debug, Clone)]
pub struct Admission {
    config: AdmissionConfig,
    link: Option<FrameLink>,
}

impl Admission {
    /// A checker with `config`.
    pub fn new(config: AdmissionConfig) -> Self {
        Admission { config, link: None }
    }

    /// The configuration.
    pub fn config(&self) -> &AdmissionConfig {
        &self.config
    }

    /// Whether the link may use `sp`; the reason when not, in the order the checks run.
    pub fn check(&mut self, sp: &Setpoint, cx: &AdmissionContext) -> Result<(), RejectReason> {
        let c = self.config;
        sp.validate().map_err(|e| RejectReason::of(&e))?;
        let ahead_s = sp.stamp_ns.saturating_sub(cx.received_ns) as f64 * 1e-9;
        if ahead_s > c.future_tolerance_s {
            return Err(RejectReason::FutureStamp);
        }
        if cx.session.is_none_or(|s| s != sp.session_id) {
            return Err(RejectReason::NotEngaged);
        }
        if !cx.first_of_session && sp.trigger_count < cx.last_trigger_count {
            return Err(RejectReason::TriggerCount);
        }
        if Vector3::from(sp.velocity_enu_mps).norm() > c.max_speed_mps {
            return Err(RejectReason::Speed);
        }
        if Vector3::from(sp.acceleration_enu_mps2).norm() > c.max_acceleration_mps2 {
            return Err(RejectReason::Acceleration);
        }
        if sp.yaw_rate_radps.abs() > c.max_yaw_rate_radps {
            return Err(RejectReason::YawRate);
        }
        let (Some(ekf), Some(home)) = (cx.ekf_origin, cx.home) else {
            return Err(RejectReason::Frame);
        };
        let origin = geodetic(&sp.origin);
        let local = geodetic(&ekf);
        let link = match self.link {
            Some(l) if l.origin() == origin && l.ekf_origin() == local => l,
            _ => {
                let l = FrameLink::new(origin, local).map_err(|_| RejectReason::Frame)?;
                self.link = Some(l);
                l
            }
        };
        let p = link.position_to_local_enu(&Vector3::from(sp.position_enu_m));
        // Height above home: the EKF origin's altitude plus the local height, less home's.
        let above_home = p.z + ekf.alt_amsl_m - home.alt_amsl_m;
        if above_home < c.min_altitude_m {
            return Err(RejectReason::AltitudeFloor);
        }
        if cx.first_of_session {
            let Some(v) = cx.vehicle_enu_m else {
                return Err(RejectReason::FarFirstSetpoint);
            };
            if (p - v).norm() > c.engage_max_distance_m {
                return Err(RejectReason::FarFirstSetpoint);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{RejectReason as R, setpoint_flags};

    const HOME: GeoOrigin = GeoOrigin {
        lat_deg: 37.4275,
        lon_deg: -122.1702,
        alt_amsl_m: 30.0,
    };

    fn cx() -> AdmissionContext {
        AdmissionContext {
            received_ns: 1_000_000_000,
            session: Some(7),
            first_of_session: false,
            last_trigger_count: 3,
            ekf_origin: Some(HOME),
            home: Some(HOME),
            vehicle_enu_m: Some(Vector3::new(0.0, 0.0, 10.0)),
        }
    }

    fn sp() -> Setpoint {
        let mut s = Setpoint::at_rest(1, 7, HOME, [0.5, 0.0, 10.0], 0.0);
        s.stamp_ns = 999_000_000;
        s.trigger_count = 3;
        s
    }

    fn check(s: &Setpoint, c: &AdmissionContext) -> Result<(), RejectReason> {
        Admission::new(AdmissionConfig::default()).check(s, c)
    }

    #[test]
    fn a_good_setpoint_passes() {
        assert_eq!(check(&sp(), &cx()), Ok(()));
    }

    #[test]
    fn a_stamp_from_the_future_is_rejected_beyond_the_tolerance() {
        let mut s = sp();
        s.stamp_ns = 1_004_000_000; // 4 ms ahead: same clock, scheduling jitter
        assert_eq!(check(&s, &cx()), Ok(()));
        s.stamp_ns = 1_006_000_000; // 6 ms ahead
        assert_eq!(check(&s, &cx()), Err(R::FutureStamp));
        // CLOCK_REALTIME is decades ahead of CLOCK_MONOTONIC.
        s.stamp_ns = 1_765_000_000_000_000_000;
        assert_eq!(check(&s, &cx()), Err(R::FutureStamp));
    }

    #[test]
    fn only_the_engaged_session() {
        let mut c = cx();
        c.session = None;
        assert_eq!(check(&sp(), &c), Err(R::NotEngaged));
        c.session = Some(8);
        assert_eq!(check(&sp(), &c), Err(R::NotEngaged));
    }

    #[test]
    fn limits_of_the_config() {
        let mut s = sp();
        s.velocity_enu_mps = [12.0, 9.0, 0.1]; // 15.0003 m/s
        assert_eq!(check(&s, &cx()), Err(R::Speed));
        s.velocity_enu_mps = [12.0, 9.0, 0.0]; // 15 m/s exactly
        assert_eq!(check(&s, &cx()), Ok(()));
        let mut s = sp();
        s.acceleration_enu_mps2 = [0.0, 0.0, 10.5];
        assert_eq!(check(&s, &cx()), Err(R::Acceleration));
        let mut s = sp();
        s.position_enu_m[2] = 1.9;
        assert_eq!(check(&s, &cx()), Err(R::AltitudeFloor));
        let mut y = sp();
        y.yaw_rate_radps = -3.2; // past π either way
        assert_eq!(check(&y, &cx()), Err(R::YawRate));
        y.yaw_rate_radps = 3.1;
        assert_eq!(check(&y, &cx()), Ok(()));
        // Home 5 m above the EKF origin (set in flight): 6 m about the origin is 1 m above
        // home, below the floor.
        let mut c = cx();
        c.home = Some(GeoOrigin {
            alt_amsl_m: 35.0,
            ..HOME
        });
        s.position_enu_m[2] = 6.0;
        assert_eq!(check(&s, &c), Err(R::AltitudeFloor));
        s.position_enu_m[2] = 7.5;
        assert_eq!(check(&s, &c), Ok(()));
    }

    #[test]
    fn the_first_setpoint_of_a_session_must_be_near_the_vehicle() {
        let mut c = cx();
        c.first_of_session = true;
        let mut s = sp();
        s.position_enu_m = [1.9, 0.0, 10.0];
        assert_eq!(check(&s, &c), Ok(()));
        s.position_enu_m = [2.1, 0.0, 10.0];
        assert_eq!(check(&s, &c), Err(R::FarFirstSetpoint));
        // Later setpoints may be anywhere (the plan moves on).
        c.first_of_session = false;
        assert_eq!(check(&s, &c), Ok(()));
        // No fresh vehicle position: a first setpoint cannot be checked, so it is refused.
        c.first_of_session = true;
        c.vehicle_enu_m = None;
        s.position_enu_m = [0.0, 0.0, 10.0];
        assert_eq!(check(&s, &c), Err(R::FarFirstSetpoint));
    }

    #[test]
    fn the_distance_is_measured_about_the_ekf_origin() {
        // EKF origin 50 m from home; the vehicle hovers above home (about the origin at
        // (−30, 40)): a setpoint above home is near it.
        let ekf = planner_core::geo::LocalFrame::new(geodetic(&HOME))
            .unwrap()
            .to_geodetic(&Vector3::new(30.0, -40.0, 0.0));
        let mut c = cx();
        c.first_of_session = true;
        c.ekf_origin = Some(GeoOrigin {
            lat_deg: ekf.lat_deg,
            lon_deg: ekf.lon_deg,
            alt_amsl_m: ekf.alt_m,
        });
        c.vehicle_enu_m = Some(Vector3::new(-30.0, 40.0, 10.0));
        assert_eq!(check(&sp(), &c), Ok(()));
        c.vehicle_enu_m = Some(Vector3::new(0.0, 0.0, 10.0));
        assert_eq!(check(&sp(), &c), Err(R::FarFirstSetpoint));
    }

    #[test]
    fn contract_frame_and_trigger_errors() {
        let mut s = sp();
        s.flags = setpoint_flags::RETIRED_CAMERA_TRIGGER;
        assert_eq!(check(&s, &cx()), Err(R::Flags));
        let mut c = cx();
        c.ekf_origin = None;
        assert_eq!(check(&sp(), &c), Err(R::Frame));
        let mut s = sp();
        s.trigger_count = 2;
        assert_eq!(check(&s, &cx()), Err(R::TriggerCount));
        assert!(AdmissionConfig::default().validate().is_ok());
        let bad = AdmissionConfig {
            max_speed_mps: f64::NAN,
            ..AdmissionConfig::default()
        };
        assert!(bad.validate().unwrap_err().contains("max_speed_mps"));
    }
}
