//! What host and students say to each other. Each student has one QUIC bidirectional stream of
//! frames (a 4-byte big-endian length, then one JSON message); the teacher's pointer goes as
//! datagrams (lost ones are replaced by the next); a data file goes on a stream of its own.

use medxr_lessons::format::{Annotation, Camera};
use medxr_lessons::player::{Answer, Graded};
use serde::{Deserialize, Serialize};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

/// Bumped when a message changes shape; a student of another version is refused by name.
pub const PROTOCOL: u32 = 1;
/// The TLS application protocol both ends ask for.
pub const ALPN: &[u8] = b"medxr-classroom/1";
/// The name the host's certificate is issued to and the student asks for.
pub const SERVER_NAME: &str = "medxr-classroom";
/// A student's messages are small (a name, an answer): anything longer is malformed.
pub const MAX_STUDENT_FRAME: usize = 16 * 1024;
/// The host's welcome carries the lesson's text.
pub const MAX_HOST_FRAME: usize = 1024 * 1024;
/// The longest name a student may give.
pub const MAX_NAME_CHARS: usize = 64;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ToHost {
    /// The first message: who joins, and the proof that they have the code.
    Hello {
        protocol: u32,
        name: String,
        proof: String,
        /// The student's secret for their seat: a rejoin with it takes the seat back while the
        /// old connection still looks alive; another with the same name is refused then.
        seat: String,
    },
    /// An answer to the current step's question.
    Answer { step: usize, answer: Answer },
    /// Ask for a data file of the lesson by its name in the welcome (sent on its own stream).
    Fetch { file: String },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ToStudent {
    Welcome(Box<Welcome>),
    /// What the teacher shows now (replaces the last state).
    State(ClassState),
    /// The grade of an answer the student gave.
    Graded(Graded),
    /// An answer that was not taken (another step, a step without a question, too many).
    NotTaken {
        step: usize,
        reason: String,
    },
    /// The session is over; the connection closes after this.
    Ended {
        message: String,
    },
    /// Why the student was not let in.
    Refused {
        reason: String,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Welcome {
    /// The host's proof of the code.
    pub proof: String,
    /// The lesson file's text, as the teacher's medxr read it.
    pub lesson: String,
    /// The files the lesson's dataset names, by hash (none for the embedded phantom).
    pub dataset: Vec<DataFile>,
    pub state: ClassState,
    /// This student's answers so far (a student who rejoins sees them again).
    pub answers: Vec<Graded>,
}

/// A file of the lesson's dataset: its name in the lesson, size and SHA-256 (lower-case hex).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataFile {
    pub name: String,
    pub bytes: u64,
    pub sha256: String,
}

/// The teacher's state that every student follows.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassState {
    /// Grows with every change, so a student keeps the newest.
    pub revision: u64,
    pub step: usize,
    /// Where the teacher has placed the scene, when it differs from the step's own camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<Camera>,
    /// Structures the teacher highlights beyond the step's own.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub highlight: Vec<String>,
    /// The teacher's own annotations beside the step's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub annotations: Vec<Annotation>,
    /// The host's clock (Unix nanoseconds) when the state changed: students on one machine, as
    /// in the benchmark, measure how long it took to reach them.
    pub changed_unix_ns: u64,
}

/// The teacher's pointer ray (LPS mm and a unit direction), sent as a datagram.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pointer {
    pub sequence: u64,
    pub origin: [f64; 3],
    pub direction: [f64; 3],
}

