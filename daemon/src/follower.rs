//! The follower's logic: which setpoint to publish at a given instant of a flight.
//!
//! A flight is a sequence of legs (a transit, then the shot or scan), each a
//! [`FlightPath`] that starts and ends at rest, flown back to back. The follower keeps
//! the plan time `τ` of the current leg and the time scale `λ = dτ/dt`: 1 when flying, 0
//! when paused. Pause and stop ramp λ to 0 along the checked ramp of the path
//! ([`planner_core::time_scale`]); resume ramps it back. A pause or stop during a resume
//! ramp starts at once, from the resume's λ and λ̇ ([`ScaleStop`]), so the vehicle's
//! velocity and acceleration stay continuous. The setpoint at plan time `τ` is
//! the path's position there, its velocity times λ and its acceleration times λ² plus the
//! velocity times λ̇, so the vehicle always flies the planned path, only slower.
//!
//! This is pure logic on a clock the caller passes in (ns, CLOCK_MONOTONIC in the daemon,
//! a fake one in tests); [`Follower::step`] allocates nothing. The thread that runs it is
//! [`crate::follower_thread`].

use hal::msg::{GeoOrigin, SETPOINT_VERSION, Setpoint, setpoint_flags};
use planner_core::flight_path::FlightPath;
use planner_core::path_stop::PathStop;
use planner_core::time_scale::{self, RampKind, RampLimits, RampShape, ScaleStop};

/// One leg of a flight.
#[derive(Clone, Debug)]
pub struct Leg {
    /// The path, positions ENU about the flight's origin.
    pub path: FlightPath,
    /// Whether the path's image times trigger the camera.
    pub triggers: bool,
}

/// What the operator (or a safety rule) wants the follower to do; level-triggered: the
/// follower moves towards it at every step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Target {
    /// Fly the legs.
    Fly = 0,
    /// Come to rest along the path and hold; [`Target::Fly`] resumes.
    Pause = 1,
    /// Come to rest along the path and hold for good.
    Stop = 2,
}

impl Target {
    /// From its number.
    pub fn from_u32(v: u32) -> Target {
        match v {
            0 => Target::Fly,
            1 => Target::Pause,
            _ => Target::Stop,
        }
    }
}

/// One ramp of the time scale: `kind` and `shape`, `length_s` long, started at `t_ref_ns`
/// (CLOCK_MONOTONIC) from plan time `tau_ref` (s).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Ramp {
    kind: RampKind,
    shape: RampShape,
    t_ref_ns: u64,
    tau_ref: f64,
    length_s: f64,
}

impl Ramp {
    /// `[τ, λ, λ̇, λ̈, λ⃛]` at `now_ns`.
    fn at(&self, now_ns: u64) -> [f64; 5] {
        let t = secs(now_ns, self.t_ref_ns);
        time_scale::ramp_plan_time(self.kind, self.shape, self.tau_ref, self.length_s, t)
    }

    /// Whether it has run its length at `now_ns`.
    fn ended(&self, now_ns: u64) -> bool {
        secs(now_ns, self.t_ref_ns) >= self.length_s
    }

    /// When it ends, ns.
    fn end_ns(&self) -> u64 {
        self.t_ref_ns + (self.length_s * 1e9) as u64
    }
}

/// How the follower moves now.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Motion {
    /// τ = `tau_ref` + (now − `t_ref`).
    Flying { t_ref_ns: u64, tau_ref: f64 },
    /// A ramp alone.
    Ramping(Ramp),
    /// A pause or stop asked for during a resume ramp: the jerk-limited stop of λ from
    /// where the resume had taken it ([`ScaleStop`]), started at `t_ref_ns` from plan time
    /// `tau_ref`.
    StoppingInResume {
        stop: ScaleStop,
        t_ref_ns: u64,
        tau_ref: f64,
    },
    /// A pause or stop from full speed that follows the path's limits ([`PathStop`], where
    /// the path's table says so), started at `t_ref_ns`.
    PathStopping { stop: PathStop, t_ref_ns: u64 },
    /// At rest at plan time `tau`.
    Resting { tau: f64 },
}

/// What the follower is doing, as `/status` shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum FollowerState {
    /// Flying at full speed.
    Flying = 0,
    /// Ramping down to a pause or stop.
    Stopping = 1,
    /// At rest on the path after a pause.
    Paused = 2,
    /// Ramping up after a pause.
    Resuming = 3,
    /// At rest on the path after a stop, for good.
    Stopped = 4,
    /// Every leg flown: holding at the end of the last.
    Finished = 5,
}

impl FollowerState {
    /// From its number.
    pub fn from_u32(v: u32) -> Option<FollowerState> {
        [
            FollowerState::Flying,
            FollowerState::Stopping,
            FollowerState::Paused,
            FollowerState::Resuming,
            FollowerState::Stopped,
            FollowerState::Finished,
        ]
        .into_iter()
        .find(|s| *s as u32 == v)
    }

