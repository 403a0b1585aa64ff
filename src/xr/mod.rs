//! Whether an OpenXR session could start: the loader library and an active runtime, looked up as
//! the OpenXR loader itself does on Linux, so `medxr --xr` can say in one line why it stays on
//! the desktop (or that the runtime refused the session).

pub mod lesson;
pub mod panel;
pub mod session;

use std::path::{Path, PathBuf};

/// The name the openxr crate (so bevy_mod_openxr) opens; Debian's libopenxr-dev has it (the
/// runtime package libopenxr-loader1 only has the versioned libopenxr_loader.so.1).
const LOADER: &str = "libopenxr_loader.so";

fn loader_present() -> bool {
    let name = std::ffi::CString::new(LOADER).expect("no NUL in the name");
    // SAFETY: dlopen with a valid C string; the handle is closed at once and nothing from the
    // library is called.
    unsafe {
        let handle = libc::dlopen(name.as_ptr(), libc::RTLD_LAZY | libc::RTLD_LOCAL);
        if handle.is_null() {
            return false;
        }
        libc::dlclose(handle);
    }
    true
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

/// The active runtime's manifest, or the one line `medxr --xr` prints when there is none before
/// it continues on the desktop.
pub fn probe() -> Result<PathBuf, String> {
    if !loader_present() {
        return Err("no OpenXR runtime: the OpenXR loader (libopenxr_loader.so, Debian's libopenxr-dev) is not installed; continuing on the desktop".into());
    }
    active_runtime().ok_or_else(|| "no OpenXR runtime: the loader finds no active runtime (set XR_RUNTIME_JSON or start SteamVR, Monado or WiVRn); continuing on the desktop".into())
}

/// The line `medxr --xr` prints when the active runtime takes the session.
pub fn starting_message(runtime: &Path) -> String {
    format!(
        "OpenXR runtime {}: the session starts when the headset is ready; the window shows the spectator's view",
        runtime.display()
    )
}

/// The line `medxr --xr` prints when the active runtime fails to start (its own error is logged
/// just before).
pub fn failed_runtime_message(runtime: &Path) -> String {
    format!(
        "the OpenXR runtime {} could not start a session (see the error above); continuing on the desktop",
        runtime.display()
    )
}
