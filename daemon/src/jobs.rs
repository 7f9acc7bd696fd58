//! Planning jobs: each job is a `flightd plan` child process, so that the API's plan report
//! is the command line's `--json` document by construction, a cancelled or timed-out job is
//! ended at once (SIGKILL) whatever the planner is doing, and a planner that exhausts
//! memory or crashes cannot take the daemon, or the flight path, with it.
//!
//! At most [`JobSettings::max_jobs`] children run at once (the others wait in a bounded
//! queue); each is pinned to the cores not reserved for the flight path, runs at a lower
//! priority (nice 10) and under an address-space limit. Progress comes from the child's
//! `--progress-json` lines on stderr. A job's report is stored only when the child ends
//! with a verdict (exit 0 or 3): a cancelled, timed-out or failed job stores nothing.

use crate::store::{Kind, Meta, Store, canonical_json, content_id};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncBufReadExt, AsyncReadExt, BufReader};
use tokio::sync::{Notify, Semaphore, broadcast};

/// Options of a plan: the options of `flightd plan`, as the API's request body.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanOptions {
    /// `off`, `auto` or `stretch`; `None`: the mission's own `retime`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub retime: Option<String>,
    /// Samples of the retime grid; `None`: the planner's default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub retime_samples: Option<usize>,
    /// Time step of the feasibility check, s; `None`: 0.02 s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt_s: Option<f64>,
    /// Keep every sample of the check in the report.
    pub samples: bool,
    /// For scans, also plan the baselines.
    pub compare: bool,
}

impl PlanOptions {
    /// Checks the options, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(r) = &self.retime
            && !["off", "auto", "stretch"].contains(&r.as_str())
        {
            return Err(format!(
                "retime: must be \"off\", \"auto\" or \"stretch\", got {r:?}"
            ));
        }
        if let Some(n) = self.retime_samples
            && !(10..=5000).contains(&n)
        {
            return Err(format!("retime_samples: must be in 10..=5000, got {n}"));
        }
        if let Some(dt) = self.dt_s
            && !(dt.is_finite() && dt >= 0.001 && dt <= 1.0)
        {
            return Err(format!(
                "dt_s: must be a time step in [0.001, 1] s, got {dt}"
            ));
        }
        Ok(())
    }

    fn args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(r) = &self.retime {
            a.extend(["--retime".into(), r.clone()]);
        }
        if let Some(n) = self.retime_samples {
            a.extend(["--retime-samples".into(), n.to_string()]);
        }
        if let Some(dt) = self.dt_s {
            a.extend(["--dt".into(), dt.to_string()]);
        }
        if self.samples {
            a.push("--samples".into());
        }
        if self.compare {
            a.push("--compare".into());
        }
        a
    }
}

/// How a job stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum JobState {
    /// Waiting for a free planner slot.
    Queued,
    /// The planner runs.
    Running,
    /// Planned: the report is stored under `plan_id` (feasible or not).
    Done,
    /// The planner refused the input or failed; `error` says why.
    Failed,
    /// Cancelled by the operator; nothing was stored.
    Cancelled,
    /// Ran past the time limit and was ended; nothing was stored.
    TimedOut,
}

impl JobState {
    /// Whether the job has ended.
    pub fn ended(self) -> bool {
        !matches!(self, JobState::Queued | JobState::Running)
    }
}

