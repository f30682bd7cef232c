//! The engine's layer order is a tested contract: every `crate::` path in the library's code
//! (imports and inline paths alike; comments and doc links are not code) runs from a module to
//! one of a strictly lower layer, and no two files of one module refer to each other in a circle.
//!
//! The order is written once, in the `Layers` block of `src/lib.rs`'s docs; this test reads it
//! from there, so the docs and the check cannot disagree. The library also holds no tests (its
//! module tests are in `tests/unit/`), since it has no unit-test target to run them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// The layers, lowest first, from the ```text block after "## Layers" in `src/lib.rs`.
fn layers() -> Vec<Vec<String>> {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    let docs: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .map(|l| l.strip_prefix(' ').unwrap_or(l))
        .collect();
    let start = docs
        .iter()
        .position(|l| l.trim() == "## Layers")
        .expect("src/lib.rs documents its layers under `## Layers`");
    let mut out = Vec::new();
    let mut inside = false;
    for l in &docs[start..] {
        if l.starts_with("```") {
            if inside {
                break;
            }
            inside = true;
            continue;
        }
        if inside {
            // `name: module module ...`, lowest layer first.
            let (_, mods) = l.split_once(':').expect("a layer line is `name: modules`");
            out.push(mods.split_whitespace().map(str::to_string).collect());
        }
    }
    assert!(out.len() > 3, "the layer block lists the layers");
    out
}

/// Source text with comments (line, doc and block) and string literals blanked out.
fn code_only(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if b[i..].starts_with(b"r#\"") && (i == 0 || !b[i - 1].is_ascii_alphanumeric()) {
            // A raw string: to the next `"#`.
            i += 3;
            while i < b.len() && !b[i..].starts_with(b"\"#") {
                i += 1;
            }
            i += 2;
            out.push_str("\"\"");
        } else if b[i] == b'"' && (i == 0 || b[i - 1] != b'\'') {
            // A string literal (raw strings in this tree hold no `crate::`).
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    i += 1;
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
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

/// `a::b::c` paths following `prefix` in `code` (`crate::x::{y, z::w}` gives `x::y`, `x::z::w`).
fn paths_after(code: &str, prefix: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(at) = rest.find(prefix) {
        let before = rest[..at].chars().last();
        rest = &rest[at + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        out.extend(expand(rest));
    }
    out
}

/// Expands the path at the start of `s` (with one level of `{...}` groups, nested allowed).
fn expand(s: &str) -> Vec<Vec<String>> {
    let mut head = Vec::new();
    let mut i = 0;
    let b = s.as_bytes();
    loop {
        let start = i;
        while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
            i += 1;
        }
        if i > start {
            head.push(s[start..i].to_string());
        }
        if s[i..].starts_with("::{") {
            i += 3;
            let mut depth = 1;
            let open = i;
            while i < b.len() && depth > 0 {
                match b[i] {
                    b'{' => depth += 1,
                    b'}' => depth -= 1,
                    _ => {}
                }
                i += 1;
            }
            let inner = &s[open..i - 1];
            let mut out = Vec::new();
            for part in split_top(inner) {
                for tail in expand(part.trim()) {
                    let mut p = head.clone();
                    p.extend(tail);
                    out.push(p);
                }
            }
            return out;
        } else if s[i..].starts_with("::") {
            i += 2;
        } else {
            return vec![head];
        }
    }
}

fn split_top(s: &str) -> Vec<&str> {
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, c) in s.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&s[start..]);
    parts
}

/// The module path of a source file: `src/gpu/context.rs` is `[gpu, context]`,
/// `src/gpu/mod.rs` is `[gpu]`, `src/lib.rs` is `[]`.
fn module_of(file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src()).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts
}

struct Tree {
    /// Every source file: module path -> code without comments.
    files: BTreeMap<Vec<String>, String>,
}

impl Tree {
    fn read() -> Self {
        let mut paths = Vec::new();
        rust_files(&src(), &mut paths);
        let files = paths
            .iter()
            .map(|p| {
                let text = std::fs::read_to_string(p).unwrap();
                (module_of(p), code_only(&text))
            })
            .collect();
        Self { files }
    }

    /// (from file, to top-level module) for every `crate::` path outside the file's own module.
    fn top_edges(&self) -> BTreeSet<(Vec<String>, String)> {
        let mut out = BTreeSet::new();
        for (m, code) in &self.files {
            for p in paths_after(code, "crate::") {
                let Some(to) = p.first() else { continue };
                if m.first() != Some(to) {
                    out.insert((m.clone(), to.clone()));
                }
            }
        }
        out
    }

