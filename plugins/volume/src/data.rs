//! A file's voxel data read or inflated straight into the final typed buffer: one pass over the
//! voxels' memory and no copy of the file's bytes beside them, so loading a volume needs little
//! more memory than its voxels.

use crate::error::LoadError;
use crate::scalar::ScalarType;
use crate::volume::Voxels;
use std::borrow::Cow;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Where a volume's data are.
pub(crate) enum Data<'a> {
    /// Bytes already in memory (a fuzzing input, an inflated header).
    Memory(&'a [u8]),
    /// An open file whose data begin at byte `start`.
    File { file: File, start: u64 },
}

/// Deflate cannot expand data more than 1032 times (a 258-byte match in under two bits), so a
/// stream shorter than this share of what it must give is truncated, and is refused before the
/// voxels are allocated.
const MAX_DEFLATE_RATIO: u64 = 1032;

/// Raw data are read in pieces of this size, in parallel (the page faults of a fresh buffer
/// cost as much as the copy out of the page cache).
const READ_PIECE: usize = 8 << 20;

/// The detached data file `name` a header at `header_path` names (beside it), opened.
pub(crate) fn data_file_beside(
    header_path: &Path,
    name: &str,
) -> Result<(PathBuf, Data<'static>), LoadError> {
    let path = header_path.parent().unwrap_or(Path::new(".")).join(name);
    match File::open(&path) {
        Ok(file) => Ok((path, Data::File { file, start: 0 })),
        Err(e) => Err(LoadError::caused(
            &path,
            format!(
                "cannot read the data file named by {}",
                header_path.display()
            ),
            e,
        )),
    }
}

impl<'a> Data<'a> {
    /// Bytes from the data's start to the end.
    pub fn available(&self) -> Result<u64, String> {
        match self {
            Self::Memory(bytes) => Ok(bytes.len() as u64),
            Self::File { file, start } => file
                .metadata()
                .map(|m| m.len().saturating_sub(*start))
                .map_err(|e| format!("cannot read: {e}")),
        }
    }

    /// The data in memory (compressed and text encodings are decoded from memory), at most
    /// `limit` bytes of them.
    pub fn into_memory(self, limit: u64) -> Result<Cow<'a, [u8]>, String> {
        match self {
            Self::Memory(bytes) => Ok(Cow::Borrowed(&bytes[..bytes.len().min(limit as usize)])),
            Self::File { mut file, start } => {
                let mut bytes = Vec::new();
                file.seek(SeekFrom::Start(start))
                    .and_then(|_| file.take(limit).read_to_end(&mut bytes))
                    .map_err(|e| format!("cannot read: {e}"))?;
                Ok(Cow::Owned(bytes))
            }
        }
    }

    /// `count` voxels of `scalar` stored raw after `skip` bytes, as the header's `field` says
    /// (-1: the data are the last bytes).
    pub fn raw_voxels(
        self,
        skip: i64,
        field: &str,
        scalar: ScalarType,
        count: usize,
        big_endian: bool,
    ) -> Result<Voxels, String> {
        let expected = (count * scalar.bytes()) as u64;
        let available = self.available()?;
        let offset = if skip == -1 {
            available.checked_sub(expected).ok_or_else(|| {
                format!("data has {available} bytes, the header declares {expected}")
            })?
        } else {
            let skip = u64::try_from(skip).map_err(|_| format!("{field} {skip} is negative"))?;
            if skip > available {
                return Err(format!("{field} {skip} is past the end of the data"));
            }
            skip
        };
        if available - offset < expected {
            return Err(format!(
                "data is truncated: {} bytes, the header declares {expected}",
                available - offset
            ));
        }
        let mut voxels = allocate(scalar, count)?;
        match self {
            Self::Memory(bytes) => voxels
                .as_bytes_mut()
                .copy_from_slice(&bytes[offset as usize..][..expected as usize]),
            Self::File { file, start } => {
                read_in_parallel(&file, start + offset, voxels.as_bytes_mut())
                    .map_err(|e| format!("cannot read: {e}"))?
            }
        }
        scalar.to_native(&mut voxels, big_endian);
        Ok(voxels)
    }
}

/// Fill `out` with the file's bytes from `offset`, pieces in parallel.
fn read_in_parallel(file: &File, offset: u64, out: &mut [u8]) -> std::io::Result<()> {
    use rayon::prelude::*;
    out.par_chunks_mut(READ_PIECE)
        .enumerate()
        .try_for_each(|(i, piece)| read_exact_at(file, piece, offset + (i * READ_PIECE) as u64))
}

#[cfg(unix)]
fn read_exact_at(file: &File, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, offset)
}

#[cfg(not(unix))]
fn read_exact_at(file: &File, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
    let mut file = file;
    file.seek(SeekFrom::Start(offset))?;
    file.read_exact(buf)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Compression {
    Gzip,
    Zlib,
}

impl Compression {
    fn name(self) -> &'static str {
        match self {
            Self::Gzip => "gzip",
            Self::Zlib => "zlib",
        }
    }
}