/// What the API shows of a job.
#[derive(Clone, Debug, Serialize)]
pub struct JobInfo {
    /// Job id (counts up from 1 in each daemon run).
    pub id: u64,
    /// `shot` or `scan`.
    pub mission_kind: String,
    /// The mission planned.
    pub mission_id: String,
    /// Its name.
    pub mission_name: String,
    /// The scene, for scans.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene_id: Option<String>,
    /// Where the report is stored once done.
    pub plan_id: String,
    /// The options.
    pub options: PlanOptions,
    /// State.
    pub state: JobState,
    /// Planner stage last reported (e.g. `retime`, `coverage`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
    /// Progress of the stage in [0, 1].
    pub fraction: f64,
    /// Seconds since the job started running (or ran, once ended).
    pub elapsed_s: f64,
    /// Whether the plan is feasible, once done.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feasible: Option<bool>,
    /// Why it failed, timed out or was cancelled.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A job to run: what the API resolved from the request.
#[derive(Clone, Debug)]
pub struct JobSpec {
    /// The mission.
    pub mission: Meta,
    /// Its bytes' file.
    pub mission_path: PathBuf,
    /// The scene and its file, for scans.
    pub scene: Option<(Meta, PathBuf)>,
    /// Options.
    pub options: PlanOptions,
}

impl JobSpec {
    /// The plan's content id: the digest of what was asked.
    pub fn plan_id(&self) -> String {
        let v = serde_json::json!({
            "mission": self.mission.id,
            "scene": self.scene.as_ref().map(|(m, _)| m.id.clone()),
            "options": self.options,
        });
        content_id(&canonical_json(&v))
    }
}

/// Settings of the job runner.
#[derive(Clone, Debug)]
pub struct JobSettings {
    /// The `flightd` executable the children run.
    pub exe: PathBuf,
    /// The configuration file the children read (vehicle presets).
    pub config: Option<PathBuf>,
    /// Children at once.
    pub max_jobs: usize,
    /// Jobs queued or running at most.
    pub max_queued: usize,
    /// Wall-clock limit of one job.
    pub time_limit: Duration,
    /// Address-space limit of a child, bytes (0 = none).
    pub max_memory_bytes: u64,
    /// Cores kept free of planning.
    pub reserved_cores: usize,
    /// Worker threads of each child (`flightd plan --threads`).
    pub threads: usize,
    /// Largest report accepted from a child, bytes.
    pub max_report_bytes: usize,
}

/// A job event, for the SSE stream.
#[derive(Clone, Debug, Serialize)]
pub struct JobEvent {
    /// The job as it now stands.
    pub job: JobInfo,
}

/// Why a job was not accepted.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// The queue is full.
    #[error(
        "the planner queue is full ({0} jobs queued or running): wait for a job to end or cancel one"
    )]
    QueueFull(usize),
    /// No such job.
    #[error("no job with id {0}")]
    NotFound(u64),
}

struct Job {
    info: JobInfo,
    started: Option<Instant>,
    cancel: Arc<Notify>,
}

/// A finished job's duration, for `/status`.
#[derive(Clone, Debug, Serialize)]
pub struct LastDuration {
    /// Job id.
    pub job: u64,
    /// `shot` or `scan`.
    pub mission_kind: String,
    /// Mission name.
    pub name: String,
    /// How it ended.
    pub state: JobState,
    /// Wall-clock duration, s.
    pub duration_s: f64,
}

/// The job runner.
pub struct Jobs {
    settings: JobSettings,
    store: Arc<Store>,
    slots: Arc<Semaphore>,
    inner: Mutex<Inner>,
    events: broadcast::Sender<JobEvent>,
}

#[derive(Default)]
struct Inner {
    next_id: u64,
    jobs: BTreeMap<u64, Job>,
    last: Vec<LastDuration>,
}

/// Ended jobs kept for listing.
const KEEP_ENDED: usize = 200;
/// Durations kept for `/status`.
const KEEP_DURATIONS: usize = 20;

impl Jobs {
    /// A runner storing reports in `store`.
    pub fn new(settings: JobSettings, store: Arc<Store>) -> Arc<Jobs> {
        let (events, _) = broadcast::channel(256);
        Arc::new(Jobs {
            slots: Arc::new(Semaphore::new(settings.max_jobs)),
            settings,
            store,
            inner: Mutex::new(Inner {
                next_id: 1,
                ..Default::default()
            }),
            events,
        })
    }

