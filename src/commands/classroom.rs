//! `medxr lesson host` and `medxr lesson join`: a classroom session from the command line (the
//! teacher's console, a student following headless) and `medxr bench classroom`.

use crate::cli::{BenchClassroomArgs, LessonHostArgs, LessonJoinArgs};
use crate::scene::lesson::{LoadedLesson, SharedAnatomy, dataset};
use medxr_classroom::{
    ClassResults, Host, HostOptions, JoinOptions, LessonSource, Student, StudentEvent,
};
use medxr_lessons::ScriptedAnswers;
use medxr_volume::error::error_line;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Start a session on `args.bind` for the lesson read, grading against its label map.
pub fn start_host(
    loaded: &LoadedLesson,
    bind: std::net::SocketAddr,
    max_students: usize,
) -> Result<Host, String> {
    let (_, labels) = dataset(loaded)?;
    let text = std::fs::read_to_string(&loaded.path)
        .map_err(|e| format!("{}: cannot read: {e}", loaded.path.display()))?;
    let dir = loaded.path.parent().unwrap_or(Path::new("."));
    let data = &loaded.lesson.dataset;
    let mut files = Vec::new();
    if let Some(path) = data.volume_path(dir) {
        if path.is_dir() {
            return Err(format!(
                "{}: a DICOM folder is not sent to students; convert it to one file (medxr convert) for a classroom lesson",
                path.display()
            ));
        }
        files.push((data.volume.clone(), path));
    }
    if let (Some(name), Some(path)) = (&data.labels, data.labels_path(dir)) {
        files.push((name.clone(), path));
    }
    let source = LessonSource {
        text,
        lesson: loaded.lesson.clone(),
        files,
    };
    let options = HostOptions { bind, max_students };
    Host::start(options, source, Arc::new(SharedAnatomy::new(labels))).map_err(|e| error_line(&e))
}

/// `medxr lesson host`: the viewer with the Class window, or headless the teacher's console.
pub fn host(args: LessonHostArgs) -> Result<(), String> {
    if let Some(results) = &args.results {
        results_format(results)?;
        crate::commands::refuse_overwrite(results, &[Some(&args.file)], "the results")?;
    }
    let loaded = super::lesson::read(&args.file)?;
    let host = start_host(&loaded, args.bind, args.max_students)?;
    if !args.headless {
        println!("address: {}", host.address());
        println!("session code: {}", host.code());
        println!("certificate sha256: {}", host.fingerprint());
        let results = args.results.clone();
        let teacher = crate::desktop::classroom::TeacherSession::new(host, results);
        return super::lesson::run_desktop_with(loaded, args.xr, |app, _| {
            app.insert_resource(teacher);
        });
    }
    let mut out = std::io::stdout().lock();
    let steps = host.lesson().steps.len();
    let _ = writeln!(out, "lesson: {} ({steps} steps)", host.lesson().title);
    let _ = writeln!(out, "address: {}", host.address());
    let _ = writeln!(out, "session code: {}", host.code());
    let _ = writeln!(out, "certificate sha256: {}", host.fingerprint());
    let _ = writeln!(out, "{}", host.lesson().step_heading(0));
    let _ = out.flush();
    drop(out);

    // Commands come from standard input on their own thread; events are printed as they come.
    let (commands, lines) = std::sync::mpsc::channel::<Option<String>>();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if commands.send(Some(line)).is_err() {
                return;
            }
        }
        let _ = commands.send(None);
    });
    let farewell = loop {
        for event in host.events() {
            println!("{event}");
        }
        match lines.recv_timeout(Duration::from_millis(20)) {
            Ok(Some(line)) => match console(&host, line.trim()) {
                Ok(Some(message)) => break message,
                Ok(None) => {}
                Err(problem) => println!("? {problem}"),
            },
            Ok(None) => break "the teacher left".to_string(),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                break "the teacher left".to_string();
            }
        }
        let _ = std::io::stdout().flush();
    };
    let results = host.results(unix_seconds());
    for event in host.events() {
        println!("{event}");
    }
    host.end(&farewell);
    println!("session ended: {farewell}");
    if let Some(path) = &args.results {
        save(&results, path)?;
        println!("results: {}", path.display());
    }
    Ok(())
}

