//! The runtime at the front of medxr's AppImage: an ELF program followed by a SquashFS image of the
//! AppDir (AppImage type 2). It extracts the image once into a cache folder keyed by the image and
//! runs `AppRun` from there, so the AppImage starts on machines without FUSE (containers, desktops
//! without libfuse2) as well as with it. The AppImage options that tools rely on are kept:
//! `--appimage-extract` (into `./squashfs-root`), `--appimage-offset`, `--appimage-help`.

use backhand::{FilesystemReader, InnerNode};
use std::ffi::OsString;
use std::fs::{self, File};
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::process::CommandExt;
use std::path::{Component, Path, PathBuf};
use std::process::{Command, ExitCode};

const USAGE: &str = "AppImage options:
  --appimage-extract   extract the AppDir into ./squashfs-root and stop
  --appimage-offset    print the byte offset of the SquashFS image and stop
  --appimage-help      print this and stop
Any other arguments go to the application. The AppDir is extracted once into
$XDG_CACHE_HOME/medxr/appimage (or ~/.cache/medxr/appimage) and run from there.";

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(message) => {
            eprintln!("medxr AppImage: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<ExitCode, String> {
    let image = std::env::current_exe().map_err(|e| format!("cannot find its own file: {e}"))?;
    let mut args = std::env::args_os();
    let argv0 = args.next().unwrap_or_else(|| image.clone().into_os_string());
    let rest: Vec<OsString> = args.collect();
    let offset = payload_offset(&image)?;
    match rest.first().and_then(|a| a.to_str()) {
        Some("--appimage-offset") => {
            println!("{offset}");
            return Ok(ExitCode::SUCCESS);
        }
        Some("--appimage-help") => {
            println!("{USAGE}");
            return Ok(ExitCode::SUCCESS);
        }
        Some("--appimage-extract") => {
            extract(&image, offset, Path::new("squashfs-root"), true)?;
            return Ok(ExitCode::SUCCESS);
        }
        _ => {}
    }
    let app_dir = cached_app_dir(&image, offset)?;
    let owd = std::env::current_dir().unwrap_or_default();
    let error = Command::new(app_dir.join("AppRun"))
        .arg0(&argv0)
        .args(&rest)
        .env("APPIMAGE", &image)
        .env("APPDIR", &app_dir)
        .env("ARGV0", &argv0)
        .env("OWD", owd)
        .exec();
    Err(format!("cannot run {}: {error}", app_dir.join("AppRun").display()))
}

/// Where the SquashFS image starts: the end of the runtime's ELF file, i.e. the end of its section
/// header table, which the linker places last.
fn payload_offset(image: &Path) -> Result<u64, String> {
    let mut header = [0u8; 64];
    File::open(image)
        .and_then(|mut f| f.read_exact(&mut header))
        .map_err(|e| format!("{}: cannot read its ELF header: {e}", image.display()))?;
    elf_end(&header).ok_or_else(|| format!("{}: not a 64-bit little-endian ELF file", image.display()))
}

fn elf_end(header: &[u8; 64]) -> Option<u64> {
    if &header[..4] != b"\x7fELF" || header[4] != 2 || header[5] != 1 {
        return None;
    }
    let section_headers = u64::from_le_bytes(header[0x28..0x30].try_into().ok()?);
    let entry_size = u16::from_le_bytes([header[0x3a], header[0x3b]]) as u64;
    let entries = u16::from_le_bytes([header[0x3c], header[0x3d]]) as u64;
    section_headers.checked_add(entry_size * entries)
}

/// The AppDir extracted under the cache folder, extracting it first when this image has not been
/// run before; older images' folders are removed then.
fn cached_app_dir(image: &Path, offset: u64) -> Result<PathBuf, String> {
    let cache = cache_root();
    let key = image_key(image)?;
    let app_dir = cache.join(&key);
    if app_dir.join("AppRun").exists() {
        return Ok(app_dir);
    }
    fs::create_dir_all(&cache).map_err(|e| format!("{}: cannot create: {e}", cache.display()))?;
    let partial = cache.join(format!("{key}.partial-{}", std::process::id()));
    extract(image, offset, &partial, false)?;
    // Another start of the same image may have finished first; either copy is complete.
    if fs::rename(&partial, &app_dir).is_err() {
        let _ = remove_tree(&partial);
    }
    if let Ok(entries) = fs::read_dir(&cache) {
        for entry in entries.flatten() {
            let name = entry.file_name();
            if name != key.as_str() && !name.to_string_lossy().contains(".partial-") {
                let _ = remove_tree(&entry.path());
            }
        }
    }
    Ok(app_dir)
}

fn cache_root() -> PathBuf {
    let env_dir = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty()).map(PathBuf::from);
    env_dir("XDG_CACHE_HOME")
        .or_else(|| env_dir("HOME").map(|h| h.join(".cache")))
        .unwrap_or_else(std::env::temp_dir)
        .join("medxr/appimage")
}

