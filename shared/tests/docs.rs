//! The manual against the code. The scenario reference (`docs/scenarios.md`)
//! names exactly the keys the parser accepts, with examples the rules accept
//! and the parser's own defaults, and covers every key the shipped configs
//! use; every relative link of `README.md` and `docs/` reaches a file and,
//! where it names one, a heading.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use nbeam_shared::Scenario;
use toml::{Table, Value};

const REFERENCE: &str = "docs/scenarios.md";
/// A complete, valid scenario that every generated document starts from.
const BASE: &str = "configs/paper-7.3-adaptive.toml";
/// The reference writes the per-role process keys once, with this placeholder.
const ROLE: &str = "<role>";
const ROLES: [&str; 4] = ["plant", "estimator", "controller", "logger"];
/// The reference writes the per-host keys once, with this placeholder; the
/// examples name this host.
const HOST: &str = "<name>";
const EXAMPLE_HOST: &str = "rig";
/// Tables keyed by names the user chooses, not by fields.
const NAMED_TABLES: [&str; 1] = ["hosts"];
/// A key no version of the parser may accept.
const BOGUS: &str = "zz_not_a_key";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A path as the repository names it.
fn rel(path: &Path) -> String {
    let root = root();
    path.strip_prefix(&root)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// The files of a repository directory with this extension, in name order.
fn files_in(dir: &str, extension: &str) -> Vec<PathBuf> {
    let dir = root().join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == extension))
        .collect();
    files.sort();
    files
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

// ---------------------------------------------------------------------------
// The reference's tables

/// One row of a reference table: `| key | example | default | rule | meaning |`.
#[derive(Debug)]
struct Row {
    key: String,
    example: String,
    default: String,
}

/// The cells of a table row, split at every `|` that is not escaped.
fn cells(line: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    let mut escaped = false;
    for c in line.trim().trim_matches('|').chars() {
        match c {
            '|' if !escaped => out.push(String::new()),
            _ => out.last_mut().expect("one cell at least").push(c),
        }
        escaped = c == '\\';
    }
    out.into_iter().map(|c| c.trim().to_string()).collect()
}

/// The inside of a cell that is exactly one code span.
fn code(cell: &str) -> Option<&str> {
    let inner = cell.strip_prefix('`')?.strip_suffix('`')?;
    (!inner.contains('`')).then_some(inner)
}

/// Every row of every table of the reference whose header starts with
/// `key | example | default`.
fn reference_rows() -> Vec<Row> {
    let text = read(&root().join(REFERENCE));
    let mut rows = Vec::new();
    let mut in_key_table = false;
    for line in text.lines() {
        if !line.trim_start().starts_with('|') {
            in_key_table = false;
            continue;
        }
        let c = cells(line);
        if c.len() >= 3 && c[..3] == ["key", "example", "default"] {
            in_key_table = true;
        } else if in_key_table && !c[0].starts_with("---") {
            let key = code(&c[0]).unwrap_or_else(|| panic!("{REFERENCE}: key cell {:?}", c[0]));
            rows.push(Row {
                key: key.to_string(),
                example: c[1].clone(),
                default: c[2].clone(),
            });
        }
    }
    assert!(
        rows.len() > 40,
        "{REFERENCE}: only {} key rows found",
        rows.len()
    );
    rows
}

/// A documented key with the role placeholder replaced by each role.
fn expand(key: &str) -> Vec<String> {
    let key = key.replace(HOST, EXAMPLE_HOST);
    let key = key.as_str();
    if key.contains(ROLE) {
        ROLES.iter().map(|r| key.replace(ROLE, r)).collect()
    } else {
        vec![key.to_string()]
    }
}

fn documented_keys() -> BTreeSet<String> {
    reference_rows()
        .iter()
        .flat_map(|r| expand(&r.key))
        .collect()
}

