//! The layering of the crate, enforced: every core module may use only modules of earlier
//! layers (the order is the `LAYERS:` comment at the top of `src/lib.rs`), and inside a
//! folder module the files do not import each other in a loop. Reads the sources, so a new
//! upward `use crate::...` fails here before it becomes a tangle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// The layers of `src/lib.rs`: `LAYERS: a -> b | c -> d` (`|` = same layer, no imports
/// between them).
fn layers() -> Vec<Vec<String>> {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    let line = lib
        .lines()
        .find_map(|l| l.trim_start_matches('/').trim().strip_prefix("LAYERS:").map(str::to_string))
        .expect("src/lib.rs names its layers in a `// LAYERS: a -> b | c` comment");
    line.split("->").map(|g| g.split('|').map(|m| m.trim().to_string()).collect()).collect()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a file belongs to (`src/gan/train.rs` → `gan`, `src/solver/mod.rs` →
/// `solver`, `src/refine.rs` → `refine`); `None` for `lib.rs`.
fn module_of(path: &Path) -> Option<String> {
    let rel = path.strip_prefix(src()).unwrap();
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    if first == "lib.rs" || first == "bin" {
        return None; // the binary is its own crate and sees only the public API
    }
    Some(first.trim_end_matches(".rs").to_string())
}

/// Source text without comments (line comments and doc comments), so prose does not count.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// Every `crate::NAME` a file mentions.
fn crate_refs(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let before = rest[..i].chars().last();
        rest = &rest[i + 7..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue; // e.g. `ganpso_rs_crate::`
        }
        let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if !name.is_empty() {
            out.insert(name);
        }
    }
    out
}

#[test]
fn no_core_module_imports_a_later_layer() {
    let layers = layers();
    let rank: BTreeMap<String, usize> =
        layers.iter().enumerate().flat_map(|(i, g)| g.iter().map(move |m| (m.clone(), i))).collect();
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut bad = Vec::new();
    let mut seen = BTreeSet::new();
    for f in &files {
        let Some(m) = module_of(f) else { continue };
        seen.insert(m.clone());
        let Some(&r) = rank.get(&m) else {
            bad.push(format!("{}: module `{m}` is not in the LAYERS list of src/lib.rs", f.display()));
            continue;
        };
        for dep in crate_refs(&code(f)) {
            // Crate-root re-exports (`crate::Error`, `crate::Result`) belong to `error`.
            let dep_mod = match dep.as_str() {
                "Error" | "Result" => "error".to_string(),
                "Robot" | "preset" => "robot".to_string(),
                other => other.to_string(),
            };
            if dep_mod == m {
                continue;
            }
            match rank.get(&dep_mod) {
                Some(&dr) if dr < r => {}
                Some(_) => {
                    bad.push(format!("{}: `{m}` uses `crate::{dep}` of a later or same layer", f.display()))
                }
                None => bad.push(format!("{}: `crate::{dep}` is not a layered module", f.display())),
            }
        }
    }
    for m in rank.keys() {
        assert!(seen.contains(m), "LAYERS names `{m}`, which has no source file");
    }
    assert!(bad.is_empty(), "layering violations:\n{}", bad.join("\n"));
}

/// Sibling files a file of a folder module uses: `super::file::...`, or a name that the
/// folder's `mod.rs` re-exports from `file` (`use super::{Name}`).
fn sibling_refs(
    code: &str,
    siblings: &BTreeSet<String>,
    reexports: &BTreeMap<String, String>,
) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("super::") {
        rest = &rest[i + 7..];
        let body: String = if let Some(group) = rest.strip_prefix('{') {
            group.chars().take_while(|c| *c != '}').collect()
        } else {
            rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect()
        };
        for name in body.split(',').map(|s| s.trim().split("::").next().unwrap_or("").trim()) {
            if siblings.contains(name) {
                out.insert(name.to_string());
            } else if let Some(file) = reexports.get(name) {
                out.insert(file.clone());
            }
        }
    }
    out
}

/// `pub use file::{A, B}` lines of a `mod.rs`: name → file.
fn reexports(mod_rs: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let flat = mod_rs.replace('\n', " ");
    for stmt in flat.split(';') {
        let Some(rest) = stmt.trim().strip_prefix("pub use ") else { continue };
        let Some((file, names)) = rest.split_once("::") else { continue };
        let names = names.trim().trim_start_matches('{').trim_end_matches('}');
        for n in names.split(',') {
            let n = n.trim().rsplit(" as ").next().unwrap_or("").trim();
            if !n.is_empty() {
                out.insert(n.to_string(), file.trim().to_string());
            }
        }
    }
    out
}

fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for m in g.get(n).into_iter().flatten() {
            match state.get(m.as_str()).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|s| s == m).unwrap_or(0);
                    let mut cyc = stack[at..].to_vec();
                    cyc.push(m.clone());
                    return Some(cyc);
                }
                0 => {
                    if let Some(c) = visit(m, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in graph.keys() {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(n, graph, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn files_inside_a_folder_module_do_not_import_each_other_in_a_loop() {
    for entry in std::fs::read_dir(src()).unwrap() {
        let dir = entry.unwrap().path();
        if !dir.is_dir() || !dir.join("mod.rs").exists() {
            continue;
        }
        let mut files = Vec::new();
        rust_files(&dir, &mut files);
        files.retain(|f| f.parent() == Some(dir.as_path()));
        let stem = |f: &Path| f.file_stem().unwrap().to_str().unwrap().to_string();
        let siblings: BTreeSet<String> =
            files.iter().map(|f| stem(f)).filter(|s| s != "mod" && !s.contains("test")).collect();
        let rex = reexports(&code(&dir.join("mod.rs")));
        let mut graph = BTreeMap::new();
        for f in &files {
            let s = stem(f);
            if !siblings.contains(&s) {
                continue; // mod.rs and test files may use everything
            }
            let mut deps = sibling_refs(&code(f), &siblings, &rex);
            deps.remove(&s);
            graph.insert(s, deps);
        }
        if let Some(c) = find_cycle(&graph) {
            panic!("{}: files import each other in a loop: {}", dir.display(), c.join(" -> "));
        }
    }
}

#[test]
fn the_checker_sees_violations() {
    // The scanners themselves: an upward reference and a sibling loop are found.
    let refs = crate_refs("use crate::solver::solve;\nlet x = crate::gan::IkModel::new();");
    assert!(refs.contains("solver") && refs.contains("gan"));
    let sib: BTreeSet<String> = ["a", "b"].iter().map(|s| s.to_string()).collect();
    let rex: BTreeMap<String, String> = [("Thing".to_string(), "b".to_string())].into_iter().collect();
    assert!(sibling_refs("use super::{Thing, Other};", &sib, &rex).contains("b"));
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a".to_string(), ["b".to_string()].into_iter().collect()),
        ("b".to_string(), ["a".to_string()].into_iter().collect()),
    ]
    .into_iter()
    .collect();
    assert!(find_cycle(&g).is_some());
}
