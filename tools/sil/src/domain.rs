//! The isolation of a run: its [`Domain`] (the iceoryx2 prefix of every shared-memory object and
//! a root directory of its own), and the cleanup of what dead nodes, dead runs and finished runs
//! leave behind.

use super::ports::{Ipc, ix};
use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::prelude::{CallbackProgression, Config, FileName, Node, NodeState, Path, SemanticString};
use std::path::{Path as StdPath, PathBuf};

/// An isolated iceoryx2 domain: the prefix of every resource and a root directory of its own.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Domain {
    name: String,
}

impl Domain {
    /// A fresh domain for a run of `seed` started by this process: `ldr<pid>s<seed>n<nonce>_`.
    pub fn unique(seed: u64) -> Domain {
        let nonce = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos() ^ (d.as_secs() as u32).rotate_left(7));
        Domain { name: format!("ldr{}s{}n{:08x}_", std::process::id(), seed, nonce) }
    }

    /// A domain by name (as passed to the child processes).
    pub fn named(name: &str) -> Result<Domain> {
        if name.is_empty() || name.len() > 48 || !name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
            bail!("domain `{name}`: expected 1-48 characters from [A-Za-z0-9_]");
        }
        Ok(Domain { name: name.to_owned() })
    }

    /// The name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Directory holding every domain's root.
    pub fn base_dir() -> PathBuf {
        std::env::temp_dir().join("lander-sil")
    }

    /// This domain's root directory.
    pub fn root(&self) -> PathBuf {
        Self::base_dir().join(&self.name)
    }

    /// PID of the supervisor that created the domain, from its name.
    pub fn owner_pid(&self) -> Option<u32> {
        self.name.strip_prefix("ldr")?.split('s').next()?.parse().ok()
    }

    /// Whether the supervisor that created the domain still runs (a domain whose name carries no
    /// owner has none to lose).
    pub fn owner_alive(&self) -> bool {
        self.owner_pid().is_none_or(pid_alive)
    }

    /// The iceoryx2 configuration of the domain.
    pub fn config(&self) -> Result<Config> {
        let root = self.root();
        std::fs::create_dir_all(&root).with_context(|| format!("creating {}", root.display()))?;
        let mut cfg = Config::default();
        cfg.global.prefix = ix(FileName::new(self.name.as_bytes()), "domain prefix")?;
        let mut text = root.to_str().ok_or_else(|| anyhow!("temporary directory is not UTF-8"))?.to_owned();
        if !text.ends_with('/') {
            text.push('/');
        }
        cfg.global.set_root_path(&ix(Path::new(text.as_bytes()), "domain root path")?);
        Ok(cfg)
    }
}

/// Removes the stale resources of every dead node in the domain of `cfg`; returns how many.
pub fn cleanup_dead_nodes(cfg: &Config) -> usize {
    let mut dead = Vec::new();
    let _ = Node::<Ipc>::list(cfg, |n| {
        if let NodeState::Dead(v) = n {
            dead.push(v);
        }
        CallbackProgression::Continue
    });
    dead.into_iter().filter(|v| v.clone().try_remove_stale_resources().is_ok()).count()
}

/// Removes everything a domain left behind: its root directory and every shared-memory object
/// under its prefix (among them iceoryx2's per-domain management segment, which no node owns).
/// Only for a domain none of whose processes runs any more: the prefix is unique to one run, so
/// nothing else can be under it.
pub fn remove_domain(d: &Domain) {
    let _ = std::fs::remove_dir_all(d.root());
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(d.name()) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// A child process leaving its domain. If the supervisor is gone (killed), nobody else will
/// clean up: the last process out removes the domain (its directory and shared memory) once no
/// live node is left in it, waiting up to half a second for the others to leave first.
pub fn leave(d: &Domain) {
    if d.owner_alive() {
        return;
    }
    let Ok(cfg) = d.config() else { return };
    for _ in 0..25 {
        let mut alive = false;
        let _ = Node::<Ipc>::list(&cfg, |n| {
            alive |= matches!(n, NodeState::Alive(_));
            CallbackProgression::Continue
        });
        if !alive {
            cleanup_dead_nodes(&cfg);
            remove_domain(d);
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

fn pid_alive(pid: u32) -> bool {
    // Linux: a process exists while /proc/<pid> does (iceoryx2's ipc service is POSIX anyway).
    StdPath::new("/proc").join(pid.to_string()).exists()
}

/// Removes domains left behind by supervisors that died: their dead nodes' resources, then the
/// directory and shared memory. Domains of live supervisors (parallel runs), and domains in which
/// some node is still alive, are not touched. Returns how many were removed.
pub fn cleanup_stale_domains() -> usize {
    let Ok(entries) = std::fs::read_dir(Domain::base_dir()) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let Some(name) = e.file_name().to_str().map(str::to_owned) else { continue };
        let Ok(d) = Domain::named(&name) else { continue };
        let Some(pid) = d.owner_pid() else { continue };
        if pid == std::process::id() || pid_alive(pid) {
            continue;
        }
        let Ok(cfg) = d.config() else { continue };
        // A process of the dead supervisor may still run (an orphan): leave its domain alone.
        let mut alive = false;
        let _ = Node::<Ipc>::list(&cfg, |n| {
            alive |= matches!(n, NodeState::Alive(_));
            CallbackProgression::Continue
        });
        if alive {
            continue;
        }
        cleanup_dead_nodes(&cfg);
        remove_domain(&d);
        removed += 1;
    }
    removed
}