/// `parent.key` → `parent`; a top-level key has the parent "".
fn parent(key: &str) -> &str {
    key.rsplit_once('.').map_or("", |(p, _)| p)
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

// ---------------------------------------------------------------------------
// Documents built from the base scenario

fn toml_value(text: &str) -> Value {
    let mut t: Table = format!("v = {text}")
        .parse()
        .unwrap_or_else(|e| panic!("{REFERENCE}: {text:?} is not a TOML value: {e}"));
    t.remove("v").expect("the key just written")
}

fn base() -> Table {
    read(&root().join(BASE))
        .parse()
        .unwrap_or_else(|e| panic!("{BASE}: {e}"))
}

/// The table at `path`, created where missing; an array of tables stands for
/// its first element.
fn table_at<'a>(table: &'a mut Table, path: &str) -> &'a mut Table {
    let mut t = table;
    for seg in path.split('.').filter(|s| !s.is_empty()) {
        let slot = t
            .entry(seg.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        if let Value::Array(items) = slot {
            if items.is_empty() {
                items.push(Value::Table(Table::new()));
            }
            t = items[0].as_table_mut().expect("an array of tables");
        } else {
            t = slot
                .as_table_mut()
                .unwrap_or_else(|| panic!("{path}: {seg} is not a table"));
        }
    }
    t
}

fn leaf(key: &str) -> &str {
    key.rsplit('.').next().unwrap_or(key)
}

fn set(table: &mut Table, key: &str, value: Value) {
    table_at(table, parent(key)).insert(leaf(key).to_string(), value);
}

fn remove(table: &mut Table, key: &str) {
    table_at(table, parent(key)).remove(leaf(key));
}

/// The document through the parser alone (no validation).
fn parse(table: &Table) -> Result<Scenario, String> {
    let text = toml::to_string(table).map_err(|e| e.to_string())?;
    toml::from_str::<Scenario>(&text).map_err(|e| e.to_string())
}

fn lookup<'a>(table: &'a Table, key: &str) -> Option<&'a Value> {
    let mut segs = key.split('.').peekable();
    let mut t = table;
    while let Some(seg) = segs.next() {
        let v = t.get(seg)?;
        if segs.peek().is_none() {
            return Some(v);
        }
        t = v.as_table()?;
    }
    None
}

/// Numbers compare by value (`10` and `10.0` are one default), the rest as TOML.
fn same(a: &Value, b: &Value) -> bool {
    let num = |v: &Value| v.as_float().or(v.as_integer().map(|i| i as f64));
    match (a, b) {
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same(p, q))
        }
        _ => match (num(a), num(b)) {
            (Some(x), Some(y)) => x == y,
            _ => a == b,
        },
    }
}

/// Every key a document sets, as dotted paths; the terms of an array of
/// tables share their array's path.
fn leaf_keys(table: &Table, prefix: &str, out: &mut BTreeSet<String>) {
    for (k, v) in table {
        let path = join(prefix, k);
        match v {
            Value::Table(t) => leaf_keys(t, &path, out),
            Value::Array(items) if !items.is_empty() && items.iter().all(Value::is_table) => {
                for t in items.iter().filter_map(Value::as_table) {
                    leaf_keys(t, &path, out);
                }
            }
            _ => {
                out.insert(path);
            }
        }
    }
}

/// The scenario part of every file in `configs/`: a tuning file's `[tuning]`
/// belongs to the tuner and is left out. Each must be a valid scenario.
fn config_scenarios() -> Vec<(String, Table)> {
    let files = files_in("configs", "toml");
    assert!(
        files.len() >= 4,
        "configs/ holds {} scenario files",
        files.len()
    );
    files
        .into_iter()
        .map(|path| {
            let name = rel(&path);
            let mut table: Table = read(&path)
                .parse()
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            table.remove("tuning");
            let text = toml::to_string(&table).expect("a parsed table serialises");
            if let Err(e) = Scenario::from_toml_str(&text, &name) {
                panic!("{name} is not a valid scenario: {e}");
            }
            (name, table)
        })
        .collect()
}

// ---------------------------------------------------------------------------
// The scenario reference against the parser

#[test]
fn every_key_of_the_shipped_configs_is_in_the_reference() {
    let documented = documented_keys();
    let mut missing = Vec::new();
    for (name, table) in config_scenarios() {
        let mut keys = BTreeSet::new();
        leaf_keys(&table, "", &mut keys);
        missing.extend(
            keys.into_iter()
                .filter(|k| !documented.contains(k))
                .map(|k| format!("{name}: {k}")),
        );
    }
    assert!(
        missing.is_empty(),
        "keys missing from {REFERENCE}: {missing:#?}"
    );
}

