//! Import of shot files saved by the Horus shot-planning tool (Joubert et al. 2015).
//!
//! Horus files are not ours, so unknown fields are fine; required fields that are missing or
//! of the wrong type are errors that name their path (`keyFrameList[1].lookAt.lng`). The
//! mapping (spec section "Horus shot files"):
//!
//! - **Origin**: `refLLH` (`lat`, `lng`, `altitude` AMSL → `alt_amsl`); files without it use
//!   keyframe 0's `cameraPose` (a warning says so).
//! - **Positions**: the look-from is `cameraPose`, the look-at `lookAt`, both with absolute
//!   altitudes (`altitudeMode` 2), converted to local ENU with the WGS84
//!   [`LocalFrame`]. The `lookFromNED` / `lookAtNED` offsets are **not** used when the
//!   geodetic fields are present: Horus computed them with a flat spherical-Earth
//!   approximation ([`horus_flat_earth_ned`]: north = Δlat·a, east = Δlon·a·cos lat,
//!   down = −Δaltitude, a = 6 378 137 m) that is off from WGS84 ENU by up to 0.30 % of the
//!   distance (0.3 m at 100 m; 8.5 m for the farthest look-at in the shared files, 6.3 km
//!   away), because it uses the equatorial radius where the meridian's radius of curvature
//!   is 0.3 % smaller at Stanford's latitude, and ignores the Earth's curvature in `d`. The geodetic fields are what the operator placed in Google Earth and the vehicle
//!   flies to, so they are the reference; the NED offsets (e = x, n = y, −d = z) are used
//!   only for a keyframe whose `cameraPose` / `lookAt` is missing.
//! - **Times**: `keyframeTimes`; the shot ends at the last one. A longer `totalTimeMs` (the
//!   editor's timeline) is ignored with a warning.
//! - **Easing**: `lookFromCurve` / `lookAtCurve` `easingKnots` become
//!   [`EasingPoint`]s with progress `d / totalDist`. Knots are sorted by time (Horus stores
//!   them in the order they were added); dropped, each with a warning, are knots with
//!   `d <= 0` or `d >= totalDist` (Horus drops them too), knots outside `0 < t < T`, knots
//!   at a keyframe time, and knots whose `d` is not strictly between the `d` of the knots
//!   before and after them (the curve's `keyframeKnots` and the easing knots kept so far),
//!   which would make progress non-increasing.
//! - **Lens**: `lensProps` `NARROW` / `MEDIUM` / `WIDE` → GoPro horizontal fields of view of
//!   64.4°, 94.4°, 118.2°.
//! - The vehicle is the default preset (`iris-plus`), retime `auto`.
//!
//! Note that `refLLH` is a camera pose, so the origin (z = 0) is usually in the air, tens of
//! metres above the ground: heights in the local frame are relative to `origin.alt_m` AMSL,
//! not to the take-off point.

use nalgebra::Vector3;
use serde_json::Value;

use super::error::{Errors, MissionError};
use super::validate::{
    check_easing, check_look_distance, check_range, check_times, geo_error_path, kind_of,
};
use super::{EasingPoint, Keyframe, MissionSource, RetimeMode, ShotMission, VehiclePresets};
use crate::geo::{Geodetic, LocalFrame};

/// WGS84 semi-major axis, m: the sphere radius of Horus's NED approximation.
const HORUS_EARTH_RADIUS_M: f64 = 6_378_137.0;

/// Horizontal field of view of a Horus `lensProps` value, rad; `None` for other names.
pub fn lens_hfov_rad(lens: &str) -> Option<f64> {
    let deg = match lens {
        "NARROW" => 64.4,
        "MEDIUM" => 94.4,
        "WIDE" => 118.2,
        _ => return None,
    };
    Some(f64::to_radians(deg))
}

