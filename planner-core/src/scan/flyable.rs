//! The scan path as a flyable camera trajectory: keyframes at the path's vertices (look-from
//! through the nodes and images, the look of each), a [`ScanTrajectory`] through them timed
//! for the vehicle ([`super::timing`]: stops at sharp turns, a speed profile, and a local
//! slowdown where a limit is still broken), then checked by [`crate::retime`]; camera
//! triggers every `image_interval_m` of arc length.
//!
//! What is guaranteed about free space: the look-from curve is sampled every
//! [`CHECK_STEP_M`] of arc length and every sample is
//! [`Occupancy::is_free_within_tolerance`] — inside the flight region (within its
//! [`super::occupancy::BORDER_TOLERANCE_M`]) and in (or within
//! [`super::occupancy::FACE_TOLERANCE_M`] of) a free voxel, every point of which is at least
//! `safety_margin_m` from every point of every occupied voxel (see [`super::occupancy`]).
//! Between samples the curve moves at most `CHECK_STEP_M`, so the clearance from the mesh is
//! at least `safety_margin_m − CHECK_STEP_M` (less a millimetre). Timing (the
//! slowdown, the retime) changes only when the camera is where, so the flown path is the
//! checked one.
//!
//! The camera's look is checked on the same samples: its pitch in the gimbal's range, and
//! its look-at point at least [`MIN_LOOK_HORIZONTAL_M`] away horizontally (the heading is
//! undefined looking straight down). Keyframe looks are clamped [`GIMBAL_MARGIN_RAD`] inside
//! the range, and the look spline turns by at most
//! [`super::scan_trajectory::MAX_HEADING_STEP_RAD`] between its knots, so that it does not
//! swing under the camera.
//!
//! How the curve is kept free: keyframes other than the root are pulled
//! [`BORDER_INSET_M`] inside the flight region's faces (the spline overshoots at turns on the
//! border, the inset absorbs it), and wherever a sample fails a keyframe is inserted
//! halfway along the keyframe segment holding it (and its neighbours), pulling the spline
//! onto the polyline, whose segments are free. Where the look fails on a segment too short
//! to split, the looks of the keyframes there turn [`LOOK_TURN_RAD`] away from the bound
//! they break. After [`MAX_FIX_ROUNDS`] insertions and turns the result is
//! [`FlyableError::LeavesFreeSpace`].

use nalgebra::Vector3;

use super::camera_path::CameraPath;
use super::occupancy::Occupancy;
pub use super::scan_trajectory::LOOK_AT_DISTANCE_M;
use super::scan_trajectory::{
    ScanTrajectory, ScanTrajectoryError, TimingReport, heading_pitch, look_between, look_of,
};
use crate::dynamics::gimbal::gimbal_pitch;
use crate::mission::RetimeMode;
use crate::retime::{ProgressCurve, RetimeError, RetimeInfo, RetimeSettings, RetimeStatus};
use crate::vehicle::Vehicle;

/// Keyframes of the path closer than this (m) to the previous one are merged.
const MIN_KEYFRAME_SPACING_M: f64 = 0.5;

/// Inserted keyframes split segments no shorter than twice this, m.
const MIN_SPLIT_M: f64 = 0.2;

/// Sampling step of the free-space check, m of path.
pub const CHECK_STEP_M: f64 = 0.1;

/// Distance (m) keyframes (other than the root) are kept inside the flight region's faces.
pub const BORDER_INSET_M: f64 = 0.3;

/// Most keyframe insertions and look turns before giving up.
pub const MAX_FIX_ROUNDS: usize = 400;

/// Keyframe looks are kept this far (rad) inside the gimbal's pitch range, so that the
/// look-at spline's overshoot between keyframes stays in it (checked on the samples).
pub const GIMBAL_MARGIN_RAD: f64 = 0.1;

