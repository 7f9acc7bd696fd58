//! Frame conventions at the MAVLink boundary: ENU ⇄ NED, yaw conventions, the
//! `type_mask` of SET_POSITION_TARGET_* and ArduCopter's custom flight modes.
//!
//! Inside flightd everything is ENU (x east, y north, z up) and yaw is measured
//! counter-clockwise from east. MAVLink and ArduPilot use NED (x north, y east, z down)
//! with yaw measured clockwise from north. Both the link and the simulated autopilot use
//! the functions here, so the two sides cannot disagree.

use nalgebra::{Matrix3, Vector3};
use planner_core::geo::{GeoError, Geodetic, LocalFrame};
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::fmt;
use std::str::FromStr;

/// ENU vector (east, north, up) → NED vector (north, east, down), same units.
pub fn enu_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// NED vector (north, east, down) → ENU vector (east, north, up), same units.
pub fn ned_to_enu(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// Wraps an angle to (−π, π], rad.
pub fn wrap_pi(angle_rad: f64) -> f64 {
    let a = (angle_rad + PI).rem_euclid(TAU) - PI;
    if a <= -PI { a + TAU } else { a }
}

/// ENU yaw (rad, counter-clockwise from east) → NED yaw (rad, clockwise from north),
/// wrapped to (−π, π].
pub fn yaw_enu_to_ned(yaw_enu_rad: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw_enu_rad)
}

/// NED yaw (rad, clockwise from north) → ENU yaw (rad, counter-clockwise from east),
/// wrapped to (−π, π].
pub fn yaw_ned_to_enu(yaw_ned_rad: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw_ned_rad)
}

/// ENU yaw rate (rad/s, positive counter-clockwise seen from above) → NED yaw rate
/// (rad/s, positive clockwise seen from above). The map is its own inverse.
pub fn yaw_rate_enu_to_ned(yaw_rate_enu_radps: f64) -> f64 {
    -yaw_rate_enu_radps
}

/// NED yaw rate (rad/s) → ENU yaw rate (rad/s).
pub fn yaw_rate_ned_to_enu(yaw_rate_ned_radps: f64) -> f64 {
    -yaw_rate_ned_radps
}

/// Rotation taking ECEF vectors into the ENU axes at (`lat_deg`, `lon_deg`).
fn enu_from_ecef(lat_deg: f64, lon_deg: f64) -> Matrix3<f64> {
    let (sp, cp) = lat_deg.to_radians().sin_cos();
    let (sl, cl) = lon_deg.to_radians().sin_cos();
    Matrix3::new(-sl, cl, 0.0, -sp * cl, -sp * sl, cp, cp * cl, cp * sl, sp)
}

/// A position as SET_POSITION_TARGET_GLOBAL_INT carries it
/// (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalIntPosition {
    /// Latitude, degrees × 10⁷.
    pub lat_int: i32,
    /// Longitude, degrees × 10⁷.
    pub lon_int: i32,
    /// Altitude above home, m.
    pub relative_alt_m: f64,
}

/// Degrees → degrees × 10⁷, rounded to nearest, as MAVLink's `*_int` fields.
pub fn deg_to_e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

/// From the ENU frame about a setpoint's origin (the mission origin) to the autopilot's
/// frames: MAV_FRAME_LOCAL_NED about its **EKF origin** (GPS_GLOBAL_ORIGIN), which is what
/// ArduCopter reads LOCAL_NED x/y/z about and what LOCAL_POSITION_NED reports, and
/// latitude/longitude with an altitude relative to **home** (GLOBAL_RELATIVE_ALT_INT).
/// Home and the EKF origin are different points: home moves at arming and on DO_SET_HOME,
/// the EKF origin does not.
///
/// Positions go through WGS84 (`planner_core::geo`); vectors (velocity, acceleration,
/// heading) are rotated from the origin's tangent plane into the EKF origin's, which
/// matters only when the two are kilometres apart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameLink {
    origin: LocalFrame,
    local: LocalFrame,
    origin_to_local: Matrix3<f64>,
    same: bool,
}

