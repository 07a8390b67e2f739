//! Every numeric key of the bundled formation config, set out of its range (NaN, ±inf, ±1e300,
//! and for the one integer key a negative and a huge count), is refused by `quadtwin replay
//! --config` with exit 3 and an error naming that key; likewise the simulator's keys (`[sim]`,
//! `[mocap]`, `[[faults]]`) of the bundled scenarios through `quadtwin check`.

use std::path::Path;

use toml::Value;

use crate::support::{quadtwin, root};

/// Exit code of `quadtwin` for bad input.
const EXIT_INPUT: i32 = 3;

/// Out of every key's range: not finite, or absurd.
const BAD_FLOATS: [f64; 5] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300];
/// For integer keys: negative, beyond `u32`, beyond the documented bound.
const BAD_INTEGERS: [i64; 3] = [-1, 1 << 40, 1_000_000];

/// The path of every numeric leaf below `value` (`twin.latency_s`, `drones[0].offset_m[1]`).
fn numeric_keys(value: &Value, path: &str, out: &mut Vec<String>) {
    let join = |key: &str| {
        if path.is_empty() {
            key.to_owned()
        } else {
            format!("{path}.{key}")
        }
    };
    match value {
        Value::Integer(_) | Value::Float(_) => out.push(path.to_owned()),
        Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                numeric_keys(item, &format!("{path}[{i}]"), out);
            }
        }
        Value::Table(table) => {
            for (key, item) in table {
                numeric_keys(item, &join(key), out);
            }
        }
        _ => {}
    }
}

/// The leaf at `path` (as [`numeric_keys`] writes it).
fn leaf<'a>(value: &'a mut Value, path: &str) -> &'a mut Value {
    let mut at = value;
    for part in path.split('.') {
        let (key, indices) = part
            .split_once('[')
            .map_or((part, ""), |(k, rest)| (k, rest));
        at = at.get_mut(key).unwrap();
        for index in indices.split('[').filter(|s| !s.is_empty()) {
            let i: usize = index.trim_end_matches(']').parse().unwrap();
            at = at.get_mut(i).unwrap();
        }
    }
    at
}

/// Runs `command` (`replay SAMPLE --config` or `check`) on `config` written to `dir`; asserts
/// exit 3 naming `key`.
fn assert_refused(dir: &Path, command: &[&str], config: &Value, key: &str, integer: bool) {
    let path = dir.join(format!("{}.toml", key.replace(['.', '[', ']'], "_")));
    std::fs::write(&path, toml::to_string(config).unwrap()).unwrap();
    let mut args = command.to_vec();
    args.push(path.to_str().unwrap());
    let out = quadtwin(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let bad = leaf_value(config, key);
    assert_eq!(
        out.status.code(),
        Some(EXIT_INPUT),
        "{key} = {bad}: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{key} = {bad}: {stderr}");
    // The model names the key as written here (`attitude.k1[0]`); a value that does not fit
    // an integer key is a TOML type error naming it without the table's index
    // (`in twin.dropout_min_frames`, `in faults.motor`).
    let unindexed: String = key
        .split('.')
        .map(|part| part.split('[').next().unwrap())
        .collect::<Vec<_>>()
        .join(".");
    assert!(
        stderr.contains(key) || (integer && stderr.contains(&format!("in `{unindexed}`"))),
        "{key} = {bad}: the error does not name the key: {stderr}"
    );
}

fn leaf_value(config: &Value, key: &str) -> String {
    let mut copy = config.clone();
    leaf(&mut copy, key).to_string()
}

/// Sets every numeric key of `config` but `except` out of range in turn, through `command`;
/// returns how many keys and values were tried.
fn walk(config: &Value, except: &[&str], command: &[&str]) -> (usize, usize) {
    let mut keys = Vec::new();
    numeric_keys(config, "", &mut keys);
    keys.retain(|k| !except.contains(&k.as_str()));
    let dir = tempfile::tempdir().unwrap();
    let mut tried = 0;
    for key in &keys {
        let mut bad_config = config.clone();
        let integer = matches!(leaf(&mut bad_config, key), Value::Integer(_));
        let bad: Vec<Value> = if integer {
            BAD_INTEGERS.iter().map(|&v| Value::Integer(v)).collect()
        } else {
            BAD_FLOATS.iter().map(|&v| Value::Float(v)).collect()
        };
        for value in bad {
            *leaf(&mut bad_config, key) = value;
            assert_refused(dir.path(), command, &bad_config, key, integer);
            tried += 1;
        }
    }
    (keys.len(), tried)
}

#[test]
fn every_numeric_key_of_the_formation_config_out_of_range_is_refused_naming_the_key() {
    let text = std::fs::read_to_string(root().join("data/formation/paper-circle.toml")).unwrap();
    let config: Value = toml::from_str(&text).unwrap();
    let mut keys = Vec::new();
    numeric_keys(&config, "", &mut keys);
    for required in [
        "controller.eta2",
        "attitude.k2[2]",
        "altitude.bound_m_s2",
        "estimator.velocity_cutoff_hz",
        "twin.dropout_min_frames",
        "controller.feed_forward.lowpass_cutoff_hz",
        "drones[3].offset_m[1]",
    ] {
        assert!(keys.iter().any(|k| k == required), "{required}: {keys:?}");
    }
    let sample = root().join("data/recordings/paper-circle.mcap");
    let replay = ["replay", sample.to_str().unwrap(), "--config"];
    let (keys, tried) = walk(&config, &[], &replay);
    // Drones, CNF and attitude gains, altitude, vehicle, reference, estimator and twin keys.
    assert!(keys >= 45 && tried >= 5 * 45, "{keys} keys, {tried} values");
}

#[test]
fn every_numeric_simulator_key_out_of_range_is_refused_naming_the_key() {
    let mut tried_keys = 0;
    for (file, base) in [
        ("paper-circle.toml", "../formation/paper-circle.toml"),
        ("paper-circle-faults.toml", "paper-circle.toml"),
    ] {
        let dir = root().join("data/scenarios");
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        let mut config: Value = toml::from_str(&text).unwrap();
        let base = dir.join(base);
        config["extends"] = Value::String(base.to_str().unwrap().to_owned());
        // Any u64 is a seed.
        let (keys, _) = walk(&config, &["sim.seed"], &["check"]);
        tried_keys += keys;
    }
    // [sim], [mocap] with its glitch and tracking loss, the three faults.
    assert!(tried_keys >= 25, "{tried_keys}");
}
