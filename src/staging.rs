//! Writing an output (a dataset folder or an exported file) beside its
//! target and moving it into place in one step, so that a failed, killed or
//! raced run never leaves half an output and never replaces what it may not.
//!
//! This module sits below every stage (`convert` and `dataset::export` both
//! use it, and it imports neither): it knows files and folders, not datasets.
//! Which existing output `--force` may replace is a [`Check`] the caller
//! passes; it runs before any work and again at commit.
//!
//! Layout: a run writing `DIR/NAME` owns one hidden folder
//! `DIR/.NAME.pointao-tmp-PID-SEQ/` holding
//!
//! - `owner`: who owns the folder, as lines `pid P`, `start T` (the process
//!   start time from `/proc/P/stat`, so a reused PID is not mistaken for the
//!   owner), `boot B` (the kernel boot id), `host H` (the host name: on a
//!   shared file system the PID and boot id of another host mean nothing
//!   here), `created S` (Unix seconds) and `target NAME`;
//! - `new`: the output being written (a folder or a file);
//! - `old`: only while a `--force` swap falls back to two renames (see below).
//!
//! Commit (Linux): without `--force`, `renameat2(new, NAME, RENAME_NOREPLACE)`
//! moves the output in only if nothing appeared at `NAME` meanwhile (plain
//! `rename` would silently replace an empty folder). With `--force`, the
//! target must still be the very file or folder checked at the start (same
//! device and inode) and still pass the check; `RENAME_EXCHANGE` then swaps
//! old and new atomically, the displaced one is checked once more (swapped
//! back if it is not what was checked) and only then removed. There is no
//! moment at which `NAME` is missing. Where the file system lacks
//! `RENAME_EXCHANGE`, the old output is renamed to `old` first; a kill between
//! the two renames leaves it there for the next run to restore.
//!
//! Recovery: every run first sweeps the staging folders beside its target.
//! Only a folder this program can prove it wrote is touched: its name has
//! the staging tag and it holds a complete owner record. A folder whose
//! owner ran on this host and is dead is removed; if it holds an `old` whose
//! target is missing, `old` is first moved back (and the folder kept if that
//! fails). A folder of another host is left alone (its owner may be alive
//! there) unless the run was given [`Replace::clean_stale`], and then only
//! once its record is older than that. Anything else, a folder without an
//! owner record included, is never touched. Each action (and each folder
//! left for another host) is one line on stderr. A folder of a live process
//! is never touched. [`clean_up_on_signals`] removes the staging folders of this process on SIGINT, SIGTERM and SIGHUP
//! before the process dies of the signal, and makes SIGXFSZ an ordinary
//! write error, so only SIGKILL (or a power cut) leaves a folder behind.

