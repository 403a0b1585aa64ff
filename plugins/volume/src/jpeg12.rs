//! Greyscale sequential-DCT JPEG of 12-bit precision (DICOM's "JPEG Extended", processes 2 and 4),
//! which the pure-Rust JPEG decoders dicom-rs can use do not read (they stop at 8-bit samples for
//! DCT images).
//!
//! Decoded as IJG's libjpeg does when built for 12-bit samples, which is what GDCM (so SimpleITK)
//! and libjpeg-turbo's 12-bit API run: Huffman decoding into 16-bit coefficients, the accurate
//! integer inverse DCT ("islow": the Loeffler-Ligtenberg-Moschytz factorisation with 13-bit
//! constants and one extra bit of precision between the passes) and libjpeg's range limiting of the
//! result. Any other arithmetic rounds differently by a level here and there, so it is followed
//! exactly: the samples equal SimpleITK's.

use thiserror::Error;

/// Why a 12-bit JPEG stream was not decoded.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum JpegError {
    #[error("the JPEG stream ends early: {0}")]
    Truncated(String),
    #[error("the JPEG stream is malformed: {0}")]
    Malformed(String),
    #[error("{0} is not read (medxr decodes greyscale sequential 12-bit JPEG)")]
    Unsupported(String),
}

/// One decoded greyscale image, row by row.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decoded {
    pub width: usize,
    pub height: usize,
    pub samples: Vec<u16>,
}

/// The sample precision in a JPEG stream's first frame header, when it is a sequential DCT one
/// (baseline or extended, Huffman coded): the frames [`decode`] is for when it says 12.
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

/// Decode a greyscale 12-bit sequential JPEG whose frame must be `width` x `height` (checked
/// before anything is allocated, so a stream cannot ask for more memory than its caller expects).
pub fn decode(data: &[u8], width: usize, height: usize) -> Result<Decoded, JpegError> {
    let mut markers = Markers::new(data)?;
    let mut quant: [Option<[i64; 64]>; 4] = [None; 4];
    let mut dc: [Option<Huffman>; 4] = [None, None, None, None];
    let mut ac: [Option<Huffman>; 4] = [None, None, None, None];
    let mut restart_interval = 0usize;
    let mut frame: Option<Frame> = None;
    let mut image: Option<Vec<u16>> = None;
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
            SOS => {
                let f = frame
                    .as_ref()
                    .ok_or_else(|| JpegError::Malformed("a scan before the frame header".into()))?;
                if image.is_some() {
                    return Err(JpegError::Malformed(
                        "a second scan of the one component".into(),
                    ));
                }
                let scan = Scan::read(body)?;
                let q = quant[f.quant_table].ok_or_else(|| {
                    JpegError::Malformed(format!(
                        "quantisation table {} is not defined",
                        f.quant_table
                    ))
                })?;
                let dc = dc[scan.dc_table].as_ref().ok_or_else(|| {
                    JpegError::Malformed(format!(
                        "DC Huffman table {} is not defined",
                        scan.dc_table
                    ))
                })?;
                let ac = ac[scan.ac_table].as_ref().ok_or_else(|| {
                    JpegError::Malformed(format!(
                        "AC Huffman table {} is not defined",
                        scan.ac_table
                    ))
                })?;
                let end = markers.position();
                let (pixels, next) = decode_scan(&data[end..], f, &q, dc, ac, restart_interval)?;
                markers.skip_to(end + next);
                image = Some(pixels);
            }
            DNL => {
                return Err(JpegError::Unsupported(
                    "a height given by a DNL marker".into(),
                ));
            }
            EOI => {
                let f = frame.ok_or_else(|| JpegError::Malformed("no frame header".into()))?;
                let pixels = image.ok_or_else(|| JpegError::Malformed("no scan".into()))?;
                return Ok(Decoded {
                    width: f.width,
                    height: f.height,
                    samples: crop(&pixels, &f),
                });
            }
            _ => {}
        }
    }
}

/// The one component's frame: its size and quantisation table.
#[derive(Debug, Clone, Copy)]
struct Frame {
    width: usize,
    height: usize,
    quant_table: usize,
}