    /// Its name in `/status`.
    pub fn name(self) -> &'static str {
        match self {
            FollowerState::Flying => "flying",
            FollowerState::Stopping => "stopping",
            FollowerState::Paused => "paused",
            FollowerState::Resuming => "resuming",
            FollowerState::Stopped => "stopped",
            FollowerState::Finished => "finished",
        }
    }
}

/// The follower of one flight.
#[derive(Debug)]
pub struct Follower {
    legs: Vec<Leg>,
    origin: GeoOrigin,
    session_id: u64,
    seq: u64,
    leg: usize,
    motion: Motion,
    stopped: bool,
    /// Images of the legs already flown.
    triggers_before: u64,
    /// When each leg started (ns; 0 not yet).
    leg_started_ns: [u64; MAX_LEGS],
    /// What a stop during a resume must keep ([`Follower::stop_in_resume`]).
    limits: RampLimits,
}

/// Most legs a flight has.
pub const MAX_LEGS: usize = 4;

/// The quantities of one step, besides the setpoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInfo {
    /// Leg flown.
    pub leg: usize,
    /// Plan time in the leg, s.
    pub plan_time_s: f64,
    /// Time scale λ.
    pub time_scale: f64,
    /// State.
    pub state: FollowerState,
}

impl Follower {
    /// A follower that flies `legs` (1 to [`MAX_LEGS`], each starting where the previous
    /// ends) about `origin` in link session `session_id`, starting at `now_ns`; `limits`
    /// are the vehicle's for a stop asked for during a resume ramp.
    pub fn new(
        legs: Vec<Leg>,
        origin: GeoOrigin,
        session_id: u64,
        now_ns: u64,
        limits: RampLimits,
    ) -> Follower {
        assert!(
            (1..=MAX_LEGS).contains(&legs.len()),
            "a flight has 1 to {MAX_LEGS} legs"
        );
        let mut leg_started_ns = [0; MAX_LEGS];
        leg_started_ns[0] = now_ns;
        Follower {
            legs,
            origin,
            session_id,
            seq: 0,
            leg: 0,
            motion: Motion::Flying {
                t_ref_ns: now_ns,
                tau_ref: 0.0,
            },
            stopped: false,
            triggers_before: 0,
            leg_started_ns,
            limits,
        }
    }

    /// The legs.
    #[cfg(test)]
    pub fn legs(&self) -> &[Leg] {
        &self.legs
    }

    /// When leg `i` started, CLOCK_MONOTONIC ns (`None`: not yet).
    pub fn leg_started_ns(&self, i: usize) -> Option<u64> {
        self.leg_started_ns.get(i).copied().filter(|&t| t != 0)
    }

    /// The setpoint to publish at `now_ns`, moving towards `target` first. No allocation.
    pub fn step(&mut self, now_ns: u64, target: Target) -> (Setpoint, StepInfo) {
        self.advance(now_ns, target);
        let (tau, lambda, lambda_dot) = self.scale(now_ns);
        let leg = &self.legs[self.leg];
        let p = leg.path.at(tau);
        let mut sp = Setpoint {
            version: SETPOINT_VERSION,
            flags: setpoint_flags::LOOK_AT_VALID | setpoint_flags::GIMBAL_PITCH_VALID,
            seq: self.seq,
            stamp_ns: now_ns,
            session_id: self.session_id,
            trigger_count: self.triggers_before
                + if leg.triggers {
                    leg.path.triggers_until(tau) as u64
                } else {
                    0
                },
            plan_time_s: tau,
            origin: self.origin,
            position_enu_m: p.position_m,
            velocity_enu_mps: [0.0; 3],
            acceleration_enu_mps2: [0.0; 3],
            yaw_rad: p.yaw_rad,
            yaw_rate_radps: p.yaw_rate_radps * lambda,
            look_at_enu_m: p.look_at_m,
            gimbal_pitch_rad: p.gimbal_pitch_rad,
        };
        for i in 0..3 {
            sp.velocity_enu_mps[i] = p.velocity_mps[i] * lambda;
            sp.acceleration_enu_mps2[i] =
                p.acceleration_mps2[i] * lambda * lambda + p.velocity_mps[i] * lambda_dot;
        }
        self.seq += 1;
        let info = StepInfo {
            leg: self.leg,
            plan_time_s: tau,
            time_scale: lambda,
            state: self.state(),
        };
        (sp, info)
    }

    /// The state after the last [`Follower::step`].
    pub fn state(&self) -> FollowerState {
        match self.motion {
            Motion::Flying { .. } => FollowerState::Flying,
            Motion::Ramping(Ramp {
                kind: RampKind::Stop,
                ..
            })
            | Motion::StoppingInResume { .. }
            | Motion::PathStopping { .. } => FollowerState::Stopping,
            Motion::Ramping(_) => FollowerState::Resuming,
            Motion::Resting { tau } => {
                if self.stopped {
                    FollowerState::Stopped
                } else if self.leg + 1 == self.legs.len()
                    && tau >= self.legs[self.leg].path.duration_s()
                {
                    FollowerState::Finished
                } else {
                    FollowerState::Paused
                }
            }
        }
    }

