//! The cohort workflow (`workflows/cohort`) through Snakemake with the local profile: its cohort
//! CSV is `medxr batch`'s on the same cases, a failed case is recorded and the others go on, an
//! interrupted run finishes only what is missing, and the Kubernetes profile plans every job.
//! Snakemake comes from `MEDXR_SNAKEMAKE` (scripts/test.sh installs it into a venv for CI).

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{scratch_dir, shared_data};

fn snakemake() -> Option<PathBuf> {
    let found = std::env::var_os("MEDXR_SNAKEMAKE")
        .map(PathBuf::from)
        .filter(|p| p.is_file());
    if found.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but MEDXR_SNAKEMAKE names no snakemake executable"
        );
        println!("skipped: set MEDXR_SNAKEMAKE to a snakemake executable");
    }
    found
}

/// Balls of label 1 with a smaller ball of label 2, one case folder each (the KiTS layout).
fn synthetic_cohort(root: &Path, cases: usize) {
    for n in 0..cases {
        common::write_ball_case(&root.join(format!("case_{n:05}")), 6.0 + n as f64);
    }
}

/// The CSV without its `seconds` column (each run times itself), rows in file order.
fn without_seconds(csv: &str) -> Vec<String> {
    let header: Vec<&str> = csv.lines().next().unwrap_or_default().split(',').collect();
    let seconds = header.iter().position(|h| *h == "seconds").unwrap();
    csv.lines()
        .map(|line| {
            let mut fields: Vec<&str> = line.split(',').collect();
            fields.remove(seconds);
            fields.join(",")
        })
        .collect()
}

/// `medxr batch` on the cohort with marching cubes, and the CSV it writes.
fn batch_csv(cohort: &Path, out: &Path) -> String {
    let batch = Command::new(env!("CARGO_BIN_EXE_medxr"))
        .args([
            "batch",
            cohort.to_str().unwrap(),
            "--pipeline",
            "mc",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        batch.status.success(),
        "{}",
        String::from_utf8_lossy(&batch.stderr)
    );
    std::fs::read_to_string(out.join("metrics.csv")).unwrap()
}

fn workflow_dir() -> PathBuf {
    std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
        .join("workflows/cohort")
}

/// Snakemake on the cohort workflow with a profile and `--config` entries (the medxr built for
/// these tests and plain marching cubes always).
fn snakemake_command(snakemake: &Path, work: &Path, profile: &str, config: &[String]) -> Command {
    let flow = workflow_dir();
    let mut command = Command::new(snakemake);
    command
        .arg("--snakefile")
        .arg(flow.join("Snakefile"))
        .arg("--profile")
        .arg(flow.join("profiles").join(profile))
        .arg("--directory")
        .arg(work)
        .arg("--config")
        .args(config)
        .arg(format!("medxr={}", env!("CARGO_BIN_EXE_medxr")))
        .arg("pipeline=mc");
    command
}

fn run_snakemake(
    snakemake: &Path,
    work: &Path,
    cohort: &Path,
    out: &Path,
    profile: &str,
    extra: &[&str],
) -> std::process::Child {
    let config = [
        format!("cohort={}", cohort.display()),
        format!("out={}", out.display()),
    ];
    snakemake_command(snakemake, work, profile, &config)
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("snakemake runs")
}

fn finished(child: std::process::Child) -> (bool, String) {
    let output = child.wait_with_output().unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).to_string()
            + &String::from_utf8_lossy(&output.stderr),
    )
}

