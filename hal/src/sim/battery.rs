//! The simulated flight battery: a 3S LiPo that drains with the propellers' thrust.

/// Parameters of the battery model.
#[derive(Clone, Debug, PartialEq)]
pub struct BatterySettings {
    /// Usable capacity, mAh. Default 5100 (IRIS+ 3S pack).
    pub capacity_mah: f64,
    /// Current drawn by the avionics, A. Default 0.5.
    pub idle_current_a: f64,
    /// Current per newton of total propeller thrust, A/N. Default 0.9 (≈ 11 A hovering
    /// 1.3 kg: about 25 min of flight from full).
    pub current_per_thrust_a_per_n: f64,
    /// Voltage of a full pack, V. Default 12.6.
    pub voltage_full_v: f64,
    /// Voltage of an empty pack, V. Default 10.5.
    pub voltage_empty_v: f64,
    /// Internal resistance, Ω (voltage sag under load). Default 0.02.
    pub internal_resistance_ohm: f64,
}

impl Default for BatterySettings {
    fn default() -> Self {
        BatterySettings {
            capacity_mah: 5100.0,
            idle_current_a: 0.5,
            current_per_thrust_a_per_n: 0.9,
            voltage_full_v: 12.6,
            voltage_empty_v: 10.5,
            internal_resistance_ohm: 0.02,
        }
    }
}

/// State of charge and the last load.
#[derive(Clone, Debug, PartialEq)]
pub struct Battery {
    settings: BatterySettings,
    remaining_fraction: f64,
    consumed_mah: f64,
    current_a: f64,
}

impl Battery {
    /// A battery at `remaining_pct` percent (clamped to 0..=100).
    pub fn new(settings: BatterySettings, remaining_pct: f64) -> Self {
        Battery {
            settings,
            remaining_fraction: (remaining_pct / 100.0).clamp(0.0, 1.0),
            consumed_mah: 0.0,
            current_a: 0.0,
        }
    }

    /// Drains for `dt_s` seconds while the propellers produce `total_thrust_n` in total.
    pub fn drain(&mut self, dt_s: f64, total_thrust_n: f64) {
        let s = &self.settings;
        self.current_a = s.idle_current_a + s.current_per_thrust_a_per_n * total_thrust_n.max(0.0);
        let mah = self.current_a * dt_s / 3.6;
        self.consumed_mah += mah;
        self.remaining_fraction = (self.remaining_fraction - mah / s.capacity_mah).max(0.0);
    }

    /// Sets the state of charge (fault injection), percent.
    pub fn set_remaining_pct(&mut self, pct: f64) {
        self.remaining_fraction = (pct / 100.0).clamp(0.0, 1.0);
    }

    /// State of charge, percent (0..=100).
    pub fn remaining_pct(&self) -> f64 {
        self.remaining_fraction * 100.0
    }

    /// Charge drawn since start, mAh.
    pub fn consumed_mah(&self) -> f64 {
        self.consumed_mah
    }

    /// Current of the last [`Battery::drain`], A.
    pub fn current_a(&self) -> f64 {
        self.current_a
    }

    /// Terminal voltage under the present load, V (linear in state of charge).
    pub fn voltage_v(&self) -> f64 {
        let s = &self.settings;
        s.voltage_empty_v + (s.voltage_full_v - s.voltage_empty_v) * self.remaining_fraction
            - s.internal_resistance_ohm * self.current_a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drains_in_proportion_to_thrust() {
        let mut b = Battery::new(BatterySettings::default(), 100.0);
        // One hour at 10 A (idle 0.5 A + 0.9 A/N · 10.556 N) consumes 10 000 mAh → empty.
        let thrust = (10.0 - 0.5) / 0.9;
        for _ in 0..3600 {
            b.drain(1.0, thrust);
        }
        assert!((b.consumed_mah() - 10_000.0).abs() < 1e-6);
        assert_eq!(b.remaining_pct(), 0.0);
        let mut c = Battery::new(BatterySettings::default(), 100.0);
        c.drain(36.0, thrust); // 100 mAh
        assert!((c.remaining_pct() - (100.0 - 100.0 * 100.0 / 5100.0)).abs() < 1e-9);
        assert!(c.voltage_v() < 12.6 && c.voltage_v() > 12.0);
    }
}
