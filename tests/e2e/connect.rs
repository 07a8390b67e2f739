//! The viewer sinks. `replay --connect URL`: the recording streamed over gRPC to a running
//! Rerun server on loopback. `replay --spawn`: quadtwin starts the `rerun` on `PATH` and streams
//! to it. The server is the venv's `rerun` CLI (the same 0.36.3 as the crate) started headless
//! with `--save`, which writes everything it receives to an `.rrd`; that file is then read back
//! with Rerun's own decoder (`rrd_summary.py`).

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

    /// Waits until the saved file is complete, then stops the server and returns the file.
    fn received(mut self) -> PathBuf {
        wait_until_settled(&self.saved);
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

/// Waits until the server's file stops growing (it writes as it receives).
fn wait_until_settled(saved: &Path) {
    let started = Instant::now();
    let mut last = (0, Instant::now());
    loop {
        let size = std::fs::metadata(saved).map_or(0, |m| m.len());
        if size != last.0 {
            last = (size, Instant::now());
        } else if size > 0 && last.1.elapsed() > Duration::from_secs(2) {
            return;
        }
        assert!(
            started.elapsed() < SERVER_TIMEOUT,
            "the server's file did not settle ({size} bytes)"
        );
        std::thread::sleep(Duration::from_millis(100));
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
    assert!(
        rows(entities, "/events/alerts") + rows(entities, "/events/mocap") >= 4,
        "the four faults at least"
    );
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
    assert_eq!(row_counts(&received), row_counts(&local));
}

/// (entity, rows, static rows) of every entity but Rerun's own (`/__…`).
fn row_counts(entities: &Value) -> Vec<(String, Value, Value)> {
    entities
        .as_object()
        .unwrap()
        .iter()
        .filter(|(path, _)| !path.starts_with("/__"))
        .map(|(path, v)| (path.clone(), v["rows"].clone(), v["static_rows"].clone()))
        .collect()
}

/// What `--spawn` starts: a `rerun` first on `PATH` that runs the real one headless, on
/// loopback, saving what it receives, with its output off quadtwin's pipes (the viewer outlives
/// quadtwin) and its PID written down so that the test ends it. Everything else — the version
/// check, the port, the arguments, waiting for it to listen, streaming — is quadtwin's and
/// Rerun's own `--spawn` path.
struct SpawnedViewer {
    path_dir: PathBuf,
    pid_file: PathBuf,
    args_file: PathBuf,
    saved: PathBuf,
}

impl SpawnedViewer {
    fn install(dir: &Path) -> Self {
        let path_dir = dir.join("bin");
        std::fs::create_dir(&path_dir).unwrap();
        let viewer = Self {
            pid_file: dir.join("viewer.pid"),
            args_file: dir.join("viewer.args"),
            saved: dir.join("spawned.rrd"),
            path_dir,
        };
        let real = rerun_binary();
        let script = format!(
            "#!/bin/sh\n\
             if [ \"$1\" = --version ]; then exec '{real}' --version; fi\n\
             echo \"$@\" > '{args}'\n\
             echo $$ > '{pid}'\n\
             exec '{real}' \"$@\" --bind 127.0.0.1 --save '{saved}' >/dev/null 2>&1\n",
            real = real.display(),
            args = viewer.args_file.display(),
            pid = viewer.pid_file.display(),
            saved = viewer.saved.display(),
        );
        let shim = viewer.path_dir.join("rerun");
        std::fs::write(&shim, script).unwrap();
        let mut permissions = std::fs::metadata(&shim).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut permissions, 0o755);
        std::fs::set_permissions(&shim, permissions).unwrap();
        viewer
    }

    /// `PATH` with the shim first.
    fn path_env(&self) -> std::ffi::OsString {
        let mut dirs = vec![self.path_dir.clone()];
        dirs.extend(std::env::split_paths(
            &std::env::var_os("PATH").unwrap_or_default(),
        ));
        std::env::join_paths(dirs).unwrap()
    }

    /// Waits for the file to settle, ends the viewer, returns (file, the viewer's arguments).
    fn received(&self) -> (PathBuf, String) {
        wait_until_settled(&self.saved);
        self.stop();
        let args = std::fs::read_to_string(&self.args_file).unwrap();
        (self.saved.clone(), args)
    }

    /// SIGTERM to the viewer this test started (by its PID), then SIGKILL if it lingers.
    fn stop(&self) {
        let Ok(pid) = std::fs::read_to_string(&self.pid_file) else {
            return;
        };
        let _ = std::fs::remove_file(&self.pid_file);
        let pid = pid.trim().to_owned();
        let alive = || Path::new(&format!("/proc/{pid}")).exists();
        let _ = Command::new("kill").arg(&pid).status();
        let started = Instant::now();
        while alive() && started.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(100));
        }
        if alive() {
            let _ = Command::new("kill").args(["-9", &pid]).status();
        }
    }
}

impl Drop for SpawnedViewer {
    fn drop(&mut self) {
        self.stop();
    }
}

/// `--spawn` uses Rerun's default port, and reuses whatever listens there: one test at a time.
static DEFAULT_PORT: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `quadtwin replay SAMPLE --spawn extra…` with the shim first on `PATH`.
fn replay_spawning(viewer: &SpawnedViewer, extra: &[&str]) {
    assert!(
        TcpStream::connect((Ipv4Addr::LOCALHOST, 9876)).is_err(),
        "something already listens on Rerun's default port 9876: --spawn would stream to it"
    );
    let out = Command::new(crate::support::quadtwin_bin())
        .args(["replay", sample().to_str().unwrap(), "--spawn"])
        .args(extra)
        .env("PATH", viewer.path_env())
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "replay --spawn failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn replay_spawn_starts_the_viewer_on_path_and_streams_the_whole_flight_to_it() {
    let _port = DEFAULT_PORT
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let viewer = SpawnedViewer::install(dir.path());
    replay_spawning(&viewer, &[]);
    let (received, args) = viewer.received();
    // Started as Rerun's SDK starts a viewer, on its default port, which quadtwin then used.
    assert!(args.contains("--port=9876"), "{args}");
    assert_whole_flight(&rrd_entities(&received));
}

#[test]
fn replay_spawn_and_save_at_once_write_the_same_rows() {
    let _port = DEFAULT_PORT
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let viewer = SpawnedViewer::install(dir.path());
    let saved = dir.path().join("local.rrd");
    replay_spawning(&viewer, &["--save", saved.to_str().unwrap()]);
    let (received, _) = viewer.received();
    let received = rrd_entities(&received);
    let local = rrd_entities(&saved);
    assert_whole_flight(&received);
    assert_eq!(row_counts(&received), row_counts(&local));
}
