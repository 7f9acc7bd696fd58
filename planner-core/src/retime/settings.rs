//! Every tunable of the retime, with documented defaults.
//!
//! Defaults follow Roberts & Hanrahan 2016 / Roberts 2019 ch. 3 where the thesis gives a value
//! (λ_prop = 0.3, λ_fixed = 0.001, 100 samples); the others are this implementation's and say
//! why they are what they are.

use serde::{Deserialize, Serialize};

/// Tunables of [`crate::retime::retime`]. Build with `RetimeSettings::default()` and override
/// fields, or with the `with_*` builder methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RetimeSettings {
    /// N: samples of the path parameter s ∈ [0, 1] in the optimisation (the thesis uses
    /// 100). Default 100; at least 4.
    pub samples: usize,
    /// The fine-grid check evaluates the exact dynamics at `fine_factor · (N − 1) + 1`
    /// instants, uniformly in time. Default 4 (the minimum); at least 4.
    pub fine_factor: usize,
    /// The fine grid is also never coarser than this step, s (the default grid of
    /// [`crate::feasibility`], so both checkers see the same instants' density), except on a
    /// plan more than 4× slower than the design, whose grid stops growing there
    /// ([`crate::retime::check::MAX_SLOWDOWN_DENSITY`]). Default 0.02.
    pub fine_max_step_s: f64,
    /// λ_prop of eq. 3.18. Our path parameter is the designed time, so the reference's 5th
    /// progress derivative is zero and eq. 3.18 would collapse to |v| ≤ λ_fixed. We keep its
    /// intent (a smooth, C4 progress that is not much rougher than the reference) with
    /// |s⁽⁵⁾| ≤ (λ_prop + λ_fixed) · ṡ_ref / τ⁴, τ = `transition_fraction` · T: the 5th
    /// derivative of a change of the progress rate by λ_prop·ṡ_ref spread over τ. In the
    /// scaled variables of the solve this is |x₅| ≤ (λ_prop + λ_fixed)·(Δt_ref/τ)⁴,
    /// Δt_ref = T/(N − 1). Looser bounds let the Euler-discretised rates jump between
    /// neighbouring samples (the fine-grid check then fails by tens of %); on the generated
    /// shots τ = T/25 … T/16 changes the retimed duration by < 0.5 %, so it does not bind the
    /// timing. Default 0.3 (thesis).
    pub lambda_prop: f64,
    /// λ_fixed of eq. 3.18, in the same scaled unit. Default 0.001 (thesis).
    pub lambda_fixed: f64,
    /// τ/T of the 5th-derivative bound above: the shortest time, as a fraction of the
    /// designed duration, over which the progress rate may change by λ_prop·ṡ_ref.
    /// Default 0.05 (five samples of the default grid).
    pub transition_fraction: f64,
    /// Slowest local progress rate allowed, as a fraction of ṡ_ref (ṡ > 0 keeps the camera
    /// moving forward along the path). Default 0.002 (locally 500× slower than designed).
    pub min_rate_fraction: f64,
    /// Fastest local progress rate allowed, as a multiple of ṡ_ref (bounds the fastest-time
    /// solve where the path is at rest). Default 50.
    pub max_rate_multiple: f64,
    /// Largest number of QPs in one solve (one QP sequence on one grid). Default 40.
    pub max_iterations: usize,
    /// Stop when an accepted step changes no ṡᵢ by more than this fraction. Default 1e-3:
    /// over the Horus shots the flown durations agree with 1e-4 to 0.01 s, with 1–11 fewer
    /// QPs per shot (the last steps of a converging sequence change the timing by < 0.1 %).
    pub step_tolerance: f64,
    /// Largest normalised constraint violation counted as satisfied on the optimisation grid
    /// (constraint values are divided by the limit's range). Default 1e-6.
    pub feasibility_tolerance: f64,
    /// Initial weight of the proximal (trust-region) term Σ((ṡ − ṡ̄)/ṡ̄)². Default 0.1.
    pub initial_trust_weight: f64,
    /// Exact-penalty weight μ on constraint violation in the merit function (it must exceed the
    /// constraints' multipliers, which are O(1) in the normalised units). Default 10.
    pub penalty: f64,
    /// Smallest raise of the normalised safety margin of the two samples around a fine-grid
    /// violation of a refused step (the raise is max(1.5 × the excess, this)).
    /// Default 0.02 (2 % of each limit's range).
    pub tighten_step: f64,
    /// Largest normalised margin of a sample. Default 0.2: a hovering iris-plus is 0.35–0.65
    /// of the thrust range from its thrust limits (2.59 N and 3.70 N in 0–7.5 N), so a margin
    /// near that would leave no timing at all (the QP sequence would stall at its
    /// start).
    pub max_margin: f64,
    /// Relative tolerance of the stretch-factor bisection. Default 1e-3.
    pub stretch_tolerance: f64,
    /// Largest stretch factor tried; beyond it timing is considered unable to fix the shot.
    /// Default 100.
    pub max_stretch: f64,
    /// Also solve for the fastest feasible duration along the path (a second QP sequence
    /// minimising Σ Δs/ṡ). Default true.
    pub report_fastest: bool,
    /// Iteration limit of each Clarabel QP. Default 100.
    pub qp_max_iter: u32,
    /// Clarabel's duality-gap (absolute and relative) and feasibility tolerances of each QP.
    /// Default 1e-6: each QP is only a step of the sequence, whose acceptance is decided on
    /// the exact merit function and whose result is confirmed on the fine grid, so Clarabel's
    /// 1e-8 buys nothing; measured over the Horus shots it saves ≈ 10 % of the IPM iterations.
    pub qp_tolerance: f64,
    /// A limit enters the QPs of a solve once its normalised value at an iterate or a trial
    /// step is above −`screen_distance` (within this fraction of its range of the bound), and
    /// stays in. Far-away limits cannot bind within one trust-region step, and a step that
    /// breaks one is rejected by the exact merit function (which sees every limit) and retried
    /// with it added. Default 0.3: on the Horus and generated shots at N = 100 this keeps
    /// 0.5–6 % of the 12 N limit rows (6–75 of 1 200).
    pub screen_distance: f64,
}

