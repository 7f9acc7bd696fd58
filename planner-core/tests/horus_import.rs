//! Every real Horus shot file in `shared/data/horus-shots/` imports to a valid shot mission,
//! and Horus's own NED offsets agree with the geodetic fields the import uses.

mod horus_files;

use std::path::Path;

use nalgebra::Vector3;
use planner_core::geo::{Geodetic, LocalFrame};
use planner_core::mission::horus::horus_flat_earth_ned;
use planner_core::mission::{
    MAX_RANGE_M, MIN_LOOK_DISTANCE_M, Mission, MissionSource, ShotMission, VehiclePresets,
    parse_mission,
};
use serde_json::Value;

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn import(path: &Path) -> ShotMission {
    match parse_mission(&read(path), &VehiclePresets::builtin()) {
        Ok(Mission::Shot(s)) => s,
        Ok(Mission::Scan(_)) => panic!("{}: a Horus file must import as a shot", path.display()),
        Err(e) => panic!("{}: {e}", path.display()),
    }
}

#[test]
fn every_horus_shot_imports_to_a_valid_shot_mission() {
    let files = horus_files::horus_files();
    for path in &files {
        let file = path.file_name().unwrap().to_string_lossy();
        let s = import(path);
        let MissionSource::Horus { warnings } = &s.source else {
            panic!("{file}: source should be Horus")
        };
        assert!(
            s.origin.is_some(),
            "{file}: Horus shots always have an origin"
        );
        assert!(s.keyframes.len() >= 2, "{file}");
        assert_eq!(s.keyframes[0].t, 0.0, "{file}");
        for w in s.keyframes.windows(2) {
            assert!(w[1].t > w[0].t, "{file}: keyframe times must increase");
        }
        for k in &s.keyframes {
            assert!(
                (k.look_from - k.look_at).norm() >= MIN_LOOK_DISTANCE_M,
                "{file}"
            );
            assert!(
                k.look_from.norm() <= MAX_RANGE_M && k.look_at.norm() <= MAX_RANGE_M,
                "{file}"
            );
        }
        let duration = s.duration_s();
        for easing in [&s.easing_look_from, &s.easing_look_at] {
            for e in easing.iter() {
                assert!(e.t > 0.0 && e.t < duration, "{file}: easing t {}", e.t);
                assert!(
                    (0.0..=1.0).contains(&e.progress),
                    "{file}: progress {}",
                    e.progress
                );
            }
            for w in easing.windows(2) {
                assert!(
                    w[1].t > w[0].t && w[1].progress > w[0].progress,
                    "{file}: {w:?}"
                );
            }
        }
        s.vehicle.validate().unwrap();
        println!(
            "{file}: \"{}\", {} keyframes, {duration:.3} s, easing {} look-from / {} look-at, \
             hfov {}, {} warning(s){}",
            s.name,
            s.keyframes.len(),
            s.easing_look_from.len(),
            s.easing_look_at.len(),
            s.camera_hfov_rad
                .map_or("none".to_string(), |h| format!("{:.1}°", h.to_degrees())),
            warnings.len(),
            warnings
                .iter()
                .map(|w| format!("\n    {w}"))
                .collect::<String>()
        );
    }
    println!("{} Horus shot files imported", files.len());
}

/// The quirks the README promises are present and handled: files without NED offsets,
/// without refLLH, with easing knots outside the curve, and with long timelines.
#[test]
fn the_known_quirks_are_exercised() {
    let mut no_ned = 0;
    let mut no_ref = 0;
    let mut dropped = 0;
    let mut long_timeline = 0;
    for path in horus_files::horus_files() {
        let v: Value = serde_json::from_str(&read(&path)).unwrap();
        no_ned += usize::from(v["keyFrameList"][0].get("lookFromNED").is_none());
        no_ref += usize::from(v.get("refLLH").is_none());
        let s = import(&path);
        let MissionSource::Horus { warnings } = &s.source else {
            unreachable!()
        };
        dropped += warnings.iter().filter(|w| w.contains("dropped")).count();
        long_timeline += usize::from(warnings.iter().any(|w| w.starts_with("totalTimeMs")));
        if v.get("refLLH").is_none() {
            // The origin is keyframe 0's look-from.
            assert!(s.keyframes[0].look_from.norm() < 1e-6, "{}", path.display());
        }
    }
    println!(
        "{no_ned} without NED offsets, {no_ref} without refLLH, {dropped} easing knots dropped, \
         {long_timeline} with a longer timeline"
    );
    assert!(no_ned > 0 && no_ref > 0 && dropped > 0 && long_timeline > 0);
}

