//! Runs own their files: a lock per output folder, every file written under a temporary
//! name and renamed into place when complete, and orderly interrupts.
//!
//! - [`FolderLock`]: `{dir}/.ctmpc.lock`, created with `create_new` (atomic), holds the
//!   owner's pid, its start time (Linux: field 22 of `/proc/<pid>/stat`, so a reused pid is
//!   not mistaken for the owner) and its command line. A second run into the same folder
//!   is refused with a message naming the owner ([`SimError::Locked`]) or, with `wait`,
//!   waits for it. A lock whose owner is dead (killed, crashed) is recognised as stale,
//!   removed together with the owner's temporary files, and reported.
//! - [`Staged`]: a file is written to `{dir}/.ctmpc-{pid}.part.{name}` and renamed to
//!   `{dir}/{name}` by [`Staged::commit`] (rename within one folder is atomic on POSIX
//!   file systems), so a reader never sees a half-written result and the previous
//!   complete result stays in place until the new one is whole. Temporary files of a run
//!   that dies are removed by the next run that finds its stale lock.
//! - [`Interrupt`]: the first SIGINT/SIGTERM/SIGHUP asks the run to stop at the next step
//!   boundary ([`Interrupt::requested`]); a second one removes this process's temporary
//!   files and lock and exits at once with code 130, leaving the previous complete results
//!   untouched.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use crate::SimError;

/// The lock file's name inside an output folder.
pub const LOCK_NAME: &str = ".ctmpc.lock";

/// A temporary file of this program is `.ctmpc-{pid}.part.{name}`: the final name last,
/// so its extension stays the extension (plotters picks the bitmap format by it).
const PART_MARK: &str = ".ctmpc-";
const PART_SUFFIX: &str = ".part.";

/// Files this process is writing (temporary names) and the locks it holds: removed by a
/// second interrupt before the process exits.
fn live() -> &'static Mutex<Vec<PathBuf>> {
    static LIVE: OnceLock<Mutex<Vec<PathBuf>>> = OnceLock::new();
    LIVE.get_or_init(|| Mutex::new(Vec::new()))
}

fn track(path: &Path) {
    if let Ok(mut v) = live().lock() {
        v.push(path.to_path_buf());
    }
}

fn untrack(path: &Path) {
    if let Ok(mut v) = live().lock() {
        v.retain(|p| p != path);
    }
}

/// Remove every temporary file and lock this process holds (a second interrupt).
fn remove_live() {
    if let Ok(v) = live().lock() {
        for p in v.iter() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// The start time of process `pid` in clock ticks since boot (field 22 of
/// `/proc/<pid>/stat`), `None` where `/proc` does not tell (not Linux, or no such process).
fn start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: split after it.
    let rest = &stat[stat.rfind(')')? + 1..];
    // `rest` starts at field 3 (state); field 22 is the 20th after it.
    rest.split_whitespace().nth(19)?.parse().ok()
}

/// Whether the process `pid` that started at `start` (as [`start_time`] gave it) still
/// runs. Without `/proc` (not Linux) a lock is taken to be live unless its pid is ours.
fn alive(pid: u32, start: Option<u64>) -> bool {
    if !Path::new("/proc/self/stat").exists() {
        return pid != std::process::id();
    }
    match (start_time(pid), start) {
        (Some(now), Some(then)) => now == then,
        (Some(_), None) => true,
        (None, _) => false,
    }
}

/// The owner recorded in a lock file.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Owner {
    pid: u32,
    start: Option<u64>,
    command: String,
}

impl Owner {
    fn me() -> Self {
        let pid = std::process::id();
        Self {
            pid,
            start: start_time(pid),
            command: std::env::args().collect::<Vec<_>>().join(" "),
        }
    }

    fn text(&self) -> String {
        format!(
            "pid {}\nstart {}\ncommand {}\n",
            self.pid,
            self.start
                .map_or_else(|| "-".to_string(), |s| s.to_string()),
            self.command
        )
    }

