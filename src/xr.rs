//! Whether an OpenXR session could start: the loader library and an active runtime, looked up as
//! the OpenXR loader itself does on Linux, so `medxr --xr` can say in one line why it stays on
//! the desktop.

use std::path::PathBuf;

#[derive(Clone, Debug, PartialEq)]
pub enum XrAvailability {
    /// No `libopenxr_loader.so.1` could be loaded.
    NoLoader,
    /// A loader, but no active runtime manifest.
    NoRuntime,
    /// The active runtime's manifest.
    Runtime(PathBuf),
}

const LOADERS: [&str; 2] = ["libopenxr_loader.so.1", "libopenxr_loader.so"];

fn loader_present() -> bool {
    LOADERS.iter().any(|name| {
        let name = std::ffi::CString::new(*name).expect("no NUL in the name");
        // SAFETY: dlopen with a valid C string; the handle is closed at once and nothing from the
        // library is called.
        unsafe {
            let handle = libc::dlopen(name.as_ptr(), libc::RTLD_LAZY | libc::RTLD_LOCAL);
            if handle.is_null() {
                false
            } else {
                libc::dlclose(handle);
                true
            }
        }
    })
}

/// The active runtime manifest: `XR_RUNTIME_JSON`, else `active_runtime.json` under
/// `$XDG_CONFIG_HOME` (or `~/.config`), then `$XDG_CONFIG_DIRS` (or `/etc/xdg`), then `/etc`.
fn active_runtime() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("XR_RUNTIME_JSON") {
        return Some(PathBuf::from(path)).filter(|p| p.is_file());
    }
    let env_dir = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    let home = env_dir("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| env_dir("HOME").map(|h| PathBuf::from(h).join(".config")));
    let system = env_dir("XDG_CONFIG_DIRS")
        .map(|dirs| std::env::split_paths(&dirs).collect::<Vec<_>>())
        .unwrap_or_else(|| vec![PathBuf::from("/etc/xdg")]);
    home.into_iter()
        .chain(system)
        .chain([PathBuf::from("/etc")])
        .map(|dir| dir.join("openxr/1/active_runtime.json"))
        .find(|p| p.is_file())
}

pub fn probe() -> XrAvailability {
    if !loader_present() {
        return XrAvailability::NoLoader;
    }
    match active_runtime() {
        Some(path) => XrAvailability::Runtime(path),
        None => XrAvailability::NoRuntime,
    }
}

/// The one line `medxr --xr` prints before it continues on the desktop.
pub fn fallback_message(availability: &XrAvailability) -> String {
    match availability {
        XrAvailability::NoLoader => "no OpenXR runtime: the OpenXR loader (libopenxr_loader.so.1, Debian's libopenxr-loader1) is not installed; continuing on the desktop".into(),
        XrAvailability::NoRuntime => "no OpenXR runtime: the loader finds no active runtime (set XR_RUNTIME_JSON or start SteamVR, Monado or WiVRn); continuing on the desktop".into(),
        XrAvailability::Runtime(path) => format!(
            "an OpenXR runtime is active ({}), but this build cannot start XR sessions yet; continuing on the desktop",
            path.display()
        ),
    }
}
