//! Minimum-snap piecewise polynomials through given points (thesis eq. 2.2).
//!
//! A spline over knots `x₀ < x₁ < … < x_m` is made of `m` segments; segment `i` is a
//! polynomial of the local parameter `ū = (x − xᵢ)/hᵢ ∈ [0, 1]`, `hᵢ = xᵢ₊₁ − xᵢ`. The
//! coefficients minimise `Σᵢ ∫₀¹ (d⁴pᵢ/dū⁴)² dū` subject to
//! - interpolation: `pᵢ(0) = yᵢ`, `pᵢ(1) = yᵢ₊₁`;
//! - C4 continuity at interior knots, with the segment-width scaling of the derivatives:
//!   `pᵢ⁽ᵏ⁾(1)/hᵢᵏ = pᵢ₊₁⁽ᵏ⁾(0)/hᵢ₊₁ᵏ` for k = 1..4, so the spline is C4 in `x`;
//! - the [`EndConditions`] the caller asks for (derivatives with respect to `x`).
//!
//! The equality-constrained quadratic programme is solved as one sparse KKT system with
//! faer's sparse LU; a vector curve shares the factorisation between its three axes.

use faer::Mat;
use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::Vector3;

/// Highest polynomial degree supported.
pub const MAX_DEGREE: usize = 9;

/// Prescribed derivatives (with respect to the knot parameter `x`) at the two ends.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EndConditions {
    /// `(order k ≥ 1, value of d^k y/dx^k)` at the first knot.
    pub start: Vec<(usize, f64)>,
    /// `(order k ≥ 1, value of d^k y/dx^k)` at the last knot.
    pub end: Vec<(usize, f64)>,
}

impl EndConditions {
    /// Derivatives 1..=4 zero at both ends: the curve starts and ends at rest, C4-joined
    /// to a constant.
    pub fn rest() -> Self {
        let z: Vec<(usize, f64)> = (1..=4).map(|k| (k, 0.0)).collect();
        EndConditions {
            start: z.clone(),
            end: z,
        }
    }

    /// The free ends used for keyframe positions: no prescribed derivatives when there are
    /// at least four knots (the minimiser is then unique and reproduces any cubic exactly);
    /// with three knots the 3rd derivative at the start is zero (the spline is the
    /// interpolating quadratic), with two knots the 2nd and 3rd are (a straight line).
    pub fn natural(knot_count: usize) -> Self {
        let start = match knot_count {
            0..=2 => vec![(2, 0.0), (3, 0.0)],
            3 => vec![(3, 0.0)],
            _ => vec![],
        };
        EndConditions { start, end: vec![] }
    }
}

/// Why a spline could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SplineError {
    /// Fewer than two knots.
    #[error("a spline needs at least 2 knots, got {0}")]
    TooFewKnots(usize),
    /// Knots must be finite and strictly increasing.
    #[error("knot {index} ({value}) is not finite and greater than the previous knot")]
    KnotsNotIncreasing { index: usize, value: f64 },
    /// A value to interpolate is NaN or infinite.
    #[error("value {index} is not finite")]
    NonFiniteValue { index: usize },
    /// Degree outside 7..=9 or more end conditions than the degree allows.
    #[error(
        "degree {degree} with {conditions} end conditions on {segments} segment(s) is over-determined"
    )]
    OverDetermined {
        degree: usize,
        conditions: usize,
        segments: usize,
    },
    /// The KKT system is singular (end conditions inconsistent with the degree).
    #[error("the spline's KKT system is singular")]
    Singular,
}

/// A scalar piecewise polynomial, C4 across its knots.
#[derive(Clone, Debug, PartialEq)]
pub struct Spline {
    knots: Vec<f64>,
    degree: usize,
    /// `coeffs[i * (degree + 1) + j]`: coefficient of `ū^j` in segment `i`.
    coeffs: Vec<f64>,
}

/// A curve in 3-D whose axes are [`Spline`]s on the same knots.
#[derive(Clone, Debug, PartialEq)]
pub struct SplineCurve {
    axes: [Spline; 3],
}

/// A constraint row divided by its largest coefficient (for a zero right-hand side).
fn normalised(mut e: Vec<(usize, f64)>) -> Vec<(usize, f64)> {
    let big = e.iter().map(|x| x.1.abs()).fold(0.0, f64::max);
    for x in &mut e {
        x.1 /= big;
    }
    e
}

