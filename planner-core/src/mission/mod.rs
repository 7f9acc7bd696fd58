//! Mission files: parsing and validating `flightd/mission@1` documents and Horus shot files
//! into resolved missions.
//!
//! The format is specified in `shared/spec/mission-format.md`; [`parse_mission`] implements
//! it. The pipeline is:
//!
//! 1. The text is read as JSON ([`serde_path_to_error`] gives syntax errors and numbers out
//!    of range, e.g. `1e999`, a path too).
//! 2. A top-level `keyFrameList` field means a Horus shot file ([`horus`]); otherwise
//!    `format` must be `"flightd/mission@1"` and `kind` `"shot"` or `"scan"`.
//! 3. The document is read into wire types that deny unknown fields (typos are errors).
//! 4. Validation resolves positions into the local ENU frame, applies the vehicle preset
//!    and overrides, and checks every rule of the spec. Errors are collected in document
//!    order; [`parse_mission`] reports the first, [`parse_mission_all_errors`] all of them.
//!
//! Every error is a [`MissionError`] `"<path>: <reason>"` with a JSON path such as
//! `keyframes[2].t`, `easing.look_from[0].progress`, `vehicle.mass_kg` or `origin.lat`.
//!
//! # Choices where the spec is silent
//!
//! - **Geodetic positions** `{"lat", "lon", "alt"}` have `alt` relative to the origin's
//!   altitude: the point is at height `origin.alt_amsl + alt` AMSL and is converted with
//!   [`LocalFrame::to_enu`] (WGS84, see [`crate::geo`] on AMSL vs. ellipsoid heights).
//!   They need an `origin`.
//! - **Range**: every position (keyframes, scan corners, root) must be within
//!   [`MAX_RANGE_M`] = 10 km of the origin (of the home position when there is no origin).
//! - **Easing points** must lie strictly inside the shot, `0 < t < T`, and not at a
//!   keyframe time (a keyframe's progress is fixed by the keyframe itself), listed in
//!   increasing `t` with strictly increasing `progress` in [0, 1].
//! - **Scan regions** are arrays `[x, y, z]` in the local frame (a box's axes are ENU axes,
//!   so geodetic corners are not accepted); `root` is a position of either kind. `vehicle`
//!   is accepted in scan missions too (default `iris-plus`).
//! - **Vehicle overrides** keep the preset's `name`; degrees (`tilt_max_deg`,
//!   `gimbal_pitch_deg`) become radians.
//! - `name` is required and must not be empty.
//! - **Airspace** (`airspace`): `floor_m` is a finite height above home within ±10 km
//!   (default 2 m); `fence` has exactly one of `radius_m` (> 0) and `polygon`, and a
//!   `ceiling_m` above the floor. Polygon vertices are `[lat, lon]` degrees, need an
//!   `origin`, are converted to ENU about it and must lie within [`MAX_RANGE_M`]; 3 to
//!   [`crate::airspace::MAX_POLYGON_VERTICES`] of them, the first may be repeated at the
//!   end (GeoJSON style: the repeat is dropped), and they must make a simple polygon
//!   ([`crate::airspace::validate_polygon`]). Heights are above home: a plan made before
//!   home is known uses the origin as home.

mod aabb;
mod error;
pub mod horus;
mod presets;
mod types;
mod validate;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub use aabb::Aabb;
pub use error::MissionError;
pub use presets::VehiclePresets;

use crate::airspace::Airspace;
use crate::geo::Geodetic;
#[cfg(doc)]
use crate::geo::LocalFrame;
use crate::vehicle::Vehicle;

/// The mission format this module reads.
pub const FORMAT: &str = "flightd/mission@1";

/// Largest distance of any mission position from the origin, m.
pub const MAX_RANGE_M: f64 = 10_000.0;

/// Smallest distance between a keyframe's look-from and look-at, m.
pub const MIN_LOOK_DISTANCE_M: f64 = 0.5;

/// A validated mission.
#[derive(Clone, Debug, PartialEq)]
pub enum Mission {
    /// A camera shot (designed trajectory).
    Shot(ShotMission),
    /// A scan of a scene.
    Scan(ScanMission),
}

/// A validated shot: keyframes in the local ENU frame, easing, retime mode and vehicle.
#[derive(Clone, Debug, PartialEq)]
pub struct ShotMission {
    /// Mission name.
    pub name: String,
    /// Geodetic origin of the local frame; `alt_m` is the origin's altitude AMSL, m. `None`:
    /// the frame is about the vehicle's home position.
    pub origin: Option<Geodetic>,
    /// At least two keyframes, `t` starting at 0 and strictly increasing.
    pub keyframes: Vec<Keyframe>,
    /// Extra control points of the look-from progress curve, increasing in `t` and progress.
    pub easing_look_from: Vec<EasingPoint>,
    /// Extra control points of the look-at progress curve.
    pub easing_look_at: Vec<EasingPoint>,
    /// What to do when the designed timing is infeasible.
    pub retime: RetimeMode,
    /// The vehicle: preset with overrides applied, validated.
    pub vehicle: Vehicle,
    /// Horizontal field of view of the camera, rad (from Horus `lensProps`); `None` for
    /// flightd missions.
    pub camera_hfov_rad: Option<f64>,
    /// Where the vehicle may fly (`airspace`; the default floor of 2 m above home and no
    /// fence when absent, and always for Horus files). Heights are above home; a plan made
    /// before home is known uses the origin as home.
    pub airspace: Airspace,
    /// Where the mission came from.
    pub source: MissionSource,
}

