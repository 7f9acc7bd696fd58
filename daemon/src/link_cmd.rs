//! `flightd link`: argument parsing for the MAVLink link process (logic in `hal::link`).

use clap::Args;
use hal::link::connection::{Endpoint, Signing, SigningKey};
use hal::link::setpoint_writer::{CameraProtocol, GimbalProtocol, TargetFrame, WriterConfig};
use hal::link::{LinkConfig, run};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Own the autopilot connection, forward setpoints, publish vehicle state, enforce the
/// link's safety rules.
#[derive(Args, Debug)]
pub struct LinkArgs {
    /// Autopilot connection: serial:/dev/ttyAMA0:921600, udpin:0.0.0.0:14550,
    /// udpout:127.0.0.1:14555, tcpout:HOST:5760 or tcpin:HOST:PORT.
    #[arg(long, value_name = "CONN")]
    mavlink: String,
    /// Prefix of the iceoryx2 services (<instance>/setpoint, <instance>/vehicle-state,
    /// <instance>/link-command).
    #[arg(long, default_value = "flightd")]
    instance: String,
    /// Setpoint message: local-ned (SET_POSITION_TARGET_LOCAL_NED about the EKF origin) or
    /// global-int (SET_POSITION_TARGET_GLOBAL_INT, altitude relative to home).
    #[arg(long, default_value = "local-ned")]
    target_frame: TargetFrame,
    /// Gimbal pointing: pitch (MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: the plan's gimbal pitch,
    /// never the vehicle's yaw), roi (MAV_CMD_DO_SET_ROI_LOCATION addressed to gimbal 1;
    /// older ArduPilot ignores the address and takes the vehicle's yaw) or gimbal-v2
    /// (GIMBAL_MANAGER_SET_PITCHYAW). docs/link.md, "Gimbal and yaw".
    #[arg(long, default_value = "pitch")]
    gimbal: GimbalProtocol,
    /// With a udpin connection: the autopilot's address, HOST:PORT (that one only;
    /// required without a signing key) or, signed, HOST (any port: the link follows the
    /// autopilot to a new port after 2 s of silence, as after a router restart, and starts
    /// over with it); datagrams from elsewhere are ignored and counted. Signed without it,
    /// the link pins the first frame signed with the key.
    #[arg(long, value_name = "HOST[:PORT]")]
    udp_peer: Option<hal::link::udp_peer::UdpPeer>,
    /// Camera trigger: digicam (MAV_CMD_DO_DIGICAM_CONTROL) or image-capture
    /// (MAV_CMD_IMAGE_START_CAPTURE).
    #[arg(long, default_value = "digicam")]
    camera: CameraProtocol,
    /// MAVLink 2 signing key: a file holding 64 hex digits (32 bytes). Unsigned when absent.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// Accept unsigned inbound frames although a signing key is set (migration only).
    #[arg(long)]
    accept_unsigned: bool,
    /// Our MAVLink system id.
    #[arg(long, default_value_t = 1)]
    sysid: u8,
    /// Our MAVLink component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    #[arg(long, default_value_t = 191)]
    compid: u8,
    /// The autopilot's system id.
    #[arg(long, default_value_t = 1)]
    target_sysid: u8,
    /// Vehicle-state publication rate, Hz (20..=1000).
    #[arg(long, default_value_t = 25.0)]
    state_rate_hz: f64,
    /// The first setpoint of a session must lie within this distance of the vehicle, m.
    #[arg(long, default_value_t = 2.0)]
    engage_max_distance_m: f64,
    /// Largest velocity feed-forward a setpoint may carry, m/s.
    #[arg(long, default_value_t = 15.0)]
    max_speed_mps: f64,
    /// Largest acceleration feed-forward a setpoint may carry, m/s².
    #[arg(long, default_value_t = 10.0)]
    max_acceleration_mps2: f64,
    /// Lowest setpoint altitude above home, m.
    #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
    min_altitude_m: f64,
    /// Largest yaw-rate feed-forward a setpoint may carry, rad/s (default π, 180°/s).
    #[arg(long, default_value_t = std::f64::consts::PI)]
    max_yaw_rate_radps: f64,
}

/// Runs `flightd link`. The first SIGTERM or SIGINT asks the link to stop: a vehicle it
/// is flying is brought to rest first (hold, BRAKE, LOITER; at most
/// `SafetyConfig::stop_max_s`). A second one while stopping exits at once (status 1).
pub fn run_link(args: LinkArgs) -> ExitCode {
    crate::logging::init("flightd-link");
    let stop = Arc::new(AtomicBool::new(false));
    if let Err(e) = stop_on_signals(&stop) {
        eprintln!("flightd link: cannot install the signal handlers: {e}");
        return ExitCode::FAILURE;
    }
    // systemd (`systemd/flightd-link.service`): READY once the main loop runs, WATCHDOG
    // pings while it keeps running.
    let steps = Arc::new(AtomicU64::new(0));
    crate::service::start_watchdog(
        "link",
        crate::service::advancing("the link's main loop", steps.clone()),
    );
    {
        let steps = steps.clone();
        let _ = std::thread::Builder::new()
            .name("link-ready".into())
            .spawn(move || {
                while steps.load(Ordering::Relaxed) == 0 {
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                crate::service::ready("linked");
            });
    }
    let built = build(&args).map(|mut c| {
        c.loop_count = Some(steps);
        c
    });
    match built.and_then(|c| run(c, stop).map_err(|e| e.to_string())) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("flightd link: {e}");
            ExitCode::FAILURE
        }
    }
}

/// SIGTERM and SIGINT set `stop`; once it is set, another one terminates the process.
fn stop_on_signals(stop: &Arc<AtomicBool>) -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    for sig in [SIGTERM, SIGINT] {
        // Order matters: the conditional shutdown sees the flag before this signal sets it.
        signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(stop))?;
        signal_hook::flag::register(sig, Arc::clone(stop))?;
    }
    Ok(())
}

fn build(args: &LinkArgs) -> Result<LinkConfig, String> {
    let endpoint = Endpoint::parse(&args.mavlink).map_err(|e| e.to_string())?;
    let mut c = LinkConfig::new(endpoint);
    c.instance = args.instance.clone();
    c.sysid = args.sysid;
    c.compid = args.compid;
    c.target_system = args.target_sysid;
    c.state_rate_hz = args.state_rate_hz;
    c.udp_peer = args.udp_peer;
    c.admission = hal::link::admission::AdmissionConfig {
        engage_max_distance_m: args.engage_max_distance_m,
        max_speed_mps: args.max_speed_mps,
        max_acceleration_mps2: args.max_acceleration_mps2,
        min_altitude_m: args.min_altitude_m,
        max_yaw_rate_radps: args.max_yaw_rate_radps,
        ..hal::link::admission::AdmissionConfig::default()
    };
    c.admission
        .validate()
        .map_err(|e| format!("setpoint limits: {e}"))?;
    c.writer = WriterConfig {
        frame: args.target_frame,
        gimbal: args.gimbal,
        camera: args.camera,
        ..WriterConfig::default()
    };
    if let Some(path) = &args.signing_key {
        let key = SigningKey::load(path).map_err(|e| e.to_string())?;
        c.signing = Some(Signing {
            key,
            link_id: 0,
            accept_unsigned: args.accept_unsigned,
        });
    }
    Ok(c)
}