/// `n! / (n − k)!` (the k-th derivative factor of `ū^n`), 0 when k > n.
fn falling(n: usize, k: usize) -> f64 {
    if k > n {
        return 0.0;
    }
    ((n - k + 1)..=n).map(|v| v as f64).product()
}

/// The equality-constrained minimum-snap problem for given knots, degree and ends:
/// objective triplets (upper and lower halves of Q) and one sparse row per equality.
struct Problem {
    /// At each end, the lowest derivative order not prescribed zero.
    first_free: [usize; 2],
    nvar: usize,
    nc: usize,
    h: Vec<f64>,
    objective: Vec<(usize, usize, f64)>,
    rows: Vec<(Vec<(usize, f64)>, RowRhs)>,
}

impl Problem {
    fn new(knots: &[f64], degree: usize, ends: &EndConditions) -> Result<Self, SplineError> {
        let m = check_knots(knots)?;
        let nc = degree + 1;
        let nvar = m * nc;
        let nrows = 2 * m + 4 * (m - 1) + ends.start.len() + ends.end.len();
        if !(7..=MAX_DEGREE).contains(&degree) || nrows > nvar {
            return Err(SplineError::OverDetermined {
                degree,
                conditions: ends.start.len() + ends.end.len(),
                segments: m,
            });
        }
        let h: Vec<f64> = knots.windows(2).map(|w| w[1] - w[0]).collect();
        // Objective: ∫₀¹ (p⁗)² dū = cᵀ Q c, Q_jk = (j)₄ (k)₄ / (j + k − 7).
        let mut objective = Vec::with_capacity(m * (nc - 4) * (nc - 4));
        for i in 0..m {
            for j in 4..nc {
                for k in 4..nc {
                    objective.push((
                        i * nc + j,
                        i * nc + k,
                        falling(j, 4) * falling(k, 4) / (j + k - 7) as f64,
                    ));
                }
            }
        }
        let mut rows = Vec::with_capacity(nrows);
        for i in 0..m {
            rows.push((vec![(i * nc, 1.0)], RowRhs::Value(i)));
            rows.push((
                (0..nc).map(|j| (i * nc + j, 1.0)).collect(),
                RowRhs::Value(i + 1),
            ));
        }
        for i in 0..m - 1 {
            // pᵢ⁽ᵏ⁾(1)·ρᵏ − pᵢ₊₁⁽ᵏ⁾(0)·ρ⁻ᵏ = 0 with ρ = √(hᵢ₊₁/hᵢ): the scaled equality
            // pᵢ⁽ᵏ⁾(1)/hᵢᵏ = pᵢ₊₁⁽ᵏ⁾(0)/hᵢ₊₁ᵏ, balanced between the two sides.
            let rho = (h[i + 1] / h[i]).sqrt();
            for k in 1..=4 {
                let mut e: Vec<(usize, f64)> = (k..nc)
                    .map(|j| (i * nc + j, falling(j, k) * rho.powi(k as i32)))
                    .collect();
                e.push(((i + 1) * nc + k, -falling(k, k) / rho.powi(k as i32)));
                rows.push((normalised(e), RowRhs::Zero));
            }
        }
        for &(k, v) in &ends.start {
            rows.push((
                vec![(k, 1.0)],
                RowRhs::Fixed(v * h[0].powi(k as i32) / falling(k, k)),
            ));
        }
        for &(k, v) in &ends.end {
            let e: Vec<(usize, f64)> = (k..nc).map(|j| ((m - 1) * nc + j, falling(j, k))).collect();
            let big = e.iter().map(|x| x.1.abs()).fold(0.0, f64::max);
            rows.push((
                normalised(e),
                RowRhs::Fixed(v * h[m - 1].powi(k as i32) / big),
            ));
        }
        let first_free = |c: &[(usize, f64)]| {
            (1..nc)
                .find(|&k| !c.iter().any(|&(o, v)| o == k && v == 0.0))
                .unwrap_or(nc)
        };
        Ok(Problem {
            first_free: [first_free(&ends.start), first_free(&ends.end)],
            nvar,
            nc,
            h,
            objective,
            rows,
        })
    }

