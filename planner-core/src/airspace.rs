//! Where the vehicle may be: a flight floor and an optional geofence (mission format,
//! "Where the vehicle may fly"), and the check of positions and trajectories against them.
//!
//! **Frames and units.** Positions are local ENU metres (x east, y north, z up) about the
//! mission's origin, times seconds. Heights are metres **above home**, `z − home.z`, for the
//! home position `home` given in the same ENU frame. A plan made before home is known uses
//! the mission's origin as home (`home = 0`); the daemon checks again against the real home
//! before it flies. A cylinder fence is centred on home (horizontally); a polygon fence is
//! fixed on the ground (its vertices were given in WGS84 and converted about the origin),
//! only its ceiling is above home.
//!
//! **Quantities** ([`AirspaceQuantity`]), each with its limit, checked like the vehicle's
//! limits ([`crate::feasibility`]):
//! - `height_min`: the height above home must stay at or above `floor_m`;
//! - `height_max`: the height above home must stay at or below the fence's `ceiling_m`
//!   (with a fence only);
//! - `fence_outside`: the signed horizontal distance outside the fence (negative inside:
//!   how far in the vehicle is from the nearest edge) must stay at or below 0 (with a fence
//!   only).
//!
//! [`Airspace::check`] answers for one position, [`check_trajectory`] for any
//! [`Trajectory`] on a uniform time grid, [`check_positions`] for positions already
//! sampled. A violation is an interval bounded by grid points, as in
//! [`crate::feasibility`]. Timing cannot move a path, so the retime never sees these limits:
//! the planner reports a path that leaves the airspace as infeasible whatever its timing.

use crate::feasibility::{Bound, FeasibilityError, grid};
use crate::trajectory::Trajectory;
use nalgebra::Vector3;
use serde::{Serialize, Serializer};
use std::fmt;

/// The floor when a mission gives none: 2 m above home (mission format).
pub const DEFAULT_FLOOR_M: f64 = 2.0;

/// Most vertices a fence polygon may have (the check of every sample is linear in it).
pub const MAX_POLYGON_VERTICES: usize = 1000;

/// Two consecutive polygon vertices closer than this (m) are the same vertex.
pub const MIN_EDGE_M: f64 = 0.01;

/// The smallest area a fence polygon may enclose, m².
pub const MIN_POLYGON_AREA_M2: f64 = 1.0;

/// Margins below −this (m) count as broken (a position exactly on a limit is not).
pub const SLACK_M: f64 = 1e-9;

/// Where the vehicle may fly.
#[derive(Clone, Debug, PartialEq)]
pub struct Airspace {
    /// Lowest height above home any position may reach, m (default [`DEFAULT_FLOOR_M`]).
    pub floor_m: f64,
    /// The geofence, if any.
    pub fence: Option<Fence>,
}

impl Default for Airspace {
    fn default() -> Self {
        Airspace {
            floor_m: DEFAULT_FLOOR_M,
            fence: None,
        }
    }
}

/// A geofence: a horizontal boundary and a ceiling.
#[derive(Clone, Debug, PartialEq)]
pub enum Fence {
    /// A vertical cylinder about home.
    Cylinder {
        /// Horizontal distance from home the vehicle may reach, m (> 0).
        radius_m: f64,
        /// Highest height above home, m (above the floor).
        ceiling_m: f64,
    },
    /// A simple polygon fixed on the ground ([`validate_polygon`]).
    Polygon {
        /// The vertices, `[x east, y north]` ENU metres about the mission's origin, in
        /// order (either orientation), not repeating the first at the end.
        vertices_enu: Vec<[f64; 2]>,
        /// Highest height above home, m (above the floor).
        ceiling_m: f64,
    },
}

impl Fence {
    /// The ceiling, m above home.
    pub fn ceiling_m(&self) -> f64 {
        match self {
            Fence::Cylinder { ceiling_m, .. } | Fence::Polygon { ceiling_m, .. } => *ceiling_m,
        }
    }

    /// Signed horizontal distance of `p` outside the fence, m: positive outside, negative
    /// inside (minus the distance to the nearest edge), 0 on it. `home` (ENU m) centres a
    /// cylinder; a polygon ignores it.
    pub fn outside_m(&self, p: &Vector3<f64>, home: &Vector3<f64>) -> f64 {
        match self {
            Fence::Cylinder { radius_m, .. } => (p.xy() - home.xy()).norm() - radius_m,
            Fence::Polygon { vertices_enu, .. } => polygon_outside_m(vertices_enu, [p.x, p.y]),
        }
    }
}

