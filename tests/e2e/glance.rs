//! At a glance: the replay's layout opens on the Overview, checked with Rerun's own reader and
//! in the real web viewer (the pinned rerun-sdk serving the `.rrd`, headless Chromium with
//! SwiftShader); `live --serve-web` watched from a browser and stopped with Ctrl-C; the HTML
//! flight report parsed and rendered. Chromium comes from scripts/setup-test-tools.sh; without
//! it these tests fail.
//!
//! `QUADTWIN_SCREENSHOTS=docs/screenshots` keeps the screenshots (the README's).

use std::ffi::OsStr;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use quadtwin_test_support::{pytool_json, venv_tool};
use serde_json::Value;

use crate::live::{Proc, emulator};
use crate::support::{quadtwin_ok, read_json, root};

const DRONES: [&str; 4] = ["uav1", "uav2", "uav3", "uav4"];
/// The drones' colours as the sink draws them (Tableau 10), hex.
const DRONE_HEX: [&str; 4] = ["1f77b4", "ff7f0e", "2ca02c", "d62728"];

/// Where a screenshot goes: `QUADTWIN_SCREENSHOTS/<name>` or the test's temporary folder.
fn shot_path(dir: &Path, name: &str) -> PathBuf {
    match std::env::var_os("QUADTWIN_SCREENSHOTS") {
        Some(keep) => {
            let keep = root().join(keep);
            std::fs::create_dir_all(&keep).unwrap();
            keep.join(name)
        }
        None => dir.join(name),
    }
}

/// Opens `url` in headless Chromium until every colour shows (or `wait_s`); the tool's JSON.
fn browser_shot(url: &str, png: &Path, colors: &[&str], wait_s: u32, eval: Option<&str>) -> Value {
    let wait = wait_s.to_string();
    let colors = colors.join(",");
    let mut args: Vec<&OsStr> = vec![
        url.as_ref(),
        png.as_os_str(),
        "--wait-s".as_ref(),
        wait.as_ref(),
        "--size".as_ref(),
        "1400x800".as_ref(),
        "--until-colors".as_ref(),
        colors.as_ref(),
    ];
    if let Some(js) = eval {
        args.push(OsStr::new("--eval"));
        args.push(OsStr::new(js));
    }
    let shot = pytool_json("browser_shot.py", &args);
    assert!(png.exists(), "{shot}");
    shot
}

/// Two free consecutive TCP ports on loopback (a web port and its data port).
fn free_port_pair() -> u16 {
    loop {
        let a = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = a.local_addr().unwrap().port();
        if port < u16::MAX && TcpListener::bind(("127.0.0.1", port + 1)).is_ok() {
            return port;
        }
    }
}

/// The URL of a web viewer on `web_port` reading the gRPC server on `grpc_port`.
fn viewer_url(web_port: u16, grpc_port: u16) -> String {
    format!("http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy")
}

/// The pinned rerun-sdk serving a file to its web viewer, on loopback; killed when dropped.
struct RerunWeb(Child);

impl RerunWeb {
    fn serve(rrd: &Path, web_port: u16, grpc_port: u16) -> Self {
        let child = Command::new(venv_tool("rerun"))
            .args(["--bind", "127.0.0.1", "--port", &grpc_port.to_string()])
            .args(["--web-viewer", "--web-viewer-port", &web_port.to_string()])
            .arg(rrd)
            .env("BROWSER", "true") // it would open a browser: not here
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        wait_for_port(web_port);
        Self(child)
    }
}

