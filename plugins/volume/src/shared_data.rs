//! The team's shared data (`../shared/data` beside the checkout) for tests: real scans, the
//! SimpleITK reference and a treatment set. A test whose file is missing skips with a message on
//! a developer's machine, and fails in CI (`CI` set), where a missing file means a broken set-up.

use std::path::PathBuf;

/// The shared data folder: `shared/data` in the nearest folder above the package under test
/// that has one. The package is found at run time (cargo sets `CARGO_MANIFEST_DIR` for tests):
/// a build directory shared by several checkouts (CI's clone and a working copy) holds this
/// crate compiled in either, so the path it was compiled at may be another checkout's.
fn shared_root() -> PathBuf {
    let package = std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    package
        .ancestors()
        .map(|folder| folder.join("shared/data"))
        .find(|data| data.is_dir())
        .unwrap_or_else(|| package.join("../shared/data"))
}

/// `../shared/data/RELATIVE` when it exists; else `None` after saying it is skipped, or a panic
/// when `CI` is set.
pub fn shared_data(relative: &str) -> Option<PathBuf> {
    let path = shared_root().join(relative);
    if path.exists() {
        return Some(path);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} not found, and CI is set: CI must have ../shared/data",
        path.display()
    );
    println!("skipped: {} not found", path.display());
    None
}
