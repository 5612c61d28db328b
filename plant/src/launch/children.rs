//! The run's child processes: one RSU per intersection and one vehicle per car, spawned in their own
//! process groups, watched while the run lasts, and reaped at its end.

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Proc, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use shared::policy::Policy;

/// What every child is told on its command line.
pub struct ChildArgs {
    pub run_id: String,
    pub fleet_path: PathBuf,
    pub faults_path: PathBuf,
    pub step_s: f64,
    pub seed: u64,
    pub policy: Policy,
    pub bare: bool,
    pub wake: transport::WakeKind,
}

/// One child process and the lockstep slot it answers for.
struct ChildProc {
    name: String,
    slot: usize,
    child: Child,
    /// Seen exited and reaped.
    exited: bool,
    /// Seen with every port (a vehicle started during the run).
    connected: bool,
    /// The ticks it was started in and seen exited in.
    started_k: u64,
    exited_k: Option<u64>,
}

/// One child as the manifest lists it.
pub struct ChildInfo {
    pub role: String,
    pub pid: u32,
    /// The tick it was started in (0: before the first) and seen exited in.
    pub started_k: u64,
    pub exited_k: Option<u64>,
}

/// A child that exited while the run expected it to answer: its slot, its name and
/// its exit status.
pub struct Death {
    pub slot: usize,
    pub process: String,
    pub status: String,
}

/// The children, in the order they were spawned: the RSUs, then the vehicles (those
/// present from the start, then each entering car's as it comes).
pub struct Children {
    procs: Vec<ChildProc>,
    /// Slot -> index in `procs` (`usize::MAX`: not spawned yet).
    by_slot: Vec<usize>,
    args: ChildArgs,
    vehicle_bin: PathBuf,
    /// The lockstep's tick, for the processes' lifetimes.
    now_k: u64,
}

impl Children {
    /// Spawn one RSU per intersection (`rsu_ids`, in fleet order: slot `ids.len()`
    /// and on) and the vehicle of every id (slot = its index) `present` says is on
    /// the road from the start. A lone RSU is `rsu`; an arterial's are `rsu
    /// <intersection id>`.
    pub fn spawn(
        args: ChildArgs,
        ids: &[u32],
        present: impl Fn(usize) -> bool,
        rsu_ids: &[u32],
    ) -> Result<Self> {
        let rsu_bin = sibling_binary("rsu")?;
        let mut children = Children {
            procs: Vec::with_capacity(ids.len() + rsu_ids.len()),
            by_slot: vec![usize::MAX; ids.len() + rsu_ids.len()],
            args,
            vehicle_bin: sibling_binary("vehicle")?,
            now_k: 0,
        };
        for (index, intersection_id) in rsu_ids.iter().enumerate() {
            let slot = ids.len() + index;
            let mut rsu = child_command(&rsu_bin, &children.args);
            rsu.arg("--slot")
                .arg(slot.to_string())
                .arg("--intersection")
                .arg(index.to_string())
                .arg("--policy")
                .arg(children.args.policy.name());
            let name = match rsu_ids.len() {
                1 => "rsu".to_string(),
                _ => format!("rsu {intersection_id}"),
            };
            children.push(name, slot, &mut rsu, &rsu_bin)?;
        }
        for (slot, &id) in ids.iter().enumerate().filter(|(slot, _)| present(*slot)) {
            children.spawn_vehicle(slot, id)?;
        }
        Ok(children)
    }

    /// Spawn the vehicle process of car `id` (lockstep slot `slot`).
    pub fn spawn_vehicle(&mut self, slot: usize, id: u32) -> Result<()> {
        let mut v = child_command(&self.vehicle_bin, &self.args);
        v.arg("--id")
            .arg(id.to_string())
            .arg("--slot")
            .arg(slot.to_string())
            .arg("--policy")
            .arg(self.args.policy.name());
        let bin = self.vehicle_bin.clone();
        self.push(format!("vehicle {id}"), slot, &mut v, &bin)
    }

