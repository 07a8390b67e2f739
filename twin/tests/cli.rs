//! The CLI's contract with scripts: exit codes for usage errors, version, help.
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn quadtwin(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_quadtwin"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn usage_errors_exit_with_code_2() {
    assert_eq!(quadtwin(&[]).status.code(), Some(2));
    assert_eq!(quadtwin(&["sim"]).status.code(), Some(2));
    assert_eq!(quadtwin(&["fly-to-the-moon"]).status.code(), Some(2));
    let out = quadtwin(&["sim", "x.toml", "--out", "y.mcap", "--truth-every", "0"]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn version_and_help_succeed() {
    let v = quadtwin(&["--version"]);
    assert!(v.status.success());
    assert!(String::from_utf8_lossy(&v.stdout).contains(env!("CARGO_PKG_VERSION")));
    let h = quadtwin(&["--help"]);
    assert!(h.status.success());
    for cmd in ["sim", "check", "paper"] {
        assert!(String::from_utf8_lossy(&h.stdout).contains(cmd));
    }
}