impl Frame {
    fn read(body: &[u8]) -> Result<Self, JpegError> {
        let [precision, y0, y1, x0, x1, components, rest @ ..] = body else {
            return Err(JpegError::Truncated("frame header".into()));
        };
        if *precision != 12 {
            return Err(JpegError::Unsupported(format!("{precision}-bit JPEG")));
        }
        if *components != 1 {
            return Err(JpegError::Unsupported(format!(
                "12-bit JPEG of {components} components"
            )));
        }
        let [_id, _sampling, table] = rest else {
            return Err(JpegError::Malformed(
                "a frame header of the wrong length".into(),
            ));
        };
        if *table > 3 {
            return Err(JpegError::Malformed(format!("quantisation table {table}")));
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
        Ok(Self {
            width,
            height,
            quant_table: *table as usize,
        })
    }

    fn blocks_across(&self) -> usize {
        self.width.div_ceil(8)
    }

    fn blocks_down(&self) -> usize {
        self.height.div_ceil(8)
    }
}

struct Scan {
    dc_table: usize,
    ac_table: usize,
}

impl Scan {
    /// The scan's tables. Its spectral selection and successive approximation fields are not
    /// looked at: libjpeg decodes a sequential scan whatever they say (with a warning), and some
    /// encoders wrote 0..0 there (pydicom's `JPEG-lossy.dcm` does).
    fn read(body: &[u8]) -> Result<Self, JpegError> {
        let [1, _component, tables, _ss, _se, _approximation] = body else {
            return Err(JpegError::Malformed(
                "a scan header that is not one component's".into(),
            ));
        };
        let (dc_table, ac_table) = ((tables >> 4) as usize, (tables & 15) as usize);
        if dc_table > 3 || ac_table > 3 {
            return Err(JpegError::Malformed(format!(
                "Huffman tables {dc_table}/{ac_table}"
            )));
        }
        Ok(Self { dc_table, ac_table })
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

/// Decode one scan of the one component into its blocks' samples (whole blocks, so rows of
/// `blocks_across * 8`); returns them and where the scan's data ends in `data`.
fn decode_scan(
    data: &[u8],
    frame: &Frame,
    quant: &[i64; 64],
    dc: &Huffman,
    ac: &Huffman,
    restart_interval: usize,
) -> Result<(Vec<u16>, usize), JpegError> {
    let (across, down) = (frame.blocks_across(), frame.blocks_down());
    let blocks = across * down;
    // Each block takes two bits at least (a DC and an end-of-block code): refuse a frame the data
    // cannot fill before allocating its samples.
    if blocks / 4 > data.len() + 1 {
        return Err(JpegError::Truncated(format!(
            "{} bytes of data for {blocks} blocks",
            data.len()
        )));
    }
    let stride = across * 8;
    let mut samples = vec![0u16; blocks * 64];
    let mut bits = Bits::new(data);
    let mut predictor = 0i32;
    for mcu in 0..blocks {
        if restart_interval > 0 && mcu > 0 && mcu % restart_interval == 0 {
            bits.restart(mcu / restart_interval - 1, mcu)?;
            predictor = 0;
        }
        let mut coefficients = [0i16; 64];
        let category = bits.decode(dc)? as u32;
        predictor = predictor.wrapping_add(bits.signed(category));
        // libjpeg keeps coefficients in 16 bits.
        coefficients[0] = predictor as i16;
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
                "the data stops in block {mcu} of {blocks}"
            )));
        }
        let (bx, by) = (mcu % across, mcu / across);
        let at = by * 8 * stride + bx * 8;
        inverse_dct(&coefficients, quant, &mut samples[at..], stride);
    }
    let end = bits.next_marker(bits.at.min(data.len()));
    Ok((samples, end))
}

