//! At a glance: the replay's layout opens on the Overview, checked with Rerun's own reader and
//! in the real web viewer (the pinned rerun-sdk serving the `.rrd`, headless Chromium with
//! SwiftShader); `live --serve-web` watched from a browser and stopped with Ctrl-C; the HTML
//! flight report parsed and rendered. Chromium comes from scripts/setup-test-tools.sh; without
//! it these tests fail. One Chromium serves every screenshot, one replay of the faulty sample
//! every test that reads it.
//!
//! `QUADTWIN_SCREENSHOTS=docs/screenshots` keeps the screenshots (the README's).

use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, OnceLock};
use std::time::Duration;

use quadtwin_test_support::{pytool_json, venv_tool};
use serde_json::Value;

use crate::live::{Proc, emulator};
use crate::support::{events_of_kind, python, quadtwin_ok, read_json, root};

const DRONES: [&str; 4] = ["uav1", "uav2", "uav3", "uav4"];
/// The drones' colours as the sink draws them (Tableau 10), hex.
const DRONE_HEX: [&str; 4] = ["1f77b4", "ff7f0e", "2ca02c", "d62728"];
/// The browser window: a usual laptop screen.
const SCREEN: &str = "1600x900";
/// Where the Overview's Deviations plot is on that screen, px (x0, y0, x1, y1): the right half,
/// below the status text (the layout's shares, see `quadtwin_blueprints::layout_with`).
const DEVIATIONS_PX: &str = "810,250,1590,400";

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

/// The DevTools port of the one headless Chromium of this test binary (`browser_shot.py
/// --serve`), started on first use. It stops when this process ends: its standard input, held
/// here, closes then.
fn browser_port() -> u16 {
    static BROWSER: OnceLock<(Mutex<Child>, u16)> = OnceLock::new();
    BROWSER
        .get_or_init(|| {
            let mut child = Command::new(python())
                .arg(root().join("scripts/pytools/browser_shot.py"))
                .args(["--serve", "--size", SCREEN])
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .spawn()
                .unwrap();
            let mut line = String::new();
            BufReader::new(child.stdout.take().unwrap())
                .read_line(&mut line)
                .unwrap();
            let started: Value = serde_json::from_str(&line)
                .unwrap_or_else(|e| panic!("browser_shot.py --serve: {e}: {line:?}"));
            let port = started["port"].as_u64().unwrap() as u16;
            (Mutex::new(child), port)
        })
        .1
}

/// What a screenshot waits for.
struct Want<'a> {
    /// These colours, each on at least `min_pixels` pixels…
    colors: &'a [&'a str],
    /// Colours only counted.
    also: &'a [&'a str],
    min_pixels: u32,
    /// …inside this box (`x0,y0,x1,y1`), else anywhere.
    region: Option<&'a str>,
}

/// Opens `url` in the shared Chromium until `want` shows (or `wait_s`); the tool's JSON.
fn browser_shot(url: &str, png: &Path, want: &Want<'_>, wait_s: u32, eval: Option<&str>) -> Value {
    let wait = wait_s.to_string();
    let colors = want.colors.join(",");
    let min = want.min_pixels.to_string();
    let port = browser_port().to_string();
    let mut args: Vec<&OsStr> = vec![
        url.as_ref(),
        png.as_os_str(),
        "--port".as_ref(),
        port.as_ref(),
        "--wait-s".as_ref(),
        wait.as_ref(),
        "--every-s".as_ref(),
        "1".as_ref(),
        "--size".as_ref(),
        SCREEN.as_ref(),
        "--until-colors".as_ref(),
        colors.as_ref(),
        "--min-pixels".as_ref(),
        min.as_ref(),
    ];
    let also = want.also.join(",");
    if !also.is_empty() {
        args.push(OsStr::new("--count-colors"));
        args.push(OsStr::new(&also));
    }
    if let Some(region) = want.region {
        args.push(OsStr::new("--region"));
        args.push(OsStr::new(region));
    }
    if let Some(js) = eval {
        args.push(OsStr::new("--eval"));
        args.push(OsStr::new(js));
    }
    // One tab at a time: two web viewers compiling their Wasm at once under SwiftShader on a
    // busy machine starve each other (a viewer then gives up on its data and shows its start
    // page).
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
    let _turn = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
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

/// The pinned rerun-sdk serving a file to its web viewer, on loopback. The `rerun` of the venv
/// is a Python wrapper that runs the real server as its child: both run in a process group of
/// their own, which is killed when this is dropped (only what this started).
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
            .process_group(0)
            .spawn()
            .unwrap();
        let server = Self(child);
        wait_for_port(web_port);
        server
    }
}

