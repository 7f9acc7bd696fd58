//! The simulated 2-axis camera gimbal: pitch is stabilised and commanded; the vehicle's
//! yaw pans the camera (an IRIS+ gimbal has no yaw axis).

use nalgebra::Vector3;

/// What the gimbal is told to do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GimbalTarget {
    /// The power-on state: AP_Mount's default mode (MNTx_DEFLT_MODE, RC targeting), and
    /// the sim has no RC gimbal input: level (pitch 0).
    Neutral,
    /// A fixed pitch, rad (0 level, negative down): MAVLink targeting.
    Pitch(f64),
    /// Point at a region of interest, ENU about home, m: GPS point.
    Roi(Vector3<f64>),
}

impl GimbalTarget {
    /// The MAV_MOUNT_MODE AP_Mount is in for this target.
    pub fn mount_mode_name(&self) -> &'static str {
        match self {
            GimbalTarget::Neutral => "RC_TARGETING",
            GimbalTarget::Pitch(_) => "MAVLINK_TARGETING",
            GimbalTarget::Roi(_) => "GPS_POINT",
        }
    }
}

/// Gimbal state: the target, the pitch reached and its slew rate.
#[derive(Clone, Debug, PartialEq)]
pub struct Gimbal {
    target: GimbalTarget,
    pitch_rad: f64,
    pitch_limits_rad: [f64; 2],
    slew_rate_radps: f64,
}

impl Gimbal {
    /// A level gimbal with the vehicle's pitch range `[min, max]`, rad, slewing at
    /// `slew_rate_radps`.
    pub fn new(pitch_limits_rad: [f64; 2], slew_rate_radps: f64) -> Self {
        Gimbal {
            target: GimbalTarget::Neutral,
            pitch_rad: 0.0f64.clamp(pitch_limits_rad[0], pitch_limits_rad[1]),
            pitch_limits_rad,
            slew_rate_radps,
        }
    }

    /// Sets what the gimbal points at.
    pub fn set_target(&mut self, target: GimbalTarget) {
        self.target = target;
    }

    /// The present target.
    pub fn target(&self) -> GimbalTarget {
        self.target
    }

    /// The region of interest, ENU m, when pointing at one.
    pub fn roi_enu_m(&self) -> Option<Vector3<f64>> {
        match self.target {
            GimbalTarget::Roi(p) => Some(p),
            _ => None,
        }
    }

    /// Pitch the gimbal has now, rad.
    pub fn pitch_rad(&self) -> f64 {
        self.pitch_rad
    }

    /// Pitch wanted for the target seen from `vehicle_enu_m`, within limits, rad.
    pub fn wanted_pitch_rad(&self, vehicle_enu_m: &Vector3<f64>) -> f64 {
        let p = match self.target {
            GimbalTarget::Neutral => 0.0,
            GimbalTarget::Pitch(p) => p,
            GimbalTarget::Roi(roi) => {
                let d = roi - vehicle_enu_m;
                d.z.atan2(d.x.hypot(d.y))
            }
        };
        p.clamp(self.pitch_limits_rad[0], self.pitch_limits_rad[1])
    }

    /// Slews toward the wanted pitch for `dt_s` seconds.
    pub fn step(&mut self, dt_s: f64, vehicle_enu_m: &Vector3<f64>) {
        let want = self.wanted_pitch_rad(vehicle_enu_m);
        let max = self.slew_rate_radps * dt_s;
        self.pitch_rad += (want - self.pitch_rad).clamp(-max, max);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_4;

    #[test]
    fn points_down_at_a_roi_45_degrees_away_and_respects_limits() {
        let mut g = Gimbal::new([-std::f64::consts::FRAC_PI_2, 0.0], 2.0);
        g.set_target(GimbalTarget::Roi(Vector3::new(10.0, 0.0, 0.0)));
        let at = Vector3::new(0.0, 0.0, 10.0);
        for _ in 0..400 {
            g.step(0.0025, &at);
        }
        assert!(
            (g.pitch_rad() + FRAC_PI_4).abs() < 1e-9,
            "{}",
            g.pitch_rad()
        );
        g.set_target(GimbalTarget::Pitch(0.5)); // above the horizon: clamped to level
        for _ in 0..400 {
            g.step(0.0025, &at);
        }
        assert_eq!(g.pitch_rad(), 0.0);
    }
}
