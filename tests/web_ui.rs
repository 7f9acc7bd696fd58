//! The operator web UI end to end: the real `flightd sim`, `flightd link` and `flightd
//! daemon` on localhost, and the page in headless Chromium driven by playwright-core
//! (`web/tests/ui.mjs`): log in, a bad file refused with its field named, a Horus shot
//! dropped, planned and retimed (plots with limit lines), flown, the vehicle seen moving,
//! a full stop and the vehicle at rest, a scan planned and previewed with its coverage
//! heat map, a mission deleted, and the full-stop control on a 390×844 screen.
//! Screenshots go to `target/web-ui-screenshots/`.
//!
//! And the exports (KML parsed as XML, GeoJSON, CSV) and the page's routes over HTTP.
//!
//! Needs Debian's `chromium` and `web/node_modules` (`scripts/install-deps`, `npm ci` in
//! `web/`): without them the test fails saying so, it is never skipped.

mod flight_support;

use flight_support::*;
use planner_core::geo::{Geodetic, LocalFrame};
use planner_core::mission::{Mission, VehiclePresets, parse_mission};
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The shot flown: retimed (progress curve; as designed it breaks the speed limit), 39 s,
/// its first pose 19 m above the ground: long enough that the page's pause, resume and
/// stop come well inside it however slowly a loaded machine runs the browser.
const SHOT: &str = "MISSIONPLANNER_Shot3.json";
const CHROMIUM: &str = "/usr/bin/chromium";

/// Fails, naming what to run, when the browser or the npm packages are missing.
fn require_browser() {
    assert!(
        Path::new(CHROMIUM).is_file(),
        "{CHROMIUM} is missing: run scripts/install-deps (as root; it installs Debian's chromium)"
    );
    let pw = repo().join("web/node_modules/playwright-core");
    assert!(
        pw.is_dir(),
        "{} is missing: run `npm ci` in web/ (scripts/install-deps and .ci/run do it)",
        pw.display()
    );
    let node = Command::new("node").arg("--version").output();
    assert!(
        node.is_ok_and(|o| o.status.success()),
        "node is missing: install Node.js 20 (see ../shared/STACK.md)"
    );
}

/// Home of the sim for a shot: on the ground below its first pose, as `flightd demo --fly`
/// puts it (the ground at the origin's height, or at the lowest look-at point).
fn home_below_first_pose(shot: &Path) -> Geodetic {
    let text = std::fs::read_to_string(shot).unwrap();
    let Mission::Shot(m) = parse_mission(&text, &VehiclePresets::builtin()).unwrap() else {
        panic!("{} is not a shot", shot.display())
    };
    let origin = m.origin.expect("a Horus shot has an origin");
    let ground_z = m.keyframes.iter().map(|k| k.look_at.z).fold(0.0, f64::min);
    let first = m.keyframes[0].look_from;
    let g = LocalFrame::new(origin)
        .unwrap()
        .to_geodetic(&nalgebra::Vector3::new(first.x, first.y, ground_z));
    Geodetic::new(g.lat_deg, g.lon_deg, origin.alt_m + ground_z)
}

