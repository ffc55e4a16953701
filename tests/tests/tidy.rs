//! Tidy checks: the invariants of ARCHITECTURE.md, checked on the source tree itself (in the spirit of
//! rust-analyzer's `tidy.rs`). Each check is a function of a workspace root so that it can be pointed at
//! another tree: `HANDSIM_TIDY_ROOT=/some/checkout cargo test -p handsim-tests --test tidy`.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fs;
use std::path::{Path, PathBuf};

/// The target layout: member path and package name.
const LAYOUT: &[(&str, &str)] = &[
    ("schemas", "handsim-schemas"),
    ("plant", "handsim-plant"),
    ("controller", "handsim-controller"),
    ("bridge/scenario", "handsim-scenario"),
    ("bridge/run", "handsim-run"),
    ("bridge/wire", "handsim-wire"),
    ("bridge/bus", "handsim-bus"),
    ("bridge/log", "handsim-log"),
    ("bridge/view", "handsim-view"),
    ("bridge/cli", "handsim"),
    ("tests", "handsim-tests"),
];

/// Heavy or I/O crates and the only packages that may depend on them directly: the transport, the log
/// format and the viewer stay at the edge, so that the core and the scenario tests build without them.
const ONLY: &[(&str, &[&str])] = &[
    ("zenoh", &["handsim-bus"]),
    ("mcap", &["handsim-log"]),
    ("rerun", &["handsim-view"]),
    ("plotters", &["handsim-view"]),
    ("tokio", &[]),
];

/// The dependency tables of a manifest (the underscore spellings are still accepted by cargo).
const DEP_TABLES: &[&str] = &[
    "dependencies",
    "dev-dependencies",
    "build-dependencies",
    "dev_dependencies",
    "build_dependencies",
];

#[test]
fn transport_viewer_and_log_crates_stay_at_the_edge() {
    let problems = edge_problems(&root());
    assert!(
        problems.is_empty(),
        "dependency layout broken:\n  {}",
        problems.join("\n  ")
    );
}

#[test]
fn schemas_depends_on_serde_and_schemars_only() {
    let problems = schemas_problems(&root());
    assert!(
        problems.is_empty(),
        "handsim-schemas must depend on serde and schemars only:\n  {}",
        problems.join("\n  ")
    );
}

#[test]
fn plant_and_controller_read_no_wall_clock() {
    let problems = wall_clock_problems(&root());
    assert!(
        problems.is_empty(),
        "plant and controller take time as an input (integer ns) and must not read a clock or use std::time:\n  {}",
        problems.join("\n  ")
    );
}

#[test]
fn no_module_cycles() {
    let root = root();
    let mut problems = Vec::new();
    for m in members(&root) {
        for (_, report) in module_cycles(&root.join(&m.path), &root) {
            problems.push(format!("{}: {report}", m.package));
        }
    }
    assert!(
        problems.is_empty(),
        "module cycles (break them by moving the shared items down):\n{}",
        problems.join("\n")
    );
}

