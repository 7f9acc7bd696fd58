//! Geodesy: WGS84 geodetic coordinates ⇄ the local ENU frame planning happens in.
//!
//! A [`LocalFrame`] is the tangent plane at a geodetic origin: x east, y north, z up along
//! the ellipsoid normal at the origin, in metres. The conversion is exact (geodetic → ECEF →
//! rotation into the origin's tangent frame, and back), done by the `map_3d` crate on the
//! WGS84 ellipsoid; round trips are accurate to well under a millimetre within 10 km.
//!
//! **Heights.** [`Geodetic::alt_m`] is used as the height above the WGS84 ellipsoid. Mission
//! files and Horus give heights above mean sea level instead; the difference (the geoid
//! undulation, about −32 m around Stanford) is nearly the same for the origin and for every
//! point of a mission a few kilometres across (the geoid slopes by ~10⁻⁵), so the local
//! offsets are unaffected to within a few centimetres. Feed AMSL heights consistently (the
//! origin and the points in the same system) and read them back in that same system.
//!
//! Mission files give positions with a height *relative to the origin*; the mission
//! validator turns those into absolute heights (`origin.alt_m + alt`) before calling
//! [`LocalFrame::to_enu`], which always takes absolute heights.

use map_3d::Ellipsoid;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// A WGS84 position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Geodetic {
    /// Latitude, degrees, in [−90, 90].
    pub lat_deg: f64,
    /// Longitude, degrees, in [−180, 180].
    pub lon_deg: f64,
    /// Height, metres; used as height above the ellipsoid (AMSL works too when origin and
    /// points share it, see the module doc).
    pub alt_m: f64,
}

impl Geodetic {
    /// A position from degrees and metres (not validated; see [`Geodetic::validate`]).
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        Geodetic {
            lat_deg,
            lon_deg,
            alt_m,
        }
    }

    /// Checks that latitude, longitude and height are finite and in range.
    pub fn validate(&self) -> Result<(), GeoError> {
        if !self.lat_deg.is_finite() || !(-90.0..=90.0).contains(&self.lat_deg) {
            return Err(GeoError::LatitudeOutOfRange {
                lat_deg: self.lat_deg,
            });
        }
        if !self.lon_deg.is_finite() || !(-180.0..=180.0).contains(&self.lon_deg) {
            return Err(GeoError::LongitudeOutOfRange {
                lon_deg: self.lon_deg,
            });
        }
        if !self.alt_m.is_finite() {
            return Err(GeoError::AltitudeNotFinite { alt_m: self.alt_m });
        }
        Ok(())
    }
}

/// A geodetic value that cannot be used.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum GeoError {
    /// Latitude outside [−90°, 90°] or not finite.
    #[error("latitude must be a finite number of degrees in [-90, 90], got {lat_deg}")]
    LatitudeOutOfRange {
        /// The value given, degrees.
        lat_deg: f64,
    },
    /// Longitude outside [−180°, 180°] or not finite.
    #[error("longitude must be a finite number of degrees in [-180, 180], got {lon_deg}")]
    LongitudeOutOfRange {
        /// The value given, degrees.
        lon_deg: f64,
    },
    /// Height not finite.
    #[error("altitude must be a finite number of metres, got {alt_m}")]
    AltitudeNotFinite {
        /// The value given, m.
        alt_m: f64,
    },
}

/// The local east-north-up frame about a geodetic origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalFrame {
    origin: Geodetic,
}

impl LocalFrame {
    /// The frame about `origin`; fails when the origin is out of range or not finite.
    pub fn new(origin: Geodetic) -> Result<Self, GeoError> {
        origin.validate()?;
        Ok(LocalFrame { origin })
    }

    /// The origin (its height is the frame's z = 0).
    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// ENU offset of `g` from the origin, m (x east, y north, z up). `g.alt_m` is an
    /// absolute height in the same system as the origin's.
    pub fn to_enu(&self, g: &Geodetic) -> Vector3<f64> {
        let o = &self.origin;
        let (e, n, u) = map_3d::geodetic2enu(
            g.lat_deg.to_radians(),
            g.lon_deg.to_radians(),
            g.alt_m,
            o.lat_deg.to_radians(),
            o.lon_deg.to_radians(),
            o.alt_m,
            Ellipsoid::WGS84,
        );
        Vector3::new(e, n, u)
    }

