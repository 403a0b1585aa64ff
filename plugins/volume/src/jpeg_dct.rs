//! Sequential-DCT JPEG (baseline and extended: DICOM's processes 1, 2 and 4), 8 or 12-bit, one
//! to three components, decoded as IJG's libjpeg 6b does, which is what GDCM (so SimpleITK) runs:
//! Huffman decoding into 16-bit coefficients, the accurate integer inverse DCT ("islow": the
//! Loeffler-Ligtenberg-Moschytz factorisation with 13-bit constants and extra precision between
//! the passes), libjpeg's range limiting and its "fancy" (triangular) chroma upsampling; YCbCr is
//! left to the caller (GDCM converts DICOM's YBR_FULL with PS3.3's matrix itself), or converted
//! with libjpeg's integer tables. Other decoders round differently by a level here and there
//! (jpeg-decoder, for one), and the pure-Rust ones do not decode 12-bit DCT frames at all; this
//! one gives GDCM's samples exactly.

use thiserror::Error;

/// Why a JPEG stream was not decoded.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum JpegError {
    #[error("the JPEG stream ends early: {0}")]
    Truncated(String),
    #[error("the JPEG stream is malformed: {0}")]
    Malformed(String),
    #[error("{0} is not read (medxr decodes sequential DCT JPEG of 1 or 3 components)")]
    Unsupported(String),
}

/// One decoded image: `components` samples a pixel, pixels row by row, each component at full
/// resolution.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decoded {
    pub width: usize,
    pub height: usize,
    pub components: usize,
    /// Three components that hold YCbCr (full range, centred at half the maximum), not RGB.
    pub ycbcr: bool,
    /// The largest sample value: 255 or 4095.
    pub max: u16,
    pub samples: Vec<u16>,
}

impl Decoded {
    /// YCbCr to RGB in place with libjpeg's integer tables (jdcolor.c), as a libjpeg asked for
    /// RGB output gives it.
    pub fn ycbcr_to_rgb(&mut self) {
        if !self.ycbcr {
            return;
        }
        const SCALE: u32 = 16;
        const HALF: i64 = 1 << (SCALE - 1);
        let (max, centre) = (self.max as i64, (self.max as i64 + 1) / 2);
        for pixel in self.samples.chunks_exact_mut(3) {
            let y = pixel[0] as i64;
            let (cb, cr) = (pixel[1] as i64 - centre, pixel[2] as i64 - centre);
            // FIX(x) of jdcolor.c: x in 16-bit fixed point, rounded.
            let r = y + ((91881 * cr + HALF) >> SCALE);
            let g = y + ((-22554 * cb + HALF - 46802 * cr) >> SCALE);
            let b = y + ((116130 * cb + HALF) >> SCALE);
            for (out, v) in pixel.iter_mut().zip([r, g, b]) {
                *out = v.clamp(0, max) as u16;
            }
        }
        self.ycbcr = false;
    }
}

/// What three components hold when the stream's markers do not say: DICOM's Photometric
/// Interpretation answers for the file (an RGB image compressed without a colour transform says
/// RGB), as GDCM lets it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unmarked {
    Rgb,
    YCbCr,
}

/// The sample precision in a JPEG stream's first frame header, when it is a sequential DCT one
/// (baseline or extended, Huffman coded): the frames [`decode`] is for.
pub fn sequential_precision(data: &[u8]) -> Option<u8> {
    let mut markers = Markers::new(data).ok()?;
    while let Some((marker, body)) = markers.next_segment().ok()? {
        match marker {
            SOF0 | SOF1 => return body.first().copied(),
            SOS | EOI => return None,
            m if is_other_frame(m) => return None,
            _ => {}
        }
    }
    None
}

const SOF0: u8 = 0xC0;
const SOF1: u8 = 0xC1;
const DHT: u8 = 0xC4;
const SOI: u8 = 0xD8;
const EOI: u8 = 0xD9;
const SOS: u8 = 0xDA;
const DQT: u8 = 0xDB;
const DNL: u8 = 0xDC;
const DRI: u8 = 0xDD;
const APP0: u8 = 0xE0;
const APP14: u8 = 0xEE;

fn is_other_frame(marker: u8) -> bool {
    matches!(marker, 0xC2 | 0xC3 | 0xC5..=0xC7 | 0xC9..=0xCB | 0xCD..=0xCF)
}

fn frame_kind(marker: u8) -> &'static str {
    match marker {
        0xC2 => "progressive JPEG",
        0xC3 => "lossless JPEG",
        0xC9..=0xCB | 0xCD..=0xCF => "arithmetic-coded JPEG",
        _ => "hierarchical JPEG",
    }
}

fn undefined(what: &str, id: usize) -> JpegError {
    JpegError::Malformed(format!("{what} {id} is not defined"))
}

