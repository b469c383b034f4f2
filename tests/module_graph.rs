//! The module graph has no cycles: the data's path reads one way (rig -> transport -> prior ->
//! basis -> solve -> views), adapters sit at the edge. Checked from the sources at two levels:
//! the crate's top-level modules (`crate::a` named from inside `b`), and the submodules of each
//! (`super::x` or `crate::top::x` named from a sibling `top/y`). Test modules and comments are
//! left out (a test may use what the code above it does not).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every .rs file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The identifiers that follow `prefix` in `text` (`crate::` -> the module named).
fn names_after<'a>(text: &'a str, prefix: &str) -> Vec<&'a str> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(prefix) {
        // Not the tail of a longer path (`x::super::`) or identifier.
        let before = rest[..i].chars().next_back();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let end = rest.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(rest.len());
        if end > 0 {
            out.push(&rest[..end]);
        }
    }
    out
}

/// A module's code: up to its tests, comment lines dropped.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n")
}

/// A cycle through `start` in `graph`, if there is one (the path back to it).
fn cycle_through(graph: &BTreeMap<String, BTreeSet<String>>, start: &str) -> Option<Vec<String>> {
    fn walk(graph: &BTreeMap<String, BTreeSet<String>>, at: &str, start: &str, path: &mut Vec<String>, seen: &mut BTreeSet<String>) -> bool {
        for next in graph.get(at).into_iter().flatten() {
            if next == start {
                return true;
            }
            if seen.insert(next.clone()) {
                path.push(next.clone());
                if walk(graph, next, start, path, seen) {
                    return true;
                }
                path.pop();
            }
        }
        false
    }
    let mut path = vec![start.to_string()];
    walk(graph, start, start, &mut path, &mut BTreeSet::new()).then(|| {
        path.push(start.to_string());
        path
    })
}

#[test]
fn the_module_graph_has_no_cycles() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let (mut top, mut sub): (BTreeMap<String, BTreeSet<String>>, BTreeMap<String, BTreeSet<String>>) = Default::default();
    let mut subs = BTreeSet::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap().with_extension("");
        let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
        if parts.first().is_some_and(|p| p == "bin") {
            continue;
        }
        if parts.last().is_some_and(|p| p == "mod") {
            parts.pop();
        }
        let (Some(first), text) = (parts.first().cloned(), code(f)) else { continue };
        let first = if parts.len() == 1 && first == "lib" { continue } else { first };
        for m in names_after(&text, "crate::") {
            if m != first {
                top.entry(first.clone()).or_default().insert(m.to_string());
            }
        }
        if parts.len() >= 2 {
            let me = format!("{first}/{}", parts[1]);
            subs.insert(me.clone());
            let mut named: Vec<&str> = names_after(&text, &format!("crate::{first}::"));
            if parts.len() == 2 {
                named.extend(names_after(&text, "super::"));
            }
            for m in named {
                let other = format!("{first}/{m}");
                if other != me {
                    sub.entry(me.clone()).or_default().insert(other);
                }
            }
        }
    }
    // Only edges between modules that exist (a `super::item` names an item of the parent).
    for targets in sub.values_mut() {
        targets.retain(|t| subs.contains(t));
    }
    let mut cycles = Vec::new();
    for graph in [&top, &sub] {
        for start in graph.keys() {
            if let Some(c) = cycle_through(graph, start) {
                cycles.push(c.join(" -> "));
            }
        }
    }
    assert!(top.contains_key("pipeline") && top["pipeline"].contains("solve"), "the scan found no edges: {top:?}");
    assert!(cycles.is_empty(), "module cycles:\n{}", cycles.join("\n"));
}
