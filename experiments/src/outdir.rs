//! Results folders: built under a temporary name beside their destination,
//! published whole with a `COMPLETE` marker that lists every file the run
//! wrote, held by one run at a time, and never put in place of a folder
//! that holds anything the toolkit did not write.

use std::path::{Path, PathBuf};

use crate::{write_atomic, CliError};

/// A results folder built under a temporary name beside its destination
/// and renamed into place only when complete (with a `COMPLETE` marker
/// written last), so a killed run leaves the previous results or none.
/// Dropped unfinished, it removes its temporary folder.
///
/// While it lives it holds [`OutLock`] on the destination: a second run
/// given the same folder is refused instead of silently replacing the
/// first one's results. It only ever replaces a folder that is empty or a
/// previous result holding nothing but the files its marker lists
/// ([`check_replaceable`]): a folder of the user's is refused, untouched.
pub struct OutputDir {
    tmp: PathBuf,
    /// The destination, resolved through symbolic links.
    out: PathBuf,
    /// The destination as the user gave it, for messages.
    shown: PathBuf,
    flag: String,
    done: bool,
    // Dropped after `Drop::drop` has removed the temporary folder.
    _lock: OutLock,
}

impl OutputDir {
    /// Checks `out` (resolved through symbolic links), takes its lock,
    /// cleans up after killed runs, refuses a folder that holds anything
    /// the toolkit did not write ([`check_replaceable`]) and creates the
    /// temporary folder.
    pub fn begin(out: &Path, flag: &str) -> Result<OutputDir, CliError> {
        if out.is_file() {
            return Err(CliError::input(format!(
                "{flag} {}: exists and is a file; give a folder",
                out.display()
            )));
        }
        let resolved = resolve(out, flag)?;
        let (Some(parent), Some(name)) = (resolved.parent(), resolved.file_name()) else {
            return Err(holds_cwd(out, flag));
        };
        let (parent, name) = (parent.to_path_buf(), name.to_string_lossy().into_owned());
        if let Ok(cwd) = std::env::current_dir().and_then(std::fs::canonicalize) {
            if cwd.starts_with(&resolved) {
                return Err(holds_cwd(out, flag));
            }
        }
        // From here a SIGINT stops the run cooperatively, so that it
        // removes what it wrote.
        crate::OUTPUT_STARTED.store(true, std::sync::atomic::Ordering::SeqCst);
        let lock = OutLock::take(&parent, &name, out, flag)?;
        if lock.held() {
            recover_stale(&parent, &name, &resolved);
        }
        check_replaceable(&resolved, out, flag)?;
        let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp)
            .map_err(|e| CliError::input(format!("{flag} {}: not writable: {e}", out.display())))?;
        Ok(OutputDir {
            tmp,
            out: resolved,
            shown: out.to_path_buf(),
            flag: flag.to_string(),
            done: false,
            _lock: lock,
        })
    }
    /// The folder to write into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }
    /// Writes the completion marker (the list of every file written) and
    /// puts the folder in place of `out`, checking once more that `out`
    /// holds nothing the toolkit did not write.
    pub fn finish(mut self) -> Result<(), CliError> {
        let io = |e: std::io::Error| CliError::internal(format!("{}: {e}", self.shown.display()));
        let mut files = Vec::new();
        list_tree(&self.tmp, "", &mut files).map_err(io)?;
        files.sort();
        let mut marker = String::from(MARKER_HEADER);
        marker.push('\n');
        for f in &files {
            marker.push_str(f);
            marker.push('\n');
        }
        write_atomic(&self.tmp.join(MARKER), marker.as_bytes())?;
        check_replaceable(&self.out, &self.shown, &self.flag)?;
        publish(&self.tmp, &self.out)?;
        self.done = true;
        Ok(())
    }
}

/// The completion marker's name: written last, it lists the files of the
/// run (one relative path a line, folders with a trailing `/`, after the
/// header line [`MARKER_HEADER`]).
pub const MARKER: &str = "COMPLETE";

/// The first line of a completion marker.
pub const MARKER_HEADER: &str =
    "voi results: every file of this run is listed below; a folder holding anything else is never replaced";