fn horus_geodetic(v: &Value) -> Geodetic {
    Geodetic::new(
        v["lat"].as_f64().unwrap(),
        v["lng"].as_f64().unwrap(),
        v["altitude"].as_f64().unwrap(),
    )
}

fn horus_ned(v: &Value) -> Vector3<f64> {
    Vector3::new(
        v["n"].as_f64().unwrap(),
        v["e"].as_f64().unwrap(),
        v["d"].as_f64().unwrap(),
    )
}

/// Files with both NED offsets and geodetic fields: (1) Horus's offsets are reproduced by its
/// flat spherical-Earth model from the geodetic fields to within 5 cm, which shows the import
/// reads the same points Horus did; (2) against our WGS84 ENU they differ by at most 0.35 % of
/// the horizontal distance + 5 cm — the error of Horus's model (it uses the equatorial radius
/// where the meridian's radius of curvature is 0.30 % smaller at Stanford's latitude, and
/// ignores the Earth's curvature in `d`), which is why the import uses the geodetic fields.
#[test]
fn horus_ned_offsets_agree_with_the_geodetic_fields() {
    let mut checked = 0;
    let mut worst_model = 0.0f64;
    let mut worst_wgs84 = (0.0f64, 0.0f64, String::new());
    for path in horus_files::horus_files() {
        let file = path.file_name().unwrap().to_string_lossy().to_string();
        let v: Value = serde_json::from_str(&read(&path)).unwrap();
        let Some(reference) = v.get("refLLH") else {
            continue;
        };
        let reference = horus_geodetic(reference);
        let frame = LocalFrame::new(reference).unwrap();
        let s = import(&path);
        for (i, kf) in v["keyFrameList"].as_array().unwrap().iter().enumerate() {
            let pairs = [
                ("cameraPose", "lookFromNED", s.keyframes[i].look_from),
                ("lookAt", "lookAtNED", s.keyframes[i].look_at),
            ];
            for (geo_key, ned_key, imported) in pairs {
                let Some(ned) = kf.get(ned_key) else { continue };
                let ned = horus_ned(ned);
                let g = horus_geodetic(&kf[geo_key]);
                let model_err = (horus_flat_earth_ned(&reference, &g) - ned).norm();
                assert!(
                    model_err < 0.05,
                    "{file} keyframe {i} {ned_key}: Horus's model is off by {model_err} m"
                );
                worst_model = worst_model.max(model_err);

                let ours = frame.to_enu(&g);
                assert!(
                    (ours - imported).norm() < 1e-9,
                    "{file}: import uses the geodetic field"
                );
                let horus_enu = Vector3::new(ned.y, ned.x, -ned.z);
                let dist = ours.xy().norm();
                let diff = (ours - horus_enu).norm();
                assert!(
                    diff <= 0.0035 * dist + 0.05,
                    "{file} keyframe {i} {ned_key}: WGS84 ENU {ours} vs Horus {horus_enu}: \
                     {diff} m at {dist} m"
                );
                if diff / dist.max(1.0) > worst_wgs84.0 {
                    worst_wgs84 = (
                        diff / dist.max(1.0),
                        diff,
                        format!("{file} keyframe {i} {ned_key}"),
                    );
                }
                checked += 1;
            }
        }
    }
    println!(
        "{checked} NED offsets checked; Horus's flat-Earth model reproduces them to {:.1} mm; \
         they differ from WGS84 ENU by up to {:.3} % of the distance ({:.2} m, {})",
        worst_model * 1000.0,
        worst_wgs84.0 * 100.0,
        worst_wgs84.1,
        worst_wgs84.2
    );
    assert!(checked > 100, "only {checked} NED offsets found");
}
