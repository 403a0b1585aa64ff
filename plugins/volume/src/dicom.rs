//! DICOM image series: found in a folder (recursively), a DICOMDIR or a single file, grouped by
//! SeriesInstanceUID (and by size and orientation within a series), sorted along the slice normal,
//! decoded in parallel in any transfer syntax dicom-rs decodes, and assembled with the geometry
//! SimpleITK (ITK's ImageSeriesReader over GDCM) reports.

use crate::colour::Colour;
use crate::error::{LoadError, Problem};
use crate::geometry::Geometry;
use crate::scalar::MAX_VOLUME_BYTES;
use crate::volume::{Modality, Rescale, Volume, Voxels};
use dicom_core::{PrimitiveValue, VR};
use dicom_dictionary_std::tags;
use dicom_object::OpenFileOptions;
use dicom_object::file::ReadPreamble;
use dicom_object::mem::InMemDicomObject;
use dicom_pixeldata::PixelDecoder;
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// One image plane of a series: a single-frame file, or one frame of a multi-frame file.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceRef {
    pub file: PathBuf,
    pub frame: u32,
    /// ImagePositionPatient (LPS mm) of the first pixel's centre.
    pub position: Option<DVec3>,
    pub rescale: Rescale,
    pub instance_number: i64,
    /// Transfer syntax UID of the file holding the plane.
    pub transfer_syntax: String,
}

/// A set of slices that stack into one volume.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// SeriesInstanceUID, with "#2", "#3"... for further sizes or orientations in the same series.
    pub id: String,
    pub description: String,
    pub modality: String,
    pub rows: usize,
    pub columns: usize,
    /// ImageOrientationPatient: row direction (increasing column), then column direction.
    pub orientation: Option<[f64; 6]>,
    /// (between columns, between rows) in mm, i.e. spacing along i then j.
    pub pixel_spacing: Option<[f64; 2]>,
    /// The element `pixel_spacing` came from, when not PixelSpacing itself.
    pub spacing_fallback: Option<&'static str>,
    pub slice_thickness: Option<f64>,
    /// SpacingBetweenSlices: a single slice's third spacing, as GDCM takes it.
    pub spacing_between_slices: Option<f64>,
    pub layout: SampleLayout,
    /// SamplesPerPixel: 1 (greyscale or palette indices) or 3 (colour).
    pub samples_per_pixel: usize,
    /// PlanarConfiguration of uncompressed colour data: 0 interleaved, 1 one plane per channel.
    pub planar_configuration: u16,
    /// The colour tables of a PALETTE COLOR image.
    pub palette: Option<std::sync::Arc<Palette>>,
    /// PhotometricInterpretation, e.g. MONOCHROME1 (low values display white) or MONOCHROME2.
    pub photometric: String,
    pub slices: Vec<SliceRef>,
    /// What a reader should hear about the headers (e.g. functional groups that do not match
    /// the frames).
    pub warnings: Vec<String>,
    /// Patient identifiers, kept out of every description unless asked for.
    pub patient: PatientIdentity,
    /// FrameOfReferenceUID: plans, structure sets and doses on this series share it.
    pub frame_of_reference: Option<String>,
    pub study: Study,
    /// SeriesDate, else StudyDate, as DICOM writes it (YYYYMMDD).
    pub date: String,
}

/// The study a series belongs to.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Study {
    /// StudyInstanceUID.
    pub id: String,
    pub description: String,
}

/// How stored pixel values are laid out: BitsAllocated, BitsStored, PixelRepresentation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleLayout {
    pub bits_allocated: u16,
    pub bits_stored: u16,
    pub signed: bool,
}

/// A PALETTE COLOR image's lookup tables (PS3.3 C.7.6.3.1.5): each stored value indexes them.
#[derive(Clone, Debug, PartialEq)]
pub struct Palette {
    /// The stored value that maps to the first entry; lower ones take it, higher ones the last.
    first_mapped: i64,
    /// Red, green and blue entries.
    tables: [Vec<u16>; 3],
    /// Bits per entry: 8 or 16.
    bits: u16,
}

impl Palette {
    /// Red, green, blue of a stored value, in the entries' own range.
    fn rgb(&self, stored: i64) -> [u16; 3] {
        std::array::from_fn(|c| {
            let table = &self.tables[c];
            let at = (stored - self.first_mapped).clamp(0, table.len() as i64 - 1);
            table[at as usize]
        })
    }
}

/// The 16-bit words of an OW (or US) element, whatever VR the parser gave it.
fn words(obj: &InMemDicomObject, tag: dicom_object::Tag) -> Option<Vec<u16>> {
    let value = obj.element_opt(tag).ok()??.value().primitive()?;
    Some(match value {
        PrimitiveValue::U16(v) => v.to_vec(),
        PrimitiveValue::I16(v) => v.iter().map(|&w| w as u16).collect(),
        other => other
            .to_bytes()
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect(),
    })
}

/// Expand a segmented palette table (PS3.3 C.7.9.2: discrete, linear and indirect segments)
/// into at most `entries` entries.
fn expand_segments(data: &[u16], entries: usize) -> Result<Vec<u16>, String> {
    fn run(
        data: &[u16],
        mut at: usize,
        segments: Option<usize>,
        out: &mut Vec<u16>,
        entries: usize,
        depth: usize,
    ) -> Result<(), String> {
        let word = |i: usize| {
            data.get(i)
                .copied()
                .ok_or("a segmented palette table ends inside a segment")
        };
        let mut done = 0;
        while at < data.len() && segments.is_none_or(|n| done < n) && out.len() < entries {
            let (opcode, length) = (word(at)?, word(at + 1)? as usize);
            match opcode {
                0 => {
                    let values = data
                        .get(at + 2..at + 2 + length)
                        .ok_or("a discrete palette segment runs past its table")?;
                    out.extend_from_slice(values);
                    at += 2 + length;
                }
                1 => {
                    let start = *out.last().ok_or("a linear palette segment comes first")? as f64;
                    let end = word(at + 2)? as f64;
                    out.extend((1..=length).map(|i| {
                        (start + (end - start) * i as f64 / length as f64).round() as u16
                    }));
                    at += 3;
                }
                2 if depth == 0 => {
                    let offset = word(at + 2)? as usize | (word(at + 3)? as usize) << 16;
                    run(data, offset, Some(length), out, entries, depth + 1)?;
                    at += 4;
                }
                2 => return Err("an indirect palette segment points at another".into()),
                other => return Err(format!("palette segment type {other} does not exist")),
            }
            done += 1;
        }
        Ok(())
    }
    let mut out = Vec::new();
    run(data, 0, None, &mut out, entries, 0)?;
    out.truncate(entries);
    Ok(out)
}

/// The palette of a PALETTE COLOR image, from its descriptors and (plain or segmented) tables.
fn read_palette(obj: &InMemDicomObject) -> Result<Palette, String> {
    let channels = [
        (
            tags::RED_PALETTE_COLOR_LOOKUP_TABLE_DESCRIPTOR,
            tags::RED_PALETTE_COLOR_LOOKUP_TABLE_DATA,
            tags::SEGMENTED_RED_PALETTE_COLOR_LOOKUP_TABLE_DATA,
            "red",
        ),
        (
            tags::GREEN_PALETTE_COLOR_LOOKUP_TABLE_DESCRIPTOR,
            tags::GREEN_PALETTE_COLOR_LOOKUP_TABLE_DATA,
            tags::SEGMENTED_GREEN_PALETTE_COLOR_LOOKUP_TABLE_DATA,
            "green",
        ),
        (
            tags::BLUE_PALETTE_COLOR_LOOKUP_TABLE_DESCRIPTOR,
            tags::BLUE_PALETTE_COLOR_LOOKUP_TABLE_DATA,
            tags::SEGMENTED_BLUE_PALETTE_COLOR_LOOKUP_TABLE_DATA,
            "blue",
        ),
    ];
    let mut first_mapped = 0;
    let mut bits = 16;
    let mut tables: [Vec<u16>; 3] = Default::default();
    for (table, (descriptor, plain, segmented, name)) in tables.iter_mut().zip(channels) {
        let d = value(obj, descriptor)
            .and_then(|v| v.to_multi_int::<i64>().ok())
            .filter(|d| d.len() == 3)
            .ok_or_else(|| format!("PALETTE COLOR without a {name} table descriptor"))?;
        // 0 entries means 2^16; the first mapped value is signed for signed pixels.
        let entries = if d[0] == 0 { 1 << 16 } else { d[0] as usize };
        (first_mapped, bits) = (d[1], d[2] as u16);
        if !matches!(bits, 8 | 16) {
            return Err(format!(
                "the {name} palette has {bits}-bit entries (8 or 16 exist)"
            ));
        }
        *table = match (words(obj, plain), words(obj, segmented)) {
            (Some(w), _) if bits == 8 && w.len() * 2 == entries => {
                // 8-bit entries two to a word.
                w.iter()
                    .flat_map(|w| w.to_le_bytes())
                    .map(u16::from)
                    .collect()
            }
            (Some(w), _) if bits == 8 => w.iter().map(|w| w & 0xff).collect(),
            (Some(w), _) => w,
            (None, Some(w)) => expand_segments(&w, entries)?,
            (None, None) => return Err(format!("PALETTE COLOR without a {name} table")),
        };
        if table.len() < entries || table.is_empty() {
            return Err(format!(
                "the {name} palette has {} of its {entries} entries",
                table.len()
            ));
        }
        table.truncate(entries);
    }
    Ok(Palette {
        first_mapped,
        tables,
        bits,
    })
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct PatientIdentity {
    pub name: String,
    pub id: String,
    pub birth_date: String,
}

/// An element's value. An explicit VR file's UN value (GDCM writes elements it has no VR for
/// so) is read as the dictionary's VR, as GDCM and pydicom read it: text for the string VRs,
/// little endian numbers for the binary ones.
fn value(
    obj: &InMemDicomObject,
    tag: dicom_object::Tag,
) -> Option<std::borrow::Cow<'_, PrimitiveValue>> {
    use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry, VirtualVr};
    let element = obj.element_opt(tag).ok()??;
    let value = element.value().primitive()?;
    if element.vr() != VR::UN {
        return Some(std::borrow::Cow::Borrowed(value));
    }
    let bytes = value.to_bytes();
    let vr = match dicom_dictionary_std::StandardDataDictionary
        .by_tag(tag)?
        .vr()
    {
        VirtualVr::Exact(vr) => vr,
        VirtualVr::Xs => VR::US,
        _ => return None,
    };
    macro_rules! numbers {
        ($variant:ident, $t:ty) => {
            PrimitiveValue::$variant(
                bytes
                    .chunks_exact(std::mem::size_of::<$t>())
                    .map(|c| <$t>::from_le_bytes(c.try_into().expect("chunk size")))
                    .collect(),
            )
        };
    }
    Some(std::borrow::Cow::Owned(match vr {
        VR::US => numbers!(U16, u16),
        VR::SS => numbers!(I16, i16),
        VR::UL => numbers!(U32, u32),
        VR::SL => numbers!(I32, i32),
        VR::FL => numbers!(F32, f32),
        VR::FD => numbers!(F64, f64),
        VR::SQ | VR::OB | VR::OW | VR::OF | VR::OD | VR::OL | VR::OV | VR::UN | VR::AT => {
            return None;
        }
        _ => PrimitiveValue::Strs(
            String::from_utf8_lossy(&bytes)
                .trim_end_matches(['\0', ' '])
                .split('\\')
                .map(|part| part.trim_matches(['\0', ' ']).to_string())
                .collect(),
        ),
    }))
}