/// The NED offset (m, `[n, e, d]`) of `point` from `reference` as Horus computed its
/// `lookFromNED` / `lookAtNED` fields: a sphere of radius 6 378 137 m, east scaled by the
/// cosine of the point's latitude, down the altitude difference. It reproduces the files'
/// offsets to within 4 cm at 6 km (1 cm within 1.5 km); it is not WGS84 (see the module doc)
/// and is used only to check Horus's numbers.
pub fn horus_flat_earth_ned(reference: &Geodetic, point: &Geodetic) -> Vector3<f64> {
    let n = (point.lat_deg - reference.lat_deg).to_radians() * HORUS_EARTH_RADIUS_M;
    let e = (point.lon_deg - reference.lon_deg).to_radians()
        * HORUS_EARTH_RADIUS_M
        * point.lat_deg.to_radians().cos();
    let d = -(point.alt_m - reference.alt_m);
    Vector3::new(n, e, d)
}

/// Imports a Horus shot file (already parsed as JSON) into a validated shot mission.
pub fn import(v: &Value, presets: &VehiclePresets) -> Result<ShotMission, MissionError> {
    let mut warnings = Vec::new();
    let name = match v.get("shotName") {
        Some(Value::String(s)) if !s.trim().is_empty() => s.clone(),
        Some(Value::String(_)) | None => {
            warnings
                .push("shotName: missing or empty; the shot is named \"horus-shot\"".to_string());
            "horus-shot".to_string()
        }
        Some(other) => return Err(type_error("shotName", "a string", other)),
    };
    let kfl = array(v, "keyFrameList", "keyFrameList")?;
    if kfl.len() < 2 {
        return Err(MissionError::new(
            "keyFrameList",
            format!(
                "this Horus file has {} keyframe(s): it is an empty or single-keyframe autosave, not a shot; \
                 a shot needs at least 2 keyframes (add keyframes in Horus or use a later revision)",
                kfl.len()
            ),
        ));
    }
    let times_v = array(v, "keyframeTimes", "keyframeTimes")?;
    if times_v.len() != kfl.len() {
        return Err(MissionError::new(
            "keyframeTimes",
            format!(
                "has {} times for {} keyframes in keyFrameList; they must match one to one",
                times_v.len(),
                kfl.len()
            ),
        ));
    }
    let times: Vec<f64> = times_v
        .iter()
        .enumerate()
        .map(|(i, t)| number(t, &format!("keyframeTimes[{i}]")))
        .collect::<Result<_, _>>()?;

    let origin = match v.get("refLLH") {
        Some(r) => geodetic(r, "refLLH")?,
        None => {
            let pose = field(&kfl[0], "cameraPose", "keyFrameList[0]")?;
            warnings.push("refLLH: missing; the origin is keyframe 0's cameraPose".to_string());
            geodetic(pose, "keyFrameList[0].cameraPose")?
        }
    };
    let origin_path = if v.get("refLLH").is_some() {
        "refLLH"
    } else {
        "keyFrameList[0].cameraPose"
    };
    let frame = LocalFrame::new(origin)
        .map_err(|e| MissionError::new(horus_geo_path(origin_path, &e), e.to_string()))?;

    let mut errs = Errors::default();
    check_times(&times, |i| format!("keyframeTimes[{i}]"), &mut errs);
    let mut keyframes = Vec::with_capacity(kfl.len());
    for (i, kf) in kfl.iter().enumerate() {
        let p = format!("keyFrameList[{i}]");
        let look_from = position(kf, &p, "cameraPose", "lookFromNED", &frame, &mut warnings)?;
        let look_at = position(kf, &p, "lookAt", "lookAtNED", &frame, &mut warnings)?;
        check_range(&look_from, &format!("{p}.cameraPose"), false, &mut errs);
        check_range(&look_at, &format!("{p}.lookAt"), false, &mut errs);
        let k = Keyframe {
            t: times[i],
            look_from,
            look_at,
        };
        check_look_distance(&k, &format!("{p}.lookAt"), &mut errs);
        keyframes.push(k);
    }
    if let Some(e) = errs.0.first() {
        return Err(e.clone());
    }
    let duration = times[times.len() - 1];
    if let Some(ms) = v.get("totalTimeMs") {
        let ms = number(ms, "totalTimeMs")?;
        if (ms / 1000.0 - duration).abs() > 1e-3 {
            warnings.push(format!(
                "totalTimeMs: the editor's timeline ({} s) differs from the last keyframe time \
                 ({duration} s); the shot ends at the last keyframe and totalTimeMs is ignored",
                ms / 1000.0
            ));
        }
    }

    let mut easings = Vec::with_capacity(2);
    for curve_key in ["lookFromCurve", "lookAtCurve"] {
        let kept = easing(v, curve_key, &times, &mut warnings)?;
        let points: Vec<EasingPoint> = kept.iter().map(|(_, e)| *e).collect();
        // A safety net: the drops above leave only points the shared rules accept.
        check_easing(
            &points,
            &times,
            |i| format!("{curve_key}.easingKnots[{}]", kept[i].0),
            &mut errs,
        );
        easings.push(points);
    }
    if let Some(e) = errs.0.first() {
        return Err(e.clone());
    }
    let easing_look_at = easings.pop().unwrap_or_default();
    let easing_look_from = easings.pop().unwrap_or_default();

    let camera_hfov_rad = match v.get("lensProps") {
        None | Some(Value::Null) => None,
        Some(Value::String(s)) => Some(lens_hfov_rad(s).ok_or_else(|| {
            MissionError::new(
                "lensProps",
                format!("unknown lens \"{s}\"; expected NARROW, MEDIUM or WIDE"),
            )
        })?),
        Some(other) => {
            return Err(type_error(
                "lensProps",
                "a string (NARROW, MEDIUM or WIDE)",
                other,
            ));
        }
    };

    let vehicle = super::validate::vehicle(None, presets, &mut errs);
    let Some(vehicle) = vehicle else {
        return Err(errs.0.swap_remove(0));
    };
    Ok(ShotMission {
        name,
        origin: Some(origin),
        keyframes,
        easing_look_from,
        easing_look_at,
        retime: RetimeMode::Auto,
        vehicle,
        camera_hfov_rad,
        airspace: crate::airspace::Airspace::default(),
        source: MissionSource::Horus { warnings },
    })
}

