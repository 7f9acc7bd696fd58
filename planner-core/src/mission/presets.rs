//! Named vehicle models a mission can refer to: the built-in ones plus those from the config.

use std::collections::BTreeMap;

use crate::vehicle::Vehicle;

/// Vehicle presets by name. [`VehiclePresets::builtin`] holds `iris-plus`; the daemon adds
/// the presets of its config with [`VehiclePresets::insert`].
#[derive(Clone, Debug, PartialEq)]
pub struct VehiclePresets(BTreeMap<String, Vehicle>);

impl VehiclePresets {
    /// The preset missions use when they name none.
    pub const DEFAULT: &'static str = "iris-plus";

    /// The built-in presets: `iris-plus` = [`Vehicle::iris_plus`].
    pub fn builtin() -> Self {
        let mut m = BTreeMap::new();
        m.insert(Self::DEFAULT.to_string(), Vehicle::iris_plus());
        VehiclePresets(m)
    }

    /// Adds or replaces the preset `name`; returns the one it replaced. The vehicle is
    /// validated when a mission uses it (with the mission's overrides applied).
    pub fn insert(&mut self, name: impl Into<String>, vehicle: Vehicle) -> Option<Vehicle> {
        self.0.insert(name.into(), vehicle)
    }

    /// The preset `name`, if known.
    pub fn get(&self, name: &str) -> Option<&Vehicle> {
        self.0.get(name)
    }

    /// Known preset names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.0.keys().map(String::as_str)
    }
}

impl Default for VehiclePresets {
    fn default() -> Self {
        Self::builtin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_has_iris_plus_and_insert_replaces() {
        let mut p = VehiclePresets::builtin();
        assert_eq!(p.get("iris-plus"), Some(&Vehicle::iris_plus()));
        assert_eq!(p.names().collect::<Vec<_>>(), ["iris-plus"]);
        let mut heavy = Vehicle::iris_plus();
        heavy.mass_kg = 2.0;
        assert!(p.insert("heavy", heavy.clone()).is_none());
        assert_eq!(p.get("heavy"), Some(&heavy));
        assert_eq!(p.insert("heavy", Vehicle::iris_plus()), Some(heavy));
        assert_eq!(p.names().collect::<Vec<_>>(), ["heavy", "iris-plus"]);
        assert!(p.get("nope").is_none());
    }
}