pub(crate) fn text(obj: &InMemDicomObject, tag: dicom_object::Tag) -> Option<String> {
    let s = value(obj, tag)?.to_str().trim().to_string();
    (!s.is_empty()).then_some(s)
}

pub(crate) fn floats(obj: &InMemDicomObject, tag: dicom_object::Tag) -> Option<Vec<f64>> {
    value(obj, tag)?.to_multi_float64().ok()
}

pub(crate) fn float(obj: &InMemDicomObject, tag: dicom_object::Tag) -> Option<f64> {
    value(obj, tag)?.to_float64().ok()
}

pub(crate) fn int(obj: &InMemDicomObject, tag: dicom_object::Tag) -> Option<i64> {
    value(obj, tag)?.to_int::<i64>().ok()
}

/// The first item of a sequence.
pub(crate) fn first_item(
    obj: &InMemDicomObject,
    tag: dicom_object::Tag,
) -> Option<&InMemDicomObject> {
    obj.element_opt(tag).ok()??.items()?.first()
}

/// Look a functional-group attribute up per frame, then in the shared groups, then at the top level.
pub(crate) fn functional<'a, T>(
    frame_group: Option<&'a InMemDicomObject>,
    shared: Option<&'a InMemDicomObject>,
    top: &'a InMemDicomObject,
    sequence: dicom_object::Tag,
    read: impl Fn(&'a InMemDicomObject) -> Option<T>,
) -> Option<T> {
    frame_group
        .and_then(|g| first_item(g, sequence))
        .and_then(&read)
        .or_else(|| shared.and_then(|g| first_item(g, sequence)).and_then(&read))
        .or_else(|| read(top))
}

fn rescale_of(obj: &InMemDicomObject) -> Option<Rescale> {
    let slope = float(obj, tags::RESCALE_SLOPE);
    let intercept = float(obj, tags::RESCALE_INTERCEPT);
    (slope.is_some() || intercept.is_some()).then(|| Rescale {
        slope: slope.unwrap_or(1.0),
        intercept: intercept.unwrap_or(0.0),
    })
}

/// How much of a DICOM object to parse.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Extent {
    /// Everything before the pixel data.
    Header,
    /// Up to and including the pixel data.
    Pixels,
    /// The whole data set.
    All,
}

/// Bytes read first when only the header is wanted: most headers fit; longer ones (private
/// vendor blocks) are read again with four times as much, and finally whole.
const HEADER_PREFIX: u64 = 16 << 10;

pub(crate) fn open(
    path: &Path,
    extent: Extent,
) -> Result<dicom_object::DefaultDicomObject, Problem> {
    use std::io::Read;
    if extent == Extent::Header {
        let mut limit = HEADER_PREFIX;
        while limit <= 1 << 20 {
            let mut prefix = Vec::new();
            std::fs::File::open(path)
                .and_then(|f| f.take(limit).read_to_end(&mut prefix))
                .map_err(|e| Problem::caused("cannot read", e))?;
            if (prefix.len() as u64) < limit {
                return parse(&prefix, extent);
            }
            // A header cut by the prefix is read again with more bytes, never parsed cut.
            if declared_lengths_fit(&prefix, true).is_ok()
                && let Ok(obj) = parse_checked(&prefix, extent)
            {
                return Ok(obj);
            }
            limit *= 4;
        }
    }
    let bytes = std::fs::read(path).map_err(|e| Problem::caused("cannot read", e))?;
    parse(&bytes, extent)
}

/// Check, before any parser allocates for them, that the element lengths a DICOM file declares
/// (up to its pixel data, sequences and items included) fit in the bytes that are there. For a
/// `header_prefix` of a file, the pixel data's own length is not checked. Returns where the data
/// that matters ends: right after the pixel data element (junk may follow it), or the end.
fn declared_lengths_fit(bytes: &[u8], header_prefix: bool) -> Result<usize, String> {
    let (body, mut pos) = if bytes.len() >= 132 && &bytes[128..132] == b"DICM" {
        (bytes, 132)
    } else if bytes.starts_with(b"DICM") {
        (bytes, 4)
    } else {
        (bytes, 0)
    };
    let mut walker = LengthWalker {
        bytes: body,
        explicit: true,
        big_endian: false,
        header_prefix,
    };
    // The file meta group is explicit little endian and names the data set's encoding. The parser
    // reads its elements, whatever their group, until they fill the length (0002,0000) declares.
    let mut transfer_syntax = None;
    if pos > 0 {
        // Without the group length first the parser stops there, before reading anything else.
        if let Some(((0x0002, 0x0000), header, 4)) = walker.header(pos) {
            let at = pos + header;
            let group_length = body
                .get(at..at + 4)
                .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            let group_length = group_length.ok_or("the file meta group is cut short")? as u64;
            pos = at + 4;
            let mut read = 0u64;
            while read < group_length {
                let (tag, header, length) = walker
                    .header(pos)
                    .ok_or("the file meta group is cut short")?;
                if length == u32::MAX {
                    return Err(format!(
                        "file meta element ({:04X},{:04X}) has an undefined length",
                        tag.0, tag.1
                    ));
                }
                let remain = body.len().saturating_sub(pos + header);
                if length as usize > remain {
                    return Err(format!(
                        "file meta element ({:04X},{:04X}) declares {length} bytes but only {remain} remain: the file is truncated or corrupt",
                        tag.0, tag.1
                    ));
                }
                if tag == (0x0002, 0x0010) {
                    let value = &body[pos + header..pos + header + length as usize];
                    transfer_syntax = Some(
                        String::from_utf8_lossy(value)
                            .trim_end_matches(['\0', ' '])
                            .to_string(),
                    );
                }
                read += (header + length as usize) as u64;
                pos += header + length as usize;
            }
        }
    }
    match transfer_syntax.as_deref() {
        Some(DEFLATED_EXPLICIT_LE) => {
            // The data set is a raw deflate stream: walk what it inflates to (never more than a
            // plausible volume), where the parser will read its lengths.
            use std::io::Read;
            let mut inflated = Vec::new();
            flate2::read::DeflateDecoder::new(&body[pos.min(body.len())..])
                .take(MAX_VOLUME_BYTES.min(body.len() as u64 * MAX_COMPRESSION_RATIO))
                .read_to_end(&mut inflated)
                .map_err(|e| format!("the deflated data set is corrupt: {e}"))?;
            let inner = LengthWalker {
                bytes: &inflated,
                explicit: true,
                big_endian: false,
                header_prefix,
            };
            inner.walk(0, inflated.len(), 0)?;
            return Ok(body.len());
        }
        Some(IMPLICIT_LE) => walker.explicit = false,
        Some("1.2.840.10008.1.2.2") => walker.big_endian = true,
        // An explicit syntax over a data set written implicit (the parser reads it so too), or
        // a bare data set: implicit unless the first element carries a VR.
        Some(_) | None => walker.explicit = carries_vr(body, pos),
    }
    walker
        .walk(pos, body.len(), 0)
        .map(|(end, _)| end.min(body.len()))
}

/// Walks DICOM element headers by their lengths, without reading values.
#[derive(Clone, Copy)]
struct LengthWalker<'a> {
    bytes: &'a [u8],
    explicit: bool,
    big_endian: bool,
    header_prefix: bool,
}

/// Sequences nest at most this deep before the walker gives up checking (and lets the parser
/// report what it finds).
const MAX_NESTING: usize = 32;

