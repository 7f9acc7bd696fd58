//! Exports of a plan for other tools: a KML camera tour (Google Earth), the look-from and
//! look-at paths as GeoJSON, the report's samples as CSV, and for plans that take images the
//! image poses as an OpenDroneMap geo file and a COLMAP-style `images.txt`.
//!
//! Everything is made from what the store holds: the flight path (`docs/plan-report.md`,
//! "The flight path": positions ENU about the mission's origin, m; yaw counter-clockwise
//! from east, rad; gimbal pitch, rad, negative down) and the report's samples. A path
//! without an origin (a mission without one flies about the vehicle's home) is placed on
//! the globe only with an origin the caller gives ([`parse_origin`]).
//!
//! The image poses are the camera's planned poses at the path's trigger times
//! ([`image_poses`]): where the camera will be when it is told to take each image.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use planner_core::flight_path::{FlightPath, PathPoint};
use planner_core::geo::{Geodetic, LocalFrame};
use serde::Deserialize;
use serde_json::{Value, json};
use std::fmt::Write as _;

/// Time between two camera poses of the KML tour, s.
pub const KML_STEP_S: f64 = 0.5;
/// Time between two vertices of the GeoJSON and KML lines, s.
pub const LINE_STEP_S: f64 = 0.1;

/// Why an export cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The path has no origin and none was given.
    #[error(
        "origin: the plan's positions are about the vehicle's home (its mission has no origin), known only in flight; give one: ?origin=LAT,LON,ALT_M (degrees, degrees, metres)"
    )]
    NoOrigin,
    /// The origin given cannot be used.
    #[error("origin: {0}")]
    BadOrigin(String),
    /// A report sample lacks a field or has the wrong type.
    #[error("samples[{index}]: {reason}")]
    BadSample {
        /// Index of the sample.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// The plan takes no images.
    #[error(
        "the plan takes no images (its flight path has no trigger times): image poses exist for scans only"
    )]
    NoImages,
}

/// Parses `LAT,LON,ALT_M` (degrees, degrees, metres).
pub fn parse_origin(text: &str) -> Result<Geodetic, ExportError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [lat, lon, alt] = parts[..] else {
        return Err(ExportError::BadOrigin(format!(
            "expected LAT,LON,ALT_M (three numbers separated by commas), got {:?}",
            text.chars().take(80).collect::<String>()
        )));
    };
    let num = |what: &str, s: &str| {
        s.parse::<f64>()
            .map_err(|_| ExportError::BadOrigin(format!("{what} {s:?} is not a number")))
    };
    let g = Geodetic::new(
        num("latitude", lat)?,
        num("longitude", lon)?,
        num("altitude", alt)?,
    );
    g.validate()
        .map_err(|e| ExportError::BadOrigin(e.to_string()))?;
    Ok(g)
}

/// The frame of the path's positions: its origin, else `given`.
pub fn frame_of(path: &FlightPath, given: Option<Geodetic>) -> Result<LocalFrame, ExportError> {
    let origin = path.origin.or(given).ok_or(ExportError::NoOrigin)?;
    LocalFrame::new(origin).map_err(|e| ExportError::BadOrigin(e.to_string()))
}

/// Plan times from 0 to the path's end every `step_s`, the end included.
fn times(path: &FlightPath, step_s: f64) -> Vec<f64> {
    let end = path.duration_s();
    let n = (end / step_s).ceil().max(1.0) as usize;
    (0..=n).map(|k| (k as f64 * step_s).min(end)).collect()
}

/// Compass heading of a yaw (counter-clockwise from east, rad): degrees clockwise from
/// north, in [0, 360).
pub fn heading_deg(yaw_rad: f64) -> f64 {
    (90.0 - yaw_rad.to_degrees()).rem_euclid(360.0)
}

