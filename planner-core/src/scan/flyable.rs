//! The scan path as a flyable camera trajectory: keyframes at the path's vertices (look-from
//! through the nodes and images, look-at [`LOOK_AT_DISTANCE_M`] along each look direction),
//! timed at the cruise speed (chordal: keyframe times ∝ distance), through
//! [`ShotTrajectory`]; then made feasible for the vehicle by [`crate::retime`]; camera
//! triggers every `image_interval_m` of flown arc length.
//!
//! What is guaranteed about free space: the designed look-from curve is sampled every
//! [`CHECK_STEP_M`] of path and every sample is [`Occupancy::is_free`] — inside the flight
//! region (within its [`super::occupancy::BORDER_TOLERANCE_M`]) and in a free voxel, every
//! point of which is at least `safety_margin_m` from every point of every occupied voxel
//! (see [`super::occupancy`]). Between samples the curve moves at most `CHECK_STEP_M` (plus
//! the chord error of a curve, negligible at this step), so the clearance from the mesh is
//! at least `safety_margin_m − CHECK_STEP_M`. Retime changes only the timing, so the flown
//! path is the checked one.
//!
//! The camera's pitch stays in the gimbal's range on the same samples: keyframe looks are
//! clamped [`GIMBAL_MARGIN_RAD`] inside it, and samples outside it get keyframes like
//! samples outside free space ([`FlyableError::LeavesFreeSpace`] covers both).
//!
//! How the curve is kept free: keyframes other than the root are pulled
//! [`BORDER_INSET_M`] inside the flight region's faces (the spline overshoots at turns on the
//! border, the inset absorbs it), and wherever a sample is not free a keyframe is inserted
//! halfway along the keyframe segment holding it (and its neighbours), pulling the spline
//! onto the polyline, whose segments are free; after [`MAX_FIX_ROUNDS`] insertions the
//! result is [`FlyableError::LeavesFreeSpace`].

use nalgebra::Vector3;

use super::camera_path::CameraPath;
use super::occupancy::Occupancy;
use crate::dynamics::gimbal::gimbal_pitch;
use crate::mission::{EasingPoint, Keyframe, RetimeMode};
use crate::retime::{ProgressCurve, RetimeError, RetimeInfo, RetimeSettings, RetimeStatus};
use crate::shot::{ShotError, ShotTrajectory};
use crate::trajectory::Trajectory;
use crate::vehicle::Vehicle;

/// Distance (m) from the camera to its look-at point.
pub const LOOK_AT_DISTANCE_M: f64 = 10.0;

/// Keyframes of the path closer than this (m) to the previous one are merged.
const MIN_KEYFRAME_SPACING_M: f64 = 0.5;

/// Inserted keyframes split segments no shorter than twice this, m.
const MIN_SPLIT_M: f64 = 0.2;

/// Sampling step of the free-space check, m of path.
pub const CHECK_STEP_M: f64 = 0.1;

/// Distance (m) keyframes (other than the root) are kept inside the flight region's faces.
pub const BORDER_INSET_M: f64 = 0.3;

/// Most keyframe insertions before giving up.
pub const MAX_FIX_ROUNDS: usize = 400;

/// Keyframe looks are kept this far (rad) inside the gimbal's pitch range, so that the
/// look-at spline's overshoot between keyframes stays in it (checked on the samples).
pub const GIMBAL_MARGIN_RAD: f64 = 0.1;

/// `look` (unit) with its pitch clamped to [lo, hi] rad, its heading kept.
fn clamp_pitch(look: &Vector3<f64>, lo: f64, hi: f64) -> Vector3<f64> {
    let h = look.x.hypot(look.y);
    let pitch = look.z.atan2(h);
    if (lo..=hi).contains(&pitch) || h < 1e-9 {
        return *look;
    }
    let p = pitch.clamp(lo, hi);
    Vector3::new(look.x / h * p.cos(), look.y / h * p.cos(), p.sin())
}