impl LengthWalker<'_> {
    fn u16_at(&self, at: usize, big_endian: bool) -> u16 {
        let b = [self.bytes[at], self.bytes[at + 1]];
        if big_endian {
            u16::from_be_bytes(b)
        } else {
            u16::from_le_bytes(b)
        }
    }

    fn u32_at(&self, at: usize, big_endian: bool) -> u32 {
        let b = [
            self.bytes[at],
            self.bytes[at + 1],
            self.bytes[at + 2],
            self.bytes[at + 3],
        ];
        if big_endian {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        }
    }

    /// Tag, header size and value length of the element at `pos`; `None` if the header is cut.
    fn header(&self, pos: usize) -> Option<((u16, u16), usize, u32)> {
        let b = self.bytes;
        if pos + 8 > b.len() {
            return None;
        }
        // The file meta group is walked with the walker still explicit little endian; once the
        // data set's encoding is set, group 0002 elements there are read in it, as the parser does.
        let big = self.big_endian;
        let tag = self.tag_at(pos);
        if tag.0 == 0xfffe || !self.explicit {
            return Some((tag, 8, self.u32_at(pos + 4, big)));
        }
        let vr = &b[pos + 4..pos + 6];
        // Only these VRs have a 2-byte length; any other (an unknown VR is read as UN) has 4.
        let short = matches!(
            vr,
            b"AE"
                | b"AS"
                | b"AT"
                | b"CS"
                | b"DA"
                | b"DS"
                | b"DT"
                | b"FL"
                | b"FD"
                | b"IS"
                | b"LO"
                | b"LT"
                | b"PN"
                | b"SH"
                | b"SL"
                | b"SS"
                | b"ST"
                | b"TM"
                | b"UI"
                | b"UL"
                | b"US"
        );
        let long = !short;
        if long {
            if pos + 12 > b.len() {
                return None;
            }
            Some((tag, 12, self.u32_at(pos + 8, big)))
        } else {
            Some((tag, 8, self.u16_at(pos + 6, big) as u32))
        }
    }

    /// The (group, element) of the element at `at`, in the data set's byte order.
    fn tag_at(&self, at: usize) -> (u16, u16) {
        (
            self.u16_at(at, self.big_endian),
            self.u16_at(at + 2, self.big_endian),
        )
    }

    /// The size of one value of the binary number VR (US, SS, UL, SL, FL, FD, AT) the element
    /// at `pos` has: its explicit VR, or the dictionary's in an implicit VR data set.
    fn number_width(&self, pos: usize) -> Option<usize> {
        use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry, VirtualVr};
        let (group, element) = self.tag_at(pos);
        if group == 0xfffe {
            return None;
        }
        let tag = dicom_core::Tag(group, element);
        let vr = if self.explicit {
            VR::from_binary([self.bytes[pos + 4], self.bytes[pos + 5]])?
        } else {
            match dicom_dictionary_std::StandardDataDictionary
                .by_tag(tag)?
                .vr()
            {
                VirtualVr::Exact(vr) => vr,
                _ => return None,
            }
        };
        match vr {
            VR::US | VR::SS => Some(2),
            VR::UL | VR::SL | VR::FL | VR::AT => Some(4),
            VR::FD => Some(8),
            _ => None,
        }
    }

    /// Position after the element at `pos`, checking that its length fits before `end` (the end
    /// of the enclosing item or sequence) and walking into sequences and items, whose contents a
    /// parser reads too.
    fn skip(
        &self,
        pos: usize,
        header: usize,
        length: u32,
        end: usize,
        depth: usize,
    ) -> Result<usize, String> {
        let start = pos + header;
        if length == u32::MAX {
            return self.walk_undefined(start, end, depth + 1);
        }
        let (g, e) = self.tag_at(pos);
        // dicom-rs reads a binary number's full width whatever the length says, so a US of 3
        // bytes or a UL of 2 would put it out of step with these lengths: refuse them.
        if let Some(width) = self.number_width(pos)
            && !(length as usize).is_multiple_of(width)
        {
            return Err(format!(
                "element ({g:04X},{e:04X}) holds {length} bytes of {width}-byte numbers: the file is corrupt"
            ));
        }
        let remain = end.saturating_sub(start);
        if length as usize > remain {
            return Err(format!(
                "element ({g:04X},{e:04X}) declares {length} bytes but only {remain} remain: the file is truncated or corrupt"
            ));
        }
        let value_end = start + length as usize;
        // A sequence (explicit SQ, or any value that opens with an item tag, as implicit VR
        // sequences do) and an item are walked inside their own bounds.
        let explicit_sq = self.explicit && header == 12 && &self.bytes[pos + 4..pos + 6] == b"SQ";
        let item_tag =
            |at: usize| at + 4 <= self.bytes.len() && self.tag_at(at) == (0xfffe, 0xe000);
        let is_item = (g, e) == (0xfffe, 0xe000);
        if length > 0 && (explicit_sq || is_item || item_tag(start)) && depth < MAX_NESTING {
            // A sequence stored as UN holds implicit VR little endian items (PS3.5 6.2.2), as
            // GDCM writes private and retired sequences.
            let un = self.explicit && header == 12 && &self.bytes[pos + 4..pos + 6] == b"UN";
            if un && !self.big_endian {
                let implicit = LengthWalker {
                    explicit: false,
                    ..*self
                };
                implicit.walk(start, value_end, depth + 1)?;
            } else {
                self.walk(start, value_end, depth + 1)?;
            }
        }
        Ok(value_end)
    }

    /// Skip the fragment items of encapsulated pixel data up to their sequence delimiter, which
    /// must be there: without it the file was cut short, even when the fragments that remain
    /// happen to decode.
    fn fragments(&self, mut pos: usize, end: usize) -> Result<usize, String> {
        while let Some((tag, header, length)) = self.header(pos).filter(|_| pos < end) {
            if tag == (0xfffe, 0xe0dd) {
                return Ok(pos + header);
            }
            let remain = end.saturating_sub(pos + header);
            if length as usize > remain {
                return Err(format!(
                    "a pixel data fragment declares {length} bytes but only {remain} remain: the file is truncated or corrupt"
                ));
            }
            pos += header + length as usize;
        }
        Err("file is truncated: the compressed pixel data has no sequence delimiter".into())
    }

    /// Walk a sequence or item of undefined length from `pos`: its delimiter must come before
    /// `end` when `end` is the end of a defined-length value holding it (a parser reads on past
    /// that boundary to find the delimiter, and would read what follows as other elements).
    fn walk_undefined(&self, pos: usize, end: usize, depth: usize) -> Result<usize, String> {
        match self.walk(pos, end, depth)? {
            (_, false) if end < self.bytes.len() => Err(
                "a sequence or item of undefined length is not closed inside the value that holds it: the file is corrupt"
                    .into(),
            ),
            (next, _) => Ok(next),
        }
    }

    /// Walk elements from `pos` to `end` or to the delimiter closing this level; returns where
    /// the level ends and whether a delimiter closed it.
    fn walk(&self, mut pos: usize, end: usize, depth: usize) -> Result<(usize, bool), String> {
        if depth > MAX_NESTING {
            return Ok((end, true));
        }
        while pos < end {
            let Some((tag, header, length)) = self.header(pos) else {
                return Ok((end, false));
            };
            match tag {
                // Item and sequence delimiters close the current level. Their length is 0; the
                // parser reads any other as a value to come.
                (0xfffe, 0xe00d) | (0xfffe, 0xe0dd) if length != 0 => {
                    return Err(format!(
                        "a delimiter declares {length} bytes (delimiters have none): the file is corrupt"
                    ));
                }
                (0xfffe, 0xe00d) | (0xfffe, 0xe0dd) => return Ok((pos + header, true)),
                (0xfffe, 0xe000) if length == u32::MAX => {
                    pos = self.walk_undefined(pos + header, end, depth + 1)?
                }
                (0x7fe0, 0x0010) if depth == 0 && self.header_prefix => return Ok((pos, false)),
                // Encapsulated pixel data: fragments are items of raw bytes, not elements.
                (0x7fe0, 0x0010) if length == u32::MAX => {
                    let next = self.fragments(pos + header, end)?;
                    if depth == 0 {
                        return Ok((next, false));
                    }
                    pos = next;
                }
                _ => {
                    let next = self.skip(pos, header, length, end, depth)?;
                    if tag == (0x7fe0, 0x0010) && depth == 0 {
                        return Ok((next, false)); // what follows the pixel data does not matter
                    }
                    pos = next;
                }
            }
        }
        Ok((pos, false))
    }
}

/// Parse a DICOM file from memory: with preamble and "DICM", with "DICM" only, or a bare data set
/// in implicit or explicit little endian (as many RT exports are stored).
fn parse(bytes: &[u8], extent: Extent) -> Result<dicom_object::DefaultDicomObject, Problem> {
    // Parse only up to the end of the pixel data: junk after it can declare any length.
    let end = declared_lengths_fit(bytes, false)?;
    parse_checked(&bytes[..end], extent)
}

/// [`parse`] for bytes whose declared lengths were checked.
fn parse_checked(
    bytes: &[u8],
    extent: Extent,
) -> Result<dicom_object::DefaultDicomObject, Problem> {
    let options = || {
        let o = OpenFileOptions::new().read_preamble(ReadPreamble::Never);
        match extent {
            Extent::Header => o.read_until(tags::PIXEL_DATA),
            Extent::Pixels => o.read_to(tags::PIXEL_DATA),
            Extent::All => o,
        }
    };
    let with_magic = if bytes.len() >= 132 && &bytes[128..132] == b"DICM" {
        Some(&bytes[128..])
    } else if bytes.starts_with(b"DICM") {
        Some(bytes)
    } else {
        None
    };
    let Some(body) = with_magic else {
        return parse_bare_dataset(bytes);
    };
    if let Some((patched, meta)) = implicit_under_explicit(body) {
        return options()
            .from_reader(&patched[..])
            .map(|obj| obj.into_inner().with_exact_meta(meta))
            .map_err(|e| Problem::caused("cannot read the implicit VR data set", e));
    }
    options()
        .from_reader(body)
        .map_err(|e| Problem::caused("cannot read as DICOM", e))
}

/// Whether the element header at `pos` carries an explicit VR (two capital letters).
fn carries_vr(bytes: &[u8], pos: usize) -> bool {
    bytes
        .get(pos + 4..pos + 6)
        .is_some_and(|vr| vr.iter().all(u8::is_ascii_uppercase))
}

/// A file whose meta group names an explicit little-endian syntax over a data set written with
/// implicit VRs (pydicom's `SC_rgb_jpeg.dcm`; pydicom and GDCM read it so): its bytes with a meta
/// group that says implicit, for the parser, and its own meta group, to put back (its syntax still
/// says how the pixels are compressed). None for every other file.
fn implicit_under_explicit(body: &[u8]) -> Option<(Vec<u8>, dicom_object::meta::FileMetaTable)> {
    use dicom_transfer_syntax_registry::entries::IMPLICIT_VR_LITTLE_ENDIAN;
    // "DICM", then (0002,0000) UL of 4 bytes: the group's length, where the data set begins.
    let group_length = body
        .get(12..16)
        .filter(|_| body.get(4..10) == Some(&[2, 0, 0, 0, b'U', b'L']))
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)?;
    if carries_vr(body, 16 + group_length) {
        return None;
    }
    let mut rest = body;
    let meta = dicom_object::meta::FileMetaTable::from_reader(&mut rest).ok()?;
    if matches!(
        meta.transfer_syntax(),
        IMPLICIT_LE | "1.2.840.10008.1.2.2" | DEFLATED_EXPLICIT_LE
    ) {
        return None;
    }
    let mut implicit = meta.clone();
    implicit.set_transfer_syntax(&IMPLICIT_VR_LITTLE_ENDIAN);
    let mut patched = b"DICM".to_vec();
    implicit.write(&mut patched).ok()?;
    patched.extend_from_slice(rest);
    Some((patched, meta))
}

/// A data set with no file meta group: little endian, implicit VR unless the first element
/// carries an explicit VR.
fn parse_bare_dataset(bytes: &[u8]) -> Result<dicom_object::DefaultDicomObject, Problem> {
    use dicom_transfer_syntax_registry::entries::{
        EXPLICIT_VR_LITTLE_ENDIAN, IMPLICIT_VR_LITTLE_ENDIAN,
    };
    let group = bytes.get(..2).map(|b| u16::from_le_bytes([b[0], b[1]]));
    if !matches!(group, Some(0x0008)) {
        return Err("not a DICOM file: no \"DICM\" magic and no data set at its start".into());
    }
    let ts = if carries_vr(bytes, 0) {
        EXPLICIT_VR_LITTLE_ENDIAN.erased()
    } else {
        IMPLICIT_VR_LITTLE_ENDIAN.erased()
    };
    let cannot_read = "cannot read the data set (no file meta group)";
    let dataset = InMemDicomObject::read_dataset_with_ts(bytes, &ts)
        .map_err(|e| Problem::caused(cannot_read, e))?;
    dataset
        .with_meta(dicom_object::meta::FileMetaTableBuilder::new().transfer_syntax(ts.uid()))
        .map_err(|e| Problem::caused(cannot_read, e))
}

