//! A run's private iceoryx2 domain in `/dev/shm`, the permissions of its files, and
//! the clean-up of what a run (or a dead one) leaves there.

use super::*;

/// A run's private iceoryx2 domain: every file it makes starts with `prefix()` in
/// `/dev/shm`, and its root directory (static configs, node monitors, event sockets)
/// is `/dev/shm/<prefix>root/`, on tmpfs, so nothing of a run touches a real disk and
/// one `remove_domain_files` takes it all away.
#[derive(Debug, Clone)]
pub struct Domain {
    run_id: String,
    config: Config,
}

impl Domain {
    /// `run_id` must be short ASCII alphanumerics (the launcher uses `p<pid>`).
    pub fn new(run_id: &str) -> Result<Self, TransportError> {
        let cfg_err = |d: String| TransportError::Config {
            run_id: run_id.to_string(),
            detail: d,
        };
        if run_id.is_empty() || !run_id.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(cfg_err("run id must be ASCII letters and digits".into()));
        }
        // iceoryx2 warns that no config file was loaded: we configure it in code, on
        // purpose. IOX2_LOG_LEVEL still raises it when debugging.
        set_log_level_from_env_or(LogLevel::Error);
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(Self::prefix_of(run_id).as_bytes()).map_err(|e| cfg_err(detail(e)))?;
        let root = format!("{}/{}root/", SHM_DIR, Self::prefix_of(run_id));
        config
            .global
            .set_root_path(&Path::new(root.as_bytes()).map_err(|e| cfg_err(detail(e)))?);
        // A node going out of scope does not clean up after dead nodes: a child killed
        // while it was still creating a port leaves a connection half made, and
        // iceoryx2's clean-up then waits for it to be finished, for ever (the plant
        // hung so in about one start-up timeout of ten). The domain is the run's alone
        // and the launcher removes all of it when the run ends (`remove_domain_files`).
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.service.cleanup_dead_nodes_on_open = false;
        Ok(Self {
            run_id: run_id.to_string(),
            config,
        })
    }

    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    pub fn prefix_of(run_id: &str) -> String {
        format!("v2x_{run_id}_")
    }

    pub fn prefix(&self) -> String {
        Self::prefix_of(&self.run_id)
    }

    pub fn root_dir(&self) -> PathBuf {
        PathBuf::from(format!("{}/{}root", SHM_DIR, self.prefix()))
    }

    /// Our process owns signals (the plant's Ctrl-C handling, the children's parent
    /// watch), so iceoryx2 must not install its own handlers.
    pub fn node(&self, name: &str) -> Result<IpcNode, TransportError> {
        node_on::<ipc::Service>(&self.config, name)
    }

    /// The configuration of the barrier's own domain (`barrier.rs`): the run's, with
    /// prefix `v2x_<run>_sem_` and root `/dev/shm/v2x_<run>_sem_root/`, so it is
    /// removed with the run and invisible to a process on the ordinary domain.
    pub(crate) fn barrier_config(&self) -> Result<Config, TransportError> {
        let cfg_err = |d: String| TransportError::Config {
            run_id: self.run_id.clone(),
            detail: d,
        };
        let prefix = format!("{}sem_", self.prefix());
        let mut config = self.config.clone();
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| cfg_err(detail(e)))?;
        let root = format!("{SHM_DIR}/{prefix}root/");
        config
            .global
            .set_root_path(&Path::new(root.as_bytes()).map_err(|e| cfg_err(detail(e)))?);
        Ok(config)
    }
}

/// A node of service variant `S` on `config`, without iceoryx2's signal handlers.
pub(crate) fn node_on<S: iceoryx2::service::Service>(
    config: &Config,
    name: &str,
) -> Result<Node<S>, TransportError> {
    let err = |d: String| TransportError::NodeCreation {
        node: name.to_string(),
        detail: d,
    };
    let node_name = NodeName::new(name).map_err(|e| err(detail(e)))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| err(detail(e)))
}

/// Remove every file and directory of the run `run_id` from `/dev/shm`. Call only when
/// none of the run's processes is alive. Returns how many entries it removed.
pub fn remove_domain_files(run_id: &str) -> usize {
    remove_with_prefix(&Domain::prefix_of(run_id))
}

/// Take group and other permissions off every file and folder of the run's domain in
/// `/dev/shm` (iceoryx2 makes its node counter world-writable and its folders
/// group-readable). Returns how many entries were changed.
pub fn restrict_domain_permissions(run_id: &str) -> usize {
    use std::os::unix::fs::PermissionsExt;
    fn tighten(path: &std::path::Path, changed: &mut usize) {
        let Ok(meta) = std::fs::symlink_metadata(path) else {
            return;
        };
        if meta.file_type().is_symlink() {
            return;
        }
        let mode = meta.permissions().mode();
        if mode & 0o077 != 0
            && std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode & 0o700)).is_ok()
        {
            *changed += 1;
        }
        if meta.is_dir()
            && let Ok(entries) = std::fs::read_dir(path)
        {
            for e in entries.flatten() {
                tighten(&e.path(), changed);
            }
        }
    }
    let prefix = Domain::prefix_of(run_id);
    let mut changed = 0;
    if let Ok(entries) = std::fs::read_dir(SHM_DIR) {
        for e in entries.flatten() {
            if e.file_name()
                .to_str()
                .is_some_and(|n| n.starts_with(&prefix))
            {
                tighten(&e.path(), &mut changed);
            }
        }
    }
    changed
}

/// Files a process creates from now on are its owner's alone (umask 077): what the
/// RSU and vehicle processes create is shared memory and nothing a user reads.
pub fn private_files_from_now_on() {
    // SAFETY: umask only sets the process's file-creation mask; it cannot fail.
    unsafe {
        libc::umask(0o077);
    }
}

fn remove_with_prefix(prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if !name.starts_with(prefix) {
            continue;
        }
        let path = entry.path();
        let ok = if path.is_dir() {
            std::fs::remove_dir_all(&path).is_ok()
        } else {
            std::fs::remove_file(&path).is_ok()
        };
        removed += ok as usize;
    }
    removed
}

/// The pid of the plant that made run `run_id`: run ids are `p<pid>`, or `p<pid>r<n>`
/// for several runs of one launcher (a sweep).
pub fn launcher_pid(run_id: &str) -> Option<u32> {
    let digits: String = run_id
        .strip_prefix('p')?
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().ok()
}

/// Run ids in `/dev/shm` whose launcher (`p<pid>...`) is no longer a live `plant`.
pub fn stale_run_ids() -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    let mut ids: Vec<String> = entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let rest = name.strip_prefix("v2x_")?;
            let run_id = rest.split('_').next()?.to_string();
            let pid = launcher_pid(&run_id)?;
            (!launcher_alive(pid)).then_some(run_id)
        })
        .collect();
    ids.sort();
    ids.dedup();
    ids
}

fn launcher_alive(pid: u32) -> bool {
    let comm = StdPath::new("/proc").join(pid.to_string()).join("comm");
    match std::fs::read_to_string(comm) {
        Ok(name) => name.trim() == "plant",
        Err(_) => false,
    }
}

/// Raise the soft open-file limit to the hard limit: iceoryx2 uses several descriptors
/// per port, and a fleet outgrows the usual 1024 (it then stalls silently).
pub fn raise_nofile_limit() -> u64 {
    // SAFETY: getrlimit/setrlimit only read and write the struct we pass.
    unsafe {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) != 0 {
            return 0;
        }
        if lim.rlim_cur < lim.rlim_max {
            lim.rlim_cur = lim.rlim_max;
            libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
        }
        lim.rlim_cur
    }
}
