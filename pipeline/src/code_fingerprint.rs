//! Code fingerprints: which source code and which locked dependencies each workspace crate is
//! built from, so a cache key changes exactly when the code a stage runs changes.
//!
//! For every workspace member `W` the fingerprint has two parts:
//!
//! * **sources** — BLAKE3 over `Cargo.toml`, `build.rs` and every file under `src/` (sorted by
//!   relative path, each length-prefixed), plus every file those sources pull in with
//!   `include_str!` / `include_bytes!` (fonts, built-in scenarios);
//! * **dependencies** — BLAKE3 over the sorted `name version checksum` lines of `Cargo.lock` for
//!   the transitive closure of `W`'s *normal and build* registry dependencies (dev-dependencies
//!   do not change what a stage computes), plus the `[workspace.dependencies]` entries (feature
//!   sets) of its direct ones.
//!
//! A stage's code fingerprint is the map `crate → sources` and `crate (dependencies) →
//! dependencies` over the stage crate and every workspace crate it depends on, directly or not
//! ([`CodeTable::fingerprint_of`]). An edit to `seachange-grid` therefore changes the key of the
//! stages built on `seachange-grid` and of no other.
//!
//! The table is computed by the pipeline crate's build script from the checkout it is built in
//! ([`CodeTable::from_workspace`]) and embedded in the binary as text ([`CodeTable::to_text`]).
//! This file is also compiled into that build script, so it uses only `std`, `toml` and `blake3`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The fingerprint of one workspace crate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CrateCode {
    /// BLAKE3 of the crate's own sources (hex).
    pub sources: String,
    /// BLAKE3 of its locked registry dependencies (hex).
    pub dependencies: String,
    /// Workspace crates it depends on directly (normal and build dependencies).
    pub workspace_deps: Vec<String>,
}

/// Fingerprints of every workspace crate, by package name.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CodeTable {
    /// Package name → fingerprint.
    pub crates: BTreeMap<String, CrateCode>,
}

/// One member of the workspace as read from its `Cargo.toml`.
#[derive(Debug)]
struct Member {
    dir: PathBuf,
    /// Names of normal and build dependencies.
    deps: BTreeSet<String>,
}

fn read_toml(path: &Path) -> Result<toml::Table, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.parse::<toml::Table>()
        .map_err(|e| format!("{}: {e}", path.display()))
}

fn table_keys(t: &toml::Table, section: &str) -> BTreeSet<String> {
    t.get(section)
        .and_then(|v| v.as_table())
        .map(|d| d.keys().cloned().collect())
        .unwrap_or_default()
}

fn members(root: &Path, root_toml: &toml::Table) -> Result<BTreeMap<String, Member>, String> {
    let list = root_toml
        .get("workspace")
        .and_then(|w| w.get("members"))
        .and_then(|m| m.as_array())
        .ok_or("Cargo.toml: no [workspace] members")?;
    let mut out = BTreeMap::new();
    for m in list {
        let rel = m
            .as_str()
            .ok_or("Cargo.toml: a workspace member is not a string")?;
        let dir = root.join(rel);
        let t = read_toml(&dir.join("Cargo.toml"))?;
        let name = t
            .get("package")
            .and_then(|p| p.get("name"))
            .and_then(|n| n.as_str())
            .ok_or_else(|| format!("{rel}/Cargo.toml: no package name"))?
            .to_string();
        let mut deps = table_keys(&t, "dependencies");
        deps.extend(table_keys(&t, "build-dependencies"));
        out.insert(name, Member { dir, deps });
    }
    Ok(out)
}

/// Files under `dir`, recursively, sorted; hidden entries are skipped.
fn files_under(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), String> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| !n.starts_with('.'))
        })
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            files_under(&p, out)?;
        } else {
            out.push(p);
        }
    }
    Ok(())
}

/// Paths named by `include_str!("…")` / `include_bytes!("…")` in a source file, resolved
/// against that file's folder.
fn included_files(source: &Path, text: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for mac in ["include_str!(\"", "include_bytes!(\""] {
        let mut rest = text;
        while let Some(i) = rest.find(mac) {
            rest = &rest[i + mac.len()..];
            if let Some(end) = rest.find('"') {
                // Mentions in comments or string literals name no real file: skipped.
                if let Some(parent) = source.parent()
                    && parent.join(&rest[..end]).is_file()
                {
                    out.push(parent.join(&rest[..end]));
                }
                rest = &rest[end..];
            }
        }
    }
    out
}

