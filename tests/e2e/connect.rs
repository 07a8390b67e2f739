//! `replay --connect URL`: the recording streamed over gRPC to a running Rerun server on
//! loopback. The server is the venv's `rerun` CLI (the same 0.36.3 as the crate) started
//! headless with `--save`, which writes everything it receives to an `.rrd`; that file is
//! then read back with Rerun's own decoder (`rrd_summary.py`).

use std::net::{Ipv4Addr, SocketAddrV4, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::support::{quadtwin_ok, root, rows, rrd_entities};

/// How long the server may take to listen, and to write what it received.
const SERVER_TIMEOUT: Duration = Duration::from_secs(30);

/// The venv's `rerun` executable itself. `.venv/bin/rerun` is a Python wrapper that runs it
/// as a child: killing the wrapper would leave the server running, so the test starts (and
/// later kills, by its PID) the binary directly.
fn rerun_binary() -> PathBuf {
    let output = Command::new(crate::support::python())
        .args([
            "-c",
            "import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), 'rerun'))",
        ])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "rerun_cli not in the venv (scripts/setup-test-tools.sh): {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let path = PathBuf::from(String::from_utf8(output.stdout).unwrap().trim());
    assert!(path.exists(), "{}", path.display());
    path
}

/// The server process; killed (by its own handle, i.e. its PID) when dropped, whatever happens.
struct Server {
    child: Child,
    port: u16,
    saved: PathBuf,
}

impl Server {
    /// `rerun --bind 127.0.0.1 --port P --save FILE` on a free loopback port.
    fn start(dir: &Path) -> Self {
        // A port the OS just handed out and released: free unless something races us to it.
        let port = TcpListener::bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0))
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let saved = dir.join("received.rrd");
        let child = Command::new(rerun_binary())
            .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
            .arg(&saved)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("the venv's rerun CLI (scripts/setup-test-tools.sh)");
        let server = Self { child, port, saved };
        let started = Instant::now();
        while TcpStream::connect((Ipv4Addr::LOCALHOST, port)).is_err() {
            assert!(
                started.elapsed() < SERVER_TIMEOUT,
                "rerun did not listen on 127.0.0.1:{port}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        server
    }

    fn url(&self) -> String {
        format!("rerun+http://127.0.0.1:{}/proxy", self.port)
    }

    /// Waits until the saved file stops growing (the server writes as it receives), then stops
    /// the server and returns the file.
    fn received(mut self) -> PathBuf {
        let started = Instant::now();
        let mut last = (0, Instant::now());
        loop {
            let size = std::fs::metadata(&self.saved).map_or(0, |m| m.len());
            if size != last.0 {
                last = (size, Instant::now());
            } else if size > 0 && last.1.elapsed() > Duration::from_secs(2) {
                break;
            }
            assert!(
                started.elapsed() < SERVER_TIMEOUT,
                "the server's file did not settle ({size} bytes)"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        self.stop();
        self.saved.clone()
    }

    fn stop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop();
    }
}

fn sample() -> PathBuf {
    root().join("data/recordings/paper-circle-faults.mcap")
}

/// Every frame of the 30 s flight, and the events, reached the viewer's side.
fn assert_whole_flight(entities: &Value) {
    for path in [
        "/world/drones/uav1",
        "/plots/uav2/pitch/twin",
        "/plots/uav4/roll/twin",
        "/plots/formation/distance",
    ] {
        assert_eq!(rows(entities, path), 7201, "{path}");
    }
    assert!(rows(entities, "/events") >= 4, "the four faults at least");
    assert_eq!(entities["/config"]["static_rows"], 1);
}

#[test]
fn replay_connect_streams_the_whole_flight_to_a_running_server() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path());
    quadtwin_ok(&[
        "replay",
        sample().to_str().unwrap(),
        "--connect",
        &server.url(),
    ]);
    let received = server.received();
    assert_whole_flight(&rrd_entities(&received));
}

#[test]
fn replay_save_and_connect_at_once_write_the_same_rows() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path());
    let saved = dir.path().join("local.rrd");
    quadtwin_ok(&[
        "replay",
        sample().to_str().unwrap(),
        "--connect",
        &server.url(),
        "--save",
        saved.to_str().unwrap(),
    ]);
    let received = rrd_entities(&server.received());
    let local = rrd_entities(&saved);
    assert_whole_flight(&received);
    assert_whole_flight(&local);
    let row_counts = |e: &Value| -> Vec<(String, Value, Value)> {
        e.as_object()
            .unwrap()
            .iter()
            .filter(|(path, _)| !path.starts_with("/__"))
            .map(|(path, v)| (path.clone(), v["rows"].clone(), v["static_rows"].clone()))
            .collect()
    };
    assert_eq!(row_counts(&received), row_counts(&local));
}
