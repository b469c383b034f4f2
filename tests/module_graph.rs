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

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// The first segments of the paths of a `{...}` group that starts `text` (nested groups
/// included: `{a, b::c, d::{e}}` -> a, b, d), and what follows the group.
fn group_heads(text: &str) -> (Vec<&str>, &str) {
    let (mut depth, mut heads, mut at_start) = (0usize, Vec::new(), true);
    let mut chars = text.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        match c {
            '{' => {
                depth += 1;
                at_start = depth == 1;
            }
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return (heads, &text[i + 1..]);
                }
            }
            ',' if depth == 1 => at_start = true,
            c if at_start && depth == 1 && is_ident(c) => {
                let end = text[i..].find(|c: char| !is_ident(c)).map_or(text.len(), |e| i + e);
                heads.push(&text[i..end]);
                at_start = false;
                while chars.peek().is_some_and(|&(j, _)| j < end) {
                    chars.next();
                }
            }
            c if !c.is_whitespace() => at_start = false,
            _ => {}
        }
    }
    (heads, "")
}

/// The identifiers that follow `prefix` in `text` (`crate::` -> the module named; a group
/// `prefix{a, b::c}` -> each path's first segment).
fn names_after<'a>(text: &'a str, prefix: &str) -> Vec<&'a str> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(prefix) {
        // Not the tail of a longer path (`x::super::`) or identifier.
        let before = rest[..i].chars().next_back();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| is_ident(c) || c == ':') {
            continue;
        }
        if rest.starts_with('{') {
            let (heads, after) = group_heads(rest);
            out.extend(heads);
            rest = after;
            continue;
        }
        let end = rest.find(|c: char| !is_ident(c)).unwrap_or(rest.len());
        if end > 0 {
            out.push(&rest[..end]);
        }
    }
    out
}

/// Whether `text` (what follows a `#[cfg(test)]`) opens a module: other attributes and a
/// visibility (`pub`, `pub(crate)`) may come first.
fn opens_module(mut text: &str) -> bool {
    loop {
        text = text.trim_start();
        if text.starts_with("#[") {
            match text.find(']') {
                Some(e) => text = &text[e + 1..],
                None => return false,
            }
        } else if let Some(rest) = text.strip_prefix("pub(") {
            match rest.find(')') {
                Some(e) => text = &rest[e + 1..],
                None => return false,
            }
        } else if let Some(rest) = text.strip_prefix("pub ") {
            text = rest;
        } else {
            return text.starts_with("mod ");
        }
    }
}

/// A module's code: up to its test module (`#[cfg(test)]` then `mod`), comment lines dropped.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut end = text.len();
    let mut from = 0;
    while let Some(i) = text[from..].find("#[cfg(test)]") {
        let at = from + i;
        if opens_module(&text[at + "#[cfg(test)]".len()..]) {
            end = at;
            break;
        }
        from = at + 1;
    }
    text[..end].lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n")
}

/// The items a module's `mod.rs` re-exports from its submodules (`pub use sub::Item`,
/// `pub(crate) use sub::{A, B}`, a group over several lines too): item name -> submodule.
fn re_exports(text: &str) -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    let starts = text.match_indices("pub use ").map(|(i, m)| i + m.len()).chain(text.match_indices("pub(crate) use ").map(|(i, m)| i + m.len()));
    for start in starts {
        let rest = &text[start..];
        let rest = rest.strip_prefix("self::").unwrap_or(rest);
        let Some(sep) = rest.find("::") else { continue };
        let (sub, items) = (&rest[..sep], &rest[sep + 2..]);
        if !sub.chars().all(is_ident) || sub == "crate" || sub == "super" {
            continue;
        }
        let names = if items.starts_with('{') { group_heads(items).0 } else { vec![&items[..items.find(|c: char| !is_ident(c)).unwrap_or(items.len())]] };
        for n in names {
            map.insert(n.to_string(), sub.to_string());
        }
    }
    map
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
    // Each module's re-exported items, so that `super::Item` counts as an edge to the
    // submodule that defines it.
    let codes: Vec<String> = files.iter().map(|f| code(f)).collect();
    let mut exported: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for (f, text) in files.iter().zip(&codes) {
        let rel = f.strip_prefix(&src).unwrap();
        if rel.file_name().is_some_and(|n| n == "mod.rs") && rel.components().count() == 2 {
            let module = rel.iter().next().unwrap().to_string_lossy().into_owned();
            exported.insert(module, re_exports(text));
        }
    }
    for (f, text) in files.iter().zip(&codes) {
        // Test files included by `#[path]` from a test module are tests, not modules.
        if f.file_name().is_some_and(|n| n.to_string_lossy().ends_with("_tests.rs")) {
            continue;
        }
        let rel = f.strip_prefix(&src).unwrap().with_extension("");
        let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
        if parts.first().is_some_and(|p| p == "bin") {
            continue;
        }
        if parts.last().is_some_and(|p| p == "mod") {
            parts.pop();
        }
        let Some(first) = parts.first().cloned() else { continue };
        let first = if parts.len() == 1 && first == "lib" { continue } else { first };
        for m in names_after(text, "crate::") {
            if m != first {
                top.entry(first.clone()).or_default().insert(m.to_string());
            }
        }
        if parts.len() >= 2 {
            let me = format!("{first}/{}", parts[1]);
            subs.insert(me.clone());
            let mut named: Vec<&str> = names_after(text, &format!("crate::{first}::"));
            if parts.len() == 2 {
                named.extend(names_after(text, "super::"));
            }
            for m in named {
                let m = exported.get(&first).and_then(|e| e.get(m)).map_or(m, String::as_str);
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
    // The scan sees edges of every kind it reads: a path, a group, a re-export.
    assert!(top.get("pipeline").is_some_and(|t| t.contains("solve")), "the scan found no edges: {top:?}");
    assert!(sub.get("io/mat").is_some_and(|t| t.contains("io/mat_vars")), "no sibling edge found: {sub:?}");
    assert!(sub.get("pipeline/sequence").is_some_and(|t| t.contains("pipeline/wall_model")), "no edge from a group import: {sub:?}");
    assert!(sub.get("solve/crossval").is_some_and(|t| t.contains("solve/level")), "no edge through a re-export: {sub:?}");
    assert!(cycles.is_empty(), "module cycles:\n{}", cycles.join("\n"));
}