/// The header of one file as a (partial) series of its planes; `None` for non-image objects
/// (structure sets, plans, DICOMDIRs).
fn file_series(path: &Path, memory: Option<&[u8]>) -> Result<Option<Series>, Problem> {
    let obj = match memory {
        Some(bytes) => parse(bytes, Extent::Header)?,
        None => open(path, Extent::Header)?,
    };
    let file_bytes = match memory {
        Some(bytes) => bytes.len() as u64,
        None => std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
    };
    let (Some(rows), Some(columns)) = (int(&obj, tags::ROWS), int(&obj, tags::COLUMNS)) else {
        return Ok(None);
    };
    let modality = text(&obj, tags::MODALITY).unwrap_or_default();
    if rows <= 0 || columns <= 0 {
        return Err(format!("image of {rows} rows by {columns} columns").into());
    }
    let frames = int(&obj, tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1);
    let shared = first_item(&obj, tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE);
    let per_frame = obj
        .element_opt(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE)
        .ok()
        .flatten()
        .and_then(|e| e.items());
    // More groups than frames (some writers keep the groups of frames they dropped) or fewer:
    // each frame takes its own group where there is one, as SimpleITK reads such files.
    let mut warnings = Vec::new();
    if let Some(groups) = &per_frame
        && groups.len() != frames as usize
    {
        warnings.push(format!(
            "{} per-frame functional groups for {frames} frames: {}",
            groups.len(),
            if groups.len() > frames as usize {
                "the first describe the frames"
            } else {
                "frames without one take the shared groups"
            }
        ));
    }
    let group = |f: usize| per_frame.as_ref().and_then(|g| g.get(f));
    let orientation = functional(
        group(0),
        shared,
        &obj,
        tags::PLANE_ORIENTATION_SEQUENCE,
        |o| floats(o, tags::IMAGE_ORIENTATION_PATIENT),
    )
    .map(|v| {
        if v.len() == 6 {
            Ok(std::array::from_fn(|n| v[n]))
        } else {
            Err(format!("ImageOrientationPatient has {} values", v.len()))
        }
    })
    .transpose()?;
    // PixelSpacing; where it is absent or not positive, ImagerPixelSpacing (projection
    // radiographs), then NominalScannedPixelSpacing (scanned film), as GDCM and so SimpleITK do.
    let mut spacing_fallback = None;
    let mut pixel_spacing = None;
    for (tag, name) in [
        (tags::PIXEL_SPACING, "PixelSpacing"),
        (tags::IMAGER_PIXEL_SPACING, "ImagerPixelSpacing"),
        (
            tags::NOMINAL_SCANNED_PIXEL_SPACING,
            "NominalScannedPixelSpacing",
        ),
    ] {
        let Some(v) = functional(group(0), shared, &obj, tags::PIXEL_MEASURES_SEQUENCE, |o| {
            floats(o, tag)
        }) else {
            continue;
        };
        if v.len() != 2 {
            return Err(format!("{name} has {} values", v.len()).into());
        }
        if v.iter().all(|s| s.is_finite() && *s > 0.0) {
            pixel_spacing = Some([v[1], v[0]]);
            spacing_fallback = (name != "PixelSpacing").then_some(name);
            break;
        }
    }
    let slice_thickness = functional(group(0), shared, &obj, tags::PIXEL_MEASURES_SEQUENCE, |o| {
        float(o, tags::SLICE_THICKNESS)
    });
    let spacing_between_slices =
        functional(group(0), shared, &obj, tags::PIXEL_MEASURES_SEQUENCE, |o| {
            float(o, tags::SPACING_BETWEEN_SLICES)
        });
    let instance_number = int(&obj, tags::INSTANCE_NUMBER).unwrap_or(0);
    let transfer_syntax = obj
        .meta()
        .transfer_syntax()
        .trim_end_matches('\0')
        .to_string();
    let bits_allocated = int(&obj, tags::BITS_ALLOCATED).unwrap_or(16) as u16;
    if !matches!(bits_allocated, 1 | 8 | 16 | 32) {
        return Err(format!(
            "{bits_allocated} bits allocated per pixel is not supported (1, 8, 16 and 32 are)"
        )
        .into());
    }
    let samples_per_pixel = int(&obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    if !matches!(samples_per_pixel, 1 | 3) {
        return Err(format!(
            "{samples_per_pixel} samples per pixel (1 for grey, 3 for colour exist)"
        )
        .into());
    }
    let photometric = text(&obj, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_default();
    let palette = if photometric == "PALETTE COLOR" {
        Some(std::sync::Arc::new(read_palette(&obj)?))
    } else {
        None
    };
    let layout = SampleLayout {
        bits_allocated,
        bits_stored: (int(&obj, tags::BITS_STORED).unwrap_or(bits_allocated as i64) as u16)
            .clamp(1, bits_allocated),
        signed: int(&obj, tags::PIXEL_REPRESENTATION) == Some(1),
    };
    let declared = [
        columns as u64,
        frames as u64,
        bits_allocated as u64,
        stored_samples(samples_per_pixel as usize, &photometric, &transfer_syntax),
    ]
    .iter()
    .try_fold(rows as u64, |acc, &n| acc.checked_mul(n))
    .map_or(u64::MAX, |bits| bits.div_ceil(8));
    check_declared_size(file_bytes, declared, &transfer_syntax)?;
    // RT dose grids place their frames by offsets along the normal from the first position, and
    // scale stored values to Gy.
    let frame_offsets =
        floats(&obj, tags::GRID_FRAME_OFFSET_VECTOR).filter(|v| v.len() == frames as usize);
    let dose_scaling = float(&obj, tags::DOSE_GRID_SCALING).filter(|_| modality == "RTDOSE");
    let normal = orientation
        .map(|o: [f64; 6]| DVec3::new(o[0], o[1], o[2]).cross(DVec3::new(o[3], o[4], o[5])));
    let slices = (0..frames as usize)
        .map(|f| {
            let position = functional(group(f), None, &obj, tags::PLANE_POSITION_SEQUENCE, |o| {
                floats(o, tags::IMAGE_POSITION_PATIENT)
                    .filter(|v| v.len() == 3)
                    .map(|v| DVec3::new(v[0], v[1], v[2]))
            });
            let position = match (&frame_offsets, normal) {
                (Some(offsets), Some(n)) if per_frame.is_none() => {
                    position.map(|p| p + n * offsets[f])
                }
                // Only the first frame may take the top-level position of a multi-frame file.
                _ if f > 0 && per_frame.is_none() => None,
                _ => position,
            };
            let rescale = match dose_scaling {
                Some(scaling) => Rescale {
                    slope: scaling,
                    intercept: 0.0,
                },
                None => functional(
                    group(f),
                    shared,
                    &obj,
                    tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE,
                    rescale_of,
                )
                .unwrap_or(Rescale::IDENTITY),
            };
            SliceRef {
                file: path.to_path_buf(),
                frame: f as u32,
                position,
                rescale,
                instance_number,
                transfer_syntax: transfer_syntax.clone(),
            }
        })
        .collect();
    Ok(Some(Series {
        id: text(&obj, tags::SERIES_INSTANCE_UID)
            .unwrap_or_else(|| "(no SeriesInstanceUID)".into()),
        description: text(&obj, tags::SERIES_DESCRIPTION).unwrap_or_default(),
        modality,
        rows: rows as usize,
        columns: columns as usize,
        orientation,
        pixel_spacing,
        spacing_fallback,
        slice_thickness,
        spacing_between_slices,
        layout,
        samples_per_pixel: samples_per_pixel as usize,
        planar_configuration: int(&obj, tags::PLANAR_CONFIGURATION).unwrap_or(0) as u16,
        palette,
        photometric,
        slices,
        warnings,
        patient: PatientIdentity {
            name: text(&obj, tags::PATIENT_NAME).unwrap_or_default(),
            id: text(&obj, tags::PATIENT_ID).unwrap_or_default(),
            birth_date: text(&obj, tags::PATIENT_BIRTH_DATE).unwrap_or_default(),
        },
        frame_of_reference: text(&obj, tags::FRAME_OF_REFERENCE_UID),
        study: Study {
            id: text(&obj, tags::STUDY_INSTANCE_UID).unwrap_or_default(),
            description: text(&obj, tags::STUDY_DESCRIPTION).unwrap_or_default(),
        },
        date: text(&obj, tags::SERIES_DATE)
            .or_else(|| text(&obj, tags::STUDY_DATE))
            .unwrap_or_default(),
    }))
}

/// Files a DICOMDIR references, resolved against its folder.
fn dicomdir_files(path: &Path) -> Result<Vec<PathBuf>, Problem> {
    let obj = open(path, Extent::All)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let records = obj
        .element(tags::DIRECTORY_RECORD_SEQUENCE)
        .map_err(|_| "DICOMDIR has no directory record sequence".to_string())?;
    Ok(records
        .items()
        .unwrap_or(&[])
        .iter()
        .filter_map(|record| {
            let parts = record
                .element_opt(tags::REFERENCED_FILE_ID)
                .ok()??
                .to_multi_str()
                .ok()?
                .to_vec();
            Some(
                parts
                    .iter()
                    .fold(base.to_path_buf(), |p, part| p.join(part.trim())),
            )
        })
        .collect())
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)?.collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let path = entry.path();
        if entry.file_type()?.is_dir() {
            walk(&path, out)?;
        } else {
            out.push(path);
        }
    }
    Ok(())
}

/// A DICOMDIR under another name: a media storage directory object.
fn is_directory_object(path: &Path) -> bool {
    open(path, Extent::Header).is_ok_and(|obj| {
        obj.meta()
            .media_storage_sop_class_uid()
            .trim_end_matches('\0')
            == "1.2.840.10008.1.3.10"
    })
}

fn is_dicomdir(path: &Path) -> bool {
    path.file_name()
        .is_some_and(|n| n.eq_ignore_ascii_case("DICOMDIR"))
}

/// Every image series under `path` (a folder, a DICOMDIR or one file), in a stable order.
/// Files that are not DICOM are skipped inside folders; a single file must be readable.
pub fn scan(path: &Path) -> Result<Vec<Series>, LoadError> {
    let fail = |problem: Problem| LoadError::new(path, problem);
    let files = if path.is_dir() {
        let mut files = Vec::new();
        walk(path, &mut files).map_err(|e| LoadError::caused(path, "cannot list the folder", e))?;
        let dicomdir = files.iter().find(|f| is_dicomdir(f)).cloned();
        match dicomdir.filter(|d| d.parent() == Some(path)) {
            Some(d) => dicomdir_files(&d).map_err(|e| LoadError::new(&d, e))?,
            None => files.into_iter().filter(|f| !is_dicomdir(f)).collect(),
        }
    } else if is_dicomdir(path) {
        dicomdir_files(path).map_err(fail)?
    } else {
        // One file, which must be readable: an image, or a DICOMDIR under another name.
        return match file_series(path, None).map_err(fail)? {
            Some(series) => Ok(vec![series]),
            None if is_directory_object(path) => {
                scan_files(path, dicomdir_files(path).map_err(fail)?)
            }
            None => Err(fail("no DICOM images found".into())),
        };
    };
    scan_files(path, files)
}

/// Read the headers of `files` in parallel and group them into series. Files that are not DICOM
/// images (notes, structure sets, unreadable files) are not part of any series.
fn scan_files(path: &Path, files: Vec<PathBuf>) -> Result<Vec<Series>, LoadError> {
    let parts: Vec<Series> = files
        .par_iter()
        .filter_map(|f| file_series(f, None).ok().flatten())
        .collect();
    if parts.is_empty() {
        return Err(LoadError::new(path, "no DICOM images found"));
    }
    Ok(group(parts))
}

/// Merge per-file parts into series: same UID, size and orientation (within 1e-4).
fn group(parts: Vec<Series>) -> Vec<Series> {
    let mut series: Vec<Series> = Vec::new();
    for part in parts {
        let same_orientation = |a: &Option<[f64; 6]>, b: &Option<[f64; 6]>| match (a, b) {
            (Some(a), Some(b)) => a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4),
            (None, None) => true,
            _ => false,
        };
        let base = part.id.split('#').next().unwrap_or_default().to_string();
        match series.iter_mut().find(|s| {
            s.id.split('#').next() == Some(base.as_str())
                && s.rows == part.rows
                && s.columns == part.columns
                && s.layout == part.layout
                && s.samples_per_pixel == part.samples_per_pixel
                && same_orientation(&s.orientation, &part.orientation)
        }) {
            Some(s) => s.slices.extend(part.slices),
            None => {
                let n = series
                    .iter()
                    .filter(|s| s.id.split('#').next() == Some(base.as_str()))
                    .count();
                let id = if n == 0 {
                    base
                } else {
                    format!("{base}#{}", n + 1)
                };
                series.push(Series { id, ..part });
            }
        }
    }
    series
}

/// How much larger than its file a compressed image may decode to. Real lossless codecs reach
/// 10-50x on medical images; run-length coding of a blank image can reach ~100x.
const MAX_COMPRESSION_RATIO: u64 = 1024;