/// Decode a sequential JPEG whose frame must be `width` x `height` (checked before anything is
/// allocated, so a stream cannot ask for more memory than its caller expects).
pub fn decode(
    data: &[u8],
    width: usize,
    height: usize,
    unmarked: Unmarked,
) -> Result<Decoded, JpegError> {
    let mut markers = Markers::new(data)?;
    let mut quant: [Option<[i64; 64]>; 4] = [None; 4];
    let mut dc: [Option<Huffman>; 4] = [None, None, None, None];
    let mut ac: [Option<Huffman>; 4] = [None, None, None, None];
    let mut restart_interval = 0usize;
    let mut frame: Option<Frame> = None;
    let mut planes: Vec<Plane> = Vec::new();
    let (mut jfif, mut adobe_transform) = (false, None);
    loop {
        let Some((marker, body)) = markers.next_segment()? else {
            return Err(JpegError::Truncated("no end-of-image marker".into()));
        };
        match marker {
            SOF0 | SOF1 => {
                if frame.is_some() {
                    return Err(JpegError::Malformed("a second frame header".into()));
                }
                let f = Frame::read(body)?;
                if f.width != width || f.height != height {
                    return Err(JpegError::Malformed(format!(
                        "the frame is {}x{}, the image {width}x{height}",
                        f.width, f.height
                    )));
                }
                if data.len() < f.blocks() / 4 {
                    // Each block takes two bits at least (a DC and an end-of-block code).
                    return Err(JpegError::Truncated(format!(
                        "{} bytes for {} blocks",
                        data.len(),
                        f.blocks()
                    )));
                }
                planes = f.components.iter().map(|c| Plane::new(&f, c)).collect();
                frame = Some(f);
            }
            m if is_other_frame(m) => return Err(JpegError::Unsupported(frame_kind(m).into())),
            DHT => read_huffman_tables(body, &mut dc, &mut ac)?,
            DQT => read_quantisation_tables(body, &mut quant)?,
            DRI => {
                let [hi, lo] = body else {
                    return Err(JpegError::Malformed(
                        "a restart interval of the wrong length".into(),
                    ));
                };
                restart_interval = u16::from_be_bytes([*hi, *lo]) as usize;
            }
            APP0 => jfif |= body.starts_with(b"JFIF\0"),
            // "Adobe", version, two flags, then the transform: 0 none, 1 YCbCr.
            APP14 if body.starts_with(b"Adobe") && body.len() > 11 => {
                adobe_transform = Some(body[11]);
            }
            SOS => {
                let f = frame
                    .as_ref()
                    .ok_or_else(|| JpegError::Malformed("a scan before the frame header".into()))?;
                let scan = Scan::read(body, f)?;
                let mut tables = Vec::new();
                for &(c, dc_table, ac_table) in &scan.components {
                    let plane = &mut planes[c];
                    if plane.decoded {
                        return Err(JpegError::Malformed(format!(
                            "component {} in a second scan",
                            f.components[c].id
                        )));
                    }
                    plane.decoded = true;
                    // libjpeg takes a component's table when its first scan begins.
                    let q = f.components[c].quant_table;
                    plane.quant = quant[q].ok_or_else(|| undefined("quantisation table", q))?;
                    tables.push((
                        c,
                        dc[dc_table]
                            .as_ref()
                            .ok_or_else(|| undefined("DC Huffman table", dc_table))?,
                        ac[ac_table]
                            .as_ref()
                            .ok_or_else(|| undefined("AC Huffman table", ac_table))?,
                    ));
                }
                let start = markers.position();
                let end = decode_scan(&data[start..], f, &mut planes, &tables, restart_interval)?;
                markers.skip_to(start + end);
            }
            DNL => {
                return Err(JpegError::Unsupported(
                    "a height given by a DNL marker".into(),
                ));
            }
            EOI => {
                let f = frame.ok_or_else(|| JpegError::Malformed("no frame header".into()))?;
                if let Some(missing) = planes.iter().position(|p| !p.decoded) {
                    return Err(JpegError::Truncated(format!(
                        "no scan of component {}",
                        f.components[missing].id
                    )));
                }
                let ycbcr =
                    f.components.len() == 3 && colour_is_ycbcr(&f, jfif, adobe_transform, unmarked);
                return Ok(assemble(&f, &planes, ycbcr));
            }
            _ => {}
        }
    }
}

/// libjpeg's reading of what three components hold: a JFIF marker means YCbCr, an Adobe marker
/// says by its transform flag (0 none, 1 YCbCr); without either, component ids 1, 2, 3 mean
/// YCbCr and 'R', 'G', 'B' mean RGB, and other ids are the caller's `unmarked`.
fn colour_is_ycbcr(frame: &Frame, jfif: bool, adobe: Option<u8>, unmarked: Unmarked) -> bool {
    if jfif {
        return true;
    }
    if let Some(transform) = adobe {
        return transform != 0;
    }
    match frame.components.iter().map(|c| c.id).collect::<Vec<_>>()[..] {
        [1, 2, 3] => true,
        [b'R', b'G', b'B'] => false,
        _ => unmarked == Unmarked::YCbCr,
    }
}

/// One component of the frame.
#[derive(Debug, Clone, Copy)]
struct Component {
    id: u8,
    /// Horizontal and vertical sampling factors.
    h: usize,
    v: usize,
    quant_table: usize,
}

/// The frame header: size, precision and components.
#[derive(Debug, Clone)]
struct Frame {
    precision: Precision,
    width: usize,
    height: usize,
    components: Vec<Component>,
    h_max: usize,
    v_max: usize,
}

