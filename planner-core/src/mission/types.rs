//! The wire types of `flightd/mission@1`: the document exactly as written, before validation.
//!
//! Every struct denies unknown fields, so a typo is an error that names the field. Positions
//! and the `vehicle` field accept two shapes each and have hand-written `Deserialize`
//! implementations so their errors keep a precise message and path.

use serde::de::{self, IgnoredAny, MapAccess, SeqAccess, Visitor, value::MapAccessDeserializer};
use serde::{Deserialize, Deserializer};

use super::RetimeMode;

/// A shot mission as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ShotFile {
    #[allow(dead_code)] // checked on the JSON value before this struct is read
    pub format: String,
    #[allow(dead_code)]
    pub kind: String,
    pub name: String,
    #[serde(default)]
    pub origin: Option<OriginWire>,
    pub keyframes: Vec<KeyframeWire>,
    #[serde(default)]
    pub easing: Option<EasingWire>,
    #[serde(default)]
    pub retime: Option<RetimeMode>,
    #[serde(default)]
    pub vehicle: Option<VehicleWire>,
    #[serde(default)]
    pub airspace: Option<AirspaceWire>,
}

/// A scan mission as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScanFile {
    #[allow(dead_code)]
    pub format: String,
    #[allow(dead_code)]
    pub kind: String,
    pub name: String,
    #[serde(default)]
    pub origin: Option<OriginWire>,
    pub scene: String,
    pub scan_region: AabbWire,
    pub flight_region: AabbWire,
    pub grid_spacing_m: f64,
    pub budget: BudgetWire,
    pub speed_mps: f64,
    pub image_interval_m: f64,
    pub root: PositionWire,
    pub safety_margin_m: f64,
    #[serde(default)]
    pub vehicle: Option<VehicleWire>,
    #[serde(default)]
    pub airspace: Option<AirspaceWire>,
}

/// `airspace`: the floor (m above home) and an optional fence.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct AirspaceWire {
    #[serde(default)]
    pub floor_m: Option<f64>,
    #[serde(default)]
    pub fence: Option<FenceWire>,
}

/// `airspace.fence`: `radius_m` (a cylinder about home) or `polygon` (`[lat, lon]` degrees),
/// and `ceiling_m` (m above home).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FenceWire {
    #[serde(default)]
    pub radius_m: Option<f64>,
    #[serde(default)]
    pub polygon: Option<Vec<[f64; 2]>>,
    pub ceiling_m: f64,
}

/// `origin`: WGS84 degrees and metres above mean sea level.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct OriginWire {
    pub lat: f64,
    pub lon: f64,
    pub alt_amsl: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct KeyframeWire {
    pub t: f64,
    pub look_from: PositionWire,
    pub look_at: PositionWire,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct EasingWire {
    #[serde(default)]
    pub look_from: Vec<EasingPointWire>,
    #[serde(default)]
    pub look_at: Vec<EasingPointWire>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct EasingPointWire {
    pub t: f64,
    pub progress: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct AabbWire {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BudgetWire {
    #[serde(default)]
    pub distance_m: Option<f64>,
    #[serde(default)]
    pub time_s: Option<f64>,
}

/// A position: `[x, y, z]` local ENU metres, or `{"lat", "lon", "alt"}` with `alt` relative
/// to the origin's altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum PositionWire {
    Local([f64; 3]),
    Geodetic(GeoPositionWire),
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct GeoPositionWire {
    pub lat: f64,
    pub lon: f64,
    pub alt: f64,
}

impl<'de> Deserialize<'de> for PositionWire {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = PositionWire;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "a position: [x, y, z] in local ENU metres or {\"lat\": deg, \"lon\": deg, \"alt\": m}",
                )
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<PositionWire, A::Error> {
                let mut xyz = [0.0; 3];
                for (i, c) in xyz.iter_mut().enumerate() {
                    *c = seq
                        .next_element::<f64>()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(4, &self));
                }
                Ok(PositionWire::Local(xyz))
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<PositionWire, A::Error> {
                GeoPositionWire::deserialize(MapAccessDeserializer::new(map))
                    .map(PositionWire::Geodetic)
            }
        }
        d.deserialize_any(V)
    }
}

/// `vehicle`: a preset name, or an object with an optional `preset` and overrides.
#[derive(Debug)]
pub(crate) enum VehicleWire {
    Preset(String),
    Custom(Box<VehicleOverrides>),
}

/// Vehicle overrides, in the units of the spec (`_deg` fields in degrees).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct VehicleOverrides {
    pub preset: Option<String>,
    pub mass_kg: Option<f64>,
    pub inertia_kgm2: Option<[f64; 3]>,
    pub arm_m: Option<f64>,
    pub alpha_rad: Option<f64>,
    pub beta_rad: Option<f64>,
    pub yaw_torque_per_thrust_m: Option<f64>,
    pub thrust_min_n: Option<f64>,
    pub thrust_max_n: Option<f64>,
    pub speed_max_horizontal_mps: Option<f64>,
    pub climb_max_mps: Option<f64>,
    pub descent_max_mps: Option<f64>,
    pub tilt_max_deg: Option<f64>,
    pub gimbal_pitch_deg: Option<[f64; 2]>,
}

impl<'de> Deserialize<'de> for VehicleWire {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = VehicleWire;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a vehicle preset name or an object {\"preset\": name, <overrides>}")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<VehicleWire, E> {
                Ok(VehicleWire::Preset(v.to_string()))
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<VehicleWire, A::Error> {
                VehicleOverrides::deserialize(MapAccessDeserializer::new(map))
                    .map(|o| VehicleWire::Custom(Box::new(o)))
            }
        }
        d.deserialize_any(V)
    }
}
