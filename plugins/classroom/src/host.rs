//! The teacher's end: listens, lets in students with the code, sends them the lesson and every
//! change of the class's state, grades their answers and keeps the table.

use crate::ClassroomError;
use crate::code::{self, Role};
use crate::protocol::{
    self, ClassState, DataFile, FrameError, MAX_STUDENT_FRAME, PROTOCOL, Pointer, ToHost,
    ToStudent, Welcome,
};
use medxr_lessons::format::{Annotation, Camera, Lesson};
use medxr_lessons::player::{Anatomy, Graded, Results, utc_timestamp};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc as channel, watch};

/// How long a joiner has to say hello before it is dropped.
const HELLO_TIMEOUT: Duration = Duration::from_secs(5);
/// Each student's messages: a burst of 40, then 20 a second; beyond that they are not taken.
const BURST: f64 = 40.0;
const PER_SECOND: f64 = 20.0;
/// A student whose messages are refused this many times in a row is flooding and is dropped.
const FLOOD: u32 = 200;

#[derive(Clone, Debug)]
pub struct HostOptions {
    pub bind: SocketAddr,
    /// Students let in at once; a joiner beyond it is refused.
    pub max_students: usize,
}

impl Default for HostOptions {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([0, 0, 0, 0], 47470)),
            max_students: 200,
        }
    }
}

/// The lesson as the host serves it: its text (sent to joiners), parsed, and its data files.
pub struct LessonSource {
    pub text: String,
    pub lesson: Lesson,
    /// The dataset's files: their names in the lesson and where the host reads them.
    pub files: Vec<(String, PathBuf)>,
}

/// A line for the teacher's log.
#[derive(Clone, Debug, PartialEq)]
pub enum HostEvent {
    Joined {
        name: String,
        rejoined: bool,
    },
    Left {
        name: String,
        reason: String,
    },
    Answered {
        name: String,
        graded: Graded,
    },
    /// A joiner not let in, or a student dropped for what it sent.
    Refused {
        peer: SocketAddr,
        reason: String,
    },
    Sent {
        name: String,
        file: String,
    },
}

impl std::fmt::Display for HostEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Joined { name, rejoined } => {
                write!(
                    f,
                    "{name} {}",
                    if *rejoined { "rejoined" } else { "joined" }
                )
            }
            Self::Left { name, reason } => write!(f, "{name} left: {reason}"),
            Self::Answered { name, graded } => write!(
                f,
                "{name} answered step {}: {} ({})",
                graded.step + 1,
                if graded.correct { "right" } else { "wrong" },
                graded.feedback
            ),
            Self::Refused { peer, reason } => write!(f, "refused {peer}: {reason}"),
            Self::Sent { name, file } => write!(f, "sent {file} to {name}"),
        }
    }
}

/// One row of the live table: a student, whether connected, and their graded answers by step.
#[derive(Clone, Debug, PartialEq)]
pub struct Seat {
    pub name: String,
    pub connected: bool,
    /// The step the student last received.
    pub step: usize,
    pub answers: BTreeMap<usize, Graded>,
}

/// The class's results: each student's as the desktop player saves one student's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassResults {
    pub lesson: String,
    pub when: String,
    pub students: Vec<Results>,
}

impl ClassResults {
    /// Write the results as `.json` (each student's results) or `.csv` (a row per answer).
    pub fn save(&self, path: &std::path::Path) -> Result<(), ClassroomError> {
        let text = match path.extension().and_then(|e| e.to_str()) {
            Some("json") => serde_json::to_string_pretty(self).expect("results serialise"),
            Some("csv") => self.to_csv(),
            _ => return Err(ClassroomError::ResultsFormat(path.to_path_buf())),
        };
        std::fs::write(path, text).map_err(|source| ClassroomError::Io {
            path: path.to_path_buf(),
            what: "cannot write",
            source,
        })
    }

    /// Whether [`save`](Self::save) writes `path`'s format.
    pub fn check_format(path: &std::path::Path) -> Result<(), ClassroomError> {
        match path.extension().and_then(|e| e.to_str()) {
            Some("json" | "csv") => Ok(()),
            _ => Err(ClassroomError::ResultsFormat(path.to_path_buf())),
        }
    }

