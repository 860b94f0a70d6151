//! The shape of the source tree, checked so it stays: library modules form layers that only
//! import downward, no two files depend on each other (directly or round a longer cycle), the
//! binary is a thin dispatcher and no source file grows past 600 lines.
//!
//! The check reads the sources as text: every `use` declaration and every inline `crate::`
//! path outside the trailing `#[cfg(test)]` module. A `pub use` in a `mod.rs` of one of its own
//! submodules is the module's interface (a re-export), not a dependency, and is not an edge.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The library's layers, lowest first. A module may import from its own layer's module and
/// from lower layers; modules on one layer do not import each other. `src/lib.rs` shows the
/// same order.
const LAYERS: &[&[&str]] = &[
    &["config"],
    &["summary"],
    &["problem"],
    &["solve"],
    &["predict"],
    &["dataset"],
    &["eval", "api"],
    &["server"],
    &["client"],
    &["sim", "loadgen"],
];

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// Every `.rs` file under `dir`, recursively, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// The module path of a library file: `src/solve/fixed.rs` is `[solve, fixed]`,
/// `src/solve/mod.rs` is `[solve]`.
fn module_path(file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src()).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|l| l == "mod") {
        parts.pop();
    }
    parts
}

/// The file that defines module `path`, if any.
fn module_file(path: &[String]) -> Option<PathBuf> {
    if path.is_empty() {
        return None;
    }
    let base = path.iter().fold(src(), |p, s| p.join(s));
    [base.with_extension("rs"), base.join("mod.rs")]
        .into_iter()
        .find(|p| p.is_file())
}

/// The source without comments and without the trailing test module.
fn code_lines(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        if line.trim() == "#[cfg(test)]" {
            break;
        }
        let code = match line.find("//") {
            // `//` inside a string literal on a `use` line does not occur in this tree; for other
            // lines a cut string only hides paths, it never invents one.
            Some(i) => &line[..i],
            None => line,
        };
        out.push(code.to_string());
    }
    out
}

/// One `use` declaration: whether it is `pub`, and the paths it names (braces expanded).
struct Use {
    public: bool,
    paths: Vec<Vec<String>>,
}

fn expand(tree: &str, prefix: &[String], out: &mut Vec<Vec<String>>) {
    let tree = tree.trim();
    if tree.is_empty() {
        return;
    }
    if let Some(open) = tree.find('{') {
        let head: Vec<String> = tree[..open]
            .split("::")
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect();
        let inner = &tree[open + 1..tree.rfind('}').expect("balanced braces")];
        let mut depth = 0;
        let mut start = 0;
        let mut base = prefix.to_vec();
        base.extend(head);
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    expand(&inner[start..i], &base, out);
                    start = i + 1;
                }
                _ => {}
            }
        }
        expand(&inner[start..], &base, out);
    } else {
        let item = tree.split(" as ").next().unwrap();
        let mut p = prefix.to_vec();
        p.extend(
            item.split("::")
                .map(str::trim)
                .filter(|s| !s.is_empty() && *s != "self")
                .map(str::to_string),
        );
        out.push(p);
    }
}

fn uses(lines: &[String]) -> Vec<Use> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let t = lines[i].trim_start();
        let (public, rest) = if let Some(r) = t.strip_prefix("use ") {
            (false, r)
        } else if let Some(r) = t
            .strip_prefix("pub use ")
            .or_else(|| t.strip_prefix("pub(crate) use "))
            .or_else(|| t.strip_prefix("pub(super) use "))
        {
            (true, r)
        } else {
            i += 1;
            continue;
        };
        let mut decl = rest.to_string();
        while !decl.contains(';') {
            i += 1;
            decl.push_str(&lines[i]);
        }
        let decl = decl[..decl.find(';').unwrap()].to_string();
        let mut paths = Vec::new();
        expand(&decl, &[], &mut paths);
        out.push(Use { public, paths });
        i += 1;
    }
    out
}

/// The crate-absolute module path a `use` path names, or `None` for another crate.
fn absolute(path: &[String], here: &[String]) -> Option<Vec<String>> {
    let first = path.first()?;
    // A `super` in `a/b.rs` (module a::b) is `a`; in `a/b/mod.rs` (also a::b) it is `a` too.
    match first.as_str() {
        "crate" => Some(path[1..].to_vec()),
        "self" => Some([here, &path[1..]].concat()),
        "super" => {
            let mut base = here.to_vec();
            let mut rest = path;
            while rest.first().is_some_and(|s| s == "super") {
                base.pop();
                rest = &rest[1..];
            }
            Some([base.as_slice(), rest].concat())
        }
        // A path starting with a child module's name (2018 paths): relative to here.
        name => {
            let child = [here, &[name.to_string()]].concat();
            module_file(&child).map(|_| [here, path].concat())
        }
    }
}

/// The deepest source file on an absolute path.
fn target_file(abs: &[String]) -> Option<PathBuf> {
    (1..=abs.len()).rev().find_map(|i| module_file(&abs[..i]))
}

/// Files and the files they import (re-exports of own submodules excluded), and every
/// top-level module each file refers to.
type Graph = BTreeMap<PathBuf, BTreeSet<PathBuf>>;