    fn inner(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Subscribes to job events.
    pub fn subscribe(&self) -> broadcast::Receiver<JobEvent> {
        self.events.subscribe()
    }

    /// Children at once.
    pub fn max_jobs(&self) -> usize {
        self.settings.max_jobs
    }

    /// Queues a job; it runs when a slot is free.
    pub fn submit(self: &Arc<Self>, spec: JobSpec) -> Result<JobInfo, JobError> {
        let cancel = Arc::new(Notify::new());
        let info = {
            let mut inner = self.inner();
            let active = inner
                .jobs
                .values()
                .filter(|j| !j.info.state.ended())
                .count();
            if active >= self.settings.max_queued {
                return Err(JobError::QueueFull(active));
            }
            let id = inner.next_id;
            inner.next_id += 1;
            let info = JobInfo {
                id,
                mission_kind: spec
                    .mission
                    .details
                    .get("kind")
                    .and_then(|v| v.as_str())
                    .unwrap_or("shot")
                    .to_string(),
                mission_id: spec.mission.id.clone(),
                mission_name: spec.mission.name.clone(),
                scene_id: spec.scene.as_ref().map(|(m, _)| m.id.clone()),
                plan_id: spec.plan_id(),
                options: spec.options.clone(),
                state: JobState::Queued,
                stage: None,
                fraction: 0.0,
                elapsed_s: 0.0,
                feasible: None,
                error: None,
            };
            inner.jobs.insert(
                id,
                Job {
                    info: info.clone(),
                    started: None,
                    cancel: cancel.clone(),
                },
            );
            prune(&mut inner);
            info
        };
        let _ = self.events.send(JobEvent { job: info.clone() });
        let jobs = self.clone();
        let id = info.id;
        tokio::spawn(async move { jobs.run(id, spec, cancel).await });
        Ok(info)
    }

    /// Cancels a queued or running job (a no-op on an ended one).
    pub fn cancel(&self, id: u64) -> Result<JobInfo, JobError> {
        let inner = self.inner();
        let job = inner.jobs.get(&id).ok_or(JobError::NotFound(id))?;
        if !job.info.state.ended() {
            job.cancel.notify_one();
        }
        Ok(job_info(job))
    }

    /// One job.
    pub fn get(&self, id: u64) -> Result<JobInfo, JobError> {
        self.inner()
            .jobs
            .get(&id)
            .map(job_info)
            .ok_or(JobError::NotFound(id))
    }

    /// Every job kept, newest first.
    pub fn list(&self) -> Vec<JobInfo> {
        self.inner().jobs.values().rev().map(job_info).collect()
    }

    /// Counts of jobs by state.
    pub fn counts(&self) -> BTreeMap<&'static str, usize> {
        let mut c = BTreeMap::new();
        for j in self.inner().jobs.values() {
            let k = match j.info.state {
                JobState::Queued => "queued",
                JobState::Running => "running",
                JobState::Done => "done",
                JobState::Failed => "failed",
                JobState::Cancelled => "cancelled",
                JobState::TimedOut => "timed_out",
            };
            *c.entry(k).or_insert(0) += 1;
        }
        c
    }

    /// The durations of the last jobs that ended, newest first.
    pub fn last_durations(&self) -> Vec<LastDuration> {
        self.inner().last.iter().rev().cloned().collect()
    }

    fn update(&self, id: u64, f: impl FnOnce(&mut Job)) {
        let info = {
            let mut inner = self.inner();
            let Some(job) = inner.jobs.get_mut(&id) else {
                return;
            };
            f(job);
            let info = job_info(job);
            if info.state.ended() {
                inner.last.push(LastDuration {
                    job: id,
                    mission_kind: info.mission_kind.clone(),
                    name: info.mission_name.clone(),
                    state: info.state,
                    duration_s: info.elapsed_s,
                });
                let n = inner.last.len();
                if n > KEEP_DURATIONS {
                    inner.last.drain(..n - KEEP_DURATIONS);
                }
            }
            info
        };
        let _ = self.events.send(JobEvent { job: info });
    }

    async fn run(self: Arc<Self>, id: u64, spec: JobSpec, cancel: Arc<Notify>) {
        let permit = tokio::select! {
            p = self.slots.clone().acquire_owned() => p.expect("the semaphore is never closed"),
            () = cancel.notified() => {
                self.end(id, JobState::Cancelled, Some("cancelled while queued".into()), None);
                return;
            }
        };
        self.update(id, |j| {
            j.info.state = JobState::Running;
            j.started = Some(Instant::now());
        });
        let outcome = self.plan_in_child(id, &spec, &cancel).await;
        drop(permit);
        match outcome {
            Ok(ChildEnd::Report {
                bytes,
                feasible,
                path,
            }) => match self.store_report(&spec, &bytes, feasible, path.as_deref()) {
                Ok(()) => self.end(id, JobState::Done, None, Some(feasible)),
                Err(e) => self.end(id, JobState::Failed, Some(e.to_string()), None),
            },
            Ok(ChildEnd::Refused(msg)) => self.end(id, JobState::Failed, Some(msg), None),
            Ok(ChildEnd::Cancelled) => self.end(
                id,
                JobState::Cancelled,
                Some("cancelled while planning".into()),
                None,
            ),
            Ok(ChildEnd::TimedOut) => self.end(
                id,
                JobState::TimedOut,
                Some(format!(
                    "planning ran past the time limit of {} s (planner.time_limit_s) and was ended",
                    self.settings.time_limit.as_secs_f64()
                )),
                None,
            ),
            Err(e) => self.end(id, JobState::Failed, Some(e), None),
        }
    }