    fn rhs(&self, ys: &[f64]) -> Vec<f64> {
        self.rows
            .iter()
            .map(|(_, r)| match *r {
                RowRhs::Value(i) => ys[i],
                RowRhs::Zero => 0.0,
                RowRhs::Fixed(v) => v,
            })
            .collect()
    }

    /// Solves the KKT system `[Q Aᵀ; A 0]` by sparse LU for each right-hand side.
    fn solve_kkt(&self, values: &[&[f64]]) -> Result<Vec<Vec<f64>>, SplineError> {
        let nvar = self.nvar;
        let n = nvar + self.rows.len();
        let mut t: Vec<Triplet<usize, usize, f64>> = self
            .objective
            .iter()
            .map(|&(r, c, v)| Triplet::new(r, c, v))
            .collect();
        for (r, (entries, _)) in self.rows.iter().enumerate() {
            for &(col, v) in entries {
                t.push(Triplet::new(nvar + r, col, v));
                t.push(Triplet::new(col, nvar + r, v));
            }
        }
        let kkt = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t)
            .map_err(|_| SplineError::Singular)?;
        let lu = kkt.sp_lu().map_err(|_| SplineError::Singular)?;
        let mut out = Vec::with_capacity(values.len());
        for ys in values {
            let mut b = Mat::<f64>::zeros(n, 1);
            for (r, v) in self.rhs(ys).into_iter().enumerate() {
                b[(nvar + r, 0)] = v;
            }
            let mut x = lu.solve(&b);
            // Two steps of iterative refinement against the assembled system.
            for _ in 0..2 {
                let r = &b - &kkt * &x;
                let dx = lu.solve(&r);
                x += &dx;
            }
            let sol: Vec<f64> = (0..nvar).map(|i| x[(i, 0)]).collect();
            if sol.iter().any(|v| !v.is_finite()) {
                return Err(SplineError::Singular);
            }
            out.push(sol);
        }
        Ok(out)
    }

    /// Solves the problem with the extra inequalities `dy/dx ≥ 0` at `samples` evenly
    /// spaced points inside every segment (and at interior knots), as a QP with Clarabel.
    fn solve_nondecreasing(&self, ys: &[f64], samples: usize) -> Result<Vec<f64>, SplineError> {
        use clarabel::algebra::CscMatrix;
        use clarabel::solver::{
            DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
            ZeroConeT,
        };
        let (nvar, nc) = (self.nvar, self.nc);
        let m = self.h.len();
        // Clarabel wants the upper triangle of P; scale the objective to O(1).
        let scale = 1.0 / self.objective.iter().map(|e| e.2.abs()).fold(0.0, f64::max);
        let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
        for &(r, c, v) in &self.objective {
            if r <= c {
                pi.push(r);
                pj.push(c);
                pv.push(v * scale);
            }
        }
        let p = CscMatrix::new_from_triplets(nvar, nvar, pi, pj, pv);
        let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
        let mut b = self.rhs(ys);
        for (r, (entries, _)) in self.rows.iter().enumerate() {
            for &(col, v) in entries {
                ai.push(r);
                aj.push(col);
                av.push(v);
            }
        }
        let n_eq = self.rows.len();
        let mut row = n_eq;
        for i in 0..m {
            for s in 1..=samples {
                // −h·dy/dx = −Σ j c_j ū^(j−1) ≤ 0 at ū = s/(samples+1), and at ū = 1 for
                // interior knots.
                let u = if s == samples && i + 1 < m {
                    1.0
                } else {
                    s as f64 / (samples + 1) as f64
                };
                // Rows scaled to a largest entry of 1: the rows near ū = 0 are tiny otherwise.
                let big = (1..nc)
                    .map(|j| j as f64 * u.powi(j as i32 - 1))
                    .fold(0.0, f64::max);
                for j in 1..nc {
                    ai.push(row);
                    aj.push(i * nc + j);
                    av.push(-(j as f64) * u.powi(j as i32 - 1) / big);
                }
                b.push(0.0);
                row += 1;
            }
        }
        // Next to an end whose derivatives 1..k−1 are zero, y − y_end ≈ c·(x − x_end)^k, so
        // y' ≥ 0 there needs y⁽ᵏ⁾ ≥ 0 at the start and (−1)^(k−1)·y⁽ᵏ⁾ ≥ 0 at the end;
        // without these rows the curve could dip between an end and its first sample point.
        let k0 = self.first_free[0];
        if k0 >= 2 && k0 < nc {
            ai.push(row);
            aj.push(k0);
            av.push(-1.0);
            b.push(0.0);
            row += 1;
        }
        let k1 = self.first_free[1];
        if k1 >= 2 && k1 < nc {
            let sign = if k1 % 2 == 1 { 1.0 } else { -1.0 };
            for j in k1..nc {
                ai.push(row);
                aj.push((m - 1) * nc + j);
                av.push(-sign * falling(j, k1) / falling(nc - 1, k1));
            }
            b.push(0.0);
            row += 1;
        }
        let a = CscMatrix::new_from_triplets(row, nvar, ai, aj, av);
        let q = vec![0.0; nvar];
        let cones = [ZeroConeT(n_eq), NonnegativeConeT(row - n_eq)];
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(200)
            // No iterative refinement: the caller checks monotonicity itself, and refinement
            // was 60–75 % of the solve time (a 440-keyframe shot: 970 → 390 ms to build).
            .iterative_refinement_enable(false)
            .build()
            .expect("valid settings");
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|_| SplineError::Singular)?;
        solver.solve();
        // Interior-point methods can stop short of their tolerances on such degenerate
        // problems (many nearly active inequalities); the answer is used whenever it
        // actually satisfies the equalities, whatever the status says. The caller checks
        // monotonicity itself.
        let x = solver.solution.x.clone();
        let residual = self
            .rows
            .iter()
            .zip(self.rhs(ys))
            .map(|((e, _), r)| (e.iter().map(|&(c, v)| v * x[c]).sum::<f64>() - r).abs())
            .fold(0.0, f64::max);
        let usable = matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) || residual < 1e-7;
        if usable && x.iter().all(|v| v.is_finite()) {
            Ok(x)
        } else {
            Err(SplineError::Singular)
        }
    }
}

