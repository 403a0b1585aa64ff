//! A student's end: joins with the code, checks the host's proof, follows the class's state and
//! sends answers; fetches the lesson's data files it lacks, checked by hash.

use crate::ClassroomError;
use crate::code::{self, Role};
use crate::host::error_line;
use crate::protocol::{
    self, ClassState, DataFile, FrameError, MAX_HOST_FRAME, PROTOCOL, Pointer, ToHost, ToStudent,
    Welcome,
};
use medxr_lessons::Answer;
use medxr_lessons::player::Graded;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::sync::mpsc as channel;

/// How long joining may take before the student gives up.
const JOIN_TIMEOUT: Duration = Duration::from_secs(10);
/// The largest data file a student takes from a host.
const MAX_DATA_FILE: u64 = 16 << 30;

#[derive(Clone, Debug)]
pub struct JoinOptions {
    /// `HOST:PORT`.
    pub address: String,
    pub code: String,
    pub name: String,
    /// The certificate fingerprint the teacher shows, when the student was given it.
    pub pinned: Option<String>,
    /// This student's seat secret ([`code::new_seat_secret`]), kept to rejoin after a crash.
    pub seat: String,
}

#[derive(Clone, Debug, PartialEq)]
pub enum StudentEvent {
    /// The class moved on (or the teacher changed the view); `received_unix_ns` is when it came.
    State {
        state: ClassState,
        received_unix_ns: u64,
    },
    Pointer(Pointer),
    Graded(Graded),
    NotTaken {
        step: usize,
        reason: String,
    },
    Ended {
        message: String,
    },
    /// The connection broke without the host ending the session.
    Lost {
        reason: String,
    },
}

pub struct Student {
    address: String,
    connection: quinn::Connection,
    endpoint: quinn::Endpoint,
    outgoing: channel::Sender<ToHost>,
    // Behind a lock so a Student can be shared (the viewer keeps it as a resource).
    events: std::sync::Mutex<mpsc::Receiver<StudentEvent>>,
    /// The lesson's text, its data files and the state and answers at joining.
    pub welcome: Welcome,
    pub fingerprint: String,
}

impl std::fmt::Debug for Student {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Student")
            .field("address", &self.address)
            .field("fingerprint", &self.fingerprint)
            .finish_non_exhaustive()
    }
}

impl Student {
    /// Join a session: connect, prove the code, and check the host's proof.
    pub fn join(options: &JoinOptions) -> Result<Self, ClassroomError> {
        let runtime = crate::runtime();
        runtime.block_on(async {
            tokio::time::timeout(JOIN_TIMEOUT, join(options))
                .await
                .map_err(|_| ClassroomError::Timeout {
                    address: options.address.clone(),
                    seconds: JOIN_TIMEOUT.as_secs(),
                })?
        })
    }

    /// Send an answer to step `step` (from 0); its grade comes back as an event.
    pub fn answer(&self, step: usize, answer: Answer) -> Result<(), ClassroomError> {
        self.send(ToHost::Answer { step, answer })
    }

    fn send(&self, message: ToHost) -> Result<(), ClassroomError> {
        self.outgoing
            .blocking_send(message)
            .map_err(|_| ClassroomError::Refused {
                address: self.address.clone(),
                reason: "the session has ended".into(),
            })
    }

    pub fn events(&self) -> Vec<StudentEvent> {
        self.events
            .lock()
            .expect("events lock")
            .try_iter()
            .collect()
    }

    /// Wait up to `timeout` for the next event.
    pub fn next_event(&self, timeout: Duration) -> Option<StudentEvent> {
        self.events
            .lock()
            .expect("events lock")
            .recv_timeout(timeout)
            .ok()
    }

    /// The lesson's data files in `folder`: those already there with the right hash are kept,
    /// the others fetched from the host and checked. Returns each file's local path, in the
    /// welcome's order.
    pub fn dataset_in(&self, folder: &Path) -> Result<Vec<PathBuf>, ClassroomError> {
        let mut paths = Vec::new();
        for file in &self.welcome.dataset {
            let path = local_path(folder, file)?;
            if !has(&path, file) {
                crate::runtime().block_on(fetch(&self.connection, &self.address, file, &path))?;
            }
            paths.push(path);
        }
        Ok(paths)
    }

    /// Leave the session (the host's table shows the student as gone).
    pub fn leave(self) {
        self.connection.close(0u32.into(), b"left");
        let endpoint = self.endpoint.clone();
        crate::runtime().block_on(async move {
            let _ = tokio::time::timeout(Duration::from_secs(1), endpoint.wait_idle()).await;
        });
    }
}