    fn end(&self, id: u64, state: JobState, error: Option<String>, feasible: Option<bool>) {
        self.update(id, |j| {
            j.info.state = state;
            j.info.error = error;
            j.info.feasible = feasible;
            if state == JobState::Done {
                j.info.fraction = 1.0;
            }
            j.info.elapsed_s = j.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        });
    }

    fn store_report(
        &self,
        spec: &JobSpec,
        bytes: &[u8],
        feasible: bool,
        path: Option<&[u8]>,
    ) -> Result<(), crate::store::StoreError> {
        let mut details = BTreeMap::new();
        details.insert("mission_id".into(), spec.mission.id.clone().into());
        details.insert(
            "scene_id".into(),
            spec.scene
                .as_ref()
                .map_or(serde_json::Value::Null, |(m, _)| m.id.clone().into()),
        );
        details.insert(
            "options".into(),
            serde_json::to_value(&spec.options).expect("options serialise"),
        );
        details.insert("feasible".into(), feasible.into());
        // Where the camera would look past the gimbal's range (flyable, the gimbal held at
        // its stop): the start request must accept it.
        // A report that does not parse (a bug: it is the planner's own JSON) must not make
        // the plan look free of a warning: its reason is stored instead, which the start
        // request refuses as unreadable.
        let framing = match serde_json::from_slice::<serde_json::Value>(bytes) {
            Ok(report) => serde_json::to_value(crate::flight::FramingWarning::of_report(&report))
                .expect("a framing warning serialises"),
            Err(e) => format!("the plan report does not parse: {e}").into(),
        };
        details.insert("framing".into(), framing);
        if let Some(k) = spec.mission.details.get("kind") {
            details.insert("kind".into(), k.clone());
        }
        details.insert("has_path".into(), path.is_some().into());
        let id = spec.plan_id();
        // The path first: a plan report in the store always finds its path (a kill in
        // between leaves a path without a report, which a re-plan replaces).
        match path {
            Some(p) => {
                let meta = Meta {
                    id: id.clone(),
                    kind: Kind::Path,
                    name: spec.mission.name.clone(),
                    format: "flight-path".into(),
                    bytes: 0,
                    created_unix_ms: 0,
                    details: BTreeMap::from([("plan_id".to_string(), id.clone().into())]),
                };
                self.store.replace(meta, p)?;
            }
            None => {
                if self.store.get(Kind::Path, &id).is_some() {
                    self.store.delete(Kind::Path, &id)?;
                }
            }
        }
        let meta = Meta {
            id,
            kind: Kind::Plan,
            name: spec.mission.name.clone(),
            format: "plan-report".into(),
            bytes: 0,
            created_unix_ms: 0,
            details,
        };
        self.store.replace(meta, bytes).map(|_| ())
    }