fn escape_xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// `lon,lat,alt` of an ENU point (m) for KML.
fn kml_coord(frame: &LocalFrame, p: [f64; 3]) -> String {
    let g = frame.to_geodetic(&Vector3::from(p));
    format!("{:.8},{:.8},{:.3}", g.lon_deg, g.lat_deg, g.alt_m)
}

/// A KML 2.2 document: a `gx:Tour` of the camera (one `gx:FlyTo` every [`KML_STEP_S`] of
/// plan time, the camera's heading from the yaw and its tilt from the gimbal pitch:
/// tilt 0° looks straight down, 90° at the horizon) and the look-from and look-at paths as
/// lines. Altitudes are absolute: the origin's altitude plus the path's height (m).
pub fn kml_tour(name: &str, path: &FlightPath, frame: &LocalFrame) -> String {
    let mut k = String::new();
    let name = escape_xml(name);
    k.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    k.push_str("<kml xmlns=\"http://www.opengis.net/kml/2.2\" xmlns:gx=\"http://www.google.com/kml/ext/2.2\">\n");
    let _ = writeln!(k, "<Document>\n<name>{name}</name>");
    let _ = writeln!(
        k,
        "<description>flightd plan: {:.2} s; camera tour and paths, altitudes absolute</description>",
        path.duration_s()
    );
    k.push_str("<Style id=\"look-from\"><LineStyle><color>ff00a5ff</color><width>3</width></LineStyle></Style>\n");
    k.push_str("<Style id=\"look-at\"><LineStyle><color>ffff7f00</color><width>2</width></LineStyle></Style>\n");
    let _ = writeln!(k, "<gx:Tour>\n<name>{name}: camera</name>\n<gx:Playlist>");
    for (i, t) in times(path, KML_STEP_S).into_iter().enumerate() {
        let p = path.at(t);
        let g = frame.to_geodetic(&Vector3::from(p.position_m));
        let tilt = (90.0 + p.gimbal_pitch_rad.to_degrees()).clamp(0.0, 180.0);
        let _ = writeln!(
            k,
            "<gx:FlyTo><gx:duration>{}</gx:duration><gx:flyToMode>smooth</gx:flyToMode><Camera><longitude>{:.8}</longitude><latitude>{:.8}</latitude><altitude>{:.3}</altitude><heading>{:.2}</heading><tilt>{:.2}</tilt><roll>0</roll><altitudeMode>absolute</altitudeMode></Camera></gx:FlyTo>",
            if i == 0 { 0.0 } else { KML_STEP_S },
            g.lon_deg,
            g.lat_deg,
            g.alt_m,
            heading_deg(p.yaw_rad),
            tilt
        );
    }
    k.push_str("</gx:Playlist>\n</gx:Tour>\n");
    for (role, pick) in [
        (
            "look-from",
            (|p: &PathPoint| p.position_m) as fn(&PathPoint) -> [f64; 3],
        ),
        ("look-at", |p: &PathPoint| p.look_at_m),
    ] {
        let coords: Vec<String> = times(path, LINE_STEP_S)
            .into_iter()
            .map(|t| kml_coord(frame, pick(&path.at(t))))
            .collect();
        let _ = writeln!(
            k,
            "<Placemark><name>{role}</name><styleUrl>#{role}</styleUrl><LineString><altitudeMode>absolute</altitudeMode><coordinates>{}</coordinates></LineString></Placemark>",
            coords.join(" ")
        );
    }
    for pose in image_poses(path) {
        let _ = writeln!(
            k,
            "<Placemark><name>{}</name><Point><altitudeMode>absolute</altitudeMode><coordinates>{}</coordinates></Point></Placemark>",
            pose.name(),
            kml_coord(frame, pose.position_m)
        );
    }
    k.push_str("</Document>\n</kml>\n");
    k
}

/// `[lon, lat, alt]` of an ENU point (m), RFC 7946 order.
fn geojson_coord(frame: &LocalFrame, p: [f64; 3]) -> Value {
    let g = frame.to_geodetic(&Vector3::from(p));
    json!([g.lon_deg, g.lat_deg, g.alt_m])
}