/// One limit of the airspace.
///
/// Serialises as its name: `height_min`, `height_max`, `fence_outside`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum AirspaceQuantity {
    /// Height above home ≥ `floor_m`, m.
    HeightMin,
    /// Height above home ≤ the fence's `ceiling_m`, m.
    HeightMax,
    /// Signed horizontal distance outside the fence ≤ 0, m.
    FenceOutside,
}

impl AirspaceQuantity {
    /// Every quantity.
    pub const ALL: [AirspaceQuantity; 3] = [
        AirspaceQuantity::HeightMin,
        AirspaceQuantity::HeightMax,
        AirspaceQuantity::FenceOutside,
    ];

    /// Which side of the limit is allowed.
    pub fn bound(self) -> Bound {
        match self {
            AirspaceQuantity::HeightMin => Bound::Lower,
            AirspaceQuantity::HeightMax | AirspaceQuantity::FenceOutside => Bound::Upper,
        }
    }

    /// The unit of values and limits: `"m"`.
    pub fn unit(self) -> &'static str {
        "m"
    }

    /// What breaking this limit means, for messages: `"below the floor"`, …
    pub fn breach(self) -> &'static str {
        match self {
            AirspaceQuantity::HeightMin => "below the floor",
            AirspaceQuantity::HeightMax => "above the ceiling",
            AirspaceQuantity::FenceOutside => "outside the fence",
        }
    }
}

impl fmt::Display for AirspaceQuantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AirspaceQuantity::HeightMin => "height_min",
            AirspaceQuantity::HeightMax => "height_max",
            AirspaceQuantity::FenceOutside => "fence_outside",
        })
    }
}

impl Serialize for AirspaceQuantity {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

/// A position outside the airspace: the limit broken worst there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Breach {
    /// The limit broken.
    pub quantity: AirspaceQuantity,
    /// Its value at the position, m.
    pub value: f64,
    /// The limit, m.
    pub limit: f64,
    /// How far past the limit, m (> 0).
    pub excess_m: f64,
}

impl Airspace {
    /// The quantities this airspace limits: `height_min`, and with a fence `height_max` and
    /// `fence_outside`.
    pub fn quantities(&self) -> &'static [AirspaceQuantity] {
        match self.fence {
            None => &AirspaceQuantity::ALL[..1],
            Some(_) => &AirspaceQuantity::ALL,
        }
    }

    /// The limit of `q`, m (`None` when this airspace does not limit it).
    pub fn limit(&self, q: AirspaceQuantity) -> Option<f64> {
        match (q, &self.fence) {
            (AirspaceQuantity::HeightMin, _) => Some(self.floor_m),
            (AirspaceQuantity::HeightMax, Some(f)) => Some(f.ceiling_m()),
            (AirspaceQuantity::FenceOutside, Some(_)) => Some(0.0),
            (_, None) => None,
        }
    }

    /// The value of `q` at position `p` with home at `home` (both ENU m), m.
    pub fn value(&self, q: AirspaceQuantity, p: &Vector3<f64>, home: &Vector3<f64>) -> Option<f64> {
        match q {
            AirspaceQuantity::HeightMin => Some(p.z - home.z),
            AirspaceQuantity::HeightMax => self.fence.as_ref().map(|_| p.z - home.z),
            AirspaceQuantity::FenceOutside => self.fence.as_ref().map(|f| f.outside_m(p, home)),
        }
    }

    /// The worst limit broken at position `p` with home at `home` (both ENU m), or `None`
    /// when `p` is inside the airspace (a value exactly at its limit is inside).
    pub fn check(&self, p: &Vector3<f64>, home: &Vector3<f64>) -> Option<Breach> {
        let mut worst: Option<Breach> = None;
        for &q in self.quantities() {
            let (Some(value), Some(limit)) = (self.value(q, p, home), self.limit(q)) else {
                continue;
            };
            let excess_m = -margin(q, value, limit);
            // NaN (a broken position) is a breach of unknown size.
            let broken = excess_m.is_nan() || excess_m > SLACK_M;
            if broken && worst.is_none_or(|w| !(excess_m <= w.excess_m)) {
                worst = Some(Breach {
                    quantity: q,
                    value,
                    limit,
                    excess_m,
                });
            }
        }
        worst
    }
}

