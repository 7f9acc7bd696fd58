//! The operator HTTP API (axum). Handlers are thin: parse, validate, call the store or the
//! job runner, map the error to a status code. Every route but `GET /health` needs the
//! bearer token. Routes, bodies and curl examples: `docs/api.md`.

use crate::flight::{FlightCommand, FlightError, FlightRequest, Flights};
use crate::jobs::{JobError, JobSpec, Jobs, PlanOptions};
use crate::link_monitor::LinkMonitor;
use crate::store::{Kind, Meta, Store, StoreError, canonical_json, content_id, is_id};
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::stream::Stream;
use planner_core::mission::{Mission, VehiclePresets, parse_mission};
use planner_core::scan::scene::SceneFormat;
use planner_core::scan::{Scene, SceneLimits};
use serde::Deserialize;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};
use subtle::ConstantTimeEq;

/// The web UI's live view, the scene data and the exports (issue #15).
#[path = "api_ui.rs"]
mod ui;

/// What the handlers share.
pub struct AppState {
    /// The store.
    pub store: Arc<Store>,
    /// The planner jobs.
    pub jobs: Arc<Jobs>,
    pub flights: Arc<Flights>,
    /// The link watcher.
    pub link: LinkMonitor,
    /// Vehicle presets missions may name.
    pub presets: VehiclePresets,
    /// SHA-256 of the bearer token (the token itself is not kept).
    pub token_digest: [u8; 32],
    /// Largest mission upload, bytes.
    pub max_mission_bytes: usize,
    /// Largest scene upload, bytes.
    pub max_scene_bytes: usize,
    /// When the daemon started.
    pub started: Instant,
    /// What opening the store cleaned.
    pub recovery: crate::store::Recovery,
    /// The safety listener (`None`: `[safety] key_file` not set).
    pub safety: Option<Arc<crate::safety_listener::SafetyListener>>,
}

type AppStateArc = Arc<AppState>;

/// An API error: status, a short code and a message that says what was wrong and where.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    code: &'static str,
    message: String,
    path: Option<String>,
}

impl ApiError {
    fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        ApiError {
            status,
            code,
            message: message.into(),
            path: None,
        }
    }

    fn bad(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "bad-request", message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut body = json!({ "error": self.code, "message": self.message });
        if let Some(p) = self.path {
            body["path"] = p.into();
        }
        (self.status, Json(body)).into_response()
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound { .. } => {
                ApiError::new(StatusCode::NOT_FOUND, "not-found", e.to_string())
            }
            StoreError::Quota { .. } => {
                ApiError::new(StatusCode::INSUFFICIENT_STORAGE, "quota", e.to_string())
            }
            StoreError::Io { .. } => {
                tracing::error!(error = %e, "store failure");
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "store", e.to_string())
            }
        }
    }
}

impl From<JobError> for ApiError {
    fn from(e: JobError) -> Self {
        match e {
            JobError::QueueFull(_) => {
                ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "queue-full", e.to_string())
            }
            JobError::NotFound(_) => {
                ApiError::new(StatusCode::NOT_FOUND, "not-found", e.to_string())
            }
        }
    }
}