impl Drop for RerunWeb {
    fn drop(&mut self) {
        // The group's id is the wrapper's pid (process_group(0)).
        let _ = Command::new("kill")
            .args(["-s", "KILL", "--", &format!("-{}", self.0.id())])
            .status();
        let _ = self.0.wait();
    }
}

/// The local addresses of the TCP sockets listening on `port` (Linux's /proc/net/tcp{,6}: a
/// server bound to 0.0.0.0 or :: shows as such).
fn listening_on(port: u16) -> Vec<String> {
    let mut found = Vec::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let text = std::fs::read_to_string(table).unwrap_or_default();
        for line in text.lines().skip(1) {
            let fields: Vec<&str> = line.split_whitespace().collect();
            let (Some(local), Some(&"0A")) = (fields.get(1), fields.get(3)) else {
                continue; // not LISTEN
            };
            let Some((addr, p)) = local.split_once(':') else {
                continue;
            };
            if u16::from_str_radix(p, 16).ok() != Some(port) {
                continue;
            }
            found.push(match addr.len() {
                8 => {
                    let v = u32::from_str_radix(addr, 16).unwrap();
                    std::net::Ipv4Addr::from(v.swap_bytes()).to_string()
                }
                _ => format!("[{addr}]"),
            });
        }
    }
    found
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

/// The faulty sample replayed once with `--save`, `--report` and `--html`, for every test here.
struct FaultyReplay {
    dir: tempfile::TempDir,
    rrd: PathBuf,
    html: PathBuf,
    report: Value,
}

fn faulty_replay() -> &'static FaultyReplay {
    static REPLAY: OnceLock<FaultyReplay> = OnceLock::new();
    REPLAY.get_or_init(|| {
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
        FaultyReplay {
            dir,
            rrd,
            html,
            report,
        }
    })
}

/// Whether a lane has a point within one bar step (10 ms) of `t` at `level`.
fn lane_has(points: &[Value], t: f64, level: f64) -> bool {
    points.iter().any(|p| {
        (p[0].as_f64().unwrap() - t).abs() <= 0.0101
            && (p[1].as_f64().unwrap() - level).abs() < 1e-9
    })
}

#[test]
fn the_faulty_sample_opens_on_the_overview_with_uav2_and_uav4_deviated() {
    let replay = faulty_replay();
    let deviations = events_of_kind(&replay.report, "deviation");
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
    // drone to deviate; the lanes of uav2 and uav4 with a bar over each of their deviations,
    // none on the others; the not-judged spans grey on every lane.
    let summary = pytool_json("rrd_summary.py", &[replay.rrd.as_os_str()]);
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
    let empty = Vec::new();
    for (i, d) in DRONES.iter().enumerate() {
        let level = (DRONES.len() - i) as f64;
        let points = entities[format!("/overview/deviation/{d}")]["points"]
            .as_array()
            .unwrap_or(&empty);
        let mine: Vec<&&Value> = deviations.iter().filter(|e| e["drone"] == *d).collect();
        assert_eq!(!mine.is_empty(), *d == "uav2" || *d == "uav4", "{d}");
        assert_eq!(points.is_empty(), mine.is_empty(), "{d}");
        for e in &mine {
            let (start, end) = (e["start_s"].as_f64().unwrap(), e["end_s"].as_f64().unwrap());
            for t in [start, (start + end) / 2.0, end] {
                assert!(lane_has(points, t, level), "{d} at {t} s: {e}");
            }
        }
        // Nothing outside the deviations.
        for p in points {
            let t = p[0].as_f64().unwrap();
            assert!(
                mine.iter()
                    .any(|e| e["start_s"].as_f64().unwrap() - 1e-9 <= t
                        && t <= e["end_s"].as_f64().unwrap() + 1e-9),
                "{d}: a point at {t} s outside its deviations"
            );
        }
    }
    let not_judged = entities["/overview/deviation/not_judged"]["points"]
        .as_array()
        .unwrap();
    for (i, d) in DRONES.iter().enumerate() {
        // Every drone: the twin converging at the start, uav2's tracking loss at 27 s.
        let level = (DRONES.len() - i) as f64;
        for t in [0.0, 0.25, 27.5] {
            assert!(lane_has(not_judged, t, level), "{d} not judged at {t} s");
        }
        assert!(!lane_has(not_judged, 10.0, level), "{d} judged at 10 s");
    }
    let status = entities["/overview/status"]["text_document"]
        .as_str()
        .unwrap();
    for (d, line_has) in [
        ("uav1", "healthy"),
        (
            "uav2",
            "**deviated** from 14.05 s to 17.08 s (2 deviations)",
        ),
        ("uav3", "external force from 23.49 s to 24.75 s"),
        (
            "uav4",
            "**deviated** from 19.33 s to 22.00 s (7 deviations)",
        ),
    ] {
        let line = status
            .lines()
            .find(|l| l.starts_with(&format!("- **{d}**")))
            .unwrap_or_else(|| panic!("{d} missing: {status}"));
        assert!(line.contains(line_has), "{line}");
    }
    let judging = entities["/events/judging"]["text_log"].as_array().unwrap();
    assert!(
        judging
            .iter()
            .any(|e| e["text"] == "uav1: not judged from here (input of uav2 missing)"),
        "{judging:?}"
    );

    // In the real web viewer, on the first screen (1600×900): the Deviations plot shows the bars
    // of uav2 and uav4 (orange and red on at least 300 pixels each there: uav2's 3 s bar and
    // uav4's bars are ~650 and ~450, a legend dot ~40) and nothing of uav1 and uav3 (no bar, so
    // no legend entry either).
    let (web, grpc) = {
        let p = free_port_pair();
        (p, p + 1)
    };
    let server = RerunWeb::serve(&replay.rrd, web, grpc);
    let png = shot_path(replay.dir.path(), "overview.png");
    let want = Want {
        colors: &[DRONE_HEX[1], DRONE_HEX[3]],
        also: &[DRONE_HEX[0], DRONE_HEX[2]],
        min_pixels: 300,
        region: Some(DEVIATIONS_PX),
    };
    let shot = browser_shot(&viewer_url(web, grpc), &png, &want, 90, None);
    drop(server);
    assert_eq!(shot["ok"], true, "{shot}");
    let in_lanes = |hex: &str| shot["region_pixels"][hex].as_u64().unwrap();
    for healthy in [DRONE_HEX[0], DRONE_HEX[2]] {
        assert!(in_lanes(healthy) < 30, "{healthy}: {shot}");
    }
    // Every drone's colour shows (3D, plots).
    for hex in DRONE_HEX {
        assert!(
            shot["color_pixels"][hex].as_u64().unwrap() > 200,
            "{hex}: {shot}"
        );
    }
}

