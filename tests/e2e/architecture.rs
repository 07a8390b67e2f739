use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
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

/// Asserts that none of `deps` is named in `forbidden` or starts with one of `prefixes`.
fn assert_none_of(who: &str, deps: &[String], forbidden: &[&str], prefixes: &[&str]) {
    for d in deps {
        assert!(
            !forbidden.contains(&d.as_str()) && !prefixes.iter().any(|p| d.starts_with(p)),
            "{who} depends on {d}: {deps:?}"
        );
    }
}

/// Every `.rs` file under `dir` with its text, comments left out (a doc link is no import).
fn sources(dir: &Path) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let text = std::fs::read_to_string(&path).unwrap();
                let code: String = text
                    .lines()
                    .map(|l| l.split("//").next().unwrap_or(""))
                    .collect::<Vec<_>>()
                    .join("\n");
                let rel = path
                    .strip_prefix(dir)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned();
                out.push((rel, code));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn model_is_pure_math_without_io_async_or_rerun() {
    let deps = dependencies("quadtwin-model");
    assert!(deps.iter().any(|d| d == "nalgebra"), "{deps:?}");
    let forbidden = [
        "tokio",
        "mcap",
        "cdr",
        "prost",
        "socket2",
        "quadtwin-ingest",
        "quadtwin-twin",
        "quadtwin-blueprints",
    ];
    assert_none_of("model", &deps, &forbidden, &["rerun", "re_"]);
    // No IO in the code either: no files, sockets, processes, threads, clocks or async.
    let io = [
        "std::fs",
        "std::net",
        "std::io",
        "std::process",
        "std::thread",
        "Instant::now",
        "SystemTime",
        "async fn",
        ".await",
        "println!",
        "eprintln!",
    ];
    for (file, code) in sources(&root().join("model/src")) {
        for needle in io {
            assert!(!code.contains(needle), "model/src/{file} uses {needle}");
        }
    }
}

#[test]
fn ingest_uses_the_model_and_knows_nothing_of_rerun_or_the_twin() {
    let deps = dependencies("quadtwin-ingest");
    assert!(deps.iter().any(|d| d == "quadtwin-model"), "{deps:?}");
    let forbidden = ["quadtwin-twin", "quadtwin-blueprints"];
    assert_none_of("ingest", &deps, &forbidden, &["rerun", "re_"]);
    // The arrow is real: the poses ingest yields are the model's measured pose.
    let users: Vec<String> = sources(&root().join("ingest/src"))
        .into_iter()
        .filter(|(_, code)| code.contains("quadtwin_model::MeasuredPose"))
        .map(|(file, _)| file)
        .collect();
    for file in ["pose_reader.rs", "natnet/session.rs"] {
        assert!(users.iter().any(|u| u == file), "{file} not in {users:?}");
    }
}

#[test]
fn blueprints_know_nothing_of_ingest_or_the_twin() {
    let deps = dependencies("quadtwin-blueprints");
    assert!(deps.iter().any(|d| d == "rerun"), "{deps:?}");
    // (rerun itself brings tokio and the rest: only our own crates are checked.)
    assert_none_of(
        "blueprints",
        &deps,
        &["quadtwin-ingest", "quadtwin-twin"],
        &[],
    );
}

/// A source file's module path (`decode/ros2.rs` → `decode::ros2`, `lib.rs` → ``).
fn module_of(file: &str) -> String {
    let stem = file.trim_end_matches(".rs");
    let parts: Vec<&str> = stem
        .split('/')
        .filter(|p| *p != "mod" && *p != "lib")
        .collect();
    parts.join("::")
}

/// The paths a module's code names from its own crate (`crate::…`, `super::…`), braces of
/// `use` lists expanded, as written (not resolved).
fn crate_paths(code: &str) -> Vec<Vec<String>> {
    let code = match code.find("#[cfg(test)]\nmod tests") {
        Some(i) => &code[..i], // unit tests may use anything
        None => code,
    };
    let chars: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let word_start = i == 0 || !(chars[i - 1].is_alphanumeric() || chars[i - 1] == '_');
        let rest: String = chars[i..chars.len().min(i + 7)].iter().collect();
        if word_start && (rest.starts_with("crate::") || rest.starts_with("super::")) {
            i = path_at(&chars, i, Vec::new(), &mut out);
        } else {
            i += 1;
        }
    }
    out
}

/// Reads the path starting at `i` (after `prefix`) into `out`; returns where it ends.
fn path_at(chars: &[char], mut i: usize, prefix: Vec<String>, out: &mut Vec<Vec<String>>) -> usize {
    let mut path = prefix;
    loop {
        let start = i;
        while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
            i += 1;
        }
        if i > start {
            path.push(chars[start..i].iter().collect());
        }
        if chars.get(i) == Some(&':') && chars.get(i + 1) == Some(&':') {
            i += 2;
            if chars.get(i) == Some(&'{') {
                i += 1;
                loop {
                    while chars.get(i).is_some_and(|c| c.is_whitespace() || *c == ',') {
                        i += 1;
                    }
                    match chars.get(i) {
                        None => return i,
                        Some('}') => return i + 1,
                        _ => i = path_at(chars, i, path.clone(), out),
                    }
                    // Skip `as name` and anything else up to the next item.
                    while chars.get(i).is_some_and(|c| *c != ',' && *c != '}') {
                        i += 1;
                    }
                }
            }
            continue;
        }
        out.push(path);
        return i.max(start + 1);
    }
}