    fn parse(text: &str) -> Option<Self> {
        let mut pid = None;
        let mut start = None;
        let mut command = String::new();
        for line in text.lines() {
            if let Some(v) = line.strip_prefix("pid ") {
                pid = v.trim().parse().ok();
            } else if let Some(v) = line.strip_prefix("start ") {
                start = v.trim().parse().ok();
            } else if let Some(v) = line.strip_prefix("command ") {
                command = v.to_string();
            }
        }
        Some(Self {
            pid: pid?,
            start,
            command,
        })
    }
}

/// A lock on an output folder, held while a run writes into it; released on drop.
#[derive(Debug)]
pub struct FolderLock {
    path: PathBuf,
    dir: PathBuf,
}

impl FolderLock {
    /// Take the lock of `dir` (created if missing). A live owner makes this fail with
    /// [`SimError::Locked`], or, with `wait`, wait (polling every 100 ms) until it is
    /// gone. A stale lock (its owner dead) is removed with the owner's temporary files,
    /// and a warning says so.
    ///
    /// # Errors
    /// [`SimError::Locked`], [`SimError::Io`].
    pub fn acquire(dir: &Path, wait: bool) -> Result<Self, SimError> {
        std::fs::create_dir_all(dir).map_err(|e| SimError::io("create directory", dir, e))?;
        let path = dir.join(LOCK_NAME);
        let me = Owner::me();
        let mut said_waiting = false;
        let t0 = Instant::now();
        loop {
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    f.write_all(me.text().as_bytes())
                        .map_err(|e| SimError::io("write", &path, e))?;
                    track(&path);
                    return Ok(Self {
                        path,
                        dir: dir.to_path_buf(),
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(SimError::io("create", &path, e)),
            }
            let text = std::fs::read_to_string(&path).unwrap_or_default();
            let owner = Owner::parse(&text);
            match owner {
                Some(o) if alive(o.pid, o.start) => {
                    if !wait || t0.elapsed() > MAX_WAIT {
                        return Err(SimError::Locked {
                            dir: dir.to_path_buf(),
                            pid: o.pid,
                            command: o.command,
                        });
                    }
                    if !said_waiting {
                        eprintln!(
                            "waiting for process {} (`{}`), which is writing into {}",
                            o.pid,
                            o.command,
                            dir.display()
                        );
                        said_waiting = true;
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
                Some(o) => {
                    let removed = remove_parts_of(dir, o.pid);
                    eprintln!(
                        "warning: {} was left by process {} (`{}`), which is no longer \
                         running; removed it and {removed} temporary file(s) of that run",
                        path.display(),
                        o.pid,
                        o.command
                    );
                    let _ = std::fs::remove_file(&path);
                }
                None => {
                    // Being written by its owner this very moment, or garbage: a lock
                    // file older than a second that does not parse is garbage.
                    let old = std::fs::metadata(&path)
                        .and_then(|m| m.modified())
                        .ok()
                        .and_then(|t| t.elapsed().ok())
                        .is_some_and(|age| age > Duration::from_secs(1));
                    if old {
                        eprintln!(
                            "warning: removed the unreadable lock file {}",
                            path.display()
                        );
                        let _ = std::fs::remove_file(&path);
                    } else {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                }
            }
        }
    }

    /// The locked folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        untrack(&self.path);
    }
}

/// Remove the temporary files (`.ctmpc-{pid}.part.{name}`) that process `pid` left in
/// `dir`; returns how many.
fn remove_parts_of(dir: &Path, pid: u32) -> usize {
    let head = format!("{PART_MARK}{pid}{PART_SUFFIX}");
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(&head) && std::fs::remove_file(e.path()).is_ok() {
            n += 1;
        }
    }
    n
}

/// The temporary name of `path`'s final file for this process.
pub fn part_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(
        "{PART_MARK}{}{PART_SUFFIX}{name}",
        std::process::id()
    ))
}