#[derive(Clone, Copy)]
enum RowRhs {
    Value(usize),
    Zero,
    Fixed(f64),
}

impl Spline {
    /// The minimum-snap spline of `degree` (7 to 9) through `(knots[i], values[i])`.
    pub fn fit(
        knots: &[f64],
        values: &[f64],
        degree: usize,
        ends: &EndConditions,
    ) -> Result<Self, SplineError> {
        check_values(values, knots.len())?;
        let mut sol = Problem::new(knots, degree, ends)?.solve_kkt(&[values])?;
        Ok(Spline {
            knots: knots.to_vec(),
            degree,
            coeffs: sol.remove(0),
        })
    }

    /// Like [`Spline::fit`] with the extra constraint that the spline never decreases:
    /// `dy/dx ≥ 0` at `samples_per_segment` evenly spaced points inside each segment and at
    /// the interior knots (a QP solved with Clarabel). The values must be non-decreasing.
    pub fn fit_nondecreasing(
        knots: &[f64],
        values: &[f64],
        degree: usize,
        ends: &EndConditions,
        samples_per_segment: usize,
    ) -> Result<Self, SplineError> {
        check_values(values, knots.len())?;
        let coeffs =
            Problem::new(knots, degree, ends)?.solve_nondecreasing(values, samples_per_segment)?;
        Ok(Spline {
            knots: knots.to_vec(),
            degree,
            coeffs,
        })
    }

    /// The spline that stops at every knot: each segment is `yᵢ + (yᵢ₊₁ − yᵢ)·S(ū)` with the
    /// degree-9 smoothstep `S(ū) = 126ū⁵ − 420ū⁶ + 540ū⁷ − 315ū⁸ + 70ū⁹`, whose derivatives
    /// 1..=4 vanish at both ends. C4, and monotone wherever the values are.
    pub fn rest_to_rest(knots: &[f64], values: &[f64]) -> Result<Self, SplineError> {
        check_values(values, knots.len())?;
        check_knots(knots)?;
        let s = [0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0];
        let mut coeffs = Vec::with_capacity((knots.len() - 1) * 10);
        for w in values.windows(2) {
            let d = w[1] - w[0];
            coeffs.extend(
                s.iter()
                    .enumerate()
                    .map(|(j, c)| if j == 0 { w[0] } else { c * d }),
            );
        }
        Ok(Spline {
            knots: knots.to_vec(),
            degree: 9,
            coeffs,
        })
    }