use std::fs::FileType;
use std::io::ErrorKind;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::{FileTypeExt, MetadataExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

/// Marks a hidden staging entry beside an output.
const TAG: &str = ".pointao-tmp-";
const OWNER: &str = "owner";
const NEW: &str = "new";
const OLD: &str = "old";

/// Why an existing output may not be replaced.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Refusal {
    #[error("is a {kind}, not a regular file")]
    NotAFile { kind: &'static str },
    #[error("is a {kind}, not a dataset folder")]
    NotAFolder { kind: &'static str },
    #[error("is not a pointao dataset ({why})")]
    NotADataset { why: String },
    #[error("holds {} which a dataset never has", names.join(", "))]
    Foreign { names: Vec<String> },
    #[error("is the {file} of dataset {}, which is being exported", dataset.display())]
    Source { dataset: PathBuf, file: &'static str },
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StagingError {
    #[error("{}: output exists (use --force to replace it)", path.display())]
    Exists { path: PathBuf },
    #[error("{}: {refusal}; refusing to replace it", path.display())]
    Refused { path: PathBuf, refusal: Refusal },
    #[error("{}: appeared while this run was writing it; left it as it is and discarded this run's output", path.display())]
    Appeared { path: PathBuf },
    #[error("{}: was replaced by something else while this run was writing it; left it as it is and discarded this run's output", path.display())]
    Changed { path: PathBuf },
    #[error("cannot write {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StagingError + '_ {
    move |source| StagingError::Io { path: path.to_path_buf(), source }
}

/// Whether an existing output may be replaced (run at the start and at commit).
pub type Check = Box<dyn Fn(&Path) -> Result<(), Refusal> + Send + Sync>;

/// What the output is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Folder,
    File,
}

/// What a run may do to an existing output and to other runs' leftovers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Replace {
    /// Replace an existing output (if the caller's [`Check`] passes).
    pub force: bool,
    /// Also remove staging folders of runs on other hosts (a shared file
    /// system) whose owner record is older than this; `None`: never.
    pub clean_stale: Option<Duration>,
}

impl From<bool> for Replace {
    /// `force`, and no stale folders of other hosts removed.
    fn from(force: bool) -> Replace {
        Replace { force, clean_stale: None }
    }
}

/// A staging folder beside the output; removed on drop unless committed.
pub struct Staging {
    out: PathBuf,
    dir: PathBuf,
    /// `dir/new`.
    new: PathBuf,
    force: bool,
    /// Device and inode of what was at `out` when the run started.
    replaces: Option<(u64, u64)>,
    check: Check,
    committed: bool,
    /// The folder holds something not ours (a swap back failed): never remove it.
    keep: bool,
}

impl Staging {
    /// Refuses an existing `out` unless `force` is given and `check` passes,
    /// recovers what killed runs left beside it, and creates the staging
    /// folder (with an empty `new` folder for [`Kind::Folder`]).
    pub fn prepare(out: &Path, kind: Kind, replace: Replace, check: Check) -> Result<Staging, StagingError> {
        let force = replace.force;
        let name = out.file_name().ok_or_else(|| StagingError::Io {
            path: out.to_path_buf(),
            source: std::io::Error::new(ErrorKind::InvalidInput, "not a file or folder name"),
        })?;
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if parent.is_dir() {
            sweep(&parent, name.as_bytes(), replace.clean_stale);
        }
        let replaces = match std::fs::symlink_metadata(out) {
            Ok(_) if !force => return Err(StagingError::Exists { path: out.to_path_buf() }),
            Ok(meta) => {
                check(out).map_err(|refusal| StagingError::Refused { path: out.to_path_buf(), refusal })?;
                Some((meta.dev(), meta.ino()))
            }
            Err(e) if e.kind() == ErrorKind::NotFound => None,
            Err(e) => return Err(io(out)(e)),
        };
        std::fs::create_dir_all(&parent).map_err(io(&parent))?;
        static SEQ: AtomicU32 = AtomicU32::new(0);
        let seq = SEQ.fetch_add(1, Ordering::Relaxed);
        let mut dir_name = std::ffi::OsString::from(".");
        dir_name.push(name);
        dir_name.push(format!("{TAG}{}-{seq}", std::process::id()));
        let dir = parent.join(dir_name);
        {
            let mut live = live();
            std::fs::create_dir(&dir).map_err(io(out))?;
            live.push(dir.clone());
        }
        let new = dir.join(NEW);
        let staging =
            Staging { out: out.to_path_buf(), dir, new, force, replaces, check, committed: false, keep: false };
        let owner = Owner::me(name.as_bytes());
        std::fs::write(staging.dir.join(OWNER), owner.to_text()).map_err(io(out))?;
        if kind == Kind::Folder {
            std::fs::create_dir(&staging.new).map_err(io(out))?;
        }
        Ok(staging)
    }

    /// Where the output is written: a folder for [`Kind::Folder`], a file
    /// (not yet created) for [`Kind::File`].
    pub fn path(&self) -> &Path {
        &self.new
    }

    /// Moves the finished output into place (see the module docs).
    pub fn commit(mut self) -> Result<(), StagingError> {
        let mut live = live();
        let new = self.new.clone();
        let result = self.swap(&new);
        if result.is_ok() {
            self.committed = true;
            live.retain(|d| *d != self.dir);
            drop(live);
            // Only the displaced old output and `owner` are left; a failure
            // here leaves them to the next run's sweep.
            let _ = std::fs::remove_dir_all(&self.dir);
        }
        result
    }

    fn swap(&mut self, new: &Path) -> Result<(), StagingError> {
        let out = &self.out;
        let meta = match std::fs::symlink_metadata(out) {
            Err(e) if e.kind() == ErrorKind::NotFound => return move_into_place(new, out),
            Err(e) => return Err(io(out)(e)),
            Ok(meta) => meta,
        };
        let id = Some((meta.dev(), meta.ino()));
        if !self.force || self.replaces.is_none() {
            return Err(StagingError::Appeared { path: out.clone() });
        }
        if id != self.replaces {
            return Err(StagingError::Changed { path: out.clone() });
        }
        (self.check)(out).map_err(|refusal| StagingError::Refused { path: out.clone(), refusal })?;
        match rename2(new, out, Rename::Exchange) {
            Ok(()) => {
                // `new` now holds what was at `out`: it must be what was checked.
                let displaced = std::fs::symlink_metadata(new).map(|m| (m.dev(), m.ino())).ok();
                let still = displaced == self.replaces && (self.check)(new).is_ok();
                if !still {
                    if let Err(e) = rename2(new, out, Rename::Exchange) {
                        self.keep = true;
                        return Err(io(out)(e));
                    }
                    return Err(StagingError::Changed { path: out.clone() });
                }
                Ok(())
            }
            Err(e) if unsupported(&e) => {
                let old = self.dir.join(OLD);
                std::fs::rename(out, &old).map_err(io(out))?;
                let moved = std::fs::symlink_metadata(&old).map(|m| (m.dev(), m.ino())).ok();
                if moved != self.replaces {
                    self.keep = move_back(&old, out).is_err();
                    return Err(StagingError::Changed { path: out.clone() });
                }
                let placed = move_into_place(new, out);
                if placed.is_err() {
                    self.keep = move_back(&old, out).is_err();
                }
                placed
            }
            Err(e) => Err(io(out)(e)),
        }
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let mut live = live();
            if self.keep {
                // Without its owner file no sweep removes it: it is left for the user.
                let _ = std::fs::remove_file(self.dir.join(OWNER));
            } else {
                let _ = std::fs::remove_dir_all(&self.dir);
            }
            live.retain(|d| *d != self.dir);
        }
    }
}

/// Renames a moved-aside output back to `target` unless something is there.
fn move_back(old: &Path, target: &Path) -> std::io::Result<()> {
    match rename2(old, target, Rename::NoReplace) {
        Err(e) if unsupported(&e) => {
            if std::fs::symlink_metadata(target).is_ok() {
                Err(ErrorKind::AlreadyExists.into())
            } else {
                std::fs::rename(old, target)
            }
        }
        r => r,
    }
}

/// Renames `new` to `out` unless something is at `out`.
fn move_into_place(new: &Path, out: &Path) -> Result<(), StagingError> {
    match rename2(new, out, Rename::NoReplace) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == ErrorKind::AlreadyExists || e.raw_os_error() == Some(libc::ENOTEMPTY) => {
            Err(StagingError::Appeared { path: out.to_path_buf() })
        }
        Err(e) if unsupported(&e) => {
            // No RENAME_NOREPLACE on this file system: a file is linked (which
            // fails if the name exists); a folder is renamed after a last
            // look, the only step here that is not atomic.
            if std::fs::symlink_metadata(new).is_ok_and(|m| m.is_file()) {
                match std::fs::hard_link(new, out) {
                    Ok(()) => {
                        let _ = std::fs::remove_file(new);
                        Ok(())
                    }
                    Err(e) if e.kind() == ErrorKind::AlreadyExists => {
                        Err(StagingError::Appeared { path: out.to_path_buf() })
                    }
                    Err(e) => Err(io(out)(e)),
                }
            } else if std::fs::symlink_metadata(out).is_ok() {
                Err(StagingError::Appeared { path: out.to_path_buf() })
            } else {
                std::fs::rename(new, out).map_err(io(out))
            }
        }
        Err(e) => Err(io(out)(e)),
    }
}