/// Signed margin of `value` to `limit`: negative = broken, m.
fn margin(q: AirspaceQuantity, value: f64, limit: f64) -> f64 {
    match q.bound() {
        Bound::Lower => value - limit,
        Bound::Upper => limit - value,
    }
}

/// The extreme of one airspace quantity over a trajectory: the sample with the smallest
/// margin (the lowest height for `height_min`, the highest for `height_max`, the furthest
/// out for `fence_outside`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AirspaceExtreme {
    /// The quantity.
    pub quantity: AirspaceQuantity,
    /// Its value at the extreme, m.
    pub value: f64,
    /// Time of the extreme, s (the first one on ties).
    pub t: f64,
    /// The limit, m.
    pub limit: f64,
    /// Signed margin at the extreme, m; negative = broken.
    pub margin: f64,
}

/// An interval where one airspace limit is broken.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AirspaceViolation {
    /// The quantity.
    pub quantity: AirspaceQuantity,
    /// Start, s: the sample before the first breaking one (the limit is first broken
    /// somewhere in between), or the first sample.
    pub t_start: f64,
    /// End, s: the sample after the last breaking one, or the last sample.
    pub t_end: f64,
    /// The value at the worst sample of the interval, m.
    pub worst: f64,
    /// Time of the worst sample, s.
    pub t_worst: f64,
    /// The limit, m.
    pub limit: f64,
}

/// The airspace check of a whole trajectory.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AirspaceReport {
    /// One extreme per quantity of [`Airspace::quantities`], in that order.
    pub extremes: Vec<AirspaceExtreme>,
    /// Every broken interval, ordered by start time, then by quantity.
    pub violations: Vec<AirspaceViolation>,
    /// True exactly when `violations` is empty.
    pub feasible: bool,
}

impl AirspaceReport {
    /// The violation that breaks its limit by the most metres, if any.
    pub fn worst_violation(&self) -> Option<&AirspaceViolation> {
        self.violations.iter().max_by(|a, b| {
            let excess = |v: &AirspaceViolation| -margin(v.quantity, v.worst, v.limit);
            excess(a).total_cmp(&excess(b))
        })
    }
}

/// Checks `trajectory`'s camera (look-from) position every `step_s` (s; the uniform grid of
/// [`crate::feasibility::grid`], both ends included) against `airspace`, with home at
/// `home_enu` (ENU m in the trajectory's frame; zero when the origin stands in for home).
pub fn check_trajectory(
    airspace: &Airspace,
    trajectory: &dyn Trajectory,
    home_enu: &Vector3<f64>,
    step_s: f64,
) -> Result<AirspaceReport, FeasibilityError> {
    let duration = trajectory.duration();
    let (n, h) = grid(duration, step_s)?;
    check_positions(
        airspace,
        (0..n).map(|i| {
            let t = if i + 1 == n { duration } else { i as f64 * h };
            (t, trajectory.state(t).from[0])
        }),
        home_enu,
    )
}