#[test]
fn the_cohort_workflow_gives_batchs_csv_records_failures_and_resumes() {
    let Some(snakemake) = snakemake() else {
        return;
    };
    let dir = scratch_dir("workflow");
    let (cohort, work) = (dir.join("cohort"), dir.join("work"));
    synthetic_cohort(&cohort, 4);
    // The shared chest CT's tumour labels as a fifth case, and a case with no label map.
    if let Some(labels) = shared_data("ct-chest-nrrd/lung1_label.nrrd") {
        std::fs::create_dir_all(cohort.join("chest")).unwrap();
        std::fs::copy(labels, cohort.join("chest/lung1_label.nrrd")).unwrap();
    }
    std::fs::create_dir_all(cohort.join("empty")).unwrap();
    std::fs::create_dir_all(&work).unwrap();

    let theirs = batch_csv(&cohort, &dir.join("batch"));

    let out = dir.join("results");
    let (ok, log) = finished(run_snakemake(
        &snakemake,
        &work,
        &cohort,
        &out,
        "local",
        &["--cores", "2"],
    ));
    assert!(ok, "{log}");
    let ours = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(without_seconds(&ours), without_seconds(&theirs));
    // The header and two labels in each synthetic case, at least.
    assert!(ours.lines().count() > 4 * 2, "{ours}");
    assert_eq!(
        std::fs::read_to_string(out.join("failures.txt")).unwrap(),
        "empty: no label map (segmentation.nii.gz, or one file named *seg* or *label*)\n"
    );
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(summary.starts_with("pipeline,label,metric,cases,median,q1,q3,min,max"));
    assert!(summary.contains("mc,1,dice,"), "{summary}");
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(page.contains("failed</h1>") && page.contains("empty: no label map"));
    assert!(out.join("plots/dice.png").exists());

    // A second run has nothing to do.
    let (ok, log) = finished(run_snakemake(
        &snakemake,
        &work,
        &cohort,
        &out,
        "local",
        &["--cores", "2"],
    ));
    assert!(ok && log.contains("Nothing to be done"), "{log}");

    // Interrupted halfway: stop Snakemake as soon as some cases are done, run it again, and
    // only the missing ones are made.
    synthetic_cohort(&cohort, 12);
    let mut child = run_snakemake(&snakemake, &work, &cohort, &out, "local", &["--cores", "1"]);
    let statuses = |out: &Path| -> Vec<(String, std::time::SystemTime)> {
        let mut found: Vec<_> = std::fs::read_dir(out)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let status = e.path().join("status.txt");
                let time = std::fs::metadata(&status).ok()?.modified().ok()?;
                Some((e.file_name().to_string_lossy().to_string(), time))
            })
            .collect();
        found.sort();
        found
    };
    let before = statuses(&out).len();
    let start = std::time::Instant::now();
    while statuses(&out).len() < before + 2 && start.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    // SIGINT, as Ctrl+C: Snakemake stops its jobs and marks what was being written incomplete.
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let _ = child.wait();
    let done = statuses(&out);
    assert!(
        done.len() < 6 + 8,
        "the run was stopped before the end: {done:?}"
    );
    // What Snakemake plans now: every missing case, and a job it was writing when stopped
    // (marked incomplete), but none it had finished.
    let (ok, plan) = finished(run_snakemake(
        &snakemake,
        &work,
        &cohort,
        &out,
        "local",
        &["--dry-run"],
    ));
    assert!(ok, "{plan}");
    let planned: std::collections::BTreeSet<String> = plan
        .split("case=")
        .skip(1)
        .filter_map(|rest| rest.split_whitespace().next())
        .map(|c| c.trim_end_matches(',').to_string())
        .collect();
    for n in 0..12 {
        let case = format!("case_{n:05}");
        if !done.iter().any(|(c, _)| *c == case) {
            assert!(
                planned.contains(&case),
                "{case} missing but not planned:\n{plan}"
            );
        }
    }
    let kept: Vec<_> = done.iter().filter(|(c, _)| !planned.contains(c)).collect();
    assert!(
        // The six cases of the first run, and one or more of this one.
        kept.len() > 6,
        "finished cases are not planned again:\n{plan}"
    );
    let (ok, log) = finished(run_snakemake(
        &snakemake,
        &work,
        &cohort,
        &out,
        "local",
        &["--cores", "2"],
    ));
    assert!(ok, "{log}");
    let after = statuses(&out);
    assert_eq!(after.len(), 6 + 8, "every case recorded: {after:?}");
    for (case, time) in kept {
        let again = after.iter().find(|(c, _)| c == case).unwrap();
        assert_eq!(&again.1, time, "{case} was made again");
    }
    let rows = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(
        rows.lines().filter(|l| l.starts_with("case_")).count(),
        12 * 2
    );

    // The Kubernetes profile plans every job without a cluster. Its S3 storage would need
    // credentials even to look, so the plan is made against the filesystem storage provider.
    let fresh = dir.join("planned");
    let storage = dir.join("storage");
    let (ok, log) = finished(run_snakemake(
        &snakemake,
        &work,
        &cohort,
        &fresh,
        "kubernetes",
        &[
            "--dry-run",
            "--default-storage-provider",
            "fs",
            "--default-storage-prefix",
            storage.to_str().unwrap(),
        ],
    ));
    assert!(ok, "{log}");
    assert!(
        log.contains("surfaces") && log.contains("aggregate"),
        "{log}"
    );
    assert!(log.contains("surfaces        14"), "a job per case:\n{log}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Stops the test's Slurm daemons however the test ends.
struct LocalCluster(PathBuf);

impl Drop for LocalCluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(workflow_dir().join("slurm/local-cluster.sh"))
            .arg("stop")
            .arg(&self.0)
            .status();
    }
}