/// The router with every route.
pub fn router(state: AppStateArc, max_concurrent: usize) -> Router {
    let mission_limit = state.max_mission_bytes;
    let scene_limit = state.max_scene_bytes;
    let authed = Router::new()
        .route("/status", get(status))
        .route(
            "/missions",
            get(list_missions)
                .post(upload_mission)
                .layer(DefaultBodyLimit::max(mission_limit))
                .layer(middleware::from_fn_with_state(
                    mission_limit,
                    refuse_announced_oversize,
                )),
        )
        .route("/missions/{id}", get(get_mission).delete(delete_mission))
        .route(
            "/missions/{id}/plan",
            post(plan_mission).layer(DefaultBodyLimit::max(64 << 10)),
        )
        .route(
            "/scenes",
            get(list_scenes)
                .post(upload_scene)
                .layer(DefaultBodyLimit::max(scene_limit))
                .layer(middleware::from_fn_with_state(
                    scene_limit,
                    refuse_announced_oversize,
                )),
        )
        .route("/scenes/{id}", get(get_scene).delete(delete_scene))
        .route("/jobs", get(list_jobs))
        .route("/jobs/{id}", get(get_job).delete(cancel_job))
        .route("/plans", get(list_plans))
        .route("/plans/{id}", get(get_plan).delete(delete_plan))
        .route("/plans/{id}/samples", get(get_plan_samples))
        .route(
            "/flights",
            post(start_flight).layer(DefaultBodyLimit::max(64 << 10)),
        )
        .route("/flight", get(get_flight))
        .route("/flight/pause", post(pause_flight))
        .route("/flight/resume", post(resume_flight))
        .route("/flight/stop", post(stop_flight))
        .route("/flight/abort", post(abort_flight))
        .route("/plans/{id}/path", get(get_plan_path))
        .route("/events", get(events))
        // The web UI's live view and the exports (issue #15).
        .route("/vehicle", get(ui::vehicle))
        .route("/scenes/{id}/data", get(ui::get_scene_data))
        .route("/plans/{id}/export.kml", ui::export(ui::PathExport::Kml))
        .route(
            "/plans/{id}/export.geojson",
            ui::export(ui::PathExport::GeoJson),
        )
        .route("/plans/{id}/export.csv", get(ui::export_csv))
        .route(
            "/plans/{id}/export.odm-geo.txt",
            ui::export(ui::PathExport::OdmGeo),
        )
        .route(
            "/plans/{id}/export.colmap-images.txt",
            ui::export(ui::PathExport::Colmap),
        )
        .route_layer(middleware::from_fn_with_state(state.clone(), require_token));
    Router::new()
        .route("/health", get(health))
        // The web UI's files (no data: served without the token, see web.rs).
        .merge(crate::web::router())
        .merge(authed)
        .fallback(|| async {
            ApiError::new(
                StatusCode::NOT_FOUND,
                "not-found",
                "no such route; the routes are listed in docs/api.md",
            )
        })
        .layer(tower::limit::ConcurrencyLimitLayer::new(max_concurrent))
        .with_state(state)
}

/// Answers 413 at once to a body whose announced length is over `limit` bytes, before any
/// of it is read (bodies without a length are cut at the limit by [`DefaultBodyLimit`]).
async fn refuse_announced_oversize(
    State(limit): State<usize>,
    headers: HeaderMap,
    request: Request,
    next: Next,
) -> Response {
    let announced = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    match announced {
        Some(n) if n > limit as u64 => ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "too-large",
            format!("the body is {n} bytes, more than the limit of {limit} bytes for this route"),
        )
        .into_response(),
        _ => next.run(request).await,
    }
}

/// The SHA-256 of a token, the form in which it is compared.
pub fn token_digest(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

async fn require_token(
    State(state): State<AppStateArc>,
    headers: HeaderMap,
    request: Request,
    next: Next,
) -> Response {
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    // Digests of equal length are compared in constant time, so neither the token nor its
    // length leaks through timing.
    let ok = given.is_some_and(|t| bool::from(token_digest(t).ct_eq(&state.token_digest)));
    if ok {
        return next.run(request).await;
    }
    let mut r = ApiError::new(
        StatusCode::UNAUTHORIZED,
        "unauthorized",
        if given.is_none() {
            "this route needs the header 'Authorization: Bearer TOKEN' (the token is in the file named by api.token_file)"
        } else {
            "wrong token: send the token held in the file named by api.token_file"
        },
    )
    .into_response();
    r.headers_mut()
        .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    r
}

async fn health() -> Json<Value> {
    Json(json!({ "status": "ok" }))
}

async fn status(State(s): State<AppStateArc>) -> Json<Value> {
    Json(json!({
        "version": env!("CARGO_PKG_VERSION"),
        "uptime_s": s.started.elapsed().as_secs_f64(),
        "store": s.store.usage(),
        "store_recovery": s.recovery,
        "jobs": {
            "max_at_once": s.jobs.max_jobs(),
            "by_state": s.jobs.counts(),
        },
        "planner": { "last_jobs": s.jobs.last_durations() },
        "link": s.link.view(),
        "flight": s.flights.status(),
        "safety": s.safety.as_ref().map(|l| l.counters()),
    }))
}

fn meta_json(m: &Meta) -> Value {
    serde_json::to_value(m).expect("metadata serialises")
}

/// Runs blocking work (parsing, validation, fsync) off the async workers.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f).await.map_err(|e| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            format!("worker failed: {e}"),
        )
    })?
}

fn checked_id(id: &str, kind: Kind) -> Result<&str, ApiError> {
    if is_id(id) {
        Ok(id)
    } else {
        Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "not-found",
            format!(
                "no {} with id {:?} (ids are 32 hex digits)",
                kind.name(),
                id.chars().take(64).collect::<String>()
            ),
        ))
    }
}