/// A name for this image's contents: its size and its last 64 KiB (where mksquashfs writes the
/// inode, directory and fragment tables, which change with any file), hashed with FNV-1a.
fn image_key(image: &Path) -> Result<String, String> {
    let cannot = |e: io::Error| format!("{}: cannot read: {e}", image.display());
    let mut file = File::open(image).map_err(cannot)?;
    let size = file.metadata().map_err(cannot)?.len();
    let tail_len = size.min(64 * 1024);
    file.seek(SeekFrom::Start(size - tail_len)).map_err(cannot)?;
    let mut tail = Vec::with_capacity(tail_len as usize);
    file.read_to_end(&mut tail).map_err(cannot)?;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in size.to_le_bytes().iter().chain(&tail) {
        hash = (hash ^ *byte as u64).wrapping_mul(0x0100_0000_01b3);
    }
    Ok(format!("{hash:016x}"))
}

/// Writes every directory, file and symbolic link of the image under `target` with the image's
/// permissions (directories' last, so a read-only one is filled first).
fn extract(image: &Path, offset: u64, target: &Path, list: bool) -> Result<(), String> {
    let file = File::open(image).map_err(|e| format!("{}: cannot open: {e}", image.display()))?;
    let filesystem = FilesystemReader::from_reader_with_offset(BufReader::new(file), offset)
        .map_err(|e| format!("{}: no SquashFS image at byte {offset}: {e}", image.display()))?;
    let mut directories = Vec::new();
    for node in filesystem.files() {
        let relative = node.fullpath.strip_prefix("/").unwrap_or(&node.fullpath);
        if relative.components().any(|c| !matches!(c, Component::Normal(_))) {
            return Err(format!("{}: the image names an unsafe path {}", image.display(), node.fullpath.display()));
        }
        let path = target.join(relative);
        let mode = (node.header.permissions & 0o7777) as u32;
        let failed = |e: io::Error| format!("{}: cannot write: {e}", path.display());
        match &node.inner {
            InnerNode::Dir(_) => {
                fs::create_dir_all(&path).map_err(failed)?;
                directories.push((path.clone(), mode));
            }
            InnerNode::File(entry) => {
                let mut out = File::create(&path).map_err(failed)?;
                io::copy(&mut filesystem.file(entry).reader(), &mut out).map_err(failed)?;
                fs::set_permissions(&path, fs::Permissions::from_mode(mode)).map_err(failed)?;
            }
            InnerNode::Symlink(link) => {
                std::os::unix::fs::symlink(&link.link, &path).map_err(failed)?;
            }
            // An AppDir holds no devices, pipes or sockets.
            _ => continue,
        }
        if list && !relative.as_os_str().is_empty() {
            println!("{}", path.display());
        }
    }
    for (path, mode) in directories.iter().rev() {
        fs::set_permissions(path, fs::Permissions::from_mode(*mode))
            .map_err(|e| format!("{}: cannot set permissions: {e}", path.display()))?;
    }
    Ok(())
}

/// Removes a folder that extraction may have left read-only.
fn remove_tree(path: &Path) -> io::Result<()> {
    for directory in directories_under(path) {
        let _ = fs::set_permissions(&directory, fs::Permissions::from_mode(0o755));
    }
    fs::remove_dir_all(path)
}

/// `path` and every folder under it, not following symbolic links.
fn directories_under(path: &Path) -> Vec<PathBuf> {
    let mut found = vec![path.to_path_buf()];
    let mut next = 0;
    while next < found.len() {
        if let Ok(entries) = fs::read_dir(&found[next]) {
            let children = entries.flatten().filter(|e| e.file_type().is_ok_and(|t| t.is_dir()));
            found.extend(children.map(|e| e.path()).collect::<Vec<_>>());
        }
        next += 1;
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_payload_starts_where_the_section_header_table_ends() {
        let mut header = [0u8; 64];
        header[..6].copy_from_slice(b"\x7fELF\x02\x01");
        header[0x28..0x30].copy_from_slice(&1_000_000u64.to_le_bytes());
        header[0x3a..0x3c].copy_from_slice(&64u16.to_le_bytes());
        header[0x3c..0x3e].copy_from_slice(&30u16.to_le_bytes());
        assert_eq!(elf_end(&header), Some(1_000_000 + 64 * 30));
        header[4] = 1;
        assert_eq!(elf_end(&header), None, "32-bit ELF is refused");
    }

    #[test]
    fn its_own_executable_ends_where_its_section_headers_end() {
        let exe = std::env::current_exe().unwrap();
        assert_eq!(payload_offset(&exe).unwrap(), fs::metadata(&exe).unwrap().len());
    }
}