/// A GeoJSON (RFC 7946) FeatureCollection: the look-from and look-at paths as LineStrings
/// (a vertex every [`LINE_STEP_S`] of plan time; `[lon, lat, altitude m]`, the altitude the
/// origin's plus the path's height) and, for a plan that takes images, a Point per image.
pub fn geojson_paths(name: &str, plan_id: &str, path: &FlightPath, frame: &LocalFrame) -> Value {
    let ts = times(path, LINE_STEP_S);
    let line = |role: &str, pick: fn(&PathPoint) -> [f64; 3]| {
        json!({
            "type": "Feature",
            "geometry": {
                "type": "LineString",
                "coordinates": ts.iter().map(|&t| geojson_coord(frame, pick(&path.at(t)))).collect::<Vec<_>>(),
            },
            "properties": {
                "name": name,
                "plan_id": plan_id,
                "role": role,
                "duration_s": path.duration_s(),
                "step_s": LINE_STEP_S,
            },
        })
    };
    let mut features = vec![
        line("look-from", |p| p.position_m),
        line("look-at", |p| p.look_at_m),
    ];
    for pose in image_poses(path) {
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": geojson_coord(frame, pose.position_m)},
            "properties": {
                "role": "image",
                "name": pose.name(),
                "t_s": pose.t_s,
                "heading_deg": heading_deg(pose.yaw_rad),
                "gimbal_pitch_deg": pose.gimbal_pitch_rad.to_degrees(),
            },
        }));
    }
    json!({ "type": "FeatureCollection", "features": features })
}

/// One sample of the plan report (`docs/plan-report.md`, "Samples").
#[derive(Debug, Deserialize)]
struct Sample {
    t: f64,
    p: [f64; 3],
    v: [f64; 3],
    a: [f64; 3],
    look_at: [f64; 3],
    yaw_rad: f64,
    thrust_n: Vec<f64>,
    tilt_deg: f64,
    gimbal_pitch_deg: f64,
}

/// The report's samples as CSV: a header, then one row per sample (SI units as named in
/// the header: s, m, m/s, m/s², rad, N, deg).
pub fn samples_csv(samples: &[Value]) -> Result<String, ExportError> {
    let parsed: Vec<Sample> = samples
        .iter()
        .enumerate()
        .map(|(index, v)| {
            Sample::deserialize(v).map_err(|e| ExportError::BadSample {
                index,
                reason: e.to_string(),
            })
        })
        .collect::<Result<_, _>>()?;
    let rotors = parsed.first().map_or(4, |s| s.thrust_n.len());
    let mut out = String::from(
        "t_s,px_m,py_m,pz_m,vx_mps,vy_mps,vz_mps,ax_mps2,ay_mps2,az_mps2,look_at_x_m,look_at_y_m,look_at_z_m,yaw_rad",
    );
    for i in 0..rotors {
        let _ = write!(out, ",thrust_{i}_n");
    }
    out.push_str(",tilt_deg,gimbal_pitch_deg\n");
    for (index, s) in parsed.iter().enumerate() {
        if s.thrust_n.len() != rotors {
            return Err(ExportError::BadSample {
                index,
                reason: format!(
                    "{} propeller thrusts, the first sample has {rotors}",
                    s.thrust_n.len()
                ),
            });
        }
        let mut row: Vec<f64> = vec![s.t];
        row.extend(s.p);
        row.extend(s.v);
        row.extend(s.a);
        row.extend(s.look_at);
        row.push(s.yaw_rad);
        row.extend(&s.thrust_n);
        row.push(s.tilt_deg);
        row.push(s.gimbal_pitch_deg);
        let cells: Vec<String> = row.iter().map(|x| x.to_string()).collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    Ok(out)
}

/// The camera's planned pose when it is told to take an image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImagePose {
    /// 1-based image number in trigger order.
    pub index: usize,
    /// Plan time of the trigger, s.
    pub t_s: f64,
    /// Camera position, ENU about the origin, m.
    pub position_m: [f64; 3],
    /// Yaw, rad, counter-clockwise from east.
    pub yaw_rad: f64,
    /// Gimbal pitch, rad, 0 level, negative down.
    pub gimbal_pitch_rad: f64,
}