impl Frame {
    fn read(body: &[u8]) -> Result<Self, JpegError> {
        let [precision, y0, y1, x0, x1, count, rest @ ..] = body else {
            return Err(JpegError::Truncated("frame header".into()));
        };
        let precision = match precision {
            8 => Precision::EIGHT,
            12 => Precision::TWELVE,
            p => return Err(JpegError::Unsupported(format!("{p}-bit DCT JPEG"))),
        };
        if !matches!(count, 1 | 3) {
            return Err(JpegError::Unsupported(format!(
                "JPEG of {count} components"
            )));
        }
        if rest.len() != 3 * *count as usize {
            return Err(JpegError::Malformed(
                "a frame header of the wrong length".into(),
            ));
        }
        let mut components = Vec::new();
        for c in rest.chunks_exact(3) {
            let (h, v) = ((c[1] >> 4) as usize, (c[1] & 15) as usize);
            if !(1..=4).contains(&h) || !(1..=4).contains(&v) || c[2] > 3 {
                return Err(JpegError::Malformed(format!(
                    "component {}: sampling {h}x{v}, quantisation table {}",
                    c[0], c[2]
                )));
            }
            components.push(Component {
                id: c[0],
                h,
                v,
                quant_table: c[2] as usize,
            });
        }
        let height = u16::from_be_bytes([*y0, *y1]) as usize;
        let width = u16::from_be_bytes([*x0, *x1]) as usize;
        if height == 0 {
            return Err(JpegError::Unsupported(
                "a height given by a DNL marker".into(),
            ));
        }
        if width == 0 {
            return Err(JpegError::Malformed("a frame 0 samples wide".into()));
        }
        let h_max = components.iter().map(|c| c.h).max().unwrap_or(1);
        let v_max = components.iter().map(|c| c.v).max().unwrap_or(1);
        if components
            .iter()
            .any(|c| h_max % c.h != 0 || v_max % c.v != 0)
        {
            return Err(JpegError::Unsupported("fractional chroma sampling".into()));
        }
        Ok(Self {
            precision,
            width,
            height,
            components,
            h_max,
            v_max,
        })
    }

    fn mcus_across(&self) -> usize {
        self.width.div_ceil(8 * self.h_max)
    }

    fn mcus_down(&self) -> usize {
        self.height.div_ceil(8 * self.v_max)
    }

    fn blocks(&self) -> usize {
        let per_mcu: usize = self.components.iter().map(|c| c.h * c.v).sum();
        self.mcus_across() * self.mcus_down() * per_mcu
    }

    /// A component's samples across and down before upsampling (libjpeg's downsampled size).
    fn sampled_size(&self, c: &Component) -> (usize, usize) {
        (
            (self.width * c.h).div_ceil(self.h_max),
            (self.height * c.v).div_ceil(self.v_max),
        )
    }
}

/// A component's decoded samples: whole blocks (every MCU's), rows `stride` apart.
struct Plane {
    stride: usize,
    samples: Vec<u16>,
    quant: [i64; 64],
    decoded: bool,
}

impl Plane {
    fn new(frame: &Frame, c: &Component) -> Self {
        let stride = frame.mcus_across() * c.h * 8;
        let rows = frame.mcus_down() * c.v * 8;
        Self {
            stride,
            samples: vec![0; stride * rows],
            quant: [0; 64],
            decoded: false,
        }
    }
}

/// A scan header: which components, with which Huffman tables.
struct Scan {
    /// (index in the frame's components, DC table, AC table)
    components: Vec<(usize, usize, usize)>,
}

impl Scan {
    /// The scan's components and tables. Its spectral selection and successive approximation
    /// fields are not looked at: libjpeg decodes a sequential scan whatever they say (with a
    /// warning), and some encoders wrote 0..0 there (pydicom's `JPEG-lossy.dcm` does).
    fn read(body: &[u8], frame: &Frame) -> Result<Self, JpegError> {
        let [count, rest @ ..] = body else {
            return Err(JpegError::Truncated("scan header".into()));
        };
        let count = *count as usize;
        if count == 0 || count > frame.components.len() || rest.len() != 2 * count + 3 {
            return Err(JpegError::Malformed(
                "a scan header of the wrong length".into(),
            ));
        }
        let mut components = Vec::new();
        for pair in rest[..2 * count].chunks_exact(2) {
            let c = frame
                .components
                .iter()
                .position(|c| c.id == pair[0])
                .ok_or_else(|| {
                    JpegError::Malformed(format!(
                        "a scan of component {}, not in the frame",
                        pair[0]
                    ))
                })?;
            let (dc, ac) = ((pair[1] >> 4) as usize, (pair[1] & 15) as usize);
            if dc > 3 || ac > 3 {
                return Err(JpegError::Malformed(format!("Huffman tables {dc}/{ac}")));
            }
            if components.iter().any(|&(other, _, _)| other == c) {
                return Err(JpegError::Malformed(format!(
                    "component {} twice in a scan",
                    pair[0]
                )));
            }
            components.push((c, dc, ac));
        }
        Ok(Self { components })
    }
}