impl Drop for RerunWeb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_for_port(port: u16) {
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    for _ in 0..300 {
        if TcpStream::connect_timeout(&addr, Duration::from_millis(100)).is_ok() {
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("nothing listens on {addr}");
}

/// The state a lane shows at `t` (Rerun's latest-at: at equal times the later row).
fn state_at(states: &[Value], t: f64) -> &str {
    let mut best: Option<(f64, &str)> = None;
    for s in states {
        let time = s["flight_time_s"].as_f64().unwrap();
        if time <= t && best.is_none_or(|(b, _)| time >= b) {
            best = Some((time, s["state"].as_str().unwrap()));
        }
    }
    best.map_or("none", |(_, s)| s)
}

#[test]
fn the_faulty_sample_opens_on_the_overview_with_uav2_and_uav4_deviated() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("faults.rrd");
    let report = dir.path().join("report.json");
    let html = dir.path().join("report.html");
    let flight = root().join("data/recordings/paper-circle-faults.mcap");
    quadtwin_ok(&[
        "replay",
        flight.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--html",
        html.to_str().unwrap(),
    ]);
    let report = read_json(&report);
    let deviations: Vec<&Value> = report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "deviation")
        .collect();
    let first = deviations
        .iter()
        .min_by(|a, b| {
            a["start_s"]
                .as_f64()
                .unwrap()
                .total_cmp(&b["start_s"].as_f64().unwrap())
        })
        .unwrap();

