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

    /// `count` zero voxels of the type this scalar is held as (64-bit integers as f64: the same
    /// size, so the file's bytes fit in place). Zeroed pages are mapped lazily, so filling them
    /// is the only pass over the memory.
    pub(crate) fn zeroed(self, count: usize) -> Voxels {
        match self {
            Self::U8 => Voxels::U8(vec![0; count]),
            Self::I8 => Voxels::I8(vec![0; count]),
            Self::U16 => Voxels::U16(vec![0; count]),
            Self::I16 => Voxels::I16(vec![0; count]),
            Self::U32 => Voxels::U32(vec![0; count]),
            Self::I32 => Voxels::I32(vec![0; count]),
            Self::F32 => Voxels::F32(vec![0.0; count]),
            Self::U64 | Self::I64 | Self::F64 => Voxels::F64(vec![0.0; count]),
        }
    }

    /// Turn voxels holding the file's bytes as they were into values, in place and in parallel:
    /// byte order swapped where the file's differs, 64-bit integers converted to f64.
    pub(crate) fn to_native(self, voxels: &mut Voxels, big_endian: bool) {
        use rayon::prelude::*;
        let swap = big_endian != cfg!(target_endian = "big");
        let order = |bits: u64| if swap { bits.swap_bytes() } else { bits };
        match (self, voxels) {
            (Self::U64, Voxels::F64(v)) => v
                .par_iter_mut()
                .for_each(|x| *x = order(x.to_bits()) as f64),
            (Self::I64, Voxels::F64(v)) => v
                .par_iter_mut()
                .for_each(|x| *x = order(x.to_bits()) as i64 as f64),
            _ if !swap => {}
            (_, Voxels::U8(_) | Voxels::I8(_)) => {}
            (_, Voxels::U16(v)) => v.par_iter_mut().for_each(|x| *x = x.swap_bytes()),
            (_, Voxels::I16(v)) => v.par_iter_mut().for_each(|x| *x = x.swap_bytes()),
            (_, Voxels::U32(v)) => v.par_iter_mut().for_each(|x| *x = x.swap_bytes()),
            (_, Voxels::I32(v)) => v.par_iter_mut().for_each(|x| *x = x.swap_bytes()),
            (_, Voxels::F32(v)) => v
                .par_iter_mut()
                .for_each(|x| *x = f32::from_bits(x.to_bits().swap_bytes())),
            (_, Voxels::F64(v)) => v
                .par_iter_mut()
                .for_each(|x| *x = f64::from_bits(x.to_bits().swap_bytes())),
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
pub(crate) fn payload_bytes(size: &[usize], scalar: ScalarType) -> Result<u64, String> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