#[derive(Clone, Copy)]
enum Rename {
    NoReplace,
    Exchange,
}

fn unsupported(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::EINVAL | libc::ENOSYS | libc::ENOTSUP))
}

#[cfg(target_os = "linux")]
fn rename2(from: &Path, to: &Path, how: Rename) -> std::io::Result<()> {
    use rustix::fs::{renameat_with, RenameFlags, CWD};
    let flags = match how {
        Rename::NoReplace => RenameFlags::NOREPLACE,
        Rename::Exchange => RenameFlags::EXCHANGE,
    };
    renameat_with(CWD, from, CWD, to, flags).map_err(std::io::Error::from)
}

#[cfg(not(target_os = "linux"))]
fn rename2(_from: &Path, _to: &Path, _how: Rename) -> std::io::Result<()> {
    Err(std::io::Error::from_raw_os_error(libc::ENOTSUP))
}

/// The owner of a staging folder, as written to its `owner` file.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Owner {
    pid: u32,
    start: u64,
    boot: String,
    host: String,
    /// When the folder was made, Unix seconds.
    created: u64,
    target: Vec<u8>,
}

/// Whether the owner of a staging folder may still be writing it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Liveness {
    Alive,
    Dead,
    /// It ran on another host: this one cannot tell.
    Elsewhere,
}