/// A file being written under its temporary name ([`part_path`]); [`Staged::commit`]
/// renames it into place. Dropped without a commit, the temporary file is removed and the
/// final one is left as it was.
#[derive(Debug)]
pub struct Staged {
    part: PathBuf,
    path: PathBuf,
    committed: bool,
}

impl Staged {
    /// Stage `path` (its folder created). Nothing is written yet.
    ///
    /// # Errors
    /// [`SimError::Io`] when the folder cannot be created.
    pub fn new(path: &Path) -> Result<Self, SimError> {
        if let Some(dir) = path.parent() {
            if !dir.as_os_str().is_empty() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| SimError::io("create directory", dir, e))?;
            }
        }
        let part = part_path(path);
        track(&part);
        Ok(Self {
            part,
            path: path.to_path_buf(),
            committed: false,
        })
    }

    /// The temporary file to write (for writers that take a path, such as plots).
    pub fn part(&self) -> &Path {
        &self.part
    }

    /// The final file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A buffered writer of the temporary file (created, truncated).
    ///
    /// # Errors
    /// [`SimError::Io`] naming the final file.
    pub fn writer(&self) -> Result<BufWriter<File>, SimError> {
        File::create(&self.part)
            .map(BufWriter::new)
            .map_err(|e| SimError::io("write", &self.path, e))
    }

    /// Rename the complete temporary file into place; returns the final path.
    ///
    /// # Errors
    /// [`SimError::Io`] when the rename fails (the temporary file is then removed).
    pub fn commit(self) -> Result<PathBuf, SimError> {
        let path = self.path.clone();
        self.commit_as(&path)
    }

    /// As [`Staged::commit`], into `path` instead of the staged name (an interrupted
    /// run's `.interrupted` files). `path` should be in the same folder: a rename across
    /// file systems fails.
    ///
    /// # Errors
    /// As [`Staged::commit`].
    pub fn commit_as(mut self, path: &Path) -> Result<PathBuf, SimError> {
        let r = std::fs::rename(&self.part, path);
        untrack(&self.part);
        self.committed = true;
        match r {
            Ok(()) => Ok(path.to_path_buf()),
            Err(e) => {
                let _ = std::fs::remove_file(&self.part);
                Err(SimError::io("move into place", path, e))
            }
        }
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.part);
            untrack(&self.part);
        }
    }
}

/// Write `bytes` to `path` through a [`Staged`] file (complete or not at all).
///
/// # Errors
/// [`SimError::Io`].
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<PathBuf, SimError> {
    let staged = Staged::new(path)?;
    let mut w = staged.writer()?;
    w.write_all(bytes)
        .and_then(|()| w.flush())
        .map_err(|e| SimError::io("write", path, e))?;
    drop(w);
    staged.commit()
}

/// Orderly interrupts (SIGINT, SIGTERM, SIGHUP): see the module documentation.
#[derive(Debug, Clone, Copy)]
pub struct Interrupt;

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Closed loops running in this process: outside one (synthesis, plots) an interrupt has
/// no step boundary to wait for and exits at once.
static LOOPS: AtomicUsize = AtomicUsize::new(0);

/// The first step boundary at which an interrupt stopped a loop (`usize::MAX`: none).
static STOPPED_AT: AtomicUsize = AtomicUsize::new(usize::MAX);

/// Counts a running closed loop while it lives ([`Interrupt::loop_running`]).
#[derive(Debug)]
pub struct LoopGuard(());