/// Smallest horizontal distance (m) from the camera to its look-at point on the checked
/// samples: the heading rule's ρ₀ ([`crate::dynamics::heading::HeadingSettings`]), below
/// which the heading is not that of the look.
pub const MIN_LOOK_HORIZONTAL_M: f64 = 1.0;

/// Keyframe looks stay this far (rad, 8.6°) from straight down, so that their look-at point
/// is 1.5 m from below the camera at [`LOOK_AT_DISTANCE_M`], clear of
/// [`MIN_LOOK_HORIZONTAL_M`].
pub const NADIR_MARGIN_RAD: f64 = 0.15;

/// How far (rad) the looks of close keyframes turn per fixing round where the look spline
/// between them leaves the gimbal's range or comes too close to straight down.
pub const LOOK_TURN_RAD: f64 = 0.05;

/// Which bound a sampled look breaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum LookFailure {
    /// Above the gimbal's range.
    TooHigh,
    /// Below the gimbal's range, or too close to straight down.
    TooLow,
}

/// `look` (unit) with its pitch clamped to [lo, hi] rad, its heading kept (a vertical look,
/// which has none, is kept as it is).
fn clamp_pitch(look: &Vector3<f64>, lo: f64, hi: f64) -> Vector3<f64> {
    let (heading, pitch) = heading_pitch(look);
    if (lo..=hi).contains(&pitch) || look.x.hypot(look.y) < 1e-9 {
        return *look;
    }
    look_of(heading, pitch.clamp(lo, hi))
}

/// A scan trajectory ready to fly.
#[derive(Clone, Debug)]
pub struct FlyableScan {
    /// The camera trajectory, timed for the vehicle.
    pub trajectory: ScanTrajectory,
    /// Times (s) at which the camera triggers.
    pub triggers_s: Vec<f64>,
    /// Keyframes inserted to keep the spline in free space.
    pub inserted_keyframes: usize,
    /// Keyframe looks turned by [`LOOK_TURN_RAD`] to keep the look in the gimbal's range
    /// (a look turned twice counts twice). The coverage along the path is that of the
    /// looks before these turns.
    pub turned_looks: usize,
    /// How the timing was fitted to the vehicle.
    pub timing: TimingReport,
    /// How the retime ended and its report (`None` when not retimed).
    pub retime: Option<(RetimeStatus, RetimeInfo)>,
    /// The retime's progress curve to fly (`None`: fly `trajectory` as it is, or nothing is
    /// feasible).
    pub progress: Option<ProgressCurve>,
    /// Times (s) of the triggers in the timing that is flown (the retimed one when there is
    /// one, else the trajectory's).
    pub flown_triggers_s: Vec<f64>,
}

/// Why the path cannot be turned into a flyable trajectory.
#[derive(Debug, thiserror::Error)]
pub enum FlyableError {
    /// The trajectory could not be built.
    #[error(transparent)]
    Trajectory(#[from] ScanTrajectoryError),
    /// The retime inputs are unusable.
    #[error("scan trajectory retime: {0}")]
    Retime(#[from] RetimeError),
    /// The path has fewer than two distinct points.
    #[error("scan path has fewer than two points {MIN_KEYFRAME_SPACING_M} m apart: nothing to fly")]
    TooShort,
    /// After every fixing round the trajectory still leaves free space (or the camera's look
    /// leaves the gimbal's range or points straight down).
    #[error(
        "scan trajectory: {what} at {s_m:.2} m along it, ({x:.2}, {y:.2}, {z:.2}) m, after {rounds} keyframe insertions and look turns: {fix}"
    )]
    LeavesFreeSpace {
        /// What the first failing sample breaks.
        what: &'static str,
        /// What to change in the mission.
        fix: &'static str,
        /// Distance along the trajectory, m.
        s_m: f64,
        /// m.
        x: f64,
        /// m.
        y: f64,
        /// m.
        z: f64,
        /// Keyframe insertions and look turns tried.
        rounds: usize,
    },
}