    /// Whether the process of `slot` has been started.
    pub fn spawned(&self, slot: usize) -> bool {
        self.by_slot[slot] != usize::MAX
    }

    /// Whether the process of `slot` was seen with every port.
    pub fn connected(&self, slot: usize) -> bool {
        self.procs
            .get(self.by_slot[slot])
            .is_some_and(|p| p.connected)
    }

    pub fn mark_connected(&mut self, slot: usize) {
        if let Some(p) = self.procs.get_mut(self.by_slot[slot]) {
            p.connected = true;
        }
    }

    /// The lockstep is at tick `k` (the processes' lifetimes are told in ticks).
    pub fn set_tick(&mut self, k: u64) {
        self.now_k = k;
    }

    fn push(&mut self, name: String, slot: usize, cmd: &mut Proc, bin: &Path) -> Result<()> {
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", bin.display()))?;
        self.by_slot[slot] = self.procs.len();
        self.procs.push(ChildProc {
            name,
            slot,
            child,
            exited: false,
            connected: false,
            started_k: self.now_k,
            exited_k: None,
        });
        Ok(())
    }

    /// Children that have exited since the last look, in spawn order.
    pub fn newly_dead(&mut self) -> Vec<Death> {
        let mut out = Vec::new();
        for p in self.procs.iter_mut().filter(|p| !p.exited) {
            if let Ok(Some(status)) = p.child.try_wait() {
                p.exited = true;
                p.exited_k = Some(self.now_k);
                out.push(Death {
                    slot: p.slot,
                    process: p.name.clone(),
                    status: status.to_string(),
                });
            }
        }
        out
    }

    /// The process of `slot` stopped answering (stopped, or stuck): kill it, reap it,
    /// and report it as a death (None if it had already exited).
    pub fn kill_hung(&mut self, slot: usize, why: &str) -> Option<Death> {
        let p = self
            .procs
            .get_mut(self.by_slot[slot])
            .filter(|p| !p.exited)?;
        let _ = p.child.kill();
        let _: std::io::Result<ExitStatus> = p.child.wait();
        p.exited = true;
        p.exited_k = Some(self.now_k);
        Some(Death {
            slot,
            process: p.name.clone(),
            status: format!("{why}; killed"),
        })
    }

    /// Whether the process of `slot` was seen exited (and reaped).
    pub fn reaped(&self, slot: usize) -> bool {
        self.procs.get(self.by_slot[slot]).is_some_and(|p| p.exited)
    }

    /// Reap the process of `slot` if it has exited.
    pub fn try_reap(&mut self, slot: usize) {
        if let Some(p) = self.procs.get_mut(self.by_slot[slot]).filter(|p| !p.exited) {
            p.exited = matches!(p.child.try_wait(), Ok(Some(_)));
            p.exited_k = p.exited.then_some(self.now_k);
        }
    }

