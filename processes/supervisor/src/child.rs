//! Child processes: spawn in an own process group, pin, reap, restart policy, stop.
//!
//! ```no_run
//! use rcmot_supervisor::child::{Child, Launch};
//! use rcmot_supervisor::config::RestartPolicy;
//! let launch = Launch {
//!     name: "sleeper".into(),
//!     program: "/bin/sleep".into(),
//!     args: vec!["10".into()],
//!     env: vec![],
//!     core: None,
//!     realtime_priority: None,
//!     restart: RestartPolicy::Never,
//!     max_restarts: 0,
//!     restart_delay: std::time::Duration::ZERO,
//!     restart_window: std::time::Duration::from_secs(60),
//!     log_path: None,
//! };
//! let mut c = Child::new(launch);
//! c.start().unwrap();
//! c.signal(libc::SIGTERM);
//! ```

use crate::config::RestartPolicy;
use std::collections::VecDeque;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Everything needed to (re)start one child.
#[derive(Debug, Clone)]
pub struct Launch {
    /// Process name (pipeline `name`).
    pub name: String,
    /// Resolved executable.
    pub program: PathBuf,
    /// Arguments, placeholders filled in.
    pub args: Vec<String>,
    /// Extra environment.
    pub env: Vec<(String, String)>,
    /// Core to pin to (`sched_setaffinity` before exec).
    pub core: Option<usize>,
    /// SCHED_FIFO priority (set from the supervisor after spawn; warns when not permitted).
    pub realtime_priority: Option<i32>,
    /// Restart policy.
    pub restart: RestartPolicy,
    /// Restarts allowed within `restart_window`.
    pub max_restarts: u32,
    /// Delay before a restart.
    pub restart_delay: Duration,
    /// Window over which restarts count.
    pub restart_window: Duration,
    /// File that receives the child's stdout and stderr (appended; `None` = inherit).
    pub log_path: Option<PathBuf>,
}

/// Life-cycle state of a child as shown in the status line and the report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ChildState {
    /// Not started yet.
    Pending,
    /// Running with this pid.
    Running(u32),
    /// Exited; waiting `restart_delay` before the restart.
    Restarting {
        /// Why it ended.
        exit: String,
    },
    /// Exited with status 0 (no restart).
    Exited,
    /// Ended in failure and will not be restarted (policy `never`, or `max_restarts` reached).
    Failed {
        /// Why it ended.
        exit: String,
        /// True when the supervisor gave up after `max_restarts`.
        gave_up: bool,
    },
    /// Stopped by the supervisor at shutdown.
    Stopped {
        /// How it ended (`exit 0`, `SIGKILL after grace` ...).
        exit: String,
    },
}

impl ChildState {
    /// Short word for status lines.
    pub fn word(&self) -> &'static str {
        match self {
            Self::Pending => "pending",
            Self::Running(_) => "running",
            Self::Restarting { .. } => "restarting",
            Self::Exited => "exited",
            Self::Failed { gave_up: true, .. } => "gave-up",
            Self::Failed { .. } => "failed",
            Self::Stopped { .. } => "stopped",
        }
    }
}

/// Error of [`Child::start`].
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    /// `fork`/`exec` failed (missing file, no permission ...).
    #[error("cannot start process {name:?} ({program}): {source}")]
    Spawn {
        /// Process name.
        name: String,
        /// Executable.
        program: String,
        /// OS error.
        source: std::io::Error,
    },
    /// The log file could not be opened.
    #[error("cannot open log file {path} of process {name:?}: {source}")]
    Log {
        /// Process name.
        name: String,
        /// The log file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
}

/// What [`Child::poll`] observed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PollEvent {
    /// Nothing changed.
    None,
    /// The child ended (reaped); `pid` is the old pid, whose iceoryx2 node may need cleanup.
    Ended {
        /// Pid of the process that ended.
        pid: u32,
        /// `exit N` / `signal N (SIGKILL)`.
        exit: String,
        /// Whether a restart is scheduled.
        will_restart: bool,
    },
    /// The restart delay passed: the caller should clean up and call [`Child::start`].
    RestartDue,
}

/// One supervised child.
#[derive(Debug)]
pub struct Child {
    /// How to start it.
    pub launch: Launch,
    /// Current state.
    pub state: ChildState,
    /// Restarts done so far (whole run).
    pub restarts: u32,
    /// Starts done so far (whole run): the next start gets this as
    /// [`rcmot_ipc::START_GENERATION_ENV`].
    pub starts: u64,
    /// Warnings collected while starting (pinning, real-time fallback).
    pub warnings: Vec<String>,
    proc: Option<std::process::Child>,
    restart_at: Option<Instant>,
    recent_restarts: VecDeque<Instant>,
    stop_requested: bool,
}