impl FrameLink {
    /// The link from ENU about `origin` to LOCAL_NED about `ekf_origin` (heights AMSL for
    /// both).
    pub fn new(origin: Geodetic, ekf_origin: Geodetic) -> Result<Self, GeoError> {
        let origin_frame = LocalFrame::new(origin)?;
        let local_frame = LocalFrame::new(ekf_origin)?;
        let r = enu_from_ecef(ekf_origin.lat_deg, ekf_origin.lon_deg)
            * enu_from_ecef(origin.lat_deg, origin.lon_deg).transpose();
        Ok(FrameLink {
            origin: origin_frame,
            local: local_frame,
            origin_to_local: r,
            same: origin == ekf_origin,
        })
    }

    /// The origin of the setpoints' ENU frame.
    pub fn origin(&self) -> Geodetic {
        self.origin.origin()
    }

    /// The EKF origin, the origin of LOCAL_NED.
    pub fn ekf_origin(&self) -> Geodetic {
        self.local.origin()
    }

    /// A position ENU about the origin → ENU about the EKF origin, m.
    pub fn position_to_local_enu(&self, p_enu: &Vector3<f64>) -> Vector3<f64> {
        if self.same {
            return *p_enu;
        }
        self.local.to_enu(&self.origin.to_geodetic(p_enu))
    }

    /// A position ENU about the origin → LOCAL_NED about the EKF origin, m.
    pub fn position_to_local_ned(&self, p_enu: &Vector3<f64>) -> Vector3<f64> {
        enu_to_ned(&self.position_to_local_enu(p_enu))
    }

    /// A vector (velocity, acceleration) in the origin's ENU axes → NED axes at the EKF
    /// origin.
    pub fn vector_to_ned(&self, v_enu: &Vector3<f64>) -> Vector3<f64> {
        if self.same {
            return enu_to_ned(v_enu);
        }
        enu_to_ned(&(self.origin_to_local * v_enu))
    }

    /// A yaw in the origin's ENU axes (rad, CCW from east) → NED yaw at the EKF origin
    /// (rad, CW from north).
    pub fn yaw_to_ned(&self, yaw_enu_rad: f64) -> f64 {
        if self.same {
            return yaw_enu_to_ned(yaw_enu_rad);
        }
        let h = self.origin_to_local * Vector3::new(yaw_enu_rad.cos(), yaw_enu_rad.sin(), 0.0);
        yaw_enu_to_ned(h.y.atan2(h.x))
    }

    /// A position ENU about the origin → latitude/longitude × 10⁷ and altitude above
    /// home (`home_alt_amsl_m`, HOME_POSITION's altitude).
    pub fn position_to_global_int(
        &self,
        p_enu: &Vector3<f64>,
        home_alt_amsl_m: f64,
    ) -> GlobalIntPosition {
        let g = self.origin.to_geodetic(p_enu);
        GlobalIntPosition {
            lat_int: deg_to_e7(g.lat_deg),
            lon_int: deg_to_e7(g.lon_deg),
            relative_alt_m: g.alt_m - home_alt_amsl_m,
        }
    }
}

/// Bits of `POSITION_TARGET_TYPEMASK` (MAVLink common.xml). A set bit means "ignore".
pub mod type_mask {
    /// Ignore position x.
    pub const X_IGNORE: u16 = 1;
    /// Ignore position y.
    pub const Y_IGNORE: u16 = 2;
    /// Ignore position z.
    pub const Z_IGNORE: u16 = 4;
    /// Ignore velocity x.
    pub const VX_IGNORE: u16 = 8;
    /// Ignore velocity y.
    pub const VY_IGNORE: u16 = 16;
    /// Ignore velocity z.
    pub const VZ_IGNORE: u16 = 32;
    /// Ignore acceleration x.
    pub const AX_IGNORE: u16 = 64;
    /// Ignore acceleration y.
    pub const AY_IGNORE: u16 = 128;
    /// Ignore acceleration z.
    pub const AZ_IGNORE: u16 = 256;
    /// afx/afy/afz are a force, not an acceleration (ArduPilot does not accept this).
    pub const FORCE_SET: u16 = 512;
    /// Ignore yaw.
    pub const YAW_IGNORE: u16 = 1024;
    /// Ignore yaw rate.
    pub const YAW_RATE_IGNORE: u16 = 2048;