impl Owner {
    fn me(target: &[u8]) -> Owner {
        let pid = std::process::id();
        Owner {
            pid,
            start: start_time(pid).unwrap_or(0),
            boot: boot_id(),
            host: host_name(),
            created: unix_now(),
            target: target.to_vec(),
        }
    }

    fn to_text(&self) -> Vec<u8> {
        let mut t = format!(
            "pid {}\nstart {}\nboot {}\nhost {}\ncreated {}\ntarget ",
            self.pid, self.start, self.boot, self.host, self.created
        )
        .into_bytes();
        t.extend_from_slice(&self.target);
        t.push(b'\n');
        t
    }

    /// `None` unless every field is there: a record this version wrote.
    fn parse(bytes: &[u8]) -> Option<Owner> {
        let mut o =
            Owner { pid: 0, start: 0, boot: String::new(), host: String::new(), created: 0, target: Vec::new() };
        let mut seen = 0;
        for line in bytes.split(|&b| b == b'\n') {
            let (key, value) = match line.iter().position(|&b| b == b' ') {
                Some(i) => (&line[..i], &line[i + 1..]),
                None => continue,
            };
            let text = std::str::from_utf8(value).ok();
            match key {
                b"pid" => o.pid = text?.parse().ok()?,
                b"start" => o.start = text?.parse().ok()?,
                b"boot" => o.boot = text?.to_string(),
                b"host" => o.host = text?.to_string(),
                b"created" => o.created = text?.parse().ok()?,
                b"target" => o.target = value.to_vec(),
                _ => continue,
            }
            seen += 1;
        }
        (seen == 6 && !o.target.is_empty() && !o.host.is_empty()).then_some(o)
    }

    /// Whether the process that wrote this may still be running.
    fn liveness(&self) -> Liveness {
        if self.host != host_name() {
            return Liveness::Elsewhere;
        }
        if !self.boot.is_empty() && self.boot != boot_id() {
            return Liveness::Dead;
        }
        let alive = if Path::new("/proc/self/stat").exists() {
            match start_time(self.pid) {
                Some(start) => self.start == 0 || start == self.start,
                None => false,
            }
        } else {
            pid_exists(self.pid)
        };
        if alive {
            Liveness::Alive
        } else {
            Liveness::Dead
        }
    }
}

fn unix_now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

/// This host's name (`uname -n`); empty if it cannot be read.
pub(crate) fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into buf.
    let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if r != 0 {
        return String::new();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    // A space or newline would break the owner record's lines.
    String::from_utf8_lossy(&buf[..end]).replace(char::is_whitespace, "_")
}

/// Start time of a running process in clock ticks since boot (field 22 of
/// `/proc/PID/stat`); `None` for a process that has ended, a zombie (state
/// `Z`, or `X`) included: a killed run whose parent has not reaped it (a
/// container's PID 1 that reaps no orphans) writes no more.
fn start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) may hold spaces and parentheses: count from its last ')'.
    let rest = &stat[stat.iter().rposition(|&b| b == b')')? + 1..];
    let mut fields = std::str::from_utf8(rest).ok()?.split_whitespace();
    if matches!(fields.next(), Some("Z" | "X")) {
        return None;
    }
    fields.nth(18)?.parse().ok()
}

fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id").map(|s| s.trim().to_string()).unwrap_or_default()
}

fn pid_exists(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else { return false };
    // SAFETY: signal 0 only asks whether the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

/// Removes (or restores from) what killed runs left in `parent`: staging
/// folders whose owner record shows a dead owner on this host, or (with
/// `clean_stale`) an owner on another host older than that.
fn sweep(parent: &Path, name: &[u8], clean_stale: Option<Duration>) {
    let Ok(entries) = std::fs::read_dir(parent) else { return };
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let bytes = file_name.as_bytes();
        if find(bytes, TAG.as_bytes()).is_none()
            || !bytes.starts_with(b".")
            || !entry.file_type().is_ok_and(|t| t.is_dir())
        {
            continue;
        }
        let dir = entry.path();
        // Without a complete owner record nothing proves the folder is ours.
        let Some(owner) = std::fs::read(dir.join(OWNER)).ok().and_then(|b| Owner::parse(&b)) else { continue };
        match owner.liveness() {
            Liveness::Alive => {}
            Liveness::Dead => recover(parent, &dir, &owner, "a killed run"),
            Liveness::Elsewhere => {
                let age = Duration::from_secs(unix_now().saturating_sub(owner.created));
                match clean_stale {
                    Some(limit) if age > limit => {
                        recover(parent, &dir, &owner, &format!("a stale run, {} old", human_age(age)))
                    }
                    _ if owner.target == name => eprintln!(
                        "pointao: left {}: a run on host {} (pid {}, {} old) may still be writing it; \
                         --clean-stale AGE removes such folders older than AGE",
                        dir.display(),
                        owner.host,
                        owner.pid,
                        human_age(age)
                    ),
                    _ => {}
                }
            }
        }
    }
}