/// Why a frame could not be read.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error("the stream ended")]
    Ended,
    #[error("a frame of {bytes} bytes is longer than the {limit} allowed")]
    TooLong { bytes: usize, limit: usize },
    #[error("reading the stream failed")]
    Read(#[source] std::io::Error),
    #[error("writing the stream failed")]
    Write(#[source] std::io::Error),
    #[error("not a message of this protocol: {0}")]
    Malformed(#[source] serde_json::Error),
}

pub async fn write_frame<W: AsyncWrite + Unpin, M: Serialize>(
    stream: &mut W,
    message: &M,
) -> Result<(), FrameError> {
    let body = serde_json::to_vec(message).expect("messages serialise");
    let mut frame = Vec::with_capacity(body.len() + 4);
    frame.extend_from_slice(&(body.len() as u32).to_be_bytes());
    frame.extend_from_slice(&body);
    stream.write_all(&frame).await.map_err(FrameError::Write)
}

/// The next frame's bytes, refused before reading when longer than `limit`.
pub async fn read_frame_bytes<R: AsyncRead + Unpin>(
    stream: &mut R,
    limit: usize,
) -> Result<Vec<u8>, FrameError> {
    let mut length = [0u8; 4];
    match stream.read_exact(&mut length).await {
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Err(FrameError::Ended),
        Err(e) => return Err(FrameError::Read(e)),
    }
    let bytes = frame_length(length, limit)?;
    let mut body = vec![0u8; bytes];
    stream
        .read_exact(&mut body)
        .await
        .map_err(FrameError::Read)?;
    Ok(body)
}

pub async fn read_frame<R: AsyncRead + Unpin, M: for<'de> Deserialize<'de>>(
    stream: &mut R,
    limit: usize,
) -> Result<M, FrameError> {
    decode(&read_frame_bytes(stream, limit).await?)
}

/// The body's length from a frame's 4-byte header, refused when longer than `limit`.
pub fn frame_length(header: [u8; 4], limit: usize) -> Result<usize, FrameError> {
    let bytes = u32::from_be_bytes(header) as usize;
    if bytes > limit {
        return Err(FrameError::TooLong { bytes, limit });
    }
    Ok(bytes)
}

/// A frame's body as a message.
pub fn decode<M: for<'de> Deserialize<'de>>(body: &[u8]) -> Result<M, FrameError> {
    serde_json::from_slice(body).map_err(FrameError::Malformed)
}

/// Where a student keeps a data file the host offers: `folder/SHA256/NAME`, so two lessons'
/// files of one name never meet. Only the name's last part is used (a host cannot write
/// outside `folder`), and the hash must be one.
pub fn data_file_path(
    folder: &std::path::Path,
    file: &DataFile,
) -> Result<std::path::PathBuf, String> {
    let base = std::path::Path::new(&file.name)
        .file_name()
        .filter(|n| *n != "." && *n != "..")
        .ok_or("not a file name")?;
    if file.sha256.len() != 64 || !file.sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err("the host gave no SHA-256 for it".into());
    }
    Ok(folder.join(file.sha256.to_ascii_lowercase()).join(base))
}

/// The longest seat secret a student may give.
pub const MAX_SEAT_CHARS: usize = 128;

/// A student's name as the host keeps it: trimmed, 1 to 64 characters, no control characters.
pub fn valid_name(name: &str) -> Result<String, String> {
    let name = name.trim();
    if name.is_empty() {
        return Err("the name is empty".into());
    }
    if name.chars().count() > MAX_NAME_CHARS {
        return Err(format!(
            "the name is longer than {MAX_NAME_CHARS} characters"
        ));
    }
    if name.chars().any(char::is_control) {
        return Err("the name holds control characters".into());
    }
    Ok(name.to_string())
}

pub fn unix_ns_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn frames_read_back_and_long_ones_are_refused_before_reading() {
        let mut buffer = Vec::new();
        let message = ToHost::Answer {
            step: 3,
            answer: Answer::Choice(1),
        };
        write_frame(&mut buffer, &message).await.unwrap();
        let back: ToHost = read_frame(&mut buffer.as_slice(), MAX_STUDENT_FRAME)
            .await
            .unwrap();
        assert_eq!(back, message);

        let mut long = (1u32 << 30).to_be_bytes().to_vec();
        long.extend_from_slice(b"{}");
        let err = read_frame::<_, ToHost>(&mut long.as_slice(), MAX_STUDENT_FRAME)
            .await
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "a frame of 1073741824 bytes is longer than the 16384 allowed"
        );

        let mut garbage = 5u32.to_be_bytes().to_vec();
        garbage.extend_from_slice(b"hello");
        let err = read_frame::<_, ToHost>(&mut garbage.as_slice(), MAX_STUDENT_FRAME)
            .await
            .unwrap_err();
        assert!(
            err.to_string()
                .starts_with("not a message of this protocol")
        );
    }

    #[test]
    fn data_files_stay_in_their_folder() {
        let file = |name: &str| DataFile {
            name: name.into(),
            bytes: 1,
            sha256: "ab".repeat(32),
        };
        let folder = std::path::Path::new("/cache");
        assert_eq!(
            data_file_path(folder, &file("../../etc/ct.nrrd")).unwrap(),
            folder.join("ab".repeat(32)).join("ct.nrrd")
        );
        assert!(data_file_path(folder, &file("..")).is_err());
        assert!(data_file_path(folder, &file("/")).is_err());
        let mut no_hash = file("ct.nrrd");
        no_hash.sha256 = "../x".into();
        assert!(data_file_path(folder, &no_hash).is_err());
    }

    #[test]
    fn names_are_bounded() {
        assert_eq!(valid_name("  Ada ").unwrap(), "Ada");
        assert!(valid_name("").is_err());
        assert!(valid_name("a\u{7}b").is_err());
        assert!(valid_name(&"x".repeat(65)).is_err());
    }
}
