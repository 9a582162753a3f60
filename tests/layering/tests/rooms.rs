//! The rooms stay small: no source file over 800 lines and no function over
//! 100 lines outside tests (a file's `#[cfg(test)] mod` at its end, a
//! module's `tests.rs` beside it, and the `tests/`, `benches/` and
//! `examples/` folders, are tests). The rooms that
//! are still too big are listed with their size today: each may shrink,
//! none may grow, a new one fails, and an entry whose room has come within
//! the limit fails until it is struck off, so the list only gets shorter.
//!
//! Functions are found as rustfmt lays them out: a line `fn name` (with its
//! qualifiers) and the first later line at the same indentation that starts
//! with `}` (not `} else`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 800;
const MAX_FN_LINES: usize = 100;

/// Files over the limit today, with their lines (outside tests).
const FILES_TOO_LONG: &[(&str, usize)] = &[];

/// Functions over the limit today: file, name, lines.
const FNS_TOO_LONG: &[(&str, &str, usize)] = &[];

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Folders that hold tests, builds or data, not the rooms.
const SKIP: &[&str] = &[
    "target",
    "tests",
    "benches",
    "examples",
    "fuzz",
    "node_modules",
];

fn sources(dir: &Path, rel: &str, out: &mut Vec<(String, String)>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry"))
        .collect();
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let name = e.file_name().to_string_lossy().into_owned();
        let path = e.path();
        let rel = if rel.is_empty() {
            name.clone()
        } else {
            format!("{rel}/{name}")
        };
        if path.is_dir() {
            if !name.starts_with('.') && !SKIP.contains(&name.as_str()) {
                sources(&path, &rel, out);
            }
        } else if name.ends_with(".rs") && name != "tests.rs" {
            let text = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            out.push((rel, text));
        }
    }
}

/// The lines of a file before its test module (`#[cfg(test)]` then `mod`
/// at the top level).
fn non_test_lines(text: &str) -> Vec<&str> {
    let lines: Vec<&str> = text.split('\n').collect();
    let end = (0..lines.len().saturating_sub(1))
        .find(|&i| lines[i].starts_with("#[cfg(test)]") && lines[i + 1].starts_with("mod "))
        .unwrap_or(lines.len());
    lines[..end].to_vec()
}

/// Each function's name and length in lines, by rustfmt's layout.
fn functions<'a>(lines: &[&'a str]) -> Vec<(&'a str, usize)> {
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let body = line.trim_start();
        let indent = &line[..line.len() - body.len()];
        let mut rest = body;
        for q in [
            "pub(crate) ",
            "pub(super) ",
            "pub ",
            "const ",
            "async ",
            "unsafe ",
        ] {
            rest = rest.strip_prefix(q).unwrap_or(rest);
        }
        let Some(sig) = rest.strip_prefix("fn ") else {
            continue;
        };
        if line.trim_end().ends_with(';') {
            continue; // a declaration in a trait, no body
        }
        let name_len = sig
            .find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(sig.len());
        let name = &sig[..name_len];
        let closing = format!("{indent}}}");
        if let Some(j) = (i + 1..lines.len()).find(|&j| {
            lines[j].starts_with(&closing) && !lines[j].starts_with(&format!("{closing} else"))
        }) {
            out.push((name, j - i + 1));
        }
    }
    out
}

#[test]
fn inv_the_function_finder_measures_what_rustfmt_lays_out() {
    let text = "fn a() {\n    x();\n}\n\nimpl S {\n    pub(crate) fn b(\n        y: u8,\n    ) -> u8 {\n        if y > 0 {\n            1\n        } else {\n            2\n        }\n    }\n    fn decl();\n}\n";
    let lines: Vec<&str> = text.split('\n').collect();
    assert_eq!(functions(&lines), vec![("a", 3), ("b", 9)]);
    let with_tests = "fn a() {}\n#[cfg(test)]\nmod tests {\n    fn long() {}\n}\n";
    assert_eq!(non_test_lines(with_tests).len(), 1);
}

#[test]
fn inv_no_room_grows_past_its_limit() {
    let mut files = Vec::new();
    sources(&workspace_root(), "", &mut files);
    assert!(
        files.iter().any(|(p, _)| p == "plant/src/lib.rs")
            && files
                .iter()
                .any(|(p, _)| p == "analysis/src/checking/fit.rs"),
        "the workspace's sources were not found under {}",
        workspace_root().display()
    );
    let listed_files: BTreeMap<&str, usize> = FILES_TOO_LONG.iter().copied().collect();
    let listed_fns: BTreeMap<(&str, &str), usize> =
        FNS_TOO_LONG.iter().map(|&(p, f, n)| ((p, f), n)).collect();
    let mut problems = Vec::new();
    let mut seen_files = BTreeMap::new();
    let mut seen_fns: BTreeMap<(String, String), usize> = BTreeMap::new();
    for (path, text) in &files {
        let lines = non_test_lines(text);
        let n = lines.len();
        seen_files.insert(path.clone(), n);
        match listed_files.get(path.as_str()) {
            None if n > MAX_FILE_LINES => problems.push(format!(
                "{path}: {n} lines, over {MAX_FILE_LINES}: split it by concern"
            )),
            Some(&was) if n > was => problems.push(format!(
                "{path}: {n} lines, grown from the {was} it is listed with: it may only shrink"
            )),
            _ => {}
        }
        for (name, len) in functions(&lines) {
            let key = (path.clone(), name.to_string());
            let len = len.max(seen_fns.get(&key).copied().unwrap_or(0));
            seen_fns.insert(key, len);
        }
    }
    for ((path, name), &len) in &seen_fns {
        match listed_fns.get(&(path.as_str(), name.as_str())) {
            None if len > MAX_FN_LINES => problems.push(format!(
                "{path}: fn {name} is {len} lines, over {MAX_FN_LINES}"
            )),
            Some(&was) if len > was => problems.push(format!(
                "{path}: fn {name} is {len} lines, grown from the {was} it is listed with"
            )),
            _ => {}
        }
    }
    for (&path, &was) in &listed_files {
        match seen_files.get(path) {
            Some(&n) if n > MAX_FILE_LINES => {}
            Some(&n) => problems.push(format!(
                "{path}: {n} lines, within the limit now: strike it off FILES_TOO_LONG (was {was})"
            )),
            None => problems.push(format!("{path}: listed in FILES_TOO_LONG but not found")),
        }
    }
    for (&(path, name), &was) in &listed_fns {
        match seen_fns.get(&(path.to_string(), name.to_string())) {
            Some(&n) if n > MAX_FN_LINES => {}
            Some(&n) => problems.push(format!(
                "{path}: fn {name} is {n} lines, within the limit now: strike it off FNS_TOO_LONG (was {was})"
            )),
            None => problems.push(format!("{path}: fn {name} listed in FNS_TOO_LONG but not found")),
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