    /// Edges between sibling files of one module (`super::x::..` or `crate::m::x::..` naming a
    /// sibling file `x`), not through the module's own `mod.rs`.
    fn sibling_edges(&self) -> BTreeSet<(Vec<String>, Vec<String>)> {
        let mut out = BTreeSet::new();
        for (m, code) in &self.files {
            if m.len() < 2 {
                continue;
            }
            let parent = &m[..m.len() - 1];
            let mut targets: Vec<Vec<String>> = paths_after(code, "super::")
                .into_iter()
                .map(|p| parent.iter().cloned().chain(p).collect())
                .collect();
            targets.extend(paths_after(code, "crate::"));
            for t in targets {
                if t.len() > parent.len() && t[..parent.len()] == *parent {
                    let sib: Vec<String> = t[..=parent.len()].to_vec();
                    if sib != *m && self.files.contains_key(&sib) {
                        out.insert((m.clone(), sib));
                    }
                }
            }
        }
        out
    }
}

#[test]
fn imports_run_from_higher_layers_to_lower_ones() {
    let layers = layers();
    let rank: BTreeMap<&str, usize> = layers
        .iter()
        .enumerate()
        .flat_map(|(i, l)| l.iter().map(move |m| (m.as_str(), i)))
        .collect();
    let tree = Tree::read();
    // Every top-level module of the library has a layer.
    let tops: BTreeSet<&String> = tree.files.keys().filter_map(|m| m.first()).collect();
    let unplaced: Vec<&&String> = tops
        .iter()
        .filter(|m| !rank.contains_key(m.as_str()))
        .collect();
    assert!(
        unplaced.is_empty(),
        "modules without a layer in src/lib.rs: {unplaced:?}"
    );
    let mut wrong = Vec::new();
    for (from, to) in tree.top_edges() {
        let Some(f) = from.first() else {
            continue; // lib.rs itself (the prelude) stands above every layer.
        };
        let (rf, rt) = (rank[f.as_str()], rank.get(to.as_str()).copied());
        match rt {
            Some(rt) if rt < rf => {}
            Some(rt) => wrong.push(format!(
                "src/{}: uses crate::{to} (layer {rt} `{}`) from layer {rf} `{}`",
                from.join("/"),
                layers[rt].join(" "),
                layers[rf].join(" ")
            )),
            None => wrong.push(format!("src/{}: uses unknown crate::{to}", from.join("/"))),
        }
    }
    assert!(
        wrong.is_empty(),
        "imports against the layer order:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn files_within_a_module_form_no_circle() {
    let tree = Tree::read();
    let edges = tree.sibling_edges();
    let mut next: BTreeMap<&Vec<String>, Vec<&Vec<String>>> = BTreeMap::new();
    for (a, b) in &edges {
        next.entry(a).or_default().push(b);
    }
    // Depth-first search for a back edge.
    fn visit<'a>(
        n: &'a Vec<String>,
        next: &BTreeMap<&'a Vec<String>, Vec<&'a Vec<String>>>,
        state: &mut BTreeMap<&'a Vec<String>, u8>,
        stack: &mut Vec<&'a Vec<String>>,
    ) -> Option<Vec<String>> {
        state.insert(n, 1);
        stack.push(n);
        for &m in next.get(n).map(|v| v.as_slice()).unwrap_or(&[]) {
            match state.get(m).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|x| *x == m).unwrap();
                    let mut c: Vec<String> = stack[at..].iter().map(|p| p.join("::")).collect();
                    c.push(m.join("::"));
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(m, next, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n, 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in next.keys() {
        if state.get(n).copied().unwrap_or(0) == 0 {
            let mut stack = Vec::new();
            if let Some(c) = visit(n, &next, &mut state, &mut stack) {
                panic!("a circle of files: {}", c.join(" -> "));
            }
        }
    }
}

#[test]
fn the_checker_sees_the_paths_it_must() {
    // Grouped imports, nested groups, inline paths; comments and strings are not code.
    let code = code_only(
        "use crate::a::{b, c::{d, e}};\n/// [`crate::z`]\nlet x = crate::f::g(); // crate::y\n\
         let s = \"crate::w\";",
    );
    let got: Vec<String> = paths_after(&code, "crate::")
        .into_iter()
        .map(|p| p.join("::"))
        .collect();
    assert_eq!(got, ["a::b", "a::c::d", "a::c::e", "f::g"]);
}

/// The library has no unit-test target (`test = false` in `Cargo.toml`: its module tests are in
/// `tests/unit/`, so a test build compiles the engine once), so a test module in `src/` would
/// never run: none may be there.
#[test]
fn the_library_holds_no_tests_that_would_not_run() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    files.sort();
    let mut found = Vec::new();
    for f in &files {
        let code = code_only(&std::fs::read_to_string(f).unwrap());
        for needle in ["cfg(test)", "#[test]"] {
            if code.contains(needle) {
                found.push(format!("{} ({needle})", f.display()));
            }
        }
    }
    assert!(files.len() > 20, "the library's files were read");
    assert!(
        found.is_empty(),
        "tests in the library, which `cargo test` does not build (move them to tests/unit/): {found:?}"
    );
}