#[test]
fn architecture_md_names_every_crate() {
    let root = root();
    let path = root.join("ARCHITECTURE.md");
    let text = fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    // Every member, and every crate of the target layout even before it exists.
    let mut crates: BTreeSet<(String, String)> = members(&root).into_iter().map(|m| (m.path, m.package)).collect();
    crates.extend(LAYOUT.iter().map(|(p, n)| (p.to_string(), n.to_string())));
    let mut missing = Vec::new();
    for (path, package) in &crates {
        for name in [path, package] {
            if !mentions(&text, name) {
                missing.push(format!("`{name}` (crate {path} / {package})"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "{} does not mention:\n  {}",
        path.display(),
        missing.join("\n  ")
    );
}

#[test]
fn main_rs_parses_and_dispatches() {
    // The binary only parses arguments and calls into the library crates: everything else is testable there.
    let path = root().join("bridge/cli/src/main.rs");
    let text = fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read {} ({e}): the `handsim` binary is to live in bridge/cli",
            path.display()
        )
    });
    let lines = text.lines().count();
    assert!(
        lines <= 300,
        "{} has {lines} lines (at most 300): move the work into a library crate",
        path.display()
    );
}

// ---------------------------------------------------------------------------------------------------------
// Manifests

fn root() -> PathBuf {
    match std::env::var_os("HANDSIM_TIDY_ROOT") {
        Some(r) => PathBuf::from(r),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf(),
    }
}

fn read_toml(path: &Path) -> toml::Table {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    text.parse()
        .unwrap_or_else(|e| panic!("{} is not valid TOML: {e}", path.display()))
}

struct Member {
    path: String,
    package: String,
    manifest: toml::Table,
}

/// The members listed in the root manifest's `[workspace] members` (a trailing `/*` is expanded).
fn members(root: &Path) -> Vec<Member> {
    let manifest = read_toml(&root.join("Cargo.toml"));
    let listed = manifest
        .get("workspace")
        .and_then(|w| w.get("members"))
        .and_then(|m| m.as_array());
    let listed = listed.unwrap_or_else(|| panic!("{}/Cargo.toml has no [workspace] members", root.display()));
    let mut paths = Vec::new();
    for entry in listed.iter().filter_map(|v| v.as_str()) {
        match entry.strip_suffix("/*") {
            Some(dir) => {
                let mut found: Vec<String> = fs::read_dir(root.join(dir))
                    .unwrap_or_else(|e| panic!("member glob {entry}: {e}"))
                    .filter_map(|e| e.ok())
                    .filter(|e| e.path().join("Cargo.toml").is_file())
                    .map(|e| format!("{dir}/{}", e.file_name().to_string_lossy()))
                    .collect();
                found.sort();
                paths.extend(found);
            }
            None => paths.push(entry.to_string()),
        }
    }
    paths
        .into_iter()
        .map(|path| {
            let manifest = read_toml(&root.join(&path).join("Cargo.toml"));
            let package = manifest
                .get("package")
                .and_then(|p| p.get("name"))
                .and_then(|n| n.as_str());
            let package = package
                .unwrap_or_else(|| panic!("{path}/Cargo.toml has no [package] name"))
                .to_string();
            Member {
                path,
                package,
                manifest,
            }
        })
        .collect()
}

/// Every dependency of a manifest as (the table it is in, the crate it really names): a key may be renamed with
/// `package = "…"`, here or in `[workspace.dependencies]` when it says `workspace = true`.
fn dependencies(manifest: &toml::Table, workspace_deps: &toml::Table) -> Vec<(String, String)> {
    let mut tables: Vec<(String, &toml::Table)> = Vec::new();
    for kind in DEP_TABLES {
        if let Some(t) = manifest.get(*kind).and_then(|t| t.as_table()) {
            tables.push((format!("[{kind}]"), t));
        }
    }
    for (cfg, target) in manifest.get("target").and_then(|t| t.as_table()).into_iter().flatten() {
        for kind in DEP_TABLES {
            if let Some(t) = target.get(*kind).and_then(|t| t.as_table()) {
                tables.push((format!("[target.'{cfg}'.{kind}]"), t));
            }
        }
    }
    let mut out = Vec::new();
    for (table, deps) in tables {
        for (key, value) in deps {
            let inherited = value.get("workspace").and_then(|w| w.as_bool()) == Some(true);
            let renamed = match inherited {
                true => workspace_deps.get(key).and_then(|d| d.get("package")),
                false => value.get("package"),
            };
            let name = renamed.and_then(|p| p.as_str()).unwrap_or(key);
            out.push((table.clone(), name.to_string()));
        }
    }
    out
}

fn workspace_deps(root: &Path) -> toml::Table {
    let manifest = read_toml(&root.join("Cargo.toml"));
    let deps = manifest
        .get("workspace")
        .and_then(|w| w.get("dependencies"))
        .and_then(|d| d.as_table());
    deps.cloned().unwrap_or_default()
}

fn edge_problems(root: &Path) -> Vec<String> {
    let members = members(root);
    let ws = workspace_deps(root);
    let mut problems = Vec::new();
    for (path, package) in LAYOUT {
        match members.iter().find(|m| m.path == *path) {
            None => problems.push(format!("no workspace member `{path}` (package {package})")),
            Some(m) if m.package != *package => {
                problems.push(format!("member `{path}` is package {}, expected {package}", m.package))
            }
            Some(_) => {}
        }
    }
    for m in &members {
        for (table, dep) in dependencies(&m.manifest, &ws) {
            if let Some((_, allowed)) = ONLY.iter().find(|(name, _)| *name == dep) {
                if !allowed.contains(&m.package.as_str()) {
                    let only = match allowed.is_empty() {
                        true => "no crate".to_string(),
                        false => format!("only {}", allowed.join(", ")),
                    };
                    problems.push(format!(
                        "{} ({}/Cargo.toml {table}) depends on {dep}: {only} may",
                        m.package, m.path
                    ));
                }
            }
        }
    }
    problems
}

fn schemas_problems(root: &Path) -> Vec<String> {
    let members = members(root);
    let Some(m) = members.iter().find(|m| m.package == "handsim-schemas") else {
        return vec!["no workspace member is package handsim-schemas".to_string()];
    };
    let mut found = BTreeSet::new();
    let mut problems = Vec::new();
    for (table, dep) in dependencies(&m.manifest, &workspace_deps(root)) {
        // Dev-dependencies are free: they do not reach the crates that use the schemas.
        if table.ends_with("dev-dependencies]") || table.ends_with("dev_dependencies]") {
            continue;
        }
        if dep != "serde" && dep != "schemars" {
            problems.push(format!("{}/Cargo.toml {table} has {dep}", m.path));
        }
        found.insert(dep);
    }
    for needed in ["serde", "schemars"] {
        if !found.contains(needed) {
            problems.push(format!("{}/Cargo.toml [dependencies] lacks {needed}", m.path));
        }
    }
    problems
}

/// Whether `name` occurs in `text` as a whole word (not as part of a longer crate name or path).
fn mentions(text: &str, name: &str) -> bool {
    let word = |c: char| c.is_alphanumeric() || c == '-' || c == '_';
    text.match_indices(name).any(|(i, _)| {
        !text[..i].chars().next_back().is_some_and(word) && !text[i + name.len()..].chars().next().is_some_and(word)
    })
}

// ---------------------------------------------------------------------------------------------------------
// Source: a small lexer that drops comments (doc comments included) and literals, keeping line numbers.

#[derive(Clone)]
struct Tok {
    text: String,
    line: usize,
}

fn lex(src: &str) -> Vec<Tok> {
    let c: Vec<char> = src.chars().collect();
    let (mut i, mut line, mut out) = (0, 1, Vec::new());
    let ident_start = |ch: char| ch.is_alphabetic() || ch == '_';
    let ident_char = |ch: char| ch.is_alphanumeric() || ch == '_';
    while i < c.len() {
        let at = |j: usize| c.get(j).copied().unwrap_or('\0');
        if c[i] == '\n' {
            line += 1;
            i += 1;
        } else if c[i].is_whitespace() {
            i += 1;
        } else if c[i] == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if c[i] == '/' && at(i + 1) == '*' {
            // Block comments nest in Rust.
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    line += (c[i] == '\n') as usize;
                    i += 1;
                }
            }
        } else if c[i] == '"' {
            i = skip_string(&c, i + 1, 0, &mut line);
        } else if c[i] == '\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a, whose name is then lexed as an ident).
            i = if at(i + 1) == '\\' || at(i + 2) == '\'' {
                skip_char(&c, i)
            } else {
                i + 1
            };
        } else if ident_start(c[i]) {
            let start = i;
            while i < c.len() && ident_char(c[i]) {
                i += 1;
            }
            let word: String = c[start..i].iter().collect();
            let hashes = c[i..].iter().take_while(|&&ch| ch == '#').count();
            let raw_prefix = matches!(word.as_str(), "r" | "br" | "cr");
            if matches!(word.as_str(), "b" | "c") && c.get(i) == Some(&'"') {
                i = skip_string(&c, i + 1, 0, &mut line);
            } else if word == "b" && c.get(i) == Some(&'\'') {
                i = skip_char(&c, i);
            } else if raw_prefix && c.get(i + hashes) == Some(&'"') {
                i = skip_string(&c, i + hashes + 1, hashes + 1, &mut line);
            } else if word == "r" && hashes == 1 && c.get(i + 1).is_some_and(|&ch| ident_start(ch)) {
                i += 1; // raw identifier r#name: lexed next as `name`
            } else {
                out.push(Tok { text: word, line });
            }
        } else if c[i].is_ascii_digit() {
            while i < c.len() && ident_char(c[i]) {
                i += 1;
            }
        } else if c[i] == ':' && at(i + 1) == ':' {
            out.push(Tok {
                text: "::".into(),
                line,
            });
            i += 2;
        } else {
            out.push(Tok {
                text: c[i].to_string(),
                line,
            });
            i += 1;
        }
    }
    out
}