/// Refuse, before anything is allocated, a header that declares more pixel data than the file
/// can hold (uncompressed) or plausibly encode (compressed).
fn check_declared_size(
    file_bytes: u64,
    declared: u64,
    transfer_syntax: &str,
) -> Result<(), String> {
    let native = is_native(transfer_syntax);
    let limit = if native {
        file_bytes
    } else {
        file_bytes.saturating_mul(MAX_COMPRESSION_RATIO)
    };
    if declared > MAX_VOLUME_BYTES || declared > limit {
        return Err(format!(
            "the header declares {declared} bytes of pixel data but the file has {file_bytes} bytes{}",
            if native { "" } else { " of compressed data" }
        ));
    }
    Ok(())
}

/// Uncompressed pixel data (the little- and big-endian transfer syntaxes).
fn is_native(transfer_syntax: &str) -> bool {
    matches!(
        transfer_syntax,
        IMPLICIT_LE | EXPLICIT_LE | "1.2.840.10008.1.2.2"
    )
}

/// Samples a pixel keeps in the file: uncompressed YBR_FULL_422 stores two (two neighbours in a
/// row share one chroma pair), every other layout SamplesPerPixel.
fn stored_samples(samples: usize, photometric: &str, transfer_syntax: &str) -> u64 {
    if samples == 3 && photometric == "YBR_FULL_422" && is_native(transfer_syntax) {
        2
    } else {
        samples as u64
    }
}

thread_local! {
    static IN_CODEC: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// True while this thread runs a third-party image codec, whose panics on malformed data
/// [`guarded_decode`] turns into errors: a panic hook can stay quiet then.
pub fn inside_codec() -> bool {
    IN_CODEC.with(|c| c.get())
}

/// Run a codec, turning a panic inside it (dicom-rs' decoders index out of bounds on some
/// malformed streams) into an error naming the transfer syntax.
fn guarded_decode<T>(decode: impl FnOnce() -> T, transfer_syntax: &str) -> Result<T, String> {
    IN_CODEC.with(|c| c.set(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(decode));
    IN_CODEC.with(|c| c.set(false));
    result.map_err(|_| format!("the decoder for transfer syntax {transfer_syntax} failed: the compressed pixel data is malformed"))
}

/// A voxel type a DICOM stored value converts to exactly.
trait Sample: Copy + Default + Send + Sync {
    fn from_stored(v: i64) -> Self;
    fn stored(self) -> i64;
}

macro_rules! sample {
    ($($t:ty),*) => {$(impl Sample for $t {
        #[inline]
        fn from_stored(v: i64) -> Self { v as $t }
        #[inline]
        fn stored(self) -> i64 { self as i64 }
    })*};
}
sample!(u8, i8, u16, i16, u32, i32);

/// Unpack one plane of little-endian samples into `out`: keep only the stored bits (the rest may
/// hold overlays) and sign-extend them.
fn unpack<T: Sample>(bytes: &[u8], layout: SampleLayout, out: &mut [T]) -> Result<(), String> {
    let width = layout.bits_allocated as usize / 8;
    if bytes.len() < out.len() * width {
        return Err(format!(
            "a frame has {} bytes of pixel data, expected {}",
            bytes.len(),
            out.len() * width
        ));
    }
    let bits = layout.bits_stored as u32;
    let mask = (1u64 << bits) - 1;
    let sign = 1u64 << (bits - 1);
    let convert = |raw: u64| {
        let v = raw & mask;
        T::from_stored(if layout.signed && v & sign != 0 {
            v as i64 - (1i64 << bits)
        } else {
            v as i64
        })
    };
    match width {
        1 => out
            .iter_mut()
            .zip(bytes)
            .for_each(|(o, &b)| *o = convert(b as u64)),
        2 => out
            .iter_mut()
            .zip(bytes.chunks_exact(2))
            .for_each(|(o, c)| *o = convert(u16::from_le_bytes([c[0], c[1]]) as u64)),
        _ => out
            .iter_mut()
            .zip(bytes.chunks_exact(4))
            .for_each(|(o, c)| *o = convert(u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as u64)),
    }
    Ok(())
}

/// Frames of 1-bit pixels (binary DICOM Segmentations): bits in order from the least significant,
/// frames one after another without padding, as 0 and 1.
fn unpack_bits<T: Sample>(
    obj: &dicom_object::DefaultDicomObject,
    frames: &[u32],
    pixels_in_plane: usize,
    planes: &mut [&mut [T]],
) -> Result<(), Problem> {
    let data = native_pixel_bytes(obj).ok_or("no uncompressed pixel data for 1-bit pixels")?;
    for (&f, out) in frames.iter().zip(planes.iter_mut()) {
        let bits = frame_bits(&data, f as usize, pixels_in_plane)
            .ok_or_else(|| format!("frame {f} lies past the {} bytes of pixel data", data.len()))?;
        for (o, bit) in out.iter_mut().zip(bits) {
            *o = T::from_stored(bit as i64);
        }
    }
    Ok(())
}

/// The bytes of an uncompressed PixelData element (`None` for encapsulated data).
pub(crate) fn native_pixel_bytes(obj: &InMemDicomObject) -> Option<std::borrow::Cow<'_, [u8]>> {
    obj.element_opt(tags::PIXEL_DATA)
        .ok()
        .flatten()
        .filter(|e| e.value().primitive().is_some())
        .and_then(|e| e.value().to_bytes().ok())
}

/// The pixels of frame `frame` of 1-bit data (`plane` pixels a frame, the least significant bit
/// first, frames one after another without padding); `None` when the frame lies past `data`.
pub(crate) fn frame_bits(
    data: &[u8],
    frame: usize,
    plane: usize,
) -> Option<impl Iterator<Item = bool> + '_> {
    let first = frame * plane;
    ((first + plane).div_ceil(8) <= data.len())
        .then(|| (first..first + plane).map(move |bit| data[bit / 8] >> (bit % 8) & 1 == 1))
}

/// One frame of `series` from its stored bytes into `out` (the frame's samples, interleaved for
/// colour): uncompressed colour data are made RGB, interleaved, as the decoders of compressed
/// data already give them (planes interleaved, YCbCr converted, 4:2:2 chroma shared again).
fn unpack_frame<T: Sample>(
    data: &[u8],
    series: &Series,
    native: bool,
    out: &mut [T],
) -> Result<(), String> {
    if !native || series.samples_per_pixel == 1 {
        return unpack(data, series.layout, out);
    }
    let pixels = out.len() / 3;
    let ybr = match series.photometric.as_str() {
        "YBR_FULL_422" => {
            // Y0 Y1 Cb Cr for each pair of pixels in a row.
            if !series.columns.is_multiple_of(2) {
                return Err(format!(
                    "YBR_FULL_422 needs an even number of columns, not {}",
                    series.columns
                ));
            }
            let mut pairs = vec![T::default(); pixels * 2];
            unpack(data, series.layout, &mut pairs)?;
            for (pair, quad) in out.chunks_exact_mut(6).zip(pairs.chunks_exact(4)) {
                pair.copy_from_slice(&[quad[0], quad[2], quad[3], quad[1], quad[2], quad[3]]);
            }
            true
        }
        photometric => {
            unpack(data, series.layout, out)?;
            if series.planar_configuration == 1 {
                let planes = out.to_vec();
                for (p, rgb) in out.chunks_exact_mut(3).enumerate() {
                    for (c, sample) in rgb.iter_mut().enumerate() {
                        *sample = planes[c * pixels + p];
                    }
                }
            }
            photometric == "YBR_FULL"
        }
    };
    if ybr {
        ybr_full_to_rgb(out, ((1u64 << series.layout.bits_stored) - 1) as f64);
    }
    Ok(())
}

/// YBR_FULL samples to RGB in place (PS3.3's matrix, as GDCM and pydicom convert).
fn ybr_full_to_rgb<T: Sample>(samples: &mut [T], max: f64) {
    let mut values: Vec<f64> = samples.iter().map(|v| v.stored() as f64).collect();
    crate::colour::ybr_full_to_rgb(&mut values, max);
    for (o, v) in samples.iter_mut().zip(values) {
        *o = T::from_stored(v as i64);
    }
}

const IMPLICIT_LE: &str = "1.2.840.10008.1.2";
const RLE_LOSSLESS: &str = "1.2.840.10008.1.2.5";
const DEFLATED_EXPLICIT_LE: &str = "1.2.840.10008.1.2.1.99";

/// Word `i` of an RLE frame's 64-byte header (0: the segment count, 1-15: their offsets).
fn rle_header_word(frame: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([
        frame[4 * i],
        frame[4 * i + 1],
        frame[4 * i + 2],
        frame[4 * i + 3],
    ])
}

/// An RLE frame starts with its segment count (at most 15) and their offsets into the frame; a
/// corrupt count would make the decoder allocate for billions of segments.
fn check_rle_headers(obj: &dicom_object::DefaultDicomObject) -> Result<(), String> {
    let Some(fragments) = obj
        .element_opt(tags::PIXEL_DATA)
        .ok()
        .flatten()
        .and_then(|e| e.value().fragments())
    else {
        return Ok(());
    };
    for (n, fragment) in fragments.iter().enumerate() {
        let Some(header) = fragment.get(..64) else {
            return Err(format!(
                "RLE frame {n} is {} bytes, shorter than its 64-byte header",
                fragment.len()
            ));
        };
        let word = |i: usize| rle_header_word(header, i);
        let segments = word(0);
        if segments > 15 {
            return Err(format!(
                "RLE frame {n} declares {segments} segments (at most 15 exist)"
            ));
        }
        if let Some(bad) = (1..=segments as usize)
            .map(word)
            .find(|&offset| offset as usize > fragment.len())
        {
            return Err(format!(
                "RLE frame {n} has a segment at offset {bad}, past its {} bytes",
                fragment.len()
            ));
        }
    }
    Ok(())
}
/// One RLE Lossless frame (PS3.5 Annex G): for each sample of a pixel in turn, a segment per byte
/// of the sample, most significant first, each PackBits-coded; returned as little-endian samples,
/// a pixel's samples interleaved. The header was checked by [`check_rle_headers`].
fn decode_rle_frame(
    fragment: &[u8],
    pixels: usize,
    sample_bytes: usize,
    samples: usize,
) -> Result<Vec<u8>, String> {
    let word = |i: usize| rle_header_word(fragment, i) as usize;
    let segments = word(0);
    if segments != sample_bytes * samples {
        return Err(format!(
            "{segments} segments for {samples} samples of {sample_bytes} bytes"
        ));
    }
    let stride = sample_bytes * samples;
    let mut out = vec![0u8; pixels * stride];
    for segment in 0..segments {
        let (start, end) = (
            word(1 + segment),
            match segment + 1 < segments {
                true => word(2 + segment),
                false => fragment.len(),
            },
        );
        let data = fragment
            .get(start..end)
            .ok_or_else(|| format!("segment {segment} runs outside the frame"))?;
        let byte =
            (segment / sample_bytes) * sample_bytes + sample_bytes - 1 - segment % sample_bytes;
        let (mut written, mut at) = (0, 0);
        let mut put = |value: u8, written: &mut usize| {
            if *written < pixels {
                out[*written * stride + byte] = value;
                *written += 1;
            }
        };
        while written < pixels && at < data.len() {
            let header = data[at] as i8;
            at += 1;
            if header >= 0 {
                let run = data
                    .get(at..at + header as usize + 1)
                    .ok_or_else(|| format!("segment {segment} ends inside a literal run"))?;
                for &value in run {
                    put(value, &mut written);
                }
                at += run.len();
            } else if header != -128 {
                let value = *data
                    .get(at)
                    .ok_or_else(|| format!("segment {segment} ends inside a repeat"))?;
                at += 1;
                for _ in 0..1 - header as isize {
                    put(value, &mut written);
                }
            }
        }
        if written < pixels {
            return Err(format!(
                "segment {segment} holds {written} of the frame's {pixels} pixels"
            ));
        }
    }
    Ok(out)
}