fn unix_seconds() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// One console command; `Some(message)` ends the session with it.
fn console(host: &Host, line: &str) -> Result<Option<String>, String> {
    let (word, rest) = line.split_once(' ').unwrap_or((line, ""));
    let rest = rest.trim();
    let current = host.state().step;
    match word {
        "" => {}
        "next" | "back" | "step" => {
            let to = match word {
                "next" => current + 1,
                "back" => current.saturating_sub(1),
                _ => {
                    rest.parse::<usize>()
                        .ok()
                        .filter(|n| *n >= 1)
                        .ok_or_else(|| format!("step {rest}: a step number from 1"))?
                        - 1
                }
            };
            let step = host.go_to(to);
            println!("{}", host.lesson().step_heading(step));
        }
        "highlight" => {
            let names = rest
                .split(',')
                .map(str::trim)
                .filter(|n| !n.is_empty())
                .map(String::from)
                .collect();
            let state = host.state();
            host.show(state.camera, names, state.annotations);
        }
        "label" => {
            let (at, text) = rest.split_once(' ').ok_or("label X,Y,Z TEXT")?;
            let at = crate::cli::numbers::<3>(at, "label", ',')?;
            let state = host.state();
            let mut labels = state.annotations;
            labels.push(medxr_lessons::format::Annotation {
                text: text.trim().to_string(),
                at_mm: at,
                offset_mm: [0.0, 0.0, 40.0],
            });
            host.show(state.camera, state.highlight, labels);
        }
        "point" => {
            let numbers: Vec<[f64; 3]> = rest
                .split_whitespace()
                .map(|v| crate::cli::numbers::<3>(v, "point", ','))
                .collect::<Result<_, _>>()?;
            let [origin, direction] = numbers[..] else {
                return Err("point X,Y,Z DX,DY,DZ".into());
            };
            host.point(origin, direction);
        }
        "table" => {
            for seat in host.table() {
                let answers: Vec<String> = seat
                    .answers
                    .values()
                    .map(|g| {
                        format!(
                            "{}:{}",
                            g.step + 1,
                            if g.correct { "right" } else { "wrong" }
                        )
                    })
                    .collect();
                println!(
                    "| {} | {} | step {} | {} |",
                    seat.name,
                    if seat.connected { "here" } else { "gone" },
                    seat.step + 1,
                    answers.join(" ")
                );
            }
        }
        "save" => {
            let path = PathBuf::from(rest);
            results_format(&path)?;
            save(&host.results(unix_seconds()), &path)?;
            println!("results: {}", path.display());
        }
        "end" => {
            return Ok(Some(if rest.is_empty() {
                "the lesson is over".into()
            } else {
                rest.to_string()
            }));
        }
        other => {
            return Err(format!(
                "{other}: not a command (next, back, step N, highlight NAME,..., label X,Y,Z TEXT, point X,Y,Z DX,DY,DZ, table, save FILE, end [MESSAGE])"
            ));
        }
    }
    Ok(None)
}

fn results_format(path: &Path) -> Result<(), String> {
    ClassResults::check_format(path).map_err(|e| error_line(&e))
}

fn save(results: &ClassResults, path: &Path) -> Result<(), String> {
    results.save(path).map_err(|e| error_line(&e))
}

/// Where a student keeps lessons' data files unless told.
fn default_data_folder() -> PathBuf {
    directories::ProjectDirs::from("", "", "medxr")
        .map(|d| d.cache_dir().join("classroom"))
        .unwrap_or_else(|| std::env::temp_dir().join("medxr-classroom"))
}

/// This student's seat secret for this session (address, code and name), kept in `folder` so a
/// student whose medxr stopped takes the seat back on joining again; made on the first join.
fn seat_secret(folder: &Path, args: &LessonJoinArgs) -> Result<String, String> {
    use medxr_classroom::code;
    let key = format!(
        "{}\n{}\n{}",
        args.address,
        code::canonical(&args.code),
        args.name
    );
    let path = folder
        .join("seats")
        .join(&code::sha256_hex(key.as_bytes())[..32]);
    if let Ok(kept) = std::fs::read_to_string(&path)
        && !kept.trim().is_empty()
    {
        return Ok(kept.trim().to_string());
    }
    let secret = code::new_seat_secret();
    std::fs::create_dir_all(path.parent().expect("inside seats"))
        .and_then(|()| std::fs::write(&path, &secret))
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    Ok(secret)
}

