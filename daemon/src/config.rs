//! The daemon's configuration file (`config/flightd.toml`).
//!
//! Every table and field is documented in the shipped `config/flightd.toml` and in
//! `docs/config.md`. Unknown fields are refused with their name; every value is checked
//! at start ([`Config::load`]) so a bad file fails before anything runs. Relative paths are
//! relative to the directory of the configuration file.

use planner_core::mission::VehiclePresets;
use planner_core::vehicle::Vehicle;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// The parsed configuration file.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Where missions, scenes and plans are kept.
    #[serde(default)]
    pub store: StoreConfig,
    /// The operator HTTP API.
    #[serde(default)]
    pub api: ApiConfig,
    /// Planning jobs.
    #[serde(default)]
    pub planner: PlannerConfig,
    /// The link process the daemon talks to.
    #[serde(default)]
    pub link: LinkConfig,
    /// The vehicle this daemon flies.
    #[serde(default)]
    pub vehicle: VehicleConfig,
    /// The follower thread.
    #[serde(default)]
    pub follower: FollowerConfig,
    /// Flights: take-off, transits, preflight limits, the end of a flight and the failsafes.
    #[serde(default)]
    pub flight: FlightConfig,
    /// The full-stop safety channel (signed UDP datagrams, `docs/safety-channel.md`).
    #[serde(default)]
    pub safety: SafetyConfig,
    /// Vehicle presets by name, added to (or replacing) the built-in ones. Fields are the
    /// [`Vehicle`] fields, SI units (angles in radians).
    #[serde(default)]
    pub vehicles: BTreeMap<String, Vehicle>,
}

/// `[store]`: the on-disk mission, scene and plan store.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StoreConfig {
    /// Directory of the store (created when absent). Default `/var/lib/flightd/store`.
    pub dir: PathBuf,
    /// Largest total size of everything stored, bytes. Default 2 GiB.
    pub max_bytes: u64,
    /// Largest number of missions. Default 10 000.
    pub max_missions: usize,
    /// Largest number of scenes. Default 200.
    pub max_scenes: usize,
    /// Largest number of plans. Default 10 000.
    pub max_plans: usize,
}

impl Default for StoreConfig {
    fn default() -> Self {
        StoreConfig {
            dir: PathBuf::from("/var/lib/flightd/store"),
            max_bytes: 2 << 30,
            max_missions: 10_000,
            max_scenes: 200,
            max_plans: 10_000,
        }
    }
}

/// `[api]`: the operator HTTP API.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ApiConfig {
    /// Address and port to listen on. Port 0 picks a free port (printed at start).
    /// Default `127.0.0.1:8080`; bind the companion computer's Wi-Fi address to serve
    /// operators, never `0.0.0.0` on a vehicle with several interfaces.
    pub bind: SocketAddr,
    /// File holding the bearer token (created with mode 0600 when absent; refused when
    /// readable by group or others). Default `/var/lib/flightd/token`.
    pub token_file: PathBuf,
    /// Largest mission upload, bytes. Default 1 MiB.
    pub max_mission_bytes: usize,
    /// Largest scene upload, bytes. Default 64 MiB.
    pub max_scene_bytes: usize,
    /// Largest number of requests handled at once; more wait. Default 256.
    pub max_concurrent_requests: usize,
}

impl Default for ApiConfig {
    fn default() -> Self {
        ApiConfig {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            token_file: PathBuf::from("/var/lib/flightd/token"),
            max_mission_bytes: 1 << 20,
            max_scene_bytes: 64 << 20,
            max_concurrent_requests: 256,
        }
    }
}

/// `[planner]`: planning jobs, each a `flightd plan` child process.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Jobs planned at once; 0 = one per core less `reserved_cores` (at least 1). Default 0.
    pub max_jobs: usize,
    /// Cores kept free of planning for the flight path (the follower, the link): planner
    /// processes are pinned to the other cores when the machine has more than this.
    /// Default 1.
    pub reserved_cores: usize,
    /// Jobs waiting for a free slot at most; more are refused (503). Default 32.
    pub max_queued_jobs: usize,
    /// Wall-clock limit of one job, s: a job still running then is ended and reported
    /// `timed-out`. Default 120 s.
    pub time_limit_s: f64,
    /// Address-space limit of a planner process, MiB (0 = none). Default 4096 MiB.
    pub max_memory_mib: u64,
    /// Worker threads of each planner process (`flightd plan --threads`), at most 256;
    /// 0 = one per core less `reserved_cores` (at least 1), so the flight path keeps its
    /// core. Default 0.
    pub threads: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            max_jobs: 0,
            reserved_cores: 1,
            max_queued_jobs: 32,
            time_limit_s: 120.0,
            max_memory_mib: 4096,
            threads: 0,
        }
    }
}

