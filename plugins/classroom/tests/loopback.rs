//! Sessions on the loopback address, host and students in this process.

use glam::DVec3;
use medxr_classroom::code::{self, Role};
use medxr_classroom::protocol::{self, MAX_HOST_FRAME, PROTOCOL, ToHost, ToStudent};
use medxr_classroom::{
    Host, HostEvent, HostOptions, JoinOptions, LessonSource, Student, StudentEvent,
};
use medxr_lessons::{Anatomy, Answer};
use std::sync::Arc;
use std::time::Duration;

const LESSON: &str = r#"
format = 1
title = "Two questions"
[dataset]
volume = "phantom"
[[step]]
narration = "Look."
[[step]]
narration = "Which side?"
[step.question]
kind = "choice"
prompt = "Which lung is indented by the heart?"
options = ["right", "left"]
answer = 1
[[step]]
narration = "Point at the heart."
[step.question]
kind = "point"
prompt = "Where is the heart?"
structure = "heart"
"#;

/// The heart fills x < 0; nothing else is labelled.
struct HalfHeart;

impl Anatomy for HalfHeart {
    fn structure_at(&self, lps: DVec3) -> Option<String> {
        (lps.x < 0.0).then(|| "heart".into())
    }
    fn clearance_mm(&self, _: DVec3, _: DVec3, _: f64, _: &str) -> Option<f64> {
        None
    }
}

fn host_with(files: Vec<(String, std::path::PathBuf)>) -> Host {
    let source = LessonSource {
        text: LESSON.into(),
        lesson: medxr_lessons::parse(LESSON).unwrap(),
        files,
    };
    let options = HostOptions {
        bind: "127.0.0.1:0".parse().unwrap(),
        max_students: 50,
    };
    Host::start(options, source, Arc::new(HalfHeart)).unwrap()
}

fn host() -> Host {
    host_with(Vec::new())
}

fn options(host: &Host, name: &str) -> JoinOptions {
    JoinOptions {
        address: host.address().to_string(),
        code: host.code().into(),
        name: name.into(),
        pinned: None,
        seat: code::sha256_hex(name.as_bytes()),
    }
}

/// The next event of `student` that `want` picks, within 5 s.
fn wait_for<T>(student: &Student, mut want: impl FnMut(StudentEvent) -> Option<T>) -> T {
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while std::time::Instant::now() < deadline {
        if let Some(event) = student.next_event(Duration::from_millis(100))
            && let Some(found) = want(event)
        {
            return found;
        }
    }
    panic!("the student did not get the event within 5 s");
}

fn wait_for_step(student: &Student, step: usize) {
    wait_for(student, |e| match e {
        StudentEvent::State { state, .. } if state.step == step => Some(()),
        _ => None,
    });
}

fn host_event(host: &Host, mut want: impl FnMut(&HostEvent) -> bool) -> HostEvent {
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while std::time::Instant::now() < deadline {
        if let Some(event) = host.next_event(Duration::from_millis(100))
            && want(&event)
        {
            return event;
        }
    }
    panic!("the host did not log the event within 5 s");
}

#[test]
fn students_follow_the_steps_and_their_answers_are_graded_at_the_host() {
    let host = host();
    let ada = Student::join(&options(&host, "Ada")).unwrap();
    let ben = Student::join(&options(&host, "Ben")).unwrap();
    assert_eq!(ada.welcome.lesson, LESSON);
    assert_eq!(ada.welcome.state.step, 0);
    assert_eq!(ada.fingerprint, host.fingerprint());

    host.go_to(1);
    wait_for_step(&ada, 1);
    wait_for_step(&ben, 1);
    ada.answer(1, Answer::Choice(1)).unwrap();
    ben.answer(1, Answer::Choice(0)).unwrap();
    let graded = wait_for(&ada, |e| match e {
        StudentEvent::Graded(g) => Some(g),
        _ => None,
    });
    assert!(graded.correct);
    assert_eq!(graded.feedback, "Right: left.");
    let graded = wait_for(&ben, |e| match e {
        StudentEvent::Graded(g) => Some(g),
        _ => None,
    });
    assert!(!graded.correct);

    // An answer to another step is not taken.
    ben.answer(2, Answer::Point([-10.0, 0.0, 0.0])).unwrap();
    let reason = wait_for(&ben, |e| match e {
        StudentEvent::NotTaken { reason, .. } => Some(reason),
        _ => None,
    });
    assert_eq!(reason, "the class is on step 2");

    host.go_to(2);
    wait_for_step(&ben, 2);
    ben.answer(2, Answer::Point([-10.0, 0.0, 0.0])).unwrap();
    wait_for(&ben, |e| matches!(e, StudentEvent::Graded(_)).then_some(()));

    let results = host.results(0);
    assert_eq!(results.lesson, "Two questions");
    let by_name: Vec<_> = results
        .students
        .iter()
        .map(|r| (r.who.as_str(), r.score, r.questions, r.answers.len()))
        .collect();
    assert_eq!(by_name, [("Ada", 1, 2, 1), ("Ben", 1, 2, 2)]);
    assert_eq!(
        results.students[1].answers[1].answer,
        Answer::Point([-10.0, 0.0, 0.0])
    );
    let csv = results.to_csv();
    assert_eq!(
        csv.lines().collect::<Vec<_>>(),
        [
            "who,step,answer,correct,feedback",
            "Ada,2,\"{\"\"choice\"\":1}\",true,Right: left.",
            "Ben,2,\"{\"\"choice\"\":0}\",false,Not right: the answer is left.",
            "Ben,3,\"{\"\"point\"\":[-10.0,0.0,0.0]}\",true,Right: that is the heart.",
        ]
    );

    host.end("Thank you, that is all for today.");
    for student in [&ada, &ben] {
        let message = wait_for(student, |e| match e {
            StudentEvent::Ended { message } => Some(message),
            _ => None,
        });
        assert_eq!(message, "Thank you, that is all for today.");
    }
}

