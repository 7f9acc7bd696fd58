//! The link's setpoint path allocates nothing once warm. The link's real main loop
//! ([`LinkLoop::step`], what `flightd link` runs every 0.5 ms) is stepped on the test
//! thread while a global allocator counts that thread's allocations: receive the
//! iceoryx2 sample, admit it, step the safety machine, encode and send
//! SET_POSITION_TARGET_LOCAL_NED, the gimbal pitch and the camera trigger with rust-mavlink,
//! apply the telemetry and ACKs the receive thread decoded, periodic sends, publish the
//! vehicle state. A fake autopilot (`support::fake_copter`, a UDP socket on its own thread) hovers in
//! GUIDED in the air, answers every command and decodes what arrives. One setpoint is
//! published before each step, outside the count, with a moving look-at point and one
//! photo each, so every counted step forwards a target.
//!
//! Publishing on iceoryx2 0.10 (`loan_uninit` → `send`, which `send_copy` uses) allocates
//! one small block per sample: each loan wraps its chunk's state in an `Rc`
//! (`ChunkMutSharedState::new`, `SingleThreaded::new`). The loop publishes the vehicle
//! state at 25 Hz, so a step that published one may allocate once; every other step must
//! not allocate at all.

mod support;

use hal::link::connection::{Endpoint, Signing, SigningKey};
use hal::link::{LinkConfig, LinkLoop, now_s};
use hal::msg::{CommandKind, LinkCommand, SafetyState, Setpoint, VehicleStateMsg, setpoint_flags};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::net::UdpSocket;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use support::daemon_ports::DaemonPorts;
use support::fake_copter::{FakeCopter, FakeCopterConfig, HOME};

/// Counts the allocations a thread makes while its [`COUNTING`] is set, in its own
/// [`ALLOCATIONS`] (tests run in parallel threads; the link's receive thread and the fake
/// autopilot are not counted).
struct CountingAllocator;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const KEY: [u8; 32] = [7; 32];

#[test]
fn the_link_loop_forwards_setpoints_without_allocating() {
    setpoint_path(false, "unsigned");
}

#[test]
fn signed_frames_allocate_nothing_either() {
    setpoint_path(true, "signed");
}

/// Steps the real link loop through a warm-up and 500 counted setpoints.
fn setpoint_path(signed: bool, name: &str) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let address = socket.local_addr().unwrap();
    let peer = FakeCopter::start(
        socket,
        FakeCopterConfig {
            link: None,
            key: signed.then_some(KEY),
            targets_to: None,
        },
    );

    let instance = format!("alloc{}{name}", std::process::id());
    let mut config = LinkConfig::new(Endpoint::UdpOut(address.to_string()));
    config.instance = instance.clone();
    config.signing = signed.then(|| Signing {
        key: SigningKey(KEY),
        link_id: 0,
        accept_unsigned: false,
    });
    let mut link = LinkLoop::start(config).unwrap();

    let ports = DaemonPorts::open(&instance);
    let (publisher, commands, states) = (&ports.setpoints, &ports.commands, &ports.states);
    let mut last: Option<VehicleStateMsg> = None;
    // The vehicle states the loop published since the last call (outside the count).
    let drain = |last: &mut Option<VehicleStateMsg>| {
        let mut n = 0;
        while let Some(s) = states.receive().unwrap() {
            *last = Some(*s.payload());
            n += 1;
        }
        n
    };

    let mut k = 0u64;
    let setpoint = |k: u64| {
        let mut sp = Setpoint::at_rest(k, 1, HOME, [k as f64 * 0.01, 0.0, 10.0], 0.0);
        sp.velocity_enu_mps = [0.5, 0.0, 0.0];
        sp.flags = setpoint_flags::LOOK_AT_VALID;
        sp.trigger_count = k; // one photo per setpoint
        sp.look_at_enu_m = [k as f64 * 0.2, 20.0, 0.0];
        sp
    };

    // Until the link is ready to engage (GUIDED, armed, in the air, EKF origin known),
    // then engaged and streaming: uncounted, first uses may allocate.
    let start = Instant::now();
    let mut engage_sent = false;
    loop {
        link.step(now_s(), false);
        drain(&mut last);
        let s = last.unwrap_or(VehicleStateMsg::unknown());
        if s.safety() == Some(SafetyState::Streaming) && s.setpoints_sent > 50 {
            break;
        }
        if !engage_sent && s.takeoff_complete == 1 && s.ekf_origin_age_s.is_finite() {
            let mut c = LinkCommand::new(1, CommandKind::Engage);
            c.session_id = 1;
            commands.send_copy(c).unwrap();
            engage_sent = true;
        }
        if engage_sent && s.safety() == Some(SafetyState::Engaged) || k > 0 {
            k += 1;
            publisher.send_copy(setpoint(k)).unwrap();
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the link never streamed: {s:?}"
        );
        std::thread::sleep(Duration::from_millis(2));
    }

    // The loop's counters as of now: step without a new setpoint until it publishes.
    let settle = |link: &mut LinkLoop, last: &mut Option<VehicleStateMsg>| loop {
        link.step(now_s(), false);
        if drain(last) > 0 {
            return last.unwrap();
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let sent_before = settle(&mut link, &mut last).setpoints_sent;
    let (mut quiet_steps, mut quiet_allocations) = (0u64, 0u64);
    let (mut publishing_steps, mut publishing_allocations) = (0u64, 0u64);
    for _ in 0..500 {
        k += 1;
        publisher.send_copy(setpoint(k)).unwrap();
        ALLOCATIONS.with(|a| a.set(0));
        COUNTING.with(|c| c.set(true));
        link.step(now_s(), false);
        COUNTING.with(|c| c.set(false));
        let allocations = ALLOCATIONS.with(Cell::get);
        let published = drain(&mut last);
        if published == 0 {
            quiet_steps += 1;
            quiet_allocations += allocations;
        } else {
            publishing_steps += 1;
            publishing_allocations += allocations;
            assert!(
                allocations <= published,
                "a step that published {published} vehicle states allocated {allocations} times"
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let s = settle(&mut link, &mut last);
    let seen = peer.seen.clone();
    drop(peer);

    assert_eq!(
        quiet_allocations, 0,
        "the {name} link loop allocated {quiet_allocations} times in {quiet_steps} steps that published no vehicle state"
    );
    assert!(
        quiet_steps >= 250,
        "most steps publish no vehicle state (25 Hz): {quiet_steps} of 500"
    );
    eprintln!(
        "{name}: {quiet_steps} quiet steps, {publishing_steps} publishing steps with {publishing_allocations} allocations"
    );
    // Every counted step forwarded its setpoint, and the autopilot decoded them, the ROIs
    // and the camera triggers, signed as configured.
    assert_eq!(s.safety(), Some(SafetyState::Streaming));
    assert_eq!(s.setpoints_sent - sent_before, 500, "{s:?}");
    assert!(
        seen.targets.load(Ordering::Relaxed) >= 500,
        "targets decoded: {}",
        seen.targets.load(Ordering::Relaxed)
    );
    assert!(
        seen.gimbal.load(Ordering::Relaxed) > 10,
        "gimbal commands: {}",
        seen.gimbal.load(Ordering::Relaxed)
    );
    assert!(
        seen.triggers.load(Ordering::Relaxed) > 100,
        "camera triggers: {}",
        seen.triggers.load(Ordering::Relaxed)
    );
    assert!(s.captures_taken > 100, "captures acknowledged: {s:?}");
    assert_eq!(seen.wrong_signing.load(Ordering::Relaxed), 0);
}