/// Horus names its geodetic fields `lat`, `lng`, `altitude`.
fn horus_geo_path(base: &str, e: &crate::geo::GeoError) -> String {
    geo_error_path(base, e, "altitude").replace(".lon", ".lng")
}

fn type_error(path: &str, expected: &str, got: &Value) -> MissionError {
    MissionError::new(path, format!("expected {expected}, got {}", kind_of(got)))
}

fn field<'a>(obj: &'a Value, key: &str, base: &str) -> Result<&'a Value, MissionError> {
    let path = if base.is_empty() || base == key {
        key.to_string()
    } else {
        format!("{base}.{key}")
    };
    match obj {
        Value::Object(m) => m
            .get(key)
            .ok_or_else(|| MissionError::new(path, "missing (required in Horus shot files)")),
        other => Err(type_error(base, "an object", other)),
    }
}

fn array<'a>(obj: &'a Value, key: &str, path: &str) -> Result<&'a Vec<Value>, MissionError> {
    match obj.get(key) {
        Some(Value::Array(a)) => Ok(a),
        Some(other) => Err(type_error(path, "an array", other)),
        None => Err(MissionError::new(
            path,
            "missing (required in Horus shot files)",
        )),
    }
}

fn number(v: &Value, path: &str) -> Result<f64, MissionError> {
    v.as_f64().ok_or_else(|| type_error(path, "a number", v))
}

fn num_field(obj: &Value, key: &str, base: &str) -> Result<f64, MissionError> {
    number(field(obj, key, base)?, &format!("{base}.{key}"))
}

