//! Coarse scene geometry: a triangle mesh loaded from PLY (ASCII or binary) or OBJ, in the
//! mission's local ENU frame (m), validated.
//!
//! Parsing goes through `ply-rs-bw` and `tobj`. Validation refuses non-finite coordinates
//! and out-of-range indices, counts and drops degenerate triangles (zero area or a repeated
//! vertex), and enforces upload size limits.

use std::io::{BufReader, Cursor};

use nalgebra::Vector3;

use crate::mission::Aabb;

/// Triangles with an area below this (m²) are degenerate and dropped.
pub const DEGENERATE_AREA_M2: f64 = 1e-9;

/// File format of scene data.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SceneFormat {
    /// Stanford PLY, ASCII or binary (either endianness).
    Ply,
    /// Wavefront OBJ (faces triangulated as fans).
    Obj,
}

impl SceneFormat {
    /// The format of `bytes`: PLY when they start with the `ply` magic line, else OBJ.
    pub fn sniff(bytes: &[u8]) -> SceneFormat {
        if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
            SceneFormat::Ply
        } else {
            SceneFormat::Obj
        }
    }
}

/// Upload limits of scene data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneLimits {
    /// Largest accepted file, bytes (default 64 MiB).
    pub max_bytes: usize,
    /// Largest accepted number of triangles after triangulation (default 2 000 000).
    pub max_triangles: usize,
}

impl Default for SceneLimits {
    fn default() -> Self {
        SceneLimits {
            max_bytes: 64 << 20,
            max_triangles: 2_000_000,
        }
    }
}

/// Why scene data was refused.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file exceeds [`SceneLimits::max_bytes`].
    #[error(
        "scene file is {bytes} bytes, more than the limit of {limit} bytes: decimate the mesh or raise the limit"
    )]
    TooLarge {
        /// Size of the upload, bytes.
        bytes: usize,
        /// The limit, bytes.
        limit: usize,
    },
    /// More triangles than [`SceneLimits::max_triangles`].
    #[error("scene has {triangles} triangles, more than the limit of {limit}: decimate the mesh")]
    TooManyTriangles {
        /// Triangles in the file.
        triangles: usize,
        /// The limit.
        limit: usize,
    },
    /// The PLY parser refused the file.
    #[error("PLY scene cannot be parsed: {0}")]
    Ply(String),
    /// The OBJ parser refused the file.
    #[error("OBJ scene cannot be parsed: {0}")]
    Obj(String),
    /// A required PLY element or property is missing or has the wrong type.
    #[error(
        "PLY scene lacks {what}: a mesh needs `element vertex` with x, y, z and `element face` with `vertex_indices` (or `vertex_index`)"
    )]
    MissingPly {
        /// What is missing.
        what: String,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("scene vertex {index} has a non-finite coordinate ({x}, {y}, {z})")]
    NonFinite {
        /// Vertex index.
        index: usize,
        /// Coordinates as read, m.
        x: f64,
        /// m.
        y: f64,
        /// m.
        z: f64,
    },
    /// A face refers to a vertex that does not exist.
    #[error("scene face {face} refers to vertex {index}, but there are only {vertices} vertices")]
    BadIndex {
        /// Face number.
        face: usize,
        /// The index it names.
        index: i64,
        /// Vertex count.
        vertices: usize,
    },
    /// No usable triangle is left.
    #[error("scene has no usable triangle ({dropped} degenerate ones dropped)")]
    Empty {
        /// Degenerate triangles dropped.
        dropped: usize,
    },
}

/// A validated triangle mesh in the local ENU frame (m).
#[derive(Clone, Debug)]
pub struct Scene {
    /// Triangles, vertices in m.
    pub triangles: Vec<[Vector3<f64>; 3]>,
    /// Degenerate triangles counted and dropped at load.
    pub dropped_degenerate: usize,
    /// Bounds of the kept triangles, m.
    pub bounds: Aabb,
}

impl Scene {
    /// Loads PLY or OBJ data (format sniffed from the bytes) under `limits`.
    pub fn from_bytes(bytes: &[u8], limits: &SceneLimits) -> Result<Scene, SceneError> {
        if bytes.len() > limits.max_bytes {
            return Err(SceneError::TooLarge {
                bytes: bytes.len(),
                limit: limits.max_bytes,
            });
        }
        let (vertices, faces) = match SceneFormat::sniff(bytes) {
            SceneFormat::Ply => read_ply(bytes)?,
            SceneFormat::Obj => read_obj(bytes)?,
        };
        Scene::from_indexed(&vertices, &faces, limits)
    }

