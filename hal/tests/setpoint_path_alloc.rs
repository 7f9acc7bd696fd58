//! The link's setpoint path allocates nothing once warm. A global allocator counts the
//! allocations made on the test thread while it does, per setpoint, what the link's main
//! loop does: receive the iceoryx2 sample, validate it, step the safety machine, encode
//! SET_POSITION_TARGET_LOCAL_NED (and the gimbal ROI and camera trigger, and every tenth
//! round a position-only hold) and send them over UDP with rust-mavlink; apply a telemetry
//! frame and fill the vehicle state. The autopilot side (a plain socket) decodes what
//! arrived.
//!
//! Publishing on iceoryx2 0.10 (`loan_uninit` → `send`, which `send_copy` uses) allocates
//! one small block per sample: each loan wraps its chunk's state in an `Rc`
//! (`ChunkMutSharedState::new`, `SingleThreaded::new`). The link publishes the vehicle state
//! at 25 Hz, so that publish is counted apart and held to at most one per sample.

use hal::link::admission::{Admission, AdmissionConfig, AdmissionContext};
use hal::link::bus;
use hal::link::captures::Captures;
use hal::link::connection::{self, Endpoint, Signing, SigningKey};
use hal::link::safety::{Safety, SafetyConfig, SafetyInputs, SessionRequest, SetpointAction};
use hal::link::setpoint_writer::{AutopilotFrames, SetpointWriter, WriterConfig};
use hal::link::vehicle_state::VehicleState;
use hal::msg::{GeoOrigin, Setpoint, VehicleStateMsg, monotonic_now_ns, setpoint_flags};
use mavlink::dialects::ardupilotmega::{LOCAL_POSITION_NED_DATA, MavMessage};
use mavlink::{MavHeader, MavlinkReader};
use nalgebra::Vector3;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::net::UdpSocket;
use std::time::Duration;

/// Counts the allocations a thread makes while its [`COUNTING`] is set, in its own
/// [`ALLOCATIONS`] (tests run in parallel threads).
struct CountingAllocator;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    /// Allocations of the vehicle-state publish, kept apart from [`ALLOCATIONS`].
    static PUBLISH_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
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

const HOME: GeoOrigin = GeoOrigin {
    lat_deg: 37.4275,
    lon_deg: -122.1702,
    alt_amsl_m: 30.0,
};

#[test]
fn receive_encode_send_allocates_nothing_once_warm() {
    setpoint_path(None, "unsigned");
}

#[test]
fn signed_frames_allocate_nothing_either() {
    let signing = Signing {
        key: SigningKey([7; 32]),
        link_id: 0,
        accept_unsigned: false,
    };
    setpoint_path(Some(signing), "signed");
}