impl ShotMission {
    /// Length of the shot: the last keyframe's time, s.
    pub fn duration_s(&self) -> f64 {
        self.keyframes.last().map_or(0.0, |k| k.t)
    }
}

/// One keyframe: where the camera is and what it looks at, at time `t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    /// Time from the start of the shot, s.
    pub t: f64,
    /// Camera position, local ENU, m.
    pub look_from: Vector3<f64>,
    /// Point looked at, local ENU, m.
    pub look_at: Vector3<f64>,
}

/// A control point of a progress curve: at time `t` (s) the camera has covered `progress`
/// (fraction in [0, 1]) of the curve's arc length.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EasingPoint {
    /// Time from the start of the shot, s.
    pub t: f64,
    /// Fraction of the curve's arc length, in [0, 1].
    pub progress: f64,
}

/// What the planner does when a shot's designed timing is infeasible.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RetimeMode {
    /// Fly as designed; refuse the shot if it is infeasible.
    Off,
    /// Retime to the closest feasible timing and report it (the default).
    #[default]
    Auto,
    /// Only a uniform time stretch is allowed.
    Stretch,
}

/// The origin of a mission.
#[derive(Clone, Debug, PartialEq)]
pub enum MissionSource {
    /// A `flightd/mission@1` document.
    Flightd,
    /// An imported Horus shot file, with what the import changed or ignored (dropped easing
    /// knots, ignored `totalTimeMs`, …).
    Horus {
        /// One human-readable line per change, naming the Horus field.
        warnings: Vec<String>,
    },
}

/// A validated scan mission.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanMission {
    /// Mission name.
    pub name: String,
    /// Geodetic origin (`alt_m` AMSL), or `None` for the home position.
    pub origin: Option<Geodetic>,
    /// Id of the scene data uploaded before.
    pub scene: String,
    /// The region to cover, local ENU, m; inside `flight_region`.
    pub scan_region: Aabb,
    /// The region the vehicle may fly in, local ENU, m.
    pub flight_region: Aabb,
    /// Spacing of the candidate-view grid, m (> 0).
    pub grid_spacing_m: f64,
    /// Path budget.
    pub budget: Budget,
    /// Flight speed, m/s (> 0).
    pub speed_mps: f64,
    /// Distance between images along the path, m (> 0).
    pub image_interval_m: f64,
    /// Start and end of the closed path, local ENU, m; inside `flight_region`.
    pub root: Vector3<f64>,
    /// Dilation of the scene's obstacles, m (≥ 0).
    pub safety_margin_m: f64,
    /// The vehicle: preset with overrides applied, validated.
    pub vehicle: Vehicle,
    /// Where the vehicle may fly (`airspace`, default floor 2 m above home, no fence); the
    /// flown trajectory is checked against it. Heights are above home; a plan made before
    /// home is known uses the origin as home. (`scan_region` may reach below the floor.)
    pub airspace: Airspace,
}

/// The budget of a scan path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Budget {
    /// Largest path length, m.
    DistanceM(f64),
    /// Largest flight time at the mission's speed, s.
    TimeS(f64),
}

impl Budget {
    /// The budget as a path length at `speed_mps` (m/s), m.
    pub fn distance_m(&self, speed_mps: f64) -> f64 {
        match *self {
            Budget::DistanceM(d) => d,
            Budget::TimeS(t) => t * speed_mps,
        }
    }
}

/// Parses and validates a mission document (a `flightd/mission@1` shot or scan, or a Horus
/// shot file, detected by its top-level `keyFrameList`). The error is the first problem in
/// document order.
pub fn parse_mission(text: &str, presets: &VehiclePresets) -> Result<Mission, MissionError> {
    parse_mission_all_errors(text, presets).map_err(|mut errs| errs.swap_remove(0))
}

/// Like [`parse_mission`], but returns every validation error found (in document order;
/// never empty on `Err`). Syntax and type errors stop the reading, so they come alone.
pub fn parse_mission_all_errors(
    text: &str,
    presets: &VehiclePresets,
) -> Result<Mission, Vec<MissionError>> {
    let value: serde_json::Value =
        serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(text))
            .map_err(|e| vec![MissionError::from_serde(e)])?;
    if value.get("keyFrameList").is_some() {
        return horus::import(&value, presets)
            .map(Mission::Shot)
            .map_err(|e| vec![e]);
    }
    validate::mission(value, presets)
}

#[cfg(test)]
mod robustness {
    //! Whatever is put where, parsing ends in a mission or an error with a path; it never
    //! panics.

    use super::*;
    use proptest::prelude::*;
    use serde_json::{Value, json};