/// Walks the marker segments before and between scans.
struct Markers<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Markers<'a> {
    fn new(data: &'a [u8]) -> Result<Self, JpegError> {
        if data.get(..2) != Some(&[0xFF, SOI]) {
            return Err(JpegError::Malformed("no start-of-image marker".into()));
        }
        Ok(Self { data, at: 2 })
    }

    fn position(&self) -> usize {
        self.at
    }

    fn skip_to(&mut self, at: usize) {
        self.at = at;
    }

    /// The next marker and its segment's body (empty for markers without one); None at the end
    /// of the data.
    fn next_segment(&mut self) -> Result<Option<(u8, &'a [u8])>, JpegError> {
        let data = self.data;
        if self.at >= data.len() {
            return Ok(None);
        }
        if data[self.at] != 0xFF {
            return Err(JpegError::Malformed(format!(
                "byte {} is {:#04x} where a marker should be",
                self.at, data[self.at]
            )));
        }
        // Any number of 0xFF fill bytes may precede a marker.
        while data.get(self.at) == Some(&0xFF) {
            self.at += 1;
        }
        let marker = *data
            .get(self.at)
            .ok_or_else(|| JpegError::Truncated("a marker".into()))?;
        self.at += 1;
        if marker == EOI || (0xD0..=0xD7).contains(&marker) || marker == 0x01 {
            return Ok(Some((marker, &[])));
        }
        let length = data
            .get(self.at..self.at + 2)
            .map(|b| u16::from_be_bytes([b[0], b[1]]) as usize)
            .ok_or_else(|| JpegError::Truncated(format!("marker {marker:#04x}'s length")))?;
        if length < 2 {
            return Err(JpegError::Malformed(format!(
                "marker {marker:#04x}'s length {length}"
            )));
        }
        let body = data
            .get(self.at + 2..self.at + length)
            .ok_or_else(|| JpegError::Truncated(format!("marker {marker:#04x}'s segment")))?;
        self.at += length;
        Ok(Some((marker, body)))
    }
}

fn read_quantisation_tables(
    mut body: &[u8],
    tables: &mut [Option<[i64; 64]>; 4],
) -> Result<(), JpegError> {
    while let [spec, rest @ ..] = body {
        let (precision, id) = (spec >> 4, (spec & 15) as usize);
        let width = match precision {
            0 => 1,
            1 => 2,
            _ => {
                return Err(JpegError::Malformed(format!(
                    "quantisation table precision {precision}"
                )));
            }
        };
        if id > 3 {
            return Err(JpegError::Malformed(format!("quantisation table {id}")));
        }
        let values = rest
            .get(..64 * width)
            .ok_or_else(|| JpegError::Truncated(format!("quantisation table {id}")))?;
        let mut table = [0i64; 64];
        for (k, &natural) in ZIGZAG.iter().take(64).enumerate() {
            table[natural] = if width == 1 {
                values[k] as i64
            } else {
                u16::from_be_bytes([values[2 * k], values[2 * k + 1]]) as i64
            };
        }
        tables[id] = Some(table);
        body = &rest[64 * width..];
    }
    Ok(())
}

fn read_huffman_tables(
    mut body: &[u8],
    dc: &mut [Option<Huffman>; 4],
    ac: &mut [Option<Huffman>; 4],
) -> Result<(), JpegError> {
    while let [spec, rest @ ..] = body {
        let (class, id) = (spec >> 4, (spec & 15) as usize);
        if class > 1 || id > 3 {
            return Err(JpegError::Malformed(format!(
                "Huffman table class {class}, number {id}"
            )));
        }
        let counts: [u8; 16] = rest
            .get(..16)
            .and_then(|c| c.try_into().ok())
            .ok_or_else(|| JpegError::Truncated("a Huffman table's code counts".into()))?;
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        let values = rest
            .get(16..16 + total)
            .ok_or_else(|| JpegError::Truncated("a Huffman table's values".into()))?;
        // Difference categories above 15 cannot occur in 12-bit data; libjpeg refuses them too.
        if class == 0 && values.iter().any(|&v| v > 15) {
            return Err(JpegError::Malformed(
                "a DC Huffman table with a category above 15".into(),
            ));
        }
        let table = Huffman::new(&counts, values)?;
        if class == 0 {
            dc[id] = Some(table);
        } else {
            ac[id] = Some(table);
        }
        body = &rest[16 + total..];
    }
    Ok(())
}

/// Bits a code may have at most to be found with one look-up.
const LOOKUP_BITS: u32 = 9;

/// A canonical Huffman code (JPEG Annex C), decoded by a table for short codes and the largest
/// code of each length for the rest (Annex F.2.2.3).
struct Huffman {
    /// For each `LOOKUP_BITS`-bit prefix: the code's length (0: longer than the prefix) and value.
    lookup: Vec<(u8, u8)>,
    /// Largest code of each length (index 1..=16), -1 where there is none.
    max_code: [i32; 17],
    /// Index in `values` of each length's first code, less that code.
    offset: [i32; 17],
    values: Vec<u8>,
}

impl Huffman {
    fn new(counts: &[u8; 16], values: &[u8]) -> Result<Self, JpegError> {
        let mut max_code = [-1i32; 17];
        let mut offset = [0i32; 17];
        let mut lookup = vec![(0u8, 0u8); 1 << LOOKUP_BITS];
        let mut code = 0u32;
        let mut k = 0usize;
        for length in 1..=16u32 {
            let count = counts[length as usize - 1] as usize;
            if count > 0 {
                offset[length as usize] = k as i32 - code as i32;
                for _ in 0..count {
                    if code >= 1 << length {
                        return Err(JpegError::Malformed(
                            "a Huffman table with too many codes".into(),
                        ));
                    }
                    if length <= LOOKUP_BITS {
                        let shift = LOOKUP_BITS - length;
                        for fill in 0..1u32 << shift {
                            lookup[((code << shift) | fill) as usize] = (length as u8, values[k]);
                        }
                    }
                    code += 1;
                    k += 1;
                }
                max_code[length as usize] = code as i32 - 1;
            }
            // A code as long as its length in ones is reserved; more codes than that is invalid.
            if code >= 1 << length {
                return Err(JpegError::Malformed(
                    "a Huffman table with too many codes".into(),
                ));
            }
            code <<= 1;
        }
        Ok(Self {
            lookup,
            max_code,
            offset,
            values: values.to_vec(),
        })
    }
}