#[test]
fn the_teachers_view_and_pointer_reach_the_students() {
    let host = host();
    let ada = Student::join(&options(&host, "Ada")).unwrap();
    host.show(None, vec!["heart".into()], Vec::new());
    let state = wait_for(&ada, |e| match e {
        StudentEvent::State { state, .. } => Some(state),
        _ => None,
    });
    assert_eq!(state.highlight, ["heart"]);
    // Datagrams may be lost: send a few until one arrives.
    let mut pointer = None;
    for _ in 0..20 {
        host.point([1.0, 2.0, 3.0], [0.0, 0.0, 1.0]);
        if let Some(StudentEvent::Pointer(p)) = ada.next_event(Duration::from_millis(100)) {
            pointer = Some(p);
            break;
        }
    }
    let pointer = pointer.expect("a pointer datagram arrives on the loopback");
    assert_eq!(pointer.origin, [1.0, 2.0, 3.0]);
    assert_eq!(pointer.direction, [0.0, 0.0, 1.0]);
}

#[test]
fn a_wrong_code_an_old_code_and_a_wrong_pin_are_refused_and_the_session_goes_on() {
    let old = host();
    let old_code = old.code().to_string();
    old.end("over");
    let host = host();
    let ada = Student::join(&options(&host, "Ada")).unwrap();

    let mut wrong = options(&host, "Eve");
    wrong.code = "0000-0000-0000".into();
    let err = Student::join(&wrong).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!("{}: refused: wrong session code", host.address())
    );
    let logged = host_event(&host, |e| matches!(e, HostEvent::Refused { .. }));
    assert!(
        logged.to_string().ends_with(": wrong session code"),
        "{logged}"
    );

    wrong.code = old_code;
    assert!(
        Student::join(&wrong)
            .unwrap_err()
            .to_string()
            .ends_with("wrong session code")
    );

    let mut pinned = options(&host, "Mallory");
    pinned.pinned = Some("00".repeat(32));
    let err = Student::join(&pinned).unwrap_err();
    assert!(
        medxr_classroom::error_line(&err).contains("is not the one pinned"),
        "{}",
        medxr_classroom::error_line(&err)
    );
    pinned.pinned = Some(host.fingerprint().into());
    Student::join(&pinned).unwrap();

    host.go_to(1);
    wait_for_step(&ada, 1);
}

/// A raw connection that has said hello with the right code: the streams, to misbehave on.
fn raw_joined(
    host: &Host,
    name: &str,
) -> (
    quinn::Connection,
    quinn::SendStream,
    quinn::RecvStream,
    tokio::runtime::Runtime,
) {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let address = host.address();
    let code = host.code().to_string();
    let name = name.to_string();
    let (connection, send, recv) = runtime.block_on(async move {
        let mut endpoint = quinn::Endpoint::client("127.0.0.1:0".parse().unwrap()).unwrap();
        endpoint.set_default_client_config(medxr_classroom::tls::client_config(None).unwrap());
        let connection = endpoint
            .connect(address, protocol::SERVER_NAME)
            .unwrap()
            .await
            .unwrap();
        let fingerprint = medxr_classroom::tls::peer_fingerprint(&connection).unwrap();
        let (mut send, mut recv) = connection.open_bi().await.unwrap();
        let hello = ToHost::Hello {
            protocol: PROTOCOL,
            proof: code::proof(&code, Role::Student, &fingerprint),
            seat: code::sha256_hex(name.as_bytes()),
            name,
        };
        protocol::write_frame(&mut send, &hello).await.unwrap();
        let welcome: ToStudent = protocol::read_frame(&mut recv, MAX_HOST_FRAME)
            .await
            .unwrap();
        assert!(matches!(welcome, ToStudent::Welcome(_)));
        (connection, send, recv)
    });
    (connection, send, recv, runtime)
}

