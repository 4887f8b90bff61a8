//! The `use` graph of `src/` has no circle: between the top-level modules (`crate::a` used
//! in `b` and `crate::b` in `a`, directly or round a longer circle), nor between the files of
//! one module (`super::x` / `crate::m::x`). The layers of docs/architecture.md hold only if
//! nothing lower imports something higher; this test reads every file and fails naming the
//! circle. Comments and `#[cfg(test)]` code are left out (tests may reach anywhere). The
//! table of layers in docs/architecture.md is checked too: every module is in it, and each
//! uses only modules of lower layers or of its own layer's left.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// A node: the top-level module, and the file inside it (`None` for `src/a.rs`).
type Node = (String, Option<String>);

/// Edges between modules and between files of one module.
#[derive(Default)]
struct Graph {
    modules: BTreeMap<String, BTreeSet<String>>,
    files: BTreeMap<String, BTreeSet<String>>,
}

/// The identifiers following each occurrence of `prefix` (`crate::` or `super::`): the first
/// path segment, or each first segment of a `{...}` group.
fn segments_after(text: &str, prefix: &str) -> Vec<(String, Option<String>)> {
    let mut found = Vec::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    let mut rest = text;
    while let Some(at) = rest.find(prefix) {
        let before = rest[..at].chars().last();
        let after = &rest[at + prefix.len()..];
        rest = after;
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        if let Some(group) = after.strip_prefix('{') {
            // `crate::{a, b::c}`: the first segment of each top-level item of the group.
            let mut depth = 0usize;
            let mut item_start = true;
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if c.is_whitespace() => {}
                    _ if item_start && depth == 0 => {
                        item_start = false;
                        let first = ident(&group[i..]);
                        let second = group[i + first.len()..]
                            .strip_prefix("::")
                            .map(ident)
                            .filter(|s| !s.is_empty());
                        found.push((first, second));
                    }
                    _ => {}
                }
            }
        } else {
            let first = ident(after);
            let second = after[first.len()..]
                .strip_prefix("::")
                .map(ident)
                .filter(|s| !s.is_empty());
            found.push((first, second));
        }
    }
    found
}

/// The code of a file as the graph sees it: without `//` comments, up to `#[cfg(test)]`.
fn code_of(text: &str) -> String {
    let code = text.split("#[cfg(test)]").next().unwrap_or("");
    code.lines()
        .map(|line| match line.find("//") {
            Some(at) => &line[..at],
            None => line,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The graph of the files `(node, code)`.
fn graph(files: &[(Node, String)]) -> Graph {
    let top: BTreeSet<&str> = files
        .iter()
        .map(|((m, _), _)| m.as_str())
        .filter(|m| *m != "main" && *m != "lib")
        .collect();
    let mut siblings: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for ((m, s), _) in files {
        if let Some(s) = s {
            siblings.entry(m).or_default().insert(s);
        }
    }
    let mut g = Graph::default();
    for ((m, s), code) in files {
        let code = code_of(code);
        let own_files = siblings.get(m.as_str());
        let is_sibling = |b: &str| own_files.is_some_and(|f| f.contains(b));
        for (first, second) in segments_after(&code, "crate::") {
            if top.contains(first.as_str()) && &first != m {
                g.modules
                    .entry(m.clone())
                    .or_default()
                    .insert(first.clone());
            }
            if let (Some(s), Some(b)) = (s, &second) {
                if &first == m && is_sibling(b) && b != s {
                    g.files
                        .entry(format!("{m}/{s}"))
                        .or_default()
                        .insert(format!("{m}/{b}"));
                }
            }
        }
        if let Some(s) = s.as_ref().filter(|s| *s != "mod") {
            for (first, _) in segments_after(&code, "super::") {
                if is_sibling(&first) && &first != s {
                    g.files
                        .entry(format!("{m}/{s}"))
                        .or_default()
                        .insert(format!("{m}/{first}"));
                }
            }
        }
    }
    g
}

/// The strongly connected components of more than one node (Tarjan).
fn circles(edges: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct Search<'a> {
        edges: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on_stack: BTreeSet<&'a str>,
        found: Vec<Vec<String>>,
    }
    impl<'a> Search<'a> {
        fn visit(&mut self, v: &'a str) {
            let n = self.index.len();
            self.index.insert(v, n);
            self.low.insert(v, n);
            self.stack.push(v);
            self.on_stack.insert(v);
            for w in self.edges.get(v).into_iter().flatten() {
                let w = w.as_str();
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let low = self.low[v].min(self.low[w]);
                    self.low.insert(v, low);
                } else if self.on_stack.contains(w) {
                    let low = self.low[v].min(self.index[w]);
                    self.low.insert(v, low);
                }
            }
            if self.low[v] == self.index[v] {
                let mut component = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on_stack.remove(w);
                    component.push(w.to_string());
                    if w == v {
                        break;
                    }
                }
                if component.len() > 1 {
                    component.sort();
                    self.found.push(component);
                }
            }
        }
    }
    let mut search = Search {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        found: Vec::new(),
    };
    let nodes: BTreeSet<&str> = edges
        .iter()
        .flat_map(|(v, ws)| std::iter::once(v.as_str()).chain(ws.iter().map(String::as_str)))
        .collect();
    for v in nodes {
        if !search.index.contains_key(v) {
            search.visit(v);
        }
    }
    search.found
}

/// Every `.rs` file under `src` as `((module, file), text)`.
fn read_tree(src: &Path) -> Vec<(Node, String)> {
    let mut files = Vec::new();
    let mut pending = vec![src.to_path_buf()];
    while let Some(dir) = pending.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let relative = path.strip_prefix(src).unwrap().with_extension("");
                let parts: Vec<String> = relative
                    .iter()
                    .map(|p| p.to_string_lossy().into_owned())
                    .collect();
                let node = (parts[0].clone(), parts.get(1).cloned());
                files.push((node, std::fs::read_to_string(&path).unwrap()));
            }
        }
    }
    files
}