/// Checks positions already sampled, `(t in s, position ENU m)` in time order, against
/// `airspace` with home at `home_enu` (ENU m). Violation intervals are bounded by the
/// neighbouring samples' times.
pub fn check_positions(
    airspace: &Airspace,
    samples: impl IntoIterator<Item = (f64, Vector3<f64>)>,
    home_enu: &Vector3<f64>,
) -> Result<AirspaceReport, FeasibilityError> {
    let quantities = airspace.quantities();
    let mut extremes: Vec<AirspaceExtreme> = quantities
        .iter()
        .map(|&q| AirspaceExtreme {
            quantity: q,
            value: f64::NAN,
            t: f64::NAN,
            limit: airspace.limit(q).expect("a quantity of this airspace"),
            margin: f64::INFINITY,
        })
        .collect();
    // Per quantity: the open breaking run (time of the sample before it, worst margin,
    // worst value, its time).
    let mut open: Vec<Option<(f64, f64, f64, f64)>> = vec![None; quantities.len()];
    let mut violations = Vec::new();
    let mut previous_t: Option<f64> = None;
    let mut last_t = f64::NAN;
    for (t, p) in samples {
        for (k, &q) in quantities.iter().enumerate() {
            let e = &mut extremes[k];
            let value = airspace
                .value(q, &p, home_enu)
                .expect("a quantity of this airspace");
            let m = margin(q, value, e.limit);
            // A NaN (a broken sample) is the worst of all and stays so.
            if previous_t.is_none() || (!e.margin.is_nan() && (m.is_nan() || m < e.margin)) {
                (e.value, e.t, e.margin) = (value, t, m);
            }
            if m.is_nan() || m < -SLACK_M {
                match &mut open[k] {
                    Some((_, worst_margin, worst, t_worst)) => {
                        if !worst_margin.is_nan() && (m.is_nan() || m < *worst_margin) {
                            (*worst_margin, *worst, *t_worst) = (m, value, t);
                        }
                    }
                    None => open[k] = Some((previous_t.unwrap_or(t), m, value, t)),
                }
            } else if let Some((t_start, _, worst, t_worst)) = open[k].take() {
                violations.push(AirspaceViolation {
                    quantity: q,
                    t_start,
                    t_end: t,
                    worst,
                    t_worst,
                    limit: e.limit,
                });
            }
        }
        previous_t = Some(t);
        last_t = t;
    }
    if previous_t.is_none() {
        return Err(FeasibilityError::NoSamples);
    }
    for (k, run) in open.iter().enumerate() {
        if let Some((t_start, _, worst, t_worst)) = *run {
            violations.push(AirspaceViolation {
                quantity: quantities[k],
                t_start,
                t_end: last_t,
                worst,
                t_worst,
                limit: extremes[k].limit,
            });
        }
    }
    violations.sort_by(|a, b| {
        a.t_start
            .total_cmp(&b.t_start)
            .then(a.quantity.cmp(&b.quantity))
    });
    let feasible = violations.is_empty();
    Ok(AirspaceReport {
        extremes,
        violations,
        feasible,
    })
}

/// Why a polygon cannot be a fence.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PolygonError {
    /// Fewer than three vertices.
    #[error("a fence polygon needs at least 3 vertices, got {0}")]
    TooFewVertices(usize),
    /// More than [`MAX_POLYGON_VERTICES`].
    #[error("a fence polygon has at most {MAX_POLYGON_VERTICES} vertices, got {0}")]
    TooManyVertices(usize),
    /// A coordinate is NaN or infinite.
    #[error("vertex {index} is not a finite position")]
    NotFinite {
        /// The vertex.
        index: usize,
    },
    /// Two consecutive vertices at the same place.
    #[error(
        "vertex {index} is within {MIN_EDGE_M} m of vertex {previous}: consecutive vertices must differ"
    )]
    RepeatedVertex {
        /// The vertex.
        index: usize,
        /// The vertex before it.
        previous: usize,
    },
    /// Two edges cross, touch or overlap: the polygon is not simple.
    #[error(
        "edges {a}–{a_end} and {b}–{b_end} cross, touch or overlap: a fence polygon must be simple (edges meet only at their shared vertices)"
    )]
    EdgesCross {
        /// First vertex of the first edge.
        a: usize,
        /// Its second vertex.
        a_end: usize,
        /// First vertex of the second edge.
        b: usize,
        /// Its second vertex.
        b_end: usize,
    },
    /// The polygon encloses (almost) nothing.
    #[error("it encloses {area_m2:.3} m², less than {MIN_POLYGON_AREA_M2} m²")]
    Degenerate {
        /// Enclosed area, m².
        area_m2: f64,
    },
}

