//! The house rules that hold the code's shape, as tests: no source file over 800
//! lines, and no import circle between the top-level modules of `shared` or the rooms
//! of `plant` (ARCHITECTURE.md, "Architecture invariant"). Function length is held by
//! clippy's `too_many_lines` (`[workspace.lints]`). The repository stands alone: its
//! documents name only files inside it, and it carries its licence and citation.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use integration::repo_root;

const MAX_LINES: usize = 800;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    files_ending(dir, "rs", out);
}

fn files_ending(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name();
        if name == "target" || name == "node_modules" || name.to_string_lossy().starts_with('.') {
            continue;
        }
        if p.is_dir() {
            files_ending(&p, ext, out);
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

#[test]
fn no_source_file_is_over_800_lines() {
    let root = repo_root();
    let mut files = Vec::new();
    for top in ["shared", "plant", "rsu", "vehicle", "tests"] {
        rust_files(&root.join(top), &mut files);
    }
    assert!(files.len() > 50, "found only {} files", files.len());
    let long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).ok()?.lines().count();
            (n > MAX_LINES).then(|| format!("{}: {n} lines", f.display()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "split these (a file is one concern):\n{}",
        long.join("\n")
    );
}

/// `crate::<module>` references of each top-level module of the crate at `src`
/// (outside its unit tests), to the other top-level modules.
fn module_imports(src: &Path, modules: &[&str]) -> BTreeMap<String, BTreeSet<String>> {
    let mut graph = BTreeMap::new();
    for m in modules {
        let mut files = Vec::new();
        let file = src.join(format!("{m}.rs"));
        if file.is_file() {
            files.push(file);
        }
        rust_files(&src.join(m), &mut files);
        let mut uses = BTreeSet::new();
        for f in files.iter().filter(|f| !f.ends_with("tests.rs")) {
            let text = std::fs::read_to_string(f).unwrap();
            // Unit tests may reach anywhere; doc comments only name things.
            let code = text.split("#[cfg(test)]").next().unwrap_or("");
            for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
                for (i, _) in line.match_indices("crate::") {
                    let rest = &line[i + "crate::".len()..];
                    let name: String = rest
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect();
                    if name != *m && modules.contains(&name.as_str()) {
                        uses.insert(name);
                    }
                }
            }
        }
        graph.insert(m.to_string(), uses);
    }
    graph
}

/// A circle in `graph`, if there is one (depth-first search).
fn a_circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        g: &BTreeMap<String, BTreeSet<String>>,
        node: &str,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == node) {
            let mut circle = path[at..].to_vec();
            circle.push(node.to_string());
            return Some(circle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in g.get(node).into_iter().flatten() {
            if let Some(c) = visit(g, next, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|k| visit(graph, k, &mut Vec::new(), &mut done))
}

#[test]
fn no_import_circle_between_modules() {
    let root = repo_root();
    let shared = [
        "arrival",
        "channel",
        "dynamics",
        "emissions",
        "faults",
        "fleet",
        "input",
        "msg",
        "policy",
        "profile",
        "radio",
        "rng",
        "signal",
    ];
    let plant = [
        "launch",
        "world",
        "recording",
        "live",
        "inspect",
        "figures",
        "experiments",
    ];
    for (src, modules) in [
        (root.join("shared/src"), &shared[..]),
        (root.join("plant/src"), &plant[..]),
    ] {
        let graph = module_imports(&src, modules);
        // The reader found the imports it should (a broken reader would pass vacuously).
        assert!(graph.values().any(|u| !u.is_empty()), "{graph:?}");
        if let Some(circle) = a_circle(&graph) {
            panic!("{}: import circle {}", src.display(), circle.join(" -> "));
        }
    }
    // The rooms of the plant import in one direction: an offline tool never reaches into
    // a live run.
    let graph = module_imports(&root.join("plant/src"), &plant);
    for offline in ["inspect", "figures", "recording", "world"] {
        assert!(
            !graph[offline].contains("launch")
                && !graph[offline].contains("experiments")
                && !graph[offline].contains("live"),
            "{offline} imports {:?}",
            graph[offline]
        );
    }
}

#[test]
fn a_circle_is_found() {
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["c"]),
        ("c", vec!["a"]),
        ("d", vec![]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
    .collect();
    assert_eq!(
        a_circle(&g),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
    let mut acyclic = g.clone();
    acyclic.get_mut("c").unwrap().clear();
    assert_eq!(a_circle(&acyclic), None);
}

/// The paths a Markdown file names: its links' targets, and the backticked
/// repository paths (starting with a top-level folder, ending in a file type), each
/// with the line it is on.
fn named_paths(text: &str) -> Vec<(usize, String)> {
    let mut named = Vec::new();
    for (i, line) in text.lines().enumerate() {
        for link in line.split("](").skip(1) {
            let target = link.split([')', '#', ' ']).next().unwrap_or("");
            if !target.is_empty() && !target.contains("://") && !target.starts_with("mailto:") {
                named.push((i + 1, target.to_string()));
            }
        }
        for (k, quoted) in line.split('`').enumerate() {
            let tops = [
                "fleets/", "tests/", "plant/", "shared/", "rsu/", "vehicle/", ".ci/",
            ];
            let file_like = [".md", ".toml", ".rs", ".py", ".sh", ".cff", ".json", ".ts"]
                .iter()
                .any(|x| quoted.ends_with(x));
            let plain = !quoted.contains([' ', '*', '<', '{', '$']);
            if k % 2 == 1 && file_like && plain && tops.iter().any(|t| quoted.starts_with(t)) {
                named.push((i + 1, quoted.to_string()));
            }
        }
    }
    named
}

#[test]
fn the_docs_stay_inside_the_repository() {
    let root = repo_root();
    for file in [
        "LICENSE",
        "CITATION.cff",
        "README.md",
        "ARCHITECTURE.md",
        "BENCHMARKS.md",
    ] {
        assert!(root.join(file).is_file(), "{file} is missing");
    }
    let licence = std::fs::read_to_string(root.join("LICENSE")).unwrap();
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    assert!(
        licence.contains("Apache License") && licence.contains("Version 2.0"),
        "LICENSE is not the Apache-2.0 text"
    );
    assert!(
        manifest.contains("license = \"Apache-2.0\""),
        "Cargo.toml's licence"
    );
    let mut docs = Vec::new();
    files_ending(&root, "md", &mut docs);
    assert!(docs.len() > 8, "found only {} documents", docs.len());
    let mut wrong = Vec::new();
    for doc in &docs {
        let text = std::fs::read_to_string(doc).unwrap();
        let shown = doc.strip_prefix(&root).unwrap_or(doc).display().to_string();
        for (n, line) in text.lines().enumerate() {
            if line.contains("../shared/") {
                wrong.push(format!("{shown}:{}: points outside the repository", n + 1));
            }
        }
        for (n, path) in named_paths(&text) {
            let from_doc = doc.parent().unwrap().join(&path);
            if !from_doc.exists() && !root.join(&path).exists() {
                wrong.push(format!("{shown}:{n}: names {path}, which is not there"));
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn a_document_path_is_found_in_links_and_quotes() {
    let text = "see [the notes](fleets/PAPER.md#notes) and `tests/sumo/README.md`,\n\
                not `cargo test`, `fleets/*.toml` or [a site](https://mcap.dev)";
    assert_eq!(
        named_paths(text),
        vec![
            (1, "fleets/PAPER.md".to_string()),
            (1, "tests/sumo/README.md".to_string())
        ]
    );
}
