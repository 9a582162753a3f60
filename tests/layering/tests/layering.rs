//! Dependencies point one way (ARCHITECTURE.md): a low crate never depends
//! on a higher one, and the plant stays free of I/O, tables and async.

use std::collections::BTreeMap;
use std::process::Command;

/// Normal (non-dev) dependencies of every workspace member, by package name.
fn workspace_deps() -> BTreeMap<String, Vec<String>> {
    deps_of_kind(false)
}

/// Dependencies of every workspace member, by package name: the normal
/// ones, or every kind (normal, dev and build) when `all`.
fn deps_of_kind(all: bool) -> BTreeMap<String, Vec<String>> {
    let out = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .expect("cargo metadata");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| all || d["kind"].is_null())
                .map(|d| d["name"].as_str().unwrap().to_string())
                .collect();
            (p["name"].as_str().unwrap().to_string(), deps)
        })
        .collect()
}

#[test]
fn inv_dependencies_point_down() {
    let deps = workspace_deps();
    let forbidden: [(&str, &[&str]); 4] = [
        (
            "fmscope-plant",
            &[
                "fmscope-ingest",
                "fmscope-analysis",
                "fmscope-viewer",
                "polars",
                "rerun",
                "tokio",
                "mcap",
                "pyo3",
            ],
        ),
        // The formats know nothing of the physics: a log is signals and
        // metadata, whatever made it.
        (
            "fmscope-ingest",
            &[
                "fmscope-plant",
                "fmscope-analysis",
                "fmscope-viewer",
                "rerun",
                "pyo3",
            ],
        ),
        // The numerics take vectors, not tables: polars stays in ingest
        // and the leaves.
        (
            "fmscope-analysis",
            &[
                "fmscope-ingest",
                "fmscope-viewer",
                "polars",
                "rerun",
                "tokio",
                "pyo3",
            ],
        ),
        (
            "fmscope-viewer",
            &[
                "fmscope-glue",
                "fmscope-service",
                "fmscope-cli",
                "fmscope-ingest",
            ],
        ),
    ];
    for (krate, banned) in forbidden {
        let Some(d) = deps.get(krate) else {
            panic!("{krate} is not in the workspace")
        };
        for b in banned {
            assert!(
                !d.iter().any(|x| x == b),
                "{krate} depends on {b}: dependencies must point down"
            );
        }
    }
}

/// The independent generator of the diagnosis tests (`tests/indep`) must
/// share no code with fmscope: no fmscope crate among its dependencies of
/// any kind, only std and the noise generators.
#[test]
fn inv_independent_generator_shares_nothing_with_fmscope() {
    let deps = deps_of_kind(true);
    let Some(d) = deps.get("fmscope-indep") else {
        panic!("fmscope-indep is not in the workspace")
    };
    for dep in d {
        assert!(
            ["rand", "rand_pcg", "rand_distr"].contains(&dep.as_str()),
            "fmscope-indep depends on {dep}: it may use only std, rand, rand_pcg and rand_distr"
        );
    }
}

/// rerun belongs to the viewer alone: no other workspace crate depends on
/// it directly (the CLI reaches it through `fmscope-viewer`), and the
/// viewer stays below the binaries and free of the formats.
#[test]
fn inv_only_the_viewer_depends_on_rerun() {
    let deps = workspace_deps();
    assert!(
        deps.get("fmscope-viewer")
            .is_some_and(|d| d.iter().any(|x| x == "rerun")),
        "fmscope-viewer is the crate that owns rerun"
    );
    for (krate, d) in &deps {
        if krate != "fmscope-viewer" {
            assert!(
                !d.iter().any(|x| x == "rerun"),
                "{krate} depends on rerun: only fmscope-viewer may"
            );
        }
    }
    let viewer = &deps["fmscope-viewer"];
    for b in ["fmscope-cli", "fmscope-ingest", "polars", "pyo3"] {
        assert!(
            !viewer.iter().any(|x| x == b),
            "fmscope-viewer depends on {b}: dependencies must point down"
        );
    }
}