fn local_path(folder: &Path, file: &DataFile) -> Result<PathBuf, ClassroomError> {
    protocol::data_file_path(folder, file).map_err(|reason| ClassroomError::Data {
        file: file.name.clone(),
        reason,
    })
}

fn has(path: &Path, file: &DataFile) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.len() == file.bytes)
        && std::fs::read(path).is_ok_and(|bytes| code::sha256_hex(&bytes) == file.sha256)
}

async fn fetch(
    connection: &quinn::Connection,
    address: &str,
    file: &DataFile,
    path: &Path,
) -> Result<(), ClassroomError> {
    let data_error = |reason: String| ClassroomError::Data {
        file: file.name.clone(),
        reason,
    };
    if file.bytes > MAX_DATA_FILE {
        return Err(data_error(format!(
            "{} bytes is more than a student takes ({MAX_DATA_FILE})",
            file.bytes
        )));
    }
    let (mut send, mut recv) =
        connection
            .open_bi()
            .await
            .map_err(|source| ClassroomError::Connection {
                address: address.to_string(),
                source,
            })?;
    protocol::write_frame(
        &mut send,
        &ToHost::Fetch {
            file: file.name.clone(),
        },
    )
    .await
    .map_err(|source| ClassroomError::Frame {
        address: address.to_string(),
        source,
    })?;
    let _ = send.finish();
    let folder = path.parent().expect("a file inside its hash's folder");
    let io = |what: &'static str| {
        move |source| ClassroomError::Io {
            path: path.to_path_buf(),
            what,
            source,
        }
    };
    tokio::fs::create_dir_all(folder)
        .await
        .map_err(io("cannot create the folder"))?;
    let partial = path.with_extension("partial");
    let mut out = tokio::fs::File::create(&partial)
        .await
        .map_err(io("cannot write"))?;
    let mut digest = ring::digest::Context::new(&ring::digest::SHA256);
    let mut received = 0u64;
    loop {
        let chunk = recv
            .read_chunk(1 << 20, true)
            .await
            .map_err(|e| data_error(format!("the host stopped sending it ({e})")))?;
        let Some(chunk) = chunk else { break };
        received += chunk.bytes.len() as u64;
        if received > file.bytes {
            return Err(data_error(format!(
                "the host sent more than its {} bytes",
                file.bytes
            )));
        }
        digest.update(&chunk.bytes);
        out.write_all(&chunk.bytes)
            .await
            .map_err(io("cannot write"))?;
    }
    out.flush().await.map_err(io("cannot write"))?;
    drop(out);
    let sha = code::hex(digest.finish().as_ref());
    if received != file.bytes || sha != file.sha256 {
        let _ = tokio::fs::remove_file(&partial).await;
        return Err(data_error(format!(
            "the host sent {received} bytes whose SHA-256 is not the lesson's"
        )));
    }
    tokio::fs::rename(&partial, path)
        .await
        .map_err(io("cannot write"))
}

/// Why the connection closed, in words: the host's own reason, or what became of the link (a host
/// whose machine or medxr stopped is silent until the idle timeout).
fn closed_because(connection: &quinn::Connection) -> Option<String> {
    Some(match connection.close_reason()? {
        quinn::ConnectionError::ApplicationClosed(close) => {
            String::from_utf8_lossy(&close.reason).into_owned()
        }
        quinn::ConnectionError::TimedOut => format!(
            "the teacher's medxr stopped answering ({} s without a word)",
            crate::tls::IDLE_TIMEOUT.as_secs()
        ),
        other => other.to_string(),
    })
}