    /// One row per answer: who, step (from 1), the answer as JSON, right or wrong, feedback.
    pub fn to_csv(&self) -> String {
        let mut out = csv::Writer::from_writer(Vec::new());
        out.write_record(["who", "step", "answer", "correct", "feedback"])
            .expect("writing to memory");
        for student in &self.students {
            for g in &student.answers {
                out.write_record([
                    student.who.as_str(),
                    &(g.step + 1).to_string(),
                    &serde_json::to_string(&g.answer).expect("answers serialise"),
                    if g.correct { "true" } else { "false" },
                    &g.feedback,
                ])
                .expect("writing to memory");
            }
        }
        String::from_utf8(out.into_inner().expect("writing to memory")).expect("CSV of UTF-8")
    }
}

struct SeatState {
    seat: Seat,
    /// Which connection holds the seat (a rejoin replaces it).
    connection_id: u64,
    connection: Option<quinn::Connection>,
    personal: Option<channel::Sender<ToStudent>>,
    /// The seat secret of the student who holds it.
    secret: String,
}

struct Shared {
    code: String,
    fingerprint: String,
    lesson: Lesson,
    lesson_text: String,
    dataset: Vec<DataFile>,
    files: HashMap<String, PathBuf>,
    anatomy: Arc<dyn Anatomy + Send + Sync>,
    max_students: usize,
    state: watch::Sender<ClassState>,
    seats: Mutex<BTreeMap<String, SeatState>>,
    next_connection: AtomicU64,
    pointer_sequence: AtomicU64,
    events: mpsc::Sender<HostEvent>,
}

impl Shared {
    fn log(&self, event: HostEvent) {
        let _ = self.events.send(event);
    }
}

/// A running session. Dropping it ends the session for everyone ("the teacher left").
pub struct Host {
    shared: Arc<Shared>,
    endpoint: quinn::Endpoint,
    address: SocketAddr,
    // Behind a lock so a Host can be shared (the viewer keeps it as a resource).
    events: Mutex<mpsc::Receiver<HostEvent>>,
    ended: bool,
}

impl Host {
    /// Start a session on `options.bind`, grading answers against `anatomy`. The dataset's files
    /// are hashed first (students check theirs against the hashes).
    pub fn start(
        options: HostOptions,
        source: LessonSource,
        anatomy: Arc<dyn Anatomy + Send + Sync>,
    ) -> Result<Self, ClassroomError> {
        let mut dataset = Vec::new();
        let mut files = HashMap::new();
        for (name, path) in source.files {
            let bytes = std::fs::read(&path).map_err(|source| ClassroomError::Io {
                path: path.clone(),
                what: "cannot read the lesson's data",
                source,
            })?;
            dataset.push(DataFile {
                name: name.clone(),
                bytes: bytes.len() as u64,
                sha256: code::sha256_hex(&bytes),
            });
            files.insert(name, path);
        }
        let (server, certificate) = crate::tls::server_config()?;
        let runtime = crate::runtime();
        let endpoint = {
            let _entered = runtime.enter();
            quinn::Endpoint::server(server, options.bind).map_err(|source| {
                ClassroomError::Bind {
                    address: options.bind,
                    source,
                }
            })?
        };
        let address = endpoint
            .local_addr()
            .map_err(|source| ClassroomError::Bind {
                address: options.bind,
                source,
            })?;
        let (events_tx, events) = mpsc::channel();
        let shared = Arc::new(Shared {
            code: code::new_code(),
            fingerprint: code::fingerprint(&certificate),
            lesson: source.lesson,
            lesson_text: source.text,
            dataset,
            files,
            anatomy,
            max_students: options.max_students,
            state: watch::Sender::new(ClassState {
                changed_unix_ns: protocol::unix_ns_now(),
                ..ClassState::default()
            }),
            seats: Mutex::new(BTreeMap::new()),
            next_connection: AtomicU64::new(0),
            pointer_sequence: AtomicU64::new(0),
            events: events_tx,
        });
        runtime.spawn(accept(endpoint.clone(), shared.clone()));
        Ok(Self {
            shared,
            endpoint,
            address,
            events: Mutex::new(events),
            ended: false,
        })
    }

    /// The address students join (the bound one: port 0 becomes the port given).
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// The session code to show the class.
    pub fn code(&self) -> &str {
        &self.shared.code
    }

    /// SHA-256 of the session's certificate, for students who pin it.
    pub fn fingerprint(&self) -> &str {
        &self.shared.fingerprint
    }

    pub fn lesson(&self) -> &Lesson {
        &self.shared.lesson
    }

