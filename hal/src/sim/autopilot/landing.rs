//! Landing detection, as ArduCopter's land_detector.cpp (Copter::update_land_detector):
//! resting on the ground for `landed_detect_s` (counted from 2 s after the takeoff) →
//! landed; LAND and RTL then disarm.

use super::{Autopilot, Severity, VehicleView};
use crate::frames::CopterMode;

impl Autopilot {
    pub(super) fn detect_landing(&mut self, view: &VehicleView) {
        if !self.flying || self.now_s - self.takeoff_at_s < 2.0 {
            self.on_ground_since_s = None;
            return;
        }
        if !view.on_ground {
            self.on_ground_since_s = None;
            return;
        }
        let since = *self.on_ground_since_s.get_or_insert(self.now_s);
        if self.now_s - since >= self.settings.landed_detect_s {
            self.flying = false;
            self.on_ground_since_s = None;
            self.notice(Severity::Info, "Landed");
            if matches!(self.mode, CopterMode::Land | CopterMode::Rtl) {
                self.armed = false;
                self.notice(Severity::Info, "Disarming motors");
            } else {
                self.armed_at_s = self.now_s;
            }
        }
    }
}