/// The keyframes of `path`: near-duplicates merged, inner ones pulled inside the borders.
fn keyframe_points(path: &CameraPath, occupancy: &Occupancy) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let mut pts: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
    for (p, l) in path.points.iter().zip(&path.looks) {
        if pts
            .last()
            .is_none_or(|(q, _)| (p - q).norm() >= MIN_KEYFRAME_SPACING_M)
        {
            pts.push((*p, *l));
        }
    }
    // The last point is the root again: keep it exactly.
    if let (Some(last), Some(end)) = (pts.last_mut(), path.points.last()) {
        last.0 = *end;
    }
    let region = occupancy.region();
    let n = pts.len();
    for (p, _) in pts.iter_mut().take(n.saturating_sub(1)).skip(1) {
        let lo = region.min.add_scalar(BORDER_INSET_M);
        let hi = region.max.add_scalar(-BORDER_INSET_M);
        let q = Vector3::from_fn(|a, _| {
            if lo[a] <= hi[a] {
                p[a].clamp(lo[a], hi[a])
            } else {
                p[a]
            }
        });
        if occupancy.is_free(&q) {
            *p = q;
        }
    }
    pts
}

/// What [`design`] changed to keep the trajectory in free space and the look in range.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Fixes {
    /// Keyframes inserted (segments split in two).
    pub inserted_keyframes: usize,
    /// Keyframe looks turned by [`LOOK_TURN_RAD`] (a look turned twice counts twice).
    pub turned_looks: usize,
}

impl Fixes {
    /// Insertions and turns together, the count [`MAX_FIX_ROUNDS`] bounds.
    fn rounds(&self) -> usize {
        self.inserted_keyframes + self.turned_looks
    }
}

