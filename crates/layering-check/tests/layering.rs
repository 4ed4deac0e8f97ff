//! The workspace's shape, drawn from its own imports: the library crates depend on each other
//! only downwards along the data flow, and inside every crate the top-level modules import each
//! other without a circle.
//!
//! Cargo already refuses a cycle between crates; this test adds the two things it cannot see:
//! a dependency that runs from a lower layer to a higher one (say `ncasense-model` taking
//! `ncasense-engine`), and circles between the modules of one crate (`crate::a` using
//! `crate::b` while `crate::b` uses `crate::a`). It reads the sources as text: `use` paths and
//! qualified paths that start with `crate::`, `super::` or `self::`, outside comments and outside
//! `#[cfg(test)]` code.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers of the data flow, lowest first. A crate may depend only on crates of a lower
/// layer (same layer: no dependency either way).
const LAYERS: &[&[&str]] = &[
    &["ncasense-agent", "ldc1614", "ncasense-fsio"],
    &["ncasense-model", "ncasense-board"],
    &["ncasense-engine", "ncasense-data", "ncasense-baseline", "ncasense-vision", "ncasense-firmware"],
    &["ncasense-train", "ncasense-device"],
    &["ncasense-eval", "ncasense-swarm", "ncasense-tui", "ncasense-ros2", "ncasense-web"],
    &["ncasense"],
    &["ncasense-cli"],
];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn crate_dirs() -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(workspace().join("crates"))
        .expect("crates folder")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.join("Cargo.toml").is_file() && p.join("src").is_dir())
        .collect();
    dirs.sort();
    dirs
}

/// `[package] name` and the names under `[dependencies]` of a Cargo.toml (text, not a full
/// TOML parser: enough for this workspace's manifests).
fn manifest(path: &Path) -> (String, Vec<String>) {
    let text = std::fs::read_to_string(path).expect("Cargo.toml");
    let mut section = String::new();
    let mut name = String::new();
    let mut deps = Vec::new();
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            section = line.trim_matches(|c| c == '[' || c == ']').to_string();
            continue;
        }
        let Some((key, value)) = line.split_once('=') else { continue };
        let key = key.trim();
        if section == "package" && key == "name" {
            name = value.trim().trim_matches('"').to_string();
        } else if section == "dependencies" {
            deps.push(key.split('.').next().unwrap_or(key).trim().to_string());
        }
    }
    (name, deps)
}

fn layer_of(name: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&name))
}

#[test]
fn crates_depend_only_downwards() {
    let mut bad = Vec::new();
    let mut seen = 0;
    for dir in crate_dirs() {
        let (name, deps) = manifest(&dir.join("Cargo.toml"));
        let Some(me) = layer_of(&name) else {
            if name.starts_with("ncasense") && !name.contains("check") {
                bad.push(format!("{name} is in no layer of LAYERS: add it"));
            }
            continue;
        };
        seen += 1;
        for d in deps.iter().filter(|d| layer_of(d).is_some()) {
            let theirs = layer_of(d).unwrap();
            if theirs >= me {
                bad.push(format!("{name} (layer {me}) depends on {d} (layer {theirs})"));
            }
        }
    }
    assert!(seen >= 10, "found only {seen} crates: is the workspace layout different?");
    assert!(bad.is_empty(), "dependencies against the data flow:\n{}", bad.join("\n"));
}

/// Source files of one crate with their module path (`src/a/b.rs` and `src/a/b/mod.rs` are
/// `["a", "b"]`; `src/lib.rs` and `src/main.rs` are `[]`).
fn modules(src: &Path) -> Vec<(Vec<String>, PathBuf)> {
    let mut out = Vec::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("src folder") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = path.strip_prefix(src).unwrap();
            let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
            let file = parts.pop().unwrap();
            let stem = file.trim_end_matches(".rs");
            if !matches!(stem, "mod" | "lib" | "main") {
                parts.push(stem.to_string());
            }
            out.push((parts, path));
        }
    }
    out
}