const EXPLICIT_LE: &str = "1.2.840.10008.1.2.1";

/// The pixel bytes of an uncompressed little-endian file whose last element is its PixelData of
/// exactly `length` bytes (the common layout), found without parsing the data set; the element
/// header in front of them is checked.
fn trailing_pixel_bytes<'a>(
    bytes: &'a [u8],
    transfer_syntax: &str,
    length: usize,
) -> Option<&'a [u8]> {
    let padded = length + length % 2;
    let start = bytes.len().checked_sub(padded)?;
    let header = match transfer_syntax {
        EXPLICIT_LE => bytes.get(start.checked_sub(12)?..start)?,
        IMPLICIT_LE => bytes.get(start.checked_sub(8)?..start)?,
        _ => return None,
    };
    let declared = u32::from_le_bytes(header[header.len() - 4..].try_into().ok()?) as usize;
    let tag_ok = header[..4] == [0xe0, 0x7f, 0x10, 0x00];
    let vr_ok = header.len() == 8 || matches!(header[4..8], [b'O', b'B' | b'W', 0, 0]);
    (tag_ok && vr_ok && declared == padded).then(|| &bytes[start..start + length])
}

/// Decode frames `frames` of `file` into `planes` (one output plane per frame).
fn decode_file<T: Sample>(
    file: &Path,
    transfer_syntax: &str,
    frames: &[u32],
    series: &Series,
    planes: &mut [&mut [T]],
    memory: Option<&[u8]>,
) -> Result<(), Problem> {
    let read;
    let bytes = match memory {
        Some(bytes) => bytes,
        None => {
            read = std::fs::read(file).map_err(|e| format!("cannot read: {e}"))?;
            &read[..]
        }
    };
    let pixels_in_plane = series.rows * series.columns;
    if series.layout.bits_allocated == 1 {
        let obj = parse(bytes, Extent::Pixels)?;
        return unpack_bits(&obj, frames, pixels_in_plane, planes);
    }
    let samples = series.samples_per_pixel;
    let native = is_native(transfer_syntax);
    let sample_bytes = series.layout.bits_allocated as usize / 8;
    let frame_bytes = pixels_in_plane
        * stored_samples(samples, &series.photometric, transfer_syntax) as usize
        * sample_bytes;
    if let [frame] = frames {
        // The declared length must equal frames 0..=frame exactly, so this only fires when the
        // frame wanted is the file's last (usually its only) one.
        if let Some(pixels) =
            trailing_pixel_bytes(bytes, transfer_syntax, frame_bytes * (*frame as usize + 1))
        {
            return Ok(unpack_frame(
                &pixels[*frame as usize * frame_bytes..],
                series,
                native,
                planes[0],
            )?);
        }
    }
    let obj = parse(bytes, Extent::Pixels)?;
    if native && frame_bytes != pixels_in_plane * samples * sample_bytes {
        // Subsampled chroma, which dicom-rs' frame lengths do not allow for: the element's bytes.
        let data = native_pixel_bytes(&obj).ok_or("no pixel data")?;
        for (&f, out) in frames.iter().zip(planes.iter_mut()) {
            let frame = data
                .get(f as usize * frame_bytes..(f as usize + 1) * frame_bytes)
                .ok_or_else(|| format!("frame {f} lies past the pixel data"))?;
            unpack_frame(frame, series, native, out)?;
        }
        return Ok(());
    }
    if is_jpeg(transfer_syntax) && decode_jpeg_dct(&obj, frames, series, planes)? {
        return Ok(());
    }
    if transfer_syntax == RLE_LOSSLESS {
        check_rle_headers(&obj)?;
        // dicom-rs decodes 8- and 16-bit RLE; 32-bit (RT dose grids) is decoded here.
        if series.layout.bits_allocated == 32 {
            let fragments = obj
                .element_opt(tags::PIXEL_DATA)
                .ok()
                .flatten()
                .and_then(|e| e.value().fragments())
                .ok_or("RLE pixel data without fragments")?;
            for (&f, out) in frames.iter().zip(planes.iter_mut()) {
                let fragment = fragments
                    .get(f as usize)
                    .ok_or_else(|| format!("RLE frame {f} is missing"))?;
                let data = decode_rle_frame(fragment, pixels_in_plane, 4, samples)
                    .map_err(|e| format!("RLE frame {f}: {e}"))?;
                unpack(&data, series.layout, out)?;
            }
            return Ok(());
        }
    }
    let pixels = guarded_decode(|| obj.decode_pixel_data(), transfer_syntax)?
        .map_err(|e| Problem::caused("cannot decode pixel data", e))?;
    if pixels.rows() as usize != series.rows || pixels.columns() as usize != series.columns {
        return Err(format!(
            "image is {}x{} but its series is {}x{}",
            pixels.columns(),
            pixels.rows(),
            series.columns,
            series.rows
        )
        .into());
    }
    if pixels.samples_per_pixel() as usize != samples {
        return Err(format!(
            "{} samples per pixel decoded, the header said {samples}",
            pixels.samples_per_pixel()
        )
        .into());
    }
    if pixels.bits_allocated() != series.layout.bits_allocated {
        return Err(format!(
            "{} bits allocated, the header said {}",
            pixels.bits_allocated(),
            series.layout.bits_allocated
        )
        .into());
    }
    for (&f, out) in frames.iter().zip(planes.iter_mut()) {
        let data = pixels
            .frame_data(f)
            .map_err(|e| format!("frame {f}: {e}"))?;
        unpack_frame(data, series, native, out)?;
    }
    Ok(())
}

/// JPEG's transfer syntaxes (baseline, extended, lossless): 1.2.840.10008.1.2.4.50 to .70.
fn is_jpeg(transfer_syntax: &str) -> bool {
    transfer_syntax
        .strip_prefix("1.2.840.10008.1.2.4.")
        .and_then(|process| process.parse::<u32>().ok())
        .is_some_and(|process| (50..=70).contains(&process))
}

/// Decode the frames wanted through [`crate::jpeg_dct`] when the first is a sequential DCT JPEG
/// (8 or 12-bit), so lossy JPEG gives GDCM's samples exactly and 12-bit frames, which dicom-rs'
/// decoder refuses, are read at all. False (and nothing done) for other JPEG frames, and for
/// 8-bit ones that decoder does not take (dicom-rs decodes those).
fn decode_jpeg_dct<T: Sample>(
    obj: &dicom_object::DefaultDicomObject,
    frames: &[u32],
    series: &Series,
    planes: &mut [&mut [T]],
) -> Result<bool, Problem> {
    use crate::jpeg_dct::{JpegError, Unmarked, decode, sequential_precision};
    let in_file = int(obj, tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1) as u32;
    let Some(&first) = frames.first() else {
        return Ok(false);
    };
    let mut first_frame = Some(encapsulated_frame(obj, first, in_file)?);
    let precision = first_frame.as_deref().and_then(sequential_precision);
    let width = match (precision, series.layout.bits_allocated) {
        (Some(8), 8) => 1,
        (Some(12), 16) => 2,
        (Some(p), allocated) => {
            return Err(format!("{p}-bit JPEG frames in {allocated} bits allocated").into());
        }
        (None, _) => return Ok(false),
    };
    // Without a JFIF or Adobe marker, three components are what the header says they are.
    let unmarked = if series.photometric == "RGB" {
        Unmarked::Rgb
    } else {
        Unmarked::YCbCr
    };
    for (n, (&f, out)) in frames.iter().zip(planes.iter_mut()).enumerate() {
        let data = match first_frame.take() {
            Some(data) => data,
            None => encapsulated_frame(obj, f, in_file)?,
        };
        let mut decoded = match decode(&data, series.columns, series.rows, unmarked) {
            Ok(decoded) => decoded,
            Err(JpegError::Unsupported(_)) if n == 0 && width == 1 => return Ok(false),
            Err(e) => return Err(Problem::caused(format!("frame {f}"), e)),
        };
        if decoded.components != series.samples_per_pixel {
            return Err(format!(
                "frame {f} has {} components, the header says {} samples per pixel",
                decoded.components, series.samples_per_pixel
            )
            .into());
        }
        // GDCM converts YBR_FULL(_422) with PS3.3's matrix, as medxr does uncompressed YBR; a
        // header that says RGB over YCbCr data gets libjpeg's conversion.
        let ybr = decoded.ycbcr && series.photometric.starts_with("YBR");
        if !ybr {
            decoded.ycbcr_to_rgb();
        }
        let bytes: Vec<u8> = if width == 1 {
            decoded.samples.iter().map(|&s| s as u8).collect()
        } else {
            decoded
                .samples
                .iter()
                .flat_map(|s| s.to_le_bytes())
                .collect()
        };
        unpack(&bytes, series.layout, out)?;
        if ybr {
            ybr_full_to_rgb(out, decoded.max as f64);
        }
    }
    Ok(true)
}

/// The compressed bytes of `frame` in an encapsulated pixel data element: its fragment where each
/// frame has one, else the fragments from its basic offset table entry to the next (all of them
/// for a single frame).
fn encapsulated_frame(
    obj: &dicom_object::DefaultDicomObject,
    frame: u32,
    in_file: u32,
) -> Result<Vec<u8>, String> {
    let value = obj
        .element_opt(tags::PIXEL_DATA)
        .ok()
        .flatten()
        .map(|e| e.value())
        .ok_or("no pixel data")?;
    let fragments = value
        .fragments()
        .ok_or("pixel data that is not encapsulated")?;
    if fragments.len() == in_file as usize {
        return fragments
            .get(frame as usize)
            .map(|f| f.to_vec())
            .ok_or_else(|| format!("frame {frame} lies past the pixel data"));
    }
    let table = value.offset_table().unwrap_or(&[]);
    let (start, end) = if in_file == 1 {
        (0, u64::MAX)
    } else {
        let start = *table.get(frame as usize).ok_or_else(|| {
            format!("frame {frame} has no basic offset table entry, and frames share fragments")
        })? as u64;
        let end = table
            .get(frame as usize + 1)
            .map_or(u64::MAX, |&e| e as u64);
        (start, end)
    };
    // Offsets count from the first fragment's item header; each item has 8 bytes of header.
    let mut offset = 0u64;
    let mut data = Vec::new();
    for fragment in fragments {
        if offset >= end {
            break;
        }
        if offset >= start {
            data.extend_from_slice(fragment);
        }
        offset += fragment.len() as u64 + 8;
    }
    Ok(data)
}