impl Default for RetimeSettings {
    fn default() -> Self {
        RetimeSettings {
            samples: 100,
            fine_factor: 4,
            fine_max_step_s: 0.02,
            lambda_prop: 0.3,
            lambda_fixed: 0.001,
            transition_fraction: 0.05,
            min_rate_fraction: 0.002,
            max_rate_multiple: 50.0,
            max_iterations: 40,
            step_tolerance: 1e-3,
            feasibility_tolerance: 1e-6,
            initial_trust_weight: 0.1,
            penalty: 10.0,
            tighten_step: 0.02,
            max_margin: 0.2,
            stretch_tolerance: 1e-3,
            max_stretch: 100.0,
            report_fastest: true,
            qp_max_iter: 100,
            qp_tolerance: 1e-6,
            screen_distance: 0.3,
        }
    }
}

/// A setting that is out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("retime.{field}: {reason}")]
pub struct SettingsError {
    /// The field's name.
    pub field: &'static str,
    /// What is wrong and what to use instead.
    pub reason: String,
}

impl RetimeSettings {
    /// Sets the number of optimisation samples N.
    pub fn with_samples(mut self, samples: usize) -> Self {
        self.samples = samples;
        self
    }

    /// Sets whether the fastest feasible duration is computed.
    pub fn with_report_fastest(mut self, on: bool) -> Self {
        self.report_fastest = on;
        self
    }

    /// The bound on the scaled 5th progress derivative,
    /// |x₅| ≤ (λ_prop + λ_fixed)·(1/(transition_fraction·(N − 1)))⁴.
    pub fn fifth_bound_scaled(&self) -> f64 {
        let m = self.transition_fraction * (self.samples.max(2) - 1) as f64;
        (self.lambda_prop + self.lambda_fixed) / m.powi(4)
    }

    /// Checks every field; the error names the field and a valid value.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let err = |field, reason: String| Err(SettingsError { field, reason });
        if self.samples < 4 {
            return err(
                "samples",
                format!("must be at least 4 (default 100), got {}", self.samples),
            );
        }
        if self.fine_factor < 4 {
            return err(
                "fine_factor",
                format!("must be at least 4 (default 4), got {}", self.fine_factor),
            );
        }
        let positive = [
            ("fine_max_step_s", self.fine_max_step_s),
            ("lambda_prop", self.lambda_prop),
            ("transition_fraction", self.transition_fraction),
            ("min_rate_fraction", self.min_rate_fraction),
            ("step_tolerance", self.step_tolerance),
            ("feasibility_tolerance", self.feasibility_tolerance),
            ("initial_trust_weight", self.initial_trust_weight),
            ("penalty", self.penalty),
            ("tighten_step", self.tighten_step),
            ("max_margin", self.max_margin),
            ("screen_distance", self.screen_distance),
            ("stretch_tolerance", self.stretch_tolerance),
        ];
        for (field, v) in positive {
            if !v.is_finite() || v <= 0.0 {
                return err(field, format!("must be a finite number > 0, got {v}"));
            }
        }
        if !self.lambda_fixed.is_finite() || self.lambda_fixed < 0.0 {
            return err(
                "lambda_fixed",
                format!(
                    "must be a finite number ≥ 0 (default 0.001), got {}",
                    self.lambda_fixed
                ),
            );
        }
        if !self.max_rate_multiple.is_finite() || self.max_rate_multiple <= 1.0 {
            return err(
                "max_rate_multiple",
                format!("must be > 1 (default 50), got {}", self.max_rate_multiple),
            );
        }
        if self.min_rate_fraction >= 1.0 {
            return err(
                "min_rate_fraction",
                format!(
                    "must be < 1 (default 0.002), got {}",
                    self.min_rate_fraction
                ),
            );
        }
        if !self.max_stretch.is_finite() || self.max_stretch <= 1.0 {
            return err(
                "max_stretch",
                format!("must be > 1 (default 100), got {}", self.max_stretch),
            );
        }
        if self.max_iterations == 0 {
            return err("max_iterations", "must be at least 1 (default 40)".into());
        }
        if self.qp_max_iter == 0 {
            return err("qp_max_iter", "must be at least 1 (default 100)".into());
        }
        if !(self.qp_tolerance > 0.0 && self.qp_tolerance < 1e-2) {
            return err(
                "qp_tolerance",
                format!(
                    "must be in (0, 0.01) (default 1e-6), got {}",
                    self.qp_tolerance
                ),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_cite_the_thesis() {
        let s = RetimeSettings::default();
        s.validate().unwrap();
        assert_eq!(
            (s.lambda_prop, s.lambda_fixed, s.samples),
            (0.3, 0.001, 100)
        );
    }

    #[test]
    fn rejects_too_few_samples_naming_the_field() {
        let e = RetimeSettings::default()
            .with_samples(2)
            .validate()
            .unwrap_err();
        assert_eq!(e.field, "samples");
    }
}
