//! Analytic test trajectories: points moving as a linear term plus sinusoids, with exact
//! derivatives up to snap.

use crate::trajectory::{CameraState, Trajectory};
use nalgebra::Vector3;
use std::f64::consts::FRAC_PI_2;

/// One sinusoid per axis: amplitude·sin(ω·t + phase).
#[derive(Clone, Debug)]
pub(crate) struct Wave {
    pub amplitude: Vector3<f64>,
    pub omega: f64,
    pub phase: f64,
}

/// origin + velocity·t + Σ waves, m.
#[derive(Clone, Debug)]
pub(crate) struct Path {
    pub origin: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub waves: Vec<Wave>,
}

impl Path {
    pub fn fixed(origin: Vector3<f64>) -> Self {
        Path {
            origin,
            velocity: Vector3::zeros(),
            waves: vec![],
        }
    }

    pub fn line(origin: Vector3<f64>, velocity: Vector3<f64>) -> Self {
        Path {
            origin,
            velocity,
            waves: vec![],
        }
    }

    /// Counter-clockwise horizontal circle about `centre`, radius `r` (m), angular rate
    /// `omega` (rad/s), starting on +x of the centre.
    pub fn circle(centre: Vector3<f64>, r: f64, omega: f64) -> Self {
        Path {
            origin: centre,
            velocity: Vector3::zeros(),
            waves: vec![
                Wave {
                    amplitude: Vector3::new(r, 0.0, 0.0),
                    omega,
                    phase: FRAC_PI_2,
                },
                Wave {
                    amplitude: Vector3::new(0.0, r, 0.0),
                    omega,
                    phase: 0.0,
                },
            ],
        }
    }

    /// Derivatives 0..=4 at `t`, s.
    pub fn eval(&self, t: f64) -> [Vector3<f64>; 5] {
        let mut out = [
            self.origin + self.velocity * t,
            self.velocity,
            Vector3::zeros(),
            Vector3::zeros(),
            Vector3::zeros(),
        ];
        for w in &self.waves {
            for (k, o) in out.iter_mut().enumerate() {
                let phase = w.omega * t + w.phase + k as f64 * FRAC_PI_2;
                *o += w.amplitude * (w.omega.powi(k as i32) * phase.sin());
            }
        }
        out
    }

    /// The oscillating part only (the derivative of the path with respect to a scale of all
    /// wave amplitudes).
    pub fn waves_only(&self) -> Self {
        Path {
            origin: Vector3::zeros(),
            velocity: Vector3::zeros(),
            waves: self.waves.clone(),
        }
    }
}

/// A camera trajectory made of two analytic paths.
#[derive(Clone, Debug)]
pub(crate) struct Analytic {
    pub from: Path,
    pub at: Path,
    pub duration: f64,
}

impl Trajectory for Analytic {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn state(&self, t: f64) -> CameraState {
        let t = t.clamp(0.0, self.duration);
        CameraState {
            t,
            from: self.from.eval(t),
            at: self.at.eval(t),
        }
    }
}

/// A general test trajectory whose jerk and snap vary in every axis, with the look-at point
/// also moving and staying well away from the vertical.
pub(crate) fn wiggle() -> Analytic {
    Analytic {
        from: Path {
            origin: Vector3::new(0.0, 0.0, 20.0),
            velocity: Vector3::new(1.0, 0.5, 0.2),
            waves: vec![
                Wave {
                    amplitude: Vector3::new(3.0, -2.0, 1.0),
                    omega: 0.7,
                    phase: 0.3,
                },
                Wave {
                    amplitude: Vector3::new(-1.0, 2.5, 0.5),
                    omega: 1.3,
                    phase: 1.1,
                },
                Wave {
                    amplitude: Vector3::new(0.4, 0.3, -0.6),
                    omega: 2.1,
                    phase: -0.4,
                },
            ],
        },
        at: Path {
            origin: Vector3::new(30.0, 10.0, 0.0),
            velocity: Vector3::new(-0.5, 0.0, 0.0),
            waves: vec![Wave {
                amplitude: Vector3::new(4.0, 6.0, 1.0),
                omega: 0.5,
                phase: 0.0,
            }],
        },
        duration: 10.0,
    }
}