/// The entropy-coded data of one scan, byte stuffing removed. Past its end it reads zeros, as
/// libjpeg does, and counts the bits taken from there: a stream that needs them is truncated.
struct Bits<'a> {
    data: &'a [u8],
    at: usize,
    buffer: u64,
    count: u32,
    /// Zeros at the end of the buffer that were not in the data.
    padding: u32,
    /// A marker (or the end of the data) was reached: only zeros follow.
    ended: bool,
    /// Bits the decoder took that were not in the data.
    past_end: u64,
}

impl<'a> Bits<'a> {
    fn new(data: &'a [u8]) -> Self {
        Self {
            data,
            at: 0,
            buffer: 0,
            count: 0,
            padding: 0,
            ended: false,
            past_end: 0,
        }
    }

    fn fill(&mut self) {
        while self.count <= 56 {
            let byte = if self.ended {
                None
            } else {
                match self.data.get(self.at..) {
                    Some([0xFF, 0x00, ..]) => {
                        self.at += 2;
                        Some(0xFF)
                    }
                    Some([0xFF, ..]) | Some([]) | None => {
                        self.ended = true;
                        None
                    }
                    Some([b, ..]) => {
                        self.at += 1;
                        Some(*b)
                    }
                }
            };
            if byte.is_none() {
                self.padding += 8;
            }
            self.buffer |= (byte.unwrap_or(0) as u64) << (56 - self.count);
            self.count += 8;
        }
    }

    fn peek(&mut self, n: u32) -> u32 {
        if self.count < n {
            self.fill();
        }
        (self.buffer >> (64 - n)) as u32
    }

    fn consume(&mut self, n: u32) {
        let real = self.count - self.padding;
        if n > real {
            self.past_end += (n - real) as u64;
            self.padding -= n - real;
        }
        self.buffer <<= n;
        self.count -= n;
    }

    fn bits(&mut self, n: u32) -> u32 {
        if n == 0 {
            return 0;
        }
        let v = self.peek(n);
        self.consume(n);
        v
    }

    /// JPEG's EXTEND (F.2.2.1): `n` bits as a signed difference.
    fn signed(&mut self, n: u32) -> i32 {
        let v = self.bits(n) as i32;
        if n > 0 && v < 1 << (n - 1) {
            v - (1 << n) + 1
        } else {
            v
        }
    }

    fn decode(&mut self, table: &Huffman) -> Result<u8, JpegError> {
        let prefix = self.peek(LOOKUP_BITS);
        let (length, value) = table.lookup[prefix as usize];
        if length > 0 {
            self.consume(length as u32);
            return Ok(value);
        }
        let code = self.peek(16) as i32;
        for length in LOOKUP_BITS + 1..=16 {
            let c = code >> (16 - length);
            if c <= table.max_code[length as usize] {
                self.consume(length);
                let k = (table.offset[length as usize] + c) as usize;
                return table
                    .values
                    .get(k)
                    .copied()
                    .ok_or_else(|| JpegError::Malformed("a Huffman code past its table".into()));
            }
        }
        Err(JpegError::Malformed(
            "a bit pattern that is no Huffman code".into(),
        ))
    }

    /// Whether a marker (not a stuffed 0xFF, nor a fill byte) begins at `at`.
    fn marker_at(&self, at: usize) -> bool {
        self.data[at] == 0xFF && !matches!(self.data[at + 1], 0x00 | 0xFF)
    }

    /// The offset of the next marker that is not a restart, from where the reader stopped.
    fn next_marker(&self, from: usize) -> usize {
        (from..self.data.len().saturating_sub(1))
            .find(|&at| self.marker_at(at) && !matches!(self.data[at + 1], 0xD0..=0xD7))
            .unwrap_or(self.data.len())
    }

    /// Drop the rest of the interval's last byte and read the restart marker that must follow:
    /// the `number`th of the scan (they count 0 to 7 and round again).
    fn restart(&mut self, number: usize, mcu: usize) -> Result<(), JpegError> {
        let mut at = self.at;
        // Bytes the encoder left before the marker are skipped, as libjpeg does.
        while at + 1 < self.data.len() && !self.marker_at(at) {
            at += 1;
        }
        let expected = 0xD0 + (number % 8) as u8;
        match self.data.get(at..at + 2) {
            Some([0xFF, m]) if *m == expected => {
                *self = Self {
                    at: at + 2,
                    past_end: self.past_end,
                    ..Self::new(self.data)
                };
                Ok(())
            }
            _ => Err(JpegError::Malformed(format!(
                "no restart marker {} before block {mcu}",
                number % 8
            ))),
        }
    }
}