/// `out` with every symbolic link resolved (its parent created if
/// missing), so that a link and its target share one lock.
fn resolve(out: &Path, flag: &str) -> Result<PathBuf, CliError> {
    match std::fs::symlink_metadata(out) {
        Ok(_) => std::fs::canonicalize(out).map_err(|e| {
            CliError::input(format!(
                "{flag} {}: a symbolic link to a missing folder ({e}); give the folder itself",
                out.display()
            ))
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let parent = match out.parent() {
                Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                _ => PathBuf::from("."),
            };
            let bad = |e: std::io::Error| CliError::input(format!("{flag} {}: {e}", out.display()));
            std::fs::create_dir_all(&parent).map_err(bad)?;
            let parent = std::fs::canonicalize(&parent).map_err(bad)?;
            match out.file_name() {
                Some(name) => Ok(parent.join(name)),
                None => Ok(parent),
            }
        }
        Err(e) => Err(CliError::input(format!("{flag} {}: {e}", out.display()))),
    }
}

fn holds_cwd(out: &Path, flag: &str) -> CliError {
    CliError::input(format!(
        "{flag} {}: is the current folder or holds it; a run puts its results in place of the whole folder, so give a folder inside it, e.g. {flag} results",
        out.display()
    ))
}

/// Refuses to replace `dir` (resolved) unless it is absent, empty, or a
/// previous result of the toolkit holding nothing but the files its
/// marker lists. `shown` is the path as the user gave it.
pub fn check_replaceable(dir: &Path, shown: &Path, flag: &str) -> Result<(), CliError> {
    if !dir.is_dir() {
        return Ok(());
    }
    let bad = |what: String| {
        CliError::input(format!(
            "{flag} {}: {what}; nothing was touched: give an absent or empty folder, or a previous result of this toolkit",
            shown.display()
        ))
    };
    let io = |e: std::io::Error| CliError::input(format!("{flag} {}: {e}", shown.display()));
    let listed: std::collections::HashSet<String> = match std::fs::read_to_string(dir.join(MARKER))
    {
        Ok(text) => {
            let mut lines = text.lines();
            if lines.next() != Some(MARKER_HEADER) {
                return Err(bad(format!(
                    "its {MARKER} marker does not list the files of a run (an earlier version of the toolkit wrote it empty), so files of yours in it could not be told apart"
                )));
            }
            lines.map(str::to_string).collect()
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Default::default(),
        Err(e) => return Err(io(e)),
    };
    let mut foreign = None;
    first_foreign(dir, "", &listed, &mut foreign).map_err(io)?;
    match foreign {
        None => Ok(()),
        Some(f) if listed.is_empty() && !dir.join(MARKER).exists() => Err(bad(format!(
            "not empty and not a result of this toolkit (it holds {f} and has no {MARKER} marker)"
        ))),
        Some(f) => Err(bad(format!(
            "it holds {f}, which this toolkit did not write"
        ))),
    }
}

/// Every entry below `dir`, as `prefix`-relative paths (folders with a
/// trailing `/`).
fn list_tree(dir: &Path, prefix: &str, out: &mut Vec<String>) -> std::io::Result<()> {
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let name = format!("{prefix}{}", e.file_name().to_string_lossy());
        if prefix.is_empty() && name == MARKER {
            continue;
        }
        if e.file_type()?.is_dir() {
            let sub = format!("{name}/");
            list_tree(&e.path(), &sub, out)?;
            out.push(sub);
        } else {
            out.push(name);
        }
    }
    Ok(())
}

/// The first entry below `dir` (by name, folder by folder) that `listed`
/// does not hold (the marker itself excepted), walking no further than
/// that entry.
fn first_foreign(
    dir: &Path,
    prefix: &str,
    listed: &std::collections::HashSet<String>,
    found: &mut Option<String>,
) -> std::io::Result<()> {
    let mut entries = std::fs::read_dir(dir)?.collect::<std::io::Result<Vec<_>>>()?;
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let name = format!("{prefix}{}", e.file_name().to_string_lossy());
        if prefix.is_empty() && name == MARKER {
            continue;
        }
        let kind = e.file_type()?;
        let key = if kind.is_dir() {
            format!("{name}/")
        } else {
            name
        };
        if !listed.contains(&key) || kind.is_symlink() {
            *found = Some(key);
            return Ok(());
        }
        if kind.is_dir() {
            first_foreign(&e.path(), &key, listed, found)?;
            if found.is_some() {
                return Ok(());
            }
        }
    }
    Ok(())
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// An exclusive claim on one output folder: an advisory lock (`flock`) on
/// the file `.NAME.lock` beside it. The operating system releases the lock
/// when the process ends, however it ends, so a killed run never blocks the
/// next one, and a live run on another host of a shared file system (NFS
/// v4, or Lustre mounted with `flock`) still counts as live: no process-id
/// guess is involved. The lock file is removed when the run ends normally.
pub struct OutLock {
    /// The locked file (None where the file system has no locks: then
    /// nothing is claimed and nothing is cleaned up).
    file: Option<(std::fs::File, PathBuf)>,
}

impl OutLock {
    /// Takes the lock of `parent/NAME`, or refuses when another run holds it.
    pub fn take(parent: &Path, name: &str, out: &Path, flag: &str) -> Result<OutLock, CliError> {
        let path = parent.join(format!(".{name}.lock"));
        loop {
            let file = std::fs::OpenOptions::new()
                .create(true)
                .truncate(false)
                .read(true)
                .write(true)
                .open(&path)
                .map_err(|e| CliError::input(format!("{flag} {}: {e}", out.display())))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(CliError::input(format!(
                        "{flag} {}: another run is writing this folder (it holds the lock {}); wait for it to finish or give another {flag}",
                        out.display(),
                        path.display()
                    )))
                }
                Err(std::fs::TryLockError::Error(e)) => {
                    eprintln!(
                        "warning: {flag} {}: cannot lock {} ({e}); a concurrent run into the same folder would not be noticed",
                        out.display(),
                        path.display()
                    );
                    return Ok(OutLock { file: None });
                }
            }
            // A run that ended between our open and our lock has removed
            // the file we hold: lock the current one instead.
            if same_file(&file, &path) {
                return Ok(OutLock {
                    file: Some((file, path)),
                });
            }
        }
    }
    /// True when the lock is held (false on a file system without locks).
    pub fn held(&self) -> bool {
        self.file.is_some()
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        // Removed while still locked; a run waiting on this very file
        // then sees that it is gone and locks a fresh one.
        if let Some((file, path)) = self.file.take() {
            let _ = std::fs::remove_file(&path);
            drop(file);
        }
    }
}