/// Builds the trajectory of `path` at up to `speed_mps` (m/s) for `vehicle`, keeping it in
/// `occupancy`'s free space and the camera's look in range (module doc), timed for the
/// vehicle; returns it with the keyframe insertions and look turns made.
pub fn design(
    path: &CameraPath,
    speed_mps: f64,
    occupancy: &Occupancy,
    vehicle: &Vehicle,
) -> Result<(ScanTrajectory, Fixes, TimingReport), FlyableError> {
    let [lo, hi] = vehicle.gimbal_pitch_rad;
    let mut pts = keyframe_points(path, occupancy);
    let nadir = -std::f64::consts::FRAC_PI_2 + NADIR_MARGIN_RAD;
    let keyframe_lo = (lo + GIMBAL_MARGIN_RAD).max(nadir);
    for (_, l) in pts.iter_mut() {
        *l = clamp_pitch(l, keyframe_lo, hi - GIMBAL_MARGIN_RAD);
    }
    if pts.len() < 2 {
        return Err(FlyableError::TooShort);
    }
    let mut fixes = Fixes::default();
    loop {
        let points: Vec<Vector3<f64>> = pts.iter().map(|(p, _)| *p).collect();
        let looks: Vec<Vector3<f64>> = pts.iter().map(|(_, l)| *l).collect();
        let mut traj = ScanTrajectory::new(&points, &looks, speed_mps, vehicle)?;
        let n = (traj.length_m() / CHECK_STEP_M).ceil() as usize;
        // (distance along, the look's failure if it is the look that fails)
        let bad: Vec<(f64, Option<LookFailure>)> = (0..=n)
            .map(|k| (k as f64 * CHECK_STEP_M).min(traj.length_m()))
            .filter_map(|s| {
                let (p, look) = traj.at_length(s);
                let pitch = gimbal_pitch(&look);
                if !occupancy.is_free_within_tolerance(&p) {
                    Some((s, None))
                } else if pitch > hi {
                    Some((s, Some(LookFailure::TooHigh)))
                } else if pitch < lo || look.x.hypot(look.y) < MIN_LOOK_HORIZONTAL_M {
                    Some((s, Some(LookFailure::TooLow)))
                } else {
                    None
                }
            })
            .collect();
        let Some(&(sb, _)) = bad.first() else {
            let report = traj.fit_to_vehicle()?;
            return Ok((traj, fixes, report));
        };
        let p = traj.at_length(sb).0;
        let (what, fix) = match bad[0].1 {
            None => (
                "the camera leaves free space",
                "lower safety_margin_m or widen flight_region there",
            ),
            Some(LookFailure::TooHigh) => (
                "the camera's look rises above the gimbal's pitch range",
                "widen the vehicle's gimbal_pitch_deg",
            ),
            Some(LookFailure::TooLow) => (
                "the camera's look falls below the gimbal's pitch range or within 1 m of straight down",
                "widen the vehicle's gimbal_pitch_deg, or (straight down, where the heading is undefined) move flight_region so the camera need not look straight down there",
            ),
        };
        let fail = || FlyableError::LeavesFreeSpace {
            what,
            fix,
            s_m: sb,
            x: p.x,
            y: p.y,
            z: p.z,
            rounds: fixes.rounds(),
        };
        if fixes.rounds() >= MAX_FIX_ROUNDS {
            return Err(fail());
        }
        // Split the keyframe segments holding a bad sample and their neighbours (those long
        // enough), from the last so the indices stay valid.
        let last = pts.len() - 2;
        let seg = |pts: &[(Vector3<f64>, Vector3<f64>)], k: usize| (pts[k + 1].0 - pts[k].0).norm();
        // Where the look fails on a segment too short to split, the look spline overshoots
        // between close keyframes whose looks differ: turn those looks (and their
        // neighbours') away from the bound they break, before any index moves.
        let mut turn: Vec<(usize, LookFailure)> = bad
            .iter()
            .filter_map(|&(s, failure)| Some((traj.segment_at(s), failure?)))
            .filter(|&(k, _)| seg(&pts, k) < 2.0 * MIN_SPLIT_M)
            .flat_map(|(k, f)| (k.saturating_sub(1)..=(k + 2).min(last + 1)).map(move |i| (i, f)))
            .collect();
        turn.sort_unstable_by_key(|&(i, _)| i);
        turn.dedup_by_key(|&mut (i, _)| i);
        let mut turned = 0;
        for (i, failure) in turn {
            let (heading, pitch) = heading_pitch(&pts[i].1);
            let to = match failure {
                LookFailure::TooLow => (pitch + LOOK_TURN_RAD).min(hi - GIMBAL_MARGIN_RAD),
                LookFailure::TooHigh => (pitch - LOOK_TURN_RAD).max(keyframe_lo),
            };
            if (to - pitch).abs() > 1e-9 {
                pts[i].1 = look_of(heading, to);
                turned += 1;
            }
        }
        let mut ks: Vec<usize> = bad
            .iter()
            .map(|&(s, _)| traj.segment_at(s))
            .flat_map(|k| [k.saturating_sub(1), k, (k + 1).min(last)])
            .collect();
        ks.sort_unstable();
        ks.dedup();
        let mut split = 0;
        for &k in ks.iter().rev() {
            if seg(&pts, k) >= 2.0 * MIN_SPLIT_M {
                let (a, b) = (pts[k], pts[k + 1]);
                pts.insert(k + 1, ((a.0 + b.0) * 0.5, look_between(&a.1, &b.1, 0.5)));
                split += 1;
            }
        }
        if split + turned == 0 {
            return Err(fail());
        }
        fixes.inserted_keyframes += split;
        fixes.turned_looks += turned;
    }
}

