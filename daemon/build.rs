//! Embeds the operator web UI (`web/dist`, built by `npm ci && npm run build` in `web/`)
//! into the binary: writes `$OUT_DIR/web_assets.rs`, a table of every file of `web/dist`
//! (path relative to it, bytes through `include_bytes!`) that `src/web.rs` serves.
//!
//! Without `web/dist/index.html` the build stops with an error naming the command to run:
//! a daemon without its UI is not built silently.

use std::path::{Path, PathBuf};

fn files(dir: &Path, base: &Path, out: &mut Vec<(String, PathBuf)>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            files(&path, base, out);
        } else {
            let rel = path
                .strip_prefix(base)
                .expect("under the base")
                .to_str()
                .unwrap_or_else(|| panic!("{} is not UTF-8", path.display()))
                .replace('\\', "/");
            out.push((rel, path));
        }
    }
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let dist = manifest.join("../web/dist");
    println!("cargo:rerun-if-changed={}", dist.display());
    println!("cargo:rerun-if-changed=build.rs");
    if !dist.join("index.html").is_file() {
        panic!(
            "\n\nthe operator web UI is not built: {} has no index.html.\n\
             Build it first:  scripts/build-web   (npm ci && npm run build in web/; needs node 20)\n\
             (scripts/demo and .ci/run run it before cargo)\n\n",
            dist.display()
        );
    }
    let dist = dist.canonicalize().expect("web/dist exists");
    let mut found = Vec::new();
    files(&dist, &dist, &mut found);
    let mut code = String::from(
        "/// Every file of `web/dist`: (path relative to it, contents).\npub static ASSETS: &[(&str, &[u8])] = &[\n",
    );
    for (rel, path) in &found {
        code.push_str(&format!(
            "    ({rel:?}, include_bytes!({:?})),\n",
            path.display().to_string()
        ));
    }
    code.push_str("];\n");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("set by cargo")).join("web_assets.rs");
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("cannot write {}: {e}", out.display()));
}