/// True when the open `file` is the file now at `path`.
fn same_file(file: &std::fs::File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), std::fs::metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (file, path);
        true
    }
}

/// Cleans up after runs that were killed (SIGKILL gives no chance to
/// clean): their temporary folders are removed, and previous results that
/// a run had moved aside just before putting its own in place are put back
/// when `out` is missing. Called only by the holder of `out`'s lock, so
/// every such folder belongs to a run that has ended.
fn recover_stale(parent: &Path, name: &str, out: &Path) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        for (kind, restore) in [("tmp", false), ("old", true)] {
            let prefix = format!(".{name}.{kind}-");
            if file
                .strip_prefix(&prefix)
                .and_then(|p| p.parse::<u32>().ok())
                .is_none()
            {
                continue;
            }
            if restore && !out.exists() && e.path().join("COMPLETE").is_file() {
                let _ = std::fs::rename(e.path(), out);
            } else {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

/// Replaces `out` by the finished temporary folder.
fn publish(tmp: &Path, out: &Path) -> Result<(), CliError> {
    let io = |e: std::io::Error| CliError::internal(format!("{}: {e}", out.display()));
    if out.exists() {
        let old = out.with_file_name(format!(
            ".{}.old-{}",
            out.file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            std::process::id()
        ));
        std::fs::rename(out, &old).map_err(io)?;
        std::fs::rename(tmp, out).map_err(io)?;
        let _ = std::fs::remove_dir_all(&old);
    } else {
        std::fs::rename(tmp, out).map_err(io)?;
    }
    Ok(())
}
