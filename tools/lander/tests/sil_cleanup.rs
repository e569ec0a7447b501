//! A supervisor killed with SIGKILL leaves nothing of its run behind: its children (orphans) see
//! it gone, end the run (the plant publishes the end, the recorder closes the recording), and the
//! last one out removes the run's domain; within 2 s no process, no shared memory and no file of
//! the run is left, and the recording reads up to its end.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Processes (not zombies) whose command line names the domain `name`.
fn processes_of(name: &str) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            String::from_utf8_lossy(&cmdline).contains(name)
        })
        .collect()
}

/// Shared-memory objects under the domain's prefix.
fn shared_memory_of(name: &str) -> usize {
    std::fs::read_dir("/dev/shm")
        .map(|d| d.flatten().filter(|e| e.file_name().to_string_lossy().starts_with(name)).count())
        .unwrap_or(0)
}

/// The domain directory of the run of supervisor `pid` and `seed`, once it exists.
fn domain_of(pid: u32, seed: u64) -> Option<PathBuf> {
    let prefix = format!("ldr{pid}s{seed}n");
    std::fs::read_dir(sil::Domain::base_dir())
        .ok()?
        .flatten()
        .find(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
}

fn name_of(domain: &Path) -> String {
    domain.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

#[test]
fn a_killed_supervisor_leaves_no_process_shared_memory_or_file_of_its_run() {
    let seed = 31;
    let record = std::env::temp_dir().join(format!("lander-test-killed-supervisor-{}.mcap", std::process::id()));
    let mut supervisor = Command::new(env!("CARGO_BIN_EXE_lander"))
        .args(["sil", "--seed", &seed.to_string(), "--realtime", "--frames", "20000", "--no-lincov", "--record"])
        .arg(&record)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = supervisor.id();
    // Wait for the plant, the host and the recorder to fly (a 400 s run, paced).
    let t0 = Instant::now();
    let domain = loop {
        if let Some(d) = domain_of(pid, seed)
            && processes_of(&name_of(&d)).len() == 3
        {
            break d;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "the run's three processes did not start");
        std::thread::sleep(Duration::from_millis(20));
    };
    let name = name_of(&domain);
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(processes_of(&name).len(), 3, "a process of the run ended before the supervisor was killed");
    supervisor.kill().unwrap();
    supervisor.wait().unwrap();
    let killed = Instant::now();
    loop {
        let (procs, shm, dir) = (processes_of(&name), shared_memory_of(&name), domain.exists());
        if procs.is_empty() && shm == 0 && !dir {
            eprintln!("the run was gone {:.0} ms after the kill", killed.elapsed().as_secs_f64() * 1e3);
            break;
        }
        assert!(
            killed.elapsed() < Duration::from_secs(2),
            "2 s after the kill: processes {procs:?}, {shm} shared-memory objects, domain directory there: {dir}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // The recording was closed, not torn: `lander report` reads it to the abandoned run's end.
    let out = Command::new(env!("CARGO_BIN_EXE_lander")).arg("report").arg(&record).arg("--json").output().unwrap();
    let _ = std::fs::remove_file(&record);
    assert!(out.status.success(), "report: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["complete"], true, "{v}");
}