async fn list_missions(State(s): State<AppStateArc>) -> Json<Value> {
    Json(
        json!({ "missions": s.store.list(Kind::Mission).iter().map(meta_json).collect::<Vec<_>>() }),
    )
}

/// Validates a mission upload exactly as `flightd plan` does and returns its metadata and
/// canonical bytes.
pub fn accept_mission(body: &[u8], presets: &VehiclePresets) -> Result<(Meta, Vec<u8>), ApiError> {
    let text = std::str::from_utf8(body).map_err(|e| {
        ApiError::bad(format!(
            "(document): the mission is not UTF-8 text (byte {})",
            e.valid_up_to()
        ))
    })?;
    let mission = parse_mission(text, presets).map_err(|e| ApiError {
        status: StatusCode::BAD_REQUEST,
        code: "invalid-mission",
        message: e.to_string(),
        path: Some(e.path.clone()),
    })?;
    let value: Value = serde_json::from_str(text).expect("parse_mission accepted the JSON");
    let canonical = canonical_json(&value);
    let mut details = BTreeMap::new();
    let name = match &mission {
        Mission::Shot(m) => {
            details.insert("kind".into(), "shot".into());
            details.insert("duration_s".into(), m.duration_s().into());
            details.insert("keyframes".into(), m.keyframes.len().into());
            m.name.clone()
        }
        Mission::Scan(m) => {
            details.insert("kind".into(), "scan".into());
            details.insert("scene".into(), m.scene.clone().into());
            m.name.clone()
        }
    };
    let format = if value.get("keyFrameList").is_some() {
        "horus-shot"
    } else {
        "flightd-mission"
    };
    Ok((
        Meta {
            id: content_id(&canonical),
            kind: Kind::Mission,
            name,
            format: format.into(),
            bytes: 0,
            created_unix_ms: 0,
            details,
        },
        canonical,
    ))
}

async fn upload_mission(
    State(s): State<AppStateArc>,
    body: Bytes,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let st = s.clone();
    let (meta, new) = blocking(move || {
        let (meta, canonical) = accept_mission(&body, &st.presets)?;
        Ok(st.store.put(meta, &canonical)?)
    })
    .await?;
    if new {
        tracing::info!(id = %meta.id, name = %meta.name, "mission stored");
    }
    let code = if new {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((code, Json(meta_json(&meta))))
}

async fn get_mission(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = checked_id(&id, Kind::Mission)?.to_string();
    let (meta, bytes, keyframes) = blocking(move || {
        let (meta, bytes) = s.store.read(Kind::Mission, &id)?;
        let keyframes = ui::shot_keyframes(&bytes, &s.presets);
        Ok((meta, bytes, keyframes))
    })
    .await?;
    let doc: Value = serde_json::from_slice(&bytes).map_err(|e| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "store",
            format!("stored mission {} is not JSON: {e}", meta.id),
        )
    })?;
    let mut out = json!({ "meta": meta_json(&meta), "mission": doc });
    if let Some(k) = keyframes {
        out["keyframes"] = k;
    }
    Ok(Json(out))
}