    pub fn state(&self) -> ClassState {
        self.shared.state.borrow().clone()
    }

    /// Show step `step` (from 0, clamped to the lesson) to everyone, with the step's own view.
    pub fn go_to(&self, step: usize) -> usize {
        let last = self.shared.lesson.steps.len().saturating_sub(1);
        let step = step.min(last);
        self.change(|s| {
            s.step = step;
            s.camera = None;
            s.highlight.clear();
            s.annotations.clear();
        });
        step
    }

    /// The teacher's own view on top of the step: where the scene is placed, what is highlighted,
    /// which annotations are added.
    pub fn show(
        &self,
        camera: Option<Camera>,
        highlight: Vec<String>,
        annotations: Vec<Annotation>,
    ) {
        self.change(|s| {
            s.camera = camera;
            s.highlight = highlight;
            s.annotations = annotations;
        });
    }

    fn change(&self, edit: impl FnOnce(&mut ClassState)) {
        self.shared.state.send_modify(|s| {
            edit(s);
            s.revision += 1;
            s.changed_unix_ns = protocol::unix_ns_now();
        });
    }

    /// The teacher's pointer ray, to every connected student (as a datagram: the newest wins).
    pub fn point(&self, origin: [f64; 3], direction: [f64; 3]) {
        let sequence = self.shared.pointer_sequence.fetch_add(1, Ordering::Relaxed) + 1;
        let bytes = serde_json::to_vec(&Pointer {
            sequence,
            origin,
            direction,
        })
        .expect("pointers serialise");
        for seat in self.shared.seats.lock().expect("seats lock").values() {
            if let Some(connection) = &seat.connection {
                // A student whose link cannot take a datagram now misses this one.
                let _ = connection.send_datagram(bytes.clone().into());
            }
        }
    }

    /// What happened since the last call, for the teacher's log.
    pub fn events(&self) -> Vec<HostEvent> {
        self.events
            .lock()
            .expect("events lock")
            .try_iter()
            .collect()
    }

    /// Wait up to `timeout` for the next event.
    pub fn next_event(&self, timeout: Duration) -> Option<HostEvent> {
        self.events
            .lock()
            .expect("events lock")
            .recv_timeout(timeout)
            .ok()
    }

    /// The live table, by name.
    pub fn table(&self) -> Vec<Seat> {
        self.shared
            .seats
            .lock()
            .expect("seats lock")
            .values()
            .map(|s| s.seat.clone())
            .collect()
    }

    /// Every student's graded answers and score, at `unix_seconds`.
    pub fn results(&self, unix_seconds: u64) -> ClassResults {
        let questions = self
            .shared
            .lesson
            .steps
            .iter()
            .filter(|s| s.question.is_some())
            .count();
        ClassResults {
            lesson: self.shared.lesson.title.clone(),
            when: utc_timestamp(unix_seconds),
            students: self
                .table()
                .into_iter()
                .map(|seat| Results {
                    who: seat.name,
                    when: utc_timestamp(unix_seconds),
                    lesson: self.shared.lesson.title.clone(),
                    score: seat.answers.values().filter(|g| g.correct).count(),
                    answers: seat.answers.into_values().collect(),
                    questions,
                })
                .collect(),
        }
    }

    /// End the session for everyone with `message`, waiting briefly for it to reach them.
    pub fn end(mut self, message: &str) {
        self.finish(message);
    }

    fn finish(&mut self, message: &str) {
        if self.ended {
            return;
        }
        self.ended = true;
        let connections: Vec<quinn::Connection> = {
            let seats = self.shared.seats.lock().expect("seats lock");
            for seat in seats.values() {
                if let Some(personal) = &seat.personal {
                    let _ = personal.try_send(ToStudent::Ended {
                        message: message.to_string(),
                    });
                }
            }
            seats
                .values()
                .filter_map(|s| s.connection.clone())
                .collect()
        };
        let endpoint = self.endpoint.clone();
        let reason = message.as_bytes().to_vec();
        crate::runtime().block_on(async move {
            // Each writer finishes its stream after the message; wait for the students to close.
            let closed = async {
                for connection in &connections {
                    connection.closed().await;
                }
            };
            let _ = tokio::time::timeout(Duration::from_secs(2), closed).await;
            endpoint.close(0u32.into(), &reason);
            let _ = tokio::time::timeout(Duration::from_secs(1), endpoint.wait_idle()).await;
        });
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        self.finish("the teacher left");
    }
}

