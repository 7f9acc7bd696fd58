//! The real Horus shot files in `shared/data/horus-shots/` (beside the repository), for the
//! tests, the retime example and the retime bench.

use std::path::{Path, PathBuf};

/// The folder of the Horus shots.
pub const SHOTS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/horus-shots");

/// Every `.json` file of [`SHOTS`], sorted by name. Panics, naming the folder, when it cannot
/// be read or holds no shot.
pub fn horus_files() -> Vec<PathBuf> {
    let dir = Path::new(SHOTS);
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| {
        panic!(
            "the Horus shot files must be at {} (shared/data/horus-shots beside the repository): {e}",
            dir.display()
        )
    });
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.expect("readable directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no .json files in {}", dir.display());
    files
}