/// The files that make up a member's sources, sorted and deduplicated.
fn member_files(m: &Member) -> Result<Vec<PathBuf>, String> {
    let mut files = vec![m.dir.join("Cargo.toml")];
    if m.dir.join("build.rs").is_file() {
        files.push(m.dir.join("build.rs"));
    }
    files_under(&m.dir.join("src"), &mut files)?;
    let mut extra = Vec::new();
    for f in &files {
        if f.extension().is_some_and(|e| e == "rs")
            && let Ok(text) = std::fs::read_to_string(f)
        {
            extra.extend(included_files(f, &text));
        }
    }
    files.extend(extra);
    files.sort();
    files.dedup();
    Ok(files)
}

fn put(h: &mut blake3::Hasher, bytes: &[u8]) {
    h.update(&(bytes.len() as u64).to_le_bytes());
    h.update(bytes);
}

fn hash_sources(m: &Member, files: &[PathBuf]) -> Result<String, String> {
    let mut h = blake3::Hasher::new();
    for f in files {
        let bytes = std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?;
        let rel = f.strip_prefix(&m.dir).unwrap_or(f);
        put(&mut h, rel.to_string_lossy().replace('\\', "/").as_bytes());
        put(&mut h, &bytes);
    }
    Ok(h.finalize().to_hex().to_string())
}

/// One `[[package]]` of `Cargo.lock`.
#[derive(Debug)]
struct Locked {
    name: String,
    version: String,
    checksum: String,
    deps: Vec<String>,
}

fn read_lock(path: &Path) -> Result<Vec<Locked>, String> {
    let t = read_toml(path)?;
    let pkgs = t
        .get("package")
        .and_then(|p| p.as_array())
        .ok_or("Cargo.lock: no packages")?;
    let s = |v: &toml::Value, k: &str| v.get(k).and_then(|x| x.as_str()).unwrap_or("").to_string();
    Ok(pkgs
        .iter()
        .map(|p| Locked {
            name: s(p, "name"),
            version: s(p, "version"),
            checksum: s(p, "checksum"),
            deps: p
                .get("dependencies")
                .and_then(|d| d.as_array())
                .map(|a| {
                    a.iter()
                        .filter_map(|x| x.as_str().map(str::to_string))
                        .collect()
                })
                .unwrap_or_default(),
        })
        .collect())
}

/// Index of the lock entry a dependency string (`name` or `name version …`) refers to.
fn resolve(lock: &[Locked], dep: &str) -> Option<usize> {
    let mut parts = dep.split_whitespace();
    let name = parts.next()?;
    let version = parts.next();
    lock.iter()
        .position(|p| p.name == name && version.is_none_or(|v| p.version == v))
}

/// Hash of the locked registry dependencies of one member (transitive), plus the workspace
/// specs of its direct ones.
fn hash_dependencies(
    name: &str,
    m: &Member,
    members: &BTreeMap<String, Member>,
    lock: &[Locked],
    workspace_deps: Option<&toml::Table>,
) -> String {
    let mut seen = BTreeSet::new();
    let mut stack: Vec<usize> = Vec::new();
    if let Some(me) = lock.iter().find(|p| p.name == name) {
        for d in &me.deps {
            let dep_name = d.split_whitespace().next().unwrap_or("");
            if m.deps.contains(dep_name)
                && !members.contains_key(dep_name)
                && let Some(i) = resolve(lock, d)
            {
                stack.push(i);
            }
        }
    }
    while let Some(i) = stack.pop() {
        if !seen.insert(i) {
            continue;
        }
        for d in &lock[i].deps {
            if let Some(j) = resolve(lock, d) {
                stack.push(j);
            }
        }
    }
    let mut lines: Vec<String> = seen
        .iter()
        .map(|&i| {
            let p = &lock[i];
            format!("{} {} {}", p.name, p.version, p.checksum)
        })
        .collect();
    lines.sort();
    let mut h = blake3::Hasher::new();
    for l in &lines {
        put(&mut h, l.as_bytes());
    }
    for d in &m.deps {
        if !members.contains_key(d)
            && let Some(spec) = workspace_deps.and_then(|w| w.get(d))
        {
            put(&mut h, format!("{d} = {spec}").as_bytes());
        }
    }
    h.finalize().to_hex().to_string()
}