#[test]
fn the_slurm_profile_sends_every_job_through_sbatch_and_gives_the_same_csv() {
    let Some(snakemake) = snakemake() else {
        return;
    };
    let have_slurm = Command::new("slurmctld").arg("-V").output().is_ok()
        && Command::new("munged").arg("-V").output().is_ok();
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.stdout.starts_with(b"0\n"));
    if !have_slurm {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but slurm-wlm and munge are not installed"
        );
        println!("skipped: needs Debian's slurm-wlm and munge");
        return;
    }
    if !root {
        // slurmd runs jobs as their users, which takes root; no package can give that.
        println!("skipped: starting slurmd needs root");
        return;
    }
    let dir = scratch_dir("slurm");
    let (cohort, work, cluster) = (dir.join("cohort"), dir.join("work"), dir.join("cluster"));
    synthetic_cohort(&cohort, 3);
    std::fs::create_dir_all(cohort.join("empty")).unwrap();
    std::fs::create_dir_all(&work).unwrap();
    let started = Command::new("bash")
        .arg(workflow_dir().join("slurm/local-cluster.sh"))
        .arg("start")
        .arg(&cluster)
        .output()
        .unwrap();
    let _stop = LocalCluster(cluster.clone());
    assert!(
        started.status.success(),
        "{}",
        String::from_utf8_lossy(&started.stderr)
    );
    let conf = cluster.join("slurm.conf");
    let path = format!(
        "{}:{}",
        cluster.join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let theirs = batch_csv(&cohort, &dir.join("batch"));
    let out = dir.join("results");
    let config = [
        format!("cohort={}", cohort.display()),
        format!("out={}", out.display()),
    ];
    let run = snakemake_command(&snakemake, &work, "slurm", &config)
        .env("SLURM_CONF", &conf)
        .env("PATH", &path)
        // No accounting database here: job states from squeue, and no account to charge.
        .args([
            "--slurm-status-command",
            "squeue",
            "--slurm-no-account",
            "--slurm-init-seconds-before-status-checks",
            "1",
        ])
        .output()
        .unwrap();
    let log =
        String::from_utf8_lossy(&run.stdout).to_string() + &String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{log}");
    let ours = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(without_seconds(&ours), without_seconds(&theirs));
    // Every job (one per case, and the aggregate) ran as a Slurm batch job, as the job
    // completion log shows.
    let sacct = Command::new("sacct")
        .env("SLURM_CONF", &conf)
        .args([
            "--completion",
            "--noheader",
            "--parsable2",
            "--format=JobID,State",
        ])
        .output()
        .unwrap();
    let jobs = String::from_utf8_lossy(&sacct.stdout).to_string();
    let completed = jobs.lines().filter(|l| l.ends_with("|COMPLETED")).count();
    assert_eq!(completed, 4 + 1, "{jobs}\n{log}");
    assert!(log.contains("has been submitted with SLURM jobid"), "{log}");
    drop(_stop);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_manifest_cohort_is_described_meshed_and_rendered_case_by_case() {
    let Some(snakemake) = snakemake() else {
        return;
    };
    let Some(breast) = shared_data("rt-breast") else {
        return;
    };
    let dir = scratch_dir("manifest");
    let (cohort, work) = (dir.join("cohort"), dir.join("work"));
    synthetic_cohort(&cohort, 1);
    std::fs::create_dir_all(&work).unwrap();
    let ball = cohort.join("case_00000/segmentation.nii.gz");
    // A label map that is its own image, and a CT slice with a plan but no labels.
    let manifest = dir.join("cohort.csv");
    std::fs::write(
        &manifest,
        format!(
            "case,image,labels,plan\nball,{},{},\nbreast,{},,{}\n",
            ball.display(),
            ball.display(),
            breast.join("ct.0.dcm").display(),
            breast.join("rtplan.dcm").display()
        ),
    )
    .unwrap();
    let out = dir.join("results");
    let config = [
        format!("manifest={}", manifest.display()),
        format!("out={}", out.display()),
    ];
    let run = snakemake_command(&snakemake, &work, "local", &config)
        .args(["--cores", "2"])
        .output()
        .unwrap();
    let log =
        String::from_utf8_lossy(&run.stdout).to_string() + &String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{log}");
    let info = |case: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(case).join("info.json")).unwrap())
            .unwrap()
    };
    assert_eq!(info("ball")["size"], serde_json::json!([32, 32, 24]));
    assert_eq!(info("breast")["modality"], "CT");
    assert_eq!(
        std::fs::read_to_string(out.join("ball/status.txt")).unwrap(),
        "ok\n"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("failures.txt")).unwrap(),
        "breast: no label map (segmentation.nii.gz, or one file named *seg* or *label*)\n"
    );
    let drr = std::fs::read_to_string(out.join("breast/drr.txt")).unwrap();
    assert!(drr.starts_with("DRR 512x512 px of beam 1 (3 RAO)"), "{drr}");
    assert!(out.join("breast/drr.png").exists());
    let rows = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(rows.lines().filter(|l| l.starts_with("ball,")).count(), 2);
    std::fs::remove_dir_all(&dir).unwrap();
}