impl Child {
    /// A child that is not started yet.
    pub fn new(launch: Launch) -> Self {
        Self {
            launch,
            state: ChildState::Pending,
            restarts: 0,
            starts: 0,
            warnings: Vec::new(),
            proc: None,
            restart_at: None,
            recent_restarts: VecDeque::new(),
            stop_requested: false,
        }
    }

    /// Pid while running.
    pub fn pid(&self) -> Option<u32> {
        self.proc.as_ref().map(std::process::Child::id)
    }

    /// Spawns the process in its own process group (so a terminal's Ctrl-C reaches only the
    /// supervisor, which forwards it), pinned to `core` when given, with
    /// [`rcmot_ipc::START_GENERATION_ENV`] = the number of earlier starts, and a parent-death
    /// signal: when the supervisor's thread that started it dies (even by SIGKILL), the child
    /// gets SIGTERM and shuts down cleanly. systemd's notify variables are not passed on.
    pub fn start(&mut self) -> Result<u32, SpawnError> {
        let l = &self.launch;
        let mut cmd = Command::new(&l.program);
        cmd.args(&l.args)
            .envs(l.env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
            .env(rcmot_ipc::START_GENERATION_ENV, self.starts.to_string())
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .env_remove("WATCHDOG_PID")
            .stdin(Stdio::null())
            .process_group(0);
        // SAFETY: getpid has no preconditions.
        let supervisor_pid = unsafe { libc::getpid() };
        // SAFETY: the closure runs between fork and exec and only calls the async-signal-safe
        // `prctl`, `getppid` and `_exit` syscalls; it allocates nothing.
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM, 0, 0, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The supervisor may have died between fork and prctl: then the signal never
                // comes, and the parent is no longer the supervisor.
                if libc::getppid() != supervisor_pid {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        if let Some(path) = &l.log_path {
            let open = || {
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(path)
            };
            let io_err = |source| SpawnError::Log {
                name: l.name.clone(),
                path: path.clone(),
                source,
            };
            let out = open().map_err(io_err)?;
            let err = out.try_clone().map_err(io_err)?;
            cmd.stdout(out).stderr(err);
        }
        if let Some(core) = l.core {
            // SAFETY: the closure runs between fork and exec and only calls the async-signal-safe
            // `sched_setaffinity` syscall on a stack-local cpu_set_t; it allocates nothing.
            unsafe {
                cmd.pre_exec(move || {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    libc::CPU_SET(core, &mut set);
                    // Ignore failure (core absent): the parent already warned about it.
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
                    Ok(())
                });
            }
        }
        let proc = cmd.spawn().map_err(|source| SpawnError::Spawn {
            name: l.name.clone(),
            program: l.program.display().to_string(),
            source,
        })?;
        let pid = proc.id();
        if let Some(prio) = l.realtime_priority
            && let Err(e) = set_fifo(pid, prio)
        {
            let w = format!(
                "{}: SCHED_FIFO priority {prio} not permitted ({e}); running with normal scheduling \
                 (grant CAP_SYS_NICE or set an rtprio limit to enable real-time mode)",
                l.name
            );
            tracing::warn!("{w}");
            self.warnings.push(w);
        }
        tracing::debug!(name = %l.name, pid, generation = self.starts, "started");
        self.starts += 1;
        self.proc = Some(proc);
        self.state = ChildState::Running(pid);
        self.restart_at = None;
        Ok(pid)
    }

    /// Reaps the child if it ended (`waitpid(WNOHANG)`) and applies the restart policy; reports a
    /// due restart once its delay passed.
    pub fn poll(&mut self, now: Instant) -> PollEvent {
        if let Some(at) = self.restart_at {
            if now >= at && !self.stop_requested {
                self.restart_at = None;
                return PollEvent::RestartDue;
            }
            return PollEvent::None;
        }
        let Some(proc) = self.proc.as_mut() else {
            return PollEvent::None;
        };
        let status = match proc.try_wait() {
            Ok(Some(s)) => s,
            Ok(None) => return PollEvent::None,
            Err(e) => {
                tracing::warn!(name = %self.launch.name, "waitpid failed: {e}");
                return PollEvent::None;
            }
        };
        let pid = proc.id();
        self.proc = None;
        let exit = describe_exit(status);
        if self.stop_requested {
            self.state = ChildState::Stopped { exit: exit.clone() };
            return PollEvent::Ended {
                pid,
                exit,
                will_restart: false,
            };
        }
        let failed = !status.success();
        if !failed {
            tracing::info!(name = %self.launch.name, "exited normally");
            self.state = ChildState::Exited;
            return PollEvent::Ended {
                pid,
                exit,
                will_restart: false,
            };
        }
        match self.launch.restart {
            RestartPolicy::Never => {
                tracing::warn!(name = %self.launch.name, "{exit}; restart policy `never`");
                self.state = ChildState::Failed {
                    exit: exit.clone(),
                    gave_up: false,
                };
                PollEvent::Ended {
                    pid,
                    exit,
                    will_restart: false,
                }
            }
            RestartPolicy::OnFailure => {
                while self
                    .recent_restarts
                    .front()
                    .is_some_and(|t| now.duration_since(*t) > self.launch.restart_window)
                {
                    self.recent_restarts.pop_front();
                }
                if self.recent_restarts.len() as u32 >= self.launch.max_restarts {
                    tracing::error!(
                        name = %self.launch.name,
                        "{exit}; giving up after {} restarts within {:.0} s (max_restarts)",
                        self.recent_restarts.len(),
                        self.launch.restart_window.as_secs_f64()
                    );
                    self.state = ChildState::Failed {
                        exit: exit.clone(),
                        gave_up: true,
                    };
                    return PollEvent::Ended {
                        pid,
                        exit,
                        will_restart: false,
                    };
                }
                tracing::warn!(
                    name = %self.launch.name,
                    "{exit}; restarting in {} ms",
                    self.launch.restart_delay.as_millis()
                );
                self.recent_restarts.push_back(now);
                self.restarts += 1;
                self.restart_at = Some(now + self.launch.restart_delay);
                self.state = ChildState::Restarting { exit: exit.clone() };
                PollEvent::Ended {
                    pid,
                    exit,
                    will_restart: true,
                }
            }
        }
    }

    /// Sends `sig` to the child's process group (the child and anything it spawned).
    pub fn signal(&self, sig: libc::c_int) {
        if let Some(pid) = self.pid() {
            let Ok(pgid) = libc::pid_t::try_from(pid) else {
                return;
            };
            // SAFETY: plain syscall; the group id is the pid of a child we spawned with
            // `process_group(0)` and have not reaped yet, so it cannot name a foreign group.
            unsafe {
                libc::kill(-pgid, sig);
            }
        }
    }

    /// Marks the child as being stopped (no restart on exit), cancels a pending restart and
    /// sends SIGTERM.
    pub fn request_stop(&mut self) {
        self.stop_requested = true;
        if self.restart_at.take().is_some() {
            self.state = ChildState::Stopped {
                exit: "not restarted (shutdown)".into(),
            };
        }
        self.signal(libc::SIGTERM);
    }

    /// True while a process is alive (not yet reaped).
    pub fn is_alive(&self) -> bool {
        self.proc.is_some()
    }

    /// SIGKILLs the group and reaps the child (blocking); records how it ended.
    pub fn kill_and_reap(&mut self, why: &str) -> Option<u32> {
        self.signal(libc::SIGKILL);
        let mut proc = self.proc.take()?;
        let pid = proc.id();
        let exit = match proc.wait() {
            Ok(s) => describe_exit(s),
            Err(e) => format!("wait failed: {e}"),
        };
        self.state = ChildState::Stopped {
            exit: format!("{exit} ({why})"),
        };
        Some(pid)
    }
}

/// `exit N` or `signal N (NAME)`.
pub fn describe_exit(s: ExitStatus) -> String {
    if let Some(code) = s.code() {
        format!("exit {code}")
    } else if let Some(sig) = s.signal() {
        format!("signal {sig} ({})", signal_name(sig))
    } else {
        format!("{s}")
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGHUP => "SIGHUP",
        _ => "?",
    }
}

fn set_fifo(pid: u32, prio: i32) -> std::io::Result<()> {
    let pid = libc::pid_t::try_from(pid).map_err(|_| std::io::Error::other("pid out of range"))?;
    let param = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: plain syscall with a valid, initialised sched_param on the stack.
    let rc = unsafe { libc::sched_setscheduler(pid, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Locks the supervisor's memory (`mlockall`); returns a warning text when not permitted.
pub fn lock_memory() -> Option<String> {
    rcmot_ipc::lock_memory()
        .err()
        .map(|w| format!("supervisor: {w}"))
}

/// The last `n` lines of a (log) file, empty when unreadable.
pub fn tail_lines(path: &std::path::Path, n: usize) -> Vec<String> {
    let Ok(text) = std::fs::read(path) else {
        return Vec::new();
    };
    let text = String::from_utf8_lossy(&text);
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..]
        .iter()
        .map(|l| (*l).to_owned())
        .collect()
}

/// Resident set size of `pid` in KiB (`VmRSS` of `/proc/<pid>/status`).
pub fn rss_kib(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// CPU time (user + system, seconds) process `pid` used so far, from `/proc/<pid>/stat`.
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces and parentheses): state is field 3,
    // utime 14 and stime 15 (1-based, proc(5)).
    let rest = &text[text.rfind(')')? + 1..];
    let mut f = rest.split_whitespace().skip(11);
    let utime: u64 = f.next()?.parse().ok()?;
    let stime: u64 = f.next()?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let tck = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (tck > 0).then(|| (utime + stime) as f64 / tck as f64)
}

/// Number of CPUs the supervisor may run on.
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_seconds_of_a_busy_process_grow() {
        let me = std::process::id();
        let a = cpu_seconds(me).expect("own /proc/<pid>/stat");
        let t = std::time::Instant::now();
        let mut x = 0u64;
        while t.elapsed() < std::time::Duration::from_millis(300) {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        std::hint::black_box(x);
        let b = cpu_seconds(me).unwrap();
        assert!(b - a >= 0.1, "{a} → {b} after 300 ms of spinning");
        assert_eq!(cpu_seconds(u32::MAX), None);
    }

    fn launch(program: &str, args: &[&str], restart: RestartPolicy, max: u32) -> Launch {
        Launch {
            name: "t".into(),
            program: program.into(),
            args: args.iter().map(|s| s.to_string()).collect(),
            env: vec![],
            core: Some(0),
            realtime_priority: None,
            restart,
            max_restarts: max,
            restart_delay: Duration::ZERO,
            restart_window: Duration::from_secs(60),
            log_path: None,
        }
    }

    fn wait_event(c: &mut Child) -> PollEvent {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let e = c.poll(Instant::now());
            if e != PollEvent::None || Instant::now() > deadline {
                return e;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn failing_child_is_restarted_until_max_restarts() {
        let mut c = Child::new(launch(
            "/bin/sh",
            &["-c", "exit 3"],
            RestartPolicy::OnFailure,
            2,
        ));
        c.start().unwrap();
        for round in 0..2 {
            match wait_event(&mut c) {
                PollEvent::Ended {
                    exit, will_restart, ..
                } => {
                    assert_eq!(exit, "exit 3");
                    assert!(will_restart, "round {round}");
                }
                e => panic!("{e:?}"),
            }
            assert_eq!(wait_event(&mut c), PollEvent::RestartDue);
            c.start().unwrap();
        }
        match wait_event(&mut c) {
            PollEvent::Ended { will_restart, .. } => assert!(!will_restart),
            e => panic!("{e:?}"),
        }
        assert_eq!(c.state.word(), "gave-up");
        assert_eq!(c.restarts, 2);
    }

    #[test]
    fn clean_exit_is_not_restarted_and_never_policy_holds() {
        let mut c = Child::new(launch("/bin/true", &[], RestartPolicy::OnFailure, 5));
        c.start().unwrap();
        assert!(matches!(
            wait_event(&mut c),
            PollEvent::Ended {
                will_restart: false,
                ..
            }
        ));
        assert_eq!(c.state, ChildState::Exited);
        let mut c = Child::new(launch("/bin/false", &[], RestartPolicy::Never, 5));
        c.start().unwrap();
        assert!(matches!(
            wait_event(&mut c),
            PollEvent::Ended {
                will_restart: false,
                ..
            }
        ));
        assert_eq!(c.state.word(), "failed");
    }

    #[test]
    fn stop_terminates_the_group_and_kill_reaps() {
        let mut c = Child::new(launch("/bin/sleep", &["30"], RestartPolicy::OnFailure, 5));
        c.start().unwrap();
        c.request_stop();
        match wait_event(&mut c) {
            PollEvent::Ended {
                exit, will_restart, ..
            } => {
                assert!(exit.contains("SIGTERM"), "{exit}");
                assert!(!will_restart);
            }
            e => panic!("{e:?}"),
        }
        // A child that ignores SIGTERM is killed.
        let mut c = Child::new(launch(
            "/bin/sh",
            &["-c", "trap '' TERM; sleep 30"],
            RestartPolicy::Never,
            0,
        ));
        c.start().unwrap();
        std::thread::sleep(Duration::from_millis(100));
        c.request_stop();
        std::thread::sleep(Duration::from_millis(100));
        assert!(c.is_alive());
        assert!(c.kill_and_reap("grace expired").is_some());
        assert!(matches!(&c.state, ChildState::Stopped { exit } if exit.contains("SIGKILL")));
    }

    #[test]
    fn missing_program_names_it() {
        let mut c = Child::new(launch("/nonexistent/rcmot-x", &[], RestartPolicy::Never, 0));
        let e = c.start().unwrap_err().to_string();
        assert!(e.contains("/nonexistent/rcmot-x"), "{e}");
    }
}