impl ImagePose {
    /// The image's name in the exports (`image_0001.jpg`, …, in trigger order): rename to
    /// the camera's file names, which the plan cannot know.
    pub fn name(&self) -> String {
        format!("image_{:04}.jpg", self.index)
    }

    /// Unit vector the camera looks along, ENU.
    pub fn forward(&self) -> Vector3<f64> {
        let (cp, sp) = (self.gimbal_pitch_rad.cos(), self.gimbal_pitch_rad.sin());
        Vector3::new(cp * self.yaw_rad.cos(), cp * self.yaw_rad.sin(), sp)
    }

    /// The rotation from world (ENU) to camera axes in COLMAP's convention (x right,
    /// y down, z forward).
    pub fn world_to_camera(&self) -> Rotation3<f64> {
        let f = self.forward();
        let r = Vector3::new(self.yaw_rad.sin(), -self.yaw_rad.cos(), 0.0);
        let d = f.cross(&r);
        // Rows of world→camera are the camera's axes in world coordinates.
        Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
            r.transpose(),
            d.transpose(),
            f.transpose(),
        ]))
    }
}

/// The camera's pose at each of the path's trigger times.
pub fn image_poses(path: &FlightPath) -> Vec<ImagePose> {
    path.triggers_s
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let p = path.at(t);
            ImagePose {
                index: i + 1,
                t_s: t,
                position_m: p.position_m,
                yaw_rad: p.yaw_rad,
                gimbal_pitch_rad: p.gimbal_pitch_rad,
            }
        })
        .collect()
}

/// An OpenDroneMap image geolocation file (`geo.txt`): `EPSG:4326`, then per image
/// `name lon lat alt yaw pitch roll` — altitude m (the origin's plus the path's height),
/// yaw the compass heading (degrees clockwise from north), pitch the gimbal pitch
/// (degrees, 0 level, negative down), roll 0.
pub fn odm_geo(path: &FlightPath, frame: &LocalFrame) -> Result<String, ExportError> {
    let poses = image_poses(path);
    if poses.is_empty() {
        return Err(ExportError::NoImages);
    }
    let mut out = String::from("EPSG:4326\n");
    for pose in &poses {
        let g = frame.to_geodetic(&Vector3::from(pose.position_m));
        let _ = writeln!(
            out,
            "{} {:.8} {:.8} {:.3} {:.2} {:.2} 0",
            pose.name(),
            g.lon_deg,
            g.lat_deg,
            g.alt_m,
            heading_deg(pose.yaw_rad),
            pose.gimbal_pitch_rad.to_degrees()
        );
    }
    Ok(out)
}