/// `count` voxels of `scalar` inflated from `stream`, after dropping its first `lead` bytes
/// (a NIfTI header, a NRRD byte skip, earlier frames). Data past what is needed are ignored.
pub(crate) fn inflate_voxels(
    stream: &[u8],
    compression: Compression,
    lead: u64,
    scalar: ScalarType,
    count: usize,
    big_endian: bool,
) -> Result<Voxels, String> {
    let expected = (count * scalar.bytes()) as u64;
    let needed = lead.saturating_add(expected);
    if needed > (stream.len() as u64).saturating_mul(MAX_DEFLATE_RATIO) {
        return Err(format!(
            "data is truncated: {} bytes of {} data cannot hold the {needed} the header declares",
            stream.len(),
            compression.name()
        ));
    }
    let element = scalar.bytes() as u64;
    // A short lead is inflated in place and moved away; a long one (later frames of a 4D
    // series) is streamed past instead of being held.
    let in_place = lead <= expected.max(1 << 20);
    let room = if in_place { lead.div_ceil(element) } else { 0 };
    let mut voxels = allocate(scalar, count + room as usize)?;
    let bytes = voxels.as_bytes_mut();
    let whole = in_place
        && one_shot_inflate(stream, compression, &mut bytes[..needed as usize]) == Some(needed);
    if whole {
        bytes.copy_within(lead as usize..needed as usize, 0);
    } else {
        // Several gzip members, more data than declared, or a corrupt stream: flate2 streams
        // it and says what is wrong.
        stream_inflate(stream, compression, lead, &mut bytes[..expected as usize])?;
    }
    voxels.truncate(count);
    scalar.to_native(&mut voxels, big_endian);
    Ok(voxels)
}

/// libdeflate's whole-stream inflate into `out`: the bytes written when the stream fits in it.
fn one_shot_inflate(stream: &[u8], compression: Compression, out: &mut [u8]) -> Option<u64> {
    let mut inflater = libdeflater::Decompressor::new();
    match compression {
        Compression::Gzip => inflater.gzip_decompress(stream, out),
        Compression::Zlib => inflater.zlib_decompress(stream, out),
    }
    .ok()
    .map(|n| n as u64)
}

