use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

/// The workspace root (where `data/` and `scripts/` are).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A bundled scenario file.
pub fn scenario(name: &str) -> PathBuf {
    root().join("data/scenarios").join(name)
}

/// The `quadtwin` binary built by `cargo test --workspace` next to this test executable
/// (override with `QUADTWIN_BIN`).
pub fn quadtwin_bin() -> PathBuf {
    if let Some(bin) = std::env::var_os("QUADTWIN_BIN") {
        return bin.into();
    }
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/e2e-<hash> → target/<profile>/quadtwin
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join(format!("quadtwin{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} not found: run the tests with `cargo test --workspace` (it builds the binary) or set QUADTWIN_BIN",
        bin.display()
    );
    bin
}

/// Runs `quadtwin` with `args` and returns its output.
pub fn quadtwin(args: &[&str]) -> Output {
    Command::new(quadtwin_bin())
        .args(args)
        .current_dir(root())
        .output()
        .unwrap()
}

/// Runs `quadtwin`, asserting success, and returns its stdout.
pub fn quadtwin_ok(args: &[&str]) -> String {
    let out = quadtwin(args);
    assert!(
        out.status.success(),
        "quadtwin {args:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The Python interpreter of the test-tools venv; fails (never skips) when it is missing.
pub fn python() -> PathBuf {
    let candidates = [
        std::env::var_os("QUADTWIN_PYTHON").map(PathBuf::from),
        std::env::var_os("QUADTWIN_VENV").map(|v| PathBuf::from(v).join("bin/python")),
        Some(root().join(".venv/bin/python")),
    ];
    candidates.into_iter().flatten().find(|p| p.exists()).unwrap_or_else(|| {
        panic!("the Python test tools are missing: run `bash scripts/setup-test-tools.sh` (scripts/test.sh does)")
    })
}

/// The official Python reader's summary of an MCAP file (scripts/pytools/mcap_summary.py).
pub fn mcap_summary(path: &Path) -> Value {
    let out = Command::new(python())
        .arg(root().join("scripts/pytools/mcap_summary.py"))
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "mcap_summary.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}