/// Decode one scan into its components' planes; returns where the scan's data ends in `data`.
/// A scan of one component is that component's blocks in raster order (as many as cover its
/// samples); a scan of several is MCUs, each holding every component's h x v blocks.
fn decode_scan(
    data: &[u8],
    frame: &Frame,
    planes: &mut [Plane],
    tables: &[(usize, &Huffman, &Huffman)],
    restart_interval: usize,
) -> Result<usize, JpegError> {
    // Blocks of each MCU: (table index, block column, block row) within the MCU's blocks.
    let (units_across, units_down, layout): (usize, usize, Vec<(usize, usize, usize)>) =
        if let [(c, _, _)] = tables {
            let (w, h) = frame.sampled_size(&frame.components[*c]);
            (w.div_ceil(8), h.div_ceil(8), vec![(0, 0, 0)])
        } else {
            let mut layout = Vec::new();
            for (t, (c, _, _)) in tables.iter().enumerate() {
                let comp = frame.components[*c];
                for y in 0..comp.v {
                    for x in 0..comp.h {
                        layout.push((t, x, y));
                    }
                }
            }
            (frame.mcus_across(), frame.mcus_down(), layout)
        };
    let units = units_across * units_down;
    let mut bits = Bits::new(data);
    let mut predictors = vec![0i32; tables.len()];
    for unit in 0..units {
        if restart_interval > 0 && unit > 0 && unit % restart_interval == 0 {
            bits.restart(unit / restart_interval - 1, unit)?;
            predictors.fill(0);
        }
        let (ux, uy) = (unit % units_across, unit / units_across);
        for &(t, x, y) in &layout {
            let (c, dc, ac) = tables[t];
            let mut coefficients = [0i16; 64];
            let category = bits.decode(dc)? as u32;
            predictors[t] = predictors[t].wrapping_add(bits.signed(category));
            // libjpeg keeps coefficients in 16 bits.
            coefficients[0] = predictors[t] as i16;
            let mut k = 1;
            while k < 64 {
                let symbol = bits.decode(ac)?;
                let (run, size) = ((symbol >> 4) as usize, (symbol & 15) as u32);
                if size > 0 {
                    k += run;
                    coefficients[ZIGZAG[k]] = bits.signed(size) as i16;
                } else if run != 15 {
                    break;
                } else {
                    k += 15;
                }
                k += 1;
            }
            if bits.past_end > 0 {
                return Err(JpegError::Truncated(format!(
                    "the data stops in block {unit} of {units}"
                )));
            }
            let comp = frame.components[c];
            let (bx, by) = if layout.len() == 1 {
                (ux, uy)
            } else {
                (ux * comp.h + x, uy * comp.v + y)
            };
            let plane = &mut planes[c];
            let at = by * 8 * plane.stride + bx * 8;
            let stride = plane.stride;
            inverse_dct(
                &coefficients,
                &plane.quant,
                frame.precision,
                &mut plane.samples[at..],
                stride,
            );
        }
    }
    Ok(bits.next_marker(bits.at.min(data.len())))
}

/// libjpeg's constants for a sample precision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Precision {
    /// Extra bits kept between the IDCT's passes.
    pass1_bits: u32,
    centre: i64,
    max: i64,
}

impl Precision {
    const EIGHT: Self = Self {
        pass1_bits: 2,
        centre: 128,
        max: 255,
    };
    const TWELVE: Self = Self {
        pass1_bits: 1,
        centre: 2048,
        max: 4095,
    };

    /// libjpeg's post-IDCT range limit: the result is taken modulo 4 x (max + 1) and mapped
    /// through its table (centred, clamped to 0..max over the range real data gives, wrapping
    /// beyond as the table does).
    fn limit(self, x: i64) -> u16 {
        let n = self.max + 1;
        let i = (x as i32 & (4 * n - 1) as i32) as i64;
        (if i < self.centre {
            self.centre + i
        } else if i < 2 * n {
            self.max
        } else if i < 4 * n - self.centre {
            0
        } else {
            i - (4 * n - self.centre)
        }) as u16
    }
}

/// Natural (row-major) index of each zigzag position, with 16 more entries of 63 so that a
/// corrupt run past the block's end lands on its last coefficient, as in libjpeg.
const ZIGZAG: [usize; 80] = [
    0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4, 5, 12, 19, 26, 33, 40, 48, 41, 34, 27, 20,
    13, 6, 7, 14, 21, 28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51, 58, 59,
    52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63, 63, 63, 63, 63, 63, 63, 63, 63, 63, 63,
    63, 63, 63, 63, 63, 63,
];

const CONST_BITS: u32 = 13;
const FIX_0_298631336: i64 = 2446;
const FIX_0_390180644: i64 = 3196;
const FIX_0_541196100: i64 = 4433;
const FIX_0_765366865: i64 = 6270;
const FIX_0_899976223: i64 = 7373;
const FIX_1_175875602: i64 = 9633;
const FIX_1_501321110: i64 = 12299;
const FIX_1_847759065: i64 = 15137;
const FIX_1_961570560: i64 = 16069;
const FIX_2_053119869: i64 = 16819;
const FIX_2_562915447: i64 = 20995;
const FIX_3_072711026: i64 = 25172;

fn descale(x: i64, n: u32) -> i64 {
    (x + (1 << (n - 1))) >> n
}