/// `medxr lesson join`: the viewer following the teacher, or headless printing each step.
pub fn join(args: LessonJoinArgs) -> Result<(), String> {
    let scripted = match &args.answers {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
            Some(
                serde_json::from_str::<ScriptedAnswers>(&text)
                    .map_err(|e| format!("{}: {e}", path.display()))?,
            )
        }
        None => None,
    };
    let folder = args.data.clone().unwrap_or_else(default_data_folder);
    let options = JoinOptions {
        address: args.address.clone(),
        code: args.code.clone(),
        name: args.name.clone(),
        pinned: args.pin.as_ref().map(|p| p.to_ascii_lowercase()),
        seat: seat_secret(&folder, &args)?,
    };
    let student = Student::join(&options).map_err(|e| error_line(&e))?;
    let lesson = medxr_lessons::parse(&student.welcome.lesson)
        .map_err(|e| format!("{}: the host's lesson: {e}", args.address))?;
    let files = student.dataset_in(&folder).map_err(|e| error_line(&e))?;
    if !args.headless {
        let path = local_lesson(&student, lesson, &files, &folder)?;
        let loaded = crate::scene::lesson::read(&path).map_err(|p| p.join("\nmedxr: "))?;
        let class =
            crate::desktop::classroom::StudentSession::new(student, args.address, args.name);
        return super::lesson::run_desktop_with(loaded, args.xr, |app, session| {
            session.led = true;
            app.insert_resource(class);
        });
    }
    println!(
        "joined \"{}\" at {} as {}{}",
        lesson.title,
        args.address,
        args.name,
        if files.is_empty() {
            String::new()
        } else {
            format!(
                "; {} data files checked in {}",
                files.len(),
                folder.display()
            )
        }
    );
    let mut answered: Vec<usize> = student.welcome.answers.iter().map(|g| g.step).collect();
    let mut step = usize::MAX;
    let mut follow = |state_step: usize, answered: &mut Vec<usize>| {
        if state_step == step {
            return;
        }
        step = state_step;
        if step >= lesson.steps.len() {
            return;
        }
        println!("{}", lesson.step_heading(step));
        let scripted_answer = scripted
            .as_ref()
            .and_then(|a| a.answers.iter().find(|a| a.step == step));
        if let Some(a) = scripted_answer.filter(|_| !answered.contains(&step)) {
            answered.push(step);
            let _ = student.answer(step, a.answer.clone());
        }
    };
    follow(student.welcome.state.step, &mut answered);
    let mut shown = (Vec::new(), Vec::new());
    let mut teachers_view = |state: &medxr_classroom::protocol::ClassState| {
        if shown.0 != state.highlight && !state.highlight.is_empty() {
            println!("the teacher highlights: {}", state.highlight.join(", "));
        }
        for label in state.annotations.iter().filter(|a| !shown.1.contains(*a)) {
            let [x, y, z] = label.at_mm;
            println!(
                "the teacher's label: {} at ({x:.1}, {y:.1}, {z:.1}) mm",
                label.text
            );
        }
        shown = (state.highlight.clone(), state.annotations.clone());
    };
    teachers_view(&student.welcome.state);
    loop {
        let _ = std::io::stdout().flush();
        let Some(event) = student.next_event(Duration::from_millis(200)) else {
            continue;
        };
        match event {
            StudentEvent::State { state, .. } => {
                follow(state.step, &mut answered);
                teachers_view(&state);
            }
            StudentEvent::Graded(g) => println!(
                "step {} answer: {} {}",
                g.step + 1,
                if g.correct { "right" } else { "wrong" },
                g.feedback
            ),
            StudentEvent::NotTaken { step, reason } => {
                println!("step {} answer not taken: {reason}", step + 1)
            }
            StudentEvent::Pointer(_) => {}
            StudentEvent::Ended { message } => {
                println!("the session ended: {message}");
                return Ok(());
            }
            StudentEvent::Lost { reason } => {
                return Err(format!("{}: the session was lost: {reason}", args.address));
            }
        }
    }
}

/// The host's lesson as a file of this machine: its dataset pointing at the files fetched (by
/// their hashes) into `folder`, the rest as the teacher wrote it.
fn local_lesson(
    student: &Student,
    mut lesson: medxr_lessons::Lesson,
    files: &[PathBuf],
    folder: &Path,
) -> Result<PathBuf, String> {
    let local = |name: &str| {
        student
            .welcome
            .dataset
            .iter()
            .zip(files)
            .find(|(f, _)| f.name == name)
            .map(|(_, p)| p.display().to_string())
    };
    let data = &mut lesson.dataset;
    if !data.is_phantom() {
        data.volume = local(&data.volume).ok_or_else(|| {
            format!(
                "the host's lesson names {} but did not offer it",
                data.volume
            )
        })?;
    }
    if let Some(labels) = &data.labels {
        data.labels = Some(
            local(labels)
                .ok_or_else(|| format!("the host's lesson names {labels} but did not offer it"))?,
        );
    }
    let text = medxr_lessons::to_toml(&lesson);
    let path = folder.join("lessons").join(format!(
        "{}.toml",
        &medxr_classroom::code::sha256_hex(text.as_bytes())[..16]
    ));
    std::fs::create_dir_all(path.parent().expect("inside lessons"))
        .and_then(|()| std::fs::write(&path, text))
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    Ok(path)
}