    /// Builds a scene from vertices (m) and polygons (vertex indices, fan-triangulated).
    pub fn from_indexed(
        vertices: &[Vector3<f64>],
        faces: &[Vec<i64>],
        limits: &SceneLimits,
    ) -> Result<Scene, SceneError> {
        for (index, v) in vertices.iter().enumerate() {
            if !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite()) {
                return Err(SceneError::NonFinite {
                    index,
                    x: v.x,
                    y: v.y,
                    z: v.z,
                });
            }
        }
        let count: usize = faces.iter().map(|f| f.len().saturating_sub(2)).sum();
        if count > limits.max_triangles {
            return Err(SceneError::TooManyTriangles {
                triangles: count,
                limit: limits.max_triangles,
            });
        }
        let mut triangles = Vec::with_capacity(count);
        let mut dropped = 0;
        for (face, idx) in faces.iter().enumerate() {
            for &i in idx {
                if i < 0 || i as usize >= vertices.len() {
                    return Err(SceneError::BadIndex {
                        face,
                        index: i,
                        vertices: vertices.len(),
                    });
                }
            }
            for k in 1..idx.len().saturating_sub(1) {
                let (a, b, c) = (idx[0] as usize, idx[k] as usize, idx[k + 1] as usize);
                let t = [vertices[a], vertices[b], vertices[c]];
                if a == b || b == c || a == c || triangle_area(&t) < DEGENERATE_AREA_M2 {
                    dropped += 1;
                } else {
                    triangles.push(t);
                }
            }
            if idx.len() < 3 {
                dropped += 1;
            }
        }
        Scene::from_triangles_counted(triangles, dropped)
    }

    /// Builds a scene from triangles (m), dropping degenerate ones.
    pub fn from_triangles(triangles: Vec<[Vector3<f64>; 3]>) -> Result<Scene, SceneError> {
        Scene::from_triangles_counted(triangles, 0)
    }

    fn from_triangles_counted(
        triangles: Vec<[Vector3<f64>; 3]>,
        mut dropped: usize,
    ) -> Result<Scene, SceneError> {
        let before = triangles.len();
        let triangles: Vec<_> = triangles
            .into_iter()
            .filter(|t| {
                t.iter().all(|v| v.iter().all(|c| c.is_finite()))
                    && triangle_area(t) >= DEGENERATE_AREA_M2
            })
            .collect();
        dropped += before - triangles.len();
        let first = triangles.first().ok_or(SceneError::Empty { dropped })?[0];
        let mut bounds = Aabb::new(first, first);
        for v in triangles.iter().flatten() {
            bounds.min = bounds.min.inf(v);
            bounds.max = bounds.max.sup(v);
        }
        Ok(Scene {
            triangles,
            dropped_degenerate: dropped,
            bounds,
        })
    }

    /// Total surface area, m².
    pub fn area_m2(&self) -> f64 {
        self.triangles.iter().map(triangle_area).sum()
    }
}

/// Vertices (m) and polygons (vertex indices) as read from a file.
type IndexedMesh = (Vec<Vector3<f64>>, Vec<Vec<i64>>);

/// Area of a triangle, m².
pub fn triangle_area(t: &[Vector3<f64>; 3]) -> f64 {
    0.5 * (t[1] - t[0]).cross(&(t[2] - t[0])).norm()
}

fn read_ply(bytes: &[u8]) -> Result<IndexedMesh, SceneError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let parser = Parser::<DefaultElement>::new();
    let ply = parser
        .read_ply(&mut Cursor::new(bytes))
        .map_err(|e| SceneError::Ply(e.to_string()))?;
    let missing = |what: &str| SceneError::MissingPly {
        what: what.to_string(),
    };
    let verts = ply
        .payload
        .get("vertex")
        .ok_or_else(|| missing("`element vertex`"))?;
    let scalar = |p: Option<&Property>, name: &str| -> Result<f64, SceneError> {
        match p {
            Some(Property::Float(v)) => Ok(f64::from(*v)),
            Some(Property::Double(v)) => Ok(*v),
            Some(other) => other
                .to_f32_lossy()
                .map(f64::from)
                .ok_or_else(|| missing(&format!("a scalar vertex property `{name}`"))),
            None => Err(missing(&format!("vertex property `{name}`"))),
        }
    };
    let mut vertices = Vec::with_capacity(verts.len());
    for v in verts {
        vertices.push(Vector3::new(
            scalar(v.get("x"), "x")?,
            scalar(v.get("y"), "y")?,
            scalar(v.get("z"), "z")?,
        ));
    }
    let face_el = ply
        .payload
        .get("face")
        .ok_or_else(|| missing("`element face`"))?;
    let mut faces = Vec::with_capacity(face_el.len());
    for f in face_el {
        let p = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .ok_or_else(|| missing("face property `vertex_indices`"))?;
        let idx: Vec<i64> = match p {
            Property::ListChar(v) => v.iter().map(|&i| i64::from(i)).collect(),
            Property::ListUChar(v) => v.iter().map(|&i| i64::from(i)).collect(),
            Property::ListShort(v) => v.iter().map(|&i| i64::from(i)).collect(),
            Property::ListUShort(v) => v.iter().map(|&i| i64::from(i)).collect(),
            Property::ListInt(v) => v.iter().map(|&i| i64::from(i)).collect(),
            Property::ListUInt(v) => v.iter().map(|&i| i64::from(i)).collect(),
            _ => return Err(missing("an integer list `vertex_indices`")),
        };
        faces.push(idx);
    }
    Ok((vertices, faces))
}

fn read_obj(bytes: &[u8]) -> Result<IndexedMesh, SceneError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let mut reader = BufReader::new(Cursor::new(bytes));
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &options, |_| Ok(Default::default()))
            .map_err(|e| SceneError::Obj(e.to_string()))?;
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for m in &models {
        let base = vertices.len() as i64;
        for p in m.mesh.positions.chunks_exact(3) {
            vertices.push(Vector3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
        }
        for t in m.mesh.indices.chunks_exact(3) {
            faces.push(t.iter().map(|&i| base + i64::from(i)).collect());
        }
    }
    if faces.is_empty() {
        return Err(SceneError::Obj("no faces (`f` lines) found".to_string()));
    }
    Ok((vertices, faces))
}