/// Skips the char literal whose opening quote is at `i`; returns the index past its closing quote.
fn skip_char(c: &[char], i: usize) -> usize {
    let body = if c.get(i + 1) == Some(&'\\') { i + 3 } else { i + 2 };
    c[body.min(c.len())..]
        .iter()
        .position(|&ch| ch == '\'')
        .map_or(c.len(), |p| body + p + 1)
}

/// Skips a string body from `i` (just past the opening quote). `raw` is 0 for an escaped string, else 1 + the
/// number of `#` of a raw string. Returns the index past the closing delimiter.
fn skip_string(c: &[char], mut i: usize, raw: usize, line: &mut usize) -> usize {
    while i < c.len() {
        match c[i] {
            '\\' if raw == 0 => i += 1,
            '"' if raw == 0 => return i + 1,
            '"' if c[i + 1..].iter().take(raw - 1).filter(|&&ch| ch == '#').count() == raw - 1 => return i + raw,
            '\n' => *line += 1,
            _ => {}
        }
        i += 1;
    }
    i
}

fn is_ident(s: &str) -> bool {
    s.chars().next().is_some_and(|ch| ch.is_alphabetic() || ch == '_')
}

/// Drops every item under `#[cfg(test)]` (a `mod tests { … }` by brace matching, or an item up to its `;`).
/// Returns the tokens left, the names of `#[cfg(test)] mod name;` children (test-only files), and whether the
/// whole file is `#![cfg(test)]`.
fn drop_cfg_test(toks: &[Tok]) -> (Vec<Tok>, Vec<String>, bool) {
    let is = |toks: &[Tok], i: usize, pat: &[&str]| {
        pat.iter()
            .enumerate()
            .all(|(k, p)| toks.get(i + k).is_some_and(|t| t.text == *p))
    };
    let (mut kept, mut test_mods, mut i) = (Vec::new(), Vec::new(), 0);
    while i < toks.len() {
        if is(toks, i, &["#", "!", "[", "cfg", "(", "test", ")", "]"]) {
            return (Vec::new(), Vec::new(), true);
        }
        if !is(toks, i, &["#", "[", "cfg", "(", "test", ")", "]"]) {
            kept.push(toks[i].clone());
            i += 1;
            continue;
        }
        let start = i + 7;
        let (mut j, mut depth) = (start, 0i32);
        while j < toks.len() {
            match toks[j].text.as_str() {
                // A field, variant or argument: it ends at the `,` or the closing bracket around it.
                "," if depth == 0 => break,
                ")" | "]" | "}" if depth == 0 => {
                    j -= 1;
                    break;
                }
                "(" | "[" => depth += 1,
                ")" | "]" => depth -= 1,
                ";" if depth == 0 => break,
                "{" if depth == 0 => {
                    let mut braces = 0;
                    while j < toks.len() {
                        braces += (toks[j].text == "{") as i32 - (toks[j].text == "}") as i32;
                        if braces == 0 {
                            break;
                        }
                        j += 1;
                    }
                    break;
                }
                _ => {}
            }
            j += 1;
        }
        if toks.get(j).is_some_and(|t| t.text == ";") {
            if let Some(k) = (start..j).find(|&k| toks[k].text == "mod") {
                test_mods.extend(toks.get(k + 1).map(|t| t.text.clone()));
            }
        }
        i = j + 1;
    }
    (kept, test_mods, false)
}