async fn delete_mission(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = checked_id(&id, Kind::Mission)?.to_string();
    blocking(move || {
        let meta = s.store.delete(Kind::Mission, &id)?;
        // Its plans go with it.
        let mut plans = Vec::new();
        for p in s.store.list(Kind::Plan) {
            if p.details.get("mission_id").and_then(Value::as_str) == Some(id.as_str()) {
                s.store.delete(Kind::Plan, &p.id)?;
                if s.store.get(Kind::Path, &p.id).is_some() {
                    s.store.delete(Kind::Path, &p.id)?;
                }
                plans.push(p.id);
            }
        }
        Ok(Json(
            json!({ "deleted": meta_json(&meta), "plans_deleted": plans }),
        ))
    })
    .await
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneQuery {
    /// The name missions refer to the scene by.
    name: Option<String>,
}

async fn upload_scene(
    State(s): State<AppStateArc>,
    Query(q): Query<SceneQuery>,
    body: Bytes,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let id = content_id(&body);
    let name = q.name.unwrap_or_else(|| format!("scene-{}", &id[..8]));
    if name.is_empty()
        || name.len() > 128
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    {
        return Err(ApiError::bad(format!(
            "name: a scene name is 1 to 128 letters, digits, '-', '_' or '.', got {:?}",
            name.chars().take(140).collect::<String>()
        )));
    }
    let st = s.clone();
    let max_bytes = s.max_scene_bytes;
    let (meta, new) = blocking(move || {
        let limits = SceneLimits {
            max_bytes,
            ..SceneLimits::default()
        };
        let scene = Scene::from_bytes(&body, &limits).map_err(|e| ApiError {
            status: StatusCode::BAD_REQUEST,
            code: "invalid-scene",
            message: format!("scene: {e}"),
            path: None,
        })?;
        let mut details = BTreeMap::new();
        details.insert("triangles".into(), scene.triangles.len().into());
        let meta = Meta {
            id,
            kind: Kind::Scene,
            name,
            format: match SceneFormat::sniff(&body) {
                SceneFormat::Ply => "ply",
                SceneFormat::Obj => "obj",
            }
            .into(),
            bytes: 0,
            created_unix_ms: 0,
            details,
        };
        Ok(st.store.put(meta, &body)?)
    })
    .await?;
    let code = if new {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((code, Json(meta_json(&meta))))
}

async fn list_scenes(State(s): State<AppStateArc>) -> Json<Value> {
    Json(json!({ "scenes": s.store.list(Kind::Scene).iter().map(meta_json).collect::<Vec<_>>() }))
}

async fn get_scene(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = checked_id(&id, Kind::Scene)?;
    Ok(Json(meta_json(&s.store.find(Kind::Scene, id)?)))
}

async fn delete_scene(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = checked_id(&id, Kind::Scene)?.to_string();
    blocking(move || {
        Ok(Json(
            json!({ "deleted": meta_json(&s.store.delete(Kind::Scene, &id)?) }),
        ))
    })
    .await
}

/// The scene a scan mission names: by id, else by the unique scene of that name.
fn resolve_scene(store: &Store, name: &str) -> Result<Meta, ApiError> {
    if is_id(name)
        && let Some(m) = store.get(Kind::Scene, name)
    {
        return Ok(m);
    }
    let matches: Vec<Meta> = store
        .list(Kind::Scene)
        .into_iter()
        .filter(|m| m.name == name)
        .collect();
    match matches.len() {
        1 => Ok(matches.into_iter().next().expect("one")),
        0 => Err(ApiError::new(
            StatusCode::CONFLICT,
            "scene-missing",
            format!(
                "scene: the mission names scene {name:?}, which is not stored; upload it first (POST /scenes?name={name})"
            ),
        )),
        n => Err(ApiError::new(
            StatusCode::CONFLICT,
            "scene-ambiguous",
            format!(
                "scene: {n} stored scenes are named {name:?}; name the scene by its id in the mission, or delete the others"
            ),
        )),
    }
}

async fn plan_mission(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
    body: Bytes,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let id = checked_id(&id, Kind::Mission)?;
    let options: PlanOptions = if body.iter().all(u8::is_ascii_whitespace) {
        PlanOptions::default()
    } else {
        serde_json::from_slice(&body).map_err(|e| ApiError::bad(format!("plan options: {e}")))?
    };
    options
        .validate()
        .map_err(|e| ApiError::bad(format!("plan options: {e}")))?;
    let mission = s.store.find(Kind::Mission, id)?;
    let scene = match mission.details.get("scene").and_then(Value::as_str) {
        Some(name) => {
            let m = resolve_scene(&s.store, name)?;
            let path = s.store.data_path(&m);
            Some((m, path))
        }
        None => None,
    };
    let spec = JobSpec {
        mission_path: s.store.data_path(&mission),
        mission,
        scene,
        options,
    };
    let job = s.jobs.submit(spec)?;
    tracing::info!(job = job.id, mission = %job.mission_id, "plan job queued");
    Ok((
        StatusCode::ACCEPTED,
        Json(serde_json::to_value(&job).expect("job serialises")),
    ))
}

async fn list_jobs(State(s): State<AppStateArc>) -> Json<Value> {
    Json(json!({ "jobs": s.jobs.list() }))
}

fn job_id(id: &str) -> Result<u64, ApiError> {
    id.parse().map_err(|_| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            "not-found",
            format!(
                "no job with id {:?} (job ids are numbers)",
                id.chars().take(64).collect::<String>()
            ),
        )
    })
}

async fn get_job(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(
        serde_json::to_value(s.jobs.get(job_id(&id)?)?).expect("job serialises"),
    ))
}

async fn cancel_job(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(
        serde_json::to_value(s.jobs.cancel(job_id(&id)?)?).expect("job serialises"),
    ))
}

