//! The module layout is a picture of the data flow: no module imports one
//! that imports it back, directly or around a longer loop. Read from the
//! sources: every `crate::…` and `super::…` path outside a file's tests is
//! an edge to the module file it names (a parent naming its child, or a
//! child its parent, is the tree, not an import). `CANNONBALL_LAYOUT_SRC`
//! points the test at another tree (to watch it fail on an older one).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Module = Vec<String>;

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn module_of(root: &Path, file: &Path) -> Module {
    let rel = file.strip_prefix(root).unwrap().with_extension("");
    let mut m: Module = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(m.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        m.pop();
    }
    m
}

/// The code of a file without its tests module and its line comments.
fn code(text: &str) -> String {
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    };
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn ident_char(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// The paths of a `use` tree or path expression starting at `s` (after a
/// leading `crate::` or `super::`s): `a::b`, `a::{b, c::d}`, nested.
fn paths(s: &str) -> Vec<Vec<String>> {
    let mut segs = Vec::new();
    let mut rest = s;
    loop {
        let n = rest.find(|c: char| !ident_char(c)).unwrap_or(rest.len());
        if n == 0 {
            break;
        }
        segs.push(rest[..n].to_string());
        rest = &rest[n..];
        if let Some(r) = rest.strip_prefix("::") {
            rest = r;
            if let Some(inner) = rest.strip_prefix('{') {
                // The group up to its matching brace, split at top-level commas.
                let mut depth = 1;
                let mut end = 0;
                for (i, c) in inner.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = i;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                let group = &inner[..end];
                let mut out = Vec::new();
                let (mut depth, mut start) = (0, 0);
                let mut items = Vec::new();
                for (i, c) in group.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => depth -= 1,
                        ',' if depth == 0 => {
                            items.push(&group[start..i]);
                            start = i + 1;
                        }
                        _ => {}
                    }
                }
                items.push(&group[start..]);
                for item in items {
                    for p in paths(item.trim()) {
                        out.push(segs.iter().cloned().chain(p).collect());
                    }
                }
                if out.is_empty() {
                    out.push(segs);
                }
                return out;
            }
        } else {
            break;
        }
    }
    vec![segs]
}

/// Edges from `m` (whose code is `src`) to the modules its paths name.
fn edges_of(m: &Module, src: &str, modules: &BTreeSet<Module>) -> BTreeSet<Module> {
    let mut out = BTreeSet::new();
    let b = src.as_bytes();
    let mut i = 0;
    while i < src.len() {
        let at = &src[i..];
        let boundary = i == 0 || !ident_char(src[..i].chars().next_back().unwrap());
        let (base, mut rest): (Module, &str) = if boundary && at.starts_with("crate::") {
            (Vec::new(), &at[7..])
        } else if boundary && at.starts_with("super::") {
            let mut up = 0;
            let mut r = at;
            while let Some(x) = r.strip_prefix("super::") {
                up += 1;
                r = x;
            }
            (m[..m.len().saturating_sub(up)].to_vec(), r)
        } else {
            i += 1;
            while i < b.len() && !src.is_char_boundary(i) {
                i += 1;
            }
            continue;
        };
        rest = rest.trim_start();
        for p in paths(rest) {
            let full: Module = base.iter().cloned().chain(p).collect();
            if let Some(k) = (1..=full.len())
                .rev()
                .find(|&k| modules.contains(&full[..k]))
            {
                out.insert(full[..k].to_vec());
            }
        }
        i += 1;
        while i < b.len() && !src.is_char_boundary(i) {
            i += 1;
        }
    }
    out.remove(m);
    out
}

fn related(a: &Module, b: &Module) -> bool {
    a.starts_with(b) || b.starts_with(a)
}

/// Groups of modules that import each other (strongly connected, more
/// than one module), each sorted.
fn cycles(graph: &BTreeMap<Module, BTreeSet<Module>>) -> Vec<Vec<String>> {
    // Kosaraju: finish order on the graph, then components on its reverse.
    fn visit(
        v: &Module,
        g: &BTreeMap<Module, BTreeSet<Module>>,
        seen: &mut BTreeSet<Module>,
        out: &mut Vec<Module>,
    ) {
        if !seen.insert(v.clone()) {
            return;
        }
        for w in g.get(v).into_iter().flatten() {
            visit(w, g, seen, out);
        }
        out.push(v.clone());
    }
    let mut order = Vec::new();
    let mut seen = BTreeSet::new();
    for v in graph.keys() {
        visit(v, graph, &mut seen, &mut order);
    }
    let mut rev: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
    for (a, bs) in graph {
        for b in bs {
            rev.entry(b.clone()).or_default().insert(a.clone());
        }
    }
    let mut seen = BTreeSet::new();
    let mut groups = Vec::new();
    for v in order.iter().rev() {
        let mut comp = Vec::new();
        visit(v, &rev, &mut seen, &mut comp);
        if comp.len() > 1 {
            let mut names: Vec<String> = comp.iter().map(|m| m.join("::")).collect();
            names.sort();
            groups.push(names);
        }
    }
    groups
}

#[test]
fn no_module_imports_one_that_imports_it_back() {
    let root = std::env::var_os("CANNONBALL_LAYOUT_SRC")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    let mut fs = Vec::new();
    files(&root, &mut fs);
    let modules: BTreeSet<Module> = fs.iter().map(|f| module_of(&root, f)).collect();
    let mut graph: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
    for f in &fs {
        let m = module_of(&root, f);
        let src = code(&std::fs::read_to_string(f).unwrap());
        let to: BTreeSet<Module> = edges_of(&m, &src, &modules)
            .into_iter()
            .filter(|t| !related(&m, t))
            .collect();
        graph.insert(m, to);
    }
    // The reading itself: files that surely import others are seen to.
    let engine = |s: &str| vec!["engine".to_string(), s.to_string()];
    assert!(graph[&engine("run")].contains(&engine("world")));
    assert!(graph.values().map(BTreeSet::len).sum::<usize>() > 100);
    let found = cycles(&graph);
    assert!(
        found.is_empty(),
        "modules that import each other (a loop in the data flow):\n{}",
        found
            .iter()
            .map(|g| format!("  {}", g.join(", ")))
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn the_reader_finds_grouped_and_nested_paths() {
    assert_eq!(
        paths("a::{b, c::{d, e}}::x"),
        vec![
            vec!["a".to_string(), "b".to_string()],
            vec!["a".into(), "c".into(), "d".into()],
            vec!["a".into(), "c".into(), "e".into()],
        ]
    );
    let modules: BTreeSet<Module> = [vec!["x".to_string()], vec!["x".into(), "y".into()]]
        .into_iter()
        .collect();
    let m = vec!["x".to_string(), "z".into()];
    let e = edges_of(
        &m,
        "use super::y::Thing;\nfn f() { crate::x::g() }",
        &modules,
    );
    assert_eq!(
        e,
        [vec!["x".to_string(), "y".into()], vec!["x".to_string()]]
            .into_iter()
            .collect()
    );
}
