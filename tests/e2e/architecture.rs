use std::process::Command;

use crate::support::root;

/// The normal (non-dev) dependencies of a workspace package, by name.
fn dependencies(package: &str) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let out = Command::new(cargo)
        .args([
            "tree",
            "--offline",
            "-p",
            package,
            "-e",
            "normal",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo tree failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect()
}

#[test]
fn model_is_pure_math_without_io_async_or_rerun() {
    let deps = dependencies("quadtwin-model");
    assert!(deps.iter().any(|d| d == "nalgebra"), "{deps:?}");
    for forbidden in [
        "tokio",
        "mcap",
        "rerun",
        "quadtwin-ingest",
        "quadtwin-twin",
        "cdr",
    ] {
        assert!(
            !deps.iter().any(|d| d == forbidden),
            "model depends on {forbidden}: {deps:?}"
        );
    }
}

#[test]
fn ingest_knows_nothing_of_rerun_or_the_twin() {
    let deps = dependencies("quadtwin-ingest");
    assert!(deps.iter().any(|d| d == "quadtwin-model"), "{deps:?}");
    for forbidden in ["rerun", "quadtwin-twin", "quadtwin-blueprints"] {
        assert!(
            !deps.iter().any(|d| d == forbidden),
            "ingest depends on {forbidden}: {deps:?}"
        );
    }
}