/// `medxr bench classroom`: the host in its own process, so its CPU and memory are its own.
pub fn bench(args: &BenchClassroomArgs) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find medxr itself: {e}"))?;
    let lesson = crate::data::lesson_file(Path::new("phantom-thorax"));
    let mut child = std::process::Command::new(exe)
        .args(["lesson", "host", "--headless", "--bind", "127.0.0.1:0"])
        .arg(&lesson)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start the host: {e}"))?;
    let pid = child.id();
    let mut stdin = child.stdin.take().expect("piped");
    let mut stdout = std::io::BufReader::new(child.stdout.take().expect("piped"));
    let (mut address, mut code, mut steps) = (String::new(), String::new(), 0usize);
    let mut line = String::new();
    while address.is_empty() || code.is_empty() || steps == 0 {
        line.clear();
        if stdout.read_line(&mut line).map_err(|e| e.to_string())? == 0 {
            return Err("the host stopped before it listened".into());
        }
        if let Some(a) = line.trim().strip_prefix("address: ") {
            address = a.to_string();
        } else if let Some(c) = line.trim().strip_prefix("session code: ") {
            code = c.to_string();
        } else if let Some(rest) = line.trim().strip_prefix("lesson: ") {
            steps = rest
                .rsplit_once('(')
                .and_then(|(_, n)| n.split_whitespace().next()?.parse().ok())
                .unwrap_or(0);
        }
    }
    // The host's log goes on being read so its pipe never fills.
    std::thread::spawn(move || for _ in stdout.lines() {});
    let joined = Instant::now();
    let students: Vec<Student> = (0..args.students)
        .map(|n| {
            Student::join(&JoinOptions {
                address: address.clone(),
                code: code.clone(),
                name: format!("student {:03}", n + 1),
                pinned: None,
                seat: medxr_classroom::code::new_seat_secret(),
            })
            .map_err(|e| error_line(&e))
        })
        .collect::<Result<_, _>>()?;
    let join_seconds = joined.elapsed().as_secs_f64();
    let (cpu_before, started) = (process_cpu_seconds(pid)?, Instant::now());
    let mut latencies = Vec::with_capacity(args.changes * args.students);
    for change in 0..args.changes {
        let step = (change + 1) % steps;
        writeln!(stdin, "step {}", step + 1).map_err(|e| format!("the host stopped: {e}"))?;
        for student in &students {
            let deadline = Instant::now() + Duration::from_secs(10);
            loop {
                let wait = deadline.saturating_duration_since(Instant::now());
                match student.next_event(wait) {
                    Some(StudentEvent::State {
                        state,
                        received_unix_ns,
                    }) if state.step == step => {
                        latencies.push(
                            received_unix_ns.saturating_sub(state.changed_unix_ns) as f64 / 1e6,
                        );
                        break;
                    }
                    Some(_) => {}
                    None => {
                        return Err(format!(
                            "step {} did not reach every student within 10 s",
                            step + 1
                        ));
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_secs_f64(args.interval));
    }
    let wall = started.elapsed().as_secs_f64();
    let cpu = process_cpu_seconds(pid)? - cpu_before;
    let peak_mb = process_peak_rss_mb(pid)?;
    let _ = writeln!(stdin, "end the benchmark is over");
    drop(stdin);
    for student in students {
        student.leave();
    }
    let _ = child.wait();
    latencies.sort_by(f64::total_cmp);
    let at = |q: f64| latencies[((latencies.len() - 1) as f64 * q).round() as usize];
    println!("classroom_students {}", args.students);
    println!("classroom_step_changes {}", args.changes);
    println!("classroom_join_seconds {join_seconds:.3}");
    println!("classroom_latency_ms_median {:.3}", at(0.5));
    println!("classroom_latency_ms_p99 {:.3}", at(0.99));
    println!("classroom_latency_ms_max {:.3}", at(1.0));
    println!("host_cpu_percent {:.1}", 100.0 * cpu / wall);
    println!("host_peak_rss_mb {peak_mb:.1}");
    Ok(())
}

fn process_cpu_seconds(pid: u32) -> Result<f64, String> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map_err(|e| format!("the host's /proc/{pid}/stat: {e}"))?;
    // Fields after the command's closing parenthesis; utime and stime are the 12th and 13th.
    let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // SAFETY: sysconf only reads a configuration value.
    let per_second = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Ok((ticks(11) + ticks(12)) / per_second)
}

fn process_peak_rss_mb(pid: u32) -> Result<f64, String> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .map_err(|e| format!("the host's /proc/{pid}/status: {e}"))?;
    let kb = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        .ok_or("the host's peak memory is not in /proc")?;
    Ok(kb / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_are_json_or_csv() {
        assert!(results_format(Path::new("class.json")).is_ok());
        assert!(results_format(Path::new("class.csv")).is_ok());
        assert_eq!(
            results_format(Path::new("class.txt")).unwrap_err(),
            "class.txt: the class's results are written as .json or .csv"
        );
    }
}