impl Drop for LoopGuard {
    fn drop(&mut self) {
        LOOPS.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Interrupt {
    /// Install the handler (once per process; later calls do nothing). The first signal
    /// sets [`Interrupt::requested`] and prints that the run stops at the next step; the
    /// second removes this process's temporary files and lock and exits with code 130.
    pub fn install() {
        static INSTALLED: OnceLock<()> = OnceLock::new();
        INSTALLED.get_or_init(|| {
            let result = ctrlc::set_handler(|| {
                let again = REQUESTED.swap(true, Ordering::SeqCst);
                if again || LOOPS.load(Ordering::SeqCst) == 0 {
                    remove_live();
                    eprintln!(
                        "ctmpc: interrupted{}: exiting at once (previous results untouched)",
                        if again {
                            " again"
                        } else {
                            " outside the closed loop"
                        }
                    );
                    std::process::exit(130);
                }
                eprintln!(
                    "ctmpc: interrupt: stopping at the next step boundary and writing the \
                     steps run so far (interrupt again to exit at once)"
                );
            });
            if let Err(e) = result {
                log::warn!(
                    "cannot install the interrupt handler: {e}; Ctrl-C ends the run at once"
                );
            }
        });
    }

    /// Mark a closed loop as running while the guard lives: an interrupt then waits for
    /// the loop's next step boundary instead of exiting at once.
    pub fn loop_running() -> LoopGuard {
        LOOPS.fetch_add(1, Ordering::SeqCst);
        LoopGuard(())
    }

    /// Record that a loop stopped at the boundary of step `k` ([`Interrupt::stopped_at`]
    /// keeps the least).
    pub fn note_stop(k: usize) {
        STOPPED_AT.fetch_min(k, Ordering::SeqCst);
    }

    /// The least step boundary at which an interrupt stopped a loop of this process.
    pub fn stopped_at() -> Option<usize> {
        let k = STOPPED_AT.load(Ordering::SeqCst);
        (k != usize::MAX).then_some(k)
    }

    /// Whether an interrupt asked the run to stop.
    pub fn requested() -> bool {
        REQUESTED.load(Ordering::SeqCst)
    }

    /// The flag itself, for loops that take a stop flag.
    pub fn flag() -> &'static AtomicBool {
        &REQUESTED
    }

    /// Ask for a stop as a signal would (tests, and callers that stop a run themselves).
    pub fn request() {
        REQUESTED.store(true, Ordering::SeqCst);
    }
}

/// How long `--wait` waits at most for the run that holds a folder (an hour): a bound,
/// so that a forgotten run does not hold a scheduler slot for ever.
pub const MAX_WAIT: Duration = Duration::from_secs(3600);

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ctmpc-own-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn staged_file_appears_only_when_committed() {
        let d = tmpdir("staged");
        let p = d.join("a.csv");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(&p, b"old").unwrap();
        let s = Staged::new(&p).unwrap();
        {
            let mut w = s.writer().unwrap();
            w.write_all(b"new, half").unwrap();
            w.flush().unwrap();
        }
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        drop(s);
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            1,
            "no temp file left"
        );
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_live_lock_refuses_and_a_dead_one_is_cleaned() {
        let d = tmpdir("lock");
        let lock = FolderLock::acquire(&d, false).unwrap();
        match FolderLock::acquire(&d, false) {
            Err(SimError::Locked { pid, .. }) => assert_eq!(pid, std::process::id()),
            other => panic!("{other:?}"),
        }
        drop(lock);
        assert!(!d.join(LOCK_NAME).exists());
        // A lock of a process that does not run (pid with a wrong start time) and its part.
        let dead = Owner {
            pid: std::process::id(),
            start: Some(u64::MAX),
            command: "ctmpc simulate x".into(),
        };
        if Path::new("/proc/self/stat").exists() {
            std::fs::write(d.join(LOCK_NAME), dead.text()).unwrap();
            let part = d.join(format!("{PART_MARK}{}{PART_SUFFIX}a.csv", dead.pid));
            std::fs::write(&part, b"half").unwrap();
            let lock = FolderLock::acquire(&d, false).unwrap();
            assert!(!part.exists(), "the dead run's part file is removed");
            drop(lock);
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn owner_round_trips_and_start_time_is_read() {
        let me = Owner::me();
        assert_eq!(Owner::parse(&me.text()), Some(me.clone()));
        if Path::new("/proc/self/stat").exists() {
            assert!(me.start.is_some());
            assert!(alive(me.pid, me.start));
            assert!(!alive(me.pid, me.start.map(|s| s + 1)));
        }
    }
}