/// The code of a file without comments and without what follows its first `#[cfg(test)]`.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).expect("source file");
    let text = match text.find("#[cfg(test)]") {
        Some(at) => &text[..at],
        None => &text[..],
    };
    text.lines()
        .map(|l| match l.find("//") {
            Some(at) => &l[..at],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The top-level module that each `crate::`/`super::`/`self::` path in `code` names, seen from
/// module `at`. Grouped imports (`use crate::{a::x, b::y}`) name each group member.
fn referenced_top_modules(code: &str, at: &[String]) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let bytes = code.as_bytes();
    let is_ident = |b: u8| b.is_ascii_alphanumeric() || b == b'_';
    let mut i = 0;
    while i < bytes.len() {
        if !code.is_char_boundary(i) {
            i += 1;
            continue;
        }
        let starts_word = i == 0 || !(is_ident(bytes[i - 1]) || bytes[i - 1] == b':');
        let rest = &code[i..];
        if starts_word && (rest.starts_with("crate::") || rest.starts_with("super::") || rest.starts_with("self::")) {
            let mut base: Vec<String> = at.to_vec();
            let mut j = i;
            if rest.starts_with("crate::") {
                base.clear();
                j += "crate::".len();
            } else if rest.starts_with("self::") {
                j += "self::".len();
            }
            while code[j..].starts_with("super::") {
                base.pop();
                j += "super::".len();
            }
            let names: Vec<String> = if code[j..].starts_with('{') {
                let end = code[j..].find('}').map_or(code.len(), |e| j + e);
                code[j + 1..end]
                    .split(',')
                    .map(|s| s.trim().split("::").next().unwrap_or("").trim().to_string())
                    .collect()
            } else {
                let end = code[j..].find(|c: char| !(c.is_alphanumeric() || c == '_')).map_or(code.len(), |e| j + e);
                vec![code[j..end].to_string()]
            };
            for name in names.into_iter().filter(|n| !n.is_empty()) {
                let top = if base.is_empty() { name } else { base[0].clone() };
                out.insert(top);
            }
            i = j;
        }
        i += 1;
    }
    out
}

/// Circles in a directed graph, each as the path that closes it (depth-first search).
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
        found: &mut Vec<Vec<String>>,
    ) {
        state.insert(node.to_string(), 1);
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            match state.get(next.as_str()).copied().unwrap_or(0) {
                0 => visit(next, graph, state, path, found),
                1 => {
                    let from = path.iter().position(|p| p == next).unwrap();
                    let mut c = path[from..].to_vec();
                    c.push(next.clone());
                    found.push(c);
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(node.to_string(), 2);
    }
    let mut state = BTreeMap::new();
    let mut found = Vec::new();
    for node in graph.keys() {
        if state.get(node.as_str()).copied().unwrap_or(0) == 0 {
            visit(node, graph, &mut state, &mut Vec::new(), &mut found);
        }
    }
    found
}

/// The import graph between the top-level modules of the crate in `dir`.
fn module_graph(dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let files = modules(&dir.join("src"));
    let tops: BTreeSet<String> = files.iter().filter_map(|(m, _)| m.first().cloned()).collect();
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (module, path) in &files {
        let Some(top) = module.first() else { continue };
        if top.starts_with("tests") {
            continue;
        }
        let refs = referenced_top_modules(&code(path), module);
        let entry = graph.entry(top.clone()).or_default();
        entry.extend(refs.into_iter().filter(|r| r != top && tops.contains(r) && !r.starts_with("tests")));
    }
    graph
}

#[test]
fn no_circles_between_the_modules_of_a_crate() {
    let mut bad = Vec::new();
    let mut modules_seen = 0;
    for dir in crate_dirs() {
        let graph = module_graph(&dir);
        modules_seen += graph.len();
        for c in cycles(&graph) {
            bad.push(format!("{}: {}", dir.file_name().unwrap().to_string_lossy(), c.join(" -> ")));
        }
    }
    assert!(modules_seen > 50, "found only {modules_seen} modules: is the workspace layout different?");
    assert!(bad.is_empty(), "import circles:\n{}", bad.join("\n"));
}

#[test]
fn the_checker_sees_a_circle_and_resolves_super() {
    let at = vec!["a".to_string(), "inner".to_string()];
    let refs = referenced_top_modules("use super::super::b::X; use crate::{c::Y, d}; let z = self::w;", &at);
    assert_eq!(refs, ["a", "b", "c", "d"].iter().map(|s| s.to_string()).collect());
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), BTreeSet::from(["b".to_string()]));
    g.insert("b".to_string(), BTreeSet::from(["a".to_string()]));
    assert_eq!(cycles(&g), vec![vec!["a".to_string(), "b".to_string(), "a".to_string()]]);
}
