//! The link's iceoryx2 services seen from the daemon's side (the setpoint and link-command
//! publishers, the vehicle-state subscriber), for hal's tests and benchmark (`mod support;`
//! or `#[path]`).

use hal::link::bus;
use hal::msg::{LinkCommand, Setpoint, VehicleStateMsg};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::ipc::Service;

/// The daemon's three ports on a link instance.
pub struct DaemonPorts {
    /// Setpoints to the link.
    pub setpoints: Publisher<Service, Setpoint, ()>,
    /// Engage, release, brake-now.
    pub commands: Publisher<Service, LinkCommand, ()>,
    /// The link's vehicle state.
    pub states: Subscriber<Service, VehicleStateMsg, ()>,
    // Dropped after the ports (fields drop in declaration order).
    _node: iceoryx2::node::Node<Service>,
}

impl DaemonPorts {
    /// Opens the ports of link `instance`.
    pub fn open(instance: &str) -> DaemonPorts {
        let node = bus::node().unwrap();
        DaemonPorts {
            setpoints: bus::setpoint_service(&node, instance)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
            commands: bus::link_command_service(&node, instance)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
            states: bus::vehicle_state_service(&node, instance)
                .unwrap()
                .subscriber_builder()
                .create()
                .unwrap(),
            _node: node,
        }
    }
}