async fn join(options: &JoinOptions) -> Result<Student, ClassroomError> {
    let address = options.address.clone();
    let remote: SocketAddr = tokio::net::lookup_host(&address)
        .await
        .map_err(|e| ClassroomError::Address {
            address: address.clone(),
            source: Some(e),
        })?
        .next()
        .ok_or_else(|| ClassroomError::Address {
            address: address.clone(),
            source: None,
        })?;
    let local: SocketAddr = if remote.is_ipv4() {
        ([0, 0, 0, 0], 0).into()
    } else {
        (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
    };
    let mut endpoint = quinn::Endpoint::client(local).map_err(|source| ClassroomError::Bind {
        address: local,
        source,
    })?;
    endpoint.set_default_client_config(crate::tls::client_config(options.pinned.clone())?);
    let connection = endpoint
        .connect(remote, protocol::SERVER_NAME)
        .map_err(|source| ClassroomError::Connect {
            address: address.clone(),
            source,
        })?
        .await
        .map_err(|source| ClassroomError::Connection {
            address: address.clone(),
            source,
        })?;
    let fingerprint =
        crate::tls::peer_fingerprint(&connection).ok_or_else(|| ClassroomError::HostNotProven {
            address: address.clone(),
        })?;
    let frame_error = |source: FrameError| ClassroomError::Frame {
        address: address.clone(),
        source,
    };
    let (mut send, mut recv) =
        connection
            .open_bi()
            .await
            .map_err(|source| ClassroomError::Connection {
                address: address.clone(),
                source,
            })?;
    let hello = ToHost::Hello {
        protocol: PROTOCOL,
        name: options.name.clone(),
        proof: code::proof(&options.code, Role::Student, &fingerprint),
        seat: options.seat.clone(),
    };
    protocol::write_frame(&mut send, &hello)
        .await
        .map_err(frame_error)?;
    let first: Result<ToStudent, FrameError> =
        protocol::read_frame(&mut recv, MAX_HOST_FRAME).await;
    let welcome = match first {
        Ok(ToStudent::Welcome(welcome)) => *welcome,
        Ok(ToStudent::Refused { reason }) => {
            return Err(ClassroomError::Refused { address, reason });
        }
        Ok(_) => {
            return Err(ClassroomError::Refused {
                address,
                reason: "the host's first message was not a welcome".into(),
            });
        }
        // A host that closes without a word refused us before the stream (a wrong code is
        // answered in words; this is a crashed or foreign host).
        Err(FrameError::Ended | FrameError::Read(_)) => {
            let reason =
                closed_because(&connection).unwrap_or_else(|| "the host closed the session".into());
            return Err(ClassroomError::Refused { address, reason });
        }
        Err(e) => return Err(frame_error(e)),
    };
    if !code::verify(&options.code, Role::Host, &fingerprint, &welcome.proof) {
        connection.close(1u32.into(), b"the host did not prove the code");
        return Err(ClassroomError::HostNotProven { address });
    }
    let (events_tx, events) = mpsc::channel();
    let (outgoing, mut outgoing_rx) = channel::channel::<ToHost>(64);
    tokio::spawn(async move {
        while let Some(message) = outgoing_rx.recv().await {
            if protocol::write_frame(&mut send, &message).await.is_err() {
                break;
            }
        }
    });
    let reader_events = events_tx.clone();
    let reader_connection = connection.clone();
    tokio::spawn(async move {
        let mut newest = 0u64;
        loop {
            let message =
                match protocol::read_frame::<_, ToStudent>(&mut recv, MAX_HOST_FRAME).await {
                    Ok(m) => m,
                    Err(e) => {
                        if let Some(quinn::ConnectionError::LocallyClosed) =
                            reader_connection.close_reason()
                        {
                            break;
                        }
                        let reason =
                            closed_because(&reader_connection).unwrap_or_else(|| error_line(&e));
                        let _ = reader_events.send(StudentEvent::Lost { reason });
                        break;
                    }
                };
            let event = match message {
                ToStudent::State(state) => {
                    if state.revision <= newest {
                        continue;
                    }
                    newest = state.revision;
                    StudentEvent::State {
                        state,
                        received_unix_ns: protocol::unix_ns_now(),
                    }
                }
                ToStudent::Graded(g) => StudentEvent::Graded(g),
                ToStudent::NotTaken { step, reason } => StudentEvent::NotTaken { step, reason },
                ToStudent::Ended { message } => {
                    let _ = reader_events.send(StudentEvent::Ended { message });
                    reader_connection.close(0u32.into(), b"the session ended");
                    break;
                }
                ToStudent::Welcome(_) | ToStudent::Refused { .. } => continue,
            };
            if reader_events.send(event).is_err() {
                break;
            }
        }
    });
    let datagram_connection = connection.clone();
    tokio::spawn(async move {
        let mut newest = 0u64;
        while let Ok(bytes) = datagram_connection.read_datagram().await {
            // A datagram that is not a pointer is ignored, as a lost one would be.
            if let Ok(pointer) = serde_json::from_slice::<Pointer>(&bytes)
                && pointer.sequence > newest
            {
                newest = pointer.sequence;
                if events_tx.send(StudentEvent::Pointer(pointer)).is_err() {
                    break;
                }
            }
        }
    });
    Ok(Student {
        address,
        connection,
        endpoint,
        outgoing,
        events: std::sync::Mutex::new(events),
        welcome,
        fingerprint,
    })
}