    /// (τ, λ, λ̇) at `now_ns`.
    fn scale(&self, now_ns: u64) -> (f64, f64, f64) {
        let duration = self.legs[self.leg].path.duration_s();
        match self.motion {
            Motion::Flying { t_ref_ns, tau_ref } => {
                ((tau_ref + secs(now_ns, t_ref_ns)).min(duration), 1.0, 0.0)
            }
            Motion::Ramping(ramp) => {
                let [tau, l, ld, _, _] = ramp.at(now_ns);
                at_most_the_end(tau, l, ld, duration)
            }
            Motion::StoppingInResume {
                stop,
                t_ref_ns,
                tau_ref,
            } => {
                let [covered, l, ld, _] = stop.at(secs(now_ns, t_ref_ns));
                at_most_the_end(tau_ref + covered, l, ld, duration)
            }
            Motion::PathStopping { stop, t_ref_ns } => {
                let [covered, l, ld, _] = stop.at(secs(now_ns, t_ref_ns));
                at_most_the_end(stop.start_tau() + covered, l, ld, duration)
            }
            Motion::Resting { tau } => (tau.min(duration), 0.0, 0.0),
        }
    }

    /// Moves the state machine to `now_ns`: ramps that ended, legs that ended, `target`.
    fn advance(&mut self, now_ns: u64, target: Target) {
        if target == Target::Stop {
            self.stopped = true;
        }
        let target = if self.stopped { Target::Stop } else { target };
        // A ramp that has run its length ends.
        match self.motion {
            Motion::Ramping(ramp) if ramp.ended(now_ns) => {
                let tau = ramp.tau_ref + 0.5 * ramp.length_s;
                self.motion = match ramp.kind {
                    RampKind::Stop => Motion::Resting { tau },
                    RampKind::Resume => Motion::Flying {
                        t_ref_ns: ramp.end_ns(),
                        tau_ref: tau,
                    },
                };
            }
            Motion::StoppingInResume {
                stop,
                t_ref_ns,
                tau_ref,
            } if secs(now_ns, t_ref_ns) >= stop.duration_s() => {
                self.motion = Motion::Resting {
                    tau: tau_ref + stop.at(stop.duration_s())[0],
                };
            }
            Motion::PathStopping { mut stop, t_ref_ns } => {
                let t = secs(now_ns, t_ref_ns);
                let path = &self.legs[self.leg].path;
                stop.advance(t, |tau| path.derivatives(tau));
                self.motion = match stop.rest_s() {
                    Some(rest) if t >= rest => Motion::Resting {
                        tau: stop.start_tau() + stop.at(rest)[0],
                    },
                    _ => Motion::PathStopping { stop, t_ref_ns },
                };
            }
            _ => {}
        }
        // A leg flown to its end hands over to the next one, carrying the time past its
        // end; the last one rests at its end.
        loop {
            let duration = self.legs[self.leg].path.duration_s();
            let tau = self.scale_unclamped(now_ns);
            let at_end = tau >= duration;
            if !at_end {
                break;
            }
            let over = tau - duration;
            let has_next = self.leg + 1 < self.legs.len();
            let next_motion = match self.motion {
                // Flying through the end of a leg (both ends are at rest) goes straight on.
                Motion::Flying { .. } if has_next => Some(Motion::Flying {
                    t_ref_ns: now_ns,
                    tau_ref: over,
                }),
                // A ramp or a rest at the end of a leg waits there unless asked to fly,
                // and then starts the next leg from rest.
                Motion::Ramping(_)
                | Motion::StoppingInResume { .. }
                | Motion::PathStopping { .. }
                | Motion::Resting { .. }
                    if has_next && target == Target::Fly =>
                {
                    Some(Motion::Resting { tau: 0.0 })
                }
                _ => None,
            };
            match next_motion {
                Some(m) => {
                    if self.legs[self.leg].triggers {
                        self.triggers_before += self.legs[self.leg].path.triggers_s.len() as u64;
                    }
                    self.leg += 1;
                    self.leg_started_ns[self.leg] = now_ns.saturating_sub((over * 1e9) as u64);
                    self.motion = m;
                }
                None => {
                    self.motion = Motion::Resting { tau: duration };
                    break;
                }
            }
        }
        // Move towards the target.
        match (self.motion, target) {
            (Motion::Flying { t_ref_ns, tau_ref }, Target::Pause | Target::Stop) => {
                let tau = tau_ref + secs(now_ns, t_ref_ns);
                let path = &self.legs[self.leg].path;
                self.motion = match path.path_stop(tau, &self.limits) {
                    Some(stop) => Motion::PathStopping {
                        stop,
                        t_ref_ns: now_ns,
                    },
                    None => Motion::Ramping(self.ramp(RampKind::Stop, tau, now_ns)),
                };
            }
            (
                Motion::Ramping(
                    resume @ Ramp {
                        kind: RampKind::Resume,
                        ..
                    },
                ),
                Target::Pause | Target::Stop,
            ) => {
                let [tau, lambda, rate, _, _] = resume.at(now_ns);
                if let Some(stop) = self.stop_in_resume(&resume, tau, [lambda, rate]) {
                    self.motion = Motion::StoppingInResume {
                        stop,
                        t_ref_ns: now_ns,
                        tau_ref: tau,
                    };
                }
            }
            (Motion::Resting { tau }, Target::Fly) => {
                let duration = self.legs[self.leg].path.duration_s();
                if tau < duration {
                    self.motion = Motion::Ramping(self.ramp(RampKind::Resume, tau, now_ns));
                }
            }
            // A resume asked for during a stop ramp waits for the vehicle to be at rest.
            _ => {}
        }
    }

