//! Where the app's run-time files are (the sample lessons and recordings under `assets/`): in the
//! package's share folder when installed (the `.deb`'s `/usr/bin/medxr` finds
//! `/usr/share/medxr/assets`, the AppImage's `usr/bin/medxr` its `usr/share/medxr/assets`), beside
//! the binary in an unpacked archive, or in the source tree it was built from. Shaders need no
//! finding: they are compiled into the binary.

use std::path::{Path, PathBuf};

/// The environment variable that names the folder holding `assets/` (for a layout of one's own).
pub const DATA_DIR_VARIABLE: &str = "MEDXR_DATA_DIR";

/// The folder holding `assets/`, if any of the places it is looked for has one.
pub fn data_dir() -> Option<PathBuf> {
    let exe = std::env::current_exe()
        .ok()
        .and_then(|e| e.canonicalize().ok());
    let named = std::env::var_os(DATA_DIR_VARIABLE).map(PathBuf::from);
    // Under cargo the source tree is the one cargo runs from: a build directory shared by two
    // checkouts may hold this crate compiled in the other.
    let source = std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    data_dir_among(&candidates(named, exe.as_deref(), &source))
}

/// The places looked in, in order: the folder named by the environment, the installed share
/// folder beside the binary's `bin`, the binary's own folder, the source tree.
fn candidates(named: Option<PathBuf>, exe: Option<&Path>, source: &Path) -> Vec<PathBuf> {
    let exe_dir = exe.and_then(Path::parent);
    named
        .into_iter()
        .chain(
            exe_dir
                .and_then(Path::parent)
                .map(|p| p.join("share/medxr")),
        )
        .chain(exe_dir.map(Path::to_path_buf))
        .chain([source.to_path_buf()])
        .collect()
}

fn data_dir_among(candidates: &[PathBuf]) -> Option<PathBuf> {
    candidates
        .iter()
        .find(|dir| dir.join("assets").is_dir())
        .cloned()
}

/// `assets/RELATIVE` in the data folder; relative to the working folder where none is found.
pub fn asset(relative: &str) -> PathBuf {
    data_dir()
        .map(|dir| dir.join("assets"))
        .unwrap_or_else(|| PathBuf::from("assets"))
        .join(relative)
}

/// A lesson given by name (`phantom-thorax`) rather than by path: the sample of that name in
/// `assets/lessons`. A path that exists, or any name with a folder or extension in it, is kept.
pub fn lesson_file(given: &Path) -> PathBuf {
    let bare = given.components().count() == 1 && given.extension().is_none();
    if given.exists() || !bare {
        return given.to_path_buf();
    }
    let sample = asset(&format!("lessons/{}.toml", given.display()));
    if sample.is_file() {
        sample
    } else {
        given.to_path_buf()
    }
}

/// The names of the sample lessons in `assets/lessons`, sorted.
pub fn sample_lessons() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(asset("lessons"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name().to_string_lossy().into_owned();
            name.strip_suffix(".toml").map(str::to_owned)
        })
        .collect();
    names.sort();
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_installed_binary_looks_in_the_share_folder_beside_its_bin_folder_first() {
        let found = candidates(
            None,
            Some(Path::new("/usr/bin/medxr")),
            Path::new("/build/medxr"),
        );
        assert_eq!(
            found,
            [
                PathBuf::from("/usr/share/medxr"),
                PathBuf::from("/usr/bin"),
                PathBuf::from("/build/medxr")
            ]
        );
        let named = candidates(
            Some("/opt/data".into()),
            Some(Path::new("/tmp/x/medxr")),
            Path::new("/src"),
        );
        assert_eq!(named[0], PathBuf::from("/opt/data"));
    }

    #[test]
    fn the_first_candidate_holding_assets_wins() {
        let root = std::env::temp_dir().join(format!("medxr-data-{}", std::process::id()));
        let installed = root.join("usr/share/medxr");
        std::fs::create_dir_all(installed.join("assets/lessons")).unwrap();
        let empty = root.join("usr/bin");
        std::fs::create_dir_all(&empty).unwrap();
        let found = data_dir_among(&[root.join("missing"), empty, installed.clone()]);
        std::fs::remove_dir_all(&root).unwrap();
        assert_eq!(found, Some(installed));
    }

    #[test]
    fn a_bare_lesson_name_is_the_sample_of_that_name_and_a_path_is_kept() {
        let sample = lesson_file(Path::new("phantom-thorax"));
        assert!(
            sample.ends_with("assets/lessons/phantom-thorax.toml") && sample.is_file(),
            "{}",
            sample.display()
        );
        assert_eq!(
            lesson_file(Path::new("lessons/missing.toml")),
            Path::new("lessons/missing.toml")
        );
        assert_eq!(
            lesson_file(Path::new("no-such-lesson")),
            Path::new("no-such-lesson")
        );
        assert!(sample_lessons().contains(&"phantom-thorax".to_string()));
    }
}