/// Expands one `use` tree (`a::{b, c::{self, D}}` …) from `t[*i]` into full paths.
fn use_tree(t: &[Tok], i: &mut usize, prefix: &[String], out: &mut Vec<(Vec<String>, usize)>) {
    let mut path = prefix.to_vec();
    let line = t.get(*i).map_or(0, |t| t.line);
    loop {
        match t.get(*i).map(|t| t.text.as_str()) {
            Some("::") => *i += 1,
            Some("{") => {
                *i += 1;
                while t.get(*i).is_some_and(|t| t.text != "}") {
                    let before = *i;
                    use_tree(t, i, &path, out);
                    if t.get(*i).is_some_and(|t| t.text == ",") {
                        *i += 1;
                    }
                    if *i == before {
                        break; // malformed: do not loop forever
                    }
                }
                *i += 1;
                return;
            }
            Some("*") => {
                *i += 1;
                break;
            }
            Some(s) if is_ident(s) => {
                path.push(s.to_string());
                *i += 1;
                if t.get(*i).is_some_and(|t| t.text == "as") {
                    *i += 2;
                }
                if t.get(*i).is_none_or(|t| t.text != "::") {
                    break;
                }
            }
            _ => break,
        }
    }
    // Nothing for what is not a path (`use $crate::…` in a macro: its path is read as an expression).
    if !path.is_empty() {
        out.push((path, line));
    }
}