    /// Wait for the process of `slot` to exit by itself, and kill it if it is still
    /// alive after `limit`; either way it is reaped.
    pub fn wait_exit(&mut self, slot: usize, limit: Duration) {
        let Some(p) = self.procs.get_mut(self.by_slot[slot]).filter(|p| !p.exited) else {
            return;
        };
        let start = Instant::now();
        while matches!(p.child.try_wait(), Ok(None)) {
            if start.elapsed() > limit {
                let _ = p.child.kill();
                let _: std::io::Result<ExitStatus> = p.child.wait();
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        p.exited = true;
        p.exited_k = Some(self.now_k);
    }

    /// Start-up: every child still running, or which one is not.
    pub fn check_alive(&mut self) -> Result<(), String> {
        for p in &mut self.procs {
            if let Ok(Some(status)) = p.child.try_wait() {
                return Err(format!("{} exited early ({status})", p.name));
            }
        }
        Ok(())
    }

    /// Wait up to `grace` for every child to exit by itself, then kill the rest.
    pub fn reap(&mut self, grace: Duration) {
        let start = Instant::now();
        for p in &mut self.procs {
            loop {
                match p.child.try_wait() {
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) if start.elapsed() < grace => {
                        std::thread::sleep(Duration::from_millis(5))
                    }
                    Ok(None) => {
                        let _ = p.child.kill();
                        let _: std::io::Result<ExitStatus> = p.child.wait();
                        break;
                    }
                }
            }
        }
    }

    /// Every child, in spawn order.
    pub fn pids(&self) -> Vec<ChildInfo> {
        self.procs
            .iter()
            .map(|p| ChildInfo {
                role: p.name.clone(),
                pid: p.child.id(),
                started_k: p.started_k,
                exited_k: p.exited_k,
            })
            .collect()
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.reap(Duration::from_millis(0));
    }
}

fn child_command(bin: &Path, a: &ChildArgs) -> Proc {
    let mut p = Proc::new(bin);
    p.arg("--run-id")
        .arg(&a.run_id)
        .arg("--fleet")
        .arg(&a.fleet_path)
        .arg("--step")
        .arg(a.step_s.to_string())
        .arg("--seed")
        .arg(a.seed.to_string())
        .arg("--faults")
        .arg(&a.faults_path)
        .arg("--wake")
        .arg(a.wake.name())
        .stdin(Stdio::null());
    if a.bare {
        p.arg("--bare");
    }
    // Own process group: a Ctrl-C in the terminal reaches the plant alone, which then
    // stops its children cleanly.
    std::os::unix::process::CommandExt::process_group(&mut p, 0);
    // It dies with the plant (`transport::die_with_the_plant`, its first step, from
    // the plant's pid in the run id). No pre-exec hook and no change to the
    // environment here: the spawn stays a `posix_spawn` that does not copy the
    // plant's page tables as a fork does, nor the environment (an allocation per
    // variable).
    p
}

/// Both child binaries are where the plant finds them, and of its own version
/// (before anything is started); the build's fingerprint is taken now, for the
/// manifest at the end.
pub fn check_binaries() -> Result<()> {
    for name in ["rsu", "vehicle"] {
        check_version(&sibling_binary(name)?, name)?;
    }
    super::build::build_id()?;
    Ok(())
}

/// A child binary: next to the plant (a build's `target/release`, or the folder
/// `cargo install` put all three in), or else the first on `PATH`.
pub(super) fn sibling_binary(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the plant executable")?;
    let dir = exe
        .parent()
        .ok_or_else(|| anyhow!("the plant executable has no folder"))?;
    let next_to = dir.join(name);
    if next_to.is_file() {
        return Ok(next_to);
    }
    let on_path = std::env::var_os("PATH")
        .iter()
        .flat_map(std::env::split_paths)
        .map(|d| d.join(name))
        .find(|p| p.is_file());
    on_path.ok_or_else(|| {
        anyhow!(
            "the `{name}` binary is neither next to plant ({}) nor on PATH; build all three \
             with `cargo build --release` (the README's run command does), or install them \
             with `cargo install --path rsu` and `--path vehicle` beside `--path plant`",
            next_to.display()
        )
    })
}

/// A child of another version than the plant would speak another protocol: refused
/// with both versions named (`<name> --version` prints `<name> <version>`).
fn check_version(path: &Path, name: &str) -> Result<()> {
    let out = std::process::Command::new(path)
        .arg("--version")
        .output()
        .with_context(|| format!("running {} --version", path.display()))?;
    let said = String::from_utf8_lossy(&out.stdout);
    let version = said.trim().strip_prefix(name).map(str::trim);
    let ours = env!("CARGO_PKG_VERSION");
    if version != Some(ours) {
        bail!(
            "{} is {}, but plant is {ours}: install or build all three from one checkout",
            path.display(),
            version.map_or_else(
                || format!("not a `{name}` (it said {:?})", said.trim()),
                |v| format!("version {v}")
            )
        );
    }
    Ok(())
}
