mod scan_scenes;
use planner_core::scan::{ScanSettings, plan_scan};
#[test]
#[ignore]
fn timing() {
    let b = scan_scenes::barn(960.0);
    let settings = ScanSettings { threads: 1, ..ScanSettings::default() };
    let t = std::time::Instant::now();
    let out = plan_scan(&b.problem, &b.scene, &settings).unwrap();
    eprintln!("total {:?} {:?}\nflight {:?}", t.elapsed(), out.stage_ms, out.flight);
}