    /// All three position bits.
    pub const POSITION_IGNORE: u16 = X_IGNORE | Y_IGNORE | Z_IGNORE;
    /// All three velocity bits.
    pub const VELOCITY_IGNORE: u16 = VX_IGNORE | VY_IGNORE | VZ_IGNORE;
    /// All three acceleration bits.
    pub const ACCELERATION_IGNORE: u16 = AX_IGNORE | AY_IGNORE | AZ_IGNORE;

    /// Position + velocity + acceleration, no yaw, no yaw rate: 3072, the mask ArduPilot's
    /// GUIDED documentation lists for "position, velocity and acceleration".
    pub const POS_VEL_ACC: u16 = YAW_IGNORE | YAW_RATE_IGNORE;
    /// Position + velocity + acceleration feed-forward + yaw (yaw rate ignored): 2048.
    /// What the link sends while a plan is streaming.
    pub const POS_VEL_ACC_YAW: u16 = POS_VEL_ACC & !YAW_IGNORE;
    /// Position + velocity + acceleration + yaw rate (yaw ignored): 1024.
    pub const POS_VEL_ACC_YAW_RATE: u16 = POS_VEL_ACC & !YAW_RATE_IGNORE;
    /// Position + yaw only (velocity, acceleration and yaw rate ignored): 2552. The hold
    /// target: ArduPilot GUIDED never times a position target out.
    pub const POSITION_YAW: u16 = VELOCITY_IGNORE | ACCELERATION_IGNORE | YAW_RATE_IGNORE;
    /// Position only (everything else ignored): 3576.
    pub const POSITION_ONLY: u16 = POSITION_YAW | YAW_IGNORE;
}

/// Which fields of a SET_POSITION_TARGET_* message are in use, the decoded form of a
/// `type_mask`. A group (position, velocity, acceleration) counts as used only if none of
/// its three ignore bits is set, as ArduPilot decodes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct TargetFields {
    /// x, y, z are used.
    pub position: bool,
    /// vx, vy, vz are used.
    pub velocity: bool,
    /// afx, afy, afz are used.
    pub acceleration: bool,
    /// afx, afy, afz are a force (FORCE_SET bit); ArduPilot rejects such targets.
    pub force: bool,
    /// yaw is used.
    pub yaw: bool,
    /// yaw_rate is used.
    pub yaw_rate: bool,
}

impl TargetFields {
    /// Position, velocity, acceleration feed-forward and yaw: the streaming setpoint.
    pub const POS_VEL_ACC_YAW: Self = Self {
        position: true,
        velocity: true,
        acceleration: true,
        force: false,
        yaw: true,
        yaw_rate: false,
    };

    /// Position and yaw only: the hold target.
    pub const POSITION_YAW: Self = Self {
        position: true,
        velocity: false,
        acceleration: false,
        force: false,
        yaw: true,
        yaw_rate: false,
    };

    /// The `type_mask` that asks for exactly these fields.
    pub const fn type_mask(self) -> u16 {
        let mut m = 0;
        if !self.position {
            m |= type_mask::POSITION_IGNORE;
        }
        if !self.velocity {
            m |= type_mask::VELOCITY_IGNORE;
        }
        if !self.acceleration {
            m |= type_mask::ACCELERATION_IGNORE;
        }
        if self.force {
            m |= type_mask::FORCE_SET;
        }
        if !self.yaw {
            m |= type_mask::YAW_IGNORE;
        }
        if !self.yaw_rate {
            m |= type_mask::YAW_RATE_IGNORE;
        }
        m
    }

    /// Decodes a `type_mask` (ArduPilot semantics: any ignore bit of a group ignores the
    /// whole group).
    pub const fn from_type_mask(mask: u16) -> Self {
        Self {
            position: mask & type_mask::POSITION_IGNORE == 0,
            velocity: mask & type_mask::VELOCITY_IGNORE == 0,
            acceleration: mask & type_mask::ACCELERATION_IGNORE == 0,
            force: mask & type_mask::FORCE_SET != 0,
            yaw: mask & type_mask::YAW_IGNORE == 0,
            yaw_rate: mask & type_mask::YAW_RATE_IGNORE == 0,
        }
    }
}