    /// The stop of λ from the state `[λ, λ̇]` of `resume` at plan time `tau` (s), within the
    /// rates of the checked stop ramp from `tau` (its largest λ̇ and λ̈,
    /// [`RampShape::peaks`]) — or `None`, and the resume goes on (to its end at the latest,
    /// then the checked stop), while any of these fails:
    ///
    /// * that stop ramp is an S-curve: the septic is the fallback where no S-curve kept the
    ///   limits, and its peaks held for whole phases would be harder than it;
    /// * λ stays ≤ 1 while λ̇ turns round (`λ + λ̇²/2λ̈`): never faster than the plan;
    /// * it covers no more plan time than that stop ramp (`L/2`), whose span was checked;
    /// * it rests no later than waiting for the resume's end and its checked stop would;
    /// * its acceleration, tilt and jerk keep the vehicle's [`RampLimits`] at every sample
    ///   ([`FlightPath::scale_stop_keeps_limits`]; it stops at the first that breaks one).
    ///
    /// No allocation.
    fn stop_in_resume(&self, resume: &Ramp, tau: f64, state: [f64; 2]) -> Option<ScaleStop> {
        let path = &self.legs[self.leg].path;
        let (shape, length_s) = path.ramp(RampKind::Stop, tau);
        // The septic (or a shape flown as it) has no joins.
        if shape.joins().is_none() || !(length_s > 0.0) {
            return None;
        }
        let [slope, curvature] = shape.peaks();
        let [lambda, rate] = state;
        let stop = ScaleStop::new(
            lambda,
            rate,
            slope / length_s,
            curvature / (length_s * length_s),
        );
        let covered = stop.at(stop.duration_s())[0];
        let resume_end = resume.tau_ref + 0.5 * resume.length_s;
        let waited = resume_end + 0.5 * path.ramp_length_s(RampKind::Stop, resume_end);
        let keeps = stop.peak_lambda() <= 1.0
            && covered <= 0.5 * length_s + 1e-9
            && tau + covered <= waited
            && path.scale_stop_keeps_limits(tau, &stop, &self.limits);
        keeps.then_some(stop)
    }

    /// The ramp of `kind` from plan time `tau` (s) of the current leg, starting at `now_ns`.
    fn ramp(&self, kind: RampKind, tau: f64, now_ns: u64) -> Ramp {
        let (shape, length_s) = self.legs[self.leg].path.ramp(kind, tau);
        Ramp {
            kind,
            shape,
            t_ref_ns: now_ns,
            tau_ref: tau,
            length_s,
        }
    }

    /// τ at `now_ns` before clamping to the leg.
    fn scale_unclamped(&self, now_ns: u64) -> f64 {
        match self.motion {
            Motion::Flying { t_ref_ns, tau_ref } => tau_ref + secs(now_ns, t_ref_ns),
            Motion::Ramping(ramp) => ramp.at(now_ns)[0],
            Motion::StoppingInResume {
                stop,
                t_ref_ns,
                tau_ref,
            } => tau_ref + stop.at(secs(now_ns, t_ref_ns))[0],
            Motion::PathStopping { stop, t_ref_ns } => {
                stop.start_tau() + stop.at(secs(now_ns, t_ref_ns))[0]
            }
            Motion::Resting { tau } => tau,
        }
    }
}

/// `(τ, λ, λ̇)` clamped to a leg of `duration` s: the path ends at rest, so past its end
/// there is nothing to scale.
fn at_most_the_end(tau: f64, lambda: f64, lambda_dot: f64, duration: f64) -> (f64, f64, f64) {
    if tau >= duration {
        (duration, 0.0, 0.0)
    } else {
        (tau, lambda, lambda_dot)
    }
}

