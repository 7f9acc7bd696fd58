//! Camera trajectories: where the camera is and what it looks at, at any time.
//!
//! A [`Trajectory`] gives, at a time `t` in seconds from the start, the look-from position
//! and the look-at point in the local ENU frame (m), each with its first four time
//! derivatives (m/s, m/s², m/s³, m/s⁴). The designed shot ([`crate::shot`]) and a retimed
//! shot ([`crate::retime`]) both implement it, and everything downstream (dynamics,
//! feasibility, the follower) sees only this trait.

use nalgebra::Vector3;

/// The camera at one instant. `from[k]` and `at[k]` are the k-th time derivatives
/// (k = 0: position in m, 1: velocity in m/s, … 4: snap in m/s⁴), ENU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraState {
    /// Time from the start of the trajectory, s.
    pub t: f64,
    /// Look-from (camera position) and its derivatives 0..=4.
    pub from: [Vector3<f64>; 5],
    /// Look-at point and its derivatives 0..=4.
    pub at: [Vector3<f64>; 5],
}

impl CameraState {
    /// A camera at rest: all derivatives zero.
    pub fn at_rest(t: f64, from: Vector3<f64>, at: Vector3<f64>) -> Self {
        let z = Vector3::zeros();
        CameraState {
            t,
            from: [from, z, z, z, z],
            at: [at, z, z, z, z],
        }
    }
}

/// A camera trajectory defined on `[0, duration()]`.
pub trait Trajectory {
    /// Length of the trajectory, s.
    fn duration(&self) -> f64;
    /// The camera at time `t` (s); `t` is clamped to `[0, duration()]`, where the camera is
    /// at rest.
    fn state(&self, t: f64) -> CameraState;
}