impl CodeTable {
    /// Compute the table from a workspace checkout at `root`. Also returns every path whose
    /// change must recompute it (for the build script's `rerun-if-changed`).
    pub fn from_workspace(root: &Path) -> Result<(CodeTable, Vec<PathBuf>), String> {
        let root_toml = read_toml(&root.join("Cargo.toml"))?;
        let members = members(root, &root_toml)?;
        let lock = read_lock(&root.join("Cargo.lock"))?;
        let workspace_deps = root_toml
            .get("workspace")
            .and_then(|w| w.get("dependencies"))
            .and_then(|d| d.as_table());
        let mut watch = vec![root.join("Cargo.toml"), root.join("Cargo.lock")];
        let mut crates = BTreeMap::new();
        for (name, m) in &members {
            let files = member_files(m)?;
            let sources = hash_sources(m, &files)?;
            watch.push(m.dir.join("src"));
            watch.extend(
                files
                    .into_iter()
                    .filter(|f| !f.starts_with(m.dir.join("src"))),
            );
            let dependencies = hash_dependencies(name, m, &members, &lock, workspace_deps);
            let ws: Vec<String> = m
                .deps
                .iter()
                .filter(|d| members.contains_key(*d))
                .cloned()
                .collect();
            crates.insert(
                name.clone(),
                CrateCode {
                    sources,
                    dependencies,
                    workspace_deps: ws,
                },
            );
        }
        watch.sort();
        watch.dedup();
        Ok((CodeTable { crates }, watch))
    }

    /// One line per crate: `name sources dependencies dep1,dep2` (`-` for no dependency).
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        for (name, c) in &self.crates {
            let deps = if c.workspace_deps.is_empty() {
                "-".to_string()
            } else {
                c.workspace_deps.join(",")
            };
            s.push_str(&format!("{name} {} {} {deps}\n", c.sources, c.dependencies));
        }
        s
    }

    /// Parse [`CodeTable::to_text`]; malformed lines are skipped.
    pub fn from_text(text: &str) -> CodeTable {
        let mut crates = BTreeMap::new();
        for line in text.lines() {
            let f: Vec<&str> = line.split_whitespace().collect();
            if let [name, sources, dependencies, deps] = f[..] {
                let workspace_deps = if deps == "-" {
                    Vec::new()
                } else {
                    deps.split(',').map(str::to_string).collect()
                };
                crates.insert(
                    name.to_string(),
                    CrateCode {
                        sources: sources.to_string(),
                        dependencies: dependencies.to_string(),
                        workspace_deps,
                    },
                );
            }
        }
        CodeTable { crates }
    }

    /// Workspace crates `package` is built from: itself and its workspace dependencies,
    /// transitively, sorted.
    pub fn closure(&self, package: &str) -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![package.to_string()];
        while let Some(c) = stack.pop() {
            if !seen.insert(c.clone()) {
                continue;
            }
            if let Some(code) = self.crates.get(&c) {
                stack.extend(code.workspace_deps.iter().cloned());
            }
        }
        seen
    }

    /// The code fingerprint of a stage living in `package`: `crate → sources` and
    /// `crate (dependencies) → dependencies` over [`CodeTable::closure`]. A package missing from
    /// the table (a build outside a checkout) is fingerprinted by `fallback` alone.
    pub fn fingerprint_of(&self, package: &str, fallback: &str) -> BTreeMap<String, String> {
        let mut out = BTreeMap::new();
        for c in self.closure(package) {
            match self.crates.get(&c) {
                Some(code) => {
                    out.insert(c.clone(), code.sources.clone());
                    out.insert(format!("{c} (dependencies)"), code.dependencies.clone());
                }
                None => {
                    out.insert(c, fallback.to_string());
                }
            }
        }
        out
    }
}
