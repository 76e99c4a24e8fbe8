//! The library's floors, checked: every `crate::` and `super::` path in the non-test code
//! of `src/` and of the core crate (`crates/core/src/`) names a module on the same floor as
//! the file or on a floor below it; each floor names only the runtime, transport and
//! database crates it may; and the core crate's dependency tree holds none of them.
//!
//! The floors are read from the module documentation of `src/lib.rs` (its numbered list);
//! `crates/core/src/lib.rs` must list the core's floors alike, and ARCHITECTURE.md the
//! same floors in the same order. Files and items under
//! `#[cfg(test)]` are skipped: tests may reach anywhere. Comments and string literals are
//! skipped too, so a doc comment that names a higher floor is not an import.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Same-floor modules that must not use each other: the two front ends are thin adapters
/// over `app`, never over each other (ARCHITECTURE.md).
const APART: [(&str, &str); 2] = [("http", "grpc"), ("grpc", "http")];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The server's library root and the core crate's: the server re-exports the core's
/// modules under their own names, so `crate::game` means one module in either.
fn lib_roots() -> [PathBuf; 2] {
    [
        root().join("src/lib.rs"),
        root().join("crates/core/src/lib.rs"),
    ]
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

// ---------------------------------------------------------------------------------------
// A small Rust lexer: identifiers and punctuation with their line, nothing else.

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    /// `::`
    Path,
    Punct(char),
}

#[derive(Clone, Debug)]
struct Token {
    tok: Tok,
    line: usize,
}