async fn accept(endpoint: quinn::Endpoint, shared: Arc<Shared>) {
    while let Some(incoming) = endpoint.accept().await {
        tokio::spawn(serve(incoming, shared.clone()));
    }
}

/// Why a student's connection ended.
enum Ending {
    Left(String),
    Dropped(String),
}

async fn serve(incoming: quinn::Incoming, shared: Arc<Shared>) {
    let peer = incoming.remote_address();
    let connection = match incoming.await {
        Ok(c) => c,
        Err(e) => {
            shared.log(HostEvent::Refused {
                peer,
                reason: format!("the handshake failed: {e}"),
            });
            return;
        }
    };
    let hello = tokio::time::timeout(HELLO_TIMEOUT, async {
        let (send, mut recv) = connection.accept_bi().await.map_err(|e| e.to_string())?;
        let hello: ToHost = protocol::read_frame(&mut recv, MAX_STUDENT_FRAME)
            .await
            .map_err(|e| error_line(&e))?;
        Ok::<_, String>((send, recv, hello))
    })
    .await;
    let (mut send, recv, hello) = match hello {
        Ok(Ok(opened)) => opened,
        Ok(Err(reason)) => return refuse(&shared, &connection, None, peer, reason).await,
        Err(_) => {
            let reason = format!("no hello within {} s", HELLO_TIMEOUT.as_secs());
            return refuse(&shared, &connection, None, peer, reason).await;
        }
    };
    let (name, secret) = match admit(&shared, &hello) {
        Ok(admitted) => admitted,
        Err(reason) => return refuse(&shared, &connection, Some(&mut send), peer, reason).await,
    };
    let (personal_tx, personal_rx) = channel::channel(16);
    let seated = seat(&shared, &name, &secret, &connection, personal_tx);
    let (connection_id, rejoined, answers) = match seated {
        Ok(seated) => seated,
        Err(reason) => return refuse(&shared, &connection, Some(&mut send), peer, reason).await,
    };
    let mut state = shared.state.subscribe();
    let now = state.borrow_and_update().clone();
    let step = now.step;
    let welcome = ToStudent::Welcome(Box::new(Welcome {
        proof: code::proof(&shared.code, Role::Host, &shared.fingerprint),
        lesson: shared.lesson_text.clone(),
        dataset: shared.dataset.clone(),
        state: now,
        answers,
    }));
    let ending = match protocol::write_frame(&mut send, &welcome).await {
        Ok(()) => {
            set_step(&shared, &name, connection_id, step);
            shared.log(HostEvent::Joined {
                name: name.clone(),
                rejoined,
            });
            let writer = tokio::spawn(write_loop(
                send,
                state,
                personal_rx,
                shared.clone(),
                name.clone(),
                connection_id,
            ));
            let fetches = tokio::spawn(serve_fetches(
                connection.clone(),
                shared.clone(),
                name.clone(),
            ));
            let ending = read_loop(recv, &shared, &name, connection_id).await;
            fetches.abort();
            if let Ending::Dropped(_) = ending {
                writer.abort();
            } else {
                // The writer ends when the connection closes.
                let _ = tokio::time::timeout(Duration::from_secs(3), writer).await;
            }
            ending
        }
        Err(e) => Ending::Left(error_line(&e)),
    };
    let still_seated = {
        let mut seats = shared.seats.lock().expect("seats lock");
        match seats.get_mut(&name) {
            Some(seat) if seat.connection_id == connection_id => {
                seat.seat.connected = false;
                seat.connection = None;
                seat.personal = None;
                true
            }
            _ => false,
        }
    };
    match ending {
        Ending::Dropped(reason) => {
            connection.close(3u32.into(), reason.as_bytes());
            shared.log(HostEvent::Refused {
                peer,
                reason: format!("{name} dropped: {reason}"),
            });
        }
        Ending::Left(reason) if still_seated => shared.log(HostEvent::Left { name, reason }),
        Ending::Left(_) => {}
    }
}

