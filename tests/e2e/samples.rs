use crate::support::{quadtwin_ok, root};

/// The committed samples and the arguments `scripts/make-samples.sh` makes them with.
const SAMPLES: [(&str, &str); 2] = [
    ("paper-circle.mcap", "paper-circle.toml"),
    ("paper-circle-faults.mcap", "paper-circle-faults.toml"),
];

#[test]
fn committed_samples_are_what_the_simulator_writes_now() {
    let dir = tempfile::tempdir().unwrap();
    for (sample, scenario) in SAMPLES {
        let committed = root().join("data/recordings").join(sample);
        let fresh = dir.path().join(sample);
        let scenario = root().join("data/scenarios").join(scenario);
        quadtwin_ok(&[
            "sim",
            scenario.to_str().unwrap(),
            "--out",
            fresh.to_str().unwrap(),
            "--truth-every",
            "4",
        ]);
        let a = std::fs::read(&committed).unwrap();
        let b = std::fs::read(&fresh).unwrap();
        assert!(
            a.len() < 5 << 20,
            "{sample} is {} bytes; samples stay under 5 MB",
            a.len()
        );
        assert!(
            a == b,
            "data/recordings/{sample} differs from a fresh simulation: the model or the writer \
             changed. If deliberate, run scripts/make-samples.sh and commit the samples."
        );
    }
}
