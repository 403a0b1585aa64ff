use crate::protocol::FrameError;
use std::net::SocketAddr;
use std::path::PathBuf;

/// What can go wrong hosting or joining a session; each names the address or file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum ClassroomError {
    #[error("TLS: {what}")]
    Tls {
        what: &'static str,
        #[source]
        source: rustls::Error,
    },
    #[error("cannot make the session's certificate: {0}")]
    Certificate(String),
    #[error("cannot listen on {address}")]
    Bind {
        address: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("{address}: not an address to join (HOST:PORT)")]
    Address {
        address: String,
        #[source]
        source: Option<std::io::Error>,
    },
    #[error("cannot reach {address}")]
    Connect {
        address: String,
        #[source]
        source: quinn::ConnectError,
    },
    #[error("the connection to {address} failed")]
    Connection {
        address: String,
        #[source]
        source: quinn::ConnectionError,
    },
    #[error("{address}: the session went wrong")]
    Frame {
        address: String,
        #[source]
        source: FrameError,
    },
    #[error("{address}: refused: {reason}")]
    Refused { address: String, reason: String },
    #[error(
        "{address}: the host did not prove the session code (a wrong address or code, or a machine in between)"
    )]
    HostNotProven { address: String },
    #[error("{address}: no answer within {seconds} s")]
    Timeout { address: String, seconds: u64 },
    #[error("{}: the class's results are written as .json or .csv", .0.display())]
    ResultsFormat(PathBuf),
    #[error("{file}: {reason}")]
    Data { file: String, reason: String },
    #[error("{}: {what}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
}