    async fn plan_in_child(
        &self,
        id: u64,
        spec: &JobSpec,
        cancel: &Notify,
    ) -> Result<ChildEnd, String> {
        let mut cmd = tokio::process::Command::new(&self.settings.exe);
        let path_file =
            std::env::temp_dir().join(format!("flightd-job-{}-{id}.path.json", std::process::id()));
        let _ = std::fs::remove_file(&path_file);
        cmd.arg("plan")
            .arg(&spec.mission_path)
            .args(["--json", "--progress-json", "--path-out"])
            .arg(&path_file);
        if let Some((_, path)) = &spec.scene {
            cmd.arg("--scene").arg(path);
        }
        if let Some(c) = &self.settings.config {
            cmd.arg("--config").arg(c);
        }
        cmd.args(spec.options.args())
            .args(["--threads".into(), self.settings.threads.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .kill_on_drop(true);
        confine(
            &mut cmd,
            self.settings.reserved_cores,
            self.settings.max_memory_bytes,
        );
        let mut child = cmd.spawn().map_err(|e| {
            format!(
                "cannot start the planner {}: {e}",
                self.settings.exe.display()
            )
        })?;
        let mut stdout = child.stdout.take().expect("piped");
        let stderr = child.stderr.take().expect("piped");
        let max = self.settings.max_report_bytes;
        let read_report = async move {
            let mut buf = Vec::new();
            let mut limited = (&mut stdout).take(max as u64 + 1);
            limited.read_to_end(&mut buf).await.map(|_| buf)
        };
        let read_progress = async {
            let mut lines = BufReader::new(stderr).lines();
            let mut other = Vec::new();
            while let Ok(Some(line)) = lines.next_line().await {
                match serde_json::from_str::<ProgressLine>(&line) {
                    Ok(p) => self.update(id, |j| {
                        j.info.stage = Some(p.stage.chars().take(64).collect());
                        j.info.fraction = p.fraction.clamp(0.0, 1.0);
                        j.info.elapsed_s = j.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
                    }),
                    Err(_) => {
                        if other.len() < 20 {
                            other.push(line.chars().take(2000).collect::<String>());
                        }
                    }
                }
            }
            other
        };
        let work = async {
            let (report, other, status) = tokio::join!(read_report, read_progress, child.wait());
            (report, other, status)
        };
        let (report, other, status) = tokio::select! {
            r = work => r,
            () = cancel.notified() => {
                let _ = std::fs::remove_file(&path_file);
                return Ok(ChildEnd::Cancelled);
            }
            () = tokio::time::sleep(self.settings.time_limit) => {
                let _ = std::fs::remove_file(&path_file);
                return Ok(ChildEnd::TimedOut);
            }
        };
        // Dropping `child` on the early returns above kills it (kill_on_drop).
        let status = status.map_err(|e| format!("planner wait failed: {e}"))?;
        let report = report.map_err(|e| format!("reading the planner's report failed: {e}"))?;
        let message = other.join("\n");
        match status.code() {
            Some(0 | 3) if report.len() > max => Err(format!(
                "the plan report is larger than {max} bytes; plan without samples or with a larger dt_s"
            )),
            Some(code @ (0 | 3)) => Ok(ChildEnd::Report {
                bytes: report,
                feasible: code == 0,
                path: read_path_file(&path_file)?,
            }),
            Some(2) => Ok(ChildEnd::Refused(
                message
                    .strip_prefix("flightd plan: ")
                    .unwrap_or(&message)
                    .to_string(),
            )),
            _ => Err(format!(
                "the planner ended abnormally ({status}){}",
                if message.is_empty() {
                    String::new()
                } else {
                    format!(": {message}")
                }
            )),
        }
    }
}

/// Largest flight path a plan may have, bytes (a 30-minute shot is about 11 MB).
const MAX_PATH_BYTES: u64 = 64 << 20;

/// The flight path the child wrote (none for a scan without a flyable trajectory); the file
/// is removed.
fn read_path_file(file: &std::path::Path) -> Result<Option<Vec<u8>>, String> {
    let meta = match std::fs::metadata(file) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("the planner's flight path {}: {e}", file.display())),
    };
    let result = if meta.len() > MAX_PATH_BYTES {
        Err(format!(
            "the flight path is larger than {MAX_PATH_BYTES} bytes; the plan is too long to fly"
        ))
    } else {
        std::fs::read(file)
            .map(Some)
            .map_err(|e| format!("the planner's flight path {}: {e}", file.display()))
    };
    let _ = std::fs::remove_file(file);
    result
}

enum ChildEnd {
    Report {
        bytes: Vec<u8>,
        feasible: bool,
        path: Option<Vec<u8>>,
    },
    Refused(String),
    Cancelled,
    TimedOut,
}

#[derive(Deserialize)]
struct ProgressLine {
    stage: String,
    fraction: f64,
}

fn job_info(job: &Job) -> JobInfo {
    let mut info = job.info.clone();
    if !info.state.ended() {
        info.elapsed_s = job.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
    }
    info
}