/// A Horus geodetic object (`lat`, `lng`, `altitude` AMSL), range-checked.
fn geodetic(v: &Value, path: &str) -> Result<Geodetic, MissionError> {
    let g = Geodetic::new(
        num_field(v, "lat", path)?,
        num_field(v, "lng", path)?,
        num_field(v, "altitude", path)?,
    );
    g.validate()
        .map_err(|e| MissionError::new(horus_geo_path(path, &e), e.to_string()))?;
    Ok(g)
}

/// A keyframe's point from its geodetic field, or its NED offset when that is missing.
fn position(
    kf: &Value,
    base: &str,
    geo_key: &str,
    ned_key: &str,
    frame: &LocalFrame,
    warnings: &mut Vec<String>,
) -> Result<Vector3<f64>, MissionError> {
    if !kf.is_object() {
        return Err(type_error(base, "an object", kf));
    }
    if let Some(g) = kf.get(geo_key) {
        return Ok(frame.to_enu(&geodetic(g, &format!("{base}.{geo_key}"))?));
    }
    let Some(ned) = kf.get(ned_key) else {
        return Err(MissionError::new(
            format!("{base}.{geo_key}"),
            format!("missing, and there is no {ned_key} either: the keyframe has no position"),
        ));
    };
    let p = format!("{base}.{ned_key}");
    let (n, e, d) = (
        num_field(ned, "n", &p)?,
        num_field(ned, "e", &p)?,
        num_field(ned, "d", &p)?,
    );
    warnings.push(format!(
        "{base}.{geo_key}: missing; used {ned_key} (Horus's flat-Earth offsets)"
    ));
    Ok(Vector3::new(e, n, -d))
}

/// One Horus knot: time, distance along the curve, and its index in the file.
#[derive(Clone, Copy)]
struct Knot {
    t: f64,
    d: f64,
    index: usize,
}

fn knots(curve: &Value, key: &str, base: &str) -> Result<Vec<Knot>, MissionError> {
    let p = format!("{base}.{key}");
    let list = match curve.get(key) {
        None | Some(Value::Null) => return Ok(Vec::new()),
        Some(Value::Array(a)) => a,
        Some(other) => return Err(type_error(&p, "an array", other)),
    };
    list.iter()
        .enumerate()
        .map(|(i, k)| {
            let kp = format!("{p}[{i}]");
            Ok(Knot {
                t: num_field(k, "t", &kp)?,
                d: num_field(k, "d", &kp)?,
                index: i,
            })
        })
        .collect()
}