    /// The knots, in the parameter's unit.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// Polynomial degree of every segment.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// Index of the segment containing `x` (clamped to the spline's range).
    pub fn segment_of(&self, x: f64) -> usize {
        let m = self.knots.len() - 1;
        match self.knots.partition_point(|&k| k <= x) {
            0 => 0,
            i => (i - 1).min(m - 1),
        }
    }

    /// Value and derivatives 1..=4 with respect to `x` at `x`; outside the knots the
    /// end segments' polynomials are evaluated at the clamped parameter.
    pub fn eval(&self, x: f64) -> [f64; 5] {
        let i = self.segment_of(x);
        self.eval_in(i, x)
    }

    /// Like [`Spline::eval`] but in a given segment (used at knots to read one side).
    pub fn eval_in(&self, i: usize, x: f64) -> [f64; 5] {
        let h = self.knots[i + 1] - self.knots[i];
        let u = ((x - self.knots[i]) / h).clamp(0.0, 1.0);
        let nc = self.degree + 1;
        let c = &self.coeffs[i * nc..(i + 1) * nc];
        let mut out = [0.0; 5];
        let mut inv_h = 1.0;
        for (k, o) in out.iter_mut().enumerate() {
            // Horner on the k-th derivative polynomial.
            let mut acc = 0.0;
            for j in (k..nc).rev() {
                acc = acc * u + c[j] * FALLING[j][k];
            }
            *o = acc * inv_h;
            inv_h /= h;
        }
        out
    }

    /// The value only, in segment `i`.
    pub fn value_in(&self, i: usize, x: f64) -> f64 {
        let h = self.knots[i + 1] - self.knots[i];
        let u = ((x - self.knots[i]) / h).clamp(0.0, 1.0);
        let nc = self.degree + 1;
        self.coeffs[i * nc..(i + 1) * nc]
            .iter()
            .rev()
            .fold(0.0, |acc, &c| acc * u + c)
    }

    /// The first derivative only, in segment `i` (what arc-length quadrature needs).
    pub fn derivative_in(&self, i: usize, x: f64) -> f64 {
        let h = self.knots[i + 1] - self.knots[i];
        let u = ((x - self.knots[i]) / h).clamp(0.0, 1.0);
        let nc = self.degree + 1;
        let c = &self.coeffs[i * nc..(i + 1) * nc];
        let mut acc = 0.0;
        for j in (1..nc).rev() {
            acc = acc * u + c[j] * j as f64;
        }
        acc / h
    }
}

/// `FALLING[n][k] = n! / (n − k)!` for n ≤ [`MAX_DEGREE`], k ≤ 4 (0 when k > n).
const FALLING: [[f64; 5]; MAX_DEGREE + 1] = {
    let mut t = [[0.0; 5]; MAX_DEGREE + 1];
    let mut n = 0;
    while n <= MAX_DEGREE {
        let mut k = 0;
        while k <= 4 && k <= n {
            let mut v = 1.0;
            let mut f = n - k + 1;
            while f <= n {
                v *= f as f64;
                f += 1;
            }
            t[n][k] = v;
            k += 1;
        }
        n += 1;
    }
    t
};

/// Checks that there are at least two knots, finite and strictly increasing; returns the
/// number of segments.
fn check_knots(knots: &[f64]) -> Result<usize, SplineError> {
    let m = knots
        .len()
        .checked_sub(1)
        .filter(|&m| m >= 1)
        .ok_or(SplineError::TooFewKnots(knots.len()))?;
    for (i, w) in knots.windows(2).enumerate() {
        let increasing = w[1].partial_cmp(&w[0]) == Some(std::cmp::Ordering::Greater);
        if !increasing || !w[1].is_finite() || !w[0].is_finite() {
            return Err(SplineError::KnotsNotIncreasing {
                index: i + 1,
                value: w[1],
            });
        }
    }
    Ok(m)
}

fn check_values(values: &[f64], knots: usize) -> Result<(), SplineError> {
    if values.len() != knots {
        return Err(SplineError::TooFewKnots(values.len().min(knots)));
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(SplineError::NonFiniteValue { index }),
        None => Ok(()),
    }
}

