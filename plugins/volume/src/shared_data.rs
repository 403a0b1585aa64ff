//! The team's shared data (`../shared/data` beside the checkout) for tests: real scans, the
//! SimpleITK reference and a treatment set. A test whose file is missing skips with a message on
//! a developer's machine, and fails in CI (`CI` set), where a missing file means a broken set-up.

use std::path::PathBuf;

/// `../shared/data/RELATIVE` when it exists; else `None` after saying it is skipped, or a panic
/// when `CI` is set.
pub fn shared_data(relative: &str) -> Option<PathBuf> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(relative);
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
