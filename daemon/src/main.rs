//! `flightd`: the drone companion-computer daemon and its tools.
//!
//! The binary is argument parsing and wiring; the logic lives in `planner-core` and `hal`.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[cfg(test)]
mod alloc_count;
mod api;
mod config;
mod daemon;
mod demo;
mod demo_fly;
mod exports;
mod flight;
mod follower;
mod follower_thread;
mod jobs;
mod link_cmd;
mod link_monitor;
mod link_port;
mod logging;
mod plan;
mod safety_datagram;
mod safety_listener;
mod service;
mod sim_cmd;
mod stop_bound;
mod stop_cmd;
mod stop_line;
mod store;
mod web;
mod wire_tap;

#[derive(Parser)]
#[command(
    name = "flightd",
    version,
    about = "Camera-drone companion daemon: plans, flies and stops camera missions"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan a mission file and report whether the vehicle can fly it.
    Plan(plan::PlanArgs),
    /// Own the autopilot connection (MAVLink), forward setpoints, enforce the link's safety rules.
    Link(link_cmd::LinkArgs),
    /// Run the simulated ArduPilot-Copter autopilot (MAVLink over UDP, like SITL).
    Sim(sim_cmd::SimArgs),
    /// Run the daemon: the operator API, the mission store and the planning jobs.
    Daemon(daemon::DaemonArgs),
    /// Run the sim, the link and the daemon on localhost with the example missions.
    Demo(demo::DemoArgs),
    /// Send a signed FULL_STOP to a vehicle's safety listener and wait for its acknowledgement.
    Stop(stop_cmd::SendArgs),
    /// Send a signed RESUME (releases a latched full stop) and wait for its acknowledgement.
    Resume(stop_cmd::SendArgs),
    /// Send a signed PING (liveness; feeds the dead-man) and wait for its acknowledgement.
    Ping(stop_cmd::SendArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Plan(args) => plan::run(args),
        Command::Link(args) => link_cmd::run_link(args),
        Command::Sim(args) => sim_cmd::run_sim(args),
        Command::Daemon(args) => daemon::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Stop(args) => stop_cmd::run(safety_datagram::Command::FullStop, args),
        Command::Resume(args) => stop_cmd::run(safety_datagram::Command::Resume, args),
        Command::Ping(args) => stop_cmd::run(safety_datagram::Command::Ping, args),
    }
}