fn prune(inner: &mut Inner) {
    let ended: Vec<u64> = inner
        .jobs
        .iter()
        .filter(|(_, j)| j.info.state.ended())
        .map(|(id, _)| *id)
        .collect();
    if ended.len() > KEEP_ENDED {
        for id in &ended[..ended.len() - KEEP_ENDED] {
            inner.jobs.remove(id);
        }
    }
}

/// Pins the child to the cores not reserved for the flight path, lowers its priority,
/// bounds its address space, and has it killed when the daemon dies.
///
/// `kill_on_drop` ends a child when the daemon drops it, but a daemon killed by SIGKILL
/// (systemd's final stop, the OOM killer, a crash) drops nothing: its planners would run on
/// as orphans, on the planning cores, for as long as their missions take. The kernel's
/// parent-death signal (PR_SET_PDEATHSIG) kills them instead. It fires when the *thread*
/// that forked ends: the fork happens in `cmd.spawn()` on a tokio worker thread, which
/// lives as long as the runtime (never spawn from a `spawn_blocking` thread, which ends
/// after 10 s idle).
fn confine(cmd: &mut tokio::process::Command, reserved_cores: usize, max_memory_bytes: u64) {
    // The affinity mask and our pid are computed here, before the fork: only system calls
    // run in the child between fork and exec.
    let mask = planner_cpus(reserved_cores);
    let daemon = std::process::id() as libc::pid_t;
    // SAFETY: the closure calls only async-signal-safe system calls (prctl, getppid,
    // _exit, sched_setaffinity, setpriority, setrlimit) on values computed before the
    // fork; it allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGKILL as libc::c_ulong,
                0,
                0,
                0,
            );
            if libc::getppid() != daemon {
                // The daemon died before the signal was armed.
                libc::_exit(1);
            }
            if let Some(set) = &mask {
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set);
            }
            libc::setpriority(libc::PRIO_PROCESS, 0, 10);
            if max_memory_bytes > 0 {
                let lim = libc::rlimit {
                    rlim_cur: max_memory_bytes,
                    rlim_max: max_memory_bytes,
                };
                libc::setrlimit(libc::RLIMIT_AS, &lim);
            }
            Ok(())
        });
    }
}

/// The CPUs of this process less its `reserved` lowest ones, or `None` when that would
/// leave none (a single-core machine plans on the one core, at low priority).
fn planner_cpus(reserved: usize) -> Option<libc::cpu_set_t> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity fills it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return None;
        }
        let cpus: Vec<usize> = (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect();
        if cpus.len() <= reserved {
            return None;
        }
        let mut out: libc::cpu_set_t = std::mem::zeroed();
        for &c in &cpus[reserved..] {
            libc::CPU_SET(c, &mut out);
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_validated_by_field() {
        assert!(PlanOptions::default().validate().is_ok());
        let bad = PlanOptions {
            retime: Some("fast".into()),
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().starts_with("retime:"));
        let bad = PlanOptions {
            dt_s: Some(0.0),
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().starts_with("dt_s:"));
        let e = serde_json::from_str::<PlanOptions>(r#"{"sample": true}"#).unwrap_err();
        assert!(e.to_string().contains("sample"), "{e}");
    }

    #[test]
    fn options_become_the_cli_flags() {
        let o = PlanOptions {
            retime: Some("stretch".into()),
            retime_samples: Some(200),
            dt_s: Some(0.05),
            samples: true,
            compare: false,
        };
        assert_eq!(
            o.args(),
            [
                "--retime",
                "stretch",
                "--retime-samples",
                "200",
                "--dt",
                "0.05",
                "--samples"
            ]
        );
    }

    #[test]
    fn planner_cpus_leave_the_reserved_ones_out() {
        let all = planner_cpus(0).expect("this process has CPUs");
        let n = (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| unsafe { libc::CPU_ISSET(c, &all) })
            .count();
        match planner_cpus(1) {
            Some(set) => {
                let m = (0..libc::CPU_SETSIZE as usize)
                    .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
                    .count();
                assert_eq!(m, n - 1);
            }
            None => assert_eq!(n, 1),
        }
        assert!(planner_cpus(n).is_none());
    }
}