/// The paths a file names (`use` trees expanded, plus `crate::`/`super::`/`self::` paths in expressions), each with
/// the inline-module path it appears in (relative to the file's module), whether it is in a `use`, and its line.
fn referenced_paths(toks: &[Tok]) -> Vec<(Vec<String>, Vec<String>, bool, usize)> {
    let (mut out, mut inline, mut depth, mut i) = (Vec::new(), Vec::<(String, usize)>::new(), 0usize, 0);
    let text = |k: usize| toks.get(k).map_or("", |t| t.text.as_str());
    while i < toks.len() {
        match text(i) {
            "{" => depth += 1,
            "}" => {
                depth = depth.saturating_sub(1);
                if inline.last().is_some_and(|m| m.1 > depth) {
                    inline.pop();
                }
            }
            "mod" if is_ident(text(i + 1)) && text(i + 2) == "{" => inline.push((text(i + 1).to_string(), depth + 1)),
            "use" => {
                let mut paths = Vec::new();
                i += 1;
                use_tree(toks, &mut i, &[], &mut paths);
                let here: Vec<String> = inline.iter().map(|m| m.0.clone()).collect();
                out.extend(paths.into_iter().map(|(p, line)| (p, here.clone(), true, line)));
                continue;
            }
            "crate" | "super" | "self" if text(i + 1) == "::" => {
                let (line, mut path) = (toks[i].line, vec![text(i).to_string()]);
                while text(i + 1) == "::" && is_ident(text(i + 2)) {
                    path.push(text(i + 2).to_string());
                    i += 2;
                }
                out.push((path, inline.iter().map(|m| m.0.clone()).collect(), false, line));
            }
            _ => {}
        }
        i += 1;
    }
    out
}

// ---------------------------------------------------------------------------------------------------------
// Module graph

type Module = Vec<String>;

