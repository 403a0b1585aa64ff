//! A classroom session on the loopback address as people run it: `medxr lesson host --headless`
//! and 30 `medxr lesson join --headless` processes answering by script.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const STUDENTS: usize = 30;
const WAIT: Duration = Duration::from_secs(60);

fn medxr() -> Command {
    Command::new(env!("CARGO_BIN_EXE_medxr"))
}

struct Teacher {
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<String>,
    log: Vec<String>,
}

impl Teacher {
    fn start(results: &Path) -> Self {
        let mut child = medxr()
            .args(["lesson", "host", "phantom-thorax", "--headless"])
            .args(["--bind", "127.0.0.1:0", "--results"])
            .arg(results)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in stdout.lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Self {
            child,
            stdin,
            lines,
            log: Vec::new(),
        }
    }

    fn say(&mut self, command: &str) {
        writeln!(self.stdin, "{command}").unwrap();
    }

    /// The first log line from now on that `want` picks.
    fn wait_for(&mut self, what: &str, want: impl Fn(&str) -> bool) -> String {
        let deadline = Instant::now() + WAIT;
        while let Ok(line) = self
            .lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            self.log.push(line.clone());
            if want(&line) {
                return line;
            }
        }
        panic!(
            "the teacher's log never showed {what}; it reads:\n{}",
            self.log.join("\n")
        );
    }

    /// Wait until `count` log lines from line `from` on match `want`.
    fn wait_for_count(
        &mut self,
        what: &str,
        from: usize,
        count: usize,
        want: impl Fn(&str) -> bool,
    ) {
        let deadline = Instant::now() + WAIT;
        while self.log[from.min(self.log.len())..]
            .iter()
            .filter(|l| want(l))
            .count()
            < count
        {
            match self
                .lines
                .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            {
                Ok(line) => self.log.push(line),
                Err(_) => panic!(
                    "the teacher's log never showed {what} ({count} lines); it reads:\n{}",
                    self.log.join("\n")
                ),
            }
        }
    }

    fn value(&mut self, prefix: &str) -> String {
        self.wait_for(prefix, |l| l.starts_with(prefix))[prefix.len()..].to_string()
    }
}

struct Pupil {
    child: Child,
    output: Arc<Mutex<Vec<String>>>,
}

fn join(address: &str, code: &str, name: &str, answers: &Path) -> Pupil {
    let mut child = medxr()
        .args([
            "lesson",
            "join",
            address,
            "--code",
            code,
            "--name",
            name,
            "--headless",
        ])
        .arg("--answers")
        .arg(answers)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let output = Arc::new(Mutex::new(Vec::new()));
    for stream in [
        Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
        Box::new(child.stderr.take().unwrap()),
    ] {
        let output = output.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                output.lock().unwrap().push(line);
            }
        });
    }
    Pupil { child, output }
}