/// The easing points of one curve, after the drops described in the module doc, each with
/// its index in the file's `easingKnots`.
fn easing(
    v: &Value,
    curve_key: &str,
    key_times: &[f64],
    warnings: &mut Vec<String>,
) -> Result<Vec<(usize, EasingPoint)>, MissionError> {
    let Some(curve) = v.get(curve_key) else {
        return Ok(Vec::new());
    };
    if !curve.is_object() {
        return Err(type_error(curve_key, "an object", curve));
    }
    let mut easing = knots(curve, "easingKnots", curve_key)?;
    if easing.is_empty() {
        return Ok(Vec::new());
    }
    let total = num_field(curve, "totalDist", curve_key)?;
    let mut anchors = knots(curve, "keyframeKnots", curve_key)?;
    anchors.sort_by(|a, b| a.t.total_cmp(&b.t));
    let duration = key_times[key_times.len() - 1];
    let mut drop = |k: &Knot, why: String| {
        warnings.push(format!(
            "{curve_key}.easingKnots[{}] (t = {} s, d = {} m) dropped: {why}",
            k.index, k.t, k.d
        ));
    };
    easing.sort_by(|a, b| a.t.total_cmp(&b.t));
    let mut kept: Vec<Knot> = Vec::with_capacity(easing.len());
    for k in &easing {
        if !(total.is_finite() && total > 0.0) || k.d <= 0.0 || k.d >= total {
            drop(
                k,
                format!(
                    "d is not strictly inside (0, totalDist = {total} m), as Horus drops it too"
                ),
            );
            continue;
        }
        if k.t <= 0.0 || k.t >= duration {
            drop(
                k,
                format!("t is not strictly inside the shot (0, {duration} s)"),
            );
            continue;
        }
        if key_times.iter().any(|&tk| (tk - k.t).abs() < 1e-9) {
            drop(
                k,
                "t is a keyframe's time, whose progress the keyframe fixes".to_string(),
            );
            continue;
        }
        let before = anchors
            .iter()
            .filter(|a| a.t < k.t)
            .map(|a| a.d)
            .chain(kept.last().map(|e| e.d))
            .fold(0.0, f64::max);
        let after = anchors
            .iter()
            .filter(|a| a.t > k.t)
            .map(|a| a.d)
            .fold(total, f64::min);
        if k.d <= before || k.d >= after {
            drop(
                k,
                format!(
                    "d is not strictly between the distances before ({before} m) and after ({after} m) it, so progress would not increase"
                ),
            );
            continue;
        }
        kept.push(*k);
    }
    Ok(kept
        .iter()
        .map(|k| {
            let progress = k.d / total;
            (k.index, EasingPoint { t: k.t, progress })
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{Mission, parse_mission};
    use serde_json::json;

    fn pose(lat: f64, lng: f64, alt: f64) -> Value {
        json!({"lat": lat, "lng": lng, "altitude": alt, "heading": 0, "tilt": 45, "roll": 0, "altitudeMode": 2})
    }

    /// A two-keyframe Horus file around Stanford, 100 m of look-from travel north.
    fn base() -> Value {
        json!({
            "shotName": "unit",
            "totalTimeMs": 30000,
            "keyFrameList": [
                {"cameraPose": pose(37.4270, -122.1670, 120.0), "lookAt": {"lat": 37.4275, "lng": -122.1670, "altitude": 80.0}},
                {"cameraPose": pose(37.4279, -122.1670, 120.0), "lookAt": {"lat": 37.4275, "lng": -122.1670, "altitude": 80.0}}
            ],
            "keyframeTimes": [0, 20],
            "refLLH": pose(37.4270, -122.1670, 100.0),
            "lookFromCurve": {
                "keyframeKnots": [{"t": 0, "d": 0, "kf": 0}, {"t": 20, "d": 100, "kf": 1}],
                "easingKnots": [],
                "totalTime": 30,
                "totalDist": 100
            },
            "lensProps": "WIDE"
        })
    }

    fn import_value(v: &Value) -> Result<ShotMission, MissionError> {
        match parse_mission(&v.to_string(), &VehiclePresets::builtin())? {
            Mission::Shot(s) => Ok(s),
            Mission::Scan(_) => panic!("a Horus file is a shot"),
        }
    }

    fn warnings(s: &ShotMission) -> &[String] {
        match &s.source {
            MissionSource::Horus { warnings } => warnings,
            MissionSource::Flightd => panic!("source should be Horus"),
        }
    }

    #[test]
    fn maps_origin_positions_times_and_lens() {
        let s = import_value(&base()).unwrap();
        assert_eq!(s.name, "unit");
        assert_eq!(s.origin, Some(Geodetic::new(37.4270, -122.1670, 100.0)));
        assert_eq!(s.keyframes.len(), 2);
        assert!((s.keyframes[0].look_from - Vector3::new(0.0, 0.0, 20.0)).norm() < 1e-6);
        // 0.0009° of latitude ≈ 99.9 m north at 37.4°.
        let k1 = s.keyframes[1].look_from;
        assert!(
            k1.x.abs() < 1e-6 && (k1.y - 99.9).abs() < 0.1 && (k1.z - 20.0).abs() < 0.01,
            "{k1}"
        );
        assert_eq!(s.duration_s(), 20.0);
        assert!((s.camera_hfov_rad.unwrap() - 118.2f64.to_radians()).abs() < 1e-12);
        assert_eq!(s.retime, RetimeMode::Auto);
        assert!(
            warnings(&s).iter().any(|w| w.starts_with("totalTimeMs")),
            "{:?}",
            warnings(&s)
        );
    }

    #[test]
    fn empty_and_single_keyframe_autosaves_are_refused_clearly() {
        for n in [0, 1] {
            let mut v = base();
            v["keyFrameList"].as_array_mut().unwrap().truncate(n);
            v["keyframeTimes"].as_array_mut().unwrap().truncate(n);
            let e = import_value(&v).unwrap_err();
            assert_eq!(e.path, "keyFrameList");
            assert!(
                e.reason.contains("autosave") && e.reason.contains("at least 2"),
                "{e}"
            );
        }
    }

    #[test]
    fn missing_and_ill_typed_fields_name_their_path() {
        let mut v = base();
        v["keyFrameList"][1]["lookAt"]
            .as_object_mut()
            .unwrap()
            .remove("lng");
        assert_eq!(
            import_value(&v).unwrap_err().path,
            "keyFrameList[1].lookAt.lng"
        );
        let mut v = base();
        v["keyframeTimes"][1] = json!("20");
        let e = import_value(&v).unwrap_err();
        assert_eq!(e.path, "keyframeTimes[1]");
        assert!(e.reason.contains("number"), "{e}");
        let mut v = base();
        v.as_object_mut().unwrap().remove("keyframeTimes");
        assert_eq!(import_value(&v).unwrap_err().path, "keyframeTimes");
        let mut v = base();
        v["keyframeTimes"] = json!([0]);
        assert_eq!(import_value(&v).unwrap_err().path, "keyframeTimes");
        let mut v = base();
        v["refLLH"]["lat"] = json!(97.0);
        assert_eq!(import_value(&v).unwrap_err().path, "refLLH.lat");
        let mut v = base();
        v["lensProps"] = json!("FISHEYE");
        assert_eq!(import_value(&v).unwrap_err().path, "lensProps");
        let mut v = base();
        v["lookFromCurve"]["easingKnots"] = json!([{"t": 5}]);
        assert_eq!(
            import_value(&v).unwrap_err().path,
            "lookFromCurve.easingKnots[0].d"
        );
    }

    #[test]
    fn keyframe_rules_apply_with_horus_paths() {
        let mut v = base();
        v["keyframeTimes"] = json!([0, 0]);
        assert_eq!(import_value(&v).unwrap_err().path, "keyframeTimes[1]");
        let mut v = base();
        v["keyFrameList"][0]["lookAt"] =
            json!({"lat": 37.4270, "lng": -122.1670, "altitude": 120.2});
        let e = import_value(&v).unwrap_err();
        assert_eq!(e.path, "keyFrameList[0].lookAt");
        assert!(e.reason.contains("0.5 m"), "{e}");
    }

    #[test]
    fn without_ref_llh_the_first_camera_pose_is_the_origin() {
        let mut v = base();
        v.as_object_mut().unwrap().remove("refLLH");
        let s = import_value(&v).unwrap();
        assert_eq!(s.origin, Some(Geodetic::new(37.4270, -122.1670, 120.0)));
        assert!(s.keyframes[0].look_from.norm() < 1e-9);
        assert!(warnings(&s).iter().any(|w| w.starts_with("refLLH")));
    }

    #[test]
    fn ned_offsets_are_used_only_without_geodetic_fields() {
        let mut v = base();
        let kf = v["keyFrameList"][1].as_object_mut().unwrap();
        kf.remove("cameraPose");
        kf.insert(
            "lookFromNED".into(),
            json!({"n": 50.0, "e": -3.0, "d": -25.0}),
        );
        let s = import_value(&v).unwrap();
        assert_eq!(s.keyframes[1].look_from, Vector3::new(-3.0, 50.0, 25.0));
        assert!(warnings(&s).iter().any(|w| w.contains("lookFromNED")));
        let kf = v["keyFrameList"][1].as_object_mut().unwrap();
        kf.remove("lookFromNED");
        assert_eq!(
            import_value(&v).unwrap_err().path,
            "keyFrameList[1].cameraPose"
        );
    }

    #[test]
    fn easing_knots_are_sorted_mapped_and_dropped_with_warnings() {
        let mut v = base();
        v["lookFromCurve"]["easingKnots"] = json!([
            {"t": 15.0, "d": 80.0, "eK": 0},   // kept (sorted after the next one)
            {"t": 5.0, "d": 10.0, "eK": 1},    // kept
            {"t": 8.0, "d": 0.0, "eK": 2},     // d <= 0
            {"t": 9.0, "d": 100.0, "eK": 3},   // d >= totalDist
            {"t": 25.0, "d": 90.0, "eK": 4},   // after the last keyframe
            {"t": 12.0, "d": 5.0, "eK": 5},    // below the knot at 5 s: progress would decrease
            {"t": 20.0, "d": 95.0, "eK": 6}    // at keyframe 1's time
        ]);
        let s = import_value(&v).unwrap();
        assert_eq!(
            s.easing_look_from,
            vec![
                EasingPoint {
                    t: 5.0,
                    progress: 0.1
                },
                EasingPoint {
                    t: 15.0,
                    progress: 0.8
                }
            ]
        );
        assert!(s.easing_look_at.is_empty());
        let w = warnings(&s);
        for i in [2, 3, 4, 5, 6] {
            assert!(
                w.iter()
                    .any(|l| l.starts_with(&format!("lookFromCurve.easingKnots[{i}]"))),
                "{i}: {w:?}"
            );
        }
        assert!(
            !w.iter()
                .any(|l| l.starts_with("lookFromCurve.easingKnots[0]")
                    || l.starts_with("lookFromCurve.easingKnots[1]"))
        );
    }

    #[test]
    fn easing_knots_must_sit_between_their_keyframe_knots() {
        let mut v = base();
        v["keyFrameList"].as_array_mut().unwrap().insert(
            1,
            json!({"cameraPose": pose(37.4275, -122.1670, 120.0), "lookAt": {"lat": 37.4280, "lng": -122.1670, "altitude": 80.0}}),
        );
        v["keyframeTimes"] = json!([0, 10, 20]);
        v["lookFromCurve"]["keyframeKnots"] =
            json!([{"t": 0, "d": 0}, {"t": 10, "d": 50}, {"t": 20, "d": 100}]);
        v["lookFromCurve"]["easingKnots"] = json!([{"t": 5, "d": 60}, {"t": 15, "d": 70}]);
        let s = import_value(&v).unwrap();
        assert_eq!(
            s.easing_look_from,
            vec![EasingPoint {
                t: 15.0,
                progress: 0.7
            }]
        );
        assert!(
            warnings(&s)
                .iter()
                .any(|w| w.starts_with("lookFromCurve.easingKnots[0]"))
        );
    }

    #[test]
    fn flat_earth_model_matches_a_horus_offset() {
        // JH_tower keyframe 0 look-from and its lookFromNED (n 0.7727649622498347,
        // e 10.123956984921488, d 19.94535313530207).
        let r = Geodetic::new(37.42726795969364, -122.16675882995408, 125.18779273258602);
        let p = Geodetic::new(37.427274901599674, -122.16664430700739, 105.24243959728395);
        let ned = horus_flat_earth_ned(&r, &p);
        assert!(
            (ned - Vector3::new(0.7727649622498347, 10.123956984921488, 19.94535313530207)).norm()
                < 2e-3,
            "{ned}"
        );
    }
}