impl PlannerConfig {
    /// Jobs planned at once on a machine with `cores` cores.
    pub fn jobs(&self, cores: usize) -> usize {
        if self.max_jobs > 0 {
            self.max_jobs
        } else {
            cores.saturating_sub(self.reserved_cores).max(1)
        }
    }

    /// Worker threads of each planner process on a machine with `cores` cores.
    pub fn planner_threads(&self, cores: usize) -> usize {
        if self.threads > 0 {
            self.threads
        } else {
            cores.saturating_sub(self.reserved_cores).max(1)
        }
    }
}

/// `[link]`: the `flightd link` process.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// iceoryx2 instance name: the link's services are `<instance>/vehicle-state`, …
    /// Default `flightd`.
    pub instance: String,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            instance: "flightd".into(),
        }
    }
}

/// `[vehicle]`: the vehicle this daemon flies.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Name of its preset (built in, or from `[vehicles.NAME]`). Default `iris-plus`.
    pub preset: String,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        VehicleConfig {
            preset: VehiclePresets::DEFAULT.into(),
        }
    }
}

/// `[follower]`: the thread that streams setpoints while a plan is flown.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowerConfig {
    /// Setpoint rate, Hz (10 to 200). Default 50.
    pub rate_hz: f64,
    /// SCHED_FIFO priority asked for (1 to 99; 0: run at normal priority). Refused without
    /// CAP_SYS_NICE or an RLIMIT_RTPRIO; the daemon then logs it and runs at normal
    /// priority. Default 50.
    pub rt_priority: i32,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        FollowerConfig {
            rate_hz: 50.0,
            rt_priority: 50,
        }
    }
}

/// How a flight ends once its plan is flown.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FlightEnd {
    /// Hover at the plan's last pose (the link holds position in GUIDED).
    Hover,
    /// Return to launch (ArduCopter RTL).
    Rtl,
    /// Land where it is (ArduCopter LAND).
    Land,
}

/// What a failsafe does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FailsafeAction {
    /// Carry on (the autopilot's own failsafes still act).
    Continue,
    /// Stop along the path and hover there.
    Stop,
    /// Stop along the path, then return to launch.
    Rtl,
    /// Stop along the path, then land.
    Land,
}

/// `[flight]`: flying a plan.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlightConfig {
    /// Take-off height above home, m (the transit starts there). Default 5 m.
    pub takeoff_height_m: f64,
    /// Lowest cruise height of a transit above home, m. Default 20 m.
    pub transit_height_m: f64,
    /// Peak horizontal speed of a transit, m/s. Default 5.
    pub transit_speed_mps: f64,
    /// Peak vertical speed of a transit, m/s. Default 1.5.
    pub transit_vertical_speed_mps: f64,
    /// Peak acceleration of a transit, m/s². Default 1.5.
    pub transit_acceleration_mps2: f64,
    /// Farthest the plan's first pose may be from the vehicle (horizontally), m; farther
    /// is refused at preflight. Default 300 m.
    pub max_first_pose_distance_m: f64,
    /// Battery that must be left at the end of the flight, % of full. Default 25 %.
    pub battery_reserve_pct: f64,
    /// Battery used per minute of flight, % (a conservative figure for the vehicle). The
    /// preflight asks for reserve + duration × this. Default 4 %/min.
    pub battery_use_pct_per_min: f64,
    /// What ends a flight whose plan was flown. Default `hover`.
    pub end: FlightEnd,
    /// What the link reporting the autopilot lost (no heartbeat for 2 s) does to a flight.
    /// Default `stop`.
    pub on_link_loss: FailsafeAction,
    /// What a battery below `battery_reserve_pct` during a flight does. Default `rtl`.
    pub on_low_battery: FailsafeAction,
}

impl Default for FlightConfig {
    fn default() -> Self {
        FlightConfig {
            takeoff_height_m: 5.0,
            transit_height_m: 20.0,
            transit_speed_mps: 5.0,
            transit_vertical_speed_mps: 1.5,
            transit_acceleration_mps2: 1.5,
            max_first_pose_distance_m: 300.0,
            battery_reserve_pct: 25.0,
            battery_use_pct_per_min: 4.0,
            end: FlightEnd::Hover,
            on_link_loss: FailsafeAction::Stop,
            on_low_battery: FailsafeAction::Rtl,
        }
    }
}