/// `now − since` in s (0 when `now` is earlier).
fn secs(now_ns: u64, since_ns: u64) -> f64 {
    now_ns.saturating_sub(since_ns) as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use planner_core::dynamics::Dynamics;
    use planner_core::transit::{Transit, TransitSettings};
    use planner_core::vehicle::Vehicle;

    const ORIGIN: GeoOrigin = GeoOrigin {
        lat_deg: 47.0,
        lon_deg: 8.0,
        alt_amsl_m: 400.0,
    };
    const MS: u64 = 1_000_000;
    const S: u64 = 1_000_000_000;

    /// A straight 40 m transit east at 10 m, then back: two legs, rest to rest.
    fn legs() -> Vec<Leg> {
        let d = Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap();
        let settings = TransitSettings::default();
        let a = Vector3::new(0.0, 0.0, 10.0);
        let b = Vector3::new(40.0, 0.0, 10.0);
        let look = Vector3::new(20.0, 50.0, 0.0);
        let out = Transit::plan(a, look, b, look, 10.0, &settings);
        let back = Transit::plan(b, look, a, look, 10.0, &settings);
        let path = |t: &Transit, triggers: &[f64]| FlightPath::plan(&d, t, None, triggers).unwrap();
        vec![
            Leg {
                path: path(&out, &[]),
                triggers: false,
            },
            Leg {
                path: path(&back, &[1.0, 2.0, 3.0]),
                triggers: true,
            },
        ]
    }

    /// [`legs`] with no path stop in their tables (as where the planner's check refuses
    /// it): the tests of the ramps themselves.
    fn ramp_legs() -> Vec<Leg> {
        let mut legs = legs();
        for leg in &mut legs {
            for entry in &mut leg.path.ramps {
                entry.path_stop = false;
            }
        }
        legs
    }

    fn limits() -> RampLimits {
        RampLimits::for_vehicle(&Vehicle::preset("iris-plus").unwrap())
    }

    /// A horizontal circle of radius 25 m flown at 9 m/s for 20 s, 20 m up.
    struct Circle;

    impl planner_core::trajectory::Trajectory for Circle {
        fn duration(&self) -> f64 {
            20.0
        }
        fn state(&self, t: f64) -> planner_core::trajectory::CameraState {
            let t = t.clamp(0.0, 20.0);
            let (r, w) = (25.0, 9.0 / 25.0);
            let (s, c) = (w * t).sin_cos();
            let z = Vector3::zeros();
            planner_core::trajectory::CameraState {
                t,
                from: [
                    Vector3::new(r * c, r * s, 20.0),
                    Vector3::new(-s, c, 0.0) * (r * w),
                    Vector3::new(-c, -s, 0.0) * (r * w * w),
                    Vector3::new(s, -c, 0.0) * (r * w.powi(3)),
                    Vector3::new(c, s, 0.0) * (r * w.powi(4)),
                ],
                at: [z, z, z, z, z],
            }
        }
    }

    fn run(
        f: &mut Follower,
        from_ns: u64,
        to_ns: u64,
        target: Target,
    ) -> Vec<(Setpoint, StepInfo)> {
        (from_ns..=to_ns)
            .step_by(20 * MS as usize)
            .map(|t| f.step(t, target))
            .collect()
    }

    #[test]
    fn flies_the_legs_back_to_back_and_holds_at_the_end() {
        let legs = legs();
        let (d0, d1) = (legs[0].path.duration_s(), legs[1].path.duration_s());
        let mut f = Follower::new(legs, ORIGIN, 7, 1000 * S, limits());
        let steps = run(
            &mut f,
            1000 * S,
            1000 * S + ((d0 + d1 + 2.0) * 1e9) as u64,
            Target::Fly,
        );
        let (first, _) = steps[0];
        assert_eq!(first.position_enu_m, [0.0, 0.0, 10.0]);
        assert_eq!(first.session_id, 7);
        assert_eq!(first.seq, 0);
        assert_eq!(steps[1].0.seq, 1);
        let (last, info) = *steps.last().unwrap();
        assert_eq!(info.state, FollowerState::Finished);
        assert_eq!(info.leg, 1);
        for (a, b) in last.position_enu_m.iter().zip([0.0, 0.0, 10.0]) {
            assert!((a - b).abs() < 1e-9);
        }
        assert_eq!(last.velocity_enu_mps, [0.0; 3]);
        assert_eq!(last.trigger_count, 3);
        // The second leg started when the first ended.
        let started = f.leg_started_ns(1).unwrap();
        assert!((started as f64 - (1000.0 + d0) * 1e9).abs() < 20e6 + 1.0);
        // Positions move continuously: no step larger than 20 ms at 10 m/s.
        for w in steps.windows(2) {
            let d: f64 = (0..3)
                .map(|i| (w[1].0.position_enu_m[i] - w[0].0.position_enu_m[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(d < 0.2, "{d}");
        }
    }

    #[test]
    fn a_pause_ramps_down_on_the_path_holds_and_resumes() {
        let legs = ramp_legs();
        let path = legs[0].path.clone();
        let mut f = Follower::new(legs, ORIGIN, 1, 0, limits());
        run(&mut f, 0, 3 * S, Target::Fly);
        let tau_pause = f.step(3 * S, Target::Pause).1.plan_time_s;
        let ramp = path.ramp_length_s(RampKind::Stop, tau_pause);
        let steps = run(
            &mut f,
            3 * S,
            3 * S + ((ramp + 2.0) * 1e9) as u64,
            Target::Pause,
        );
        let mut prev_lambda = 1.0;
        for (sp, info) in &steps {
            // On the path at its own plan time.
            let p = path.at(info.plan_time_s);
            assert_eq!(sp.position_enu_m, p.position_m);
            assert!(info.time_scale <= prev_lambda + 1e-12, "λ never rises");
            prev_lambda = info.time_scale;
            for i in 0..3 {
                assert!(
                    (sp.velocity_enu_mps[i] - p.velocity_mps[i] * info.time_scale).abs() < 1e-12
                );
            }
        }
        let (held, info) = *steps.last().unwrap();
        assert_eq!(info.state, FollowerState::Paused);
        assert!((info.plan_time_s - (tau_pause + ramp / 2.0)).abs() < 1e-9);
        assert_eq!(held.velocity_enu_mps, [0.0; 3]);
        assert_eq!(held.acceleration_enu_mps2, [0.0; 3]);
        // Resume: back to full speed after the resume ramp, then the legs finish.
        let t = 3 * S + ((ramp + 2.0) * 1e9) as u64;
        let resume = path.ramp_length_s(RampKind::Resume, info.plan_time_s);
        let steps = run(&mut f, t, t + ((resume + 0.1) * 1e9) as u64, Target::Fly);
        assert_eq!(steps[0].1.state, FollowerState::Resuming);
        let after = steps.last().unwrap().1;
        assert_eq!(after.state, FollowerState::Flying);
        assert_eq!(after.time_scale, 1.0);
        assert!((after.plan_time_s - (info.plan_time_s + resume / 2.0 + 0.1)).abs() < 0.021);
    }

    #[test]
    fn a_step_allocates_nothing_through_flying_pausing_resuming_and_stopping() {
        let mut f = Follower::new(legs(), ORIGIN, 1, 0, limits());
        f.step(0, Target::Fly);
        let mut t = 0;
        let n = crate::alloc_count::allocations_in(|| {
            for (target, ticks) in [
                (Target::Fly, 200),
                (Target::Pause, 400),
                (Target::Fly, 20),
                // A pause during the resume ramp.
                (Target::Pause, 400),
                (Target::Fly, 400),
                (Target::Fly, 1500),
                (Target::Stop, 400),
            ] {
                for _ in 0..ticks {
                    t += 20 * MS;
                    std::hint::black_box(f.step(t, target));
                }
            }
        });
        assert_eq!(n, 0, "allocations in 3 320 steps");
        // Both legs were flown to the end (the stop came after).
        let (_, info) = f.step(t + 20 * MS, Target::Stop);
        assert_eq!(info.leg, 1);
        assert_eq!(info.plan_time_s, f.legs()[1].path.duration_s());
    }

    #[test]
    fn a_stop_on_a_curve_follows_the_path_stop_within_the_limits_allocating_nothing() {
        let d = Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap();
        let path = FlightPath::plan(&d, &Circle, None, &[]).unwrap();
        let leg = Leg {
            path: path.clone(),
            triggers: false,
        };
        let mut f = Follower::new(vec![leg], ORIGIN, 1, 0, limits());
        run(&mut f, 0, 5 * S, Target::Fly);
        let tau = f.step(5 * S, Target::Fly).1.plan_time_s;
        let ramp = path.ramp_length_s(RampKind::Stop, tau);
        let mut steps = Vec::with_capacity(1000);
        let mut t = 5 * S;
        let n = crate::alloc_count::allocations_in(|| {
            for _ in 0..400 {
                t += 20 * MS;
                steps.push(f.step(t, Target::Stop));
            }
        });
        assert_eq!(n, 0, "allocations in 400 steps of the stop");
        let expected = path
            .path_stop(tau + 0.02, &limits())
            .expect("the entry's path stop");
        let rest = steps
            .iter()
            .find(|s| s.1.state == FollowerState::Stopped)
            .expect("at rest within 8 s")
            .1;
        // Less plan time than the stop ramp, and where the path stop rests.
        let mut end = expected;
        end.advance(60.0, |t| path.derivatives(t));
        let covered = end.at(60.0)[0];
        assert!(covered < 0.5 * ramp, "{covered} vs {}", 0.5 * ramp);
        assert!((rest.plan_time_s - (tau + 0.02 + covered)).abs() < 1e-9);
        // The setpoints' acceleration within the ramps' share, the jerk (20 ms differences)
        // too, λ never rising, and at rest for good.
        let lim = limits();
        let mut prev: Option<Setpoint> = None;
        for (sp, info) in &steps {
            let a = Vector3::from(sp.acceleration_enu_mps2);
            assert!(
                a.xy().norm() <= lim.accel_xy_mps2 + 1e-6,
                "{a} at {}",
                info.plan_time_s
            );
            if let Some(p) = prev {
                let jerk = (a - Vector3::from(p.acceleration_enu_mps2)) / 0.02;
                assert!(jerk.xy().norm() <= lim.jerk_mps3 * 1.05, "{jerk}");
            }
            prev = Some(*sp);
        }
        let (last, info) = steps[steps.len() - 1];
        assert_eq!(info.state, FollowerState::Stopped);
        assert_eq!(last.velocity_enu_mps, [0.0; 3]);
        // A step 500 ms late into the stop catches up: the same setpoint at the same time
        // as stepping every 20 ms (the stop is a function of its start).
        let leg = Leg {
            path: path.clone(),
            triggers: false,
        };
        let mut late = Follower::new(vec![leg], ORIGIN, 1, 0, limits());
        run(&mut late, 0, 5 * S, Target::Fly);
        late.step(5 * S + 20 * MS, Target::Stop);
        for (k, (sp, _)) in steps.iter().enumerate().skip(30).take(60) {
            let t = 5 * S + 20 * MS * (k as u64 + 1);
            let (again, _) = late.step(t, Target::Stop);
            assert_eq!(again.position_enu_m, sp.position_enu_m, "at step {k}");
            assert_eq!(again.acceleration_enu_mps2, sp.acceleration_enu_mps2);
        }
    }

    #[test]
    fn a_stop_is_for_good() {
        let mut f = Follower::new(legs(), ORIGIN, 1, 0, limits());
        run(&mut f, 0, 2 * S, Target::Fly);
        f.step(2 * S, Target::Stop);
        let steps = run(&mut f, 2 * S, 40 * S, Target::Fly);
        let (sp, info) = *steps.last().unwrap();
        assert_eq!(info.state, FollowerState::Stopped);
        assert_eq!(info.leg, 0);
        assert_eq!(sp.velocity_enu_mps, [0.0; 3]);
    }

    #[test]
    fn images_count_up_at_their_plan_times_in_the_leg_that_has_them() {
        let legs = legs();
        let d0 = legs[0].path.duration_s();
        let mut f = Follower::new(legs, ORIGIN, 1, 0, limits());
        let at = |f: &mut Follower, t: f64| f.step((t * 1e9) as u64, Target::Fly).0.trigger_count;
        assert_eq!(at(&mut f, 0.5), 0);
        assert_eq!(at(&mut f, d0 - 0.01), 0, "the transit takes none");
        assert_eq!(at(&mut f, d0 + 0.99), 0);
        assert_eq!(at(&mut f, d0 + 1.01), 1);
        assert_eq!(at(&mut f, d0 + 3.5), 3);
    }

    #[test]
    fn a_pause_at_a_leg_end_waits_there_and_resume_starts_the_next_leg() {
        let legs = legs();
        let d0 = legs[0].path.duration_s();
        let mut f = Follower::new(legs, ORIGIN, 1, 0, limits());
        // Pause 0.1 s before the transit ends: the ramp runs past its end.
        let t = ((d0 - 0.1) * 1e9) as u64;
        run(&mut f, 0, t, Target::Fly);
        let steps = run(&mut f, t, t + 30 * S, Target::Pause);
        let (_, info) = *steps.last().unwrap();
        assert_eq!((info.leg, info.state), (0, FollowerState::Paused));
        assert_eq!(info.plan_time_s, d0);
        let steps = run(&mut f, t + 30 * S, t + 60 * S, Target::Fly);
        assert_eq!(steps[0].1.leg, 1);
        assert_eq!(steps.last().unwrap().1.state, FollowerState::Finished);
    }

    /// Peak horizontal acceleration (m/s²) and jerk (m/s³) of the setpoints of `steps`
    /// (1 ms apart): the acceleration as sent, the jerk from its differences.
    fn peaks(steps: &[(Setpoint, StepInfo)]) -> (f64, f64) {
        let acc = |sp: &Setpoint| Vector3::from(sp.acceleration_enu_mps2);
        let a = steps
            .iter()
            .map(|(sp, _)| acc(sp).xy().norm())
            .fold(0.0, f64::max);
        let j = steps
            .windows(2)
            .map(|w| (acc(&w[1].0) - acc(&w[0].0)).norm() / 1e-3)
            .fold(0.0, f64::max);
        (a, j)
    }

    /// A stop at `into` s of a resume ramp from a pause 3 s into the transit: the steps of
    /// the resume (1 ms apart) up to the stop, and from it to rest and 1 s beyond.
    fn stop_during_resume(into: f64) -> (Vec<(Setpoint, StepInfo)>, Vec<(Setpoint, StepInfo)>) {
        let mut f = Follower::new(ramp_legs(), ORIGIN, 1, 0, limits());
        run(&mut f, 0, 3 * S, Target::Fly);
        run(&mut f, 3 * S, 12 * S, Target::Pause);
        assert_eq!(f.state(), FollowerState::Paused);
        let t_stop = 12 * S + (into * 1e9) as u64;
        let resume: Vec<_> = (12 * S..t_stop)
            .step_by(MS as usize)
            .map(|t| f.step(t, Target::Fly))
            .collect();
        let stop: Vec<_> = (t_stop..t_stop + 12 * S)
            .step_by(MS as usize)
            .map(|t| f.step(t, Target::Stop))
            .collect();
        (resume, stop)
    }

    #[test]
    fn a_stop_during_a_resume_slows_at_once_with_the_speed_and_acceleration_continuous() {
        let legs = ramp_legs();
        let path = legs[0].path.clone();
        let d = Dynamics::new(&Vehicle::preset("iris-plus").unwrap()).unwrap();
        let a_max = planner_core::vehicle::GRAVITY_MPS2 * d.vehicle().tilt_max_rad.tan();
        for into in [0.1, 0.5, 1.0, 1.5] {
            let (resume, stop) = stop_during_resume(into);
            let (last_resume, first_stop) = (resume.last().unwrap(), stop[0]);
            assert_eq!(last_resume.1.state, FollowerState::Resuming, "{into}");
            let resume_len = path.ramp_length_s(RampKind::Resume, resume[0].1.plan_time_s);
            assert!(
                into < resume_len,
                "{into} s is inside the {resume_len} s resume"
            );
            // The stop starts in the very step that sees it in the first half of the resume;
            // later (here 1.5 s in) its checks may send it to the resume's end and the
            // checked stop (`Follower::stop_in_resume`), never later.
            let switch_at = stop
                .iter()
                .position(|(_, i)| i.state == FollowerState::Stopping)
                .unwrap();
            if into <= 1.0 {
                assert_eq!(switch_at, 0, "{into}: stopping after {switch_at} ms");
            }
            assert!(
                (switch_at as f64) <= (resume_len - into) * 1e3 + 1.0,
                "{into}: stopping after {switch_at} ms"
            );
            // Across the switch and through the stop the setpoints' acceleration (continuous:
            // no 1 ms difference above the jerk bound) and jerk stay within the share of
            // ArduCopter's limits the checked ramps keep to.
            let joined: Vec<_> = resume.iter().chain(&stop).copied().collect();
            let (a_peak, j_peak) = peaks(&joined);
            // Speeding up for how long after the stop, at rest where.
            let slower_at = stop
                .iter()
                .position(|(_, i)| i.time_scale < first_stop.1.time_scale)
                .unwrap();
            let (held, info) = *stop.last().unwrap();
            let resume_end = resume[0].1.plan_time_s + resume_len / 2.0;
            let waited = resume_end + path.ramp_length_s(RampKind::Stop, resume_end) / 2.0;
            eprintln!(
                "stop {into} s into a {resume_len:.3} s resume: stopping after {switch_at} ms, \
                 peak {a_peak:.3} m/s², {j_peak:.3} m/s³; slower after {slower_at} ms; at rest \
                 at plan time {:.3} s \
                 (waiting for the resume: {waited:.3} s)",
                info.plan_time_s
            );
            assert!(a_peak <= 0.9 * a_max + 1e-9, "{into}: {a_peak} m/s²");
            // (The setpoints are differenced every 1 ms, the check samples every 20 ms: 1 %.)
            assert!(
                j_peak <= 1.01 * time_scale::AUTOPILOT_HEADROOM * time_scale::AUTOPILOT_JERK_MPS3,
                "{into}: {j_peak} m/s³"
            );
            // λ never above 1 (never faster than the plan), and falling once it has turned.
            assert!(
                stop.iter().all(|(_, i)| i.time_scale <= 1.0),
                "{into}: λ above 1"
            );
            for w in stop[slower_at..].windows(2) {
                assert!(
                    w[1].1.time_scale <= w[0].1.time_scale + 1e-12,
                    "{into}: λ rose"
                );
            }
            // At rest on the path, holding.
            assert_eq!(info.state, FollowerState::Stopped, "{into}");
            assert_eq!(held.velocity_enu_mps, [0.0; 3]);
            assert_eq!(held.acceleration_enu_mps2, [0.0; 3]);
            assert_eq!(held.position_enu_m, path.at(info.plan_time_s).position_m);
            // The plan time covered is the setpoints' own ∫λ dt.
            let covered: f64 = stop
                .windows(2)
                .map(|w| 0.5 * (w[0].1.time_scale + w[1].1.time_scale) * 1e-3)
                .sum();
            let moved = info.plan_time_s - first_stop.1.plan_time_s;
            assert!(
                (covered - moved).abs() < 1e-5,
                "{into}: ∫λ {covered} s, τ moved {moved} s"
            );
            // Never later than a stop that waited for the resume to end; sooner when it
            // started at once.
            assert!(
                info.plan_time_s <= waited + 1e-9 && (switch_at > 0 || info.plan_time_s < waited),
                "{into}: {} s, waiting {waited} s",
                info.plan_time_s
            );
        }
    }
}