/// Checks that `vertices` (ENU m, in order, the first not repeated at the end) make a fence:
/// 3 to [`MAX_POLYGON_VERTICES`] finite vertices, consecutive ones at least [`MIN_EDGE_M`]
/// apart, no two edges meeting except adjacent ones at their shared vertex, and at least
/// [`MIN_POLYGON_AREA_M2`] enclosed. Quadratic in the vertex count (5 × 10⁵ edge pairs at
/// the largest).
pub fn validate_polygon(vertices: &[[f64; 2]]) -> Result<(), PolygonError> {
    let n = vertices.len();
    if n < 3 {
        return Err(PolygonError::TooFewVertices(n));
    }
    if n > MAX_POLYGON_VERTICES {
        return Err(PolygonError::TooManyVertices(n));
    }
    if let Some(index) = vertices
        .iter()
        .position(|v| !(v[0].is_finite() && v[1].is_finite()))
    {
        return Err(PolygonError::NotFinite { index });
    }
    for i in 0..n {
        let previous = (i + n - 1) % n;
        if dist(vertices[i], vertices[previous]) < MIN_EDGE_M {
            return Err(PolygonError::RepeatedVertex { index: i, previous });
        }
    }
    let edge = |i: usize| (vertices[i], vertices[(i + 1) % n]);
    for a in 0..n {
        for b in a + 1..n {
            let (p, q) = edge(a);
            let (r, s) = edge(b);
            let cross = if b == a + 1 {
                // Adjacent: share q = r; they meet elsewhere only by folding back.
                folds_back(p, q, s)
            } else if a == 0 && b == n - 1 {
                // Adjacent through the closing vertex: share p = s.
                folds_back(q, p, r)
            } else {
                segments_meet(p, q, r, s)
            };
            if cross {
                return Err(PolygonError::EdgesCross {
                    a,
                    a_end: (a + 1) % n,
                    b,
                    b_end: (b + 1) % n,
                });
            }
        }
    }
    let area_m2 = polygon_area_m2(vertices).abs();
    if area_m2 < MIN_POLYGON_AREA_M2 {
        return Err(PolygonError::Degenerate { area_m2 });
    }
    Ok(())
}