fn display(m: &Module) -> String {
    if m.is_empty() {
        "crate".to_string()
    } else {
        m.join("::")
    }
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for e in entries.filter_map(|e| e.ok()) {
        let p = e.path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module of each file of a crate's src/: lib.rs (or main.rs when there is no lib.rs) is the root, `a.rs` and
/// `a/mod.rs` are `a`, `a/b.rs` is `a::b`. A main.rs beside a lib.rs, and src/bin/, are other crates.
fn crate_modules(src: &Path) -> BTreeMap<Module, PathBuf> {
    let mut files = Vec::new();
    rs_files(src, &mut files);
    let has_lib = src.join("lib.rs").is_file();
    let mut modules = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(src).unwrap().with_extension("");
        let mut m: Module = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
        if m.first().is_some_and(|s| s == "bin") || (m == ["main"] && has_lib) {
            continue;
        }
        if m == ["lib"] || m == ["main"] || m.last().is_some_and(|s| s == "mod") {
            m.pop();
        }
        modules.insert(m, f);
    }
    modules
}

/// Strongly connected components of more than one module in the crate at `crate_dir`, each as its module names
/// and a report `a -> b -> a` with the file and line of each reference (paths shown relative to `shown_from`).
fn module_cycles(crate_dir: &Path, shown_from: &Path) -> Vec<(BTreeSet<String>, String)> {
    let mut modules = crate_modules(&crate_dir.join("src"));
    let mut parsed = Vec::new();
    let mut test_only: Vec<Module> = Vec::new();
    for (m, file) in &modules {
        let src = fs::read_to_string(file).unwrap_or_else(|e| panic!("cannot read {}: {e}", file.display()));
        let (toks, test_mods, whole_file) = drop_cfg_test(&lex(&src));
        if whole_file {
            test_only.push(m.clone());
        }
        test_only.extend(test_mods.into_iter().map(|t| [m.clone(), vec![t]].concat()));
        parsed.push((m.clone(), toks));
    }
    modules.retain(|m, _| !test_only.iter().any(|t| m.starts_with(t)));

    // Edges, with the first place each is made.
    let mut edges: BTreeMap<Module, BTreeMap<Module, (PathBuf, usize)>> = BTreeMap::new();
    for (from, toks) in &parsed {
        if !modules.contains_key(from) {
            continue;
        }
        for (path, inline, in_use, line) in referenced_paths(toks) {
            let here = [from.clone(), inline].concat();
            let (mut abs, rest) = match path[0].as_str() {
                "crate" => (Vec::new(), &path[1..]),
                "self" => (here, &path[1..]),
                "super" => {
                    let supers = path.iter().take_while(|s| *s == "super").count();
                    (here[..here.len().saturating_sub(supers)].to_vec(), &path[supers..])
                }
                // In a `use`, a plain path may start at a child module (2018 paths).
                first if in_use && modules.contains_key(&[here.clone(), vec![first.to_string()]].concat()) => {
                    (here, &path[..])
                }
                _ => continue,
            };
            abs.extend(rest.iter().filter(|s| *s != "self").cloned());
            // The deepest module file the path names (`crate::a::b::Type` is `a::b` if a/b.rs exists, else `a`).
            // (The root counts as existing: a crate being laid out may not have its lib.rs yet.)
            while !abs.is_empty() && !modules.contains_key(&abs) {
                abs.pop();
            }
            // Using one's own or an ancestor's items is normal (a child's `use super::*`); anything else is an edge.
            if !from.starts_with(&abs) {
                let place = (modules[from].clone(), line);
                edges.entry(from.clone()).or_default().entry(abs).or_insert(place);
            }
        }
    }

    let reach = |start: &Module| -> BTreeSet<Module> {
        let (mut seen, mut stack) = (BTreeSet::new(), vec![start.clone()]);
        while let Some(m) = stack.pop() {
            for next in edges.get(&m).into_iter().flat_map(|e| e.keys()) {
                if seen.insert(next.clone()) {
                    stack.push(next.clone());
                }
            }
        }
        seen
    };
    let reachable: BTreeMap<Module, BTreeSet<Module>> = modules.keys().map(|m| (m.clone(), reach(m))).collect();
    let mut done = BTreeSet::new();
    let mut cycles = Vec::new();
    for m in modules.keys() {
        if done.contains(m) {
            continue;
        }
        let scc: BTreeSet<Module> = reachable[m]
            .iter()
            .filter(|o| reachable[*o].contains(m))
            .cloned()
            .collect();
        if scc.len() < 2 {
            continue;
        }
        done.extend(scc.iter().cloned());
        // A closed walk through every member of the component, each step a real reference.
        let mut walk = vec![m.clone()];
        let mut unvisited: BTreeSet<Module> = scc.iter().filter(|o| *o != m).cloned().collect();
        while !unvisited.is_empty() {
            let step = shortest_path(&edges, walk.last().unwrap(), &scc, |o| unvisited.contains(o));
            for o in &step {
                unvisited.remove(o);
            }
            walk.extend(step);
        }
        walk.extend(shortest_path(&edges, walk.last().unwrap(), &scc, |o| o == m));
        let names: Vec<String> = walk.iter().map(display).collect();
        let mut report = names.join(" -> ");
        for pair in walk.windows(2) {
            let (file, line) = &edges[&pair[0]][&pair[1]];
            let file = file.strip_prefix(shown_from).unwrap_or(file).display();
            report.push_str(&format!(
                "\n    {} -> {}  at {file}:{line}",
                display(&pair[0]),
                display(&pair[1])
            ));
        }
        cycles.push((scc.iter().map(display).collect(), report));
    }
    cycles
}

/// The modules after `from` on a shortest path (within `within`) to the first module satisfying `target`.
fn shortest_path(
    edges: &BTreeMap<Module, BTreeMap<Module, (PathBuf, usize)>>,
    from: &Module,
    within: &BTreeSet<Module>,
    target: impl Fn(&Module) -> bool,
) -> Vec<Module> {
    let mut came_from: BTreeMap<Module, Module> = BTreeMap::new();
    let mut queue = VecDeque::from([from.clone()]);
    while let Some(m) = queue.pop_front() {
        for next in edges
            .get(&m)
            .into_iter()
            .flat_map(|e| e.keys())
            .filter(|n| within.contains(*n))
        {
            if came_from.contains_key(next) {
                continue;
            }
            came_from.insert(next.clone(), m.clone());
            if target(next) {
                // Back along the breadth-first tree (rooted at `from`, which is left out).
                let mut path = vec![next.clone()];
                while came_from[path.last().unwrap()] != *from {
                    path.push(came_from[path.last().unwrap()].clone());
                }
                path.reverse();
                return path;
            }
            queue.push_back(next.clone());
        }
    }
    unreachable!("a strongly connected component is connected")
}

// ---------------------------------------------------------------------------------------------------------
// Wall clock

fn wall_clock_problems(root: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    for dir in ["plant/src", "controller/src"] {
        let mut files = Vec::new();
        rs_files(&root.join(dir), &mut files);
        if files.is_empty() {
            problems.push(format!("{dir} has no .rs files (moved? update this check)"));
        }
        files.sort();
        for file in files {
            let src = fs::read_to_string(&file).unwrap_or_else(|e| panic!("cannot read {}: {e}", file.display()));
            let shown = file.strip_prefix(root).unwrap_or(&file).display().to_string();
            let toks = lex(&src);
            let text = |k: usize| toks.get(k).map_or("", |t| t.text.as_str());
            let clock = |name: &str| matches!(name, "Instant" | "SystemTime" | "UNIX_EPOCH");
            let mut i = 0;
            while i < toks.len() {
                if text(i) == "use" {
                    // Expanded, so that `use std::{time::Duration, …}` is caught too.
                    let mut paths = Vec::new();
                    i += 1;
                    use_tree(&toks, &mut i, &[], &mut paths);
                    for (p, line) in paths {
                        let std_time = p.len() > 1 && matches!(p[0].as_str(), "std" | "core") && p[1] == "time";
                        if std_time || p.iter().any(|s| clock(s)) {
                            problems.push(format!("{shown}:{line}: use {}", p.join("::")));
                        }
                    }
                    continue;
                }
                let std_time = matches!(text(i), "std" | "core") && text(i + 1) == "::" && text(i + 2) == "time";
                if std_time || clock(text(i)) {
                    let what = if std_time {
                        format!("{}::time", text(i))
                    } else {
                        text(i).to_string()
                    };
                    problems.push(format!("{shown}:{}: {what}", toks[i].line));
                }
                i += 1;
            }
        }
    }
    problems
}

// ---------------------------------------------------------------------------------------------------------
// Checks of the checks

/// Writes `files` (path, contents) under a fresh temporary directory and returns it.
fn fixture(name: &str, files: &[(&str, &str)]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("handsim-tidy-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    for (path, text) in files {
        let path = dir.join(path);
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(path, text).unwrap();
    }
    dir
}

#[test]
fn module_cycles_finds_a_cycle() {
    let dir = fixture(
        "cycle",
        &[
            ("src/lib.rs", "mod a;\nmod b;\nmod c;\n"),
            // a -> b through a grouped use; b -> a through super in an expression.
            ("src/a.rs", "use crate::{b::Thing, c as _};\n// use crate::d;\n"),
            (
                "src/b.rs",
                "pub struct Thing { #[cfg(test)] t: u8 }\nfn f() { super::a::g(); let _ = \"crate::c::x\"; }\n",
            ),
            // c -> a only in comments, strings and #[cfg(test)] code (c -> b is real): c is not in the cycle.
            (
                "src/c.rs",
                "/* crate::a::x */\nconst S: &str = r#\"crate::a\"#;\n#[cfg(test)]\nmod tests { use crate::a; }\nmacro_rules! m { () => { use $crate::Top; } }\n",
            ),
        ],
    );
    let cycles = module_cycles(&dir, &dir);
    fs::remove_dir_all(&dir).unwrap();
    let found: Vec<_> = cycles.iter().map(|c| c.0.clone()).collect();
    assert_eq!(
        found,
        vec![BTreeSet::from(["a".to_string(), "b".to_string()])],
        "{:#?}",
        cycles
    );
    assert!(cycles[0].1.starts_with("a -> b -> a"), "{}", cycles[0].1);
    assert!(cycles[0].1.contains("src/b.rs:2"), "{}", cycles[0].1);
}

#[test]
fn module_cycles_allows_parent_child_references() {
    let dir = fixture(
        "tree",
        &[
            ("src/lib.rs", "mod a;\nmod b;\npub use a::Thing;\n"),
            // A parent using its child (self::, plain child path, crate::) is an edge ...
            (
                "src/a/mod.rs",
                "mod child;\npub use self::child::Thing;\nuse child::Other;\nuse crate::b;\n",
            ),
            // ... and the child using its parent (super::, crate::a) is not, nor a sibling reaching the child.
            (
                "src/a/child.rs",
                "use super::*;\nuse crate::a::Helper;\npub struct Thing;\n",
            ),
            ("src/b.rs", "use crate::a::child::Thing;\n"),
        ],
    );
    let cycles = module_cycles(&dir, &dir);
    // Nor once the crate root is gone (a crate half laid out).
    fs::remove_file(dir.join("src/lib.rs")).unwrap();
    let without_root = module_cycles(&dir, &dir);
    fs::remove_dir_all(&dir).unwrap();
    assert!(
        cycles.is_empty() && without_root.is_empty(),
        "{:#?} {:#?}",
        cycles,
        without_root
    );
}

/// Validation on a checkout of the old layout (bridge/src one crate):
/// `HANDSIM_TIDY_OLD_ROOT=/path/to/old cargo test --test tidy -- --ignored --nocapture`.
#[test]
#[ignore]
fn old_layout_has_the_known_bridge_cycle() {
    let old = PathBuf::from(std::env::var_os("HANDSIM_TIDY_OLD_ROOT").expect("set HANDSIM_TIDY_OLD_ROOT"));
    let bridge = module_cycles(&old.join("bridge"), &old);
    for (_, report) in &bridge {
        println!("bridge: {report}");
    }
    let expected: BTreeSet<String> = ["scenario", "spatial", "run", "output", "record", "expect"]
        .map(String::from)
        .into();
    assert_eq!(bridge.iter().map(|c| c.0.clone()).collect::<Vec<_>>(), vec![expected]);
    for member in ["plant", "controller", "schemas", "tests"] {
        let cycles = module_cycles(&old.join(member), &old);
        assert!(cycles.is_empty(), "{member}: {:#?}", cycles);
    }
}