async fn list_plans(State(s): State<AppStateArc>) -> Json<Value> {
    Json(json!({ "plans": s.store.list(Kind::Plan).iter().map(meta_json).collect::<Vec<_>>() }))
}

/// The plan report, byte for byte what `flightd plan --json` printed.
async fn get_plan(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let id = checked_id(&id, Kind::Plan)?.to_string();
    let (_, bytes) = blocking(move || Ok(s.store.read(Kind::Plan, &id)?)).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

async fn delete_plan(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = checked_id(&id, Kind::Plan)?.to_string();
    blocking(move || {
        let meta = s.store.delete(Kind::Plan, &id)?;
        if s.store.get(Kind::Path, &id).is_some() {
            s.store.delete(Kind::Path, &id)?;
        }
        Ok(Json(json!({ "deleted": meta_json(&meta) })))
    })
    .await
}

/// The samples of a plan planned with `"samples": true`.
async fn get_plan_samples(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let id = checked_id(&id, Kind::Plan)?.to_string();
    let (meta, bytes) = blocking(move || Ok(s.store.read(Kind::Plan, &id)?)).await?;
    let mut report: Value = serde_json::from_slice(&bytes).map_err(|e| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "store",
            format!("stored plan {} is not JSON: {e}", meta.id),
        )
    })?;
    match report.get_mut("samples").map(Value::take) {
        Some(samples) => Ok(Json(json!({ "plan_id": meta.id, "samples": samples }))),
        None => Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "no-samples",
            "this plan was made without samples: plan the mission again with {\"samples\": true}",
        )),
    }
}

/// Server-sent events: `job` on every job change, `status` every second.
async fn events(
    State(s): State<AppStateArc>,
) -> Sse<impl Stream<Item = Result<Event, std::convert::Infallible>>> {
    let rx = s.jobs.subscribe();
    let flights = s.flights.subscribe();
    let stream = futures_util::stream::unfold(
        (
            rx,
            flights,
            s,
            tokio::time::interval(Duration::from_secs(1)),
        ),
        |(mut rx, mut flights, s, mut tick)| async move {
            let event = tokio::select! {
                f = flights.recv() => match f {
                    Ok(f) => Event::default().event("flight").json_data(&f).expect("flight serialises"),
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(n)) => {
                        Event::default().event("lagged").data(n.to_string())
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return None,
                },
                r = rx.recv() => match r {
                    Ok(e) => Event::default().event("job").json_data(&e.job).expect("job serialises"),
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(n)) => {
                        Event::default().event("lagged").data(n.to_string())
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return None,
                },
                _ = tick.tick() => Event::default().event("status").json_data(json!({
                    "uptime_s": s.started.elapsed().as_secs_f64(),
                    "jobs": s.jobs.counts(),
                    "link": s.link.view(),
                })).expect("status serialises"),
            };
            Some((Ok(event), (rx, flights, s, tick)))
        },
    );
    Sse::new(stream).keep_alive(KeepAlive::default())
}

