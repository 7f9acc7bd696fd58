//! The daemon's configuration file (`config/flightd.toml`).
//!
//! Today it carries the vehicle presets missions may name; every table is documented in the
//! shipped `config/flightd.toml`.

use planner_core::mission::VehiclePresets;
use planner_core::vehicle::Vehicle;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The parsed configuration file.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Vehicle presets by name, added to (or replacing) the built-in ones. Fields are the
    /// [`Vehicle`] fields, SI units (angles in radians).
    #[serde(default)]
    pub vehicles: BTreeMap<String, Vehicle>,
}

/// A configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The TOML is malformed or has unknown fields.
    #[error("config {path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// A vehicle preset is out of range.
    #[error("config {path}: vehicles.{name}: {source}")]
    Vehicle {
        path: PathBuf,
        name: String,
        source: planner_core::vehicle::VehicleError,
    },
}

impl Config {
    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.into(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates configuration text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
        for (name, v) in &config.vehicles {
            v.validate().map_err(|source| ConfigError::Vehicle {
                path: path.into(),
                name: name.clone(),
                source,
            })?;
        }
        Ok(config)
    }

    /// The built-in presets plus the configured ones.
    pub fn presets(&self) -> VehiclePresets {
        let mut p = VehiclePresets::builtin();
        for (name, v) in &self.vehicles {
            let mut v = v.clone();
            v.name = name.clone();
            p.insert(name.clone(), v);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_config_matches_the_builtin_iris_plus() {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/flightd.toml"
        ));
        let c = Config::load(path).unwrap();
        let shipped = &c.vehicles["iris-plus"];
        let builtin = Vehicle::iris_plus();
        assert_eq!(shipped.mass_kg, builtin.mass_kg);
        assert_eq!(shipped.inertia_kgm2, builtin.inertia_kgm2);
        for (a, b) in [
            (shipped.alpha_rad, builtin.alpha_rad),
            (shipped.beta_rad, builtin.beta_rad),
            (shipped.tilt_max_rad, builtin.tilt_max_rad),
            (shipped.gimbal_pitch_rad[0], builtin.gimbal_pitch_rad[0]),
        ] {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn bad_preset_names_the_field() {
        let mut text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/flightd.toml"
        ))
        .unwrap();
        text = text.replace("mass_kg = 1.282", "mass_kg = -1.0");
        let e = Config::parse(&text, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("vehicles.iris-plus") && e.contains("mass_kg"),
            "{e}"
        );
    }

    #[test]
    fn unknown_field_is_an_error() {
        let e = Config::parse("[vehicle]\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.toml") && e.contains("vehicle"), "{e}");
    }
}
