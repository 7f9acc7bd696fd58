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

/// A node for this process. Dead nodes of crashed processes are cleaned up first.
pub fn node() -> Result<Node<ipc::Service>, BusError> {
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
