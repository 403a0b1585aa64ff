//! Scalar voxel types as files declare them, and decoding raw bytes into [`Voxels`].

use crate::volume::Voxels;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScalarType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    /// 64-bit integers are held as f64: exact up to 2^53, far beyond any scanner's range.
    U64,
    I64,
    F32,
    F64,
}

/// Largest voxel payload medxr agrees to hold (8 GiB): declared sizes beyond it are refused before
/// anything is allocated.
pub const MAX_VOLUME_BYTES: u64 = 8 << 30;

impl ScalarType {
    pub fn bytes(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 => 2,
            Self::U32 | Self::I32 | Self::F32 => 4,
            Self::U64 | Self::I64 | Self::F64 => 8,
        }
    }

    /// Decode `count` values from the start of `bytes` (which must hold them).
    pub fn decode(self, bytes: &[u8], count: usize, big_endian: bool) -> Voxels {
        // Reads `$t` values and stores them as variant `$variant` (converting with `as`).
        macro_rules! read {
            ($t:ty, $variant:ident) => {{
                const N: usize = std::mem::size_of::<$t>();
                Voxels::$variant(
                    bytes[..count * N]
                        .chunks_exact(N)
                        .map(|c| {
                            let a: [u8; N] = c.try_into().expect("chunk size");
                            (if big_endian {
                                <$t>::from_be_bytes(a)
                            } else {
                                <$t>::from_le_bytes(a)
                            }) as _
                        })
                        .collect(),
                )
            }};
        }
        match self {
            Self::U8 => Voxels::U8(bytes[..count].to_vec()),
            Self::I8 => Voxels::I8(bytes[..count].iter().map(|&b| b as i8).collect()),
            Self::U16 => read!(u16, U16),
            Self::I16 => read!(i16, I16),
            Self::U32 => read!(u32, U32),
            Self::I32 => read!(i32, I32),
            Self::F32 => read!(f32, F32),
            Self::F64 => read!(f64, F64),
            Self::U64 => read!(u64, F64),
            Self::I64 => read!(i64, F64),
        }
    }

    /// Values parsed from text (NRRD ascii encoding), converted to this type.
    pub fn from_f64s(self, values: &[f64]) -> Voxels {
        match self {
            Self::U8 => Voxels::U8(values.iter().map(|&v| v as u8).collect()),
            Self::I8 => Voxels::I8(values.iter().map(|&v| v as i8).collect()),
            Self::U16 => Voxels::U16(values.iter().map(|&v| v as u16).collect()),
            Self::I16 => Voxels::I16(values.iter().map(|&v| v as i16).collect()),
            Self::U32 => Voxels::U32(values.iter().map(|&v| v as u32).collect()),
            Self::I32 => Voxels::I32(values.iter().map(|&v| v as i32).collect()),
            Self::F32 => Voxels::F32(values.iter().map(|&v| v as f32).collect()),
            Self::U64 | Self::I64 | Self::F64 => Voxels::F64(values.to_vec()),
        }
    }
}

/// Bytes needed for `count` voxels of `scalar`, or why that is not a real volume.
pub fn payload_bytes(size: &[usize], scalar: ScalarType) -> Result<u64, String> {
    let count = size
        .iter()
        .try_fold(1u64, |acc, &n| acc.checked_mul(n as u64));
    let bytes = count.and_then(|c| c.checked_mul(scalar.bytes() as u64));
    match bytes {
        Some(b) if b <= MAX_VOLUME_BYTES => Ok(b),
        _ => Err(format!(
            "declared size {} of {}-byte voxels exceeds the {} GiB limit",
            size.iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join("x"),
            scalar.bytes(),
            MAX_VOLUME_BYTES >> 30
        )),
    }
}

/// Skip `skip` bytes of `raw` as the header's `field` (NRRD's "byte skip", MetaImage's
/// HeaderSize) says; -1: the data are its last `expected` bytes.
pub(crate) fn skip_bytes<'a>(
    raw: &'a [u8],
    skip: i64,
    expected: u64,
    field: &str,
) -> Result<&'a [u8], String> {
    if skip == -1 {
        let start = (raw.len() as u64).checked_sub(expected).ok_or_else(|| {
            format!(
                "data has {} bytes, the header declares {expected}",
                raw.len()
            )
        })?;
        return Ok(&raw[start as usize..]);
    }
    let skip = usize::try_from(skip).map_err(|_| format!("{field} {skip} is negative"))?;
    raw.get(skip..)
        .ok_or_else(|| format!("{field} {skip} is past the end of the data"))
}

/// `count` voxels of `scalar` from `body`, refused when it is shorter than the `expected` bytes.
pub(crate) fn decode_exact(
    body: &[u8],
    scalar: ScalarType,
    count: usize,
    expected: u64,
    big_endian: bool,
) -> Result<Voxels, String> {
    if (body.len() as u64) < expected {
        return Err(format!(
            "data is truncated: {} bytes, the header declares {expected}",
            body.len()
        ));
    }
    Ok(scalar.decode(body, count, big_endian))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_both_endiannesses() {
        let bytes = [0x01, 0x02, 0xff, 0xfe];
        assert_eq!(
            ScalarType::I16.decode(&bytes, 2, false),
            Voxels::I16(vec![0x0201, -257])
        );
        assert_eq!(
            ScalarType::I16.decode(&bytes, 2, true),
            Voxels::I16(vec![0x0102, -2])
        );
        assert_eq!(
            ScalarType::U16.decode(&bytes, 1, true),
            Voxels::U16(vec![0x0102])
        );
        let f = 1.5f32.to_be_bytes();
        assert_eq!(ScalarType::F32.decode(&f, 1, true), Voxels::F32(vec![1.5]));
        assert_eq!(
            ScalarType::I64.decode(&(-7i64).to_le_bytes(), 1, false),
            Voxels::F64(vec![-7.0])
        );
    }

    #[test]
    fn absurd_sizes_are_refused_before_allocation() {
        assert_eq!(
            payload_bytes(&[512, 512, 100], ScalarType::I16),
            Ok(512 * 512 * 100 * 2)
        );
        let e = payload_bytes(&[100000, 100000, 100000], ScalarType::F32).unwrap_err();
        assert_eq!(
            e,
            "declared size 100000x100000x100000 of 4-byte voxels exceeds the 8 GiB limit"
        );
        assert!(payload_bytes(&[usize::MAX, 2, 2], ScalarType::U8).is_err());
    }
}
