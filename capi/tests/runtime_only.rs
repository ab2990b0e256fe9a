//! What a game links: the C ABI, and the crate without its default features, depend on the
//! runtime alone (none of the CLI's or the bake's crates), as `cargo tree` resolves them.

use std::process::Command;

/// The crates `cargo tree` lists as normal (linked) dependencies of `args`.
fn linked(args: &[&str]) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "tree",
            "--locked",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
        ])
        .args(["--format", "{p}"])
        .args(args)
        .output()
        .expect("cargo tree");
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

const OFFLINE_ONLY: [&str; 5] = ["clap", "indicatif", "toml", "serde-value", "cbindgen"];

#[test]
fn the_c_abi_and_the_runtime_only_build_link_none_of_the_tools_crates() {
    for args in [
        &["-p", "footfall-capi"][..],
        &["-p", "footfall", "--no-default-features"][..],
    ] {
        let crates = linked(args);
        assert!(
            crates.iter().any(|c| c == "footfall"),
            "{args:?}: {crates:?}"
        );
        assert!(crates.iter().any(|c| c == "glam"), "{args:?}: {crates:?}");
        for c in OFFLINE_ONLY {
            assert!(!crates.iter().any(|k| k == c), "{args:?} links {c}");
        }
    }
    // The full tool does link them: the check can fail.
    let full = linked(&["-p", "footfall"]);
    assert!(full.iter().any(|c| c == "clap"), "{full:?}");
}