fn stream_inflate(
    stream: &[u8],
    compression: Compression,
    lead: u64,
    out: &mut [u8],
) -> Result<(), String> {
    let mut reader: Box<dyn Read> = match compression {
        Compression::Gzip => Box::new(flate2::read::MultiGzDecoder::new(stream)),
        Compression::Zlib => Box::new(flate2::read::ZlibDecoder::new(stream)),
    };
    let name = compression.name();
    let skipped = std::io::copy(&mut reader.by_ref().take(lead), &mut std::io::sink())
        .map_err(|e| format!("{name} data is corrupt: {e}"))?;
    let mut filled = 0;
    if skipped == lead {
        while filled < out.len() {
            match reader.read(&mut out[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(format!("{name} data is corrupt: {e}")),
            }
        }
    }
    if skipped < lead || filled < out.len() {
        return Err(format!(
            "data is truncated: {name} data inflate to {} bytes, the header declares {}",
            skipped + filled as u64,
            lead + out.len() as u64
        ));
    }
    Ok(())
}

/// Zeroed voxels for `count` values, refused up front when the machine has not the memory.
fn allocate(scalar: ScalarType, count: usize) -> Result<Voxels, String> {
    check_memory((count * scalar.bytes()) as u64, available_memory())?;
    let mut voxels = scalar.zeroed(count);
    prefer_huge_pages(voxels.as_bytes_mut());
    Ok(voxels)
}

/// Ask Linux to back a large fresh buffer with 2 MiB pages before it is first written: filling
/// 250 MB through 4 KiB page faults takes longer than copying the data into it.
#[cfg(target_os = "linux")]
fn prefer_huge_pages(bytes: &mut [u8]) {
    const HUGE: usize = 2 << 20;
    let first = (bytes.as_mut_ptr() as usize).next_multiple_of(HUGE);
    let end = (bytes.as_mut_ptr() as usize + bytes.len()) / HUGE * HUGE;
    if end > first {
        // SAFETY: the range lies inside `bytes`, borrowed mutably here; MADV_HUGEPAGE changes how
        // the kernel backs the pages, never what they hold. A refusal only leaves small pages.
        unsafe {
            libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn prefer_huge_pages(_: &mut [u8]) {}

/// Refuse a volume needing more than the memory `available` (bytes; unknown: allowed).
fn check_memory(needed: u64, available: Option<u64>) -> Result<(), String> {
    match available {
        Some(available) if needed > available => Err(format!(
            "the volume needs {} of memory and {} is available",
            megabytes(needed),
            megabytes(available)
        )),
        _ => Ok(()),
    }
}

fn megabytes(bytes: u64) -> String {
    format!("{:.0} MB", bytes as f64 / 1e6)
}

/// Memory the system can give without swapping (Linux's MemAvailable); `None` elsewhere.
fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Up to `max` bytes from the start of `file` (headers are read before the data are placed).
pub(crate) fn read_head(file: &mut File, max: u64) -> std::io::Result<Vec<u8>> {
    let mut head = Vec::new();
    file.by_ref().take(max).read_to_end(&mut head)?;
    Ok(head)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn gzip(bytes: &[u8]) -> Vec<u8> {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(bytes).unwrap();
        e.finish().unwrap()
    }

    fn values(n: i16) -> Vec<u8> {
        (0..n).flat_map(|v| (v * 3 - 7).to_be_bytes()).collect()
    }

    #[test]
    fn inflates_after_a_lead_whole_or_in_members_and_reports_truncation() {
        let mut plain = vec![9u8; 5];
        plain.extend(values(1000));
        let expected = Voxels::I16((0..1000).map(|v| v * 3 - 7).collect());
        let one = gzip(&plain);
        let got = inflate_voxels(&one, Compression::Gzip, 5, ScalarType::I16, 1000, true);
        assert_eq!(got.unwrap(), expected);
        // Two gzip members (as bgzip and concatenated files have) go through the stream.
        let mut two = gzip(&plain[..901]);
        two.extend(gzip(&plain[901..]));
        let got = inflate_voxels(&two, Compression::Gzip, 5, ScalarType::I16, 1000, true);
        assert_eq!(got.unwrap(), expected);
        // A lead longer than the voxels and 1 MiB is streamed past, not held.
        let mut long = vec![0u8; 1_100_000];
        long.extend(values(1000));
        let got = inflate_voxels(
            &gzip(&long),
            Compression::Gzip,
            1_100_000,
            ScalarType::I16,
            1000,
            true,
        );
        assert_eq!(got.unwrap(), expected);
        let e = inflate_voxels(&one, Compression::Gzip, 5, ScalarType::I16, 1001, true);
        assert_eq!(
            e.unwrap_err(),
            "data is truncated: gzip data inflate to 2005 bytes, the header declares 2007"
        );
        let e = inflate_voxels(
            &one[..40],
            Compression::Gzip,
            0,
            ScalarType::U8,
            1 << 20,
            false,
        );
        assert_eq!(
            e.unwrap_err(),
            "data is truncated: 40 bytes of gzip data cannot hold the 1048576 the header declares"
        );
        let mut corrupt = one.clone();
        corrupt[12] ^= 0xff;
        let e = inflate_voxels(&corrupt, Compression::Gzip, 5, ScalarType::I16, 1000, true);
        assert!(e.unwrap_err().starts_with("gzip data is corrupt"));
    }

    #[test]
    fn decodes_both_endiannesses() {
        let decode = |bytes: &[u8], scalar, count, big_endian| {
            Data::Memory(bytes)
                .raw_voxels(0, "byte skip", scalar, count, big_endian)
                .unwrap()
        };
        let bytes = [0x01, 0x02, 0xff, 0xfe];
        assert_eq!(
            decode(&bytes, ScalarType::I16, 2, false),
            Voxels::I16(vec![0x0201, -257])
        );
        assert_eq!(
            decode(&bytes, ScalarType::I16, 2, true),
            Voxels::I16(vec![0x0102, -2])
        );
        assert_eq!(
            decode(&bytes, ScalarType::U16, 1, true),
            Voxels::U16(vec![0x0102])
        );
        let f = 1.5f32.to_be_bytes();
        assert_eq!(decode(&f, ScalarType::F32, 1, true), Voxels::F32(vec![1.5]));
        assert_eq!(
            decode(&(-7i64).to_le_bytes(), ScalarType::I64, 1, false),
            Voxels::F64(vec![-7.0])
        );
    }

    #[test]
    fn raw_data_are_read_from_a_file_at_their_offset_in_native_order() {
        let path = std::env::temp_dir().join("medxr-data-raw-test.bin");
        let mut bytes = b"header".to_vec();
        bytes.extend(values(3000));
        std::fs::write(&path, &bytes).unwrap();
        let file = File::open(&path).unwrap();
        let got = Data::File { file, start: 6 }
            .raw_voxels(0, "byte skip", ScalarType::I16, 3000, true)
            .unwrap();
        assert_eq!(got, Voxels::I16((0..3000).map(|v| v * 3 - 7).collect()));
        let file = File::open(&path).unwrap();
        let e =
            Data::File { file, start: 6 }.raw_voxels(2, "byte skip", ScalarType::I16, 3000, true);
        assert_eq!(
            e.unwrap_err(),
            "data is truncated: 5998 bytes, the header declares 6000"
        );
        // -1: the data are the last bytes.
        let got = Data::Memory(&bytes)
            .raw_voxels(-1, "byte skip", ScalarType::I16, 2, true)
            .unwrap();
        assert_eq!(got, Voxels::I16(vec![8987, 8990]));
    }

    #[test]
    fn a_volume_larger_than_memory_is_refused_with_its_size() {
        assert_eq!(
            check_memory(12_000_000_000, Some(8_000_000_000)).unwrap_err(),
            "the volume needs 12000 MB of memory and 8000 MB is available"
        );
        assert!(check_memory(12_000_000_000, None).is_ok());
        assert!(check_memory(1_000, Some(8_000_000_000)).is_ok());
    }
}
