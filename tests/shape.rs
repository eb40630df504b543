//! The shape of the source: no file under src/ over 600 lines, no function over 80 lines,
//! no `Result<_, String>`, no import circle between files, and every file a comment names
//! exists. A maintainer reads the house by its rooms; these keep the rooms small.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 600;
const MAX_FN_LINES: usize = 80;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sources() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&root().join("src"), &mut out);
    out
}

/// The text of a file with comments, string and character literals blanked (lines kept).
fn code_of(text: &str) -> String {
    let b: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == '*' && b[i + 1] == '/') {
                if b[i] == '\n' {
                    out.push('\n');
                }
                i += 1;
            }
            i += 2;
        } else if c == 'r'
            && (next == Some('"') || next == Some('#'))
            && (i == 0 || !(b[i - 1].is_alphanumeric() || b[i - 1] == '_'))
        {
            let mut j = i + 1;
            let mut hashes = 0;
            while j < b.len() && b[j] == '#' {
                hashes += 1;
                j += 1;
            }
            if j < b.len() && b[j] == '"' {
                j += 1;
                loop {
                    if j >= b.len() {
                        break;
                    }
                    if b[j] == '"' && (0..hashes).all(|h| b.get(j + 1 + h) == Some(&'#')) {
                        j += 1 + hashes;
                        break;
                    }
                    if b[j] == '\n' {
                        out.push('\n');
                    }
                    j += 1;
                }
                out.push_str("\"\"");
                i = j;
            } else {
                out.push(c);
                i += 1;
            }
        } else if c == '"' {
            i += 1;
            while i < b.len() && b[i] != '"' {
                if b[i] == '\\' {
                    i += 1;
                }
                if i < b.len() && b[i] == '\n' {
                    out.push('\n');
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else if c == '\'' {
            // a character literal ('x', '\n', '\''), not a lifetime
            let lit = match (next, b.get(i + 2), b.get(i + 3)) {
                (Some('\\'), _, _) => b[i + 2..].iter().position(|&x| x == '\'').map(|p| p + 3),
                (Some(_), Some('\''), _) => Some(3),
                _ => None,
            };
            match lit {
                Some(n) => {
                    out.push_str("' '");
                    i += n;
                }
                None => {
                    out.push(c);
                    i += 1;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root()).unwrap().display().to_string()
}

#[test]
fn no_source_file_is_over_600_lines() {
    let long: Vec<String> = sources()
        .iter()
        .filter_map(|p| {
            let n = std::fs::read_to_string(p).unwrap().lines().count();
            (n > MAX_FILE_LINES).then(|| format!("{}: {n} lines", rel(p)))
        })
        .collect();
    assert!(
        long.is_empty(),
        "over {MAX_FILE_LINES} lines:\n{}",
        long.join("\n")
    );
}

/// (name, first line, length in lines) of every function with a body.
fn functions(code: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = code.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let t = t.strip_prefix("pub ").or_else(|| {
            t.strip_prefix("pub(")
                .and_then(|r| r.split_once(") ").map(|(_, rest)| rest))
        });
        let t = t.unwrap_or(line.trim_start());
        let t = t.strip_prefix("const ").unwrap_or(t);
        let t = t.strip_prefix("unsafe ").unwrap_or(t);
        let Some(rest) = t.strip_prefix("fn ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let (mut depth, mut started) = (0i64, false);
        for (j, l) in lines.iter().enumerate().skip(i) {
            for ch in l.chars() {
                match ch {
                    '{' => {
                        depth += 1;
                        started = true;
                    }
                    '}' => depth -= 1,
                    ';' if !started && depth == 0 => break,
                    _ => {}
                }
            }
            if !started && l.contains(';') {
                break;
            }
            if started && depth == 0 {
                out.push((name.clone(), i + 1, j - i + 1));
                break;
            }
        }
    }
    out
}

#[test]
fn no_function_is_over_80_lines() {
    let mut long = Vec::new();
    for p in sources() {
        let code = code_of(&std::fs::read_to_string(&p).unwrap());
        for (name, line, n) in functions(&code) {
            if n > MAX_FN_LINES {
                long.push(format!("{}:{line}: fn {name}: {n} lines", rel(&p)));
            }
        }
    }
    assert!(
        long.is_empty(),
        "over {MAX_FN_LINES} lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn the_function_counter_counts_bodies_not_braces_in_text() {
    let code = code_of(
        "fn a() {\n    let s = \"{{{\";\n    let c = '{';\n    // {\n}\nfn b();\npub(crate) fn c<'a>(x: &'a str) {\n}\n",
    );
    let f = functions(&code);
    assert_eq!(
        f,
        vec![("a".to_string(), 1, 5), ("c".to_string(), 7, 2)],
        "{code}"
    );
}

/// Whether a `Result<…>` in `code` has `String` as its error type.
fn string_results(code: &str) -> Vec<usize> {
    let mut found = Vec::new();
    for (at, _) in code.match_indices("Result<") {
        if code[..at]
            .chars()
            .last()
            .is_some_and(|c| c.is_alphanumeric() || c == '_')
        {
            continue;
        }
        let args = &code[at + "Result<".len()..];
        let (mut depth, mut last_comma, mut end) = (0i64, None, None);
        for (k, ch) in args.char_indices() {
            match ch {
                '<' | '(' | '[' => depth += 1,
                '>' | ')' | ']' if depth == 0 => {
                    end = Some(k);
                    break;
                }
                '>' | ')' | ']' => depth -= 1,
                ',' if depth == 0 => last_comma = Some(k),
                _ => {}
            }
        }
        if let (Some(c), Some(e)) = (last_comma, end)
            && args[c + 1..e].trim() == "String"
        {
            found.push(code[..at].lines().count());
        }
    }
    found
}

#[test]
fn no_result_has_a_string_error() {
    let mut bad = Vec::new();
    for p in sources() {
        let code = code_of(&std::fs::read_to_string(&p).unwrap());
        for line in string_results(&code) {
            bad.push(format!("{}:{line}", rel(&p)));
        }
    }
    assert!(bad.is_empty(), "Result<_, String>:\n{}", bad.join("\n"));
    assert_eq!(string_results("fn f() -> Result<Vec<u8>, String> {}"), [1]);
    assert!(string_results("fn f() -> Result<String, Error> {}").is_empty());
}

/// The module path of a source file (`src/a/b.rs` and `src/a/b/mod.rs` → `a::b`).
fn module_of(p: &Path) -> Vec<String> {
    let r = p.strip_prefix(root().join("src")).unwrap();
    let mut parts: Vec<String> = r
        .iter()
        .map(|s| s.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// Every path a `use` tree names, its braces expanded (`a::{b, c::d}` → `a::b`, `a::c::d`).
fn expand(tree: &str) -> Vec<String> {
    let tree = tree.trim();
    let Some(open) = tree.find('{') else {
        return vec![tree.split(" as ").next().unwrap().trim().to_string()];
    };
    let prefix = &tree[..open];
    let inner = &tree[open + 1..tree.rfind('}').unwrap()];
    let (mut depth, mut start, mut items) = (0, 0, Vec::new());
    for (k, ch) in inner.char_indices() {
        match ch {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                items.push(&inner[start..k]);
                start = k + 1;
            }
            _ => {}
        }
    }
    items.push(&inner[start..]);
    items
        .into_iter()
        .filter(|i| !i.trim().is_empty())
        .flat_map(|i| expand(i).into_iter().map(move |x| format!("{prefix}{x}")))
        .collect()
}

/// The source files the `use` statements of `file` import from.
fn imports(file: &Path, code: &str, files: &BTreeMap<Vec<String>, PathBuf>) -> BTreeSet<PathBuf> {
    let here = module_of(file);
    // (inline test modules come last; their `super` is the file itself)
    let code = code.split("#[cfg(test)]").next().unwrap_or(code);
    let mut out = BTreeSet::new();
    for stmt in code.split(';') {
        // the statement's `use` keyword: a word of its own, first in the statement
        let Some(at) = stmt.rfind("use ").filter(|&k| {
            let before = stmt[..k].trim_end();
            let word_start = k == 0 || stmt[..k].ends_with(char::is_whitespace);
            let first = before.is_empty()
                || before.ends_with(['{', '}'])
                || before.ends_with("pub")
                || before.ends_with(')');
            word_start && first
        }) else {
            continue;
        };
        for path in expand(&stmt[at + 4..]) {
            let mut segs: Vec<&str> = path.split("::").map(str::trim).collect();
            let mut module: Vec<String> = match segs.first().copied() {
                Some("crate") => Vec::new(),
                Some("super") => {
                    let mut m = here.clone();
                    while segs.first() == Some(&"super") {
                        m.pop();
                        segs.remove(0);
                    }
                    segs.insert(0, "");
                    m
                }
                Some("self") => here.clone(),
                _ => continue, // another crate
            };
            segs.remove(0);
            // the deepest module of the path that is a file of its own
            let mut best = files.get(&module).cloned();
            for seg in segs {
                module.push(seg.to_string());
                if let Some(f) = files.get(&module) {
                    best = Some(f.clone());
                }
            }
            if let Some(f) = best
                && f != file
            {
                out.insert(f);
            }
        }
    }
    out
}

#[test]
fn no_file_imports_from_a_file_that_imports_from_it() {
    let srcs = sources();
    let files: BTreeMap<Vec<String>, PathBuf> = srcs
        .iter()
        .filter(|p| !p.ends_with("main.rs"))
        .map(|p| (module_of(p), p.clone()))
        .collect();
    let graph: BTreeMap<PathBuf, BTreeSet<PathBuf>> = srcs
        .iter()
        .filter(|p| !p.ends_with("main.rs") && !p.starts_with(root().join("src/cli")))
        .map(|p| {
            let code = code_of(&std::fs::read_to_string(p).unwrap());
            (p.clone(), imports(p, &code, &files))
        })
        .collect();
    // Depth-first search for a cycle, reporting the first one found.
    fn visit(
        node: &PathBuf,
        graph: &BTreeMap<PathBuf, BTreeSet<PathBuf>>,
        state: &mut BTreeMap<PathBuf, u8>,
        stack: &mut Vec<PathBuf>,
    ) -> Option<Vec<PathBuf>> {
        state.insert(node.clone(), 1);
        stack.push(node.clone());
        for next in graph.get(node).into_iter().flatten() {
            match state.get(next).copied() {
                Some(1) => {
                    let at = stack.iter().position(|p| p == next).unwrap();
                    let mut cycle = stack[at..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                Some(_) => {}
                None => {
                    if let Some(c) = visit(next, graph, state, stack) {
                        return Some(c);
                    }
                }
            }
        }
        stack.pop();
        state.insert(node.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for node in graph.keys() {
        if !state.contains_key(node) {
            let cycle = visit(node, &graph, &mut state, &mut Vec::new());
            let names: Vec<String> = cycle.iter().flatten().map(|p| rel(p)).collect();
            assert!(cycle.is_none(), "import circle: {}", names.join(" → "));
        }
    }
    assert_eq!(
        expand("a::{b, c::{d, e as f}}"),
        ["a::b", "a::c::d", "a::c::e"]
    );
}

#[test]
fn every_file_a_source_comment_names_exists() {
    let mut missing = Vec::new();
    let roots = [
        "src/", "docs/", "tests/", "benches/", "scripts/", "configs/", "assets/",
    ];
    for p in sources() {
        let text = std::fs::read_to_string(&p).unwrap();
        for (n, line) in text.lines().enumerate() {
            let Some(comment) = line.split_once("//").map(|(_, c)| c) else {
                continue;
            };
            for word in comment.split(|c: char| c.is_whitespace() || "()`,;:[]".contains(c)) {
                let word = word.trim_end_matches('.');
                let named = [".rs", ".md", ".toml", ".sh"]
                    .iter()
                    .any(|ext| word.ends_with(ext))
                    && word.contains('/')
                    && !word.contains("://")
                    && !word.contains('*');
                if !named {
                    continue;
                }
                let exists = if roots.iter().any(|r| word.starts_with(r)) {
                    root().join(word).exists()
                } else {
                    root().join("src").join(word).exists() || root().join(word).exists()
                };
                if !exists {
                    missing.push(format!("{}:{}: {word}", rel(&p), n + 1));
                }
            }
        }
    }
    assert!(
        missing.is_empty(),
        "named but missing:\n{}",
        missing.join("\n")
    );
}

/// The layers of the library, bottom first: a top-level module imports only from the layers
/// below its own. The physics (atomistic and fe, io, rs_cell, stress) stands on the base
/// alone; the scenes run it; analysis reads what the scenes wrote; the CLI (src/cli, the
/// binary) is above everything.
const LAYERS: &[&[&str]] = &[
    &["files", "stop", "parallel", "version"],
    &["error"],
    &["units"],
    &["atomistic", "fe"],
    &["io"],
    &["rs_cell"],
    &["stress"],
    &["output"],
    &["diagnostics"],
    &["scene"],
    &["analysis", "stability"],
    &["reproduce"],
];

/// The top-level modules the code of a file names (`crate::name`, `crate::{a, b::c}`), with
/// the line of each.
fn crate_paths(code: &str) -> Vec<(String, usize)> {
    let mut out = Vec::new();
    for (at, _) in code.match_indices("crate::") {
        if code[..at]
            .chars()
            .last()
            .is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$')
        {
            continue;
        }
        let line = code[..at].lines().count().max(1);
        let rest = &code[at + "crate::".len()..];
        let tree = match rest.strip_prefix('{') {
            Some(_) => {
                let mut depth = 0;
                let end = rest
                    .char_indices()
                    .find(|&(_, c)| {
                        depth += i32::from(c == '{') - i32::from(c == '}');
                        depth == 0
                    })
                    .map_or(rest.len(), |(k, _)| k + 1);
                expand(&rest[..end])
            }
            None => vec![rest.to_string()],
        };
        for path in tree {
            let name: String = path
                .trim()
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            out.push((name, line));
        }
    }
    out
}

#[test]
fn each_layer_imports_only_from_the_layers_below_it() {
    let layer_of = |m: &str| LAYERS.iter().position(|l| l.contains(&m));
    let mut bad = Vec::new();
    for p in sources() {
        let module = module_of(&p);
        let Some(top) = module.first().filter(|m| m.as_str() != "cli") else {
            continue; // lib.rs, main.rs and the CLI
        };
        let Some(own) = layer_of(top) else {
            bad.push(format!("{}: module `{top}` is in no layer", rel(&p)));
            continue;
        };
        let code = code_of(&std::fs::read_to_string(&p).unwrap());
        for (name, line) in crate_paths(&code) {
            if name == *top {
                continue;
            }
            match layer_of(&name) {
                Some(l) if l < own => {}
                _ => bad.push(format!(
                    "{}:{line}: `{top}` imports `crate::{name}`, which is not below it",
                    rel(&p)
                )),
            }
        }
    }
    assert!(bad.is_empty(), "layering:\n{}", bad.join("\n"));
    assert_eq!(
        crate_paths("use crate::{a, b::{c}};\nx = $crate::c + crate::io::f;"),
        [
            ("a".to_string(), 1),
            ("b".to_string(), 1),
            ("io".to_string(), 2)
        ]
    );
}