/// `[safety]`: the full-stop safety channel, a UDP listener on its own thread
/// (`docs/safety-channel.md`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// UDP address of the listener. Default `0.0.0.0:14600`: the stop must arrive over
    /// whichever interface reaches the operator, and a datagram that is not signed with the
    /// key is never answered. Port 0 picks a free port (printed at start).
    pub bind: SocketAddr,
    /// The pre-shared key (64 hex digits): created (mode 0600, 32 random bytes) when absent;
    /// refused when readable by group or others. Unset (the default): no safety listener
    /// (logged as a warning at start).
    pub key_file: Option<PathBuf>,
    /// The replay high-water mark (JSON, written durably on every accepted datagram).
    /// Default `/var/lib/flightd/safety.state`.
    pub state_file: PathBuf,
    /// Dead-man: a full stop when no PING arrived for this many seconds during a flight;
    /// 0 = off (the default), else 1 to 60 s.
    pub dead_man_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            bind: SocketAddr::from(([0, 0, 0, 0], 14600)),
            key_file: None,
            state_file: PathBuf::from("/var/lib/flightd/safety.state"),
            dead_man_s: 0.0,
        }
    }
}

/// A configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The TOML is malformed or has unknown fields.
    #[error("config {path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// A vehicle preset is out of range.
    #[error("config {path}: vehicles.{name}: {source}")]
    Vehicle {
        path: PathBuf,
        name: String,
        source: planner_core::vehicle::VehicleError,
    },
    /// A field is out of range.
    #[error("config {path}: {field}: {reason}")]
    Field {
        path: PathBuf,
        field: &'static str,
        reason: String,
    },
}

