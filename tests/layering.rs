//! The app's modules form no import cycle, at two levels: the top-level modules and folders
//! (`cli`, `scene/`, `desktop/`, ...), and every file's module among the others. A file names
//! what it uses as `crate::a::b` or `super::b`; following those names never comes back.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Graph = BTreeMap<String, BTreeSet<String>>;

/// Every `.rs` file under `dir` with its module path (`scene` for `scene/mod.rs`,
/// `scene::camera` for `scene/camera.rs`); `main` and `lib` are the crate's roots, not modules.
fn modules(dir: &Path, prefix: &str, out: &mut BTreeMap<String, PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
        let name = if prefix.is_empty() {
            stem.clone()
        } else {
            format!("{prefix}::{stem}")
        };
        if path.is_dir() {
            modules(&path, &name, out);
        } else if path.extension().is_some_and(|x| x == "rs") {
            let name = match stem.as_str() {
                "mod" => prefix.to_string(),
                "main" | "lib" if prefix.is_empty() => continue,
                _ => name,
            };
            out.insert(name, path);
        }
    }
}

/// The longest module path that `segments` starts with.
fn resolve(segments: &[String], known: &BTreeMap<String, PathBuf>) -> Option<String> {
    (1..=segments.len())
        .rev()
        .map(|n| segments[..n].join("::"))
        .find(|name| known.contains_key(name))
}

/// The path segments `text` starts with (`a::b::C(x)` gives a, b, C).
fn segments_at(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    loop {
        let name: String = rest
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() {
            return out;
        }
        rest = &rest[name.len()..];
        out.push(name);
        match rest.strip_prefix("::") {
            Some(next) => rest = next,
            None => return out,
        }
    }
}

/// Each file's module to the modules it names.
fn file_graph(src: &Path) -> Graph {
    let mut known = BTreeMap::new();
    modules(src, "", &mut known);
    let mut graph = Graph::new();
    for (module, path) in &known {
        let text = std::fs::read_to_string(path).unwrap();
        // A file's unit tests (an inline module, where `super` is the file) are not its uses.
        let text = text.split("#[cfg(test)]").next().unwrap();
        // `super` is the module one up: for `scene::camera` `scene`, for `scene` the root.
        let mut parent: Vec<String> = module.split("::").map(String::from).collect();
        parent.pop();
        let mut uses = BTreeSet::new();
        for (keyword, base) in [("crate::", Vec::new()), ("super::", parent)] {
            for (at, _) in text.match_indices(keyword) {
                let preceded_by_ident = text[..at]
                    .chars()
                    .next_back()
                    .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':');
                if preceded_by_ident {
                    continue;
                }
                let mut segments = base.clone();
                segments.extend(segments_at(&text[at + keyword.len()..]));
                if let Some(target) = resolve(&segments, &known)
                    && target != *module
                {
                    uses.insert(target);
                }
            }
        }
        graph.insert(module.clone(), uses);
    }
    graph
}

/// The same graph between top-level modules and folders only.
fn top_level(files: &Graph) -> Graph {
    let top = |m: &str| m.split("::").next().unwrap().to_string();
    let mut graph = Graph::new();
    for (module, uses) in files {
        let entry = graph.entry(top(module)).or_default();
        entry.extend(uses.iter().map(|u| top(u)).filter(|u| *u != top(module)));
    }
    graph
}

/// A cycle through the graph, as the modules along it, if there is one.
fn find_cycle(graph: &Graph) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &Graph,
        done: &mut BTreeSet<String>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        if let Some(start) = path.iter().position(|m| m == node) {
            let mut cycle = path[start..].to_vec();
            cycle.push(node.to_string());
            return Some(cycle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(next, graph, done, path) {
                return Some(cycle);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|m| visit(m, graph, &mut done, &mut Vec::new()))
}

fn app_graph() -> Graph {
    file_graph(
        &std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("src"),
    )
}

#[test]
fn the_app_folders_import_each_other_without_cycles() {
    let graph = top_level(&app_graph());
    for folder in ["cli", "commands", "desktop", "headless", "scene", "xr"] {
        assert!(graph.contains_key(folder), "{folder} is read: {graph:?}");
    }
    assert!(graph["desktop"].contains("scene"), "{graph:?}");
    // The scene is what every mode builds on: it knows no mode and no command line.
    assert!(graph["scene"].is_empty(), "{graph:?}");
    assert!(
        graph
            .iter()
            .all(|(m, uses)| m == "commands" || !uses.contains("cli")),
        "only the commands read clap's types: {graph:?}"
    );
    if let Some(cycle) = find_cycle(&graph) {
        panic!("import cycle between folders: {}", cycle.join(" -> "));
    }
}

#[test]
fn the_app_files_import_each_other_without_cycles() {
    let graph = app_graph();
    assert!(graph.len() > 30, "{graph:?}");
    assert!(
        graph["commands::bench"].contains("commands::segment"),
        "super:: is read: {graph:?}"
    );
    assert!(
        graph["desktop::panel"].contains("scene"),
        "a folder's mod.rs is a module: {graph:?}"
    );
    if let Some(cycle) = find_cycle(&graph) {
        panic!("import cycle between files: {}", cycle.join(" -> "));
    }
}

#[test]
fn a_cycle_is_found_where_there_is_one() {
    let graph: Graph = [("a", "b"), ("b", "c"), ("c", "a")]
        .into_iter()
        .map(|(m, n)| (m.to_string(), BTreeSet::from([n.to_string()])))
        .collect();
    assert_eq!(
        find_cycle(&graph).map(|c| c.join(" -> ")),
        Some("a -> b -> c -> a".to_string())
    );
}