/// One 1-D pass of the islow IDCT over `v` (natural order, 8 values): the even and odd halves'
/// sums, before descaling, as `[out0 .. out7]`.
fn idct_1d(v: [i64; 8]) -> [i64; 8] {
    let (z2, z3) = (v[2], v[6]);
    let z1 = (z2 + z3) * FIX_0_541196100;
    let tmp2 = z1 + z3 * -FIX_1_847759065;
    let tmp3 = z1 + z2 * FIX_0_765366865;
    let tmp0 = (v[0] + v[4]) << CONST_BITS;
    let tmp1 = (v[0] - v[4]) << CONST_BITS;
    let (tmp10, tmp13) = (tmp0 + tmp3, tmp0 - tmp3);
    let (tmp11, tmp12) = (tmp1 + tmp2, tmp1 - tmp2);

    let (mut t0, mut t1, mut t2, mut t3) = (v[7], v[5], v[3], v[1]);
    let (mut z1, mut z2, mut z3, mut z4) = (t0 + t3, t1 + t2, t0 + t2, t1 + t3);
    let z5 = (z3 + z4) * FIX_1_175875602;
    t0 *= FIX_0_298631336;
    t1 *= FIX_2_053119869;
    t2 *= FIX_3_072711026;
    t3 *= FIX_1_501321110;
    z1 *= -FIX_0_899976223;
    z2 *= -FIX_2_562915447;
    z3 *= -FIX_1_961570560;
    z4 *= -FIX_0_390180644;
    z3 += z5;
    z4 += z5;
    t0 += z1 + z3;
    t1 += z2 + z4;
    t2 += z2 + z3;
    t3 += z1 + z4;
    [
        tmp10 + t3,
        tmp11 + t2,
        tmp12 + t1,
        tmp13 + t0,
        tmp13 - t0,
        tmp12 - t1,
        tmp11 - t2,
        tmp10 - t3,
    ]
}

/// Dequantise and inverse-transform one block into `out` (rows `stride` apart), as libjpeg's
/// `jpeg_idct_islow` does, column pass first.
fn inverse_dct(
    coefficients: &[i16; 64],
    quant: &[i64; 64],
    precision: Precision,
    out: &mut [u16],
    stride: usize,
) {
    let pass1 = precision.pass1_bits;
    let mut workspace = [0i64; 64];
    for column in 0..8 {
        let c = |row: usize| coefficients[row * 8 + column] as i64 * quant[row * 8 + column];
        if (1..8).all(|row| coefficients[row * 8 + column] == 0) {
            let dc = c(0) << pass1;
            for row in 0..8 {
                workspace[row * 8 + column] = dc as i32 as i64;
            }
            continue;
        }
        let result = idct_1d(std::array::from_fn(c));
        for (row, value) in result.into_iter().enumerate() {
            // The workspace is an int array in libjpeg.
            workspace[row * 8 + column] = descale(value, CONST_BITS - pass1) as i32 as i64;
        }
    }
    for row in 0..8 {
        let w: [i64; 8] = std::array::from_fn(|k| workspace[row * 8 + k]);
        let line = &mut out[row * stride..row * stride + 8];
        if w[1..].iter().all(|&v| v == 0) {
            line.fill(precision.limit(descale(w[0], pass1 + 3)));
            continue;
        }
        for (o, value) in line.iter_mut().zip(idct_1d(w)) {
            *o = precision.limit(descale(value, CONST_BITS + pass1 + 3));
        }
    }
}

/// A component brought to the frame's full sampling, `frame.width` x `frame.height`, as
/// libjpeg 6b's upsampler does: "fancy" (triangular) for 2x1 and 2x2 when the component is more
/// than two samples wide, replication for other integral ratios.
fn upsample(frame: &Frame, c: &Component, plane: &Plane) -> Vec<u16> {
    let (h_expand, v_expand) = (frame.h_max / c.h, frame.v_max / c.v);
    let (w, h) = frame.sampled_size(c);
    let (out_w, out_h) = (frame.width, frame.height);
    let row = |r: usize| &plane.samples[r * plane.stride..(r + 1) * plane.stride];
    let mut out = vec![0u16; out_w * out_h];
    let fancy = w > 2 && h_expand == 2 && v_expand <= 2;
    for (y, line) in out.chunks_exact_mut(out_w).enumerate() {
        let r = y / v_expand;
        if !fancy {
            let input = row(r);
            for (x, o) in line.iter_mut().enumerate() {
                *o = input[x / h_expand];
            }
            continue;
        }
        // Column sums: the row for 2x1; for 2x2, 3 x the nearer row + the farther (libjpeg
        // repeats the first and last rows beyond the edges).
        let input = row(r);
        let sums: Vec<i64> = if v_expand == 1 {
            input[..w].iter().map(|&v| v as i64).collect()
        } else {
            let other = row(if y % 2 == 0 {
                r.saturating_sub(1)
            } else {
                (r + 1).min(h - 1)
            });
            (0..w)
                .map(|x| input[x] as i64 * 3 + other[x] as i64)
                .collect()
        };
        // 3/4 of the nearer column and 1/4 of the farther (the edge column is its own farther),
        // rounded as libjpeg rounds: alternately up and down.
        let (shift, left_bias, right_bias) = if v_expand == 1 { (2, 1, 2) } else { (4, 8, 7) };
        for (x, pair) in line.chunks_mut(2).enumerate() {
            let this = sums[x] * 3;
            pair[0] = ((this + sums[x.saturating_sub(1)] + left_bias) >> shift) as u16;
            if let Some(right) = pair.get_mut(1) {
                *right = ((this + sums[(x + 1).min(w - 1)] + right_bias) >> shift) as u16;
            }
        }
    }
    out
}