    fn flightd_shot() -> Value {
        json!({
            "format": "flightd/mission@1", "kind": "shot", "name": "r",
            "origin": {"lat": 37.4, "lon": -122.1, "alt_amsl": 30.0},
            "keyframes": [
                {"t": 0.0, "look_from": [0, -60, 20], "look_at": {"lat": 37.4, "lon": -122.1, "alt": 5}},
                {"t": 12.0, "look_from": [40, -20, 35], "look_at": [0, 0, 45]}
            ],
            "easing": {"look_from": [{"t": 3.0, "progress": 0.05}], "look_at": []},
            "retime": "auto",
            "vehicle": {"preset": "iris-plus", "mass_kg": 1.3, "gimbal_pitch_deg": [-90, 0]}
        })
    }

    fn horus_shot() -> Value {
        let pose = json!({"lat": 37.427, "lng": -122.167, "altitude": 120.0, "altitudeMode": 2});
        json!({
            "shotName": "r", "totalTimeMs": 30000, "lensProps": "MEDIUM",
            "keyFrameList": [
                {"cameraPose": pose, "lookAt": {"lat": 37.4275, "lng": -122.167, "altitude": 80.0},
                 "lookFromNED": {"n": 0, "e": 0, "d": -20}},
                {"cameraPose": {"lat": 37.428, "lng": -122.167, "altitude": 110.0},
                 "lookAt": {"lat": 37.4275, "lng": -122.167, "altitude": 80.0}}
            ],
            "keyframeTimes": [0, 20],
            "refLLH": {"lat": 37.427, "lng": -122.167, "altitude": 100.0},
            "lookFromCurve": {"keyframeKnots": [{"t": 0, "d": 0}, {"t": 20, "d": 111}],
                              "easingKnots": [{"t": 5, "d": 20}], "totalDist": 111}
        })
    }

    /// Every path to a value inside `v`.
    fn paths(v: &Value, prefix: Vec<PathSeg>, out: &mut Vec<Vec<PathSeg>>) {
        out.push(prefix.clone());
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    let mut p = prefix.clone();
                    p.push(PathSeg::Key(k.clone()));
                    paths(x, p, out);
                }
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    let mut p = prefix.clone();
                    p.push(PathSeg::Index(i));
                    paths(x, p, out);
                }
            }
            _ => {}
        }
    }

    #[derive(Clone, Debug)]
    enum PathSeg {
        Key(String),
        Index(usize),
    }

    fn at<'a>(v: &'a mut Value, path: &[PathSeg]) -> &'a mut Value {
        path.iter().fold(v, |v, s| match s {
            PathSeg::Key(k) => &mut v[k.as_str()],
            PathSeg::Index(i) => &mut v[*i],
        })
    }

    fn any_json() -> impl Strategy<Value = Value> {
        let leaf = prop_oneof![
            Just(Value::Null),
            any::<bool>().prop_map(Value::Bool),
            (-1e7f64..1e7).prop_map(|x| json!(x)),
            prop_oneof![
                Just(0.0),
                Just(-0.0),
                Just(1e300),
                Just(-1e300),
                Just(5e-324)
            ]
            .prop_map(|x| json!(x)),
            "[a-zA-Z@/ -]{0,12}".prop_map(Value::String),
        ];
        leaf.prop_recursive(3, 16, 4, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
                prop::collection::btree_map("[a-z]{1,4}", inner, 0..3)
                    .prop_map(|m| Value::Object(m.into_iter().collect())),
            ]
        })
    }

    fn check(
        doc: Value,
        which: prop::sample::Index,
        replacement: Value,
    ) -> Result<(), TestCaseError> {
        let mut all = Vec::new();
        paths(&doc, Vec::new(), &mut all);
        let path = which.get(&all).clone();
        let mut doc = doc;
        *at(&mut doc, &path) = replacement;
        match parse_mission(&doc.to_string(), &VehiclePresets::builtin()) {
            Ok(Mission::Shot(s)) => {
                prop_assert!(s.keyframes.len() >= 2);
                prop_assert!(s.keyframes.windows(2).all(|w| w[1].t > w[0].t));
            }
            Ok(Mission::Scan(_)) => {}
            Err(e) => prop_assert!(!e.path.is_empty() && !e.reason.is_empty(), "{e:?}"),
        }
        Ok(())
    }

    proptest! {
        #[test]
        fn flightd_documents_never_panic(which in any::<prop::sample::Index>(), replacement in any_json()) {
            check(flightd_shot(), which, replacement)?;
        }

        #[test]
        fn horus_documents_never_panic(which in any::<prop::sample::Index>(), replacement in any_json()) {
            check(horus_shot(), which, replacement)?;
        }

        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,64}") {
            if let Err(e) = parse_mission(&text, &VehiclePresets::builtin()) {
                prop_assert!(!e.path.is_empty() && !e.reason.is_empty(), "{e:?}");
            }
        }
    }

    #[test]
    fn the_unmodified_documents_parse() {
        for doc in [flightd_shot(), horus_shot()] {
            parse_mission(&doc.to_string(), &VehiclePresets::builtin()).unwrap();
        }
    }
}
