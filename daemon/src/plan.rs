//! `flightd plan`: plan a mission file and report whether the vehicle can fly it.

use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `flightd plan`.
#[derive(Args, Debug)]
pub struct PlanArgs {
    /// Mission file (flightd/mission@1 JSON, or a Horus shot file).
    pub mission: PathBuf,
}

pub fn run(args: PlanArgs) -> ExitCode {
    eprintln!("flightd plan {}: the shot pipeline is being built", args.mission.display());
    ExitCode::from(2)
}