impl SplineCurve {
    /// The minimum-snap curve of `degree` through `points` at parameters `knots`; the three
    /// axes share one KKT factorisation.
    pub fn fit(
        knots: &[f64],
        points: &[Vector3<f64>],
        degree: usize,
        ends: &[EndConditions; 3],
    ) -> Result<Self, SplineError> {
        let cols: Vec<Vec<f64>> = (0..3)
            .map(|a| points.iter().map(|p| p[a]).collect())
            .collect();
        for c in &cols {
            check_values(c, knots.len())?;
        }
        let axes = if ends[0] == ends[1] && ends[1] == ends[2] {
            let mut sol = Problem::new(knots, degree, &ends[0])?
                .solve_kkt(&[&cols[0], &cols[1], &cols[2]])?
                .into_iter();
            let mut next = || Spline {
                knots: knots.to_vec(),
                degree,
                coeffs: sol.next().expect("three solutions"),
            };
            [next(), next(), next()]
        } else {
            [
                Spline::fit(knots, &cols[0], degree, &ends[0])?,
                Spline::fit(knots, &cols[1], degree, &ends[1])?,
                Spline::fit(knots, &cols[2], degree, &ends[2])?,
            ]
        };
        Ok(SplineCurve { axes })
    }

    /// [`SplineCurve::fit`] with natural (free) ends on every axis
    /// ([`EndConditions::natural`]).
    pub fn fit_natural(
        knots: &[f64],
        points: &[Vector3<f64>],
        degree: usize,
    ) -> Result<Self, SplineError> {
        let ends = EndConditions::natural(knots.len());
        Self::fit(knots, points, degree, &[ends.clone(), ends.clone(), ends])
    }

    /// The knots (parameter values of the interpolated points).
    pub fn knots(&self) -> &[f64] {
        self.axes[0].knots()
    }

    /// Point and derivatives 1..=4 with respect to the parameter at `x`.
    pub fn eval(&self, x: f64) -> [Vector3<f64>; 5] {
        let i = self.axes[0].segment_of(x);
        self.eval_in(i, x)
    }

    /// Like [`SplineCurve::eval`] but in a given segment.
    pub fn eval_in(&self, i: usize, x: f64) -> [Vector3<f64>; 5] {
        let [a, b, c] = [
            self.axes[0].eval_in(i, x),
            self.axes[1].eval_in(i, x),
            self.axes[2].eval_in(i, x),
        ];
        std::array::from_fn(|k| Vector3::new(a[k], b[k], c[k]))
    }