/// A scan trajectory ready to fly.
#[derive(Clone, Debug)]
pub struct FlyableScan {
    /// The designed camera trajectory at the cruise speed.
    pub trajectory: ShotTrajectory,
    /// Its keyframes.
    pub keyframes: Vec<Keyframe>,
    /// Designed times (s) at which the camera triggers.
    pub triggers_s: Vec<f64>,
    /// Keyframes inserted to keep the spline in free space.
    pub inserted_keyframes: usize,
    /// How the retime ended and its report (`None` when not retimed).
    pub retime: Option<(RetimeStatus, RetimeInfo)>,
    /// The progress curve to fly (`None`: fly the design as it is, or nothing is feasible).
    pub progress: Option<ProgressCurve>,
    /// Times (s) of the triggers in the timing that is flown (the retimed one when there is
    /// one, else the design's).
    pub flown_triggers_s: Vec<f64>,
}

/// Why the path cannot be turned into a flyable trajectory.
#[derive(Debug, thiserror::Error)]
pub enum FlyableError {
    /// The spline could not be built.
    #[error("scan trajectory: {0}")]
    Shot(#[from] ShotError),
    /// The retime inputs are unusable.
    #[error("scan trajectory retime: {0}")]
    Retime(#[from] RetimeError),
    /// The path has fewer than two distinct points.
    #[error("scan path has fewer than two points {MIN_KEYFRAME_SPACING_M} m apart: nothing to fly")]
    TooShort,
    /// After every fixing round the trajectory still leaves free space (or the camera
    /// pitch leaves the gimbal's range).
    #[error(
        "scan trajectory leaves free space or the gimbal's pitch range at t = {t_s:.2} s, ({x:.2}, {y:.2}, {z:.2}) m, after {rounds} keyframe insertions: lower speed or the safety margin"
    )]
    LeavesFreeSpace {
        /// Time, s.
        t_s: f64,
        /// m.
        x: f64,
        /// m.
        y: f64,
        /// m.
        z: f64,
        /// Insertions tried.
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

/// Designed keyframes through `pts` at `speed_mps` (chordal times).
fn keyframes_of(pts: &[(Vector3<f64>, Vector3<f64>)], speed_mps: f64) -> Vec<Keyframe> {
    let mut t = 0.0;
    pts.iter()
        .enumerate()
        .map(|(i, (p, l))| {
            if i > 0 {
                t += (p - pts[i - 1].0).norm() / speed_mps;
            }
            Keyframe {
                t,
                look_from: *p,
                look_at: p + l * LOOK_AT_DISTANCE_M,
            }
        })
        .collect()
}

/// Builds the designed trajectory of `path` at `speed_mps` (m/s), keeping it in
/// `occupancy`'s free space; returns it with its keyframes and the insertions made.
pub fn design(
    path: &CameraPath,
    speed_mps: f64,
    occupancy: &Occupancy,
    gimbal_pitch_rad: [f64; 2],
) -> Result<(ShotTrajectory, Vec<Keyframe>, usize), FlyableError> {
    let [lo, hi] = gimbal_pitch_rad;
    let mut pts = keyframe_points(path, occupancy);
    for (_, l) in pts.iter_mut() {
        *l = clamp_pitch(l, lo + GIMBAL_MARGIN_RAD, hi - GIMBAL_MARGIN_RAD);
    }
    if pts.len() < 2 {
        return Err(FlyableError::TooShort);
    }
    let mut inserted = 0;
    loop {
        let keyframes = keyframes_of(&pts, speed_mps);
        let none: [EasingPoint; 0] = [];
        let traj = ShotTrajectory::new(&keyframes, &none, &none)?;
        let dt = CHECK_STEP_M / speed_mps;
        let n = (traj.duration() / dt).ceil() as usize;
        let bad: Vec<f64> = (0..=n)
            .map(|k| (k as f64 * dt).min(traj.duration()))
            .filter(|&t| {
                let st = traj.state(t);
                let pitch = gimbal_pitch(&(st.at[0] - st.from[0]));
                !occupancy.is_free(&st.from[0]) || pitch < lo || pitch > hi
            })
            .collect();
        let Some(&tb) = bad.first() else {
            return Ok((traj, keyframes, inserted));
        };
        let p = traj.state(tb).from[0];
        let fail = |rounds| FlyableError::LeavesFreeSpace {
            t_s: tb,
            x: p.x,
            y: p.y,
            z: p.z,
            rounds,
        };
        if inserted >= MAX_FIX_ROUNDS {
            return Err(fail(inserted));
        }
        // Split the keyframe segments holding a bad sample and their neighbours (those long
        // enough), from the last so the indices stay valid.
        let last = pts.len() - 2;
        let mut ks: Vec<usize> = bad
            .iter()
            .map(|&t| {
                keyframes
                    .iter()
                    .rposition(|kf| kf.t <= t)
                    .unwrap_or(0)
                    .min(last)
            })
            .flat_map(|k| [k.saturating_sub(1), k, (k + 1).min(last)])
            .collect();
        ks.sort_unstable();
        ks.dedup();
        let seg = |pts: &[(Vector3<f64>, Vector3<f64>)], k: usize| (pts[k + 1].0 - pts[k].0).norm();
        let mut split = 0;
        for &k in ks.iter().rev() {
            if seg(&pts, k) >= 2.0 * MIN_SPLIT_M {
                let (a, b) = (pts[k], pts[k + 1]);
                let l = a.1 + b.1;
                let look = if l.norm() > 1e-6 { l.normalize() } else { a.1 };
                pts.insert(k + 1, ((a.0 + b.0) * 0.5, look));
                split += 1;
            }
        }
        if split == 0 {
            return Err(fail(inserted));
        }
        inserted += split;
    }
}

/// Builds the trajectory of `path` at `speed_mps` (m/s) in `occupancy`'s free space, retimes
/// it for the vehicle when `retime` is given (`RetimeMode::Auto` with those settings), and
/// places triggers every `image_interval_m` (m) of flown path.
pub fn flyable(
    path: &CameraPath,
    speed_mps: f64,
    image_interval_m: f64,
    occupancy: &Occupancy,
    retime: Option<(&Vehicle, &RetimeSettings)>,
) -> Result<FlyableScan, FlyableError> {
    let gimbal = retime.map_or([-std::f64::consts::FRAC_PI_2, 0.0], |(v, _)| {
        v.gimbal_pitch_rad
    });
    let (traj, keyframes, inserted) = design(path, speed_mps, occupancy, gimbal)?;
    let dt = CHECK_STEP_M / speed_mps;
    let triggers_s = triggers(&traj, image_interval_m, dt);
    let mut scan = FlyableScan {
        trajectory: traj.clone(),
        keyframes,
        flown_triggers_s: triggers_s.clone(),
        triggers_s,
        inserted_keyframes: inserted,
        retime: None,
        progress: None,
    };
    if let Some((vehicle, settings)) = retime {
        let out = crate::retime::retime(&traj, vehicle, RetimeMode::Auto, settings)?;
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

/// Times (s) at every `interval_m` of arc length along the look-from curve (the start
/// included), sampled at `dt`.
fn triggers(traj: &ShotTrajectory, interval_m: f64, dt: f64) -> Vec<f64> {
    let mut out = vec![0.0];
    let mut s = 0.0;
    let mut next = interval_m;
    let mut prev = traj.state(0.0).from[0];
    let n = (traj.duration() / dt).ceil() as usize;
    for k in 1..=n {
        let t = (k as f64 * dt).min(traj.duration());
        let p = traj.state(t).from[0];
        s += (p - prev).norm();
        prev = p;
        while s >= next {
            out.push(t);
            next += interval_m;
        }
    }
    out
}