/// Give `name` its seat on this connection: a rejoin with the seat's secret takes it over from
/// the old connection, a gone student's seat is anyone's who gives the name (a new machine), but
/// a seat held now is refused to another secret. The connection's id, whether it is a rejoin,
/// and the answers given so far.
fn seat(
    shared: &Shared,
    name: &str,
    secret: &str,
    connection: &quinn::Connection,
    personal: channel::Sender<ToStudent>,
) -> Result<(u64, bool, Vec<Graded>), String> {
    let mut seats = shared.seats.lock().expect("seats lock");
    if seats.len() >= shared.max_students && !seats.contains_key(name) {
        return Err(format!(
            "the class is full ({} students)",
            shared.max_students
        ));
    }
    let id = shared.next_connection.fetch_add(1, Ordering::Relaxed) + 1;
    let seat = seats.entry(name.to_string()).or_insert_with(|| SeatState {
        seat: Seat {
            name: name.to_string(),
            connected: false,
            step: 0,
            answers: BTreeMap::new(),
        },
        connection_id: 0,
        connection: None,
        personal: None,
        secret: secret.to_string(),
    });
    if seat.seat.connected && seat.secret != secret {
        return Err(format!(
            "{name} is in the class already: join under another name"
        ));
    }
    let rejoined = seat.connection_id != 0;
    if let Some(old) = seat.connection.take() {
        old.close(2u32.into(), b"rejoined from another connection");
    }
    seat.connection_id = id;
    seat.secret = secret.to_string();
    seat.connection = Some(connection.clone());
    seat.personal = Some(personal);
    seat.seat.connected = true;
    Ok((id, rejoined, seat.seat.answers.values().cloned().collect()))
}

/// An error and its causes on one line, as the teacher's log shows them.
pub fn error_line(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// The name a hello is let in under, or why not.
fn admit(shared: &Shared, hello: &ToHost) -> Result<(String, String), String> {
    let ToHost::Hello {
        protocol,
        name,
        proof,
        seat,
    } = hello
    else {
        return Err("the first message was not a hello".into());
    };
    if *protocol != PROTOCOL {
        return Err(format!(
            "protocol {protocol}; this host speaks {PROTOCOL} (update medxr)"
        ));
    }
    if !code::verify(&shared.code, Role::Student, &shared.fingerprint, proof) {
        return Err("wrong session code".into());
    }
    if seat.is_empty()
        || seat.len() > protocol::MAX_SEAT_CHARS
        || !seat.bytes().all(|b| b.is_ascii_graphic())
    {
        return Err("no seat secret".into());
    }
    Ok((protocol::valid_name(name)?, seat.clone()))
}

async fn refuse(
    shared: &Shared,
    connection: &quinn::Connection,
    send: Option<&mut quinn::SendStream>,
    peer: SocketAddr,
    reason: String,
) {
    if let Some(send) = send {
        let refused = ToStudent::Refused {
            reason: reason.clone(),
        };
        if protocol::write_frame(send, &refused).await.is_ok() && send.finish().is_ok() {
            // Let the refusal reach the student before the connection closes.
            let _ = tokio::time::timeout(Duration::from_secs(1), send.stopped()).await;
        }
    }
    connection.close(1u32.into(), reason.as_bytes());
    shared.log(HostEvent::Refused { peer, reason });
}

fn set_step(shared: &Shared, name: &str, connection_id: u64, step: usize) {
    if let Some(seat) = shared.seats.lock().expect("seats lock").get_mut(name)
        && seat.connection_id == connection_id
    {
        seat.seat.step = step;
    }
}

async fn write_loop(
    mut send: quinn::SendStream,
    mut state: watch::Receiver<ClassState>,
    mut personal: channel::Receiver<ToStudent>,
    shared: Arc<Shared>,
    name: String,
    connection_id: u64,
) {
    loop {
        let message = tokio::select! {
            changed = state.changed() => match changed {
                Ok(()) => ToStudent::State(state.borrow_and_update().clone()),
                Err(_) => break,
            },
            Some(message) = personal.recv() => message,
            else => break,
        };
        if let ToStudent::State(s) = &message {
            set_step(&shared, &name, connection_id, s.step);
        }
        let ended = matches!(message, ToStudent::Ended { .. });
        if protocol::write_frame(&mut send, &message).await.is_err() {
            break;
        }
        if ended {
            let _ = send.finish();
            break;
        }
    }
}

/// Token bucket of a student's messages.
struct Rate {
    tokens: f64,
    at: Instant,
    refused_in_a_row: u32,
}

impl Rate {
    fn new() -> Self {
        Self {
            tokens: BURST,
            at: Instant::now(),
            refused_in_a_row: 0,
        }
    }

    fn take(&mut self) -> bool {
        let now = Instant::now();
        self.tokens = (self.tokens + (now - self.at).as_secs_f64() * PER_SECOND).min(BURST);
        self.at = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            self.refused_in_a_row = 0;
            true
        } else {
            self.refused_in_a_row += 1;
            false
        }
    }
}

