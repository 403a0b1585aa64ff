//! Classroom sessions: a teacher hosts a lesson, students join with the session code and follow
//! the teacher's step, camera, highlights, annotations and pointer; their answers are graded at
//! the host into a live table and the class's results. QUIC (quinn) over TLS 1.3 with a
//! certificate the host makes for the session; the code authenticates both ends (see `code`).
//! Plain Rust: the app's viewer and command line drive a [`Host`] or a [`Student`].

pub mod code;
mod error;
pub mod host;
pub mod protocol;
pub mod student;
pub mod tls;

pub use error::ClassroomError;
pub use host::{ClassResults, Host, HostEvent, HostOptions, LessonSource, Seat, error_line};
pub use student::{JoinOptions, Student, StudentEvent};

/// The runtime every session of this process runs on (two threads: sessions wait on the network).
pub(crate) fn runtime() -> &'static tokio::runtime::Runtime {
    static RUNTIME: std::sync::OnceLock<tokio::runtime::Runtime> = std::sync::OnceLock::new();
    RUNTIME.get_or_init(|| {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("medxr-classroom")
            .enable_all()
            .build()
            .expect("a tokio runtime starts")
    })
}
