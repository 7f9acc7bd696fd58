//! The iceoryx2 ports of the link's three services, opened with one set of service
//! settings so every process (link, follower, tests, loggers) agrees on them.

use crate::msg::{
    LinkCommand, Setpoint, VehicleStateMsg, link_command_service_name, setpoint_service_name,
    vehicle_state_service_name,
};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

/// An iceoryx2 failure, with the service it concerns.
#[derive(Debug, thiserror::Error)]
#[error(
    "iceoryx2 {what} for service {service:?} failed: {detail} (stale files of crashed processes are in /dev/shm/iox2_* and /tmp/iceoryx2/)"
)]
pub struct BusError {
    /// What was being done.
    pub what: &'static str,
    /// The service name.
    pub service: String,
    /// The iceoryx2 error.
    pub detail: String,
}

fn err(what: &'static str, service: &str, e: impl std::fmt::Debug) -> BusError {
    BusError {
        what,
        service: service.to_string(),
        detail: format!("{e:?}"),
    }
}

/// A pub-sub service of the link, the same settings everywhere.
pub type Service<T> = PortFactory<ipc::Service, T, ()>;

/// Where iceoryx2's POSIX shared memory lives (Linux).
const SHM_DIR: &str = "/dev/shm";

/// A segment still empty this long was abandoned, s: creating one takes microseconds
/// between `shm_open` and `ftruncate`.
const ABANDONED_AFTER_S: f64 = 1.0;

/// Removes the empty segments (0 bytes, older than [`ABANDONED_AFTER_S`], named with
/// iceoryx2's `prefix`, `iox2_` by default) of processes killed between creating and
/// sizing them, and returns how many. iceoryx2 0.10 waits for such a segment forever
/// (`posix_shared_memory::Builder::open_impl` retries `MappingSizeIsZero` with no
/// timeout; iceoryx2 itself never leaves a live segment empty: `create` truncates it
/// right after `shm_open`), so the dead-node cleanup in [`node`], and with it the start
/// of the link or the daemon, would hang after one SIGKILL at the wrong moment. The same
/// wait can hit a running process opening a connection segment; the link's systemd
/// watchdog restarts a loop that hangs there, and this sweep then clears it.
pub fn remove_abandoned_segments(dir: &std::path::Path, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if !name.starts_with(prefix) {
            continue;
        }
        let Ok(meta) = e.metadata() else { continue };
        let old = meta
            .modified()
            .ok()
            .and_then(|m| m.elapsed().ok())
            .is_some_and(|age| age.as_secs_f64() > ABANDONED_AFTER_S);
        if meta.len() == 0 && old && std::fs::remove_file(e.path()).is_ok() {
            tracing::warn!(segment = %name, "removed an abandoned empty iceoryx2 segment");
            removed += 1;
        }
    }
    removed
}

/// A node for this process. Dead nodes of crashed processes are cleaned up first
/// (abandoned empty segments before them, see [`remove_abandoned_segments`]).
pub fn node() -> Result<Node<ipc::Service>, BusError> {
    let prefix = Config::global_config().global.prefix.as_str().to_string();
    remove_abandoned_segments(std::path::Path::new(SHM_DIR), &prefix);
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| err("node creation", "-", e))
}

fn open<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    history: usize,
    max_publishers: usize,
) -> Result<Service<T>, BusError> {
    let service_name: ServiceName = name.try_into().map_err(|e| err("service name", name, e))?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .max_publishers(max_publishers)
        .max_subscribers(16)
        .subscriber_max_buffer_size(64)
        .history_size(history)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| err("open_or_create", name, e))
}

/// `<instance>/setpoint`: **one** publisher (the follower). A second publisher cannot be
/// created, so two followers can never interleave setpoints.
pub fn setpoint_service(
    node: &Node<ipc::Service>,
    instance: &str,
) -> Result<Service<Setpoint>, BusError> {
    open(node, &setpoint_service_name(instance), 0, 1)
}

/// `<instance>/vehicle-state` (history 1: a new subscriber gets the latest state; one
/// publisher, the link).
pub fn vehicle_state_service(
    node: &Node<ipc::Service>,
    instance: &str,
) -> Result<Service<VehicleStateMsg>, BusError> {
    open(node, &vehicle_state_service_name(instance), 1, 1)
}

/// `<instance>/link-command`.
pub fn link_command_service(
    node: &Node<ipc::Service>,
    instance: &str,
) -> Result<Service<LinkCommand>, BusError> {
    open(node, &link_command_service_name(instance), 0, 8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, SystemTime};

    #[test]
    fn only_old_empty_dynamic_segments_are_removed() {
        let dir = std::env::temp_dir().join(format!("flightd-shm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = |name: &str, bytes: &[u8], age_s: u64| {
            let p = dir.join(name);
            std::fs::write(&p, bytes).unwrap();
            let f = std::fs::File::options().write(true).open(&p).unwrap();
            f.set_modified(SystemTime::now() - Duration::from_secs(age_s))
                .unwrap();
            p
        };
        let abandoned = file("iox2_abc_123.dynamic", b"", 5);
        let creating = file("iox2_abc_456.dynamic", b"", 0);
        let sized = file("iox2_abc_789.dynamic", b"data", 5);
        let connection = file("iox2_abc_321.connection", b"", 5);
        let sized_mgmt = file("iox2_abc_node.0_10_0.global_mgmt", b"0123", 5);
        let foreign = file("other_abc.dynamic", b"", 5);
        assert_eq!(remove_abandoned_segments(&dir, "iox2_"), 2);
        assert!(!abandoned.exists() && !connection.exists());
        for kept in [&creating, &sized, &sized_mgmt, &foreign] {
            assert!(kept.exists(), "{} was removed", kept.display());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