/// Decode every plane of `slices` (in stacking order) into one buffer, files in parallel.
fn decode_series<T: Sample>(
    series: &Series,
    slices: &[SliceRef],
    progress: Option<&crate::load::Progress>,
    memory: Option<&[u8]>,
) -> Result<Vec<T>, LoadError> {
    let plane = series.rows * series.columns * series.samples_per_pixel;
    let mut out = vec![T::default(); plane * slices.len()];
    // Group the planes by file, so each file is read and decoded once.
    let mut by_file: Vec<(&SliceRef, Vec<(usize, u32)>)> = Vec::new();
    let mut index: std::collections::HashMap<&Path, usize> = std::collections::HashMap::new();
    for (k, s) in slices.iter().enumerate() {
        let at = *index.entry(&s.file).or_insert_with(|| {
            by_file.push((s, Vec::new()));
            by_file.len() - 1
        });
        by_file[at].1.push((k, s.frame));
    }
    let mut chunks: Vec<Option<&mut [T]>> = out.chunks_mut(plane).map(Some).collect();
    let jobs: Vec<(&SliceRef, Vec<u32>, Vec<&mut [T]>)> = by_file
        .into_iter()
        .map(|(first, frames)| {
            let numbers = frames.iter().map(|(_, f)| *f).collect();
            let planes = frames
                .iter()
                .map(|(k, _)| chunks[*k].take().expect("each plane once"))
                .collect();
            (first, numbers, planes)
        })
        .collect();
    if let Some(p) = progress {
        p.total
            .store(jobs.len(), std::sync::atomic::Ordering::Relaxed);
    }
    jobs.into_par_iter()
        .try_for_each(|(first, frames, mut planes)| {
            decode_file(
                &first.file,
                &first.transfer_syntax,
                &frames,
                series,
                &mut planes,
                memory,
            )
            .map_err(|e| LoadError::new(&first.file, e))?;
            if let Some(p) = progress {
                p.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
            Ok::<(), LoadError>(())
        })?;
    Ok(out)
}

/// Most consecutive slices a stack may miss and still be resampled.
const MAX_MISSING_RUN: usize = 3;

/// Resample planes at `distances` (mm along the normal, ascending, first 0) onto `count` planes
/// `step` apart, interpolating linearly between the two neighbours (rounded for integer types).
fn resample_stack(
    voxels: &Voxels,
    plane: usize,
    distances: &[f64],
    step: f64,
    count: usize,
) -> Voxels {
    let value_at = |k: usize, n: usize| -> f64 {
        let z = k as f64 * step;
        let upper = distances
            .partition_point(|&d| d < z - 1e-6)
            .min(distances.len() - 1);
        if upper == 0 || (distances[upper] - z).abs() < 1e-6 {
            return voxels.stored(upper * plane + n);
        }
        let lower = upper - 1;
        let t = (z - distances[lower]) / (distances[upper] - distances[lower]);
        let (a, b) = (
            voxels.stored(lower * plane + n),
            voxels.stored(upper * plane + n),
        );
        a + (b - a) * t
    };
    rebuilt_like(voxels, count * plane, |m| value_at(m / plane, m % plane))
}

/// `len` values (`value` of each index, in parallel) in `like`'s voxel type, rounded for
/// integer types.
fn rebuilt_like(like: &Voxels, len: usize, value: impl Fn(usize) -> f64 + Send + Sync) -> Voxels {
    let values = (0..len).into_par_iter();
    macro_rules! rebuild {
        ($variant:ident, $t:ty) => {
            Voxels::$variant(values.map(|m| value(m).round() as $t).collect())
        };
    }
    match like {
        Voxels::U8(_) => rebuild!(U8, u8),
        Voxels::I8(_) => rebuild!(I8, i8),
        Voxels::U16(_) => rebuild!(U16, u16),
        Voxels::I16(_) => rebuild!(I16, i16),
        Voxels::U32(_) => rebuild!(U32, u32),
        Voxels::I32(_) => rebuild!(I32, i32),
        Voxels::F32(_) => Voxels::F32(values.map(|m| value(m) as f32).collect()),
        Voxels::F64(_) => Voxels::F64(values.map(value).collect()),
    }
}

/// Outcome of stacking: the volume and what the user should know about it.
pub struct Stacked {
    pub volume: Volume,
    pub warnings: Vec<String>,
}

/// Decode and stack a series, counting decoded files in `progress`.
pub fn read_series(
    series: &Series,
    progress: Option<&crate::load::Progress>,
) -> Result<Stacked, LoadError> {
    stack(series, progress, None)
}

/// Read one DICOM file (single- or multi-frame) from memory; `name` names it in errors.
pub fn read_bytes(bytes: &[u8], name: &Path) -> Result<Stacked, LoadError> {
    let series = file_series(name, Some(bytes))
        .map_err(|e| LoadError::new(name, e))?
        .ok_or_else(|| LoadError::new(name, "not an image (no rows and columns)"))?;
    stack(&series, None, Some(bytes))
}

/// How a series stacks, found from its headers alone: the planes in order, the grid, the
/// resampling of missing slices, and what is worth a warning.
struct StackPlan {
    slices: Vec<SliceRef>,
    geometry: Geometry,
    /// A gantry-tilted stack's in-plane regularisation, applied before `resample`.
    tilt: Option<Tilt>,
    resample: Option<(Vec<f64>, f64, usize)>,
    warnings: Vec<String>,
}

/// How a sheared (gantry-tilted) stack becomes a regular grid: every slice already lies in a
/// plane of the output grid, only shifted within it, so each is resampled onto a wider plane
/// at its own in-plane offset (bilinear), as Slicer's acquisition geometry regularisation does.
struct Tilt {
    /// Each slice's first pixel in the output plane's voxel units (column, row), in stacking
    /// order; the output plane's first voxel is (0, 0).
    offsets: Vec<[f64; 2]>,
    /// The output plane's columns and rows.
    size: [usize; 2],
}

/// Shift each plane of `voxels` (`columns` x `rows` pixels of `channels` samples) onto the wider
/// output planes of `tilt` by bilinear interpolation; outside a slice the volume's lowest value
/// (air in CT) fills.
fn regularise_tilt(
    voxels: &Voxels,
    [columns, rows]: [usize; 2],
    channels: usize,
    tilt: &Tilt,
) -> Voxels {
    let fill = (0..voxels.len())
        .map(|n| voxels.stored(n))
        .fold(f64::INFINITY, f64::min);
    let [nx, ny] = tilt.size;
    let plane_in = columns * rows * channels;
    let value = |k: usize, n: usize| -> f64 {
        let (c, p) = (n % channels, n / channels);
        let (i, j) = ((p % nx) as f64, (p / nx) as f64);
        let [oi, oj] = tilt.offsets[k];
        let (x, y) = (i - oi, j - oj);
        let inside = |v: f64, count: usize| v >= -1e-6 && v <= (count - 1) as f64 + 1e-6;
        if !(inside(x, columns) && inside(y, rows)) {
            return fill;
        }
        let (x, y) = (
            x.clamp(0.0, (columns - 1) as f64),
            y.clamp(0.0, (rows - 1) as f64),
        );
        let (x0, y0) = (
            (x.floor() as usize).min(columns.saturating_sub(2)),
            (y.floor() as usize).min(rows.saturating_sub(2)),
        );
        let (tx, ty) = (x - x0 as f64, y - y0 as f64);
        let at = |a: usize, b: usize| {
            let (a, b) = (a.min(columns - 1), b.min(rows - 1));
            voxels.stored(k * plane_in + (a + columns * b) * channels + c)
        };
        let top = at(x0, y0) + (at(x0 + 1, y0) - at(x0, y0)) * tx;
        let bottom = at(x0, y0 + 1) + (at(x0 + 1, y0 + 1) - at(x0, y0 + 1)) * tx;
        top + (bottom - top) * ty
    };
    let plane_out = nx * ny * channels;
    // Every output sample in parallel: a tilted head CT is tens of millions of them.
    rebuilt_like(voxels, tilt.offsets.len() * plane_out, |m| {
        value(m / plane_out, m % plane_out)
    })
}

/// The grid `series` stacks into and the warnings its load will give, from its headers alone
/// (no pixel is decoded); the error says why it cannot be stacked. For listing series.
pub fn stack_geometry(series: &Series) -> Result<(Geometry, Vec<String>), LoadError> {
    plan(series).map(|p| (p.geometry, p.warnings))
}

/// The DICOM identity of the grid `series` stacks into, for objects that reference it (a
/// structure set): its frame of reference, study and series, and each slice's image when every
/// slice is one single-frame image (not when slices were filled in, regularised or are frames).
pub fn image_reference(series: &Series) -> Result<crate::dicom_out::ImageReference, LoadError> {
    let plan = plan(series)?;
    let one_image_a_slice = plan.resample.is_none()
        && plan.tilt.is_none()
        && plan.slices.iter().all(|s| s.frame == 0)
        && {
            let mut files: Vec<&Path> = plan.slices.iter().map(|s| s.file.as_path()).collect();
            files.sort();
            files.windows(2).all(|w| w[0] != w[1])
        };
    let slices = if one_image_a_slice {
        plan.slices
            .par_iter()
            .map(|s| {
                let obj = open(&s.file, Extent::Header).map_err(|e| LoadError::new(&s.file, e))?;
                let uid = |tag, name: &str| {
                    text(&obj, tag).ok_or_else(|| LoadError::new(&s.file, format!("no {name}")))
                };
                Ok((
                    uid(tags::SOP_CLASS_UID, "SOPClassUID")?,
                    uid(tags::SOP_INSTANCE_UID, "SOPInstanceUID")?,
                ))
            })
            .collect::<Result<_, LoadError>>()?
    } else {
        Vec::new()
    };
    Ok(crate::dicom_out::ImageReference {
        frame_of_reference: series.frame_of_reference.clone().unwrap_or_default(),
        study: series.study.id.clone(),
        series: series.id.split('#').next().unwrap_or_default().to_string(),
        slices,
        patient: None,
    })
}

/// The file a series' errors name: its first plane's.
fn first_file(series: &Series) -> PathBuf {
    series
        .slices
        .first()
        .map(|s| s.file.clone())
        .unwrap_or_default()
}

fn plan(series: &Series) -> Result<StackPlan, LoadError> {
    let first_file = first_file(series);
    let fail = |problem: String| LoadError::new(&first_file, problem);
    let (rows, columns) = (series.rows, series.columns);
    let slice_count = series.slices.len();
    // Colour keeps its samples and their luminance.
    let per_voxel = if is_colour(series) { 4 } else { 1 };
    let bytes = (rows as u64) * (columns as u64) * (slice_count as u64) * 8 * per_voxel;
    if bytes > MAX_VOLUME_BYTES {
        return Err(fail(format!(
            "{columns}x{rows}x{slice_count} voxels exceed the {} GiB limit",
            MAX_VOLUME_BYTES >> 30
        )));
    }
    let iop = series.orientation.unwrap_or([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    // Cosines are decimal strings of limited precision: normalise them, as ITK/GDCM do.
    let (row_dir, col_dir) = (
        DVec3::new(iop[0], iop[1], iop[2]),
        DVec3::new(iop[3], iop[4], iop[5]),
    );
    let normal = row_dir.cross(col_dir);
    if !(normal.length() > 0.5) {
        return Err(fail(format!(
            "ImageOrientationPatient {iop:?} does not span a plane"
        )));
    }
    let (row_dir, col_dir, normal) = (row_dir.normalize(), col_dir.normalize(), normal.normalize());
    let mut warnings = series.warnings.clone();
    match (series.pixel_spacing, series.spacing_fallback) {
        (None, _) => warnings.push(
            "no PixelSpacing, ImagerPixelSpacing or NominalScannedPixelSpacing: 1 mm pixels assumed, as SimpleITK does"
                .to_string(),
        ),
        (Some(_), Some(element)) => warnings.push(format!(
            "no PixelSpacing: {element} used for the pixel spacing, as SimpleITK does"
        )),
        (Some(_), None) => {}
    }

    // Order along the normal when every plane has a position; otherwise by instance and frame.
    let mut slices = series.slices.clone();
    let positioned = slices.iter().all(|s| s.position.is_some());
    if positioned {
        slices.sort_by(|a, b| {
            let (pa, pb) = (
                a.position.expect("positioned").dot(normal),
                b.position.expect("positioned").dot(normal),
            );
            pa.total_cmp(&pb)
        });
    } else {
        slices.sort_by_key(|s| (s.instance_number, s.frame));
    }
    let positions: Vec<DVec3> = slices
        .iter()
        .map(|s| s.position.unwrap_or(DVec3::ZERO))
        .collect();

    // Slice spacing from the positions (SliceThickness and SpacingBetweenSlices can lie).
    let mut resample: Option<(Vec<f64>, f64, usize)> = None;
    let mut tilt: Option<(Tilt, DVec3)> = None;
    let spacing_z = if positioned && slice_count > 1 {
        for pair in slices.windows(2) {
            let d = pair[1].position.expect("positioned") - pair[0].position.expect("positioned");
            if d.length() < 1e-3 {
                return Err(fail(format!(
                    "two slices share the position {:?}: {} and {} (frames {} and {})",
                    pair[0].position.expect("positioned").to_array(),
                    pair[0].file.display(),
                    pair[1].file.display(),
                    pair[0].frame,
                    pair[1].frame
                )));
            }
        }
        // A gantry-tilted stack drifts sideways along the stack; from half a pixel of drift on
        // it is regularised (small per-slice jitter in the positions is tolerated, as SimpleITK
        // does).
        let along_stack = positions[slice_count - 1] - positions[0];
        let drift = along_stack.cross(normal).length();
        let [sx, sy] = series.pixel_spacing.unwrap_or([1.0, 1.0]);
        if drift > 0.5 * sx.min(sy) {
            // Each slice's in-plane offset from the first, in pixels along rows and columns.
            let shifts: Vec<[f64; 2]> = positions
                .iter()
                .map(|p| {
                    let d = *p - positions[0];
                    [d.dot(row_dir) / sx, d.dot(col_dir) / sy]
                })
                .collect();
            let low = [0, 1].map(|a| shifts.iter().map(|s| s[a]).fold(0.0, f64::min));
            let high = [0, 1].map(|a| shifts.iter().map(|s| s[a]).fold(0.0, f64::max));
            let size = [
                columns + (high[0] - low[0]).ceil() as usize,
                rows + (high[1] - low[1]).ceil() as usize,
            ];
            let offsets = shifts
                .iter()
                .map(|s| [s[0] - low[0], s[1] - low[1]])
                .collect();
            let degrees = drift.atan2(along_stack.dot(normal)).to_degrees();
            warnings.push(format!(
                "gantry tilt of {degrees:.2} degrees ({drift:.2} mm drift across the stack): resampled onto a \
                 regular {}x{} grid perpendicular to the slices",
                size[0], size[1]
            ));
            let first = positions[0] + row_dir * (low[0] * sx) + col_dir * (low[1] * sy);
            tilt = Some((Tilt { offsets, size }, first));
        }
        let gaps: Vec<f64> = positions
            .windows(2)
            .map(|p| (p[1] - p[0]).dot(normal))
            .collect();
        let total = (positions[slice_count - 1] - positions[0]).dot(normal);
        let mean = total / (slice_count - 1) as f64;
        let worst = gaps.iter().map(|g| (g - mean).abs()).fold(0.0, f64::max);
        if worst > 0.1 * mean {
            // Missing slices: every gap a whole number of the typical spacing. Anything else is
            // an irregular stack that no single spacing describes.
            let mut sorted = gaps.clone();
            sorted.sort_by(f64::total_cmp);
            let step = sorted[sorted.len() / 2];
            // A gap of up to MAX_MISSING_RUN absent slices is filled; wider holes (a scout filed
            // with the series, two stacks in one) are not a stack to interpolate across.
            let whole = |g: f64| {
                let m = (g / step).round();
                m >= 1.0 && m <= (MAX_MISSING_RUN + 1) as f64 && (g - m * step).abs() <= 0.1 * step
            };
            let missing_total: f64 = gaps.iter().map(|g| (g / step).round() - 1.0).sum();
            if !gaps.iter().all(|&g| whole(g)) || missing_total > slice_count as f64 / 2.0 {
                let (at, gap) = gaps
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .expect("gaps");
                return Err(fail(format!(
                    "slice spacing is not uniform: a gap of {gap:.3} mm after slice {at} where the typical spacing is \
                     {step:.3} mm (too irregular to be a few missing slices)"
                )));
            }
            let count = (total / step).round() as usize + 1;
            let missing: Vec<String> = gaps
                .iter()
                .enumerate()
                .filter(|(_, g)| (**g / step).round() > 1.0)
                .map(|(at, g)| format!("{} after slice {at}", (g / step).round() as usize - 1))
                .collect();
            warnings.push(format!(
                "slices missing ({}): resampled to {count} slices {step:.4} mm apart by linear interpolation between neighbours",
                missing.join(", ")
            ));
            let distances: Vec<f64> = positions
                .iter()
                .map(|p| (*p - positions[0]).dot(normal))
                .collect();
            resample = Some((distances, step, count));
            step
        } else {
            if worst > 1e-3 {
                warnings.push(format!(
                    "slice spacing varies by up to {worst:.3} mm around {mean:.4} mm; stacked at uniform spacing as SimpleITK does"
                ));
            }
            mean
        }
    } else {
        // As GDCM (SimpleITK) reads them: one slice is SpacingBetweenSlices deep, several
        // without positions (a multi-frame file with no plane positions) SliceThickness apart;
        // else 1 mm.
        let given = if slice_count == 1 {
            series.spacing_between_slices
        } else {
            series.slice_thickness
        };
        given.filter(|t| *t > 0.0).unwrap_or(1.0)
    };
    let [sx, sy] = series.pixel_spacing.unwrap_or([1.0, 1.0]);
    let output_slices = resample
        .as_ref()
        .map_or(slice_count, |(_, _, count)| *count);
    let (tilt, [nx, ny], origin) = match tilt {
        Some((tilt, first)) => {
            let size = tilt.size;
            (Some(tilt), size, first)
        }
        None => (None, [columns, rows], positions[0]),
    };
    let geometry = Geometry::new(
        [nx, ny, output_slices],
        DVec3::new(sx, sy, spacing_z),
        origin,
        DMat3::from_cols(row_dir, col_dir, normal),
    )
    .map_err(|e| fail(e.to_string()))?;
    Ok(StackPlan {
        slices,
        geometry,
        tilt,
        resample,
        warnings,
    })
}

/// Colour images: three samples a pixel, or palette indices into colour tables.
fn is_colour(series: &Series) -> bool {
    series.samples_per_pixel == 3 || series.palette.is_some()
}

/// The colour of palette indices `voxels`: 8-bit pixels take the entries' high byte and 16-bit
/// pixels the entries, as GDCM (and so SimpleITK) gives them.
fn apply_palette(voxels: &Voxels, palette: &Palette) -> Colour {
    let rgb = (0..voxels.len()).flat_map(|n| palette.rgb(voxels.stored(n) as i64));
    let (samples, full_scale) = if palette.bits == 8 || voxels.voxel_bytes() == 1 {
        let shift = if palette.bits == 8 { 0 } else { 8 };
        (Voxels::U8(rgb.map(|e| (e >> shift) as u8).collect()), 255.0)
    } else {
        (Voxels::U16(rgb.collect()), 65535.0)
    };
    Colour::new(3, samples, full_scale).expect("three channels")
}

/// Stack `series`, whose planes are read from their files or, with `memory`, all from those bytes.
fn stack(
    series: &Series,
    progress: Option<&crate::load::Progress>,
    memory: Option<&[u8]>,
) -> Result<Stacked, LoadError> {
    let StackPlan {
        slices,
        geometry,
        tilt,
        resample,
        mut warnings,
    } = plan(series)?;
    let first_file = first_file(series);
    let fail = |problem: String| LoadError::new(&first_file, problem);
    let (rows, columns) = (series.rows, series.columns);
    let slice_count = series.slices.len();

    // One rescale for the volume when the slices agree; physical values otherwise.
    let rescale = slices[0].rescale;
    let uniform_rescale = slices.iter().all(|s| s.rescale == rescale);
    let layout = series.layout;
    let decoded = match (layout.bits_allocated, layout.signed) {
        (1 | 8, false) => Voxels::U8(decode_series(series, &slices, progress, memory)?),
        (8, true) => Voxels::I8(decode_series(series, &slices, progress, memory)?),
        (16, false) => Voxels::U16(decode_series(series, &slices, progress, memory)?),
        (16, true) => Voxels::I16(decode_series(series, &slices, progress, memory)?),
        (_, false) => Voxels::U32(decode_series(series, &slices, progress, memory)?),
        (_, true) => Voxels::I32(decode_series(series, &slices, progress, memory)?),
    };
    // What interpolates when slices are regularised or filled in: palette indices as their
    // colours, slices of different rescales as physical values.
    let (voxels, channels, full_scale) = if let Some(palette) = &series.palette {
        let colour = apply_palette(&decoded, palette);
        (colour.samples, 3, Some(colour.full_scale))
    } else if series.samples_per_pixel == 3 {
        let full_scale = ((1u64 << layout.bits_stored) - 1) as f64;
        (decoded, 3, Some(full_scale))
    } else if uniform_rescale {
        (decoded, 1, None)
    } else {
        warnings.push(
            "slices have different rescale slopes/intercepts; values stored as float32".into(),
        );
        let plane = rows * columns;
        let physical = (0..decoded.len())
            .map(|n| slices[n / plane].rescale.apply(decoded.stored(n)) as f32)
            .collect();
        (Voxels::F32(physical), 1, None)
    };
    let voxels = match &tilt {
        Some(tilt) => regularise_tilt(&voxels, [columns, rows], channels, tilt),
        None => voxels,
    };
    let [nx, ny, _] = geometry.size;
    let voxels = match &resample {
        Some((distances, step, count)) => {
            resample_stack(&voxels, nx * ny * channels, distances, *step, *count)
        }
        None => voxels,
    };
    let modality = match series.modality.as_str() {
        "CT" => Modality::Ct,
        "MR" => Modality::Mr,
        "RTDOSE" => Modality::Dose,
        _ => Modality::Other,
    };
    let description = format!(
        "DICOM {}, {columns}x{rows}x{slice_count}{}",
        if series.modality.is_empty() {
            "image"
        } else {
            &series.modality
        },
        if series.description.is_empty() {
            String::new()
        } else {
            format!(", {}", series.description)
        }
    );
    let rescale = if uniform_rescale {
        rescale
    } else {
        Rescale::IDENTITY
    };
    let mut volume = match full_scale {
        Some(full_scale) => {
            let colour = Colour::new(channels, voxels, full_scale).map_err(fail)?;
            Volume::from_colour(geometry, colour, modality, format!("{description}, colour"))
        }
        None => Volume::new(geometry, voxels, rescale, modality, description),
    }
    .map_err(|e| fail(e.to_string()))?;
    volume.inverted_display = series.photometric == "MONOCHROME1";
    Ok(Stacked { volume, warnings })
}
