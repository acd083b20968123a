//! The architecture's rules (README, "Layout"), held by the compiler's view of the workspace
//! (`cargo tree`) and by the sources' imports:
//! 1. the daemon's dependency closure has no simulator, renderer, png, zip or rayon;
//! 2. drivers know nothing of inference or publishing; publishing knows nothing of drivers;
//! 3. one implementation each of crops and IMU features (the core's), and the constants Python
//!    shares with Rust come from one committed file that Rust writes;
//! 4. the client depends only on the payload definition (its own crate, iceoryx2, thiserror);
//! 5. no import cycles between modules.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The packages in `package`'s normal (non-dev, non-build) dependency closure, as `cargo tree`
/// resolves them for a build of that package alone, with its default features.
fn closure(package: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(root())
        .args(["tree", "--offline", "--locked", "-p", package, "-e", "normal", "--prefix", "none", "--format", "{p}"])
        .output()
        .expect("run cargo tree");
    assert!(out.status.success(), "cargo tree -p {package}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

fn assert_none_of(package: &str, forbidden: &[&str]) {
    let deps = closure(package);
    assert!(deps.contains(package), "cargo tree -p {package} did not list the package itself: {deps:?}");
    let found: Vec<&&str> = forbidden.iter().filter(|f| deps.contains(**f)).collect();
    assert!(found.is_empty(), "{package}'s dependency closure contains {found:?}");
}

#[test]
fn rule_1_the_daemon_builds_without_simulator_renderer_png_zip_or_rayon() {
    // The renderer (`viz`, `plot`) lives in the tools crate.
    assert_none_of("avi-htd", &["avi-ht-sim", "avi-ht-tools", "png", "zip", "rayon", "foxglove"]);
    // The check sees them where they are.
    let tools = closure("avi-ht-tools");
    for present in ["avi-ht-sim", "avi-htd", "png", "zip", "rayon"] {
        assert!(tools.contains(present), "cargo tree -p avi-ht-tools lacks {present}: {tools:?}");
    }
}

#[test]
fn rule_2_drivers_know_nothing_of_inference_or_publishing() {
    assert_none_of("avi-ht-drivers", &["ort", "ndarray", "iceoryx2", "avi-ht-client", "avi-ht-core", "avi-htd"]);
}

#[test]
fn rule_2_publishing_knows_nothing_of_drivers() {
    let publish = read(&root().join("src/daemon/publish.rs"));
    for forbidden in ["avi_ht_drivers", "crate::sources", "sources::"] {
        assert!(!publish.contains(forbidden), "src/daemon/publish.rs refers to `{forbidden}`");
    }
    // The payload and its subscriber neither.
    assert_none_of("avi-ht-client", &["avi-ht-drivers", "hidapi", "rusb"]);
}

#[test]
fn rule_2_the_simulator_and_the_tools_need_no_usb_stack() {
    assert_none_of("avi-ht-sim", &["hidapi", "rusb", "libusb1-sys", "ort", "iceoryx2"]);
    assert_none_of("avi-ht-core", &["hidapi", "rusb", "libusb1-sys", "ort", "iceoryx2"]);
    assert_none_of("avi-ht-tools", &["hidapi", "rusb", "libusb1-sys"]);
    // The daemon, with its default `devices` feature, has them.
    let daemon = closure("avi-htd");
    assert!(daemon.contains("hidapi") && daemon.contains("rusb"), "{daemon:?}");
}

#[test]
fn rule_4_the_client_depends_only_on_the_payload_definition() {
    let ours: Vec<String> = closure("avi-ht-client").into_iter().filter(|p| p.starts_with("avi-ht")).collect();
    assert_eq!(ours, ["avi-ht-client"], "the client pulls in other workspace crates");
    // The C library is the client for C: nothing of ours beyond it (an engine links it alone).
    let mut ours: Vec<String> = closure("avi-ht-client-c").into_iter().filter(|p| p.starts_with("avi-ht")).collect();
    ours.sort();
    assert_eq!(ours, ["avi-ht-client", "avi-ht-client-c"], "the C library pulls in other workspace crates");
}

/// Every free function and type of these core files is defined nowhere outside the core:
/// dataset export and the runtime call the one implementation.
#[test]
fn rule_3_one_implementation_each_of_crops_and_imu_features() {
    let owners = ["core/src/crop.rs", "core/src/features/window.rs", "core/src/features/orientation.rs"];
    let mut names = BTreeMap::new();
    for owner in owners {
        for name in pub_items(&read(&root().join(owner))) {
            names.insert(name, owner);
        }
    }
    assert!(names.contains_key("crop_view") && names.contains_key("ImuFeatureBuilder"), "{names:?}");
    for file in rust_files(&root()) {
        let rel = file.strip_prefix(root()).unwrap().to_string_lossy().to_string();
        if rel.starts_with("core/") {
            continue;
        }
        let text = read(&file);
        for (name, owner) in &names {
            for definition in [format!("fn {name}("), format!("struct {name} "), format!("struct {name}<")] {
                assert!(!text.contains(&definition), "{rel} defines `{name}` again (the one is in {owner})");
            }
        }
    }
    // Both users import the core's.
    for user in ["tools/src/dataset.rs", "src/tracker/mod.rs"] {
        let text = read(&root().join(user));
        assert!(text.contains("avi_ht_core::crop"), "{user} does not use avi_ht_core::crop");
    }
}

#[test]
fn rule_5_no_import_cycles_between_modules() {
    for (krate, src) in
        [("avi-htd", "src"), ("avi-ht-core", "core/src"), ("avi-ht-sim", "sim/src"), ("avi-ht-tools", "tools/src")]
    {
        let graph = module_graph(&root().join(src));
        eprintln!("{krate} module graph:");
        for (from, to) in &graph {
            eprintln!("  {from} -> {}", to.iter().cloned().collect::<Vec<_>>().join(", "));
        }
        assert!(graph.len() > 2, "{krate}: found too few modules: {graph:?}");
        if let Some(cycle) = find_cycle(&graph) {
            panic!("{krate}: modules import each other: {}", cycle.join(" -> "));
        }
    }
}

#[test]
fn the_cycle_check_finds_a_cycle() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    g.entry("a".into()).or_default().insert("b".into());
    g.entry("b".into()).or_default().insert("c".into());
    g.entry("c".into()).or_default().insert("a".into());
    g.entry("d".into()).or_default().insert("a".into());
    let cycle = find_cycle(&g).expect("a -> b -> c -> a");
    assert_eq!(cycle.first(), cycle.last());
    assert_eq!(cycle.len(), 4);
    g.get_mut("c").unwrap().clear();
    assert!(find_cycle(&g).is_none());
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap().flatten() {
            let path = entry.path();
            let name = entry.file_name().to_string_lossy().to_string();
            if path.is_dir() {
                if !["target", ".git", "node_modules", "out"].contains(&name.as_str()) && !name.starts_with('.') {
                    stack.push(path);
                }
            } else if name.ends_with(".rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The free functions and types a file defines (column 0: methods are the types' own).
fn pub_items(text: &str) -> Vec<String> {
    text.lines()
        .filter_map(|l| ["pub fn ", "pub struct ", "pub enum "].iter().find_map(|k| l.strip_prefix(k)))
        .filter_map(|rest| rest.split(['(', '<', ' ', '{', ';']).next())
        .filter(|name| !name.is_empty())
        .map(str::to_string)
        .collect()
}

/// Strips comments, so that a module named in a doc comment is not an import.
fn code_only(text: &str) -> String {
    text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// Module -> the modules it uses, for one crate's sources. Nodes are the crate's top-level
/// modules (`crate::x`) and, inside each directory module, its child modules (`super::y`
/// from a sibling, `crate::x::y` from anywhere).
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let files = rust_files(src);
    // Module path of each file: src/a/b.rs -> a::b, src/a/mod.rs -> a, src/lib.rs -> (root).
    let module_of = |file: &Path| -> Vec<String> {
        let rel = file.strip_prefix(src).unwrap();
        let mut parts: Vec<String> =
            rel.iter().map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string()).collect();
        if parts.last().is_some_and(|p| p == "mod" || p == "lib" || p == "main") {
            parts.pop();
        }
        parts
    };
    // Binaries are crates of their own (`src/bin`, `tools/src/bin`).
    let files: Vec<PathBuf> = files.into_iter().filter(|f| !f.components().any(|c| c.as_os_str() == "bin")).collect();
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(f)).filter(|m| !m.is_empty()).collect();
    let is_module = |path: &[String]| modules.contains(path);
    for file in &files {
        let me = module_of(file);
        if me.is_empty() {
            continue;
        }
        let text = code_only(&read(file));
        let mut used: BTreeSet<Vec<String>> = BTreeSet::new();
        for (prefix, base) in [("crate::", Vec::new()), ("super::", me[..me.len().saturating_sub(1)].to_vec())] {
            for (at, _) in text.match_indices(prefix) {
                let rest = &text[at + prefix.len()..];
                let mut path = base.clone();
                for seg in rest.split("::") {
                    let seg: String = seg.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                    if seg.is_empty() {
                        break;
                    }
                    let mut next = path.clone();
                    next.push(seg);
                    if !is_module(&next) {
                        break;
                    }
                    path = next;
                }
                if !path.is_empty() {
                    used.insert(path);
                }
            }
        }
        for target in used {
            // Compare at the level where the two diverge: siblings under one parent.
            let common = me.iter().zip(&target).take_while(|(a, b)| a == b).count();
            if common >= me.len() || common >= target.len() {
                continue; // a module and its own descendants or ancestors
            }
            let from = me[..=common].join("::");
            let to = target[..=common].join("::");
            graph.entry(from).or_default().insert(to.clone());
            graph.entry(to).or_default();
        }
    }
    for m in &modules {
        graph.entry(m[..1].join("::")).or_default();
    }
    graph
}

fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    // Depth-first search with colours: 1 on the stack, 2 done.
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        colour: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        colour.insert(node.to_string(), 1);
        stack.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            match colour.get(next.as_str()) {
                Some(1) => {
                    let start = stack.iter().position(|s| s == next).unwrap_or(0);
                    let mut cycle = stack[start..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                Some(_) => {}
                None => {
                    if let Some(c) = visit(next, graph, colour, stack) {
                        return Some(c);
                    }
                }
            }
        }
        stack.pop();
        colour.insert(node.to_string(), 2);
        None
    }
    let mut colour = BTreeMap::new();
    for node in graph.keys() {
        if !colour.contains_key(node) {
            let mut stack = Vec::new();
            if let Some(c) = visit(node, graph, &mut colour, &mut stack) {
                return Some(c);
            }
        }
    }
    None
}
