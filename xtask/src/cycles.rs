//! `cargo xtask cycles` (and a step of `cargo xtask ci`): no import circles between the
//! top-level modules of any crate.
//!
//! A module is `src/NAME.rs` or `src/NAME/`; it uses another when any of its files names
//! `crate::OTHER` (also inside `use crate::{…}`), or, in `src/NAME.rs` itself, `super::OTHER`.
//! A file's `#[cfg(test)]` module at its end does not count (tests may reach anywhere), nor
//! do comments.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::root;

/// Per module, the modules it uses.
type Graph = BTreeMap<String, BTreeSet<String>>;

/// Checks every crate of the workspace (and xtask), failing with the circles found.
pub fn check() -> Result<()> {
    let mut sources: Vec<PathBuf> = std::fs::read_dir(root().join("crates"))?
        .filter_map(|e| e.ok().map(|e| e.path().join("src")))
        .filter(|p| p.is_dir())
        .collect();
    sources.push(root().join("xtask/src"));
    sources.sort();
    let mut found = Vec::new();
    for src in &sources {
        let graph = graph(src)?;
        for cycle in cycles(&graph) {
            let name = src
                .parent()
                .and_then(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            found.push(format!("{name}: {}", cycle.join(" → ")));
        }
    }
    if !found.is_empty() {
        bail!("import circles between modules:\n  {}", found.join("\n  "));
    }
    eprintln!(
        "no import circles between the modules of {} crates",
        sources.len()
    );
    Ok(())
}

/// The module graph of one crate's `src`.
fn graph(src: &Path) -> Result<Graph> {
    let mut modules: BTreeMap<String, Vec<(PathBuf, bool)>> = BTreeMap::new();
    for entry in std::fs::read_dir(src).with_context(|| format!("{}", src.display()))? {
        let path = entry?.path();
        let Some(stem) = path.file_stem().map(|s| s.to_string_lossy().into_owned()) else {
            continue;
        };
        if path.is_dir() {
            let files = rust_files(&path)?;
            modules
                .entry(stem)
                .or_default()
                .extend(files.into_iter().map(|f| (f, false)));
        } else if path.extension().is_some_and(|e| e == "rs") && stem != "lib" && stem != "main" {
            modules.entry(stem).or_default().push((path, true));
        }
    }
    let names: BTreeSet<String> = modules.keys().cloned().collect();
    let mut out = Graph::new();
    for (module, files) in &modules {
        let mut uses = BTreeSet::new();
        for (file, top) in files {
            let text = std::fs::read_to_string(file)?;
            for used in referenced(&without_tests(&text), *top) {
                if used != *module && names.contains(&used) {
                    uses.insert(used);
                }
            }
        }
        out.insert(module.clone(), uses);
    }
    Ok(out)
}

fn rust_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            out.extend(rust_files(&path)?);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
    Ok(out)
}

/// The code before a trailing `#[cfg(test)]` module, without comment lines (a doc link
/// is no import).
fn without_tests(text: &str) -> String {
    let code = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    };
    code.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The first path segments after `crate::` (and `super::` in a crate root's child file).
fn referenced(text: &str, top: bool) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut prefixes = vec!["crate::"];
    if top {
        prefixes.push("super::");
    }
    for prefix in prefixes {
        let mut rest = text;
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().next_back();
            rest = &rest[i + prefix.len()..];
            // `$crate::` and `foo_crate::` are other things.
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
                continue;
            }
            if let Some(group) = rest.strip_prefix('{') {
                // The group's items at its own level, up to its closing brace.
                let mut depth = 0;
                let mut item = String::new();
                for c in group.chars() {
                    match c {
                        '{' => depth += 1,
                        '}' if depth == 0 => break,
                        '}' => depth -= 1,
                        ',' if depth == 0 => {
                            out.extend(first_segment(&item));
                            item.clear();
                            continue;
                        }
                        _ => {}
                    }
                    if depth == 0 {
                        item.push(c);
                    }
                }
                out.extend(first_segment(&item));
            } else {
                out.extend(first_segment(rest));
            }
        }
    }
    out
}

fn first_segment(s: &str) -> Option<String> {
    let name: String = s
        .trim_start()
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect();
    (!name.is_empty()).then_some(name)
}

/// Every elementary circle of the graph, each once, starting at its smallest module.
fn cycles(graph: &Graph) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for start in graph.keys() {
        let mut path = vec![start.clone()];
        walk(graph, start, start, &mut path, &mut out);
    }
    out
}

fn walk(graph: &Graph, start: &str, at: &str, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    for next in graph.get(at).into_iter().flatten() {
        if next == start {
            let mut cycle = path.clone();
            cycle.push(start.to_owned());
            out.push(cycle);
        } else if next.as_str() > start && !path.contains(next) {
            path.push(next.clone());
            walk(graph, start, next, path, out);
            path.pop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn references_in_paths_and_groups_are_found_and_others_are_not() {
        let text = "use crate::core::x;\nuse crate::{export::a, localize::{b, c}, neighbor};\n\
                    let y = crate::network::f(); $crate::no; my_crate::no;";
        let found: Vec<String> = referenced(text, false).into_iter().collect();
        assert_eq!(found, ["core", "export", "localize", "neighbor", "network"]);
        assert_eq!(
            referenced("use super::sink::X;", true)
                .into_iter()
                .collect::<Vec<_>>(),
            ["sink"]
        );
        assert!(referenced("use super::sink::X;", false).is_empty());
    }

    #[test]
    fn a_circle_is_found_once_and_a_chain_is_none() {
        let graph: Graph = [
            ("a", vec!["b"]),
            ("b", vec!["c"]),
            ("c", vec!["a"]),
            ("d", vec!["a"]),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v.into_iter().map(str::to_owned).collect()))
        .collect();
        assert_eq!(cycles(&graph), vec![vec!["a", "b", "c", "a"]]);
        let chain: Graph = [("a", vec!["b"]), ("b", vec![])]
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v.into_iter().map(str::to_owned).collect()))
            .collect();
        assert!(cycles(&chain).is_empty());
    }
}