/// The frame's samples out of the whole blocks decoded.
fn crop(blocks: &[u16], frame: &Frame) -> Vec<u16> {
    let stride = frame.blocks_across() * 8;
    blocks
        .chunks_exact(stride)
        .take(frame.height)
        .flat_map(|row| &row[..frame.width])
        .copied()
        .collect()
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
/// libjpeg's extra precision between the passes for 12-bit samples (2 for 8-bit).
const PASS1_BITS: u32 = 1;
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

/// libjpeg's post-IDCT range limit for 12-bit samples: the result is taken modulo 4 x 4096 and
/// mapped through its table (centred at 2048, clamped to 0..4095 over the range real data gives).
fn range_limit(x: i64) -> u16 {
    let i = (x as i32 & 16383) as u16;
    match i {
        0..2048 => 2048 + i,
        2048..8192 => 4095,
        8192..14336 => 0,
        _ => i - 14336,
    }
}

/// Dequantise and inverse-transform one block into `out` (rows `stride` apart), as libjpeg's
/// `jpeg_idct_islow` does for 12-bit samples, column pass first.
fn inverse_dct(coefficients: &[i16; 64], quant: &[i64; 64], out: &mut [u16], stride: usize) {
    let mut workspace = [0i64; 64];
    for column in 0..8 {
        let c = |row: usize| coefficients[row * 8 + column] as i64 * quant[row * 8 + column];
        if (1..8).all(|row| coefficients[row * 8 + column] == 0) {
            let dc = c(0) << PASS1_BITS;
            for row in 0..8 {
                workspace[row * 8 + column] = dc as i32 as i64;
            }
            continue;
        }
        let result = idct_1d(std::array::from_fn(c));
        for (row, value) in result.into_iter().enumerate() {
            // The workspace is an int array in libjpeg.
            workspace[row * 8 + column] = descale(value, CONST_BITS - PASS1_BITS) as i32 as i64;
        }
    }
    for row in 0..8 {
        let w: [i64; 8] = std::array::from_fn(|k| workspace[row * 8 + k]);
        let line = &mut out[row * stride..row * stride + 8];
        if w[1..].iter().all(|&v| v == 0) {
            line.fill(range_limit(descale(w[0], PASS1_BITS + 3)));
            continue;
        }
        for (o, value) in line.iter_mut().zip(idct_1d(w)) {
            *o = range_limit(descale(value, CONST_BITS + PASS1_BITS + 3));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The JPEG stream of a fixture: 131x97, a restart marker every three blocks.
    fn restarts_stream() -> Vec<u8> {
        let file = include_bytes!("../tests/fixtures/jpeg12/ct-restarts.dcm");
        let start = file
            .windows(3)
            .position(|w| w == [0xFF, 0xD8, 0xFF])
            .unwrap();
        let end = file.windows(2).rposition(|w| w == [0xFF, 0xD9]).unwrap() + 2;
        file[start..end].to_vec()
    }

    #[test]
    fn the_fixture_decodes_and_says_it_is_12_bit() {
        let stream = restarts_stream();
        assert_eq!(sequential_precision(&stream), Some(12));
        let image = decode(&stream, 131, 97).unwrap();
        assert_eq!(
            (image.width, image.height, image.samples.len()),
            (131, 97, 131 * 97)
        );
    }

    #[test]
    fn a_stream_cut_short_is_refused_in_the_block_where_it_stops() {
        let stream = restarts_stream();
        let error = decode(&stream[..stream.len() / 2], 131, 97).unwrap_err();
        assert!(
            matches!(&error, JpegError::Truncated(text) | JpegError::Malformed(text) if text.contains("block")),
            "{error}"
        );
    }

    #[test]
    fn a_frame_of_another_size_than_the_images_is_refused_before_decoding() {
        let error = decode(&restarts_stream(), 130, 97).unwrap_err();
        assert_eq!(
            error.to_string(),
            "the JPEG stream is malformed: the frame is 131x97, the image 130x97"
        );
    }

    #[test]
    fn progressive_and_colour_frames_are_refused_by_name() {
        let mut stream = restarts_stream();
        let sof = stream.windows(2).position(|w| w == [0xFF, SOF1]).unwrap();
        stream[sof + 1] = 0xC2;
        assert_eq!(sequential_precision(&stream), None);
        assert_eq!(
            decode(&stream, 131, 97).unwrap_err().to_string(),
            "progressive JPEG is not read (medxr decodes greyscale sequential 12-bit JPEG)"
        );
        let mut stream = restarts_stream();
        stream[sof + 9] = 3;
        assert_eq!(
            decode(&stream, 131, 97).unwrap_err().to_string(),
            "12-bit JPEG of 3 components is not read (medxr decodes greyscale sequential 12-bit JPEG)"
        );
    }

    #[test]
    fn a_missing_restart_marker_is_refused_with_the_block_it_should_precede() {
        let mut stream = restarts_stream();
        let rst = stream.windows(2).position(|w| w == [0xFF, 0xD0]).unwrap();
        // Overwrite the marker with a stuffed 0xFF and a zero byte: data, no marker.
        stream[rst + 1] = 0x00;
        assert_eq!(
            decode(&stream, 131, 97).unwrap_err().to_string(),
            "the JPEG stream is malformed: no restart marker 0 before block 3"
        );
    }

    #[test]
    fn the_range_limit_is_libjpegs_table() {
        assert_eq!(range_limit(0), 2048);
        assert_eq!(range_limit(2047), 4095);
        assert_eq!(range_limit(2048), 4095);
        assert_eq!(range_limit(-1), 2047);
        assert_eq!(range_limit(-2048), 0);
        assert_eq!(range_limit(-2049), 0);
        // Far out of range it wraps as libjpeg's table does.
        assert_eq!(range_limit(16384), 2048);
    }
}
