//! Validation of `flightd/mission@1` documents: wire types → resolved missions.
//!
//! The rule checks on resolved values (keyframe times, look distance, range, easing,
//! vehicle) are shared with the Horus import, which passes its own JSON paths.

use nalgebra::Vector3;
use serde_json::Value;

use super::error::{Errors, MissionError, ROOT};
use super::types::{
    AabbWire, AirspaceWire, FenceWire, OriginWire, PositionWire, ScanFile, ShotFile,
    VehicleOverrides, VehicleWire,
};
use super::{
    Aabb, Budget, EasingPoint, FORMAT, Keyframe, MAX_RANGE_M, MIN_LOOK_DISTANCE_M, Mission,
    MissionSource, ScanMission, ShotMission, VehiclePresets,
};
use crate::airspace::{
    Airspace, DEFAULT_FLOOR_M, Fence, MAX_POLYGON_VERTICES, MIN_EDGE_M, PolygonError,
    validate_polygon,
};
use crate::geo::{GeoError, Geodetic, LocalFrame};
use crate::planning::limits::{
    MAX_EASING_POINTS, MAX_KEYFRAMES, MAX_NAME_CHARS, MAX_SHOT_DURATION_S,
};
use crate::vehicle::Vehicle;

/// Two times closer than this (s) count as the same instant.
const SAME_TIME_S: f64 = 1e-9;

/// Validates a JSON value that is not a Horus file.
pub(super) fn mission(
    value: Value,
    presets: &VehiclePresets,
) -> Result<Mission, Vec<MissionError>> {
    let Some(obj) = value.as_object() else {
        return Err(vec![MissionError::new(
            ROOT,
            format!(
                "a mission must be a JSON object with \"format\": \"{FORMAT}\", got {}",
                kind_of(&value)
            ),
        )]);
    };
    match obj.get("format") {
        Some(Value::String(s)) if s == FORMAT => {}
        None => {
            return Err(vec![MissionError::new(
                "format",
                format!("missing; expected \"{FORMAT}\""),
            )]);
        }
        Some(other) => {
            return Err(vec![MissionError::new(
                "format",
                format!(
                    "unsupported format {other}; expected \"{FORMAT}\" (or a Horus shot file with keyFrameList)"
                ),
            )]);
        }
    }
    let kind = match obj.get("kind") {
        Some(Value::String(s)) if s == "shot" || s == "scan" => s.clone(),
        None => {
            return Err(vec![MissionError::new(
                "kind",
                "missing; expected \"shot\" or \"scan\"",
            )]);
        }
        Some(other) => {
            return Err(vec![MissionError::new(
                "kind",
                format!("expected \"shot\" or \"scan\", got {other}"),
            )]);
        }
    };
    if kind == "shot" {
        let file: ShotFile = serde_path_to_error::deserialize(value)
            .map_err(|e| vec![MissionError::from_serde(e)])?;
        shot(&file, presets).map(Mission::Shot).map_err(|e| e.0)
    } else {
        let file: ScanFile = serde_path_to_error::deserialize(value)
            .map_err(|e| vec![MissionError::from_serde(e)])?;
        scan(&file, presets).map(Mission::Scan).map_err(|e| e.0)
    }
}