/// The frame's pixels: its components upsampled to full resolution, interleaved.
fn assemble(frame: &Frame, planes: &[Plane], ycbcr: bool) -> Decoded {
    let channels: Vec<Vec<u16>> = frame
        .components
        .iter()
        .zip(planes)
        .map(|(c, p)| upsample(frame, c, p))
        .collect();
    let components = channels.len();
    let mut samples = vec![0u16; frame.width * frame.height * components];
    for (i, pixel) in samples.chunks_exact_mut(components).enumerate() {
        for (sample, channel) in pixel.iter_mut().zip(&channels) {
            *sample = channel[i];
        }
    }
    Decoded {
        width: frame.width,
        height: frame.height,
        components,
        ycbcr,
        max: frame.precision.max as u16,
        samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The JPEG stream of a fixture: 131x97, a restart marker every three blocks.
    fn restarts_stream() -> Vec<u8> {
        let file = include_bytes!("../tests/fixtures/jpeg/ct-restarts.dcm");
        let start = file
            .windows(3)
            .position(|w| w == [0xFF, 0xD8, 0xFF])
            .unwrap();
        let end = file.windows(2).rposition(|w| w == [0xFF, 0xD9]).unwrap() + 2;
        file[start..end].to_vec()
    }

    #[test]
    fn a_huffman_table_with_more_codes_than_its_lengths_allow_is_refused() {
        // Found by the jpeg_dct target: three 1-bit codes filled past the look-up table.
        let mut counts = [0u8; 16];
        counts[0] = 3;
        assert!(matches!(
            Huffman::new(&counts, &[0, 1, 2]),
            Err(JpegError::Malformed(_))
        ));
        // Two 1-bit codes leave no room for longer ones, and the all-ones code is reserved.
        counts[0] = 2;
        assert!(Huffman::new(&counts, &[0, 1]).is_err());
        counts[0] = 1;
        assert!(Huffman::new(&counts, &[0]).is_ok());
    }

    #[test]
    fn the_fixture_decodes_and_says_it_is_12_bit() {
        let stream = restarts_stream();
        assert_eq!(sequential_precision(&stream), Some(12));
        let image = decode(&stream, 131, 97, Unmarked::YCbCr).unwrap();
        assert_eq!(
            (image.width, image.height, image.samples.len()),
            (131, 97, 131 * 97)
        );
    }

    #[test]
    fn a_stream_cut_short_is_refused_in_the_block_where_it_stops() {
        let stream = restarts_stream();
        let error = decode(&stream[..stream.len() / 2], 131, 97, Unmarked::YCbCr).unwrap_err();
        assert!(
            matches!(&error, JpegError::Truncated(text) | JpegError::Malformed(text) if text.contains("block")),
            "{error}"
        );
    }

    #[test]
    fn a_frame_of_another_size_than_the_images_is_refused_before_decoding() {
        let error = decode(&restarts_stream(), 130, 97, Unmarked::YCbCr).unwrap_err();
        assert_eq!(
            error.to_string(),
            "the JPEG stream is malformed: the frame is 131x97, the image 130x97"
        );
    }

    #[test]
    fn progressive_and_four_component_frames_are_refused_by_name() {
        let mut stream = restarts_stream();
        let sof = stream.windows(2).position(|w| w == [0xFF, SOF1]).unwrap();
        stream[sof + 1] = 0xC2;
        assert_eq!(sequential_precision(&stream), None);
        assert_eq!(
            decode(&stream, 131, 97, Unmarked::YCbCr)
                .unwrap_err()
                .to_string(),
            "progressive JPEG is not read (medxr decodes sequential DCT JPEG of 1 or 3 components)"
        );
        let mut stream = restarts_stream();
        stream[sof + 9] = 4;
        assert_eq!(
            decode(&stream, 131, 97, Unmarked::YCbCr)
                .unwrap_err()
                .to_string(),
            "JPEG of 4 components is not read (medxr decodes sequential DCT JPEG of 1 or 3 components)"
        );
    }

    #[test]
    fn a_missing_restart_marker_is_refused_with_the_block_it_should_precede() {
        let mut stream = restarts_stream();
        let rst = stream.windows(2).position(|w| w == [0xFF, 0xD0]).unwrap();
        // Overwrite the marker with a stuffed 0xFF and a zero byte: data, no marker.
        stream[rst + 1] = 0x00;
        assert_eq!(
            decode(&stream, 131, 97, Unmarked::YCbCr)
                .unwrap_err()
                .to_string(),
            "the JPEG stream is malformed: no restart marker 0 before block 3"
        );
    }

    #[test]
    fn the_range_limit_is_libjpegs_table() {
        let limit = |x| Precision::TWELVE.limit(x);
        assert_eq!(limit(0), 2048);
        assert_eq!(limit(2047), 4095);
        assert_eq!(limit(2048), 4095);
        assert_eq!(limit(-1), 2047);
        assert_eq!(limit(-2048), 0);
        assert_eq!(limit(-2049), 0);
        // Far out of range it wraps as libjpeg's table does.
        assert_eq!(limit(16384), 2048);
        let limit = |x| Precision::EIGHT.limit(x);
        assert_eq!(
            (limit(-129), limit(-128), limit(0), limit(127), limit(128)),
            (0, 0, 128, 255, 255)
        );
    }
}