fn node(module: &str, file: Option<&str>, code: &str) -> (Node, String) {
    ((module.into(), file.map(Into::into)), code.into())
}

#[test]
fn src_has_no_import_circle() {
    let files = read_tree(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    assert!(files.len() > 100, "read {} files", files.len());
    let g = graph(&files);
    // The graph is not empty: the check looks at real edges.
    assert!(g.modules["run"].contains("plant"), "{:?}", g.modules["run"]);
    assert!(g.files["plant/stepping"].contains("plant/model"));
    let module_circles = circles(&g.modules);
    let file_circles = circles(&g.files);
    assert!(
        module_circles.is_empty() && file_circles.is_empty(),
        "import circles between modules: {module_circles:?}; between files of one module: \
         {file_circles:?} (docs/architecture.md: a lower layer must not import a higher one)"
    );
}

/// The layers of docs/architecture.md's table: each module's (layer, position in it).
fn layers_of(doc: &str, modules: &BTreeSet<String>) -> BTreeMap<String, (usize, usize)> {
    let mut layers = BTreeMap::new();
    for line in doc.lines() {
        let Some(row) = line.strip_prefix("| ") else {
            continue;
        };
        let mut cells = row.split(" | ");
        let Some(layer) = cells
            .next()
            .and_then(|c| c.split_whitespace().next())
            .and_then(|n| n.parse::<usize>().ok())
        else {
            continue;
        };
        let names = cells.next().unwrap_or("");
        let ticked = names.split('`').skip(1).step_by(2);
        for (position, name) in ticked.filter(|n| modules.contains(*n)).enumerate() {
            layers.insert(name.to_string(), (layer, position));
        }
    }
    layers
}

/// The edges that go up a layer, or right within one.
fn upward(
    edges: &BTreeMap<String, BTreeSet<String>>,
    layers: &BTreeMap<String, (usize, usize)>,
) -> Vec<String> {
    let mut found = Vec::new();
    for (from, tos) in edges {
        for to in tos {
            if let (Some(a), Some(b)) = (layers.get(from), layers.get(to)) {
                if b >= a {
                    found.push(format!("{from} (layer {}) uses {to} (layer {})", a.0, b.0));
                }
            }
        }
    }
    found
}

#[test]
fn every_module_uses_only_lower_layers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let files = read_tree(&root.join("src"));
    let modules: BTreeSet<String> = files
        .iter()
        .map(|((m, _), _)| m.clone())
        .filter(|m| m != "main" && m != "lib")
        .collect();
    let doc = std::fs::read_to_string(root.join("docs/architecture.md")).unwrap();
    let layers = layers_of(&doc, &modules);
    let missing: Vec<&String> = modules
        .iter()
        .filter(|m| !layers.contains_key(*m))
        .collect();
    assert!(
        missing.is_empty(),
        "modules not in docs/architecture.md's table of layers: {missing:?}"
    );
    let g = graph(&files);
    let up = upward(&g.modules, &layers);
    assert!(
        up.is_empty(),
        "against docs/architecture.md's layers: {up:?}"
    );
}

#[test]
fn an_upward_use_is_found() {
    let modules: BTreeSet<String> = ["model", "plant", "scenario"].map(String::from).into();
    let doc = "| layer | modules |\n|---|---|\n| 0 data | `model` (`PerJoint`) | x |\n\
               | 2 parts | `scenario`, `plant` | y |\n";
    let layers = layers_of(doc, &modules);
    assert_eq!(layers["model"], (0, 0));
    assert_eq!(layers["plant"], (2, 1));
    let edges: BTreeMap<String, BTreeSet<String>> = [
        (
            "plant".to_string(),
            BTreeSet::from(["scenario".to_string(), "model".into()]),
        ),
        (
            "scenario".to_string(),
            BTreeSet::from(["plant".to_string()]),
        ),
    ]
    .into();
    assert_eq!(
        upward(&edges, &layers),
        vec!["scenario (layer 2) uses plant (layer 2)".to_string()]
    );
}

#[test]
fn a_circle_is_found() {
    let files = [
        node("scenario", Some("mod"), "use crate::sensing::Spec;\n"),
        node("sensing", Some("mod"), "use crate::control::X;\n"),
        node(
            "control",
            Some("mod"),
            "pub fn f(s: &crate::scenario::Scenario) {}\n",
        ),
        node("model", None, "// use crate::scenario::Scenario;\n"),
        node("plant", Some("model"), "use super::stepping::Plant;\n"),
        node(
            "plant",
            Some("stepping"),
            "use super::{model::Model, PlantError};\n",
        ),
        node(
            "plant",
            Some("stepper"),
            "use crate::{model::Robot, plant::model};\n#[cfg(test)]\nuse crate::scenario::S;\n",
        ),
    ];
    let g = graph(&files);
    assert_eq!(
        circles(&g.modules),
        vec![vec![
            "control".to_string(),
            "scenario".into(),
            "sensing".into()
        ]]
    );
    assert_eq!(
        circles(&g.files),
        vec![vec!["plant/model".to_string(), "plant/stepping".into()]]
    );
    // Comments and test code make no edge; a grouped `use crate::{...}` does.
    assert!(!g.modules.contains_key("model"));
    assert_eq!(
        g.modules["plant"],
        BTreeSet::from(["model".to_string()]),
        "{:?}",
        g.modules["plant"]
    );
}
