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
    for cmd in ["sim", "check", "paper", "replay", "live", "blueprint"] {
        assert!(String::from_utf8_lossy(&h.stdout).contains(cmd));
    }
}

#[test]
fn blueprint_writes_an_rbl_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sub/layout.rbl");
    let status = quadtwin(&[
        "blueprint",
        "--out",
        out.to_str().unwrap(),
        "--drones",
        "cf1,cf2",
    ]);
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let bytes = std::fs::read(&out).unwrap();
    // An .rbl is an RRD stream: it starts with Rerun's file magic.
    assert!(
        bytes.starts_with(b"RRF2"),
        "{:?}",
        &bytes[..8.min(bytes.len())]
    );
}

#[test]
fn bad_live_and_emulator_options_are_usage_or_input_errors_naming_the_option() {
    let circle = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/scenarios/paper-circle.toml"
    );
    let cases: [(&[&str], i32, &str); 8] = [
        (&["live", "--bitstream", "5.0"], 2, "3.0, 3.1, 4.0 and 4.1"),
        (&["live", "--up-axis", "x"], 2, "expected y or z"),
        (&["live", "--server", "motive.local"], 2, "--server"),
        (&["live", "--duration-s", "0"], 3, "--duration-s 0"),
        (
            &["sim", circle, "--natnet-serve", "--loss", "1.5"],
            3,
            "--loss 1.5",
        ),
        (
            &["sim", circle, "--natnet-serve", "--speed", "0"],
            3,
            "--speed 0",
        ),
        (
            &[
                "sim",
                circle,
                "--natnet-serve",
                "--pause-at-s",
                "2",
                "--pause-s",
                "0",
            ],
            3,
            "--pause-s 0",
        ),
        (
            &["sim", circle, "--natnet-serve", "--pause-at-s", "2"],
            2,
            "--pause-s",
        ),
    ];
    for (args, code, needle) in cases {
        let out = quadtwin(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}
