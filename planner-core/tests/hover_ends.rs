//! Every shot starts and ends in a hover (mission format, "Timing conventions"): at t = 0
//! and t = T the camera's velocity, acceleration and jerk vanish, for the look-from and the
//! look-at, and the vehicle's tilt is that of hover (0). Checked on the designed trajectory
//! and on the plan the retime would fly (retimed or stretched) of every example shot, the
//! retime test shots and the Horus shots.

mod horus_files;

use planner_core::dynamics::Dynamics;
use planner_core::mission::{Mission, RetimeMode, ShotMission, VehiclePresets, parse_mission};
use planner_core::retime::{RetimeSettings, RetimeStatus, retime};
use planner_core::shot::ShotTrajectory;
use planner_core::trajectory::Trajectory;
use std::path::{Path, PathBuf};

/// Relative tolerance: derivative k at an end is below `TOL` times its scale over the shot
/// ([`scales`]).
const TOL: f64 = 1e-6;

fn json_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
}

fn shots() -> Vec<(String, ShotMission)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = json_files(&root.join("../examples/shots"));
    let examples = files.len();
    files.extend(json_files(&root.join("tests/retime_shots")));
    files.extend(horus_files::horus_files());
    assert!(examples >= 2, "the example shots");
    files
        .iter()
        .filter_map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            let text = std::fs::read_to_string(p).unwrap();
            match parse_mission(&text, &VehiclePresets::builtin()) {
                Ok(Mission::Shot(s)) => Some((name, s)),
                Ok(Mission::Scan(_)) => panic!("{name}: not a shot"),
                // Empty autosaves are refused on import (tested in horus_import).
                Err(_) => None,
            }
        })
        .collect()
}

/// The scale of derivative k = 1..=3 over the shot: the largest of L/Tᵏ (L the largest
/// distance of the look-from or look-at from its start, at least 1 m; T the duration) and
/// the peak of the k-th derivative over 400 samples.
fn scales(traj: &dyn Trajectory) -> [f64; 4] {
    let big_t = traj.duration();
    let s0 = traj.state(0.0);
    let mut extent = 1.0f64;
    let mut peak = [0.0f64; 4];
    for i in 0..=400 {
        let s = traj.state(big_t * i as f64 / 400.0);
        extent = extent
            .max((s.from[0] - s0.from[0]).norm())
            .max((s.at[0] - s0.at[0]).norm());
        for (k, p) in peak.iter_mut().enumerate().skip(1) {
            *p = p.max(s.from[k].norm()).max(s.at[k].norm());
        }
    }
    std::array::from_fn(|k| peak[k].max(extent / big_t.powi(k as i32)))
}

#[track_caller]
fn assert_hover_ends(what: &str, traj: &dyn Trajectory, dynamics: &Dynamics) {
    let big_t = traj.duration();
    let scale = scales(traj);
    for t in [0.0, big_t] {
        let s = traj.state(t);
        for k in 1..=3 {
            let tol = TOL * scale[k];
            for (curve, d) in [("look_from", s.from[k]), ("look_at", s.at[k])] {
                assert!(
                    d.norm() <= tol,
                    "{what}: {curve} derivative {k} at t = {t} s is {:.3e}, tolerance {tol:.1e}",
                    d.norm()
                );
            }
        }
        let tilt = dynamics.sample_at(traj, t).tilt_rad;
        assert!(
            tilt.abs() < 1e-6,
            "{what}: tilt {:.4}° at t = {t} s",
            tilt.to_degrees()
        );
    }
}

#[test]
fn designed_and_retimed_shots_start_and_end_in_a_hover() {
    let shots = shots();
    assert!(shots.len() >= 45, "examples, test shots and Horus shots");
    let (mut designed_checked, mut retimed, mut stretched) = (0, 0, 0);
    for (name, mission) in &shots {
        let designed = ShotTrajectory::from_mission(mission)
            .unwrap_or_else(|e| panic!("{name}: no designed trajectory ({e})"));
        let dynamics = Dynamics::new(&mission.vehicle).unwrap();
        assert_hover_ends(&format!("{name} as designed"), &designed, &dynamics);
        designed_checked += 1;
        // The fastest uniform stretch is always computed, and flown with `stretch`.
        for mode in [RetimeMode::Auto, RetimeMode::Stretch] {
            let out = retime(
                &designed,
                &mission.vehicle,
                mode,
                &RetimeSettings::default().with_report_fastest(false),
            )
            .unwrap();
            if let Some(flown) = &out.trajectory {
                assert_hover_ends(&format!("{name} {:?}", out.status), flown, &dynamics);
                match out.status {
                    RetimeStatus::Retimed => retimed += 1,
                    RetimeStatus::Stretched { .. } => stretched += 1,
                    s => panic!("{name}: a trajectory with status {s:?}"),
                }
            }
            if out.status == RetimeStatus::FeasibleAsDesigned {
                break;
            }
        }
    }
    eprintln!("{designed_checked} designs, {retimed} retimed, {stretched} stretched");
    assert!(
        retimed >= 10 && stretched >= 10,
        "{retimed} retimed, {stretched} stretched"
    );
}