/// Each table of the reference, every key set to its example at once (so the
/// required keys of an optional table come together), parses, and the rules
/// accept each example.
#[test]
fn every_key_in_the_reference_is_accepted_with_its_example() {
    let mut undocumented_base = base();
    set(
        &mut undocumented_base,
        &format!("pipeline.{BOGUS}"),
        Value::Integer(0),
    );
    assert!(
        parse(&undocumented_base).is_err(),
        "the parser accepted an unknown key, so acceptance proves nothing"
    );

    let mut groups: BTreeMap<String, Vec<(String, Value)>> = BTreeMap::new();
    for row in reference_rows() {
        let example = code(&row.example)
            .unwrap_or_else(|| panic!("{}: the example {:?} is not code", row.key, row.example));
        for key in expand(&row.key) {
            groups
                .entry(parent(&key).to_string())
                .or_default()
                .push((key, toml_value(example)));
        }
    }
    for (table_path, keys) in groups {
        // A placement names a host, so every document has the example's.
        let mut doc = base();
        set(
            &mut doc,
            &format!("hosts.{EXAMPLE_HOST}.listen"),
            toml_value("[\"tcp/10.77.0.1:7447\"]"),
        );
        for (key, value) in &keys {
            set(&mut doc, key, value.clone());
        }
        let scenario = parse(&doc)
            .unwrap_or_else(|e| panic!("[{table_path}] with the reference's examples: {e}"));
        let refused: Vec<String> = scenario
            .validate()
            .into_iter()
            .filter(|p| {
                keys.iter()
                    .any(|(k, _)| p.key == *k || p.key.starts_with(&format!("{k}[")))
            })
            .map(|p| p.to_string())
            .collect();
        assert!(
            refused.is_empty(),
            "the rules refuse the reference's examples: {refused:#?}"
        );
    }
}

/// The fields the parser names when it refuses an unknown key in `table_path`.
fn accepted_fields(table_path: &str) -> Vec<String> {
    let mut doc = base();
    set(&mut doc, &join(table_path, BOGUS), Value::Integer(0));
    let message = match parse(&doc) {
        Ok(_) => panic!("[{table_path}] accepted the unknown key {BOGUS}"),
        Err(e) => e,
    };
    let Some((_, expected)) = message
        .split_once(&format!("unknown field `{BOGUS}`"))
        .and_then(|(_, rest)| rest.split_once("expected"))
    else {
        panic!("[{table_path}]: no list of fields in {message:?}");
    };
    expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|f| join(table_path, f))
        .collect()
}

#[test]
fn every_key_the_parser_accepts_is_in_the_reference() {
    let documented = documented_keys();
    let mut tables = BTreeSet::from([String::new()]);
    for key in &documented {
        let mut p = parent(key);
        while !p.is_empty() {
            tables.insert(p.to_string());
            p = parent(p);
        }
    }
    let is_documented = |k: &str| {
        documented.contains(k) || documented.iter().any(|d| d.starts_with(&format!("{k}.")))
    };
    let missing: Vec<String> = tables
        .iter()
        .filter(|t| !NAMED_TABLES.contains(&t.as_str()))
        .flat_map(|t| accepted_fields(t))
        .filter(|k| !is_documented(k))
        .collect();
    assert!(
        missing.is_empty(),
        "accepted but not in {REFERENCE}: {missing:#?}"
    );
}

/// A default written as a value (a code span) is what the parser fills in
/// when the key is left out.
#[test]
fn the_reference_s_defaults_are_the_parser_s() {
    let mut checked = 0;
    for row in reference_rows() {
        let Some(default) = code(&row.default) else {
            continue;
        };
        let want = toml_value(default);
        for key in expand(&row.key) {
            let mut doc = base();
            remove(&mut doc, &key);
            let scenario = parse(&doc).unwrap_or_else(|e| panic!("{key} left out: {e}"));
            let written: Table = toml::to_string(&scenario)
                .expect("a scenario serialises")
                .parse()
                .expect("and reads back");
            let got = lookup(&written, &key);
            assert!(
                got.is_some_and(|g| same(g, &want)),
                "{key}: {REFERENCE} says the default is {default}, the parser gives {got:?}"
            );
            checked += 1;
        }
    }
    assert!(
        checked >= 20,
        "only {checked} defaults are written as values"
    );
}