/// `3h 05m`, `12m`, `40s`: how old a folder is, for messages.
pub(crate) fn human_age(age: Duration) -> String {
    let s = age.as_secs();
    match s {
        0..=59 => format!("{s}s"),
        60..=3599 => format!("{}m", s / 60),
        _ => format!("{}h {:02}m", s / 3600, s / 60 % 60),
    }
}

/// Undoes what a dead (or, with `--clean-stale`, a stale) owner left in `dir`.
fn recover(parent: &Path, dir: &Path, owner: &Owner, why: &str) {
    let old = dir.join(OLD);
    if std::fs::symlink_metadata(&old).is_ok() {
        let target = parent.join(std::ffi::OsStr::from_bytes(&owner.target));
        if std::fs::symlink_metadata(&target).is_err() {
            if let Err(e) = move_back(&old, &target) {
                // Never remove the only copy of the old output.
                eprintln!("pointao: cannot restore {} from {}: {e}", target.display(), old.display());
                return;
            }
            eprintln!(
                "pointao: restored {}, which {why} (pid {}) had moved aside during its --force commit",
                target.display(),
                owner.pid
            );
        }
    }
    match std::fs::remove_dir_all(dir) {
        Ok(()) => {
            eprintln!("pointao: removed {}, left by {why} (pid {} on host {})", dir.display(), owner.pid, owner.host)
        }
        Err(e) if e.kind() == ErrorKind::NotFound => {}
        Err(e) => eprintln!("pointao: cannot remove {}, left by {why}: {e}", dir.display()),
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// The name of an entry's kind, for messages.
pub fn kind_name(t: FileType) -> &'static str {
    if t.is_dir() {
        "folder"
    } else if t.is_symlink() {
        "symbolic link"
    } else if t.is_char_device() {
        "character device"
    } else if t.is_block_device() {
        "block device"
    } else if t.is_fifo() {
        "named pipe"
    } else if t.is_socket() {
        "socket"
    } else {
        "file"
    }
}

/// Staging folders of this process, for the signal handler.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live() -> MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Removes this process's staging folders when SIGINT, SIGTERM or SIGHUP
/// arrives, then lets the signal end the process as it would have; makes
/// SIGXFSZ (file size limit) an ordinary write error. For the binary's
/// `main`; library users keep their own signal handling.
///
/// `signal-hook` turns the signal into a message for a thread (its handler
/// only writes to a pipe); the thread takes the lock a commit holds while it
/// swaps (so a commit in progress finishes first), removes the folders and
/// re-raises the signal with its default action.
pub fn clean_up_on_signals() -> std::io::Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])?;
    std::thread::Builder::new().name("signals".into()).spawn(move || {
        if let Some(sig) = signals.forever().next() {
            let live = live();
            for dir in live.iter() {
                // Workers may still create files in it: try a few times.
                for _ in 0..5 {
                    if std::fs::remove_dir_all(dir).is_ok() || !dir.exists() {
                        break;
                    }
                }
            }
            // Dies of the signal (the lock stays held, so no commit starts meanwhile).
            let _ = signal_hook::low_level::emulate_default_handler(sig);
            std::process::exit(128 + sig);
        }
    })?;
    // SAFETY: ignoring SIGXFSZ makes write(2) fail with EFBIG instead.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_zombie_is_not_alive() {
        let mut child = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        let pid = child.id();
        assert!(super::start_time(pid).is_some(), "a running child has a start time");
        // SAFETY: signals our own child.
        unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
        // Not reaped until wait(): a zombie meanwhile.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while super::start_time(pid).is_some() && std::time::Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        assert_eq!(super::start_time(pid), None, "a killed, unreaped child is dead");
        child.wait().unwrap();
    }
}
