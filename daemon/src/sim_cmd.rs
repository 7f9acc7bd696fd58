//! `flightd sim`: argument parsing for the simulated autopilot (logic in `hal::sim`).

use clap::Args;
use hal::sim::{SimConfig, parse_pair, parse_triple, parse_udpin};
use planner_core::geo::Geodetic;
use planner_core::vehicle::Vehicle;
use std::path::PathBuf;
use std::process::ExitCode;

/// Run the simulated ArduPilot-Copter autopilot: a rigid-body quadrotor that speaks MAVLink
/// over UDP like ArduPilot SITL. Prints `ready udp://IP:PORT` on stdout when listening
/// (port 0 picks a free one); reads fault injection commands on stdin (loss PCT, freeze
/// SECONDS, mode NAME, battery PCT, gps off|on, wind E N U, sethome, status, quit).
#[derive(Args, Debug)]
pub struct SimArgs {
    /// Where to listen: udpin:IP:PORT. Telemetry goes to whoever sent to it last.
    #[arg(long, value_name = "CONN")]
    mavlink: String,
    /// Home, where the vehicle starts on the ground: LAT,LON,ALT (degrees, degrees, m AMSL).
    #[arg(
        long,
        value_name = "LAT,LON,ALT",
        allow_hyphen_values = true,
        default_value = "-35.363261,149.165230,584"
    )]
    home: String,
    /// Where the autopilot was powered up: E,N metres from --home. Its EKF origin (the
    /// origin of LOCAL_POSITION_NED and LOCAL_NED targets) is there, and so is home until
    /// arming moves it to the launch point, as on ArduCopter.
    #[arg(
        long,
        value_name = "E,N",
        allow_hyphen_values = true,
        default_value = "0,0"
    )]
    power_up_offset: String,
    /// Write the truth log (JSON lines, one per 20 ms of sim time) to this file.
    #[arg(long, value_name = "FILE.jsonl")]
    truth_log: Option<PathBuf>,
    /// Random packet loss, percent, both directions.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    loss_pct: f64,
    /// Wind: E,N,U in m/s.
    #[arg(
        long,
        value_name = "E,N,U",
        allow_hyphen_values = true,
        default_value = "0,0,0"
    )]
    wind: String,
    /// Battery state of charge at start, percent.
    #[arg(long, value_name = "P", default_value_t = 100.0)]
    battery_pct: f64,
    /// Start without a GPS fix.
    #[arg(long)]
    gps_loss: bool,
    /// Vehicle preset.
    #[arg(long, default_value = "iris-plus")]
    vehicle: String,
}

fn config(args: SimArgs) -> Result<SimConfig, String> {
    let listen = parse_udpin(&args.mavlink).map_err(|e| e.to_string())?;
    let [lat, lon, alt] = parse_triple(&args.home).map_err(|e| format!("--home: {e}"))?;
    let [e, n, u] = parse_triple(&args.wind).map_err(|e| format!("--wind: {e}"))?;
    let offset =
        parse_pair(&args.power_up_offset).map_err(|e| format!("--power-up-offset: {e}"))?;
    if offset.iter().any(|v| v.abs() > 10_000.0) {
        return Err(format!(
            "--power-up-offset {:?}: each of E,N must be within ±10 km",
            args.power_up_offset
        ));
    }
    let vehicle = Vehicle::preset(&args.vehicle).ok_or_else(|| {
        format!(
            "--vehicle {:?}: unknown preset, use one of {:?}",
            args.vehicle,
            Vehicle::PRESETS
        )
    })?;
    if !(0.0..=100.0).contains(&args.loss_pct) {
        return Err(format!(
            "--loss-pct must be in 0..=100, got {}",
            args.loss_pct
        ));
    }
    if !(0.0..=100.0).contains(&args.battery_pct) {
        return Err(format!(
            "--battery-pct must be in 0..=100, got {}",
            args.battery_pct
        ));
    }
    Ok(SimConfig {
        listen,
        home: Geodetic::new(lat, lon, alt),
        power_up_offset_en_m: offset,
        truth_log: args.truth_log,
        loss_pct: args.loss_pct,
        wind_enu_mps: [e, n, u],
        battery_pct: args.battery_pct,
        gps_loss: args.gps_loss,
        vehicle,
    })
}

/// Runs `flightd sim`.
pub fn run_sim(args: SimArgs) -> ExitCode {
    crate::logging::init("flightd-sim");
    let config = match config(args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("flightd sim: {e}");
            return ExitCode::from(2);
        }
    };
    match hal::sim::run(config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("flightd sim: {e}");
            ExitCode::FAILURE
        }
    }
}