// ---------------------------------------------------------------------------
// Links

/// The manual's files: the README and every chapter.
fn manual() -> Vec<PathBuf> {
    let mut files = files_in("docs", "md");
    files.insert(0, root().join("README.md"));
    files
}

/// The lines outside fenced code blocks.
fn prose(text: &str) -> Vec<&str> {
    let mut fenced = false;
    text.lines()
        .filter(|line| {
            if line.trim_start().starts_with("```") {
                fenced = !fenced;
                return false;
            }
            !fenced
        })
        .collect()
}

/// A line without its code spans (their text is not markdown).
fn without_code(line: &str) -> String {
    line.split('`').step_by(2).collect()
}

/// The targets of the inline links `[text](target)` of a file.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in prose(text) {
        let line = without_code(line);
        let mut rest = line.as_str();
        while let Some(i) = rest.find("](") {
            rest = &rest[i + 2..];
            let end = rest.find(')').unwrap_or(rest.len());
            out.push(rest[..end].to_string());
            rest = &rest[end..];
        }
    }
    out
}

/// GitHub's anchor for a heading: lower case, spaces to hyphens, and every
/// character but letters, digits, `-` and `_` dropped.
fn slug(heading: &str) -> String {
    heading
        .replace('`', "")
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a file's headings; a repeated heading gets `-1`, `-2`, ...
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    for line in prose(text) {
        let hashes = line.len() - line.trim_start_matches('#').len();
        if hashes == 0 || !line[hashes..].starts_with(' ') {
            continue;
        }
        let base = slug(line[hashes..].trim());
        let n = seen.entry(base.clone()).or_insert(0);
        out.insert(if *n == 0 {
            base.clone()
        } else {
            format!("{base}-{n}")
        });
        *n += 1;
    }
    out
}

/// Why a relative link from `from` does not resolve, if it does not.
fn broken(from: &Path, target: &str) -> Option<String> {
    if target.contains("://") || target.starts_with("mailto:") {
        return None;
    }
    let (path, anchor) = target.split_once('#').unwrap_or((target, ""));
    let file = if path.is_empty() {
        from.to_path_buf()
    } else {
        from.parent().expect("a file has a directory").join(path)
    };
    if !file.exists() {
        return Some(format!("{target}: no file {}", rel(&file)));
    }
    if anchor.is_empty() {
        return None;
    }
    let headings = anchors(&read(&file));
    (!headings.contains(anchor))
        .then(|| format!("{target}: no heading #{anchor} in {}", rel(&file)))
}

#[test]
fn every_relative_link_reaches_a_file_and_heading() {
    let mut bad = Vec::new();
    let mut checked = 0;
    for file in manual() {
        for target in links(&read(&file)) {
            checked += 1;
            if let Some(why) = broken(&file, &target) {
                bad.push(format!("{}: {why}", rel(&file)));
            }
        }
    }
    assert!(checked > 30, "only {checked} links found");
    assert!(bad.is_empty(), "broken links: {bad:#?}");
}

#[test]
fn the_readme_links_every_chapter() {
    let readme = read(&root().join("README.md"));
    let linked: BTreeSet<String> = links(&readme)
        .into_iter()
        .filter_map(|t| t.split('#').next().map(str::to_string))
        .collect();
    let unlinked: Vec<String> = manual()
        .iter()
        .skip(1)
        .filter_map(|p| {
            p.file_name()
                .map(|n| format!("docs/{}", n.to_string_lossy()))
        })
        .filter(|chapter| !linked.contains(chapter))
        .collect();
    assert!(
        unlinked.is_empty(),
        "chapters the README does not link: {unlinked:?}"
    );
}

#[test]
fn anchors_are_derived_as_github_derives_them() {
    let text = "# Samples (the ABI)\n## The steps (criterion, `cargo bench -p nbeam-benches`)\n\
                ```\n# not a heading\n```\n## The paper's misprints, and what the code does\n## Notes\n## Notes\n";
    let want = [
        "samples-the-abi",
        "the-steps-criterion-cargo-bench--p-nbeam-benches",
        "the-papers-misprints-and-what-the-code-does",
        "notes",
        "notes-1",
    ];
    assert_eq!(anchors(text), want.iter().map(|s| s.to_string()).collect());
}