    // Read back with Rerun's own reader: the Overview first, the Drones tabs on the first
    // drone to deviate, the lanes of uav2 and uav4 deviated during their deviations only.
    let summary = pytool_json("rrd_summary.py", &[rrd.as_os_str()]);
    let blueprint = summary["blueprints"].as_array().unwrap().last().unwrap();
    let right = &blueprint["root"]["children"][1];
    let tabs: Vec<&str> = right["children"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(tabs, ["Overview", "Drones", "Formation"]);
    assert_eq!(
        right["active_tab"],
        Value::Null,
        "the first tab, the Overview"
    );
    let drones = &right["children"][1];
    let open = drones["active_tab"].as_u64().unwrap() as usize;
    assert_eq!(DRONES[open], first["drone"], "{drones}");
    let entities = &summary["recordings"][0]["entities"];
    for d in DRONES {
        let states = entities[format!("/overview/deviation/{d}")]["states"]
            .as_array()
            .unwrap();
        let mine: Vec<&&Value> = deviations.iter().filter(|e| e["drone"] == d).collect();
        assert_eq!(!mine.is_empty(), d == "uav2" || d == "uav4", "{d}");
        for e in &mine {
            let (start, end) = (e["start_s"].as_f64().unwrap(), e["end_s"].as_f64().unwrap());
            assert_eq!(
                state_at(states, (start + end) / 2.0),
                "deviated",
                "{d}: {states:?}"
            );
        }
        let deviated_ever = states.iter().any(|s| s["state"] == "deviated");
        assert_eq!(deviated_ever, !mine.is_empty(), "{d}: {states:?}");
        assert_eq!(state_at(states, 0.0), "healthy", "{d}");
    }
    let status = entities["/overview/status"]["text_document"]
        .as_str()
        .unwrap();
    for (d, line_has) in [
        ("uav1", "healthy"),
        ("uav2", "**deviated**"),
        ("uav3", "external force"),
        ("uav4", "**deviated**"),
    ] {
        let line = status
            .lines()
            .find(|l| l.starts_with(&format!("- **{d}**")))
            .unwrap_or_else(|| panic!("{d} missing: {status}"));
        assert!(line.contains(line_has), "{line}");
    }

    // In the real web viewer: every drone's colour shows. (The lanes' crimson is not asserted:
    // the StateTimeline lanes are tall and the deviated ones fall below the first screen.)
    let (web, grpc) = {
        let p = free_port_pair();
        (p, p + 1)
    };
    let server = RerunWeb::serve(&rrd, web, grpc);
    let png = shot_path(dir.path(), "overview.png");
    let shot = browser_shot(&viewer_url(web, grpc), &png, &DRONE_HEX, 150, None);
    drop(server);
    assert_eq!(shot["ok"], true, "{shot}");
    assert!(shot["distinct_colors"].as_u64().unwrap() > 50, "{shot}");

    // The HTML report of the same flight renders, its summary table on screen.
    let png = shot_path(dir.path(), "report.png");
    let url = format!("file://{}", html.display());
    let js = "JSON.stringify({rows: document.querySelectorAll('#summary tr').length, \
              top: document.querySelector('#summary').getBoundingClientRect().top, \
              svgs: document.querySelectorAll('svg').length})";
    // The deviated drones' rows are shaded: the table is drawn.
    let shot = browser_shot(&url, &png, &["fde4e4"], 20, Some(js));
    assert_eq!(shot["ok"], true, "{shot}");
    let page: Value = serde_json::from_str(shot["eval"].as_str().unwrap()).unwrap();
    assert_eq!(page["rows"], 5, "a header and four drones: {page}");
    assert!(
        page["top"].as_f64().unwrap() < 800.0,
        "the table is on the first screen: {page}"
    );
    assert!(page["svgs"].as_u64().unwrap() >= 2 * 4, "{page}");
}

#[test]
fn the_html_report_of_each_sample_is_one_self_contained_file_with_a_plot_per_drone() {
    let dir = tempfile::tempdir().unwrap();
    for sample in ["paper-circle", "paper-circle-faults"] {
        let flight = root().join(format!("data/recordings/{sample}.mcap"));
        let html = dir.path().join(format!("{sample}.html"));
        let report = dir.path().join(format!("{sample}.json"));
        quadtwin_ok(&[
            "replay",
            flight.to_str().unwrap(),
            "--html",
            html.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
        ]);
        let report = read_json(&report);
        // Parsed by Python's HTML parser (scripts/pytools/html_summary.py).
        let page = pytool_json("html_summary.py", &[html.as_os_str()]);
        assert_eq!(page["errors"], serde_json::json!([]), "{sample}: {page}");
        assert_eq!(
            page["external_refs"],
            serde_json::json!([]),
            "{sample}: {page}"
        );
        assert_eq!(page["scripts"], 0, "{sample}");
        assert_eq!(
            page["tables"]["summary"],
            1 + DRONES.len() as u64,
            "{sample}: {page}"
        );
        let events = report["events"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["detail"] != "dropout")
            .count() as u64;
        assert_eq!(page["tables"]["events"], 1 + events, "{sample}: {page}");
        for d in DRONES {
            assert_eq!(
                page["figures"]["attitude"][d], 2,
                "{sample} {d}: pitch and roll"
            );
            let alerts = report["events"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|e| e["drone"] == d && e["kind"] != "mocap")
                .count()
                .clamp(1, 6) as u64;
            assert_eq!(
                page["figures"]["residual"][d], alerts,
                "{sample} {d}: {page}"
            );
        }
        let deviated = report["drones"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| d["deviations"].as_u64().unwrap() > 0)
            .count() as u64;
        assert_eq!(page["deviated_rows"]["summary"], deviated, "{sample}");
    }
}

#[test]
fn live_serve_web_streams_the_session_to_a_browser_and_ctrl_c_stops_it() {
    let dir = tempfile::tempdir().unwrap();
    let (emu, port) = emulator("paper-circle-faults.toml", &["--speed", "2"]);
    let web = free_port_pair();
    let mut live = Proc::spawn(&[
        "live",
        "--command-port",
        &port.to_string(),
        "--serve-web",
        "--web-port",
        &web.to_string(),
    ]);
    let line = live.wait_for_line("web viewer: ");
    let url = line.trim().strip_prefix("web viewer: ").unwrap().to_owned();
    assert_eq!(
        url,
        viewer_url(web, web + 1),
        "bound to loopback by default"
    );

    // The page gets the session: the drones' colours show (nothing is drawn without data).
    let png = shot_path(dir.path(), "live.png");
    let shot = browser_shot(&url, &png, &DRONE_HEX, 150, None);
    assert_eq!(shot["ok"], true, "{shot}");

    live.signal("INT");
    let (ok, stdout, stderr) = live.finish(Duration::from_secs(30));
    assert!(ok, "{stdout}\n{stderr}");
    drop(emu);
    for p in [web, web + 1] {
        let addr = SocketAddr::from(([127, 0, 0, 1], p));
        assert!(
            TcpStream::connect_timeout(&addr, Duration::from_millis(300)).is_err(),
            "{addr} still served after Ctrl-C"
        );
    }
}