/// Signed (shoelace) area of a polygon, m²: positive counter-clockwise.
pub fn polygon_area_m2(vertices: &[[f64; 2]]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// Whether `p` is inside the simple polygon `vertices` (even–odd rule; a point on an edge
/// may go either way, and its distance to the fence is 0 then).
pub fn polygon_contains(vertices: &[[f64; 2]], p: [f64; 2]) -> bool {
    let n = vertices.len();
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (vertices[i], vertices[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Signed horizontal distance of `p` outside the polygon, m (negative inside).
pub fn polygon_outside_m(vertices: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = vertices.len();
    let d = (0..n)
        .map(|i| segment_distance(p, vertices[i], vertices[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min);
    if polygon_contains(vertices, p) { -d } else { d }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the segment `a`–`b`, m.
fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let u = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + u * dx, a[1] + u * dy])
}

/// Twice the signed area of the triangle a, b, c (> 0 counter-clockwise).
fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// Whether `c`, collinear with segment `a`–`b`, lies within its bounding box.
fn on_segment(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> bool {
    c[0] >= a[0].min(b[0])
        && c[0] <= a[0].max(b[0])
        && c[1] >= a[1].min(b[1])
        && c[1] <= a[1].max(b[1])
}

/// Whether the closed segments `p`–`q` and `r`–`s` have a point in common.
fn segments_meet(p: [f64; 2], q: [f64; 2], r: [f64; 2], s: [f64; 2]) -> bool {
    let (d1, d2) = (orient(r, s, p), orient(r, s, q));
    let (d3, d4) = (orient(p, q, r), orient(p, q, s));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(r, s, p))
        || (d2 == 0.0 && on_segment(r, s, q))
        || (d3 == 0.0 && on_segment(p, q, r))
        || (d4 == 0.0 && on_segment(p, q, s))
}

/// Whether the edges `a`–`shared` and `shared`–`c` overlap beyond their shared vertex: they
/// are collinear and `c` goes back towards `a`.
fn folds_back(a: [f64; 2], shared: [f64; 2], c: [f64; 2]) -> bool {
    let (u, v) = (
        [a[0] - shared[0], a[1] - shared[1]],
        [c[0] - shared[0], c[1] - shared[1]],
    );
    let cross = u[0] * v[1] - u[1] * v[0];
    let dot = u[0] * v[0] + u[1] * v[1];
    let scale = (u[0].hypot(u[1])) * (v[0].hypot(v[1]));
    cross.abs() <= 1e-12 * scale && dot > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::CameraState;

    /// Flying north at 2 m/s from (0, −10, 10), descending at 1 m/s for 10 s and climbing
    /// back: z(t) = |10 − t|, at the default floor (2 m) at t = 8 and t = 12, lowest (0 m)
    /// at t = 10.
    struct Dip;

    impl Trajectory for Dip {
        fn duration(&self) -> f64 {
            20.0
        }
        fn state(&self, t: f64) -> CameraState {
            let t = t.clamp(0.0, 20.0);
            let z = (10.0 - t).abs();
            CameraState::at_rest(
                t,
                Vector3::new(0.0, -10.0 + 2.0 * t, z),
                Vector3::new(0.0, 50.0, 0.0),
            )
        }
    }

    #[test]
    fn a_dip_below_the_floor_is_one_interval_between_the_crossings() {
        let a = Airspace::default();
        let r = check_trajectory(&a, &Dip, &Vector3::zeros(), 0.5).unwrap();
        assert!(!r.feasible);
        assert_eq!(r.violations.len(), 1, "{:?}", r.violations);
        let v = r.violations[0];
        assert_eq!(v.quantity, AirspaceQuantity::HeightMin);
        // At the floor (margin 0) on t = 8 and t = 12, both grid points: not broken there,
        // so those are the interval's ends exactly.
        assert_eq!((v.t_start, v.t_end), (8.0, 12.0));
        assert_eq!((v.worst, v.t_worst, v.limit), (0.0, 10.0, 2.0));
        let e = r.extremes[0];
        assert_eq!((e.value, e.t, e.margin), (0.0, 10.0, -2.0));
        assert_eq!(r.extremes.len(), 1, "no fence: the floor only");
        // With home 1 m lower the floor is at z = 1: broken on (9, 11).
        let r = check_trajectory(&a, &Dip, &Vector3::new(0.0, 0.0, -1.0), 0.5).unwrap();
        let v = r.violations[0];
        assert_eq!((v.t_start, v.t_end, v.worst), (9.0, 11.0, 1.0));
        // A floor at −1 m: nothing broken, the lowest point is the extreme.
        let low = Airspace {
            floor_m: -1.0,
            fence: None,
        };
        let r = check_trajectory(&low, &Dip, &Vector3::zeros(), 0.5).unwrap();
        assert!(r.feasible && r.violations.is_empty());
        assert_eq!((r.extremes[0].value, r.extremes[0].margin), (0.0, 1.0));
    }

    #[test]
    fn crossings_between_grid_points_widen_the_interval_to_them() {
        // Grid step 0.3 s: the crossings at 8 and 12 fall between 7.8/8.1 and 11.7/12.0…
        let r = check_trajectory(&Airspace::default(), &Dip, &Vector3::zeros(), 0.3).unwrap();
        let v = r.violations[0];
        assert!(v.t_start < 8.0 && v.t_start > 8.0 - 0.3 - 1e-9, "{v:?}");
        assert!(v.t_end >= 12.0 && v.t_end < 12.0 + 0.3 + 1e-9, "{v:?}");
    }

    /// Flying east along y = 0 at 10 m/s from x = 0, at 20 m.
    struct East;

    impl Trajectory for East {
        fn duration(&self) -> f64 {
            10.0
        }
        fn state(&self, t: f64) -> CameraState {
            let t = t.clamp(0.0, 10.0);
            CameraState::at_rest(
                t,
                Vector3::new(10.0 * t, 0.0, 20.0),
                Vector3::new(10.0 * t, 30.0, 0.0),
            )
        }
    }

    #[test]
    fn a_cylinder_is_left_when_the_distance_from_home_passes_its_radius() {
        let a = Airspace {
            floor_m: 2.0,
            fence: Some(Fence::Cylinder {
                radius_m: 65.0,
                ceiling_m: 120.0,
            }),
        };
        let r = check_trajectory(&a, &East, &Vector3::zeros(), 0.1).unwrap();
        assert_eq!(r.violations.len(), 1, "{:?}", r.violations);
        let v = r.violations[0];
        // 65 m from home at t = 6.5 s (a grid point, on the fence: not broken).
        assert_eq!(v.quantity, AirspaceQuantity::FenceOutside);
        assert!((v.t_start - 6.5).abs() < 1e-9 && v.t_end == 10.0, "{v:?}");
        assert!((v.worst - 35.0).abs() < 1e-9 && v.t_worst == 10.0 && v.limit == 0.0);
        // Home 20 m east moves the cylinder with it: left at t = 8.5 s.
        let r = check_trajectory(&a, &East, &Vector3::new(20.0, 0.0, 0.0), 0.1).unwrap();
        assert!((r.violations[0].t_start - 8.5).abs() < 1e-9);
        // The extremes: heights 20 m, closest to the fence at the end.
        let by = |q| r.extremes.iter().find(|e| e.quantity == q).unwrap();
        assert_eq!(by(AirspaceQuantity::HeightMin).value, 20.0);
        assert_eq!(by(AirspaceQuantity::HeightMax).margin, 100.0);
        // One position: the worst breach.
        let b = a
            .check(&Vector3::new(0.0, 100.0, 130.0), &Vector3::zeros())
            .unwrap();
        assert_eq!(b.quantity, AirspaceQuantity::FenceOutside);
        assert!((b.excess_m - 35.0).abs() < 1e-12);
        let b = a
            .check(&Vector3::new(0.0, 70.0, 130.0), &Vector3::zeros())
            .unwrap();
        assert_eq!(
            (b.quantity, b.excess_m),
            (AirspaceQuantity::HeightMax, 10.0)
        );
        assert_eq!(
            a.check(&Vector3::new(0.0, 65.0, 120.0), &Vector3::zeros()),
            None
        );
        assert_eq!(
            a.check(&Vector3::new(0.0, 0.0, 1.0), &Vector3::zeros())
                .map(|b| b.quantity),
            Some(AirspaceQuantity::HeightMin)
        );
    }

    #[test]
    fn a_ceiling_is_checked_above_home() {
        let a = Airspace {
            floor_m: 2.0,
            fence: Some(Fence::Cylinder {
                radius_m: 500.0,
                ceiling_m: 15.0,
            }),
        };
        let r = check_trajectory(&a, &East, &Vector3::zeros(), 0.5).unwrap();
        let v = r.violations[0];
        assert_eq!(
            (v.quantity, v.t_start, v.t_end, v.worst),
            (AirspaceQuantity::HeightMax, 0.0, 10.0, 20.0)
        );
        let r = check_trajectory(&a, &East, &Vector3::new(0.0, 0.0, 5.0), 0.5).unwrap();
        assert!(
            r.feasible,
            "15 m above a home at 5 m is z = 20 m: at the ceiling"
        );
    }

    /// An L: the 20 × 20 m square with its north-east quarter cut away (concave at (10, 10)).
    fn ell() -> Vec<[f64; 2]> {
        vec![
            [0.0, 0.0],
            [20.0, 0.0],
            [20.0, 10.0],
            [10.0, 10.0],
            [10.0, 20.0],
            [0.0, 20.0],
        ]
    }

    #[test]
    fn points_in_a_concave_polygon() {
        let l = ell();
        validate_polygon(&l).unwrap();
        assert_eq!(polygon_area_m2(&l), 300.0);
        for (p, inside) in [
            ([5.0, 5.0], true),
            ([15.0, 5.0], true),
            ([5.0, 15.0], true),
            ([15.0, 15.0], false), // the cut-away quarter
            ([11.0, 11.0], false),
            ([9.0, 9.0], true),
            ([25.0, 5.0], false),
            ([-1.0, 5.0], false),
            ([5.0, 25.0], false),
        ] {
            assert_eq!(polygon_contains(&l, p), inside, "{p:?}");
            assert_eq!(polygon_outside_m(&l, p) < 0.0, inside, "{p:?}");
        }
        // Signed distances to the nearest edge.
        assert_eq!(polygon_outside_m(&l, [5.0, 5.0]), -5.0);
        assert_eq!(polygon_outside_m(&l, [15.0, 9.0]), -1.0);
        assert!((polygon_outside_m(&l, [9.0, 9.0]) + 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(polygon_outside_m(&l, [15.0, 15.0]), 5.0);
        assert_eq!(polygon_outside_m(&l, [25.0, 5.0]), 5.0);
        assert!((polygon_outside_m(&l, [23.0, 14.0]) - 5.0).abs() < 1e-12);
        // Clockwise order gives the same answers.
        let mut cw = l.clone();
        cw.reverse();
        assert_eq!(polygon_area_m2(&cw), -300.0);
        assert_eq!(polygon_outside_m(&cw, [15.0, 9.0]), -1.0);
        assert_eq!(polygon_outside_m(&cw, [15.0, 15.0]), 5.0);
    }

    #[test]
    fn a_path_through_the_notch_leaves_a_concave_fence() {
        // Flying east along y = 15 at 2 m/s from x = 2: in the west arm until x = 10 (t = 4),
        // in the notch until x = 20 (t = 9), then outside the square.
        struct Across;
        impl Trajectory for Across {
            fn duration(&self) -> f64 {
                10.0
            }
            fn state(&self, t: f64) -> CameraState {
                let t = t.clamp(0.0, 10.0);
                CameraState::at_rest(
                    t,
                    Vector3::new(2.0 + 2.0 * t, 15.0, 10.0),
                    Vector3::new(2.0 + 2.0 * t, 40.0, 0.0),
                )
            }
        }
        let a = Airspace {
            floor_m: 2.0,
            fence: Some(Fence::Polygon {
                vertices_enu: ell(),
                ceiling_m: 50.0,
            }),
        };
        let r = check_trajectory(&a, &Across, &Vector3::zeros(), 0.25).unwrap();
        assert_eq!(r.violations.len(), 1, "{:?}", r.violations);
        let v = r.violations[0];
        assert_eq!(v.quantity, AirspaceQuantity::FenceOutside);
        assert_eq!((v.t_start, v.t_end), (4.0, 10.0));
        // Furthest out: at the end, x = 22, 5 m from the corner (20, 10)… √(2² + 5²).
        assert!(
            (v.worst - 29f64.sqrt()).abs() < 1e-12 && v.t_worst == 10.0,
            "{v:?}"
        );
        // A polygon does not move with home.
        let r = check_trajectory(&a, &Across, &Vector3::new(100.0, 100.0, 0.0), 0.25).unwrap();
        assert_eq!(
            (r.violations[0].t_start, r.violations[0].t_end),
            (4.0, 10.0)
        );
    }

    #[test]
    fn polygons_that_cannot_be_fences() {
        assert_eq!(
            validate_polygon(&[[0.0, 0.0], [1.0, 0.0]]),
            Err(PolygonError::TooFewVertices(2))
        );
        let many: Vec<[f64; 2]> = (0..=MAX_POLYGON_VERTICES)
            .map(|i| {
                let a = i as f64 / (MAX_POLYGON_VERTICES + 1) as f64 * std::f64::consts::TAU;
                [100.0 * a.cos(), 100.0 * a.sin()]
            })
            .collect();
        assert_eq!(
            validate_polygon(&many),
            Err(PolygonError::TooManyVertices(MAX_POLYGON_VERTICES + 1))
        );
        validate_polygon(&many[..MAX_POLYGON_VERTICES]).unwrap();
        assert_eq!(
            validate_polygon(&[[0.0, 0.0], [f64::NAN, 0.0], [0.0, 10.0]]),
            Err(PolygonError::NotFinite { index: 1 })
        );
        assert_eq!(
            validate_polygon(&[[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [0.0, 10.0]]),
            Err(PolygonError::RepeatedVertex {
                index: 2,
                previous: 1
            })
        );
        // The first repeated at the end.
        assert_eq!(
            validate_polygon(&[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [0.0, 0.0]]),
            Err(PolygonError::RepeatedVertex {
                index: 0,
                previous: 3
            })
        );
        // A bow tie: edges 0–1 and 2–3 cross.
        assert_eq!(
            validate_polygon(&[[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]]),
            Err(PolygonError::EdgesCross {
                a: 0,
                a_end: 1,
                b: 2,
                b_end: 3
            })
        );
        // A vertex touching a non-adjacent edge.
        assert!(matches!(
            validate_polygon(&[
                [0.0, 0.0],
                [10.0, 0.0],
                [10.0, 10.0],
                [5.0, 0.0],
                [0.0, 10.0]
            ]),
            Err(PolygonError::EdgesCross { .. })
        ));
        // Folding back along itself: collinear vertices.
        assert!(matches!(
            validate_polygon(&[[0.0, 0.0], [10.0, 0.0], [5.0, 0.0]]),
            Err(PolygonError::EdgesCross { .. })
        ));
        assert!(matches!(
            validate_polygon(&[[0.0, 0.0], [0.5, 0.0], [0.0, 0.5]]),
            Err(PolygonError::Degenerate { .. })
        ));
        // Collinear but going on (a vertex in the middle of a straight side) is fine.
        validate_polygon(&[[0.0, 0.0], [5.0, 0.0], [10.0, 0.0], [10.0, 10.0]]).unwrap();
    }

    #[test]
    fn quantity_names() {
        let names: Vec<String> = AirspaceQuantity::ALL
            .iter()
            .map(|q| q.to_string())
            .collect();
        assert_eq!(names, ["height_min", "height_max", "fence_outside"]);
        assert_eq!(
            serde_json::to_string(&AirspaceQuantity::FenceOutside).unwrap(),
            "\"fence_outside\""
        );
        assert!(
            check_positions(&Airspace::default(), std::iter::empty(), &Vector3::zeros()).is_err()
        );
    }
}
