//! The retime problem, built once from a designed shot: the path sampled at N values of s,
//! the flatness model and the limits.
//!
//! The path parameter is the designed time normalised to [0, 1] (s = t/T), so the path's
//! s-derivatives are c⁽ᵏ⁾(s) = Tᵏ · dᵏ/dtᵏ of the designed state at t = s·T and the
//! reference progress rate is ṡ_ref = 1/T.
//!
//! The solve works in **scaled** progress derivatives, all of order one:
//! xₖ = s⁽ᵏ⁾ · T · Δt^(k−1), Δt = T/(N − 1), so the designed timing is x = (1, 0, 0, 0, 0)
//! and the Euler continuity of eq. 3.12, s⁽ᵏ⁾ᵢ₊₁ − s⁽ᵏ⁾ᵢ = Δs · s⁽ᵏ⁺¹⁾ᵢ / ṡᵢ, reads
//! xₖ,ᵢ₊₁ − xₖ,ᵢ = xₖ₊₁,ᵢ / x₁,ᵢ.

use super::jacobian::{PathSample, limit_jacobian, limit_values};
use super::limits::{LIMIT_COUNT, Limits};
use super::progress::path_derivatives;
use super::settings::RetimeSettings;
use crate::dynamics::Dynamics;
use crate::trajectory::Trajectory;
use crate::vehicle::Vehicle;

/// Scaled progress derivatives of one sample: x₁..x₅ (see the module doc).
pub type Scaled = [f64; 5];

/// The retime problem of one designed shot.
pub struct RetimeProblem<'a> {
    designed: &'a dyn Trajectory,
    dynamics: Dynamics,
    limits: Limits,
    samples: Vec<PathSample>,
    duration_s: f64,
    settings: RetimeSettings,
}

impl<'a> RetimeProblem<'a> {
    /// Samples `designed` at `settings.samples` values of s. The vehicle and settings must be
    /// valid (see [`super::RetimeError`]).
    pub fn new(
        designed: &'a dyn Trajectory,
        vehicle: &Vehicle,
        settings: &RetimeSettings,
    ) -> Result<Self, super::RetimeError> {
        settings.validate()?;
        let dynamics = Dynamics::new(vehicle)?;
        let duration_s = designed.duration();
        if !duration_s.is_finite() || duration_s <= 0.0 {
            return Err(super::RetimeError::Duration(duration_s));
        }
        let n = settings.samples;
        let samples = (0..n)
            .map(|i| {
                let s = i as f64 / (n - 1) as f64;
                let (from, at) = path_derivatives(designed, s);
                PathSample { s, from, at }
            })
            .collect();
        Ok(RetimeProblem {
            designed,
            dynamics,
            limits: Limits::of(vehicle),
            samples,
            duration_s,
            settings: settings.clone(),
        })
    }

    /// The designed shot.
    pub fn designed(&self) -> &'a dyn Trajectory {
        self.designed
    }

    /// Designed duration T, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// N, the number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Always false (N ≥ 4).
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The path samples.
    pub fn samples(&self) -> &[PathSample] {
        &self.samples
    }

    /// The settings the problem was built with.
    pub fn settings(&self) -> &RetimeSettings {
        &self.settings
    }

    /// The flatness model.
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Δt_ref = T/(N − 1), s.
    pub fn dt_ref(&self) -> f64 {
        self.duration_s / (self.samples.len() - 1) as f64
    }

    /// Physical progress derivatives [ṡ, s̈, s⃛, s⁗] (1/s … 1/s⁴) of scaled ones.
    pub fn physical(&self, x: &Scaled) -> [f64; 4] {
        let dt = self.dt_ref();
        let mut scale = 1.0 / self.duration_s;
        let mut d = [0.0; 4];
        for k in 0..4 {
            d[k] = x[k] * scale;
            scale /= dt;
        }
        d
    }

    /// Physical 5th progress derivative of a scaled x₅, 1/s⁵.
    pub fn physical_fifth(&self, x5: f64) -> f64 {
        x5 / (self.duration_s * self.dt_ref().powi(4))
    }

    /// Limit values at sample `i` with scaled progress `x`.
    pub fn values(&self, i: usize, x: &Scaled) -> [f64; LIMIT_COUNT] {
        limit_values(
            &self.dynamics,
            &self.limits,
            &self.samples[i],
            &self.physical(x),
        )
    }

    /// Limit values and Jacobian with respect to the scaled x₁..x₄ at sample `i`.
    pub fn jacobian(&self, i: usize, x: &Scaled) -> ([f64; LIMIT_COUNT], [[f64; 4]; LIMIT_COUNT]) {
        let (g, mut jac) = limit_jacobian(
            &self.dynamics,
            &self.limits,
            &self.samples[i],
            &self.physical(x),
        );
        let dt = self.dt_ref();
        let mut scale = 1.0 / self.duration_s;
        for k in 0..4 {
            for row in jac.iter_mut() {
                row[k] *= scale;
            }
            scale /= dt;
        }
        (g, jac)
    }

    /// Largest limit value over all samples for the uniform stretch by `factor` (duration
    /// factor·T), with the sample index and limit index where it occurs.
    pub fn uniform_worst(&self, factor: f64) -> (f64, usize, usize) {
        let x = [1.0 / factor, 0.0, 0.0, 0.0, 0.0];
        let mut worst = (f64::NEG_INFINITY, 0, 0);
        for i in 0..self.samples.len() {
            for (j, g) in self.values(i, &x).into_iter().enumerate() {
                let g = if g.is_nan() { f64::INFINITY } else { g };
                if g > worst.0 {
                    worst = (g, i, j);
                }
            }
        }
        worst
    }
}