/// `base_mode` flag: custom mode is valid (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED).
pub const BASE_MODE_CUSTOM_MODE_ENABLED: u8 = 1;
/// `base_mode` flag: motors are armed (MAV_MODE_FLAG_SAFETY_ARMED).
pub const BASE_MODE_SAFETY_ARMED: u8 = 128;

/// ArduCopter flight modes, with their `custom_mode` numbers on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum CopterMode {
    /// Manual attitude control with self-levelling.
    Stabilize = 0,
    /// Manual rate control.
    Acro = 1,
    /// Manual with altitude hold.
    AltHold = 2,
    /// Autopilot mission.
    Auto = 3,
    /// Follows targets sent by a companion computer or GCS: the mode flightd flies in.
    Guided = 4,
    /// Holds position, pilot can reposition.
    Loiter = 5,
    /// Returns to launch and lands.
    Rtl = 6,
    /// Circles a point.
    Circle = 7,
    /// Lands at the current position.
    Land = 9,
    /// Position hold without Loiter's smoothing.
    PosHold = 16,
    /// Stops as quickly as possible and holds.
    Brake = 17,
    /// Return along the flown path.
    SmartRtl = 21,
}

impl CopterMode {
    /// Every mode this enum knows.
    pub const ALL: [CopterMode; 12] = [
        CopterMode::Stabilize,
        CopterMode::Acro,
        CopterMode::AltHold,
        CopterMode::Auto,
        CopterMode::Guided,
        CopterMode::Loiter,
        CopterMode::Rtl,
        CopterMode::Circle,
        CopterMode::Land,
        CopterMode::PosHold,
        CopterMode::Brake,
        CopterMode::SmartRtl,
    ];

    /// The `custom_mode` number of HEARTBEAT / SET_MODE / MAV_CMD_DO_SET_MODE param 2.
    pub const fn custom_mode(self) -> u32 {
        self as u32
    }

    /// The mode with this `custom_mode` number, `None` for numbers this enum does not know.
    pub fn from_custom_mode(custom_mode: u32) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.custom_mode() == custom_mode)
    }

    /// ArduPilot's upper-case name of the mode (`"GUIDED"`, `"BRAKE"`, …).
    pub const fn name(self) -> &'static str {
        match self {
            CopterMode::Stabilize => "STABILIZE",
            CopterMode::Acro => "ACRO",
            CopterMode::AltHold => "ALT_HOLD",
            CopterMode::Auto => "AUTO",
            CopterMode::Guided => "GUIDED",
            CopterMode::Loiter => "LOITER",
            CopterMode::Rtl => "RTL",
            CopterMode::Circle => "CIRCLE",
            CopterMode::Land => "LAND",
            CopterMode::PosHold => "POSHOLD",
            CopterMode::Brake => "BRAKE",
            CopterMode::SmartRtl => "SMART_RTL",
        }
    }
}

impl fmt::Display for CopterMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A mode name that is not one of ArduCopter's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown ArduCopter mode {name:?}: use one of STABILIZE, GUIDED, LOITER, RTL, LAND, BRAKE, ALT_HOLD, AUTO, ACRO, CIRCLE, POSHOLD, SMART_RTL"
)]
pub struct UnknownModeError {
    /// The name that was given.
    pub name: String,
}

impl FromStr for CopterMode {
    type Err = UnknownModeError;