    /// The first derivative d/dū only, in segment `i`.
    pub fn derivative_in(&self, i: usize, x: f64) -> Vector3<f64> {
        Vector3::new(
            self.axes[0].derivative_in(i, x),
            self.axes[1].derivative_in(i, x),
            self.axes[2].derivative_in(i, x),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cubic(x: f64) -> [f64; 5] {
        // y = 0.5x³ − 2x² + x + 3
        [
            0.5 * x.powi(3) - 2.0 * x * x + x + 3.0,
            1.5 * x * x - 4.0 * x + 1.0,
            3.0 * x - 4.0,
            3.0,
            0.0,
        ]
    }

    #[test]
    fn reproduces_a_cubic_exactly_on_uneven_knots() {
        let knots = [0.0, 0.7, 1.9, 2.2, 4.0, 7.5];
        let values: Vec<f64> = knots.iter().map(|&x| cubic(x)[0]).collect();
        let s = Spline::fit(&knots, &values, 7, &EndConditions::natural(knots.len())).unwrap();
        for i in 0..=300 {
            let x = 7.5 * i as f64 / 300.0;
            let got = s.eval(x);
            let want = cubic(x);
            for k in 0..5 {
                assert!(
                    (got[k] - want[k]).abs() < 1e-7 * (1.0 + want[k].abs()),
                    "x={x} k={k}: {} vs {}",
                    got[k],
                    want[k]
                );
            }
        }
    }

    #[test]
    fn two_knots_give_a_line_three_a_quadratic() {
        let s = Spline::fit(&[0.0, 10.0], &[1.0, 6.0], 7, &EndConditions::natural(2)).unwrap();
        for x in [0.0, 2.5, 5.0, 10.0] {
            let e = s.eval(x);
            assert!(
                (e[0] - (1.0 + 0.5 * x)).abs() < 1e-10
                    && (e[1] - 0.5).abs() < 1e-10
                    && e[2].abs() < 1e-9
            );
        }
        let q = |x: f64| 2.0 * x * x - x;
        let s = Spline::fit(
            &[0.0, 1.0, 3.0],
            &[q(0.0), q(1.0), q(3.0)],
            7,
            &EndConditions::natural(3),
        )
        .unwrap();
        for x in [0.5, 2.0, 2.9] {
            assert!((s.eval(x)[0] - q(x)).abs() < 1e-9);
        }
    }

    #[test]
    fn rest_ends_have_zero_derivatives_and_single_segment_is_smoothstep() {
        let s = Spline::fit(&[0.0, 2.0], &[0.0, 1.0], 9, &EndConditions::rest()).unwrap();
        for x in [0.0, 2.0] {
            let e = s.eval(x);
            for (k, d) in e.iter().enumerate().skip(1) {
                assert!(d.abs() < 1e-9, "derivative {k} at {x}: {d}");
            }
        }
        assert!((s.eval(1.0)[0] - 0.5).abs() < 1e-12);
        let d = (0..=100)
            .map(|i| s.eval(0.02 * i as f64)[1])
            .fold(f64::INFINITY, f64::min);
        assert!(d >= -1e-12);
    }

    #[test]
    fn rest_to_rest_stops_at_every_knot_and_is_monotone() {
        let s = Spline::rest_to_rest(&[0.0, 1.0, 4.0], &[0.0, 0.2, 1.0]).unwrap();
        for (x, y) in [(0.0, 0.0), (1.0, 0.2), (4.0, 1.0)] {
            let e = s.eval(x);
            assert!((e[0] - y).abs() < 1e-12);
            for d in &e[1..] {
                assert!(d.abs() < 1e-9);
            }
        }
        assert!((0..=400).all(|i| s.eval(i as f64 * 0.01)[1] >= 0.0));
    }

    #[test]
    fn over_determined_is_refused() {
        let e = Spline::fit(&[0.0, 1.0], &[0.0, 1.0], 7, &EndConditions::rest()).unwrap_err();
        assert!(matches!(e, SplineError::OverDetermined { .. }), "{e}");
    }

    #[test]
    fn rejects_bad_knots() {
        assert!(matches!(
            Spline::fit(&[0.0, 1.0, 1.0], &[0.0; 3], 7, &EndConditions::natural(3)),
            Err(SplineError::KnotsNotIncreasing { index: 2, .. })
        ));
        assert!(matches!(
            Spline::fit(&[0.0, 1.0], &[0.0, f64::NAN], 7, &EndConditions::natural(2)),
            Err(SplineError::NonFiniteValue { index: 1 })
        ));
    }

    proptest! {
        /// C4 continuity at every interior knot and interpolation of every point, for random
        /// points on random uneven knots.
        #[test]
        fn c4_at_knots_and_interpolates(
            widths in proptest::collection::vec(0.5f64..20.0, 1..12),
            ys in proptest::collection::vec(-100.0f64..100.0, 13),
        ) {
            let mut knots = vec![0.0];
            for w in &widths { knots.push(knots.last().unwrap() + w); }
            let values = &ys[..knots.len()];
            let s = Spline::fit(&knots, values, 7, &EndConditions::natural(knots.len())).unwrap();
            for (i, &x) in knots.iter().enumerate() {
                prop_assert!((s.eval(x)[0] - values[i]).abs() < 1e-6 * (1.0 + values[i].abs()));
            }
            // Relative to the largest magnitude of each derivative at any knot.
            let mut scale = [1e-3f64; 5];
            for (i, &x) in knots.iter().enumerate() {
                for seg in [i.saturating_sub(1), i.min(knots.len() - 2)] {
                    let e = s.eval_in(seg, x);
                    for k in 0..5 { scale[k] = scale[k].max(e[k].abs()); }
                }
            }
            for (i, &x) in knots.iter().enumerate().take(knots.len() - 1).skip(1) {
                let left = s.eval_in(i - 1, x);
                let right = s.eval_in(i, x);
                for k in 0..5 {
                    let scale = scale[k];
                    prop_assert!((left[k] - right[k]).abs() <= 1e-6 * scale, "knot {} k={}: {} vs {}", i, k, left[k], right[k]);
                }
            }
        }
    }
}