    /// The geodetic position of an ENU offset `enu` (m) from the origin; the height comes out
    /// in the origin's system. Longitude is normalised to [−180°, 180°].
    pub fn to_geodetic(&self, enu: &Vector3<f64>) -> Geodetic {
        let o = &self.origin;
        let (lat, lon, alt) = map_3d::enu2geodetic(
            enu.x,
            enu.y,
            enu.z,
            o.lat_deg.to_radians(),
            o.lon_deg.to_radians(),
            o.alt_m,
            Ellipsoid::WGS84,
        );
        Geodetic {
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            alt_m: alt,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// WGS84 semi-major axis (m) and first eccentricity squared, for the closed-form checks.
    const A: f64 = 6_378_137.0;
    const E2: f64 = 6.694_379_990_141_317e-3;

    fn stanford() -> Geodetic {
        // refLLH of the Horus shot JH_tower.
        Geodetic::new(
            37.427_267_959_693_64,
            -122.166_758_829_954_08,
            125.187_792_732_586_02,
        )
    }

    fn frame() -> LocalFrame {
        LocalFrame::new(stanford()).unwrap()
    }

    #[test]
    fn origin_maps_to_zero() {
        assert!(frame().to_enu(&stanford()).norm() < 1e-9);
    }

    #[test]
    fn one_kilometre_up_is_exactly_up() {
        let mut g = stanford();
        g.alt_m += 1000.0;
        let v = frame().to_enu(&g);
        assert!((v - Vector3::new(0.0, 0.0, 1000.0)).norm() < 1e-6, "{v}");
    }

    /// A point 1 km east along the origin's parallel. The parallel is a circle of radius
    /// p = N(φ)·cos φ (N the prime-vertical radius), so with Δλ = 1000 m / p the exact ENU
    /// offset is e = p·sin Δλ, n = p·(1 − cos Δλ)·sin φ, u = −p·(1 − cos Δλ)·cos φ: a closed
    /// form that does not go through ECEF.
    #[test]
    fn one_kilometre_east_along_the_parallel() {
        let o = stanford();
        let phi = o.lat_deg.to_radians();
        let n_rad = A / (1.0 - E2 * phi.sin().powi(2)).sqrt();
        let p = (n_rad + o.alt_m) * phi.cos();
        let dl = 1000.0 / p;
        let g = Geodetic::new(o.lat_deg, o.lon_deg + dl.to_degrees(), o.alt_m);
        let want = Vector3::new(
            p * dl.sin(),
            p * (1.0 - dl.cos()) * phi.sin(),
            -p * (1.0 - dl.cos()) * phi.cos(),
        );
        let got = frame().to_enu(&g);
        assert!((got - want).norm() < 1e-6, "got {got}, want {want}");
        // The figures themselves: 1 km east (less 6 µm of chord), the parallel curving 6.0 cm
        // north and 7.8 cm down (p·Δλ²/2 = 1000²/(2p) = 9.86 cm towards the Earth's axis).
        assert!(
            (got.x - 1000.0).abs() < 1e-5 && (got.y - 0.0599).abs() < 1e-4,
            "{got}"
        );
        assert!((got.z + 0.0783).abs() < 1e-4, "{got}");
    }

    /// A point 1 km north along the meridian. With M(φ) = a(1−e²)/(1−e² sin²φ)^{3/2} the
    /// meridional radius at the mid latitude, Δφ = 1000 m / (M + h) puts the point 1 km of arc
    /// north; within 1 km the chord differs from the arc by ~L³/(24 M²) ≈ 1 µm and M varies by
    /// ~1.5 ppm, so the ENU offset is (0, 1000, −1000²/(2M)) to within 2 mm.
    #[test]
    fn one_kilometre_north_along_the_meridian() {
        let o = stanford();
        let m = |phi: f64| A * (1.0 - E2) / (1.0 - E2 * phi.sin().powi(2)).powf(1.5);
        let phi0 = o.lat_deg.to_radians();
        let mut dphi = 1000.0 / (m(phi0) + o.alt_m);
        dphi = 1000.0 / (m(phi0 + dphi / 2.0) + o.alt_m);
        let g = Geodetic::new((phi0 + dphi).to_degrees(), o.lon_deg, o.alt_m);
        let got = frame().to_enu(&g);
        let r = m(phi0 + dphi / 2.0) + o.alt_m;
        let want = Vector3::new(0.0, 1000.0, -1000.0 * 1000.0 / (2.0 * r));
        assert!((got - want).norm() < 2e-3, "got {got}, want {want}");
    }

    /// Reference figure from Horus's own data, recomputed independently: keyframe 0's look-from
    /// in JH_tower (lat 37.427274901599674, lng −122.16664430700739, alt 105.24243959728395)
    /// relative to its refLLH, with the textbook ECEF → ENU formulas (a = 6378137,
    /// f = 1/298.257223563) evaluated in Python's `math` module by hand:
    /// e = 10.137 m, n = 0.770 m, u = −19.945 m.
    #[test]
    fn reference_point_from_horus_jh_tower() {
        let g = Geodetic::new(
            37.427_274_901_599_674,
            -122.166_644_307_007_39,
            105.242_439_597_283_95,
        );
        let got = frame().to_enu(&g);
        assert!(
            (got - Vector3::new(10.137, 0.770, -19.945)).norm() < 2e-3,
            "{got}"
        );
    }

    #[test]
    fn round_trips_at_five_kilometres_in_every_direction() {
        let f = frame();
        for k in 0..16 {
            let az = f64::from(k) * std::f64::consts::TAU / 16.0;
            for up in [-100.0, 0.0, 500.0] {
                let v = Vector3::new(5000.0 * az.sin(), 5000.0 * az.cos(), up);
                let g = f.to_geodetic(&v);
                let back = f.to_enu(&g);
                assert!((back - v).norm() < 1e-3, "az {az}: {v} -> {back}");
            }
        }
    }

    #[test]
    fn round_trips_near_the_antimeridian_and_poles() {
        for o in [
            Geodetic::new(0.0, 179.99, 0.0),
            Geodetic::new(-89.9, 10.0, 3000.0),
            Geodetic::new(89.99, -45.0, -50.0),
        ] {
            let f = LocalFrame::new(o).unwrap();
            for v in [
                Vector3::new(5000.0, 0.0, 0.0),
                Vector3::new(-3000.0, 4000.0, 100.0),
            ] {
                let g = f.to_geodetic(&v);
                assert!((-180.0..=180.0).contains(&g.lon_deg), "{g:?}");
                assert!((f.to_enu(&g) - v).norm() < 1e-2, "{o:?}: {v}");
            }
        }
    }

    #[test]
    fn rejects_out_of_range_origins() {
        assert!(matches!(
            LocalFrame::new(Geodetic::new(91.0, 0.0, 0.0)),
            Err(GeoError::LatitudeOutOfRange { .. })
        ));
        assert!(matches!(
            LocalFrame::new(Geodetic::new(0.0, -180.5, 0.0)),
            Err(GeoError::LongitudeOutOfRange { .. })
        ));
        assert!(matches!(
            LocalFrame::new(Geodetic::new(0.0, 0.0, f64::INFINITY)),
            Err(GeoError::AltitudeNotFinite { .. })
        ));
        assert!(matches!(
            LocalFrame::new(Geodetic::new(f64::NAN, 0.0, 0.0)),
            Err(GeoError::LatitudeOutOfRange { .. })
        ));
        let msg = GeoError::LatitudeOutOfRange { lat_deg: 91.0 }.to_string();
        assert!(msg.contains("[-90, 90]") && msg.contains("91"), "{msg}");
    }

    proptest! {
        /// ENU → geodetic → ENU is the identity (to < 1 cm) within 10 km of any origin away
        /// from the poles.
        #[test]
        fn enu_round_trip(lat in -85.0f64..85.0, lon in -180.0f64..180.0, h in -400.0f64..5000.0,
                          x in -7000.0f64..7000.0, y in -7000.0f64..7000.0, z in -500.0f64..2000.0) {
            let f = LocalFrame::new(Geodetic::new(lat, lon, h)).unwrap();
            let v = Vector3::new(x, y, z);
            let back = f.to_enu(&f.to_geodetic(&v));
            prop_assert!((back - v).norm() < 1e-2, "{} -> {}", v, back);
        }

        /// Geodetic → ENU → geodetic is the identity: 1e-9° is ~0.1 mm.
        #[test]
        fn geodetic_round_trip(lat in -85.0f64..85.0, lon in -179.0f64..179.0, h in -400.0f64..5000.0,
                               dlat in -0.04f64..0.04, dlon in -0.04f64..0.04, dh in -300.0f64..1000.0) {
            let f = LocalFrame::new(Geodetic::new(lat, lon, h)).unwrap();
            let g = Geodetic::new(lat + dlat, lon + dlon, h + dh);
            let back = f.to_geodetic(&f.to_enu(&g));
            prop_assert!((back.lat_deg - g.lat_deg).abs() < 1e-9, "{:?} -> {:?}", g, back);
            prop_assert!((back.lon_deg - g.lon_deg).abs() < 1e-9, "{:?} -> {:?}", g, back);
            prop_assert!((back.alt_m - g.alt_m).abs() < 1e-3, "{:?} -> {:?}", g, back);
        }

        /// The frame is an isometry: distances between points equal their ECEF distances.
        #[test]
        fn preserves_distances(dlat in -0.03f64..0.03, dlon in -0.03f64..0.03, dh in -100.0f64..500.0) {
            let o = stanford();
            let f = LocalFrame::new(o).unwrap();
            let g = Geodetic::new(o.lat_deg + dlat, o.lon_deg + dlon, o.alt_m + dh);
            let ecef = |p: &Geodetic| {
                let (x, y, z) = map_3d::geodetic2ecef(p.lat_deg.to_radians(), p.lon_deg.to_radians(), p.alt_m, Ellipsoid::WGS84);
                Vector3::new(x, y, z)
            };
            let d_ecef = (ecef(&g) - ecef(&o)).norm();
            prop_assert!((f.to_enu(&g).norm() - d_ecef).abs() < 1e-6);
        }
    }
}