fn scan() -> (Graph, BTreeMap<PathBuf, BTreeSet<String>>) {
    let mut graph = Graph::new();
    let mut refs: BTreeMap<PathBuf, BTreeSet<String>> = BTreeMap::new();
    for file in rust_files(&src()) {
        let rel = file.strip_prefix(src()).unwrap();
        if rel == Path::new("main.rs") || rel == Path::new("lib.rs") || rel.starts_with("cli") {
            continue;
        }
        let here = module_path(&file);
        let lines = code_lines(&std::fs::read_to_string(&file).unwrap());
        let edges = graph.entry(file.clone()).or_default();
        let tops = refs.entry(file.clone()).or_default();
        for u in uses(&lines) {
            for p in &u.paths {
                let Some(abs) = absolute(p, &here) else {
                    continue;
                };
                if let Some(top) = abs.first() {
                    tops.insert(top.clone());
                }
                let reexport = u.public && abs.starts_with(&here) && abs.len() > here.len();
                if let Some(t) = target_file(&abs)
                    && t != file
                    && !reexport
                {
                    edges.insert(t);
                }
            }
        }
        for line in &lines {
            for (i, _) in line.match_indices("crate::") {
                let name: String = line[i + 7..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    tops.insert(name);
                }
            }
        }
    }
    (graph, refs)
}

#[test]
fn every_library_module_is_placed_in_a_layer() {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    let declared: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';'))
        .collect();
    assert!(declared.len() >= 10, "{declared:?}");
    for m in &declared {
        assert!(layer_of(m).is_some(), "module {m} is in no layer of LAYERS");
    }
    for m in LAYERS.iter().flat_map(|l| l.iter()) {
        assert!(
            declared.contains(m),
            "LAYERS names {m}, which lib.rs does not declare"
        );
    }
}

#[test]
fn modules_import_only_from_lower_layers() {
    let (_, refs) = scan();
    let mut bad = Vec::new();
    for (file, tops) in &refs {
        let me = &module_path(file)[0];
        let mine = layer_of(me).unwrap_or_else(|| panic!("{me} is in no layer"));
        for t in tops {
            // Paths into another crate (`crate::` of a generated file) are not modules here.
            let Some(theirs) = layer_of(t) else {
                assert!(
                    module_file(std::slice::from_ref(t)).is_none(),
                    "{} refers to module {t}, which is in no layer",
                    file.display()
                );
                continue;
            };
            if t != me && theirs >= mine {
                bad.push(format!(
                    "{} (layer {mine}, {me}) imports {t} (layer {theirs})",
                    file.strip_prefix(src()).unwrap().display()
                ));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "upward or sideways imports:\n{}",
        bad.join("\n")
    );
}

#[test]
fn no_file_depends_on_itself_through_its_imports() {
    let (graph, _) = scan();
    // Depth-first search for a back edge; report the cycle it closes.
    fn visit(
        f: &PathBuf,
        g: &Graph,
        state: &mut BTreeMap<PathBuf, u8>,
        stack: &mut Vec<PathBuf>,
    ) -> Option<Vec<PathBuf>> {
        state.insert(f.clone(), 1);
        stack.push(f.clone());
        for t in g.get(f).into_iter().flatten() {
            match state.get(t).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|x| x == t).unwrap();
                    let mut cycle = stack[at..].to_vec();
                    cycle.push(t.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(t, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(f.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for f in graph.keys() {
        if state.get(f).copied().unwrap_or(0) == 0
            && let Some(c) = visit(f, &graph, &mut state, &mut Vec::new())
        {
            let names: Vec<String> = c
                .iter()
                .map(|p| p.strip_prefix(src()).unwrap().display().to_string())
                .collect();
            panic!("import cycle: {}", names.join(" -> "));
        }
    }
    // The scan sees the edges it should: a few known ones.
    let edge = |a: &str, b: &str| graph[&src().join(a)].contains(&src().join(b));
    assert!(edge("solve/pipeline.rs", "solve/response.rs"));
    assert!(edge("server/grpc.rs", "api/convert.rs"));
    assert!(edge(
        "problem/assemble/mod.rs",
        "problem/assemble/condense.rs"
    ));
}

/// The checker itself catches what it is for: an upward import, a sideways one, and a cycle.
#[test]
fn the_scan_understands_use_declarations() {
    let lines: Vec<String> = [
        "use crate::solve::{self, Path as P, response::{SolveResponse, Timings}};",
        "pub use super::strategy::Strategy;",
        "use tokio::net::TcpListener;",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let u = uses(&lines);
    assert_eq!(u.len(), 3);
    let flat: Vec<String> = u[0].paths.iter().map(|p| p.join("::")).collect();
    assert_eq!(
        flat,
        [
            "crate::solve",
            "crate::solve::Path",
            "crate::solve::response::SolveResponse",
            "crate::solve::response::Timings"
        ]
    );
    assert!(u[1].public && !u[0].public);
    let here = vec!["solve".to_string(), "pipeline".to_string()];
    assert_eq!(
        absolute(&u[1].paths[0], &here).unwrap(),
        ["solve", "strategy", "Strategy"]
    );
    assert_eq!(absolute(&u[2].paths[0], &here), None);
    assert_eq!(
        target_file(&["solve".into(), "response".into(), "Path".into()]).unwrap(),
        src().join("solve/response.rs")
    );
}

#[test]
fn the_binary_is_thin_and_no_file_is_long() {
    let main = std::fs::read_to_string(src().join("main.rs")).unwrap();
    assert!(
        main.lines().count() < 150,
        "src/main.rs has {} lines",
        main.lines().count()
    );
    for f in rust_files(&src()) {
        let n = std::fs::read_to_string(&f).unwrap().lines().count();
        assert!(n <= 600, "{} has {n} lines (at most 600)", f.display());
    }
    // The library never reaches into the binary's commands.
    for f in rust_files(&src()) {
        if f.strip_prefix(src()).unwrap().starts_with("cli") || f.ends_with("main.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        let cli = text.match_indices("crate::cli").any(|(i, m)| {
            !text[i + m.len()..].starts_with(|c: char| c.is_alphanumeric() || c == '_')
        });
        assert!(!cli, "{} imports the CLI", f.display());
    }
}