/// Builds the trajectory of `path` at up to `speed_mps` (m/s) for `vehicle` in
/// `occupancy`'s free space ([`design`]), checks it with the retime when `retime` is given
/// (`RetimeMode::Auto` with those settings: a timing still infeasible is fixed there), and
/// places triggers every `image_interval_m` (m) of arc length.
pub fn flyable(
    path: &CameraPath,
    speed_mps: f64,
    image_interval_m: f64,
    occupancy: &Occupancy,
    vehicle: &Vehicle,
    retime: Option<&RetimeSettings>,
) -> Result<FlyableScan, FlyableError> {
    let (traj, fixes, timing) = design(path, speed_mps, occupancy, vehicle)?;
    let count = (traj.length_m() / image_interval_m).floor() as usize;
    let triggers_s: Vec<f64> = (0..=count)
        .map(|k| traj.timing().time_at(k as f64 * image_interval_m))
        .collect();
    let mut scan = FlyableScan {
        trajectory: traj,
        flown_triggers_s: triggers_s.clone(),
        triggers_s,
        inserted_keyframes: fixes.inserted_keyframes,
        turned_looks: fixes.turned_looks,
        timing,
        retime: None,
        progress: None,
    };
    if let Some(settings) = retime {
        let out = crate::retime::retime(&scan.trajectory, vehicle, RetimeMode::Auto, settings)?;
        if let Some(r) = &out.trajectory {
            scan.flown_triggers_s = scan
                .triggers_s
                .iter()
                .map(|&t| r.time_of_designed(t))
                .collect();
            scan.progress = Some(r.progress().clone());
        }
        scan.retime = Some((out.status, out.info));
    }
    Ok(scan)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Aabb;
    use crate::scan::Scene;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// Open space above a ground triangle: free from 4 m up.
    fn open_space() -> Occupancy {
        let ground = [[v(-50.0, -50.0, 0.0), v(50.0, -50.0, 0.0), v(0.0, 50.0, 0.0)]];
        let scene = Scene::from_triangles(ground.to_vec()).unwrap();
        Occupancy::build(
            &scene,
            &Aabb::new(v(-10.0, -10.0, 0.0), v(30.0, 30.0, 30.0)),
            1.0,
            4.0,
        )
    }

    /// A climb with keyframes 0.65 m apart: three looks 17° down, then one 8.6° off straight
    /// down (the clamp) and two more there. Splitting halves the segments to 0.33 m, and
    /// the look spline still comes within 1 m (horizontally) of below the camera after the
    /// turn of the look (it did in a plan of the office at 960 m, where the scan failed
    /// with `LeavesFreeSpace`); the looks there are turned up until every sample is clear.
    #[test]
    fn close_keyframes_whose_look_dips_under_the_camera_are_turned_up() {
        let nadir = -std::f64::consts::FRAC_PI_2 + NADIR_MARGIN_RAD;
        let mut path = CameraPath::default();
        for k in 0..6 {
            let pitch = if k < 3 { -0.3 } else { nadir };
            path.push(v(5.0, 5.0, 8.0 + 0.65 * k as f64), look_of(0.0, pitch));
        }
        let occupancy = open_space();
        let vehicle = Vehicle::iris_plus();
        let (traj, fixes, _) = design(&path, 2.0, &occupancy, &vehicle).unwrap();
        let [lo, hi] = vehicle.gimbal_pitch_rad;
        let n = (traj.length_m() / 0.01).ceil() as usize;
        let mut closest = f64::INFINITY;
        for k in 0..=n {
            let (p, look) = traj.at_length((k as f64 * 0.01).min(traj.length_m()));
            assert!(occupancy.is_free_within_tolerance(&p));
            let pitch = gimbal_pitch(&look);
            assert!((lo..=hi).contains(&pitch), "pitch {pitch} at sample {k}");
            closest = closest.min(look.x.hypot(look.y));
        }
        assert!(
            closest >= MIN_LOOK_HORIZONTAL_M,
            "look-at {closest} m from below"
        );
        assert!(
            fixes.inserted_keyframes > 0,
            "the segments were split first"
        );
        assert!(fixes.turned_looks > 0, "then the looks were turned");
    }
}