#[test]
fn the_html_report_of_each_sample_is_one_self_contained_file_with_a_plot_per_drone() {
    let dir = tempfile::tempdir().unwrap();
    let replay = faulty_replay();
    let clean = {
        let flight = root().join("data/recordings/paper-circle.mcap");
        let html = dir.path().join("paper-circle.html");
        let report = dir.path().join("paper-circle.json");
        quadtwin_ok(&[
            "replay",
            flight.to_str().unwrap(),
            "--html",
            html.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
        ]);
        (html, read_json(&report))
    };
    for (sample, html, report) in [
        ("paper-circle", &clean.0, &clean.1),
        ("paper-circle-faults", &replay.html, &replay.report),
    ] {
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

    // The faulty sample's report renders, its summary table on the first screen: the deviated
    // drones' rows are shaded.
    let png = shot_path(dir.path(), "report.png");
    let url = format!("file://{}", replay.html.display());
    let js = "JSON.stringify({rows: document.querySelectorAll('#summary tr').length, \
              top: document.querySelector('#summary').getBoundingClientRect().top, \
              svgs: document.querySelectorAll('svg').length, \
              gap: document.querySelector('#summary').innerText.includes('27.00–28.28 (input gap of uav2)'), \
              input: document.body.innerText.includes('input complete')})";
    let want = Want {
        colors: &["fde4e4"],
        also: &[],
        min_pixels: 50,
        region: None,
    };
    let shot = browser_shot(&url, &png, &want, 20, Some(js));
    assert_eq!(shot["ok"], true, "{shot}");
    let page: Value = serde_json::from_str(shot["eval"].as_str().unwrap()).unwrap();
    assert_eq!(page["rows"], 5, "a header and four drones: {page}");
    assert!(
        page["top"].as_f64().unwrap() < 900.0,
        "the table is on the first screen: {page}"
    );
    assert!(page["svgs"].as_u64().unwrap() >= 2 * 4, "{page}");
    // The judging and the input status (main's report fields) are in it.
    assert_eq!(page["gap"], true, "uav1's not-judged span: {page}");
    assert_eq!(page["input"], true, "{page}");
}

#[test]
fn live_serve_web_streams_the_session_to_a_browser_and_ctrl_c_stops_it() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let (emu, port) = emulator("paper-circle-faults.toml", &[]);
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
    for p in [web, web + 1] {
        wait_for_port(p);
        assert_eq!(
            listening_on(p),
            ["127.0.0.1"],
            "port {p}: only loopback listens"
        );
    }

    // The page gets the session: the drones' colours show (nothing is drawn without data).
    let png = shot_path(dir.path(), "live.png");
    let want = Want {
        colors: &DRONE_HEX,
        also: &[],
        min_pixels: 50,
        region: None,
    };
    let shot = browser_shot(&url, &png, &want, 90, None);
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