impl From<FlightError> for ApiError {
    fn from(e: FlightError) -> Self {
        match e {
            FlightError::Refused(_) => {
                ApiError::new(StatusCode::CONFLICT, "preflight", e.to_string())
            }
            FlightError::NoFlight => {
                ApiError::new(StatusCode::CONFLICT, "no-flight", e.to_string())
            }
            FlightError::Latched => {
                ApiError::new(StatusCode::CONFLICT, "full-stop-latched", e.to_string())
            }
            FlightError::Internal(_) => {
                tracing::error!(error = %e, "flight failure");
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string())
            }
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StartFlight {
    plan_id: String,
    /// The operator accepts the plan's framing warning (the gimbal held at its stop where
    /// the camera would look past its range); default false.
    #[serde(default)]
    accept_framing_warning: bool,
}

/// `POST /flights {"plan_id": ID, "accept_framing_warning": false}`: preflight, then fly the
/// plan. 201 with the flight's status; 409 `preflight` with every refusal (nothing moved),
/// `framing` among them for a plan with a framing warning not accepted.
async fn start_flight(
    State(s): State<AppStateArc>,
    body: Bytes,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let req: StartFlight =
        serde_json::from_slice(&body).map_err(|e| ApiError::bad(format!("flight: {e}")))?;
    let plan_id = checked_id(&req.plan_id, Kind::Plan)?.to_string();
    blocking(move || {
        let plan = s.store.find(Kind::Plan, &plan_id)?;
        let (_, path_bytes) = s.store.read(Kind::Path, &plan_id).map_err(|e| match e {
            StoreError::NotFound { .. } => ApiError::new(
                StatusCode::CONFLICT,
                "no-path",
                "this plan has no flight path (a scan without a flyable trajectory, or planned by an older flightd): plan the mission again",
            ),
            e => e.into(),
        })?;
        let path = std::str::from_utf8(&path_bytes)
            .map_err(|e| e.to_string())
            .and_then(|t| {
                planner_core::flight_path::FlightPath::from_json(t).map_err(|e| e.to_string())
            })
            .map_err(|e| {
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "store", format!("stored flight path: {e}"))
            })?;
        let mission_id = plan
            .details
            .get("mission_id")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string();
        let (_, mission_bytes) = s.store.read(Kind::Mission, &mission_id)?;
        let text = String::from_utf8_lossy(&mission_bytes);
        let mission = parse_mission(&text, &s.presets).map_err(|e| {
            ApiError::new(StatusCode::CONFLICT, "mission", format!("the plan's mission no longer validates: {e}"))
        })?;
        let (kind, vehicle, airspace) = match &mission {
            Mission::Shot(m) => ("shot", m.vehicle.clone(), m.airspace.clone()),
            Mission::Scan(m) => ("scan", m.vehicle.clone(), m.airspace.clone()),
        };
        let request = FlightRequest {
            plan_id: plan_id.clone(),
            mission: plan.name.clone(),
            kind,
            feasible: plan.details.get("feasible").and_then(Value::as_bool) == Some(true),
            // Absent or null: no warning. Present but unreadable: refused, never flown as if
            // there were none.
            framing: match plan.details.get("framing") {
                None | Some(Value::Null) => None,
                Some(f) => Some(serde_json::from_value(f.clone()).map_err(|e| {
                    ApiError::new(
                        StatusCode::CONFLICT,
                        "plan",
                        format!("the plan's framing warning does not read ({e}): plan the mission again"),
                    )
                })?),
            },
            accept_framing_warning: req.accept_framing_warning,
            path,
            vehicle,
            airspace,
        };
        match s.flights.start(request) {
            Ok(status) => {
                tracing::info!(flight = status.id, plan = %plan_id, "flight started");
                Ok((StatusCode::CREATED, Json(serde_json::to_value(&status).expect("status serialises"))))
            }
            Err(FlightError::Refused(refusals)) => {
                let e = FlightError::Refused(refusals.clone());
                tracing::warn!(plan = %plan_id, error = %e, "flight refused");
                Ok((
                    StatusCode::CONFLICT,
                    Json(json!({ "error": "preflight", "message": e.to_string(), "refusals": refusals })),
                ))
            }
            Err(e) => Err(e.into()),
        }
    })
    .await
}

/// `GET /flight`: the current or last flight.
async fn get_flight(State(s): State<AppStateArc>) -> Result<Json<Value>, ApiError> {
    match s.flights.status() {
        Some(f) => Ok(Json(serde_json::to_value(&f).expect("status serialises"))),
        None => Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "no-flight",
            "no flight since the daemon started",
        )),
    }
}

async fn flight_command(s: AppStateArc, c: FlightCommand) -> Result<Json<Value>, ApiError> {
    blocking(move || {
        let st = s.flights.command(c)?;
        tracing::info!(flight = st.id, command = ?c, "flight command");
        Ok(Json(serde_json::to_value(&st).expect("status serialises")))
    })
    .await
}

async fn pause_flight(State(s): State<AppStateArc>) -> Result<Json<Value>, ApiError> {
    flight_command(s, FlightCommand::Pause).await
}

async fn resume_flight(State(s): State<AppStateArc>) -> Result<Json<Value>, ApiError> {
    flight_command(s, FlightCommand::Resume).await
}

async fn stop_flight(State(s): State<AppStateArc>) -> Result<Json<Value>, ApiError> {
    flight_command(s, FlightCommand::Stop).await
}

async fn abort_flight(State(s): State<AppStateArc>) -> Result<Json<Value>, ApiError> {
    flight_command(s, FlightCommand::Abort).await
}

/// `GET /plans/{id}/path`: the plan's flight path (`docs/plan-report.md`).
async fn get_plan_path(
    State(s): State<AppStateArc>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let id = checked_id(&id, Kind::Plan)?.to_string();
    let (_, bytes) = blocking(move || Ok(s.store.read(Kind::Path, &id)?)).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}