/// The service is a leaf like the CLI: only the CLI depends on it, and it
/// reaches rerun through the viewer and the formats through ingest; the
/// HTTP and SQL stack (axum, tokio, rusqlite) stays out of every library
/// crate below it.
#[test]
fn inv_only_the_cli_depends_on_the_service() {
    let deps = workspace_deps();
    let all = deps_of_kind(true);
    for (krate, d) in &all {
        if krate != "fmscope-cli" {
            assert!(
                !d.iter().any(|x| x == "fmscope-service"),
                "{krate} depends on fmscope-service: only the CLI may"
            );
        }
    }
    let service = deps
        .get("fmscope-service")
        .expect("fmscope-service is in the workspace");
    for b in ["fmscope-cli", "rerun", "polars", "pyo3"] {
        assert!(
            !service.iter().any(|x| x == b),
            "fmscope-service depends on {b}: it glues ingest, analysis and the viewer"
        );
    }
    for krate in [
        "fmscope-plant",
        "fmscope-ingest",
        "fmscope-analysis",
        "fmscope-viewer",
    ] {
        for b in ["axum", "rusqlite", "postgres", "utoipa", "fmscope-service"] {
            assert!(
                !deps[krate].iter().any(|x| x == b),
                "{krate} depends on {b}: the service's stack stays in the service"
            );
        }
    }
}

/// The glue the three leaves share (`glue/`, crate `fmscope-glue`: the
/// CLI, the service and the Python binding call it, so they give the same
/// numbers): it sits on the library crates and carries none of a leaf's
/// stack (HTTP, SQL, Python, argument parsing), so any leaf may depend on
/// it; nothing but the leaves does.
#[test]
fn inv_the_shared_glue_sits_between_the_libraries_and_the_leaves() {
    let deps = workspace_deps();
    let glue = deps
        .get("fmscope-glue")
        .expect("fmscope-glue is in the workspace");
    for b in [
        "fmscope-cli",
        "fmscope-service",
        "fmscope-py",
        "axum",
        "tokio",
        "rusqlite",
        "pyo3",
        "polars",
        "rerun",
        "clap",
    ] {
        assert!(
            !glue.iter().any(|x| x == b),
            "fmscope-glue depends on {b}: it glues the library crates only"
        );
    }
    for leaf in ["fmscope-cli", "fmscope-service", "fmscope-py"] {
        assert!(
            deps[leaf].iter().any(|x| x == "fmscope-glue"),
            "{leaf} does not call the shared glue: it would drift from the others"
        );
    }
    for (krate, d) in &deps_of_kind(true) {
        if ![
            "fmscope-cli",
            "fmscope-service",
            "fmscope-py",
            "fmscope-tests",
        ]
        .contains(&krate.as_str())
        {
            assert!(
                !d.iter().any(|x| x == "fmscope-glue"),
                "{krate} depends on fmscope-glue: only the leaves may"
            );
        }
    }
}

/// MuJoCo belongs to `fmscope-mujoco` alone (a leaf beside the plant):
/// no other library crate depends on `mujoco-rs` or on it, so the plant,
/// analysis and formats build and test without MuJoCo, and it stays free
/// of the formats, tables and the viewer. The CLI reaches it only through
/// `fmscope-mujoco` (its MJCF text without the `engine` feature).
#[test]
fn inv_only_fmscope_mujoco_depends_on_mujoco() {
    let deps = workspace_deps();
    let mj = deps
        .get("fmscope-mujoco")
        .expect("fmscope-mujoco is in the workspace");
    assert!(mj.iter().any(|x| x == "mujoco-rs"));
    for (krate, d) in &deps {
        if krate != "fmscope-mujoco" {
            assert!(
                !d.iter().any(|x| x == "mujoco-rs"),
                "{krate} depends on mujoco-rs: only fmscope-mujoco may"
            );
        }
        if !["fmscope-mujoco", "fmscope-cli"].contains(&krate.as_str()) {
            assert!(
                !d.iter().any(|x| x == "fmscope-mujoco"),
                "{krate} depends on fmscope-mujoco: only the CLI (a leaf) may"
            );
        }
    }
    for b in [
        "fmscope-ingest",
        "fmscope-analysis",
        "fmscope-viewer",
        "fmscope-cli",
        "polars",
        "rerun",
        "tokio",
    ] {
        assert!(
            !mj.iter().any(|x| x == b),
            "fmscope-mujoco depends on {b}: it is physics beside the plant"
        );
    }
}