/// The tokens of `src` that matter for paths; comments, string, byte-string, raw-string and
/// character literals, numbers and lifetimes are dropped.
fn lex(src: &str) -> Vec<Token> {
    let c: Vec<char> = src.chars().collect();
    let (mut i, mut line) = (0, 1);
    let mut out = Vec::new();
    let count_lines = |from: usize, to: usize| c[from..to].iter().filter(|&&x| x == '\n').count();
    while i < c.len() {
        let ch = c[i];
        let next = c.get(i + 1).copied();
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && next == Some('/') {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && next == Some('*') {
            // Block comments nest in Rust.
            let (start, mut depth) = (i, 0);
            loop {
                if i >= c.len() {
                    break;
                }
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            line += count_lines(start, i);
        } else if let Some(end) = raw_string_end(&c, i) {
            line += count_lines(i, end);
            i = end;
        } else if ch == '"' || (ch == 'b' && next == Some('"')) {
            let start = i;
            i += if ch == 'b' { 2 } else { 1 };
            while i < c.len() && c[i] != '"' {
                i += if c[i] == '\\' { 2 } else { 1 };
            }
            i += 1;
            line += count_lines(start, i.min(c.len()));
        } else if ch == '\'' || (ch == 'b' && next == Some('\'')) {
            // A character literal ('x', '\n', '\u{7f}', b'x') or a lifetime ('a).
            let j = if ch == 'b' { i + 1 } else { i };
            if c.get(j + 1) == Some(&'\\') {
                // Past the backslash and the escaped character, to the closing quote.
                let mut k = j + 3;
                while k < c.len() && c[k] != '\'' {
                    k += 1;
                }
                i = k + 1;
            } else if c.get(j + 2) == Some(&'\'') {
                i = j + 3;
            } else {
                // A lifetime or a label: skip the quote and its name.
                i = j + 1;
                while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                    i += 1;
                }
            }
        } else if ch.is_ascii_digit() {
            // `1.5`, `0x7f`, `1_000u64`; `0..n` stops before the range.
            while i < c.len()
                && (c[i].is_alphanumeric()
                    || c[i] == '_'
                    || (c[i] == '.' && c.get(i + 1).is_some_and(|d| d.is_ascii_digit())))
            {
                i += 1;
            }
        } else if ch.is_alphabetic() || ch == '_' {
            // `r#name` is the identifier `name`.
            if ch == 'r' && next == Some('#') && is_ident_char(c.get(i + 2)) {
                i += 2;
            }
            let start = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            let word: String = c[start..i].iter().collect();
            out.push(Token {
                tok: Tok::Ident(word),
                line,
            });
        } else if ch == ':' && next == Some(':') {
            out.push(Token {
                tok: Tok::Path,
                line,
            });
            i += 2;
        } else {
            out.push(Token {
                tok: Tok::Punct(ch),
                line,
            });
            i += 1;
        }
    }
    out
}

/// Where a raw string (`r"…"`, `r#"…"#`, `br##"…"##`) that starts at `i` ends.
fn raw_string_end(c: &[char], i: usize) -> Option<usize> {
    let mut j = i;
    if c.get(j) == Some(&'b') {
        j += 1;
    }
    if c.get(j) != Some(&'r') {
        return None;
    }
    j += 1;
    let mut hashes = 0;
    while c.get(j) == Some(&'#') {
        hashes += 1;
        j += 1;
    }
    if c.get(j) != Some(&'"') {
        return None;
    }
    j += 1;
    while j < c.len() {
        if c[j] == '"' && (0..hashes).all(|k| c.get(j + 1 + k) == Some(&'#')) {
            return Some(j + 1 + hashes);
        }
        j += 1;
    }
    Some(c.len())
}

fn is_ident_char(c: Option<&char>) -> bool {
    c.is_some_and(|c| c.is_alphanumeric() || *c == '_')
}

fn is_punct(t: Option<&Token>, p: char) -> bool {
    t.is_some_and(|t| t.tok == Tok::Punct(p))
}

fn ident(t: Option<&Token>) -> Option<&str> {
    match t.map(|t| &t.tok) {
        Some(Tok::Ident(s)) => Some(s),
        _ => None,
    }
}

/// The tokens with every item under `#[cfg(test)]` removed, and the names of the
/// out-of-line modules declared under it (`#[cfg(test)] mod tests;`).
fn without_test_items(tokens: &[Token]) -> (Vec<Token>, Vec<String>) {
    let (mut out, mut test_mods) = (Vec::new(), Vec::new());
    let mut i = 0;
    while i < tokens.len() {
        if !is_cfg_test(&tokens[i..]) {
            out.push(tokens[i].clone());
            i += 1;
            continue;
        }
        i += 7;
        // Further attributes of the same item.
        while is_punct(tokens.get(i), '#') && is_punct(tokens.get(i + 1), '[') {
            i = skip_group(tokens, i + 1);
        }
        // The item: up to its `;`, or through its first `{ ... }` group.
        let start = i;
        while i < tokens.len() && !is_punct(tokens.get(i), ';') && !is_punct(tokens.get(i), '{') {
            i = if is_punct(tokens.get(i), '(') || is_punct(tokens.get(i), '[') {
                skip_group(tokens, i)
            } else {
                i + 1
            };
        }
        if is_punct(tokens.get(i), ';') {
            if let Some(k) = (start..i).find(|&k| ident(tokens.get(k)) == Some("mod"))
                && let Some(name) = ident(tokens.get(k + 1))
            {
                test_mods.push(name.to_string());
            }
            i += 1;
        } else {
            i = skip_group(tokens, i);
        }
    }
    (out, test_mods)
}

/// `#[cfg(test)]` at the start of `t`.
fn is_cfg_test(t: &[Token]) -> bool {
    t.len() >= 7
        && is_punct(t.first(), '#')
        && is_punct(t.get(1), '[')
        && ident(t.get(2)) == Some("cfg")
        && is_punct(t.get(3), '(')
        && ident(t.get(4)) == Some("test")
        && is_punct(t.get(5), ')')
        && is_punct(t.get(6), ']')
}

/// The index just past the bracketed group that opens at `open`.
fn skip_group(tokens: &[Token], open: usize) -> usize {
    let mut depth = 0;
    let mut i = open;
    while i < tokens.len() {
        match tokens[i].tok {
            Tok::Punct('(' | '[' | '{') => depth += 1,
            Tok::Punct(')' | ']' | '}') => {
                depth -= 1;
                if depth == 0 {
                    return i + 1;
                }
            }
            _ => {}
        }
        i += 1;
    }
    tokens.len()
}

/// A use of a top-level module: which one, and on which line.
#[derive(Debug, PartialEq)]
struct Use {
    module: String,
    line: usize,
}

/// The top-level modules that the code of module `path` (inside the crate, e.g.
/// `["report", "reproduce"]`) names through `crate::` or `super::` paths, and the
/// out-of-line modules it declares outside test code.
fn scan(path: &[String], src: &str) -> (Vec<Use>, Vec<String>, Vec<String>) {
    let (tokens, test_mods) = without_test_items(&lex(src));
    let mut uses = Vec::new();
    let mut children = Vec::new();
    // Inline modules (`mod pb { ... }`) shift what `super` means: (name, brace depth).
    let mut inline: Vec<(String, usize)> = Vec::new();
    let mut depth = 0usize;
    let mut i = 0;
    while i < tokens.len() {
        let t = &tokens[i];
        match &t.tok {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => {
                if inline.last().is_some_and(|(_, d)| *d == depth) {
                    inline.pop();
                }
                depth = depth.saturating_sub(1);
            }
            Tok::Ident(w) if w == "mod" => {
                if let Some(name) = ident(tokens.get(i + 1)) {
                    if is_punct(tokens.get(i + 2), ';') && inline.is_empty() {
                        children.push(name.to_string());
                    } else if is_punct(tokens.get(i + 2), '{') {
                        inline.push((name.to_string(), depth + 1));
                    }
                }
            }
            Tok::Ident(w)
                if w == "crate" && tokens.get(i + 1).map(|t| &t.tok) == Some(&Tok::Path) =>
            {
                // `$crate::` in a macro is the same path.
                for first in path_heads(&tokens, i + 2) {
                    uses.push(Use {
                        module: first,
                        line: t.line,
                    });
                }
            }
            Tok::Ident(w)
                if w == "super"
                    && !(i > 0 && tokens[i - 1].tok == Tok::Path)
                    && tokens.get(i + 1).map(|t| &t.tok) == Some(&Tok::Path) =>
            {
                let mut k = i;
                let mut ups = 0;
                while ident(tokens.get(k)) == Some("super")
                    && tokens.get(k + 1).map(|t| &t.tok) == Some(&Tok::Path)
                {
                    ups += 1;
                    k += 2;
                }
                let here: Vec<&str> = path
                    .iter()
                    .map(String::as_str)
                    .chain(inline.iter().map(|(n, _)| n.as_str()))
                    .collect();
                let base = &here[..here.len().saturating_sub(ups)];
                let heads = match base.first() {
                    Some(top) => vec![top.to_string()],
                    None => path_heads(&tokens, k),
                };
                for module in heads {
                    uses.push(Use {
                        module,
                        line: t.line,
                    });
                }
                i = k;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    (uses, children, test_mods)
}

/// The first segments of the path that starts at `i`: one name, or each entry of a
/// `{a, b::c, ...}` group.
fn path_heads(tokens: &[Token], i: usize) -> Vec<String> {
    if let Some(name) = ident(tokens.get(i)) {
        return vec![name.to_string()];
    }
    if !is_punct(tokens.get(i), '{') {
        return Vec::new();
    }
    let end = skip_group(tokens, i);
    let mut heads = Vec::new();
    let mut depth = 0;
    let mut expect = true;
    for t in &tokens[i + 1..end.saturating_sub(1)] {
        match &t.tok {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => depth -= 1,
            Tok::Punct(',') if depth == 0 => expect = true,
            Tok::Ident(name) if expect && depth == 0 => {
                if name != "self" {
                    heads.push(name.clone());
                }
                expect = false;
            }
            _ => expect = false,
        }
    }
    heads
}

// ---------------------------------------------------------------------------------------
// The floors as the documentation states them.

/// The top-level modules that `src/lib.rs` and the core's `lib.rs` declare.
fn declared_modules() -> Vec<String> {
    lib_roots()
        .iter()
        .flat_map(|lib| scan(&[], &read(lib)).1)
        .collect()
}

/// The numbered list of floors in `text` (lines `N. ...` with continuation lines indented
/// three spaces), each floor as the modules of `modules` it introduces.
fn floors_in(text: &[String], modules: &[String]) -> Vec<Vec<String>> {
    let mut floors: Vec<String> = Vec::new();
    let mut in_list = false;
    for line in text {
        let trimmed = line.trim_start();
        let numbered = trimmed
            .split_once(". ")
            .is_some_and(|(n, _)| !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()));
        if numbered {
            floors.push(trimmed.to_string());
            in_list = true;
        } else if in_list && line.starts_with("   ") && !trimmed.is_empty() {
            let floor = floors.last_mut().unwrap();
            floor.push(' ');
            floor.push_str(trimmed);
        } else if in_list {
            break;
        }
    }
    // A floor's modules are the names it introduces: `` `name`: `` or `` [`name`]: ``;
    // a name mentioned in passing ("thin adapters over `app`") is not one.
    floors
        .iter()
        .map(|f| {
            let pieces: Vec<&str> = f.split('`').collect();
            (1..pieces.len())
                .step_by(2)
                .filter(|&k| {
                    let after = pieces.get(k + 1).copied().unwrap_or("");
                    after.starts_with(':') || after.starts_with("]:")
                })
                .map(|k| pieces[k].to_string())
                .filter(|name| modules.contains(name))
                .collect()
        })
        .collect()
}

/// The floors of a `lib.rs`'s module documentation (the server's, unless told).
fn lib_floors(modules: &[String]) -> Vec<Vec<String>> {
    floors_of_lib(&root().join("src/lib.rs"), modules)
}

fn floors_of_lib(lib: &Path, modules: &[String]) -> Vec<Vec<String>> {
    let doc: Vec<String> = read(lib)
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .map(|l| l.strip_prefix(' ').unwrap_or(l).to_string())
        .collect();
    floors_in(&doc, modules)
}

/// The floors of ARCHITECTURE.md's bird's-eye view.
fn architecture_floors(modules: &[String]) -> Vec<Vec<String>> {
    let text = read(&root().join("ARCHITECTURE.md"));
    let lines: Vec<String> = text
        .lines()
        .skip_while(|l| !l.starts_with("## Bird"))
        .skip(1)
        .take_while(|l| !l.starts_with("## "))
        .map(str::to_string)
        .collect();
    floors_in(&lines, modules)
}

/// Every source file of the library that is compiled outside tests, with its module path.
fn library_files() -> Vec<(PathBuf, Vec<String>)> {
    let mut out = Vec::new();
    let mut todo: Vec<(PathBuf, Vec<String>)> = lib_roots()
        .into_iter()
        .map(|lib| (lib, Vec::new()))
        .collect();
    while let Some((file, path)) = todo.pop() {
        let (_, children, test_mods) = scan(&path, &read(&file));
        // lib.rs and mod.rs hold their children beside them; a.rs holds them in a/.
        let dir = if path.is_empty() || file.file_name().is_some_and(|n| n == "mod.rs") {
            file.parent().unwrap().to_path_buf()
        } else {
            file.with_extension("")
        };
        for child in children.iter().filter(|c| !test_mods.contains(c)) {
            let flat = dir.join(format!("{child}.rs"));
            let nested = dir.join(child).join("mod.rs");
            let found = if flat.exists() { flat } else { nested };
            assert!(
                found.exists(),
                "module {child} of {} has no file",
                file.display()
            );
            let mut p = path.clone();
            p.push(child.clone());
            todo.push((found, p));
        }
        out.push((file, path));
    }
    out.sort();
    out
}

/// Each use of a higher floor (or of a module kept apart) in the library, as one line.
fn violations(floors: &[Vec<String>]) -> Vec<String> {
    let floor_of: BTreeMap<&str, usize> = floors
        .iter()
        .enumerate()
        .flat_map(|(k, f)| f.iter().map(move |m| (m.as_str(), k + 1)))
        .collect();
    let mut found = Vec::new();
    for (file, path) in library_files() {
        let Some(top) = path.first() else {
            continue; // lib.rs declares the modules.
        };
        let (uses, _, _) = scan(&path, &read(&file));
        let Some(&own) = floor_of.get(top.as_str()) else {
            panic!("module {top} has no floor in the documentation of src/lib.rs");
        };
        for u in uses {
            let Some(&theirs) = floor_of.get(u.module.as_str()) else {
                continue; // An item of the crate root, not a module.
            };
            let shown = file.strip_prefix(root()).unwrap_or(&file).display();
            if theirs > own {
                found.push(format!(
                    "{shown}:{}: {top} (floor {own}) uses {} (floor {theirs})",
                    u.line, u.module
                ));
            } else if APART.contains(&(top.as_str(), u.module.as_str())) {
                found.push(format!(
                    "{shown}:{}: {top} uses {}, which it must not use",
                    u.line, u.module
                ));
            }
        }
    }
    found
}

// ---------------------------------------------------------------------------------------

#[test]
fn every_module_uses_only_its_own_floor_and_those_below() {
    let modules = declared_modules();
    let floors = lib_floors(&modules);
    let violations = violations(&floors);
    assert!(
        violations.is_empty(),
        "imports of a higher floor:\n{}",
        violations.join("\n")
    );
}

#[test]
fn every_module_has_one_floor_and_the_architecture_agrees() {
    let modules = declared_modules();
    assert!(modules.len() >= 10, "modules of lib.rs: {modules:?}");
    let floors = lib_floors(&modules);
    for m in &modules {
        let on: Vec<usize> = (0..floors.len())
            .filter(|&k| floors[k].contains(m))
            .collect();
        assert_eq!(
            on.len(),
            1,
            "module {m} is on floors {on:?} of lib.rs: {floors:?}"
        );
    }
    assert_eq!(
        architecture_floors(&modules),
        floors,
        "ARCHITECTURE.md and src/lib.rs list different floors"
    );
    // The core's own documentation lists its modules on the same floors.
    let core: Vec<String> = scan(&[], &read(&lib_roots()[1])).1;
    assert_eq!(core.len(), PURE.len(), "the core's modules: {core:?}");
    let server_view: Vec<Vec<String>> = floors
        .iter()
        .map(|f| f.iter().filter(|m| core.contains(m)).cloned().collect())
        .filter(|f: &Vec<String>| !f.is_empty())
        .collect();
    assert_eq!(
        floors_of_lib(&lib_roots()[1], &core),
        server_view,
        "crates/core/src/lib.rs and src/lib.rs list the core's floors differently"
    );
}

/// The floors that do no I/O: the game, its draws, the solver, policies, learners and
/// in-process tournaments. They are the core crate's modules.
const PURE: [&str; 6] = ["game", "rng", "solve", "policy", "learn", "tournament"];

/// The crates of a runtime, a transport or a database.
const RUNTIME: [&str; 9] = [
    "tokio",
    "axum",
    "tonic",
    "prost",
    "sqlx",
    "hyper",
    "hyper_util",
    "tower",
    "reqwest",
];

/// Which of [`RUNTIME`] each module below the commands may name: the pure floors none,
/// the use cases a runtime but no transport or database, the store its database, each
/// front end its own transport and never the other's, the acceptor the runtime and the
/// gRPC server's connection trait. `cli` and `server`, which wire
/// everything, are not listed: they may name any.
const MAY_NAME: [(&str, &[&str]); 13] = [
    ("game", &[]),
    ("rng", &[]),
    ("solve", &[]),
    ("policy", &[]),
    ("learn", &[]),
    ("tournament", &[]),
    ("report", &[]),
    ("app", &["tokio"]),
    ("store", &["tokio", "sqlx"]),
    ("states", &[]),
    ("http", &["tokio", "axum", "hyper", "hyper_util", "tower"]),
    ("grpc", &["tokio", "tonic", "prost", "tower"]),
    // It hands the gRPC server its accepted connections (`tonic`'s `Connected`).
    ("net", &["tokio", "tonic"]),
];

/// Each path in `src` (non-test code) that starts at a crate of [`RUNTIME`], as
/// `(line, crate)`.
fn runtime_paths(src: &str) -> Vec<(usize, String)> {
    let (tokens, _) = without_test_items(&lex(src));
    let mut found = Vec::new();
    for (k, t) in tokens.iter().enumerate() {
        if let Tok::Ident(w) = &t.tok {
            let head = k == 0 || tokens[k - 1].tok != Tok::Path;
            let path = tokens.get(k + 1).map(|n| &n.tok) == Some(&Tok::Path);
            if head && path && RUNTIME.contains(&w.as_str()) {
                found.push((t.line, w.clone()));
            }
        }
    }
    found
}

#[test]
fn each_floor_names_only_the_runtime_transport_and_database_crates_it_may() {
    let mut found = Vec::new();
    for (file, path) in library_files() {
        let Some(top) = path.first() else {
            continue;
        };
        let Some((_, may)) = MAY_NAME.iter().find(|(m, _)| m == top) else {
            continue;
        };
        let shown = file
            .strip_prefix(root())
            .unwrap_or(&file)
            .display()
            .to_string();
        for (line, krate) in runtime_paths(&read(&file)) {
            if !may.contains(&krate.as_str()) {
                found.push(format!("{shown}:{line}: {top} names {krate}"));
            }
        }
    }
    assert!(
        found.is_empty(),
        "crates named on a floor that may not name them:\n{}",
        found.join("\n")
    );
    for m in declared_modules() {
        assert!(
            MAY_NAME.iter().any(|(n, _)| *n == m) || m == "cli" || m == "server",
            "module {m} has no row in MAY_NAME"
        );
    }
    // The check sees such a path, in a `use` and in an expression, and not in a comment,
    // a string, a test or the middle of a path.
    let src = "use tokio::sync::Mutex;\nfn f() { let _ = sqlx::query(\"tonic::x\"); }\n\
               // axum::Router\nfn g() { a::tokio::x(); }\n#[cfg(test)]\nmod tests { use tonic::Status; }\n";
    assert_eq!(
        runtime_paths(src),
        [(1, "tokio".to_string()), (2, "sqlx".to_string())]
    );
}

/// The packages in the normal dependency tree of `package`, read from `Cargo.lock` (the
/// union of every feature the workspace switches on, so a superset of any one build's)
/// and the package's own manifest (whose dev-dependencies are not followed).
fn normal_dependency_tree(manifest: &Path) -> Vec<String> {
    let manifest = read(manifest);
    let mut direct = Vec::new();
    let mut in_deps = false;
    for line in manifest.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
        } else if in_deps
            && !line.starts_with('#')
            && let Some((name, _)) = line.split_once('=')
        {
            direct.push(name.trim().to_string());
        }
    }
    // Cargo.lock: `[[package]]` blocks with `name = "..."` and `dependencies = [ "a", "b 1.0" ]`.
    let lock = read(&root().join("Cargo.lock"));
    let mut deps: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for block in lock.split("[[package]]").skip(1) {
        let name = block
            .lines()
            .find_map(|l| l.strip_prefix("name = "))
            .map(|n| n.trim_matches('"').to_string())
            .unwrap();
        let listed = block
            .split_once("dependencies = [")
            .map(|(_, rest)| rest.split_once(']').unwrap().0)
            .unwrap_or("");
        let names = listed
            .split(',')
            .map(|d| d.trim().trim_matches('"'))
            .filter(|d| !d.is_empty())
            .map(|d| d.split(' ').next().unwrap().to_string());
        deps.entry(name).or_default().extend(names);
    }
    let mut seen: Vec<String> = Vec::new();
    let mut todo = direct;
    while let Some(p) = todo.pop() {
        if seen.contains(&p) {
            continue;
        }
        todo.extend(deps.get(&p).cloned().unwrap_or_default());
        seen.push(p);
    }
    seen.sort();
    seen
}

#[test]
fn the_core_crate_depends_on_no_runtime_transport_or_database() {
    let tree = normal_dependency_tree(&root().join("crates/core/Cargo.toml"));
    // The tree is read: the solver and the serde form are in it.
    for needed in ["clarabel", "serde_json", "rand"] {
        assert!(tree.iter().any(|p| p == needed), "{needed} not in {tree:?}");
    }
    let forbidden: Vec<&String> = tree
        .iter()
        .filter(|p| {
            RUNTIME.contains(&p.replace('-', "_").as_str())
                || ["tokio-util", "h2", "mio", "sqlx-core", "tonic-prost"].contains(&p.as_str())
        })
        .collect();
    assert!(
        forbidden.is_empty(),
        "the core crate's dependency tree holds {forbidden:?}"
    );
    // And the server's tree does hold them, so the reading finds such crates.
    let server = normal_dependency_tree(&root().join("Cargo.toml"));
    for p in ["tokio", "axum", "tonic", "sqlx"] {
        assert!(
            server.iter().any(|s| s == p),
            "{p} not in the server's tree"
        );
    }
}

/// Each status or kind word of the use cases' enums, or lease kind, written as an SQL
/// string literal (`'open'`) in `src`, and with `strings` also as a Rust string (`"open"`,
/// handed to a statement builder), as `line: word`. Comment lines are skipped.
fn status_literals(src: &str, strings: bool) -> Vec<String> {
    use territory::states::{
        EntrantKindName, EpisodeOutcome, MatchStatus, SeatKind, TournamentStatus, TrainingStatus,
    };
    let mut words: Vec<&str> = Vec::new();
    words.extend(MatchStatus::ALL.iter().map(|s| s.name()));
    words.extend(TournamentStatus::ALL.iter().map(|s| s.name()));
    words.extend(TrainingStatus::ALL.iter().map(|s| s.name()));
    words.extend(EpisodeOutcome::ALL.iter().map(|s| s.name()));
    words.extend(SeatKind::ALL.iter().map(|s| s.name()));
    words.extend(EntrantKindName::ALL.iter().map(|s| s.name()));
    use territory::store::LeaseKind;
    words.extend(
        [
            LeaseKind::Replica,
            LeaseKind::Training,
            LeaseKind::Tournament,
            LeaseKind::Batch,
            LeaseKind::Pairing,
            LeaseKind::World,
        ]
        .map(LeaseKind::name),
    );
    words.sort();
    words.dedup();
    let mut found = Vec::new();
    for (n, line) in src.lines().enumerate() {
        if line.trim_start().starts_with("//") {
            continue;
        }
        for w in &words {
            // `'open'` in SQL, or `"open"` handed to a statement builder.
            if line.contains(&format!("'{w}'")) || (strings && line.contains(&format!("\"{w}\""))) {
                found.push(format!("{}: {w}", n + 1));
            }
        }
    }
    found
}

#[test]
fn the_store_writes_no_status_word_in_its_sql() {
    let dir = root().join("src/store");
    let mut found = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        // The conformance suite writes records as a use case would; the migrations
        // (per dialect, in their own folders) are not SQL built in Rust.
        if path.extension().is_some_and(|e| e == "rs") && !path.ends_with("tests.rs") {
            let shown = path.strip_prefix(root()).unwrap().display().to_string();
            // `mod.rs` holds the trait, the records and `LeaseKind::name`, the one place
            // the lease kinds are written; it builds no SQL.
            let strings = !path.ends_with("mod.rs");
            found.extend(
                status_literals(&read(&path), strings)
                    .into_iter()
                    .map(|f| format!("{shown}:{f}")),
            );
        }
    }
    assert!(
        found.is_empty(),
        "status words written in the store's SQL (build them from the enums in src/states.rs):\n{}",
        found.join("\n")
    );
    assert_eq!(
        status_literals(
            "x\n\"WHERE status = 'open' OR kind IN ('remote')\"\nquoted(&[\"pairing\"])\n// 'open'\n",
            true
        ),
        ["2: open", "2: remote", "3: pairing"]
    );
    assert_eq!(
        status_literals("LeaseKind::Pairing => \"pairing\",\n", false),
        Vec::<String>::new()
    );
}