/// Where the test's screenshots go.
fn screenshots() -> PathBuf {
    let d = repo().join("target/web-ui-screenshots");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `node web/tests/ui.mjs` with `env`, killing it after `limit`; its JSON line.
fn run_browser_script(env: &[(&str, String)], limit: Duration) -> Value {
    let mut cmd = Command::new("node");
    cmd.arg(repo().join("web/tests/ui.mjs"))
        .current_dir(repo().join("web"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("node starts");
    let deadline = Instant::now() + limit;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            let mut err = String::new();
            let _ = child.stderr.take().unwrap().read_to_string(&mut err);
            panic!(
                "the browser script ran over {} s; the steps it finished (stderr):\n{err}",
                limit.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let (mut out, mut err) = (String::new(), String::new());
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let line = out.lines().last().unwrap_or_default();
    let v: Value = serde_json::from_str(line)
        .unwrap_or_else(|e| panic!("the script printed no JSON ({e}, {status}): {out}\n{err}"));
    assert!(
        status.success() && v["ok"] == true,
        "the browser test failed ({status}): {}\nstderr: {err}",
        serde_json::to_string_pretty(&v).unwrap()
    );
    v
}

#[test]
fn an_operator_uploads_plans_flies_and_stops_a_shot_in_the_browser() {
    require_browser();
    let started = Instant::now();
    let shot = horus(SHOT);
    let stack = Stack::start("webui", home_below_first_pose(&shot), &[], "");
    stack.wait_link_ready();
    // A mission the daemon refuses: a keyframe time that is not a number.
    let bad = stack.dir.join("bad-mission.json");
    let example = std::fs::read_to_string(repo().join("examples/shots/tower-orbit.json")).unwrap();
    std::fs::write(&bad, example.replacen("\"t\": 5.0", "\"t\": \"five\"", 1)).unwrap();
    let report = run_browser_script(
        &[
            ("FLIGHTD_URL", stack.daemon.url.clone()),
            ("FLIGHTD_TOKEN", stack.daemon.token.clone()),
            ("SHOT", shot.display().to_string()),
            ("BAD", bad.display().to_string()),
            (
                "SCAN",
                repo()
                    .join("examples/scans/shed-scan.json")
                    .display()
                    .to_string(),
            ),
            (
                "SCENE",
                repo()
                    .join("examples/scenes/shed-coarse.obj")
                    .display()
                    .to_string(),
            ),
            ("SCREENSHOTS", screenshots().display().to_string()),
            ("CHROMIUM", CHROMIUM.into()),
        ],
        // A hang guard, not a speed check: 72–104 s on a quiet machine, over 240 s under
        // a build on both cores.
        Duration::from_secs(600),
    );
    eprintln!("browser: {report}");
    assert!(
        report["heatmap"].as_u64().is_some_and(|n| n > 0),
        "no coverage heat map: {report}"
    );
    assert!(
        report["badText"]
            .as_str()
            .unwrap()
            .contains("keyframes[1].t"),
        "{report}"
    );
    // The daemon agrees with what the page showed: one mission (the bad file changed
    // nothing), the flight stopped on its path, and the vehicle at rest near it.
    let missions = stack.daemon.req("GET", "/missions", None).json();
    let list = missions["missions"].as_array().unwrap();
    assert_eq!(list.len(), 1, "{missions}");
    assert_eq!(list[0]["format"], "horus-shot");
    let f = stack.flight();
    assert_eq!(f["phase"], "stopped", "{f}");
    let v = stack.daemon.req("GET", "/vehicle", None).json();
    let speed = v["speed_horizontal_mps"]
        .as_f64()
        .unwrap()
        .hypot(v["speed_vertical_mps"].as_f64().unwrap());
    assert!(speed < 0.3, "{v}");
    let p: [f64; 3] = serde_json::from_value(v["position_plan_m"].clone()).unwrap();
    let (plan_id, path) = (
        f["plan_id"].as_str().unwrap(),
        stack.daemon.req(
            "GET",
            &format!("/plans/{}/path", f["plan_id"].as_str().unwrap()),
            None,
        ),
    );
    let path = planner_core::flight_path::FlightPath::from_json(&path.text()).unwrap();
    assert!(
        distance_to_path(&path, p) < 2.0,
        "stopped {} m from the path of {plan_id}",
        distance_to_path(&path, p)
    );
    for shot in [
        "01-login",
        "02-bad-file",
        "03-plots",
        "04-top-view",
        "04b-side-view",
        "05-3d-view",
        "06-flying",
        "07-stopped",
        "08-phone",
    ] {
        assert!(
            screenshots().join(format!("{shot}.png")).is_file(),
            "{shot}"
        );
    }
    eprintln!(
        "web UI test: {:.1} s wall time in all",
        started.elapsed().as_secs_f64()
    );
}

/// A daemon alone (no link needed to plan), with the example orbit planned with samples.
fn planned_orbit(dir: &Path, doc: &str) -> (Daemon, String) {
    write_config(dir);
    let d = Daemon::start(dir);
    let m = d.req("POST", "/missions", Some(doc.as_bytes()));
    assert!(m.status == 201 || m.status == 200, "{}", m.text());
    let id = m.json()["id"].as_str().unwrap().to_string();
    let job = d
        .req(
            "POST",
            &format!("/missions/{id}/plan"),
            Some(br#"{"samples": true}"#),
        )
        .json();
    let j = d.wait_job(job["id"].as_u64().unwrap());
    assert_eq!(j["state"], "done", "{j}");
    let plan = j["plan_id"].as_str().unwrap().to_string();
    (d, plan)
}

fn write_config(dir: &Path) {
    std::fs::write(
        dir.join("flightd.toml"),
        format!(
            "[store]\ndir = \"store\"\n\n[api]\nbind = \"127.0.0.1:0\"\ntoken_file = \"token\"\n\n[link]\ninstance = \"tw{}\"\n",
            std::process::id()
        ),
    )
    .unwrap();
}

/// A KML text read by an XML parser: the name of every element (as written, with its
/// namespace prefix) and the text inside each element that has some.
struct Xml {
    elements: Vec<String>,
    texts: Vec<(String, String)>,
}

impl Xml {
    fn parse(text: &str) -> Xml {
        use quick_xml::events::Event;
        let mut reader = quick_xml::Reader::from_str(text);
        let (mut elements, mut texts, mut open) = (Vec::new(), Vec::new(), Vec::<String>::new());
        let name = |n: quick_xml::name::QName| String::from_utf8(n.as_ref().to_vec()).unwrap();
        loop {
            match reader.read_event().expect("well-formed XML") {
                Event::Start(e) => {
                    elements.push(name(e.name()));
                    open.push(name(e.name()));
                }
                Event::Empty(e) => elements.push(name(e.name())),
                Event::Text(t) => {
                    let t = t.decode().unwrap().trim().to_string();
                    if let (Some(parent), false) = (open.last(), t.is_empty()) {
                        texts.push((parent.clone(), t));
                    }
                }
                Event::End(e) => assert_eq!(open.pop(), Some(name(e.name())), "balanced tags"),
                Event::Eof => break,
                _ => {}
            }
        }
        assert!(open.is_empty(), "every element is closed");
        Xml { elements, texts }
    }

    fn count(&self, element: &str) -> usize {
        self.elements.iter().filter(|n| *n == element).count()
    }

    fn texts_of<'a>(&'a self, element: &'a str) -> impl Iterator<Item = &'a str> + 'a {
        self.texts
            .iter()
            .filter(move |(n, _)| n == element)
            .map(|(_, t)| t.as_str())
    }
}

#[test]
fn a_plan_exports_as_kml_geojson_and_csv_and_the_page_is_served() {
    let dir = test_dir("exports");
    let orbit = std::fs::read_to_string(repo().join("examples/shots/tower-orbit.json")).unwrap();
    let (d, plan) = planned_orbit(&dir, &orbit);
    let samples = d.req("GET", &format!("/plans/{plan}/samples"), None).json();
    let n = samples["samples"].as_array().unwrap().len();
    let path = planner_core::flight_path::FlightPath::from_json(
        &d.req("GET", &format!("/plans/{plan}/path"), None).text(),
    )
    .unwrap();

    // Every export needs the token.
    for kind in ["kml", "geojson", "csv", "odm-geo.txt", "colmap-images.txt"] {
        let r = d.req_anon("GET", &format!("/plans/{plan}/export.{kind}"));
        assert_eq!(r.status, 401, "{kind}: {}", r.text());
    }

    // KML: a tour of cameras every 0.5 s and the two paths, parsed as XML.
    let r = d.req("GET", &format!("/plans/{plan}/export.kml"), None);
    assert_eq!(r.status, 200, "{}", r.text());
    let kml = r.text();
    assert!(kml.contains("xmlns=\"http://www.opengis.net/kml/2.2\""));
    let xml = Xml::parse(&kml);
    assert_eq!(xml.elements[0], "kml");
    assert_eq!(xml.count("Document"), 1);
    assert_eq!(xml.count("gx:Tour"), 1);
    assert_eq!(xml.count("gx:Playlist"), 1);
    let tour_poses = (path.duration_s() / 0.5).ceil() as usize + 1;
    for e in [
        "gx:FlyTo",
        "Camera",
        "longitude",
        "latitude",
        "altitude",
        "heading",
        "tilt",
    ] {
        assert_eq!(xml.count(e), tour_poses, "{e}");
    }
    assert_eq!(
        xml.count("LineString"),
        2,
        "the look-from and look-at lines"
    );
    assert_eq!(xml.count("Placemark"), 2);
    let lat: Vec<f64> = xml
        .texts_of("latitude")
        .map(|t| t.parse().unwrap())
        .collect();
    assert_eq!(lat.len(), tour_poses);
    assert!(
        lat.iter().all(|l| (l - 37.4275).abs() < 0.01),
        "near the origin"
    );
    for t in xml.texts_of("coordinates") {
        for c in t.split_whitespace() {
            let v: Vec<f64> = c.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(v.len(), 3, "{c}");
            assert!(
                (v[0] + 122.17).abs() < 0.01 && (v[1] - 37.4275).abs() < 0.01,
                "{c}"
            );
        }
    }

    // GeoJSON: a FeatureCollection of two LineStrings of [lon, lat, alt].
    let r = d.req("GET", &format!("/plans/{plan}/export.geojson"), None);
    assert_eq!(r.status, 200, "{}", r.text());
    let g = r.json();
    assert_eq!(g["type"], "FeatureCollection");
    let features = g["features"].as_array().unwrap();
    assert_eq!(features.len(), 2, "no images in a shot");
    for (f, role) in features.iter().zip(["look-from", "look-at"]) {
        assert_eq!(f["type"], "Feature");
        assert_eq!(f["properties"]["role"], role);
        assert_eq!(f["geometry"]["type"], "LineString");
        let coords = f["geometry"]["coordinates"].as_array().unwrap();
        assert!(coords.len() >= 2);
        for c in coords {
            let c = c.as_array().unwrap();
            assert_eq!(c.len(), 3);
            let (lon, lat) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
            assert!((-180.0..=180.0).contains(&lon) && (-90.0..=90.0).contains(&lat));
            assert!((lon + 122.17).abs() < 0.01 && (lat - 37.4275).abs() < 0.01);
        }
    }

    // CSV: a header and one row per sample of the report.
    let r = d.req("GET", &format!("/plans/{plan}/export.csv"), None);
    assert_eq!(r.status, 200, "{}", r.text());
    let csv = r.text();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), n + 1);
    let header: Vec<&str> = lines[0].split(',').collect();
    assert_eq!(header[0], "t_s");
    for l in &lines[1..] {
        let cells: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(cells.len(), header.len());
    }

    // A shot takes no images: the image poses are refused, saying why.
    let r = d.req("GET", &format!("/plans/{plan}/export.odm-geo.txt"), None);
    assert_eq!(r.status, 404);
    assert_eq!(r.json()["error"], "no-images");

    // A mission without an origin: the geographic exports ask for one.
    let local = orbit.replace(
        "\"origin\": {\"lat\": 37.427475, \"lon\": -122.170251, \"alt_amsl\": 32.0},\n",
        "",
    );
    assert!(!local.contains("origin"));
    let (d2, plan2) = planned_orbit(&test_dir("exports-local"), &local);
    let r = d2.req("GET", &format!("/plans/{plan2}/export.kml"), None);
    assert_eq!(r.status, 400, "{}", r.text());
    assert_eq!(r.json()["path"], "origin");
    let r = d2.req(
        "GET",
        &format!("/plans/{plan2}/export.geojson?origin=37.4,-122.1,10"),
        None,
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let r = d2.req(
        "GET",
        &format!("/plans/{plan2}/export.kml?origin=95,0,0"),
        None,
    );
    assert_eq!(r.status, 400);
    assert!(r.json()["message"].as_str().unwrap().contains("latitude"));

    // What the page draws besides the plan: a shot's keyframes in its local frame, and a
    // scene's mesh as uploaded.
    let mission_id = d.req("GET", "/missions", None).json()["missions"][0]["id"]
        .as_str()
        .unwrap()
        .to_string();
    let m = d
        .req("GET", &format!("/missions/{mission_id}"), None)
        .json();
    let kf = m["keyframes"].as_array().unwrap();
    assert_eq!(kf.len(), 5, "{m}");
    assert_eq!(kf[0]["look_from"], serde_json::json!([30.0, 0.0, 30.0]));
    assert_eq!(kf[4]["look_at"], serde_json::json!([0.0, 0.0, 28.0]));
    let obj = std::fs::read(repo().join("examples/scenes/shed-coarse.obj")).unwrap();
    let scene = d.req("POST", "/scenes?name=shed", Some(&obj)).json();
    let sid = scene["id"].as_str().unwrap();
    let r = d.req("GET", &format!("/scenes/{sid}/data"), None);
    assert_eq!(r.status, 200);
    assert_eq!(r.body, obj);
    assert_eq!(
        d.req_anon("GET", &format!("/scenes/{sid}/data")).status,
        401
    );

    // The page: served without the token (it holds no data), the data only with it.
    let page = d.req_anon("GET", "/");
    assert_eq!(page.status, 200);
    let html = page.text();
    assert!(html.contains("id=\"full-stop\""), "{html}");
    let script = html
        .split("src=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("the page names its script");
    assert!(script.starts_with("/assets/"), "{script}");
    let js = d.req_anon("GET", script);
    assert_eq!(js.status, 200);
    assert!(js.text().len() > 1000);
    assert_eq!(d.req_anon("GET", "/assets/nothing.js").status, 404);
    assert_eq!(d.req_anon("GET", "/missions").status, 401);
    assert_eq!(d.req_anon("GET", "/vehicle").status, 401);
    let _ = std::fs::remove_dir_all(&dir);
}
