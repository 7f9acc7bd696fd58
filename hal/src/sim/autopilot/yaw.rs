//! The yaw target, as ArduCopter's autoyaw.cpp (Mode::AutoYaw): a fixed heading, a
//! heading advancing at a rate (ANGLE_RATE, stopped by GUID_TIMEOUT) or the nose on an
//! ROI.

use super::{Autopilot, VehicleView};
use crate::frames::wrap_pi;
use crate::sim::gimbal::GimbalTarget;
use nalgebra::Vector3;

/// The yaw mode (AutoYaw::Mode).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum YawMode {
    Fixed(f64),
    Rate { yaw: f64, rate: f64, updated_s: f64 },
    Roi { last: f64 },
}

impl Autopilot {
    /// An ROI: the gimbal points at `roi_enu_m`; `vehicle` (the vehicle's ROI, not one
    /// addressed to a mount) also turns the nose to it, as AutoYaw::set_roi does when the
    /// mount has no pan axis (the sim's has none). The next target with a yaw takes the
    /// yaw back (ModeGuided::set_yaw_state), as on ArduCopter.
    pub fn set_roi(&mut self, roi_enu_m: Vector3<f64>, vehicle: bool) {
        self.gimbal.set_target(GimbalTarget::Roi(roi_enu_m));
        if vehicle {
            let last = self.yaw_target();
            self.yaw = YawMode::Roi { last };
        }
    }

    /// MAV_CMD_DO_SET_ROI_NONE: a gimbal pointing at an ROI goes back to its default mode
    /// (AP_Mount_Backend::clear_roi_target: only from GPS point; a MAVLink pitch target
    /// stays); `vehicle` also ends a vehicle ROI (AutoYaw::set_roi of an empty location:
    /// its default mode; the nose holds its heading here).
    pub fn clear_roi(&mut self, view: &VehicleView, vehicle: bool) {
        if matches!(self.gimbal.target(), GimbalTarget::Roi(_)) {
            self.gimbal.set_target(GimbalTarget::Neutral);
        }
        if vehicle && matches!(self.yaw, YawMode::Roi { .. }) {
            self.yaw = YawMode::Fixed(view.yaw_rad);
        }
    }

    /// Whether the nose is pointed at an ROI (AutoYaw ROI).
    pub fn yaw_is_roi(&self) -> bool {
        matches!(self.yaw, YawMode::Roi { .. })
    }

    /// The yaw the autopilot is steering to, rad ENU.
    pub fn yaw_target(&self) -> f64 {
        match self.yaw {
            YawMode::Fixed(y) | YawMode::Rate { yaw: y, .. } | YawMode::Roi { last: y } => y,
        }
    }

    pub(super) fn yaw_now(&self, view: &VehicleView) -> f64 {
        match self.yaw {
            YawMode::Fixed(y) => y,
            YawMode::Rate { yaw, .. } => yaw,
            YawMode::Roi { last } => {
                let _ = view;
                last
            }
        }
    }

    /// The rate the yaw target moves at now, rad/s (0 unless ANGLE_RATE).
    pub(super) fn yaw_rate_now(&self) -> f64 {
        match self.yaw {
            YawMode::Rate { rate, .. } => rate,
            _ => 0.0,
        }
    }

    pub(super) fn update_yaw(&mut self, dt_s: f64, view: &VehicleView) {
        let timeout = self.settings.guided_timeout_s;
        let now = self.now_s;
        match &mut self.yaw {
            YawMode::Rate {
                yaw,
                rate,
                updated_s,
            } => {
                if now - *updated_s > timeout {
                    *rate = 0.0;
                }
                *yaw = wrap_pi(*yaw + *rate * dt_s);
            }
            YawMode::Roi { last } => {
                if let Some(roi) = self.gimbal.roi_enu_m() {
                    let d = roi - view.position_enu_m;
                    if d.x.hypot(d.y) > 1.0 {
                        *last = d.y.atan2(d.x);
                    }
                }
            }
            YawMode::Fixed(_) => {}
        }
    }
}
#[cfg(test)]
mod tests {
    use super::super::test_bench::{Bench, airborne_at_10m};
    use super::super::{GuidedTarget, TargetOutcome};
    use super::*;

    #[test]
    fn yaw_with_its_rate_advances_between_targets_until_the_guided_timeout() {
        // ModeGuided::set_yaw_state(use_yaw, use_yaw_rate) → AutoYaw ANGLE_RATE: the yaw
        // target moves on at the rate after the message (yaw_cd += rate · dt), and
        // posvelaccel_control_run holds it after GUID_TIMEOUT (3 s) without a target.
        let mut b = airborne_at_10m();
        let v = b.view();
        let t = GuidedTarget {
            position_enu_m: Some(b.pos()),
            yaw_rad: Some(0.0),
            yaw_rate_radps: Some(0.2),
            ..GuidedTarget::default()
        };
        assert_eq!(
            b.autopilot.set_guided_target(t, &v),
            TargetOutcome::Accepted
        );
        b.run(1.0);
        let after_1s = b.autopilot.yaw_target();
        assert!((after_1s - 0.2).abs() < 0.01, "yaw target {after_1s}");
        b.run(5.0);
        let held = b.autopilot.yaw_target();
        assert!(
            (held - 0.6).abs() < 0.02,
            "stops at GUID_TIMEOUT (3 s × 0.2 rad/s): {held}"
        );
        // Yaw alone: the angle, no rate.
        let v = b.view();
        let t = GuidedTarget {
            position_enu_m: Some(b.pos()),
            yaw_rad: Some(1.0),
            ..GuidedTarget::default()
        };
        b.autopilot.set_guided_target(t, &v);
        b.run(1.0);
        assert!((b.autopilot.yaw_target() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn roi_points_the_nose_and_the_gimbal() {
        let mut b = airborne_at_10m();
        b.autopilot.set_roi(Vector3::new(0.0, 10.0, 0.0), true);
        b.run(5.0);
        let yaw = b.body.state().yaw_rad();
        assert!(
            (wrap_pi(yaw - std::f64::consts::FRAC_PI_2)).abs() < 0.02,
            "yaw {yaw}"
        );
        assert!((b.autopilot.gimbal().pitch_rad() + std::f64::consts::FRAC_PI_4).abs() < 0.02);
        assert_eq!(b.autopilot.trigger_camera(), 1);
    }
}