/// The module a path names: its longest prefix that is a module of the crate.
fn resolve(path: &[String], from: &str, modules: &BTreeSet<String>) -> Option<String> {
    let mut base: Vec<String> = if from.is_empty() {
        Vec::new()
    } else {
        from.split("::").map(str::to_owned).collect()
    };
    let mut rest = path;
    match rest.first().map(String::as_str) {
        Some("crate") => {
            base.clear();
            rest = &rest[1..];
        }
        Some("super") => {
            while rest.first().is_some_and(|s| s == "super") {
                base.pop();
                rest = &rest[1..];
            }
        }
        _ => return None,
    }
    (0..=rest.len()).rev().find_map(|n| {
        let mut m = base.clone();
        m.extend(rest[..n].iter().cloned());
        let m = m.join("::");
        modules.contains(&m).then_some(m)
    })
}

/// Whether `a` is `b` or one of its enclosing modules (a parent's re-exports and its children's
/// `super::` are one room, not a circle).
fn encloses(a: &str, b: &str) -> bool {
    a.is_empty() || a == b || b.starts_with(&format!("{a}::"))
}

/// A circle of imports between modules none of which encloses another, if there is one.
fn import_circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == m) {
            let mut circle = path[at..].to_vec();
            circle.push(m.to_owned());
            return Some(circle);
        }
        if done.contains(m) {
            return None;
        }
        path.push(m.to_owned());
        for next in graph.get(m).into_iter().flatten() {
            if encloses(next, m) || encloses(m, next) {
                continue;
            }
            if let Some(c) = visit(next, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(m.to_owned());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|m| visit(m, graph, &mut Vec::new(), &mut done))
}

/// The module import graph of the crate whose sources are in `src`.
fn import_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let files = sources(src);
    let modules: BTreeSet<String> = files.iter().map(|(f, _)| module_of(f)).collect();
    files
        .iter()
        .map(|(file, code)| {
            let from = module_of(file);
            let to = crate_paths(code)
                .iter()
                .filter_map(|p| resolve(p, &from, &modules))
                .filter(|m| *m != from)
                .collect();
            (from, to)
        })
        .collect()
}

#[test]
fn the_import_checker_finds_a_circle_and_reads_use_lists() {
    let paths = crate_paths("use crate::a::{b::X, c as d};\nfn f() { super::e::g(); }");
    let names: Vec<String> = paths.iter().map(|p| p.join("::")).collect();
    assert_eq!(names, ["crate::a::b::X", "crate::a::c", "super::e::g"]);
    let modules: BTreeSet<String> = ["", "a", "a::b", "e"].map(str::to_owned).into();
    assert_eq!(resolve(&paths[0], "e", &modules).as_deref(), Some("a::b"));
    assert_eq!(resolve(&paths[2], "a::b", &modules).as_deref(), Some("a"));
    let edge = |a: &str, b: &str| (a.to_owned(), BTreeSet::from([b.to_owned()]));
    let circle = BTreeMap::from([edge("x::a", "x::b"), edge("x::b", "x::a")]);
    assert_eq!(import_circle(&circle).map(|c| c.len()), Some(3));
    // A parent and its child importing each other are one room.
    let nested = BTreeMap::from([edge("x", "x::a"), edge("x::a", "x")]);
    assert_eq!(import_circle(&nested), None);
}

#[test]
fn ingest_modules_import_no_circle() {
    let graph = import_graph(&root().join("ingest/src"));
    assert!(graph.len() > 30, "{} modules", graph.len());
    assert!(
        graph["pose_reader::admission"].contains("decode"),
        "{graph:?}"
    );
    assert_eq!(import_circle(&graph), None);
}

/// The files under `dir` (paths relative to it) whose code names `word` as a path segment
/// (`use word::…`, `word::Result`, `word!`).
fn files_naming(dir: &Path, word: &str) -> Vec<String> {
    sources(dir)
        .into_iter()
        .filter(|(_, code)| {
            code.match_indices(word).any(|(i, _)| {
                let before = code[..i].chars().next_back();
                let after = code[i + word.len()..].chars().next();
                !before.is_some_and(|c| c.is_alphanumeric() || c == '_')
                    && !after.is_some_and(|c| c.is_alphanumeric() || c == '_')
            })
        })
        .map(|(file, _)| file)
        .collect()
}

#[test]
fn only_the_binary_uses_anyhow_the_twin_library_returns_its_typed_error() {
    let twin = root().join("twin/src");
    let naming = files_naming(&twin, "anyhow");
    // The checker sees the binary's own uses (so an empty list below means something).
    assert!(
        naming
            .iter()
            .any(|f| f == "main.rs" || f.starts_with("cli/")),
        "{naming:?}"
    );
    let library: Vec<&String> = naming
        .iter()
        .filter(|f| *f != "main.rs" && !f.starts_with("cli/"))
        .collect();
    assert!(
        library.is_empty(),
        "the twin library names anyhow in {library:?}"
    );
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("a.rs"),
        "fn f() -> anyhow::Result<()> { Ok(()) }",
    )
    .unwrap();
    std::fs::write(dir.path().join("b.rs"), "// anyhow\nfn g(no_anyhow: u8) {}").unwrap();
    assert_eq!(files_naming(dir.path(), "anyhow"), ["a.rs"]);
}