async fn read_loop(
    mut recv: quinn::RecvStream,
    shared: &Arc<Shared>,
    name: &str,
    connection_id: u64,
) -> Ending {
    let mut rate = Rate::new();
    loop {
        let message: ToHost = match protocol::read_frame(&mut recv, MAX_STUDENT_FRAME).await {
            Ok(m) => m,
            Err(FrameError::Ended) => return Ending::Left("closed the session".into()),
            Err(FrameError::Read(e)) => return Ending::Left(format!("connection lost ({e})")),
            Err(e) => return Ending::Dropped(error_line(&e)),
        };
        if !rate.take() {
            if rate.refused_in_a_row >= FLOOD {
                return Ending::Dropped(format!(
                    "more than {PER_SECOND} messages a second, {FLOOD} refused in a row"
                ));
            }
            continue;
        }
        match message {
            ToHost::Answer { step, answer } => {
                let reply = take_answer(shared, name, connection_id, step, answer).await;
                if let Some(personal) = personal_of(shared, name, connection_id) {
                    let _ = personal.try_send(reply);
                }
            }
            ToHost::Hello { .. } => return Ending::Dropped("a second hello".into()),
            // Fetches come on their own streams.
            ToHost::Fetch { .. } => {
                return Ending::Dropped("a fetch on the control stream".into());
            }
        }
    }
}

fn personal_of(
    shared: &Shared,
    name: &str,
    connection_id: u64,
) -> Option<channel::Sender<ToStudent>> {
    let seats = shared.seats.lock().expect("seats lock");
    let seat = seats
        .get(name)
        .filter(|s| s.connection_id == connection_id)?;
    seat.personal.clone()
}

async fn take_answer(
    shared: &Arc<Shared>,
    name: &str,
    connection_id: u64,
    step: usize,
    answer: medxr_lessons::Answer,
) -> ToStudent {
    let current = shared.state.borrow().step;
    if step != current {
        return ToStudent::NotTaken {
            step,
            reason: format!("the class is on step {}", current + 1),
        };
    }
    let Some(question) = shared.lesson.steps[step].question.clone() else {
        return ToStudent::NotTaken {
            step,
            reason: format!("step {} asks nothing", step + 1),
        };
    };
    let anatomy = shared.anatomy.clone();
    let given = answer.clone();
    // Grading a path question measures surfaces: off the network threads.
    let graded = tokio::task::spawn_blocking(move || {
        medxr_lessons::grade(&question, &given, anatomy.as_ref())
    })
    .await;
    let Ok((correct, feedback)) = graded else {
        return ToStudent::NotTaken {
            step,
            reason: "the answer could not be graded".into(),
        };
    };
    let graded = Graded {
        step,
        answer,
        correct,
        feedback,
    };
    if let Some(seat) = shared.seats.lock().expect("seats lock").get_mut(name)
        && seat.connection_id == connection_id
    {
        seat.seat.answers.insert(step, graded.clone());
    }
    shared.log(HostEvent::Answered {
        name: name.to_string(),
        graded: graded.clone(),
    });
    ToStudent::Graded(graded)
}

/// Data files on streams of their own: one request frame, then the file's bytes.
async fn serve_fetches(connection: quinn::Connection, shared: Arc<Shared>, name: String) {
    while let Ok((mut send, mut recv)) = connection.accept_bi().await {
        let request = protocol::read_frame::<_, ToHost>(&mut recv, MAX_STUDENT_FRAME).await;
        let Ok(ToHost::Fetch { file }) = request else {
            let _ = send.reset(1u32.into());
            continue;
        };
        let Some(path) = shared.files.get(&file) else {
            let _ = send.reset(2u32.into());
            continue;
        };
        let Ok(mut source) = tokio::fs::File::open(path).await else {
            let _ = send.reset(3u32.into());
            continue;
        };
        if tokio::io::copy(&mut source, &mut send).await.is_ok() && send.finish().is_ok() {
            shared.log(HostEvent::Sent {
                name: name.clone(),
                file,
            });
        }
    }
}