/// The Python binding (`python/`, crate `fmscope-py`) is a leaf that only
/// glues: it alone depends on pyo3, nothing depends on it, and it reaches
/// rerun through the viewer and the formats through ingest, never the CLI.
#[test]
fn inv_the_python_binding_is_a_thin_leaf() {
    let deps = workspace_deps();
    let Some(py) = deps.get("fmscope-py") else {
        panic!("fmscope-py is not in the workspace")
    };
    assert!(
        py.iter().any(|x| x == "pyo3"),
        "fmscope-py is the crate that owns pyo3"
    );
    for b in ["fmscope-cli", "rerun", "mcap"] {
        assert!(
            !py.iter().any(|x| x == b),
            "fmscope-py depends on {b}: it glues the library crates only"
        );
    }
    for (krate, d) in &deps_of_kind(true) {
        if krate != "fmscope-py" {
            for b in ["pyo3", "fmscope-py"] {
                assert!(
                    !d.iter().any(|x| x == b),
                    "{krate} depends on {b}: only the binding may, and nothing on it"
                );
            }
        }
    }
}

/// Every package `fmscope-py` builds with, with its features, as `cargo
/// tree` resolves them for `packages` (`-p fmscope-py` alone, or the whole
/// workspace with dev-dependencies, as `cargo test --workspace` builds).
/// `--locked`, not `--offline`: on a fresh machine this test runs before
/// anything has fetched the crates, and `cargo tree` reads their manifests.
fn features_of(args: &[&str]) -> BTreeMap<String, String> {
    let out = Command::new(env!("CARGO"))
        .args(["tree", "--locked", "--prefix", "none", "-f", "{p}|{f}"])
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .expect("cargo tree");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut m: BTreeMap<String, std::collections::BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Some((pkg, feats)) = line.split_once('|') else {
            continue;
        };
        // `name vX.Y.Z`, without the path or `(proc-macro)` / `(*)` marks.
        let id: String = pkg.split_whitespace().take(2).collect::<Vec<_>>().join(" ");
        let feats = feats.trim_end_matches(" (*)");
        m.entry(id)
            .or_default()
            .extend(feats.split(',').filter(|f| !f.is_empty()).map(String::from));
    }
    m.into_iter()
        .map(|(k, v)| (k, v.into_iter().collect::<Vec<_>>().join(",")))
        .collect()
}

/// maturin builds `fmscope-py` alone; cargo unifies features over the
/// packages it builds, so any dependency whose features differ from the
/// `cargo test --workspace` build would be compiled again, with
/// everything above it (libc alone drags polars and rerun: ~400 crates,
/// half an hour on the shared cores). The binding therefore asks for the
/// features the workspace unifies (python/Cargo.toml): every package it
/// shares with the workspace must have the same features.
#[test]
fn inv_the_binding_builds_with_the_workspace_features() {
    let alone = features_of(&["-p", "fmscope-py", "-e", "normal,build"]);
    let workspace = features_of(&["--workspace"]);
    let differ: Vec<String> = alone
        .iter()
        .filter_map(|(pkg, f)| {
            let w = workspace.get(pkg)?;
            (w != f).then(|| format!("{pkg}: alone [{f}], in the workspace [{w}]"))
        })
        .collect();
    assert!(
        differ.is_empty(),
        "fmscope-py alone resolves other features than the workspace (maturin would recompile them): add the workspace's features to python/Cargo.toml: {differ:#?}"
    );
}

/// Argument parsing and HTTP are the leaves' business: no crate below the
/// CLI, the service and the binding depends on clap or axum (or on tokio,
/// which would bring a runtime into the libraries).
#[test]
fn inv_nothing_below_the_leaves_parses_arguments_or_serves_http() {
    let leaves = ["fmscope-cli", "fmscope-service", "fmscope-py"];
    let deps = workspace_deps();
    assert!(
        deps.keys()
            .filter(|k| !leaves.contains(&k.as_str()))
            .count()
            >= 8,
        "the workspace's libraries are not all seen: {:?}",
        deps.keys().collect::<Vec<_>>()
    );
    for (krate, d) in &deps {
        if leaves.contains(&krate.as_str()) {
            continue;
        }
        for b in ["clap", "axum", "tokio"] {
            assert!(
                !d.iter().any(|x| x == b),
                "{krate} depends on {b}: only the leaves ({leaves:?}) may"
            );
        }
    }
}