/// The lines of `src` (non-test code) where `name::` appears anywhere in a path.
fn lines_naming(src: &str, name: &str) -> Vec<usize> {
    let (tokens, _) = without_test_items(&lex(src));
    tokens
        .windows(2)
        .filter(|w| w[0].tok == Tok::Ident(name.to_string()) && w[1].tok == Tok::Path)
        .map(|w| w[0].line)
        .collect()
}

#[test]
fn the_front_ends_name_no_default() {
    // `app::defaults` is what an absent field means; a front end maps absent to `None`
    // (or to a use case's `Default`) and the use case applies the default.
    let mut found = Vec::new();
    for (file, path) in library_files() {
        if path
            .first()
            .is_some_and(|top| ["http", "grpc"].contains(&top.as_str()))
        {
            let shown = file.strip_prefix(root()).unwrap().display().to_string();
            found.extend(
                lines_naming(&read(&file), "defaults")
                    .into_iter()
                    .map(|l| format!("{shown}:{l}")),
            );
        }
    }
    assert!(
        found.is_empty(),
        "a front end names app::defaults:\n{}",
        found.join("\n")
    );
    assert_eq!(
        lines_naming(
            "use crate::app::defaults;\nfn f() { defaults::PRESET }\n// defaults::X\n#[cfg(test)]\nmod t { fn g() { defaults::Y } }\n",
            "defaults"
        ),
        [2]
    );
}