/// Runs 20 warm-up and 500 counted setpoints through the path, with `signing`.
fn setpoint_path(signing: Option<Signing>, name: &str) {
    let autopilot = UdpSocket::bind("127.0.0.1:0").unwrap();
    autopilot
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let address = autopilot.local_addr().unwrap();
    let conn = connection::open(&Endpoint::UdpOut(address.to_string()), signing.as_ref()).unwrap();

    let instance = format!("alloc{}{name}", std::process::id());
    let node = bus::node().unwrap();
    let service = bus::setpoint_service(&node, &instance).unwrap();
    let publisher = service.publisher_builder().create().unwrap();
    let subscriber = service.subscriber_builder().create().unwrap();
    let state_service = bus::vehicle_state_service(&node, &instance).unwrap();
    let state_publisher = state_service.publisher_builder().create().unwrap();
    let _state_subscriber = state_service.subscriber_builder().create().unwrap();
    let mut state = VehicleState::default();
    let mut state_msg = VehicleStateMsg::unknown();
    let position = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        x: 1.0,
        y: 2.0,
        z: -10.0,
        vx: 5.0,
        ..Default::default()
    });

    let mut writer = SetpointWriter::new(WriterConfig::default());
    let mut safety = Safety::new(SafetyConfig::default());
    let mut admission = Admission::new(AdmissionConfig::default());
    let mut captures = Captures::new(1.0);
    let inputs = |now_s: f64, request: Option<SessionRequest>| SafetyInputs {
        now_s,
        setpoint_age_s: Some(0.0),
        new_setpoint: request.is_none(),
        setpoint_hold: false,
        custom_mode: Some(hal::frames::CopterMode::Guided.custom_mode()),
        heartbeat_age_s: Some(0.0),
        speed_mps: 5.0,
        position_fresh: true,
        airborne: true,
        stop_requested: false,
        frame_ready: true,
        frame_changed: false,
        send_failed: false,
        request,
    };
    safety.step(&inputs(0.0, Some(SessionRequest::Engage { session: 1 })));
    assert_eq!(safety.session(), Some(1));
    let header = MavHeader {
        system_id: 1,
        component_id: 191,
        sequence: 0,
    };
    let vehicle = Vector3::new(0.0, 0.0, 10.0);
    let frames = AutopilotFrames {
        ekf_origin: Some(HOME),
        home: Some(HOME),
    };

    // One setpoint per round, as the link's main loop handles it; returns the frames sent.
    let mut round = |k: u64, counted: bool| -> u64 {
        let mut sp = Setpoint::at_rest(k, 1, HOME, [k as f64 * 0.1, 0.0, 10.0], 0.0);
        sp.velocity_enu_mps = [5.0, 0.0, 0.0];
        sp.flags = setpoint_flags::LOOK_AT_VALID;
        sp.trigger_count = k; // one photo per setpoint
        sp.look_at_enu_m = [k as f64, 20.0, 0.0];
        sp.stamp_ns = monotonic_now_ns();
        publisher.send_copy(sp).unwrap();

        COUNTING.with(|c| c.set(counted));
        let mut sent = 0;
        while let Some(sample) = subscriber.receive().unwrap() {
            let sp = *sample.payload();
            let now_s = k as f64 * 0.02;
            let cx = AdmissionContext {
                received_ns: monotonic_now_ns(),
                session: safety.session(),
                first_of_session: k == 1,
                last_trigger_count: captures.seen(),
                ekf_origin: Some(HOME),
                home: Some(HOME),
                vehicle_enu_m: Some(Vector3::new(0.0, 0.0, 10.0)),
            };
            admission.check(&sp, &cx).unwrap();
            captures.on_setpoint(sp.trigger_count);
            let o = safety.step(&inputs(now_s, None));
            assert_eq!(o.setpoint, SetpointAction::Forward);
            let target = writer
                .position_target(&sp, &frames, false, (now_s * 1e3) as u32)
                .unwrap();
            conn.send(&header, &target).unwrap();
            sent += 1;
            if let Some(roi) = writer.gimbal(now_s, &sp, &frames, &vehicle).unwrap() {
                conn.send(&header, &roi).unwrap();
                sent += 1;
            }
            while captures.take_due(now_s) {
                let trigger = writer.camera_trigger();
                conn.send(&header, &trigger).unwrap();
                sent += 1;
                captures.on_ack(true);
            }
            if k.is_multiple_of(10) {
                let hold = writer
                    .hold_at(&vehicle, 0.3, &frames, (now_s * 1e3) as u32)
                    .unwrap();
                conn.send(&header, &hold).unwrap();
                sent += 1;
            }
            state.apply(now_s, &position);
            state.fill(now_s, &mut state_msg);
            let before = ALLOCATIONS.with(Cell::get);
            state_publisher.send_copy(state_msg).unwrap();
            let after = ALLOCATIONS.with(Cell::get);
            ALLOCATIONS.with(|a| a.set(before));
            PUBLISH_ALLOCATIONS.with(|a| a.set(a.get() + after - before));
        }
        COUNTING.with(|c| c.set(false));
        sent
    };

    // What arrived is MAVLink the autopilot understands: every frame decodes as a position
    // target or a COMMAND_LONG (ROI, camera trigger). Read outside the counted part.
    let (mut targets, mut commands) = (0, 0);
    let mut buf = [0u8; 512];
    let signed = signing.is_some();
    let mut receive = |frames: u64| {
        for _ in 0..frames {
            let n = autopilot.recv(&mut buf).expect("a frame per send");
            // MAVLink 2 incompat_flags bit 0: the frame is signed.
            assert_eq!(buf[2] & 1 == 1, signed, "signature flag of {:?}", &buf[..n]);
            let mut reader = MavlinkReader::new(&buf[..n]);
            match reader.read_any_message::<MavMessage>() {
                Ok((_, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))) => targets += 1,
                Ok((_, MavMessage::COMMAND_LONG(_))) => commands += 1,
                other => panic!("unexpected frame {other:?}"),
            }
        }
    };

    // Warm-up: first uses may allocate (the frame link about home, lazy buffers).
    for k in 1..=20 {
        receive(round(k, false));
    }
    ALLOCATIONS.with(|a| a.set(0));
    PUBLISH_ALLOCATIONS.with(|a| a.set(0));
    for k in 21..=520 {
        let frames = round(k, true);
        receive(frames);
    }
    let allocations = ALLOCATIONS.with(Cell::get);
    assert_eq!(
        allocations, 0,
        "the {name} setpoint path allocated {allocations} times in 500 setpoints"
    );
    let publish = PUBLISH_ALLOCATIONS.with(Cell::get);
    assert!(
        publish <= 500,
        "the vehicle-state publish allocated {publish} times in 500 samples (iceoryx2 0.10: one each)"
    );
    assert_eq!(targets, 520 + 52, "520 setpoints and 52 holds");
    assert!(
        commands > 520,
        "ROI and camera-trigger commands: {commands}"
    );
}