impl Pupil {
    fn wait_for_line(&self, line: &str) {
        let deadline = Instant::now() + WAIT;
        while Instant::now() < deadline {
            if self.output.lock().unwrap().iter().any(|l| l == line) {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!(
            "a student never printed {line:?}: {:?}",
            self.output.lock().unwrap()
        );
    }
}

/// Student `n`'s answers to the phantom lesson: some right, some wrong, a path by the first few.
fn scripted(n: usize) -> serde_json::Value {
    let point = if n.is_multiple_of(3) {
        [0.0, 60.0, 0.0]
    } else {
        [-80.0, 0.0, 40.0]
    };
    let mut answers = vec![
        serde_json::json!({"step": 1, "choice": n % 2}),
        serde_json::json!({"step": 4, "point": point}),
        serde_json::json!({"step": 5, "measure": 17.0 + n as f64 * 0.25}),
    ];
    if n < 3 {
        answers.push(serde_json::json!({"step": 6, "path": {
            "entry": [-80.0, -140.0, 40.0 + n as f64 * 4.0], "target": [-80.0, 0.0, 40.0]}}));
    }
    serde_json::json!({ "answers": answers })
}

#[test]
fn a_class_of_thirty_follows_the_teacher_answers_and_a_dropped_student_rejoins() {
    let dir = std::env::temp_dir().join(format!("medxr-class-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let results = dir.join("results.json");
    let mut teacher = Teacher::start(&results);
    let address = teacher.value("address: ");
    let code = teacher.value("session code: ");
    let names: Vec<String> = (0..STUDENTS).map(|n| format!("student {n:02}")).collect();
    let answer_files: Vec<PathBuf> = (0..STUDENTS)
        .map(|n| {
            let path = dir.join(format!("answers-{n:02}.json"));
            std::fs::write(&path, scripted(n).to_string()).unwrap();
            path
        })
        .collect();
    let mut pupils: Vec<Pupil> = (0..STUDENTS)
        .map(|n| join(&address, &code, &names[n], &answer_files[n]))
        .collect();
    teacher.wait_for_count("every student joined", 0, STUDENTS, |l| {
        l.ends_with(" joined")
    });

    // A wrong code is refused in one line, at both ends.
    let wrong = medxr()
        .args([
            "lesson",
            "join",
            &address,
            "--code",
            "AAAA-BBBB-CCCC",
            "--name",
            "Eve",
            "--headless",
        ])
        .output()
        .unwrap();
    assert!(!wrong.status.success());
    assert_eq!(
        String::from_utf8_lossy(&wrong.stderr).trim(),
        format!("medxr: {address}: refused: wrong session code")
    );
    teacher.wait_for("the refusal", |l| {
        l.starts_with("refused ") && l.ends_with(": wrong session code")
    });
    // Bytes that are not QUIC at all are ignored.
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .send_to(b"garbage", &address)
        .unwrap();

    let answering = |step: usize| {
        (0..STUDENTS)
            .filter(|&n| {
                scripted(n)["answers"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|a| a["step"] == step)
            })
            .count()
    };
    for step in 1..7 {
        let mark = teacher.log.len();
        teacher.say("next");
        teacher.wait_for("the step", |l| {
            l.starts_with(&format!("step {}/7", step + 1))
        });
        if step == 3 {
            let mark = teacher.log.len();
            // Student 7 is killed while the class is on step 4, and joins again at step 5.
            pupils[7].child.kill().unwrap();
            pupils[7].child.wait().unwrap();
            teacher.say("next");
            teacher.wait_for("step 5", |l| l.starts_with("step 5/7"));
            pupils[7] = join(&address, &code, &names[7], &answer_files[7]);
            teacher.wait_for("the rejoin", |l| l == "student 07 rejoined");
            pupils[7].wait_for_line("step 5/7: A tumour");
            assert!(
                !pupils[7]
                    .output
                    .lock()
                    .unwrap()
                    .iter()
                    .any(|l| l.starts_with("step 4/7")),
                "a rejoining student starts at the current step"
            );
            teacher.wait_for_count("every answer to step 5", mark, STUDENTS, |l| {
                l.contains(" answered step 5: ")
            });
            break;
        }
        let marker = format!(" answered step {}: ", step + 1);
        teacher.wait_for_count("every answer", mark, answering(step), |l| {
            l.contains(&marker)
        });
    }
    for step in [5usize, 6] {
        let mark = teacher.log.len();
        teacher.say("next");
        teacher.wait_for("the step", |l| {
            l.starts_with(&format!("step {}/7", step + 1))
        });
        let marker = format!(" answered step {}: ", step + 1);
        teacher.wait_for_count("every answer", mark, answering(step), |l| {
            l.contains(&marker)
        });
    }
    for pupil in &pupils {
        pupil.wait_for_line("step 7/7: A biopsy path");
    }
    // The teacher's highlight and label reach everyone.
    teacher.say("highlight tumour");
    teacher.say("label -80,0,40 the tumour");
    for pupil in &pupils {
        pupil.wait_for_line("the teacher highlights: tumour");
        pupil.wait_for_line("the teacher's label: the tumour at (-80.0, 0.0, 40.0) mm");
    }
    teacher.say("end Thank you, that is all.");
    teacher.wait_for("the end", |l| l == "session ended: Thank you, that is all.");
    assert!(teacher.child.wait().unwrap().success());
    for pupil in &mut pupils {
        assert!(pupil.child.wait().unwrap().success());
        pupil.wait_for_line("the session ended: Thank you, that is all.");
    }

    // The results hold exactly the answers given, graded.
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&results).unwrap()).unwrap();
    let students = saved["students"].as_array().unwrap();
    assert_eq!(students.len(), STUDENTS);
    for (n, student) in students.iter().enumerate() {
        assert_eq!(student["who"], names[n]);
        let given: Vec<serde_json::Value> = student["answers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| {
                let mut a = g["answer"].as_object().unwrap().clone();
                a.insert("step".into(), g["step"].clone());
                serde_json::Value::Object(a)
            })
            .collect();
        assert_eq!(
            given,
            scripted(n)["answers"].as_array().unwrap().clone(),
            "{}",
            names[n]
        );
        let graded = student["answers"].as_array().unwrap();
        assert_eq!(
            graded[0]["correct"],
            n % 2 == 1,
            "the choice of {}",
            names[n]
        );
        assert_eq!(
            graded[1]["correct"],
            !n.is_multiple_of(3),
            "the point of {}",
            names[n]
        );
        let measured = 17.0 + n as f64 * 0.25;
        assert_eq!(
            graded[2]["correct"],
            (measured - 20.0f64).abs() <= 2.0,
            "{}",
            names[n]
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
