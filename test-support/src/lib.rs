//! Helpers shared by quadtwin's tests: where the workspace is, and the independent Python
//! tools (`scripts/setup-test-tools.sh` installs them in a venv) the tests check outputs with.
//!
//! A test that needs the tools fails, never skips, when they are missing.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers: a panic is the failure report

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root (where `data/` and `scripts/` are).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The test tools' Python: `QUADTWIN_PYTHON`, else `$QUADTWIN_VENV/bin/python`, else
/// `<workspace>/.venv/bin/python`. Panics, naming the setup script, when it is missing.
pub fn python() -> PathBuf {
    let python = match (
        std::env::var_os("QUADTWIN_PYTHON"),
        std::env::var_os("QUADTWIN_VENV"),
    ) {
        (Some(python), _) => PathBuf::from(python),
        (None, Some(venv)) => PathBuf::from(venv).join("bin/python"),
        (None, None) => workspace_root().join(".venv/bin/python"),
    };
    assert!(
        python.exists(),
        "the Python test tools are missing ({}): run `bash scripts/setup-test-tools.sh` \
         (scripts/test.sh does), or set QUADTWIN_PYTHON",
        python.display()
    );
    python
}

/// A command-line tool installed in the same venv (e.g. `rerun` from rerun-sdk).
pub fn venv_tool(name: &str) -> PathBuf {
    let tool = python().parent().unwrap().join(name);
    assert!(
        tool.exists(),
        "no {name} at {}: run `bash scripts/setup-test-tools.sh`",
        tool.display()
    );
    tool
}

/// Runs `scripts/pytools/<script>` with `args` and parses its stdout as JSON.
pub fn pytool_json(script: &str, args: &[&OsStr]) -> serde_json::Value {
    let path = workspace_root().join("scripts/pytools").join(script);
    let out = Command::new(python())
        .arg(&path)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{} failed ({}); stderr:\n{}",
        path.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}