#[test]
fn a_student_sending_garbage_or_flooding_is_dropped_and_the_others_go_on() {
    let host = host();
    let ada = Student::join(&options(&host, "Ada")).unwrap();

    let (connection, mut send, _recv, runtime) = raw_joined(&host, "Garbage");
    runtime.block_on(async {
        send.write_all(&9u32.to_be_bytes()).await.unwrap();
        send.write_all(b"not json!").await.unwrap();
        connection.closed().await;
    });
    let dropped = host_event(
        &host,
        |e| matches!(e, HostEvent::Refused { reason, .. } if reason.starts_with("Garbage dropped")),
    );
    assert!(
        dropped
            .to_string()
            .contains("not a message of this protocol"),
        "{dropped}"
    );

    // A frame longer than a student may send is refused before it is read.
    let (connection, mut send, _recv, runtime) = raw_joined(&host, "Long");
    runtime.block_on(async {
        send.write_all(&(64u32 << 20).to_be_bytes()).await.unwrap();
        connection.closed().await;
    });
    let dropped = host_event(
        &host,
        |e| matches!(e, HostEvent::Refused { reason, .. } if reason.starts_with("Long dropped")),
    );
    assert!(
        dropped
            .to_string()
            .contains("longer than the 16384 allowed"),
        "{dropped}"
    );

    let (connection, mut send, _recv, runtime) = raw_joined(&host, "Flood");
    runtime.block_on(async {
        let answer = ToHost::Answer {
            step: 0,
            answer: Answer::Choice(0),
        };
        for _ in 0..1000 {
            if protocol::write_frame(&mut send, &answer).await.is_err() {
                break;
            }
        }
        connection.closed().await;
    });
    let dropped = host_event(
        &host,
        |e| matches!(e, HostEvent::Refused { reason, .. } if reason.starts_with("Flood dropped")),
    );
    assert!(
        dropped.to_string().contains("messages a second"),
        "{dropped}"
    );

    host.go_to(1);
    wait_for_step(&ada, 1);
    ada.answer(1, Answer::Choice(1)).unwrap();
    assert!(wait_for(&ada, |e| match e {
        StudentEvent::Graded(g) => Some(g.correct),
        _ => None,
    }));
}

#[test]
fn a_student_who_drops_out_rejoins_at_the_current_step_with_their_answers() {
    let host = host();
    let ada = Student::join(&options(&host, "Ada")).unwrap();
    host.go_to(1);
    wait_for_step(&ada, 1);
    ada.answer(1, Answer::Choice(1)).unwrap();
    wait_for(&ada, |e| matches!(e, StudentEvent::Graded(_)).then_some(()));
    // Gone without a word, as a killed process is.
    drop(ada);
    host.go_to(2);

    // Another student giving Ada's name while her seat looks held is refused.
    let mut impostor = options(&host, "Ada");
    impostor.seat = "another-secret".into();
    assert_eq!(
        Student::join(&impostor).unwrap_err().to_string(),
        format!(
            "{}: refused: Ada is in the class already: join under another name",
            host.address()
        )
    );
    let again = Student::join(&options(&host, "Ada")).unwrap();
    assert_eq!(again.welcome.state.step, 2);
    assert_eq!(again.welcome.answers.len(), 1);
    assert!(again.welcome.answers[0].correct);
    host_event(&host, |e| {
        *e == HostEvent::Joined {
            name: "Ada".into(),
            rejoined: true,
        }
    });
    let table = host.table();
    assert_eq!(table.len(), 1);
    assert!(table[0].connected);
    assert_eq!(table[0].step, 2);
}

#[test]
fn a_student_lacking_the_dataset_gets_it_checked_by_hash() {
    let dir = std::env::temp_dir().join(format!("medxr-classroom-data-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("host")).unwrap();
    let volume = dir.join("host/ct.nrrd");
    let bytes: Vec<u8> = (0..3_000_000u32).map(|i| (i * 7 % 251) as u8).collect();
    std::fs::write(&volume, &bytes).unwrap();
    let host = host_with(vec![("../data/ct.nrrd".into(), volume)]);
    let ada = Student::join(&options(&host, "Ada")).unwrap();
    let sent = &ada.welcome.dataset[0];
    assert_eq!(sent.name, "../data/ct.nrrd");
    assert_eq!(sent.bytes, 3_000_000);

    let paths = ada.dataset_in(&dir.join("student")).unwrap();
    assert_eq!(
        paths[0],
        dir.join("student").join(&sent.sha256).join("ct.nrrd")
    );
    assert_eq!(std::fs::read(&paths[0]).unwrap(), bytes);
    host_event(&host, |e| matches!(e, HostEvent::Sent { .. }));
    // Already there with the right hash: not fetched again.
    let modified = std::fs::metadata(&paths[0]).unwrap().modified().unwrap();
    ada.dataset_in(&dir.join("student")).unwrap();
    assert_eq!(
        std::fs::metadata(&paths[0]).unwrap().modified().unwrap(),
        modified
    );
    // A damaged copy is replaced.
    std::fs::write(&paths[0], b"damaged").unwrap();
    ada.dataset_in(&dir.join("student")).unwrap();
    assert_eq!(std::fs::read(&paths[0]).unwrap(), bytes);
    std::fs::remove_dir_all(&dir).unwrap();
}