/// A COLMAP text model's `images.txt`: per image `IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID
/// NAME` (the world-to-camera rotation as a unit quaternion and translation, world = the
/// plan's local ENU frame in metres, camera axes x right, y down, z forward) and an empty
/// line of 2-D points; one camera (id 1).
pub fn colmap_images(path: &FlightPath) -> Result<String, ExportError> {
    let poses = image_poses(path);
    if poses.is_empty() {
        return Err(ExportError::NoImages);
    }
    let mut out = String::from(
        "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n",
    );
    let _ = writeln!(
        out,
        "# Number of images: {}, world frame: ENU about the plan's origin, m (flightd planned poses)",
        poses.len()
    );
    for pose in &poses {
        let r = pose.world_to_camera();
        let q = UnitQuaternion::from_rotation_matrix(&r);
        let t = -(r * Vector3::from(pose.position_m));
        let _ = writeln!(
            out,
            "{} {:.9} {:.9} {:.9} {:.9} {:.6} {:.6} {:.6} 1 {}\n",
            pose.index,
            q.w,
            q.i,
            q.j,
            q.k,
            t.x,
            t.y,
            t.z,
            pose.name()
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight 10 m path east at 2 m height over 5 s, looking at a point ahead on the
    /// ground, with images at 1 s and 3 s.
    fn path(origin: Option<Geodetic>, triggers: Vec<f64>) -> FlightPath {
        let n = 101;
        let samples = (0..n)
            .map(|k| {
                let t = k as f64 * 0.05;
                let x = 2.0 * t;
                PathPoint {
                    t_s: t,
                    position_m: [x, 0.0, 2.0],
                    velocity_mps: [2.0, 0.0, 0.0],
                    acceleration_mps2: [0.0; 3],
                    look_at_m: [x + 2.0, 0.0, 0.0],
                    yaw_rad: 0.0,
                    yaw_rate_radps: 0.0,
                    gimbal_pitch_rad: -std::f64::consts::FRAC_PI_4,
                }
            })
            .collect();
        FlightPath {
            origin,
            samples,
            triggers_s: triggers,
            ramps: Vec::new(),
        }
    }

    const ORIGIN: Geodetic = Geodetic {
        lat_deg: 37.427475,
        lon_deg: -122.170251,
        alt_m: 32.0,
    };

    #[test]
    fn the_origin_is_the_paths_or_the_one_given() {
        let p = path(None, vec![]);
        assert!(matches!(frame_of(&p, None), Err(ExportError::NoOrigin)));
        let f = frame_of(&p, Some(parse_origin("37.4, -122.1, 10").unwrap())).unwrap();
        assert_eq!(f.origin().alt_m, 10.0);
        let own = path(Some(ORIGIN), vec![]);
        assert_eq!(frame_of(&own, None).unwrap().origin(), ORIGIN);
        for bad in ["1,2", "a,b,c", "95,0,0", "0,200,0", "1,2,3,4"] {
            let e = parse_origin(bad).unwrap_err();
            assert!(e.to_string().starts_with("origin: "), "{bad}: {e}");
        }
    }

    #[test]
    fn headings_are_clockwise_from_north() {
        assert!((heading_deg(0.0) - 90.0).abs() < 1e-9); // east
        assert!((heading_deg(std::f64::consts::FRAC_PI_2) - 0.0).abs() < 1e-9); // north
        assert!((heading_deg(std::f64::consts::PI) - 270.0).abs() < 1e-9); // west
        assert!((heading_deg(-std::f64::consts::FRAC_PI_2) - 180.0).abs() < 1e-9); // south
    }

    #[test]
    fn the_kml_tour_follows_the_camera() {
        let p = path(Some(ORIGIN), vec![1.0]);
        let f = frame_of(&p, None).unwrap();
        let kml = kml_tour("a <b> & c", &p, &f);
        assert!(kml.contains("<name>a &lt;b&gt; &amp; c</name>"));
        // 5 s every 0.5 s, both ends: 11 camera poses.
        assert_eq!(kml.matches("<gx:FlyTo>").count(), 11);
        assert_eq!(kml.matches("<heading>90.00</heading>").count(), 11);
        assert_eq!(kml.matches("<tilt>45.00</tilt>").count(), 11);
        assert_eq!(kml.matches("<LineString>").count(), 2);
        assert_eq!(kml.matches("<Point>").count(), 1);
        // The first camera sits 2 m above the origin.
        assert!(kml.contains("<longitude>-122.17025100</longitude><latitude>37.42747500</latitude><altitude>34.000</altitude>"), "{kml}");
    }

    #[test]
    fn the_geojson_has_both_paths_and_the_images() {
        let p = path(Some(ORIGIN), vec![1.0, 3.0]);
        let f = frame_of(&p, None).unwrap();
        let g = geojson_paths("x", "id", &p, &f);
        let features = g["features"].as_array().unwrap();
        assert_eq!(features.len(), 4);
        let from = &features[0]["geometry"]["coordinates"];
        assert_eq!(from.as_array().unwrap().len(), 51);
        // East 10 m at the end: longitude grows, latitude stays.
        let (a, b) = (&from[0], &from[50]);
        assert!(b[0].as_f64().unwrap() > a[0].as_f64().unwrap());
        assert!((b[1].as_f64().unwrap() - a[1].as_f64().unwrap()).abs() < 1e-6);
        assert!((a[2].as_f64().unwrap() - 34.0).abs() < 1e-6);
        assert_eq!(features[1]["properties"]["role"], "look-at");
        assert_eq!(features[3]["properties"]["t_s"], 3.0);
    }

    #[test]
    fn the_csv_has_a_header_and_one_row_per_sample() {
        let s = |t: f64| {
            json!({"t": t, "p": [1, 2, 3], "v": [0, 0, 0], "a": [0, 0, 0], "look_at": [0, 0, 0],
                   "yaw_rad": 0.5, "thrust_n": [1, 2, 3, 4], "tilt_deg": 2.0, "gimbal_pitch_deg": -30})
        };
        let csv = samples_csv(&[s(0.0), s(0.02), s(0.04)]).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4);
        let header: Vec<&str> = lines[0].split(',').collect();
        assert_eq!(header.len(), 20);
        assert_eq!(header[0], "t_s");
        assert_eq!(header[14], "thrust_0_n");
        for l in &lines[1..] {
            assert_eq!(l.split(',').count(), 20, "{l}");
        }
        assert!(lines[2].starts_with("0.02,1,2,3,"));
        let mut bad = s(0.06);
        bad.as_object_mut().unwrap().remove("tilt_deg");
        let e = samples_csv(&[s(0.0), bad]).unwrap_err().to_string();
        assert!(
            e.starts_with("samples[1]: ") && e.contains("tilt_deg"),
            "{e}"
        );
    }

    #[test]
    fn image_poses_come_from_the_trigger_times() {
        let p = path(Some(ORIGIN), vec![1.0, 3.0]);
        let poses = image_poses(&p);
        assert_eq!(poses.len(), 2);
        assert!((poses[1].position_m[0] - 6.0).abs() < 1e-9);
        assert_eq!(poses[0].name(), "image_0001.jpg");
        let f = frame_of(&p, None).unwrap();
        let geo = odm_geo(&p, &f).unwrap();
        let lines: Vec<&str> = geo.lines().collect();
        assert_eq!(lines[0], "EPSG:4326");
        assert_eq!(lines.len(), 3);
        let cols: Vec<&str> = lines[1].split(' ').collect();
        assert_eq!(cols.len(), 7);
        assert_eq!(cols[4], "90.00");
        assert_eq!(cols[5], "-45.00");
        assert!(matches!(
            odm_geo(&path(Some(ORIGIN), vec![]), &f),
            Err(ExportError::NoImages)
        ));
    }

    #[test]
    fn colmap_poses_put_the_camera_centre_back() {
        let p = path(Some(ORIGIN), vec![1.0]);
        let text = colmap_images(&p).unwrap();
        let line = text.lines().find(|l| !l.starts_with('#')).unwrap();
        let c: Vec<f64> = line
            .split(' ')
            .skip(1)
            .take(7)
            .map(|x| x.parse().unwrap())
            .collect();
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(c[0], c[1], c[2], c[3]));
        let t = Vector3::new(c[4], c[5], c[6]);
        // Camera centre C = −Rᵀ t.
        let centre = -(q.inverse() * t);
        assert!(
            (centre - Vector3::new(2.0, 0.0, 2.0)).norm() < 1e-5,
            "{centre}"
        );
        // The camera's z axis is the viewing direction: east and 45° down.
        let z = q.inverse() * Vector3::z();
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((z - Vector3::new(s, 0.0, -s)).norm() < 1e-6, "{z}");
        // Its y axis points down-ish (image rows downward).
        assert!((q.inverse() * Vector3::y()).z < 0.0);
    }
}