    /// Parses a mode name, case-insensitively (`"guided"`, `"BRAKE"`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let upper = s.trim().to_ascii_uppercase();
        Self::ALL
            .into_iter()
            .find(|m| m.name() == upper)
            .ok_or_else(|| UnknownModeError {
                name: s.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::PositionTargetTypemask as P;
    use proptest::prelude::*;

    #[test]
    fn type_mask_bits_match_the_mavlink_spec() {
        // Values from common.xml POSITION_TARGET_TYPEMASK, checked against rust-mavlink's
        // generated bitflags as an independent copy of the spec.
        assert_eq!(type_mask::X_IGNORE, 1);
        assert_eq!(type_mask::Y_IGNORE, 2);
        assert_eq!(type_mask::Z_IGNORE, 4);
        assert_eq!(type_mask::VX_IGNORE, 8);
        assert_eq!(type_mask::VY_IGNORE, 16);
        assert_eq!(type_mask::VZ_IGNORE, 32);
        assert_eq!(type_mask::AX_IGNORE, 64);
        assert_eq!(type_mask::AY_IGNORE, 128);
        assert_eq!(type_mask::AZ_IGNORE, 256);
        assert_eq!(type_mask::FORCE_SET, 512);
        assert_eq!(type_mask::YAW_IGNORE, 1024);
        assert_eq!(type_mask::YAW_RATE_IGNORE, 2048);
        let pairs = [
            (type_mask::X_IGNORE, P::POSITION_TARGET_TYPEMASK_X_IGNORE),
            (type_mask::Y_IGNORE, P::POSITION_TARGET_TYPEMASK_Y_IGNORE),
            (type_mask::Z_IGNORE, P::POSITION_TARGET_TYPEMASK_Z_IGNORE),
            (type_mask::VX_IGNORE, P::POSITION_TARGET_TYPEMASK_VX_IGNORE),
            (type_mask::VY_IGNORE, P::POSITION_TARGET_TYPEMASK_VY_IGNORE),
            (type_mask::VZ_IGNORE, P::POSITION_TARGET_TYPEMASK_VZ_IGNORE),
            (type_mask::AX_IGNORE, P::POSITION_TARGET_TYPEMASK_AX_IGNORE),
            (type_mask::AY_IGNORE, P::POSITION_TARGET_TYPEMASK_AY_IGNORE),
            (type_mask::AZ_IGNORE, P::POSITION_TARGET_TYPEMASK_AZ_IGNORE),
            (type_mask::FORCE_SET, P::POSITION_TARGET_TYPEMASK_FORCE_SET),
            (
                type_mask::YAW_IGNORE,
                P::POSITION_TARGET_TYPEMASK_YAW_IGNORE,
            ),
            (
                type_mask::YAW_RATE_IGNORE,
                P::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            ),
        ];
        for (ours, theirs) in pairs {
            assert_eq!(ours, theirs.bits());
        }
    }

    #[test]
    fn composite_masks_are_the_documented_numbers() {
        assert_eq!(type_mask::POS_VEL_ACC, 3072);
        assert_eq!(type_mask::POS_VEL_ACC_YAW, 2048);
        assert_eq!(type_mask::POS_VEL_ACC_YAW_RATE, 1024);
        assert_eq!(type_mask::POSITION_YAW, 0b1001_1111_1000);
        assert_eq!(type_mask::POSITION_ONLY, 0b1101_1111_1000);
        assert_eq!(TargetFields::POS_VEL_ACC_YAW.type_mask(), 2048);
        assert_eq!(TargetFields::POSITION_YAW.type_mask(), 2552);
        // 3072 plus the yaw bits: the streaming mask uses yaw, so YAW_IGNORE is cleared.
        assert_eq!(type_mask::POS_VEL_ACC_YAW | type_mask::YAW_IGNORE, 3072);
    }

    #[test]
    fn a_single_ignore_bit_ignores_its_group() {
        let f = TargetFields::from_type_mask(type_mask::VY_IGNORE);
        assert!(f.position && !f.velocity && f.acceleration && f.yaw && f.yaw_rate);
        let f = TargetFields::from_type_mask(type_mask::X_IGNORE | type_mask::FORCE_SET);
        assert!(!f.position && f.force);
        let f = TargetFields::from_type_mask(type_mask::POSITION_ONLY);
        assert_eq!(
            f,
            TargetFields {
                position: true,
                ..TargetFields::default()
            }
        );
    }

    proptest! {
        #[test]
        fn fields_round_trip_through_the_mask(
            position: bool, velocity: bool, acceleration: bool, force: bool, yaw: bool, yaw_rate: bool
        ) {
            let f = TargetFields { position, velocity, acceleration, force, yaw, yaw_rate };
            prop_assert_eq!(TargetFields::from_type_mask(f.type_mask()), f);
            prop_assert_eq!(f.type_mask() & !0x0fff, 0);
        }

        #[test]
        fn enu_ned_round_trip(x in -1e4..1e4f64, y in -1e4..1e4f64, z in -1e4..1e4f64) {
            let v = Vector3::new(x, y, z);
            prop_assert_eq!(ned_to_enu(&enu_to_ned(&v)), v);
            prop_assert_eq!(enu_to_ned(&ned_to_enu(&v)), v);
        }

        #[test]
        fn yaw_round_trip(yaw in -10.0..10.0f64) {
            let back = yaw_ned_to_enu(yaw_enu_to_ned(yaw));
            prop_assert!(wrap_pi(back - yaw).abs() < 1e-12);
            prop_assert!(back > -PI && back <= PI);
        }

        #[test]
        fn yaw_conversion_matches_heading_vectors(yaw in -PI..PI) {
            // The ENU heading vector (cos ψ, sin ψ, 0) seen in NED must point at NED yaw.
            let h_ned = enu_to_ned(&Vector3::new(yaw.cos(), yaw.sin(), 0.0));
            let yaw_ned = h_ned.y.atan2(h_ned.x);
            prop_assert!(wrap_pi(yaw_ned - yaw_enu_to_ned(yaw)).abs() < 1e-12);
        }

        #[test]
        fn wrap_pi_lands_in_range(a in -100.0..100.0f64) {
            let w = wrap_pi(a);
            prop_assert!(w > -PI && w <= PI);
            prop_assert!(((w - a) / TAU - ((w - a) / TAU).round()).abs() < 1e-9);
        }
    }

    fn stanford() -> Geodetic {
        Geodetic::new(37.427_5, -122.170_2, 30.0)
    }

    #[test]
    fn same_origin_and_ekf_origin_is_a_plain_axis_swap() {
        let l = FrameLink::new(stanford(), stanford()).unwrap();
        let p = Vector3::new(10.0, -5.0, 20.0);
        assert_eq!(l.position_to_local_ned(&p), Vector3::new(-5.0, 10.0, -20.0));
        assert_eq!(
            l.vector_to_ned(&Vector3::new(1.0, 2.0, 3.0)),
            Vector3::new(2.0, 1.0, -3.0)
        );
        assert!((l.yaw_to_ned(0.0) - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn mission_origin_offset_from_the_ekf_origin_is_applied() {
        // Mission origin 100 m north and 50 m east of home, 5 m higher: a setpoint at the
        // mission origin is at NED (100, 50, -5) about home.
        let home = stanford();
        let home_frame = LocalFrame::new(home).unwrap();
        let origin = home_frame.to_geodetic(&Vector3::new(50.0, 100.0, 5.0));
        let l = FrameLink::new(origin, home).unwrap();
        let ned = l.position_to_local_ned(&Vector3::zeros());
        assert!(
            (ned - Vector3::new(100.0, 50.0, -5.0)).norm() < 1e-6,
            "{ned}"
        );
        let ned = l.position_to_local_ned(&Vector3::new(1.0, 2.0, 3.0));
        assert!(
            (ned - Vector3::new(102.0, 51.0, -8.0)).norm() < 1e-4,
            "{ned}"
        );
        // 100 m apart the tangent planes are parallel to ~1.6e-5 rad.
        let v = l.vector_to_ned(&Vector3::new(1.0, 0.0, 0.0));
        assert!((v - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-4);
    }

    #[test]
    fn far_origins_rotate_vectors_consistently_with_positions() {
        // 20 km east of home the tangent planes differ by ~0.18°: the rotated velocity must
        // match the finite difference of converted positions.
        let home = stanford();
        let origin = LocalFrame::new(home)
            .unwrap()
            .to_geodetic(&Vector3::new(20_000.0, 0.0, 0.0));
        let l = FrameLink::new(origin, home).unwrap();
        let p = Vector3::new(30.0, 40.0, 10.0);
        let v = Vector3::new(3.0, -4.0, 1.0);
        let h = 1e-3;
        let fd = (l.position_to_local_ned(&(p + v * h)) - l.position_to_local_ned(&p)) / h;
        assert!(
            (fd - l.vector_to_ned(&v)).norm() < 1e-4,
            "{fd} vs {}",
            l.vector_to_ned(&v)
        );
        let yaw: f64 = 0.7;
        let heading = l.vector_to_ned(&Vector3::new(yaw.cos(), yaw.sin(), 0.0));
        assert!(wrap_pi(heading.y.atan2(heading.x) - l.yaw_to_ned(yaw)).abs() < 1e-9);
        assert!(wrap_pi(l.yaw_to_ned(yaw) - yaw_enu_to_ned(yaw)).abs() > 1e-3);
    }

    #[test]
    fn global_int_is_degrees_e7_and_relative_altitude() {
        let home = stanford();
        let l = FrameLink::new(home, home).unwrap();
        let g = l.position_to_global_int(&Vector3::new(0.0, 0.0, 12.5), home.alt_m);
        assert_eq!(g.lat_int, 374_275_000);
        assert_eq!(g.lon_int, -1_221_702_000);
        assert!((g.relative_alt_m - 12.5).abs() < 1e-6);
        // Home 2 m above the setpoints' origin: the relative altitude is 2 m less.
        let g = l.position_to_global_int(&Vector3::new(0.0, 0.0, 12.5), home.alt_m + 2.0);
        assert!((g.relative_alt_m - 10.5).abs() < 1e-6);
        // 111 m north ≈ 0.001° of latitude.
        let g = l.position_to_global_int(&Vector3::new(0.0, 110.99, 0.0), home.alt_m);
        assert!((g.lat_int - 374_285_000).abs() < 20, "{}", g.lat_int);
        assert_eq!(deg_to_e7(-0.000_000_05), -1);
    }

    #[test]
    fn enu_to_ned_analytic() {
        // 1 m east, 2 m north, 3 m up = 2 m north, 1 m east, 3 m above (−3 down).
        assert_eq!(
            enu_to_ned(&Vector3::new(1.0, 2.0, 3.0)),
            Vector3::new(2.0, 1.0, -3.0)
        );
    }

    #[test]
    fn yaw_analytic_cases() {
        let close = |a: f64, b: f64| (wrap_pi(a - b)).abs() < 1e-12;
        // Facing east: ENU 0, NED +π/2.
        assert!(close(yaw_enu_to_ned(0.0), FRAC_PI_2));
        // Facing north: ENU +π/2, NED 0.
        assert!(close(yaw_enu_to_ned(FRAC_PI_2), 0.0));
        // Facing west: ENU π, NED −π/2.
        assert!(close(yaw_enu_to_ned(PI), -FRAC_PI_2));
        // Facing south: ENU −π/2, NED π.
        assert!(close(yaw_enu_to_ned(-FRAC_PI_2), PI));
        assert_eq!(yaw_rate_enu_to_ned(0.3), -0.3);
        assert_eq!(yaw_rate_ned_to_enu(-0.3), 0.3);
    }

    #[test]
    fn copter_modes_have_arducopter_numbers() {
        assert_eq!(CopterMode::Stabilize.custom_mode(), 0);
        assert_eq!(CopterMode::Guided.custom_mode(), 4);
        assert_eq!(CopterMode::Loiter.custom_mode(), 5);
        assert_eq!(CopterMode::Rtl.custom_mode(), 6);
        assert_eq!(CopterMode::Land.custom_mode(), 9);
        assert_eq!(CopterMode::Brake.custom_mode(), 17);
        for m in CopterMode::ALL {
            assert_eq!(CopterMode::from_custom_mode(m.custom_mode()), Some(m));
            assert_eq!(m.name().parse::<CopterMode>(), Ok(m));
            assert_eq!(m.name().to_lowercase().parse::<CopterMode>(), Ok(m));
        }
        assert_eq!(CopterMode::from_custom_mode(8), None);
        let err = "HOVER".parse::<CopterMode>().unwrap_err();
        assert!(err.to_string().contains("HOVER"));
    }
}