impl Config {
    /// Reads and validates a configuration file; relative paths in it are made relative to
    /// the file's directory.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.into(),
            source,
        })?;
        let mut config = Self::parse(&text, path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        for p in [
            &mut config.store.dir,
            &mut config.api.token_file,
            &mut config.safety.state_file,
        ]
        .into_iter()
        .chain(config.safety.key_file.as_mut())
        {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        Ok(config)
    }

    /// Parses and validates configuration text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
        for (name, v) in &config.vehicles {
            v.validate().map_err(|source| ConfigError::Vehicle {
                path: path.into(),
                name: name.clone(),
                source,
            })?;
        }
        config
            .check()
            .map_err(|(field, reason)| ConfigError::Field {
                path: path.into(),
                field,
                reason,
            })?;
        Ok(config)
    }

    /// The range checks of every field, as `(field, reason)`.
    fn check(&self) -> Result<(), (&'static str, String)> {
        fn at_least<T: PartialOrd + std::fmt::Display>(
            field: &'static str,
            v: T,
            min: T,
        ) -> Result<(), (&'static str, String)> {
            if v >= min {
                Ok(())
            } else {
                Err((field, format!("must be at least {min}, got {v}")))
            }
        }
        at_least("store.max_bytes", self.store.max_bytes, 1 << 20)?;
        at_least("store.max_missions", self.store.max_missions, 1)?;
        at_least("store.max_scenes", self.store.max_scenes, 1)?;
        at_least("store.max_plans", self.store.max_plans, 1)?;
        at_least("api.max_mission_bytes", self.api.max_mission_bytes, 1024)?;
        at_least("api.max_scene_bytes", self.api.max_scene_bytes, 1024)?;
        at_least(
            "api.max_concurrent_requests",
            self.api.max_concurrent_requests,
            1,
        )?;
        at_least("planner.max_queued_jobs", self.planner.max_queued_jobs, 1)?;
        if self.planner.threads > planner_core::scan::settings::MAX_THREADS {
            return Err((
                "planner.threads",
                format!(
                    "must be a number of threads in [0, {}] (0 = cores less reserved_cores), got {}",
                    planner_core::scan::settings::MAX_THREADS,
                    self.planner.threads
                ),
            ));
        }
        let t = self.planner.time_limit_s;
        if !(t.is_finite() && (1.0..=3600.0).contains(&t)) {
            return Err((
                "planner.time_limit_s",
                format!("must be a number of seconds in [1, 3600], got {t}"),
            ));
        }
        let f = &self.follower;
        if !(f.rate_hz.is_finite() && (10.0..=200.0).contains(&f.rate_hz)) {
            return Err((
                "follower.rate_hz",
                format!("must be a rate in [10, 200] Hz, got {}", f.rate_hz),
            ));
        }
        if !(0..=99).contains(&f.rt_priority) {
            return Err((
                "follower.rt_priority",
                format!(
                    "must be 0 (none) or a SCHED_FIFO priority 1 to 99, got {}",
                    f.rt_priority
                ),
            ));
        }
        let fl = &self.flight;
        for (field, v, lo, hi) in [
            ("flight.takeoff_height_m", fl.takeoff_height_m, 1.0, 100.0),
            ("flight.transit_height_m", fl.transit_height_m, 2.0, 120.0),
            ("flight.transit_speed_mps", fl.transit_speed_mps, 0.5, 15.0),
            (
                "flight.transit_vertical_speed_mps",
                fl.transit_vertical_speed_mps,
                0.2,
                5.0,
            ),
            (
                "flight.transit_acceleration_mps2",
                fl.transit_acceleration_mps2,
                0.2,
                5.0,
            ),
            (
                "flight.max_first_pose_distance_m",
                fl.max_first_pose_distance_m,
                1.0,
                5000.0,
            ),
            (
                "flight.battery_reserve_pct",
                fl.battery_reserve_pct,
                0.0,
                90.0,
            ),
            (
                "flight.battery_use_pct_per_min",
                fl.battery_use_pct_per_min,
                0.0,
                50.0,
            ),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err((field, format!("must be in [{lo}, {hi}], got {v}")));
            }
        }
        if self.store.dir.as_os_str().is_empty() {
            return Err(("store.dir", "must name a directory".into()));
        }
        if self.api.token_file.as_os_str().is_empty() {
            return Err(("api.token_file", "must name a file".into()));
        }
        let d = self.safety.dead_man_s;
        if !(d == 0.0 || (d.is_finite() && (1.0..=60.0).contains(&d))) {
            return Err((
                "safety.dead_man_s",
                format!("must be 0 (off) or a number of seconds in [1, 60], got {d}"),
            ));
        }
        if self.safety.state_file.as_os_str().is_empty() {
            return Err(("safety.state_file", "must name a file".into()));
        }
        if let Some(k) = &self.safety.key_file {
            if k.as_os_str().is_empty() {
                return Err((
                    "safety.key_file",
                    "must name a file (leave it out to run without the safety channel)".into(),
                ));
            }
            if *k == self.safety.state_file {
                return Err(("safety.state_file", "must not be the key file".into()));
            }
        }
        if self.link.instance.is_empty()
            || !self
                .link
                .instance
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err((
                "link.instance",
                format!(
                    "must be a non-empty name of letters, digits, '-' and '_', got {:?}",
                    self.link.instance
                ),
            ));
        }
        if self.presets().get(&self.vehicle.preset).is_none() {
            return Err((
                "vehicle.preset",
                format!(
                    "{:?} is neither built in nor defined under [vehicles]; known: {:?}",
                    self.vehicle.preset,
                    self.presets().names().collect::<Vec<_>>()
                ),
            ));
        }
        Ok(())
    }

    /// The built-in presets plus the configured ones.
    pub fn presets(&self) -> VehiclePresets {
        let mut p = VehiclePresets::builtin();
        for (name, v) in &self.vehicles {
            let mut v = v.clone();
            v.name = name.clone();
            p.insert(name.clone(), v);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_config_matches_the_builtin_iris_plus() {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/flightd.toml"
        ));
        let c = Config::load(path).unwrap();
        let shipped = &c.vehicles["iris-plus"];
        let builtin = Vehicle::iris_plus();
        assert_eq!(shipped.mass_kg, builtin.mass_kg);
        assert_eq!(shipped.inertia_kgm2, builtin.inertia_kgm2);
        for (a, b) in [
            (shipped.alpha_rad, builtin.alpha_rad),
            (shipped.beta_rad, builtin.beta_rad),
            (shipped.tilt_max_rad, builtin.tilt_max_rad),
            (shipped.gimbal_pitch_rad[0], builtin.gimbal_pitch_rad[0]),
        ] {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn shipped_config_states_the_defaults() {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/flightd.toml"
        ));
        let text = std::fs::read_to_string(path).unwrap();
        let shipped = Config::parse(&text, path).unwrap();
        let d = Config::default();
        assert_eq!(shipped.store.dir, d.store.dir);
        assert_eq!(shipped.store.max_bytes, d.store.max_bytes);
        assert_eq!(
            [
                shipped.store.max_missions,
                shipped.store.max_scenes,
                shipped.store.max_plans
            ],
            [d.store.max_missions, d.store.max_scenes, d.store.max_plans]
        );
        assert_eq!(shipped.api.bind, d.api.bind);
        assert_eq!(shipped.api.token_file, d.api.token_file);
        assert_eq!(shipped.api.max_mission_bytes, d.api.max_mission_bytes);
        assert_eq!(shipped.api.max_scene_bytes, d.api.max_scene_bytes);
        assert_eq!(
            shipped.api.max_concurrent_requests,
            d.api.max_concurrent_requests
        );
        assert_eq!(shipped.planner.max_jobs, d.planner.max_jobs);
        assert_eq!(shipped.planner.reserved_cores, d.planner.reserved_cores);
        assert_eq!(shipped.planner.max_queued_jobs, d.planner.max_queued_jobs);
        assert_eq!(shipped.planner.time_limit_s, d.planner.time_limit_s);
        assert_eq!(shipped.planner.max_memory_mib, d.planner.max_memory_mib);
        assert_eq!(shipped.planner.threads, d.planner.threads);
        assert_eq!(shipped.follower, d.follower);
        assert_eq!(shipped.flight, d.flight);
        assert_eq!(shipped.safety, d.safety);
        assert_eq!(shipped.link.instance, d.link.instance);
        assert_eq!(shipped.vehicle.preset, d.vehicle.preset);
    }

    #[test]
    fn relative_paths_are_relative_to_the_file_and_ranges_are_checked() {
        let dir = std::env::temp_dir().join(format!("flightd-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.toml");
        std::fs::write(
            &path,
            "[store]\ndir = \"s\"\n[api]\ntoken_file = \"t\"\n[safety]\nkey_file = \"k\"\nstate_file = \"st\"\n",
        )
        .unwrap();
        let c = Config::load(&path).unwrap();
        assert_eq!(c.store.dir, dir.join("s"));
        assert_eq!(c.api.token_file, dir.join("t"));
        assert_eq!(c.safety.key_file, Some(dir.join("k")));
        assert_eq!(c.safety.state_file, dir.join("st"));
        assert_eq!(
            Config::default().safety.key_file,
            None,
            "off unless configured"
        );
        for (text, field) in [
            ("[planner]\ntime_limit_s = 0.5\n", "planner.time_limit_s"),
            ("[planner]\nthreads = 257\n", "planner.threads"),
            ("[store]\nmax_missions = 0\n", "store.max_missions"),
            ("[follower]\nrate_hz = 5.0\n", "follower.rate_hz"),
            ("[follower]\nrt_priority = 100\n", "follower.rt_priority"),
            (
                "[flight]\ntakeoff_height_m = 0.5\n",
                "flight.takeoff_height_m",
            ),
            (
                "[flight]\nbattery_reserve_pct = 95.0\n",
                "flight.battery_reserve_pct",
            ),
            ("[link]\ninstance = \"a/b\"\n", "link.instance"),
            ("[vehicle]\npreset = \"x500\"\n", "vehicle.preset"),
            ("[api]\nbind = \"nowhere\"\n", "bind"),
            ("[safety]\ndead_man_s = 0.5\n", "safety.dead_man_s"),
            ("[safety]\ndead_man_s = 61.0\n", "safety.dead_man_s"),
            ("[safety]\ndead_man_s = -1.0\n", "safety.dead_man_s"),
            ("[safety]\nkey_file = \"\"\n", "safety.key_file"),
            ("[safety]\nstate_file = \"\"\n", "safety.state_file"),
            (
                "[safety]\nkey_file = \"k\"\nstate_file = \"k\"\n",
                "safety.state_file",
            ),
            ("[safety]\nbind = \"nowhere\"\n", "bind"),
            ("[safety]\nkey = \"k\"\n", "key"),
        ] {
            let e = Config::parse(text, Path::new("x.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{text}: {e}");
        }
        assert_eq!(PlannerConfig::default().jobs(1), 1);
        assert_eq!(PlannerConfig::default().jobs(4), 3);
        // Each planner leaves the reserved core to the flight path, unless told otherwise.
        assert_eq!(PlannerConfig::default().planner_threads(1), 1);
        assert_eq!(PlannerConfig::default().planner_threads(2), 1);
        assert_eq!(PlannerConfig::default().planner_threads(8), 7);
        let set = PlannerConfig {
            threads: 4,
            ..PlannerConfig::default()
        };
        assert_eq!(set.planner_threads(2), 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_preset_names_the_field() {
        let mut text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/flightd.toml"
        ))
        .unwrap();
        text = text.replace("mass_kg = 1.282", "mass_kg = -1.0");
        let e = Config::parse(&text, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("vehicles.iris-plus") && e.contains("mass_kg"),
            "{e}"
        );
    }

    #[test]
    fn unknown_field_is_an_error() {
        let e = Config::parse("[vehicel]\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.toml") && e.contains("vehicel"), "{e}");
    }
}