/// "a number", "an object", … for error messages.
pub(crate) fn kind_of(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// The mission's origin: absent (home position), invalid (already reported), or a frame.
enum Origin {
    Home,
    Invalid,
    Frame(LocalFrame),
}

impl Origin {
    fn geodetic(&self) -> Option<Geodetic> {
        match self {
            Origin::Frame(f) => Some(f.origin()),
            _ => None,
        }
    }
}

fn origin(o: Option<&OriginWire>, errs: &mut Errors) -> Origin {
    let Some(o) = o else { return Origin::Home };
    match LocalFrame::new(Geodetic::new(o.lat, o.lon, o.alt_amsl)) {
        Ok(f) => Origin::Frame(f),
        Err(e) => {
            errs.push(geo_error_path("origin", &e, "alt_amsl"), e.to_string());
            Origin::Invalid
        }
    }
}

/// `base.lat` / `base.lon` / `base.<alt_field>` for a [`GeoError`].
pub(crate) fn geo_error_path(base: &str, e: &GeoError, alt_field: &str) -> String {
    match e {
        GeoError::LatitudeOutOfRange { .. } => format!("{base}.lat"),
        GeoError::LongitudeOutOfRange { .. } => format!("{base}.lon"),
        GeoError::AltitudeNotFinite { .. } => format!("{base}.{alt_field}"),
    }
}

/// A name or id: not blank, at most [`MAX_NAME_CHARS`] characters.
fn check_name(name: &str, path: &str, errs: &mut Errors) {
    if name.trim().is_empty() {
        errs.push(path, "must not be empty");
        return;
    }
    let chars = name.chars().count();
    if chars > MAX_NAME_CHARS {
        errs.push(
            path,
            format!("is {chars} characters long; at most {MAX_NAME_CHARS} are accepted"),
        );
    }
}

fn finite(v: f64, path: &str, errs: &mut Errors) -> bool {
    if v.is_finite() {
        true
    } else {
        errs.push(path, format!("must be a finite number, got {v}"));
        false
    }
}

fn positive(v: f64, path: &str, unit: &str, errs: &mut Errors) -> bool {
    if v.is_finite() && v > 0.0 {
        true
    } else {
        errs.push(path, format!("must be a finite number > 0 {unit}, got {v}"));
        false
    }
}

/// Resolves a position into the local frame; `None` when it is invalid (reported).
fn position(
    p: &PositionWire,
    path: &str,
    origin: &Origin,
    errs: &mut Errors,
) -> Option<Vector3<f64>> {
    let v = match p {
        PositionWire::Local(xyz) => {
            let mut ok = true;
            for (i, c) in xyz.iter().enumerate() {
                ok &= finite(*c, &format!("{path}[{i}]"), errs);
            }
            if !ok {
                return None;
            }
            Vector3::from(*xyz)
        }
        PositionWire::Geodetic(g) => {
            let frame = match origin {
                Origin::Frame(f) => f,
                Origin::Invalid => return None,
                Origin::Home => {
                    errs.push(
                        path,
                        "a geodetic position {lat, lon, alt} needs the mission's \"origin\"; add one or give [x, y, z] metres",
                    );
                    return None;
                }
            };
            let o = frame.origin();
            let abs = Geodetic::new(g.lat, g.lon, o.alt_m + g.alt);
            if let Err(e) = abs.validate() {
                let reason = match e {
                    GeoError::AltitudeNotFinite { .. } => {
                        format!("must be a finite number of metres, got {}", g.alt)
                    }
                    e => e.to_string(),
                };
                errs.push(geo_error_path(path, &e, "alt"), reason);
                return None;
            }
            frame.to_enu(&abs)
        }
    };
    let home = matches!(origin, Origin::Home);
    check_range(&v, path, home, errs).then_some(v)
}

/// Positions must be within [`MAX_RANGE_M`] of the origin (or home position).
pub(crate) fn check_range(v: &Vector3<f64>, path: &str, home: bool, errs: &mut Errors) -> bool {
    let r = v.norm();
    if r <= MAX_RANGE_M {
        return true;
    }
    let from = if home {
        "the home position"
    } else {
        "the origin"
    };
    errs.push(
        path,
        format!(
            "is {:.2} km from {from}; positions must be within {:.0} km",
            r / 1000.0,
            MAX_RANGE_M / 1000.0
        ),
    );
    false
}

/// Keyframe times: at most [`MAX_KEYFRAMES`] of them, finite, the first 0, strictly
/// increasing, none past [`MAX_SHOT_DURATION_S`].
pub(crate) fn check_times(
    times: &[f64],
    path: impl Fn(usize) -> String,
    errs: &mut Errors,
) -> bool {
    if times.len() > MAX_KEYFRAMES {
        errs.push(
            path(MAX_KEYFRAMES),
            format!(
                "a shot has at most {MAX_KEYFRAMES} keyframes, this one has {}",
                times.len()
            ),
        );
        return false;
    }
    let mut ok = true;
    let mut prev: Option<f64> = None;
    for (i, &t) in times.iter().enumerate() {
        if t.is_finite() && t > MAX_SHOT_DURATION_S {
            errs.push(
                path(i),
                format!(
                    "{t} s is past the longest shot the planner accepts, {MAX_SHOT_DURATION_S} s; split the shot"
                ),
            );
            // The later times are past it too.
            return false;
        }
        if !t.is_finite() {
            errs.push(
                path(i),
                format!("must be a finite number of seconds, got {t}"),
            );
            ok = false;
            prev = None;
            continue;
        }
        if i == 0 && t != 0.0 {
            errs.push(
                path(i),
                format!("the first keyframe must be at t = 0 s, got {t}"),
            );
            ok = false;
        }
        if let Some(p) = prev
            && t <= p
        {
            errs.push(
                path(i),
                format!("must be greater than the previous keyframe's time {p} s, got {t}"),
            );
            ok = false;
        }
        prev = Some(t);
    }
    ok
}

/// Look-from and look-at must be at least [`MIN_LOOK_DISTANCE_M`] apart.
pub(crate) fn check_look_distance(k: &Keyframe, path: &str, errs: &mut Errors) -> bool {
    let d = (k.look_from - k.look_at).norm();
    if d >= MIN_LOOK_DISTANCE_M {
        return true;
    }
    errs.push(
        path,
        format!("is {d:.3} m from look_from; the camera must look at a point at least {MIN_LOOK_DISTANCE_M} m away"),
    );
    false
}

/// Easing points: finite, `progress` in [0, 1], `0 < t < T`, not at a keyframe time, `t`
/// and `progress` strictly increasing. `path(i)` names point `i` (`….t` / `….progress` are
/// appended).
pub(crate) fn check_easing(
    points: &[EasingPoint],
    key_times: &[f64],
    path: impl Fn(usize) -> String,
    errs: &mut Errors,
) {
    if points.len() > MAX_EASING_POINTS {
        errs.push(
            path(MAX_EASING_POINTS),
            format!(
                "a progress curve has at most {MAX_EASING_POINTS} easing points, this one has {}",
                points.len()
            ),
        );
        return;
    }
    let duration = key_times.last().copied().unwrap_or(0.0);
    let mut prev: Option<EasingPoint> = None;
    for (i, e) in points.iter().enumerate() {
        let p = path(i);
        let mut ok = true;
        if !e.t.is_finite() || e.t <= 0.0 || e.t >= duration {
            errs.push(
                format!("{p}.t"),
                format!("must be strictly inside the shot, 0 < t < {duration} s (the last keyframe's time), got {}", e.t),
            );
            ok = false;
        } else if let Some(k) = key_times
            .iter()
            .position(|&tk| (tk - e.t).abs() < SAME_TIME_S)
        {
            errs.push(
                format!("{p}.t"),
                format!("{} s is the time of keyframe {k}, whose progress the keyframe fixes; move the easing point", e.t),
            );
            ok = false;
        }
        if !e.progress.is_finite() || !(0.0..=1.0).contains(&e.progress) {
            errs.push(
                format!("{p}.progress"),
                format!("must be a fraction in [0, 1], got {}", e.progress),
            );
            ok = false;
        }
        if ok && let Some(q) = prev {
            if e.t <= q.t {
                errs.push(
                    format!("{p}.t"),
                    format!(
                        "easing points must be listed in increasing t: {} s follows {} s",
                        e.t, q.t
                    ),
                );
            } else if e.progress <= q.progress {
                errs.push(
                    format!("{p}.progress"),
                    format!(
                        "progress must increase with t: {} at {} s follows {} at {} s",
                        e.progress, e.t, q.progress, q.t
                    ),
                );
            }
        }
        if ok {
            prev = Some(*e);
        }
    }
}

/// The preset (with overrides applied), validated; `None` when invalid (reported).
pub(crate) fn vehicle(
    w: Option<&VehicleWire>,
    presets: &VehiclePresets,
    errs: &mut Errors,
) -> Option<Vehicle> {
    let (name, path, overrides) = match w {
        None => (VehiclePresets::DEFAULT, "vehicle", None),
        Some(VehicleWire::Preset(s)) => (s.as_str(), "vehicle", None),
        Some(VehicleWire::Custom(o)) => (
            o.preset.as_deref().unwrap_or(VehiclePresets::DEFAULT),
            "vehicle.preset",
            Some(o.as_ref()),
        ),
    };
    let Some(base) = presets.get(name) else {
        let known: Vec<&str> = presets.names().collect();
        errs.push(
            path,
            format!(
                "unknown vehicle preset \"{name}\"; known presets: {}",
                known.join(", ")
            ),
        );
        return None;
    };
    let mut v = base.clone();
    if let Some(o) = overrides
        && !apply_overrides(&mut v, o, errs)
    {
        return None;
    }
    match v.validate() {
        Ok(()) => Some(v),
        Err(e) => {
            let reason = if overrides.is_none() {
                format!("preset \"{name}\" is invalid: {}", e.reason)
            } else {
                e.reason
            };
            errs.push(format!("vehicle.{}", e.field), reason);
            None
        }
    }
}

/// Applies the overrides; checks the degree fields here so their messages are in degrees.
fn apply_overrides(v: &mut Vehicle, o: &VehicleOverrides, errs: &mut Errors) -> bool {
    let n = errs.0.len();
    let scalars = [
        (o.mass_kg, &mut v.mass_kg),
        (o.arm_m, &mut v.arm_m),
        (o.alpha_rad, &mut v.alpha_rad),
        (o.beta_rad, &mut v.beta_rad),
        (o.yaw_torque_per_thrust_m, &mut v.yaw_torque_per_thrust_m),
        (o.thrust_min_n, &mut v.thrust_min_n),
        (o.thrust_max_n, &mut v.thrust_max_n),
        (o.speed_max_horizontal_mps, &mut v.speed_max_horizontal_mps),
        (o.climb_max_mps, &mut v.climb_max_mps),
        (o.descent_max_mps, &mut v.descent_max_mps),
    ];
    for (value, slot) in scalars {
        if let Some(x) = value {
            *slot = x;
        }
    }
    if let Some(i) = o.inertia_kgm2 {
        v.inertia_kgm2 = i;
    }
    if let Some(t) = o.tilt_max_deg {
        if t.is_finite() && t > 0.0 && t < 90.0 {
            v.tilt_max_rad = t.to_radians();
        } else {
            errs.push(
                "vehicle.tilt_max_deg",
                format!("must be an angle in (0, 90) degrees, got {t}"),
            );
        }
    }
    if let Some([lo, hi]) = o.gimbal_pitch_deg {
        let in_range = |x: f64| x.is_finite() && (-180.0..=180.0).contains(&x);
        if !in_range(lo) {
            errs.push(
                "vehicle.gimbal_pitch_deg[0]",
                format!("must be an angle in [-180, 180] degrees, got {lo}"),
            );
        } else if !in_range(hi) {
            errs.push(
                "vehicle.gimbal_pitch_deg[1]",
                format!("must be an angle in [-180, 180] degrees, got {hi}"),
            );
        } else if lo >= hi {
            errs.push(
                "vehicle.gimbal_pitch_deg",
                format!("must be [min, max] with min < max (0 = level, -90 = straight down), got [{lo}, {hi}]"),
            );
        } else {
            v.gimbal_pitch_rad = [lo.to_radians(), hi.to_radians()];
        }
    }
    errs.0.len() == n
}

fn shot(f: &ShotFile, presets: &VehiclePresets) -> Result<ShotMission, Errors> {
    let mut errs = Errors::default();
    check_name(&f.name, "name", &mut errs);
    if f.keyframes.len() > MAX_KEYFRAMES {
        // Refused before any keyframe is resolved.
        errs.push(
            "keyframes",
            format!(
                "a shot has at most {MAX_KEYFRAMES} keyframes, this one has {}",
                f.keyframes.len()
            ),
        );
        return Err(errs);
    }
    let origin = origin(f.origin.as_ref(), &mut errs);
    if f.keyframes.len() < 2 {
        errs.push(
            "keyframes",
            format!(
                "a shot needs at least 2 keyframes, got {}",
                f.keyframes.len()
            ),
        );
    }
    let times: Vec<f64> = f.keyframes.iter().map(|k| k.t).collect();
    let times_ok = check_times(&times, |i| format!("keyframes[{i}].t"), &mut errs);
    let mut keyframes = Vec::with_capacity(f.keyframes.len());
    for (i, k) in f.keyframes.iter().enumerate() {
        let p = format!("keyframes[{i}]");
        let from = position(&k.look_from, &format!("{p}.look_from"), &origin, &mut errs);
        let at = position(&k.look_at, &format!("{p}.look_at"), &origin, &mut errs);
        if let (Some(look_from), Some(look_at)) = (from, at) {
            let kf = Keyframe {
                t: k.t,
                look_from,
                look_at,
            };
            check_look_distance(&kf, &format!("{p}.look_at"), &mut errs);
            keyframes.push(kf);
        }
    }
    let easing = f.easing.as_ref();
    let to_points = |w: Option<&Vec<super::types::EasingPointWire>>| -> Vec<EasingPoint> {
        w.map(|v| {
            v.iter()
                .map(|e| EasingPoint {
                    t: e.t,
                    progress: e.progress,
                })
                .collect()
        })
        .unwrap_or_default()
    };
    let easing_look_from = to_points(easing.map(|e| &e.look_from));
    let easing_look_at = to_points(easing.map(|e| &e.look_at));
    if times_ok && times.len() >= 2 {
        check_easing(
            &easing_look_from,
            &times,
            |i| format!("easing.look_from[{i}]"),
            &mut errs,
        );
        check_easing(
            &easing_look_at,
            &times,
            |i| format!("easing.look_at[{i}]"),
            &mut errs,
        );
    }
    let vehicle = vehicle(f.vehicle.as_ref(), presets, &mut errs);
    let airspace = airspace(f.airspace.as_ref(), &origin, &mut errs);
    match (vehicle, airspace) {
        (Some(vehicle), Some(airspace)) if errs.is_empty() => Ok(ShotMission {
            name: f.name.clone(),
            origin: origin.geodetic(),
            keyframes,
            easing_look_from,
            easing_look_at,
            retime: f.retime.unwrap_or_default(),
            vehicle,
            camera_hfov_rad: None,
            airspace,
            source: MissionSource::Flightd,
        }),
        _ => Err(errs),
    }
}

/// A region: finite corners within range, `min < max` on every axis.
fn region(w: &AabbWire, path: &str, home: bool, errs: &mut Errors) -> Option<Aabb> {
    let n = errs.0.len();
    for (corner, xyz) in [("min", &w.min), ("max", &w.max)] {
        for (i, c) in xyz.iter().enumerate() {
            finite(*c, &format!("{path}.{corner}[{i}]"), errs);
        }
    }
    if errs.0.len() != n {
        return None;
    }
    for i in 0..3 {
        if w.min[i] >= w.max[i] {
            errs.push(
                format!("{path}.max[{i}]"),
                format!(
                    "must be greater than {path}.min[{i}] = {}, got {}",
                    w.min[i], w.max[i]
                ),
            );
        }
    }
    let b = Aabb::new(Vector3::from(w.min), Vector3::from(w.max));
    check_range(&b.min, &format!("{path}.min"), home, errs);
    check_range(&b.max, &format!("{path}.max"), home, errs);
    (errs.0.len() == n).then_some(b)
}

/// `airspace`: the floor (default [`DEFAULT_FLOOR_M`]) and the fence; `None` when invalid
/// (reported).
fn airspace(w: Option<&AirspaceWire>, origin: &Origin, errs: &mut Errors) -> Option<Airspace> {
    let Some(w) = w else {
        return Some(Airspace::default());
    };
    let n = errs.0.len();
    let floor_m = w.floor_m.unwrap_or(DEFAULT_FLOOR_M);
    let floor_ok = floor_m.is_finite() && floor_m.abs() <= MAX_RANGE_M;
    if !floor_ok {
        errs.push(
            "airspace.floor_m",
            format!(
                "must be a finite height above home within ±{MAX_RANGE_M} m (default {DEFAULT_FLOOR_M}), got {floor_m}"
            ),
        );
    }
    let fence = match &w.fence {
        None => None,
        Some(f) => fence(f, floor_ok.then_some(floor_m), origin, errs),
    };
    (errs.0.len() == n).then_some(Airspace { floor_m, fence })
}

/// `airspace.fence`; `None` when invalid (reported). `floor_m` is `None` when the floor
/// itself was refused.
fn fence(f: &FenceWire, floor_m: Option<f64>, origin: &Origin, errs: &mut Errors) -> Option<Fence> {
    let n = errs.0.len();
    let ceiling_m = f.ceiling_m;
    // The shape first, then the ceiling: the order of the spec's examples.
    let fence = match (f.radius_m, &f.polygon) {
        (Some(radius_m), None) => positive(radius_m, "airspace.fence.radius_m", "m", errs)
            .then_some(Fence::Cylinder {
                radius_m,
                ceiling_m,
            }),
        (None, Some(polygon)) => {
            polygon_fence(polygon, origin, errs).map(|vertices_enu| Fence::Polygon {
                vertices_enu,
                ceiling_m,
            })
        }
        (Some(_), Some(_)) | (None, None) => {
            errs.push(
                "airspace.fence",
                "give exactly one of radius_m (a cylinder about home) or polygon ([[lat, lon], …] degrees)",
            );
            None
        }
    };
    if !ceiling_m.is_finite() {
        errs.push(
            "airspace.fence.ceiling_m",
            format!("must be a finite height above home in m, got {ceiling_m}"),
        );
    } else if let Some(floor) = floor_m
        && ceiling_m <= floor
    {
        errs.push(
            "airspace.fence.ceiling_m",
            format!(
                "must be above the floor (airspace.floor_m = {floor} m above home), got {ceiling_m}"
            ),
        );
    }
    if errs.0.len() == n { fence } else { None }
}

/// `airspace.fence.polygon`: `[lat, lon]` vertices converted to ENU `[x, y]` about the
/// origin; `None` when invalid (reported).
fn polygon_fence(
    polygon: &[[f64; 2]],
    origin: &Origin,
    errs: &mut Errors,
) -> Option<Vec<[f64; 2]>> {
    const PATH: &str = "airspace.fence.polygon";
    if polygon.len() > MAX_POLYGON_VERTICES + 1 {
        // Refused before any vertex is converted (one more for a repeated first vertex).
        errs.push(
            PATH,
            PolygonError::TooManyVertices(polygon.len()).to_string(),
        );
        return None;
    }
    let frame = match origin {
        Origin::Frame(f) => f,
        Origin::Invalid => return None,
        Origin::Home => {
            errs.push(
                PATH,
                "[lat, lon] vertices need the mission's \"origin\"; add one or use a cylinder (radius_m) about home",
            );
            return None;
        }
    };
    let n = errs.0.len();
    let alt = frame.origin().alt_m;
    let mut vertices = Vec::with_capacity(polygon.len());
    for (i, &[lat, lon]) in polygon.iter().enumerate() {
        let g = Geodetic::new(lat, lon, alt);
        if let Err(e) = g.validate() {
            let coordinate = match e {
                GeoError::LongitudeOutOfRange { .. } => 1,
                _ => 0,
            };
            errs.push(format!("{PATH}[{i}][{coordinate}]"), e.to_string());
            continue;
        }
        let enu = frame.to_enu(&g);
        let flat = Vector3::new(enu.x, enu.y, 0.0);
        if check_range(&flat, &format!("{PATH}[{i}]"), false, errs) {
            vertices.push([enu.x, enu.y]);
        }
    }
    if errs.0.len() != n {
        return None;
    }
    // A repeated first vertex closes the ring (GeoJSON style): dropped.
    if vertices.len() > 3 {
        let (first, last) = (vertices[0], vertices[vertices.len() - 1]);
        if (first[0] - last[0]).hypot(first[1] - last[1]) < MIN_EDGE_M {
            vertices.pop();
        }
    }
    match validate_polygon(&vertices) {
        Ok(()) => Some(vertices),
        Err(e) => {
            let path = match e {
                PolygonError::RepeatedVertex { index, .. } | PolygonError::NotFinite { index } => {
                    format!("{PATH}[{index}]")
                }
                _ => PATH.to_string(),
            };
            errs.push(path, e.to_string());
            None
        }
    }
}

fn scan(f: &ScanFile, presets: &VehiclePresets) -> Result<ScanMission, Errors> {
    let mut errs = Errors::default();
    check_name(&f.name, "name", &mut errs);
    let origin = origin(f.origin.as_ref(), &mut errs);
    let home = matches!(origin, Origin::Home);
    if f.scene.trim().is_empty() {
        errs.push(
            "scene",
            "must name the scene data uploaded before (a non-empty id)",
        );
    } else {
        check_name(&f.scene, "scene", &mut errs);
    }
    let scan_region = region(&f.scan_region, "scan_region", home, &mut errs);
    let flight_region = region(&f.flight_region, "flight_region", home, &mut errs);
    // No containment check between the two regions: `scan_region` is what to cover,
    // `flight_region` where to fly, and the scan region may reach past the flight region
    // (the ground below the floor, a tower above the ceiling; mission format).
    positive(f.grid_spacing_m, "grid_spacing_m", "m", &mut errs);
    let budget = match (f.budget.distance_m, f.budget.time_s) {
        (Some(d), None) => {
            positive(d, "budget.distance_m", "m", &mut errs).then_some(Budget::DistanceM(d))
        }
        (None, Some(t)) => positive(t, "budget.time_s", "s", &mut errs).then_some(Budget::TimeS(t)),
        (Some(_), Some(_)) => {
            errs.push(
                "budget",
                "give exactly one of distance_m or time_s, not both",
            );
            None
        }
        (None, None) => {
            errs.push("budget", "give exactly one of distance_m (m) or time_s (s)");
            None
        }
    };
    positive(f.speed_mps, "speed_mps", "m/s", &mut errs);
    positive(f.image_interval_m, "image_interval_m", "m", &mut errs);
    if !f.safety_margin_m.is_finite() || f.safety_margin_m < 0.0 {
        errs.push(
            "safety_margin_m",
            format!("must be a finite number >= 0 m, got {}", f.safety_margin_m),
        );
    }
    let root = position(&f.root, "root", &origin, &mut errs);
    if let (Some(r), Some(fl)) = (&root, &flight_region)
        && !fl.contains(r)
    {
        errs.push(
            "root",
            format!(
                "must lie inside flight_region {:?}..{:?}, got {:?}",
                fl.min.as_slice(),
                fl.max.as_slice(),
                r.as_slice()
            ),
        );
    }
    let vehicle = vehicle(f.vehicle.as_ref(), presets, &mut errs);
    if let Some(v) = &vehicle
        && f.speed_mps.is_finite()
        && f.speed_mps > v.speed_max_horizontal_mps
    {
        errs.push(
            "speed_mps",
            format!(
                "{} m/s exceeds the vehicle's horizontal speed limit of {} m/s",
                f.speed_mps, v.speed_max_horizontal_mps
            ),
        );
    }
    let airspace = airspace(f.airspace.as_ref(), &origin, &mut errs);
    match (scan_region, flight_region, budget, root, vehicle, airspace) {
        (
            Some(scan_region),
            Some(flight_region),
            Some(budget),
            Some(root),
            Some(vehicle),
            Some(airspace),
        ) if errs.is_empty() => Ok(ScanMission {
            name: f.name.clone(),
            origin: origin.geodetic(),
            scene: f.scene.clone(),
            scan_region,
            flight_region,
            grid_spacing_m: f.grid_spacing_m,
            budget,
            speed_mps: f.speed_mps,
            image_interval_m: f.image_interval_m,
            root,
            safety_margin_m: f.safety_margin_m,
            vehicle,
            airspace,
        }),
        _ => Err(errs),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{RetimeMode, parse_mission, parse_mission_all_errors};
    use serde_json::json;

    fn presets() -> VehiclePresets {
        VehiclePresets::builtin()
    }

    /// The shot example of the spec.
    fn shot_doc() -> Value {
        json!({
            "format": "flightd/mission@1",
            "kind": "shot",
            "name": "tower-flyover",
            "origin": {"lat": 37.427475, "lon": -122.170251, "alt_amsl": 32.0},
            "keyframes": [
                {"t": 0.0,  "look_from": [0, -60, 20],  "look_at": [0, 0, 40]},
                {"t": 12.0, "look_from": [40, -20, 35], "look_at": [0, 0, 45]},
                {"t": 25.0, "look_from": [0, 30, 60],   "look_at": [0, 0, 30]}
            ],
            "easing": {
                "look_from": [{"t": 3.0, "progress": 0.05}],
                "look_at":   []
            },
            "retime": "auto",
            "vehicle": "iris-plus"
        })
    }

    /// The scan example of the spec.
    fn scan_doc() -> Value {
        json!({
            "format": "flightd/mission@1",
            "kind": "scan",
            "name": "barn",
            "origin": {"lat": 37.0, "lon": -122.0, "alt_amsl": 10.0},
            "scene": "barn-coarse",
            "scan_region":   {"min": [-17, -12, 0], "max": [17, 12, 28]},
            "flight_region": {"min": [-22, -14.5, 0], "max": [22, 14.5, 58]},
            "grid_spacing_m": 4.0,
            "budget": {"distance_m": 960},
            "speed_mps": 2.0,
            "image_interval_m": 3.5,
            "root": [-22, -14.5, 58],
            "safety_margin_m": 4.0
        })
    }

    fn parse(v: &Value) -> Result<Mission, MissionError> {
        parse_mission(&v.to_string(), &presets())
    }

    fn shot(v: &Value) -> ShotMission {
        match parse(v).unwrap() {
            Mission::Shot(s) => s,
            Mission::Scan(_) => panic!("expected a shot"),
        }
    }

    /// Asserts the first error is at `path` and its reason mentions every word of `words`.
    #[track_caller]
    fn fails_at(v: &Value, path: &str, words: &[&str]) {
        let e = parse(v).expect_err("the mission should be rejected");
        assert_eq!(e.path, path, "{e}");
        for w in words {
            assert!(e.reason.contains(w), "reason of {e} should mention {w:?}");
        }
        assert_eq!(e.to_string(), format!("{}: {}", e.path, e.reason));
    }

    #[track_caller]
    fn text_fails_at(text: &str, path: &str, word: &str) {
        let e = parse_mission(text, &presets()).expect_err("the mission should be rejected");
        assert_eq!(e.path, path, "{e}");
        assert!(
            e.reason.contains(word),
            "reason of {e} should mention {word:?}"
        );
    }

    #[test]
    fn the_spec_shot_example_resolves() {
        let s = shot(&shot_doc());
        assert_eq!(s.name, "tower-flyover");
        assert_eq!(s.origin, Some(Geodetic::new(37.427475, -122.170251, 32.0)));
        assert_eq!(s.keyframes.len(), 3);
        assert_eq!(s.keyframes[1].look_from, Vector3::new(40.0, -20.0, 35.0));
        assert_eq!(s.keyframes[2].look_at, Vector3::new(0.0, 0.0, 30.0));
        assert_eq!(
            s.easing_look_from,
            vec![EasingPoint {
                t: 3.0,
                progress: 0.05
            }]
        );
        assert!(s.easing_look_at.is_empty());
        assert_eq!(s.retime, RetimeMode::Auto);
        assert_eq!(s.vehicle, Vehicle::iris_plus());
        assert_eq!(s.camera_hfov_rad, None);
        assert_eq!(s.source, MissionSource::Flightd);
        assert_eq!(s.duration_s(), 25.0);
    }

    #[test]
    fn defaults_without_optional_fields() {
        let mut v = shot_doc();
        for k in ["origin", "easing", "retime", "vehicle"] {
            v.as_object_mut().unwrap().remove(k);
        }
        let s = shot(&v);
        assert_eq!(s.origin, None);
        assert_eq!(s.retime, RetimeMode::Auto);
        assert_eq!(s.vehicle, Vehicle::iris_plus());
        assert!(s.easing_look_from.is_empty() && s.easing_look_at.is_empty());
        for (mode, want) in [("off", RetimeMode::Off), ("stretch", RetimeMode::Stretch)] {
            v["retime"] = json!(mode);
            assert_eq!(shot(&v).retime, want);
        }
    }

    #[test]
    fn geodetic_positions_are_relative_to_the_origin_altitude() {
        let mut v = shot_doc();
        // 0.001° north of the origin at 20 m above it: ≈ 111 m north, 20 m up.
        v["keyframes"][1]["look_from"] = json!({"lat": 37.428475, "lon": -122.170251, "alt": 20.0});
        let s = shot(&v);
        let p = s.keyframes[1].look_from;
        assert!(p.x.abs() < 1e-6 && (p.y - 110.99).abs() < 0.05, "{p}");
        // The Earth curves away by ~1 mm over 111 m.
        assert!((p.z - 20.0).abs() < 0.01, "{p}");
        let frame = LocalFrame::new(s.origin.unwrap()).unwrap();
        let back = frame.to_geodetic(&p);
        assert!(
            (back.alt_m - 52.0).abs() < 1e-6 && (back.lat_deg - 37.428475).abs() < 1e-10,
            "{back:?}"
        );
    }

    #[test]
    fn format_must_be_flightd_mission_1() {
        let mut v = shot_doc();
        v["format"] = json!("flightd/mission@2");
        fails_at(&v, "format", &["flightd/mission@1"]);
        v.as_object_mut().unwrap().remove("format");
        fails_at(&v, "format", &["missing"]);
        text_fails_at("[1, 2]", "(document)", "JSON object");
    }

    #[test]
    fn kind_must_be_shot_or_scan() {
        let mut v = shot_doc();
        v["kind"] = json!("orbit");
        fails_at(&v, "kind", &["\"shot\" or \"scan\"", "orbit"]);
        v.as_object_mut().unwrap().remove("kind");
        fails_at(&v, "kind", &["missing"]);
    }

    #[test]
    fn name_must_not_be_empty() {
        let mut v = shot_doc();
        v["name"] = json!(" ");
        fails_at(&v, "name", &["empty"]);
    }

    #[test]
    fn names_and_scene_ids_are_bounded_in_length() {
        let mut v = shot_doc();
        v["name"] = json!("é".repeat(MAX_NAME_CHARS));
        assert_eq!(shot(&v).name.chars().count(), MAX_NAME_CHARS);
        v["name"] = json!("é".repeat(MAX_NAME_CHARS + 1));
        fails_at(&v, "name", &["257 characters", "256"]);
        v["name"] = json!("x".repeat(100_000));
        fails_at(&v, "name", &["100000 characters"]);
        let mut v = scan_doc();
        v["name"] = json!("x".repeat(100_000));
        fails_at(&v, "name", &["100000 characters"]);
        let mut v = scan_doc();
        v["scene"] = json!("s".repeat(MAX_NAME_CHARS + 1));
        fails_at(&v, "scene", &["257 characters"]);
    }

    /// A straight shot of `n` keyframes 1 s apart.
    fn shot_of(n: usize) -> Value {
        let keyframes: Vec<Value> = (0..n)
            .map(|i| json!({"t": i as f64, "look_from": [i as f64, 0, 20], "look_at": [i as f64, 30, 0]}))
            .collect();
        json!({"format": "flightd/mission@1", "kind": "shot", "name": "many", "keyframes": keyframes})
    }

    #[test]
    fn keyframe_counts_are_bounded() {
        assert_eq!(shot(&shot_of(MAX_KEYFRAMES)).keyframes.len(), MAX_KEYFRAMES);
        fails_at(
            &shot_of(MAX_KEYFRAMES + 1),
            "keyframes",
            &["at most 1000", "1001"],
        );
        // Refused before the keyframes are read: one error, not one per keyframe.
        let errs = parse_mission_all_errors(&shot_of(10_000).to_string(), &presets()).unwrap_err();
        assert_eq!(errs.len(), 1, "{errs:?}");
        // The shared time rule bounds the count too (the Horus import's path).
        let times: Vec<f64> = (0..=MAX_KEYFRAMES).map(|i| i as f64).collect();
        let mut errs = Errors::default();
        assert!(!check_times(
            &times,
            |i| format!("keyframeTimes[{i}]"),
            &mut errs
        ));
        assert_eq!(errs.0[0].path, "keyframeTimes[1000]");
        let mut errs = Errors::default();
        assert!(check_times(
            &times[..MAX_KEYFRAMES],
            |i| format!("keyframeTimes[{i}]"),
            &mut errs
        ));
    }

    #[test]
    fn shot_durations_are_bounded() {
        let mut v = shot_doc();
        v["keyframes"][2]["t"] = json!(MAX_SHOT_DURATION_S);
        assert_eq!(shot(&v).duration_s(), MAX_SHOT_DURATION_S);
        v["keyframes"][2]["t"] = json!(MAX_SHOT_DURATION_S + 0.001);
        fails_at(&v, "keyframes[2].t", &["1800 s", "split"]);
        let mut v = shot_doc();
        v["keyframes"][1]["t"] = json!(1e7);
        v["keyframes"][2]["t"] = json!(2e7);
        fails_at(&v, "keyframes[1].t", &["10000000 s", "1800 s"]);
    }

    #[test]
    fn easing_point_counts_are_bounded() {
        let points = |n: usize| -> Vec<Value> {
            (0..n)
                .map(|i| {
                    let f = (i + 1) as f64 / (n + 2) as f64;
                    json!({"t": 25.0 * f + 1e-4, "progress": f})
                })
                .collect()
        };
        let mut v = shot_doc();
        v["easing"]["look_from"] = json!([]);
        v["easing"]["look_at"] = json!(points(MAX_EASING_POINTS));
        assert_eq!(shot(&v).easing_look_at.len(), MAX_EASING_POINTS);
        v["easing"]["look_at"] = json!(points(MAX_EASING_POINTS + 1));
        fails_at(
            &v,
            "easing.look_at[1000]",
            &["at most 1000 easing points", "1001"],
        );
    }

    #[test]
    fn unknown_fields_are_errors_with_their_path() {
        let mut v = shot_doc();
        v["keyframes"][2]["look_att"] = json!([0, 0, 0]);
        let e = parse(&v).unwrap_err();
        assert!(e.path.starts_with("keyframes[2]"), "{e}");
        assert!(e.reason.contains("unknown field `look_att`"), "{e}");
        let mut v = shot_doc();
        v["retimes"] = json!("auto");
        let e = parse(&v).unwrap_err();
        assert!(e.reason.contains("unknown field `retimes`"), "{e}");
        let mut v = shot_doc();
        v["vehicle"] = json!({"preset": "iris-plus", "mass": 2.0});
        let e = parse(&v).unwrap_err();
        assert!(
            e.path.starts_with("vehicle") && e.reason.contains("unknown field `mass`"),
            "{e}"
        );
        let mut v = shot_doc();
        v["keyframes"][0]["look_from"] = json!({"lat": 37.0, "lon": -122.0, "altitude": 3.0});
        let e = parse(&v).unwrap_err();
        assert!(
            e.path.starts_with("keyframes[0].look_from") && e.reason.contains("altitude"),
            "{e}"
        );
    }

    #[test]
    fn wrong_types_are_errors_with_their_path() {
        let mut v = shot_doc();
        v["keyframes"][1]["t"] = json!("12");
        fails_at(&v, "keyframes[1].t", &["invalid type"]);
        let mut v = shot_doc();
        v["keyframes"][1]["look_at"] = json!([0, 0]);
        fails_at(&v, "keyframes[1].look_at", &["position"]);
        let mut v = shot_doc();
        v["keyframes"][1]["look_at"] = json!([0, 0, 1, 2]);
        fails_at(&v, "keyframes[1].look_at", &["4"]);
        let mut v = shot_doc();
        v["keyframes"][1]["look_at"] = json!([0, "x", 1]);
        fails_at(&v, "keyframes[1].look_at[1]", &["invalid type"]);
        let mut v = shot_doc();
        v["retime"] = json!("fast");
        fails_at(&v, "retime", &["unknown variant `fast`"]);
        let mut v = shot_doc();
        v["vehicle"] = json!(3);
        fails_at(&v, "vehicle", &["preset name"]);
        let mut v = shot_doc();
        v.as_object_mut().unwrap().remove("keyframes");
        let e = parse(&v).unwrap_err();
        assert!(e.reason.contains("missing field `keyframes`"), "{e}");
    }

    #[test]
    fn syntax_errors_have_a_path_and_a_position() {
        text_fails_at(
            r#"{"format": "flightd/mission@1", "kind": "shot", "keyframes": [{"t": 0,}]}"#,
            "keyframes[0]",
            "line 1",
        );
        text_fails_at("", "(document)", "EOF");
    }

    /// JSON has no NaN or infinity; a number too large for f64 is refused where it stands.
    #[test]
    fn numbers_out_of_range_are_refused_with_their_path() {
        let text = shot_doc().to_string().replace("\"t\":12.0", "\"t\":1e999");
        assert!(text.contains("1e999"));
        text_fails_at(&text, "keyframes[1].t", "number out of range");
        let text = shot_doc()
            .to_string()
            .replace("\"alt_amsl\":32.0", "\"alt_amsl\":-1e999");
        text_fails_at(&text, "origin.alt_amsl", "number out of range");
        let text = shot_doc()
            .to_string()
            .replace("[40,-20,35]", "[40,-20,1e400]");
        text_fails_at(&text, "keyframes[1].look_from[2]", "number out of range");
    }

    /// Values that cannot come from JSON text are still checked (the validator does not rely
    /// on the parser for finiteness).
    #[test]
    fn non_finite_values_are_refused_by_the_validator() {
        let mut errs = Errors::default();
        assert!(!check_times(
            &[0.0, f64::NAN, 2.0],
            |i| format!("keyframes[{i}].t"),
            &mut errs
        ));
        assert_eq!(errs.0[0].path, "keyframes[1].t");
        let mut errs = Errors::default();
        let r = position(
            &PositionWire::Local([0.0, f64::INFINITY, 0.0]),
            "root",
            &Origin::Home,
            &mut errs,
        );
        assert!(r.is_none());
        assert_eq!(errs.0[0].path, "root[1]");
        let mut errs = Errors::default();
        check_easing(
            &[EasingPoint {
                t: 1.0,
                progress: f64::NAN,
            }],
            &[0.0, 2.0],
            |i| format!("e[{i}]"),
            &mut errs,
        );
        assert_eq!(errs.0[0].path, "e[0].progress");
    }

    #[test]
    fn a_shot_needs_two_keyframes() {
        let mut v = shot_doc();
        v["keyframes"].as_array_mut().unwrap().truncate(1);
        v.as_object_mut().unwrap().remove("easing");
        fails_at(&v, "keyframes", &["at least 2", "got 1"]);
    }

    #[test]
    fn keyframe_times_start_at_zero_and_increase() {
        let mut v = shot_doc();
        v["keyframes"][0]["t"] = json!(1.0);
        fails_at(&v, "keyframes[0].t", &["t = 0"]);
        let mut v = shot_doc();
        v["keyframes"][2]["t"] = json!(12.0);
        fails_at(&v, "keyframes[2].t", &["greater than", "12"]);
        let mut v = shot_doc();
        v["keyframes"][1]["t"] = json!(-1.0);
        fails_at(&v, "keyframes[1].t", &["greater than"]);
    }

    #[test]
    fn look_from_and_look_at_must_differ_by_half_a_metre() {
        let mut v = shot_doc();
        v["keyframes"][1]["look_at"] = json!([40, -20, 35.4]);
        fails_at(&v, "keyframes[1].look_at", &["0.400 m", "0.5 m"]);
        v["keyframes"][1]["look_at"] = json!([40, -20, 35.5]);
        shot(&v);
    }

    #[test]
    fn easing_progress_is_a_fraction() {
        for bad in [-0.1, 1.5] {
            let mut v = shot_doc();
            v["easing"]["look_from"][0]["progress"] = json!(bad);
            fails_at(&v, "easing.look_from[0].progress", &["[0, 1]"]);
        }
    }

    #[test]
    fn easing_progress_increases_with_t() {
        let mut v = shot_doc();
        v["easing"]["look_at"] = json!([{"t": 3.0, "progress": 0.2}, {"t": 5.0, "progress": 0.2}]);
        fails_at(&v, "easing.look_at[1].progress", &["increase"]);
        v["easing"]["look_at"] = json!([{"t": 5.0, "progress": 0.2}, {"t": 3.0, "progress": 0.3}]);
        fails_at(&v, "easing.look_at[1].t", &["increasing t"]);
    }

    #[test]
    fn easing_times_are_strictly_inside_the_shot() {
        for bad in [0.0, -2.0, 25.0, 30.0] {
            let mut v = shot_doc();
            v["easing"]["look_from"][0]["t"] = json!(bad);
            fails_at(&v, "easing.look_from[0].t", &["0 < t < 25"]);
        }
        let mut v = shot_doc();
        v["easing"]["look_from"][0]["t"] = json!(12.0);
        fails_at(&v, "easing.look_from[0].t", &["keyframe 1"]);
    }

    #[test]
    fn positions_must_be_within_ten_kilometres() {
        let mut v = shot_doc();
        v["keyframes"][2]["look_at"] = json!([8000, 7000, 0]);
        fails_at(&v, "keyframes[2].look_at", &["10.63 km", "within 10 km"]);
        let mut v = shot_doc();
        v["keyframes"][1]["look_from"] = json!({"lat": 37.6, "lon": -122.170251, "alt": 50});
        fails_at(&v, "keyframes[1].look_from", &["19.1", "origin"]);
        let mut v = shot_doc();
        v.as_object_mut().unwrap().remove("origin");
        v["keyframes"][0]["look_from"] = json!([0, -10001, 0]);
        fails_at(&v, "keyframes[0].look_from", &["home position"]);
    }

    #[test]
    fn geodetic_positions_need_an_origin() {
        let mut v = shot_doc();
        v.as_object_mut().unwrap().remove("origin");
        v["keyframes"][1]["look_at"] = json!({"lat": 37.4275, "lon": -122.1702, "alt": 10});
        fails_at(&v, "keyframes[1].look_at", &["origin"]);
    }

    #[test]
    fn latitudes_and_longitudes_are_in_range() {
        let mut v = shot_doc();
        v["origin"]["lat"] = json!(90.5);
        fails_at(&v, "origin.lat", &["[-90, 90]"]);
        let mut v = shot_doc();
        v["origin"]["lon"] = json!(-181);
        fails_at(&v, "origin.lon", &["[-180, 180]"]);
        let mut v = shot_doc();
        v["keyframes"][0]["look_at"] = json!({"lat": -91, "lon": 0, "alt": 0});
        fails_at(&v, "keyframes[0].look_at.lat", &["[-90, 90]"]);
        let mut v = shot_doc();
        v["keyframes"][0]["look_at"] = json!({"lat": 37.4275, "lon": 200, "alt": 0});
        fails_at(&v, "keyframes[0].look_at.lon", &["[-180, 180]"]);
    }

    #[test]
    fn unknown_vehicle_presets_list_the_known_ones() {
        let mut v = shot_doc();
        v["vehicle"] = json!("solo");
        fails_at(&v, "vehicle", &["\"solo\"", "known presets: iris-plus"]);
        v["vehicle"] = json!({"preset": "solo", "mass_kg": 1.0});
        fails_at(&v, "vehicle.preset", &["\"solo\"", "iris-plus"]);
        let mut p = presets();
        let mut solo = Vehicle::iris_plus();
        solo.name = "solo".into();
        solo.mass_kg = 1.5;
        p.insert("solo", solo.clone());
        v["vehicle"] = json!("solo");
        match parse_mission(&v.to_string(), &p).unwrap() {
            Mission::Shot(s) => assert_eq!(s.vehicle, solo),
            Mission::Scan(_) => unreachable!(),
        }
    }

    #[test]
    fn vehicle_overrides_are_applied_in_si_units() {
        let mut v = shot_doc();
        v["vehicle"] = json!({
            "mass_kg": 1.5, "inertia_kgm2": [0.02, 0.03, 0.04], "arm_m": 0.3,
            "alpha_rad": 0.7, "beta_rad": 0.9, "yaw_torque_per_thrust_m": 0.02,
            "thrust_min_n": 0.5, "thrust_max_n": 8.0, "speed_max_horizontal_mps": 8.0,
            "climb_max_mps": 3.0, "descent_max_mps": 1.5, "tilt_max_deg": 25.0,
            "gimbal_pitch_deg": [-80.0, 10.0]
        });
        let veh = shot(&v).vehicle;
        assert_eq!(veh.name, "iris-plus");
        assert_eq!(veh.mass_kg, 1.5);
        assert_eq!(veh.inertia_kgm2, [0.02, 0.03, 0.04]);
        assert_eq!((veh.arm_m, veh.alpha_rad, veh.beta_rad), (0.3, 0.7, 0.9));
        assert_eq!(
            (
                veh.yaw_torque_per_thrust_m,
                veh.thrust_min_n,
                veh.thrust_max_n
            ),
            (0.02, 0.5, 8.0)
        );
        assert_eq!(
            (
                veh.speed_max_horizontal_mps,
                veh.climb_max_mps,
                veh.descent_max_mps
            ),
            (8.0, 3.0, 1.5)
        );
        assert!((veh.tilt_max_rad - 25f64.to_radians()).abs() < 1e-15);
        assert!((veh.gimbal_pitch_rad[0] + 80f64.to_radians()).abs() < 1e-15);
        assert!((veh.gimbal_pitch_rad[1] - 10f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn bad_vehicle_overrides_name_the_field() {
        let cases = [
            (json!({"mass_kg": -1.0}), "vehicle.mass_kg", "> 0"),
            (
                json!({"thrust_max_n": 2.0}),
                "vehicle.thrust_max_n",
                "cannot lift",
            ),
            (
                json!({"thrust_min_n": 9.0}),
                "vehicle.thrust_min_n",
                "thrust_max_n",
            ),
            (
                json!({"inertia_kgm2": [0.02, 0.0, 0.04]}),
                "vehicle.inertia_kgm2[1]",
                "> 0",
            ),
            (
                json!({"tilt_max_deg": 95.0}),
                "vehicle.tilt_max_deg",
                "(0, 90) degrees",
            ),
            (
                json!({"gimbal_pitch_deg": [0.0, -90.0]}),
                "vehicle.gimbal_pitch_deg",
                "min < max",
            ),
            (
                json!({"gimbal_pitch_deg": [-200.0, 0.0]}),
                "vehicle.gimbal_pitch_deg[0]",
                "[-180, 180]",
            ),
            (
                json!({"climb_max_mps": 0.0}),
                "vehicle.climb_max_mps",
                "> 0",
            ),
        ];
        for (veh, path, word) in cases {
            let mut v = shot_doc();
            v["vehicle"] = veh;
            fails_at(&v, path, &[word]);
        }
    }

    #[test]
    fn all_errors_are_collected_in_document_order() {
        let mut v = shot_doc();
        v["origin"]["lat"] = json!(100);
        v["keyframes"][2]["t"] = json!(5.0);
        v["easing"]["look_from"][0]["progress"] = json!(2.0);
        v["vehicle"] = json!({"mass_kg": 0.0});
        let errs = parse_mission_all_errors(&v.to_string(), &presets()).unwrap_err();
        let paths: Vec<&str> = errs.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(
            paths,
            ["origin.lat", "keyframes[2].t", "vehicle.mass_kg"],
            "{errs:?}"
        );
        assert_eq!(parse(&v).unwrap_err().path, "origin.lat");
    }

    /// `[lat, lon]` of the ENU point (x, y) about the spec shot's origin.
    fn lat_lon(x: f64, y: f64) -> [f64; 2] {
        let f = LocalFrame::new(Geodetic::new(37.427475, -122.170251, 32.0)).unwrap();
        let g = f.to_geodetic(&Vector3::new(x, y, 0.0));
        [g.lat_deg, g.lon_deg]
    }

    #[test]
    fn airspace_defaults_to_a_two_metre_floor_without_a_fence() {
        let s = shot(&shot_doc());
        assert_eq!(
            s.airspace,
            Airspace {
                floor_m: 2.0,
                fence: None
            }
        );
        let mut v = shot_doc();
        v["airspace"] = json!({});
        assert_eq!(shot(&v).airspace, Airspace::default());
    }

    #[test]
    fn airspace_cylinders_and_polygons_resolve() {
        let mut v = shot_doc();
        v["airspace"] = json!({"floor_m": 5.0, "fence": {"radius_m": 300, "ceiling_m": 120}});
        assert_eq!(
            shot(&v).airspace,
            Airspace {
                floor_m: 5.0,
                fence: Some(Fence::Cylinder {
                    radius_m: 300.0,
                    ceiling_m: 120.0
                })
            }
        );
        // A 200 m square about the origin, given in degrees: back in ENU to a millimetre.
        let square = [
            (-100.0, -100.0),
            (100.0, -100.0),
            (100.0, 100.0),
            (-100.0, 100.0),
        ];
        let ring: Vec<[f64; 2]> = square.iter().map(|&(x, y)| lat_lon(x, y)).collect();
        for closed in [false, true] {
            let mut ring = ring.clone();
            if closed {
                // GeoJSON style: the first vertex repeated at the end is dropped.
                ring.push(ring[0]);
            }
            v["airspace"] = json!({"fence": {"polygon": ring, "ceiling_m": 60}});
            let a = shot(&v).airspace;
            assert_eq!(a.floor_m, 2.0);
            let Some(Fence::Polygon {
                vertices_enu,
                ceiling_m,
            }) = a.fence
            else {
                panic!("{a:?}")
            };
            assert_eq!(ceiling_m, 60.0);
            assert_eq!(vertices_enu.len(), 4, "closed: {closed}");
            for (p, &(x, y)) in vertices_enu.iter().zip(&square) {
                assert!((p[0] - x).abs() < 1e-3 && (p[1] - y).abs() < 1e-3, "{p:?}");
            }
        }
        // Scans take an airspace too.
        let mut v = scan_doc();
        v["airspace"] = json!({"floor_m": 0.5});
        let Mission::Scan(m) = parse(&v).unwrap() else {
            panic!("a scan")
        };
        assert_eq!(m.airspace.floor_m, 0.5);
        let Mission::Scan(m) = parse(&scan_doc()).unwrap() else {
            panic!("a scan")
        };
        assert_eq!(m.airspace, Airspace::default());
    }

    #[test]
    fn airspace_errors_name_their_path() {
        let square: Vec<[f64; 2]> = [
            (-100.0, -100.0),
            (100.0, -100.0),
            (100.0, 100.0),
            (-100.0, 100.0),
        ]
        .iter()
        .map(|&(x, y)| lat_lon(x, y))
        .collect();
        let with = |ring: Vec<[f64; 2]>| json!({"fence": {"polygon": ring, "ceiling_m": 60}});
        let mut far = square.clone();
        far[2] = lat_lon(12_000.0, 100.0);
        let mut bad_lat = square.clone();
        bad_lat[1][0] = 95.0;
        let mut bad_lon = square.clone();
        bad_lon[3][1] = -181.0;
        let mut bow_tie = square.clone();
        bow_tie.swap(1, 2);
        let mut repeated = square.clone();
        repeated.insert(2, square[1]);
        let tiny: Vec<[f64; 2]> = [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5)]
            .iter()
            .map(|&(x, y)| lat_lon(x, y))
            .collect();
        let many: Vec<[f64; 2]> = (0..1002)
            .map(|i| {
                let a = i as f64 / 1002.0 * std::f64::consts::TAU;
                lat_lon(200.0 * a.cos(), 200.0 * a.sin())
            })
            .collect();
        let cases: Vec<(Value, &str, Vec<&str>)> = vec![
            (
                json!({"floor": 2}),
                "airspace",
                vec!["unknown field `floor`"],
            ),
            (
                json!({"floor_m": 2e4}),
                "airspace.floor_m",
                vec!["finite height", "10000"],
            ),
            (
                json!({"fence": {"ceiling_m": 120}}),
                "airspace.fence",
                vec!["exactly one of radius_m", "polygon"],
            ),
            (
                json!({"fence": {"radius_m": 300, "polygon": square, "ceiling_m": 120}}),
                "airspace.fence",
                vec!["exactly one"],
            ),
            (
                json!({"fence": {"radius_m": 0, "ceiling_m": 120}}),
                "airspace.fence.radius_m",
                vec!["> 0 m"],
            ),
            (
                json!({"fence": {"radius_m": 300}}),
                "airspace.fence",
                vec!["missing field `ceiling_m`"],
            ),
            (
                json!({"fence": {"radius_m": 300, "ceiling_m": 120, "floor_m": 3}}),
                "airspace.fence.floor_m",
                vec!["unknown field `floor_m`"],
            ),
            (
                json!({"floor_m": 10, "fence": {"radius_m": 300, "ceiling_m": 10}}),
                "airspace.fence.ceiling_m",
                vec!["above the floor", "10 m"],
            ),
            (
                with(square[..2].to_vec()),
                "airspace.fence.polygon",
                vec!["at least 3 vertices, got 2"],
            ),
            (
                with(many),
                "airspace.fence.polygon",
                vec!["at most 1000 vertices, got 1002"],
            ),
            (
                with(bad_lat),
                "airspace.fence.polygon[1][0]",
                vec!["latitude"],
            ),
            (
                with(bad_lon),
                "airspace.fence.polygon[3][1]",
                vec!["longitude"],
            ),
            (
                with(far),
                "airspace.fence.polygon[2]",
                vec!["km from the origin"],
            ),
            (
                with(bow_tie),
                "airspace.fence.polygon",
                vec!["must be simple", "edges 0–1 and 2–3"],
            ),
            (
                with(repeated),
                "airspace.fence.polygon[2]",
                vec!["consecutive vertices must differ"],
            ),
            (with(tiny), "airspace.fence.polygon", vec!["encloses"]),
            (
                json!({"fence": {"polygon": [[37.4, -122.1, 3.0], [37.5, -122.1], [37.5, -122.2]], "ceiling_m": 60}}),
                "airspace.fence.polygon[0]",
                vec!["invalid length 3"],
            ),
        ];
        for (airspace, path, words) in cases {
            let mut v = shot_doc();
            v["airspace"] = airspace.clone();
            let e = parse(&v).expect_err("the airspace should be refused");
            assert!(
                e.path == path || (path == "airspace" && e.path.starts_with(path)),
                "{airspace}: {e}"
            );
            for w in words {
                assert!(e.reason.contains(w), "{airspace}: {e} should mention {w:?}");
            }
        }
        // A polygon needs the origin its vertices are converted about.
        let mut v = shot_doc();
        v.as_object_mut().unwrap().remove("origin");
        v["airspace"] = with(square);
        fails_at(&v, "airspace.fence.polygon", &["origin", "radius_m"]);
        // Every airspace error is collected with the rest.
        let mut v = shot_doc();
        v["name"] = json!("");
        v["airspace"] = json!({"floor_m": 50, "fence": {"radius_m": -1, "ceiling_m": 20}});
        let errs = parse_mission_all_errors(&v.to_string(), &presets()).unwrap_err();
        let paths: Vec<&str> = errs.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "name",
                "airspace.fence.radius_m",
                "airspace.fence.ceiling_m"
            ]
        );
    }

    #[test]
    fn the_spec_scan_example_resolves() {
        let Mission::Scan(s) = parse(&scan_doc()).unwrap() else {
            panic!("expected a scan")
        };
        assert_eq!(s.name, "barn");
        assert_eq!(s.scene, "barn-coarse");
        assert_eq!(s.origin, Some(Geodetic::new(37.0, -122.0, 10.0)));
        assert_eq!(
            s.scan_region,
            Aabb::new(
                Vector3::new(-17.0, -12.0, 0.0),
                Vector3::new(17.0, 12.0, 28.0)
            )
        );
        assert_eq!(s.flight_region.max, Vector3::new(22.0, 14.5, 58.0));
        assert_eq!(s.grid_spacing_m, 4.0);
        assert_eq!(s.budget, Budget::DistanceM(960.0));
        assert_eq!(
            (s.speed_mps, s.image_interval_m, s.safety_margin_m),
            (2.0, 3.5, 4.0)
        );
        assert_eq!(s.root, Vector3::new(-22.0, -14.5, 58.0));
        assert_eq!(s.vehicle, Vehicle::iris_plus());
        let mut v = scan_doc();
        v["budget"] = json!({"time_s": 300});
        let Mission::Scan(s) = parse(&v).unwrap() else {
            panic!("expected a scan")
        };
        assert_eq!(s.budget, Budget::TimeS(300.0));
        assert_eq!(s.budget.distance_m(s.speed_mps), 600.0);
    }

    #[test]
    fn scan_regions_need_min_below_max() {
        let mut v = scan_doc();
        v["scan_region"]["max"] = json!([17, -12, 28]);
        fails_at(
            &v,
            "scan_region.max[1]",
            &["greater than scan_region.min[1]"],
        );
        let mut v = scan_doc();
        v["flight_region"]["min"] = json!([-22, -14.5, 60]);
        fails_at(&v, "flight_region.max[2]", &["greater than"]);
    }

    #[test]
    fn scan_region_may_reach_past_flight_region() {
        // The ground plane 1 m below the flight floor and a tower above the ceiling.
        let mut v = scan_doc();
        v["scan_region"]["min"] = json!([-17, -12, -1]);
        v["scan_region"]["max"] = json!([17, 12, 60]);
        let Mission::Scan(s) = parse(&v).unwrap() else {
            panic!("expected a scan")
        };
        assert_eq!(s.scan_region.min.z, -1.0);
        assert_eq!(s.scan_region.max.z, 60.0);
        assert_eq!(s.flight_region.max.z, 58.0);
    }

    #[test]
    fn scan_grid_spacing_is_positive() {
        let mut v = scan_doc();
        v["grid_spacing_m"] = json!(0);
        fails_at(&v, "grid_spacing_m", &["> 0"]);
    }

    #[test]
    fn scan_budget_is_exactly_one_positive_value() {
        let mut v = scan_doc();
        v["budget"] = json!({"distance_m": 10, "time_s": 5});
        fails_at(&v, "budget", &["exactly one", "not both"]);
        v["budget"] = json!({});
        fails_at(&v, "budget", &["exactly one"]);
        v["budget"] = json!({"distance_m": -3});
        fails_at(&v, "budget.distance_m", &["> 0"]);
        v["budget"] = json!({"time_s": 0});
        fails_at(&v, "budget.time_s", &["> 0"]);
        v["budget"] = json!({"meters": 5});
        fails_at(
            &v,
            "budget.meters",
            &["unknown field `meters`", "distance_m"],
        );
    }

    #[test]
    fn scan_root_lies_inside_flight_region() {
        let mut v = scan_doc();
        v["root"] = json!([-22, -14.5, 58.1]);
        fails_at(&v, "root", &["inside flight_region"]);
        // A geodetic root resolves like any position.
        v["root"] = json!({"lat": 37.0, "lon": -122.0, "alt": 30});
        let Mission::Scan(s) = parse(&v).unwrap() else {
            panic!("expected a scan")
        };
        assert!((s.root - Vector3::new(0.0, 0.0, 30.0)).norm() < 1e-6);
    }

    #[test]
    fn scan_speed_interval_and_margin() {
        let mut v = scan_doc();
        v["speed_mps"] = json!(0);
        fails_at(&v, "speed_mps", &["> 0"]);
        v["speed_mps"] = json!(12);
        fails_at(&v, "speed_mps", &["speed limit of 10"]);
        let mut v = scan_doc();
        v["image_interval_m"] = json!(-1);
        fails_at(&v, "image_interval_m", &["> 0"]);
        let mut v = scan_doc();
        v["safety_margin_m"] = json!(-0.5);
        fails_at(&v, "safety_margin_m", &[">= 0"]);
        v["safety_margin_m"] = json!(0);
        parse(&v).unwrap();
    }

    #[test]
    fn scan_scene_and_range() {
        let mut v = scan_doc();
        v["scene"] = json!("");
        fails_at(&v, "scene", &["non-empty"]);
        let mut v = scan_doc();
        v["flight_region"]["max"] = json!([22, 14.5, 11000]);
        fails_at(&v, "flight_region.max", &["within 10 km"]);
    }

    mod laws {
        use super::*;
        use proptest::prelude::*;

        fn local_shot(times: &[f64], points: &[([f64; 3], [f64; 3])]) -> Value {
            let keyframes: Vec<Value> = times
                .iter()
                .zip(points)
                .map(|(t, (f, a))| json!({"t": t, "look_from": f, "look_at": a}))
                .collect();
            json!({"format": "flightd/mission@1", "kind": "shot", "name": "p", "keyframes": keyframes})
        }

        fn point() -> impl Strategy<Value = [f64; 3]> {
            [-1000.0f64..1000.0, -1000.0f64..1000.0, 0.0f64..300.0]
        }

        proptest! {
            /// A point written as {lat, lon, alt above the origin} resolves to the local point
            /// it was computed from (to 1 cm), anywhere within 5 km.
            #[test]
            fn geodetic_and_local_forms_agree(lat in -80.0f64..80.0, lon in -179.0f64..179.0, h in -100.0f64..3000.0,
                                              x in -3500.0f64..3500.0, y in -3500.0f64..3500.0, z in -50.0f64..400.0) {
                let frame = LocalFrame::new(Geodetic::new(lat, lon, h)).unwrap();
                let p = Vector3::new(x, y, z);
                let g = frame.to_geodetic(&p);
                let mut v = shot_doc();
                v["origin"] = json!({"lat": lat, "lon": lon, "alt_amsl": h});
                v["keyframes"][1]["look_from"] = json!({"lat": g.lat_deg, "lon": g.lon_deg, "alt": g.alt_m - h});
                let s = shot(&v);
                prop_assert!((s.keyframes[1].look_from - p).norm() < 1e-2, "{} vs {}", s.keyframes[1].look_from, p);
            }

            /// Any shot with increasing times from 0 and distinct look-from/look-at resolves to
            /// exactly its keyframes; breaking the order of one time is reported at that time.
            #[test]
            fn valid_shots_resolve_and_disorder_is_located(
                steps in prop::collection::vec(0.1f64..20.0, 1..8),
                pts in prop::collection::vec((point(), point()), 8),
                broken in any::<prop::sample::Index>(),
            ) {
                let mut times = vec![0.0];
                for s in &steps {
                    times.push(times.last().unwrap() + s);
                }
                let pts: Vec<([f64; 3], [f64; 3])> = pts
                    .into_iter()
                    .map(|(f, mut a)| {
                        if (Vector3::from(f) - Vector3::from(a)).norm() < 1.0 {
                            a[2] = f[2] + 1.0;
                        }
                        (f, a)
                    })
                    .take(times.len())
                    .collect();
                let s = shot(&local_shot(&times, &pts));
                prop_assert_eq!(s.keyframes.len(), times.len());
                for (k, (t, (f, a))) in s.keyframes.iter().zip(times.iter().zip(&pts)) {
                    prop_assert!((k.t - *t).abs() < 1e-12);
                    // serde_json's default float parser may be 1 ulp off a shortest round trip.
                    prop_assert!((k.look_from - Vector3::from(*f)).norm() < 1e-9);
                    prop_assert!((k.look_at - Vector3::from(*a)).norm() < 1e-9);
                }
                let i = 1 + broken.index(times.len() - 1);
                let mut bad = times.clone();
                bad[i] = bad[i - 1];
                let e = parse(&local_shot(&bad, &pts)).unwrap_err();
                prop_assert_eq!(e.path, format!("keyframes[{i}].t"));
            }
        }
    }
}