fn uses_of(path: &[&str], src: &str) -> Vec<String> {
    let path: Vec<String> = path.iter().map(|s| s.to_string()).collect();
    scan(&path, src).0.into_iter().map(|u| u.module).collect()
}

#[test]
fn the_scanner_sees_paths_and_ignores_comments_strings_and_tests() {
    let src = r####"
        //! Uses `crate::cli` only in a comment.
        use crate::{game::{Game, Role}, solve::shapley, self};
        use super::sibling::Thing;
        /* crate::http in a /* nested */ block comment */
        const S: &str = "crate::http";
        const R: &str = r#"crate::grpc "quoted""#;
        const C: char = '"';
        const B: char = '{';
        fn f<'a>(x: &'a str) -> &'a str { let _ = crate::policy::PolicyTable::uniform; x }
        mod inner {
            use super::super::store::Store;
        }
        #[cfg(test)]
        mod tests {
            use crate::http::router;
        }
        #[cfg(test)]
        fn helper() { crate::grpc::serve(); }
        #[cfg(test)]
        mod more;
        pub mod visible;
        pub(crate) fn g() { $crate::learn::train(); }
    "####;
    assert_eq!(
        uses_of(&["report", "plot"], src),
        ["game", "solve", "report", "policy", "report", "learn"]
    );
    // In a top-level module, `super::x` is `crate::x`.
    assert_eq!(uses_of(&["app"], "use super::store::Store;"), ["store"]);
    let (_, children, test_mods) = scan(&[], src);
    assert_eq!(children, ["visible"]);
    assert_eq!(test_mods, ["more"]);
}

#[test]
fn a_higher_floor_is_reported_with_its_file_and_line() {
    let floors: Vec<Vec<String>> = [vec!["game"], vec!["report"], vec!["cli"]]
        .iter()
        .map(|f| f.iter().map(|s| s.to_string()).collect())
        .collect();
    let lines = ["a", "b", "c"].map(String::from);
    let numbered = [
        "1. `game`: rules",
        "2. [`report`]: figures over `game`, and",
        "   `cli`: wrapped",
        "",
        "3. `solve`: after the list",
    ]
    .map(String::from);
    assert_eq!(
        floors_in(&numbered, &floors.concat()),
        [
            vec!["game".to_string()],
            vec!["report".into(), "cli".into()]
        ]
    );
    assert!(floors_in(&lines, &floors.concat()).is_empty());
    let src = "fn f() {\n    crate::cli::run();\n}\n";
    let uses = scan(&["report".to_string()], src).0;
    assert_eq!(
        uses,
        [Use {
            module: "cli".into(),
            line: 2
        }]
    );
}
