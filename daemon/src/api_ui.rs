//! The API's routes for the web UI (`GET /vehicle`, `GET /scenes/{id}/data`) and the
//! exports (`GET /plans/{id}/export.*`, `docs/api.md`, "Exports"): thin handlers over
//! `link_monitor::VehicleView` and `exports`, in the API's error shape.

use super::*;

/// A stored shot's keyframes in its local frame (ENU, m; a Horus file's converted as
/// `flightd plan` converts it) for `GET /missions/{id}`: `[{t, look_from, look_at}]`;
/// `None` for a scan.
pub(super) fn shot_keyframes(bytes: &[u8], presets: &VehiclePresets) -> Option<Value> {
    match parse_mission(&String::from_utf8_lossy(bytes), presets) {
        Ok(Mission::Shot(m)) => Some(
            m.keyframes
                .iter()
                .map(|k| json!({ "t": k.t, "look_from": k.look_from, "look_at": k.look_at }))
                .collect(),
        ),
        _ => None,
    }
}

/// `GET /vehicle`: where the vehicle is now, also in the current or last flight's frame.
pub(super) async fn vehicle(State(s): State<AppStateArc>) -> Result<Json<Value>, ApiError> {
    let (age, m) = s.link.latest().ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            "no-vehicle",
            "the link has published no vehicle state yet: is `flightd link` running on link.instance?",
        )
    })?;
    let origin = s.flights.status().and_then(|f| f.origin);
    let view = crate::link_monitor::VehicleView::of(&m, age, origin);
    Ok(Json(
        serde_json::to_value(view).expect("a vehicle view serialises"),
    ))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ExportQuery {
    /// `LAT,LON,ALT_M`: the origin of a plan whose mission has none.
    pub(super) origin: Option<String>,
}

impl From<crate::exports::ExportError> for ApiError {
    fn from(e: crate::exports::ExportError) -> Self {
        use crate::exports::ExportError as E;
        match e {
            E::NoOrigin | E::BadOrigin(_) => ApiError {
                path: Some("origin".into()),
                ..ApiError::bad(e.to_string())
            },
            E::NoImages => ApiError::new(StatusCode::NOT_FOUND, "no-images", e.to_string()),
            E::BadSample { .. } => {
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "store", e.to_string())
            }
        }
    }
}

/// `GET /scenes/{id}/data`: the scene's mesh as uploaded (OBJ or PLY), for the 3-D preview.
pub(super) async fn get_scene_data(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let id = checked_id(&id, Kind::Scene)?.to_string();
    let (meta, bytes) = blocking(move || Ok(s.store.read(Kind::Scene, &id)?)).await?;
    let content_type = if meta.format == "obj" {
        "model/obj"
    } else {
        "application/octet-stream"
    };
    Ok(([(header::CONTENT_TYPE, content_type)], bytes).into_response())
}

/// The plan's name and flight path, and the frame to place it with.
async fn export_input(
    s: AppStateArc,
    id: String,
    q: &ExportQuery,
) -> Result<
    (
        String,
        String,
        planner_core::flight_path::FlightPath,
        Option<planner_core::geo::Geodetic>,
    ),
    ApiError,
> {
    let id = checked_id(&id, Kind::Plan)?.to_string();
    let origin = q
        .origin
        .as_deref()
        .map(crate::exports::parse_origin)
        .transpose()?;
    blocking(move || {
        let plan = s.store.find(Kind::Plan, &id)?;
        let (_, bytes) = s.store.read(Kind::Path, &id).map_err(|e| match e {
            StoreError::NotFound { .. } => ApiError::new(
                StatusCode::NOT_FOUND,
                "no-path",
                "this plan has no flight path (a scan without a flyable trajectory): nothing to export",
            ),
            e => e.into(),
        })?;
        let path = planner_core::flight_path::FlightPath::from_json(&String::from_utf8_lossy(&bytes))
            .map_err(|e| {
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "store", format!("stored flight path: {e}"))
            })?;
        Ok((id, plan.name, path, origin))
    })
    .await
}

/// A download: content type and a file name made of the plan's name.
fn download(content_type: &'static str, name: &str, suffix: &str, body: String) -> Response {
    let safe: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .take(100)
        .collect();
    (
        [
            (header::CONTENT_TYPE, content_type.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{safe}{suffix}\""),
            ),
        ],
        body,
    )
        .into_response()
}

/// What a plan's flight path is exported as.
#[derive(Debug, Clone, Copy)]
pub(super) enum PathExport {
    /// A Google Earth tour of the camera (`export.kml`).
    Kml,
    /// The look-from and look-at paths (`export.geojson`).
    GeoJson,
    /// A scan's image positions for OpenDroneMap (`export.odm-geo.txt`).
    OdmGeo,
    /// A scan's image poses as a COLMAP `images.txt` (`export.colmap-images.txt`; local
    /// frame, so `origin` is not used).
    Colmap,
}

/// `GET /plans/{id}/export.*` for one [`PathExport`]; `?origin=LAT,LON,ALT_M` places a
/// plan whose mission has no origin.
pub(super) fn export(kind: PathExport) -> axum::routing::MethodRouter<AppStateArc> {
    get(
        move |State(s): State<AppStateArc>,
              Path(id): Path<String>,
              Query(q): Query<ExportQuery>| async move {
            let (id, name, path, origin) = export_input(s, id, &q).await?;
            let frame = || crate::exports::frame_of(&path, origin);
            use crate::exports as x;
            let (content_type, suffix, body) = match kind {
                PathExport::Kml => (
                    "application/vnd.google-earth.kml+xml",
                    ".kml",
                    x::kml_tour(&name, &path, &frame()?),
                ),
                PathExport::GeoJson => (
                    "application/geo+json",
                    ".geojson",
                    x::geojson_paths(&name, &id, &path, &frame()?).to_string(),
                ),
                PathExport::OdmGeo => (
                    "text/plain; charset=utf-8",
                    "-geo.txt",
                    x::odm_geo(&path, &frame()?)?,
                ),
                PathExport::Colmap => (
                    "text/plain; charset=utf-8",
                    "-images.txt",
                    x::colmap_images(&path)?,
                ),
            };
            Ok::<_, ApiError>(download(content_type, &name, suffix, body))
        },
    )
}

/// `GET /plans/{id}/export.csv`: the report's samples (a plan made with `"samples": true`).
pub(super) async fn export_csv(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let id = checked_id(&id, Kind::Plan)?.to_string();
    let (meta, bytes) = blocking(move || Ok(s.store.read(Kind::Plan, &id)?)).await?;
    let report: Value = serde_json::from_slice(&bytes).map_err(|e| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "store",
            format!("stored plan {} is not JSON: {e}", meta.id),
        )
    })?;
    let samples = report["samples"].as_array().ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            "no-samples",
            if report["kind"] == "scan" {
                "a scan's report has no samples (only a shot's has): export its path as KML or GeoJSON, its images as geo.txt or images.txt"
            } else {
                "this plan was made without samples: plan the mission again with {\"samples\": true}"
            },
        )
    })?;
    let csv = crate::exports::samples_csv(samples)?;
    Ok(download(
        "text/csv; charset=utf-8",
        &meta.name,
        "-samples.csv",
        csv,
    ))
}
