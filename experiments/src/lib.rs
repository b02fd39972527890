//! Shared plumbing of the toolkit's binaries: resolving the system,
//! reporting errors as one line with the right exit status, and writing
//! files atomically.

use std::fmt::Display;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// A failure of a binary: message and exit status (2 bad input or usage,
/// 1 internal failure).
#[derive(Debug)]
pub struct CliError {
    pub message: String,
    pub status: u8,
}

impl CliError {
    pub fn input(m: impl Display) -> Self {
        CliError {
            message: m.to_string(),
            status: 2,
        }
    }
    pub fn internal(m: impl Display) -> Self {
        CliError {
            message: m.to_string(),
            status: 1,
        }
    }
}

/// Exit status of a run stopped by SIGINT (128 + 2, the shell convention).
pub const INTERRUPTED: u8 = 130;

fn interrupted() -> CliError {
    CliError {
        message: "interrupted: nothing written, any previous results are untouched".into(),
        status: INTERRUPTED,
    }
}

/// The flag set by SIGINT (Ctrl-C), installed on first use; a second
/// SIGINT exits at once. Long runs poll it and stop cleanly, removing
/// their temporary output.
pub fn interrupt_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, OnceLock};
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // Without a handler (e.g. one already installed) SIGINT keeps its
        // default action, which is still safe: outputs are atomic.
        let _ = ctrlc::set_handler(move || {
            if f.swap(true, Ordering::SeqCst) {
                std::process::exit(i32::from(INTERRUPTED));
            }
        });
        flag
    })
    .clone()
}

impl From<voi::Error> for CliError {
    fn from(e: voi::Error) -> Self {
        if matches!(e, voi::Error::Interrupted) {
            return interrupted();
        }
        let status = if e.is_input_error() { 2 } else { 1 };
        CliError {
            message: e.to_string(),
            status,
        }
    }
}

impl From<voi_solvers::SolverError> for CliError {
    fn from(e: voi_solvers::SolverError) -> Self {
        if matches!(
            e,
            voi_solvers::SolverError::Interrupted
                | voi_solvers::SolverError::Core(voi::Error::Interrupted)
        ) {
            return interrupted();
        }
        let status = if e.is_input_error() { 2 } else { 1 };
        CliError {
            message: e.to_string(),
            status,
        }
    }
}

/// Parses arguments with clap; usage errors become one line and status 2,
/// `--help`/`--version` print and exit 0.
pub fn parse_args<T: clap::Parser>() -> Result<T, ExitCode> {
    match T::try_parse() {
        Ok(a) => Ok(a),
        Err(e) => {
            use clap::error::ErrorKind;
            match e.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                    let _ = e.print();
                    Err(ExitCode::SUCCESS)
                }
                _ => {
                    // clap's first paragraph, joined into one line (the
                    // missing arguments are listed on the lines below the
                    // first).
                    let text = e.render().to_string();
                    let para: Vec<&str> = text
                        .lines()
                        .map(str::trim)
                        .take_while(|l| !l.is_empty())
                        .collect();
                    let line = para.join(" ");
                    let line = line.trim_start_matches("error: ");
                    let line = if line.is_empty() {
                        "invalid arguments"
                    } else {
                        line
                    };
                    eprintln!("error: {line} (see --help)");
                    Err(ExitCode::from(2))
                }
            }
        }
    }
}

/// Prints a [`CliError`] as one line and returns its exit status.
pub fn report(e: CliError) -> ExitCode {
    eprintln!("error: {}", e.message);
    ExitCode::from(e.status)
}

/// Runs `main` with panics caught, so that no backtrace reaches the user.
pub fn run_main(main: impl FnOnce() -> Result<(), CliError> + std::panic::UnwindSafe) -> ExitCode {
    voi_solvers::keep_freed_memory();
    std::panic::set_hook(Box::new(|_| {}));
    match std::panic::catch_unwind(main) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => report(e),
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown".into());
            report(CliError::internal(format!("internal error: {msg}")))
        }
    }
}

/// The system named by `--preset` / `--config`.
pub fn load_config(
    preset: Option<&str>,
    config: Option<&Path>,
) -> Result<voi::config::Config, CliError> {
    match (preset, config) {
        (Some(_), Some(_)) => Err(CliError::input(
            "give either --preset or --config, not both",
        )),
        (_, Some(path)) => Ok(voi::config::load_config(path)?),
        (p, None) => Ok(voi::config::Config::System(voi::preset(
            p.unwrap_or("paper"),
        )?)),
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// flushed and synced, then renamed into place.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp: PathBuf = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let io = |e: std::io::Error| CliError::internal(format!("{}: {e}", path.display()));
    let mut f = std::fs::File::create(&tmp).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    f.sync_all().map_err(io)?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(())
}

/// Writes `value` as pretty-printed JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| CliError::internal(format!("{}: {e}", path.display())))?;
    write_atomic(path, text.as_bytes())
}

/// Parses a spec's TOML text, reporting the line and column of an error.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, CliError> {
    toml::from_str(text).map_err(|e| {
        let m = voi::config::toml_error(text, e).to_string();
        CliError::input(format!("spec: {}", m.trim_start_matches("config: ")))
    })
}

/// `f` over `items` in parallel, one tick of `bar` per item. An error is
/// that of the first failing item in order, so which one is reported does
/// not depend on timing (a parallel collect into `Result` returns any).
pub fn par_map_ordered<T: Sync, R: Send>(
    items: &[T],
    bar: &indicatif::ProgressBar,
    f: impl Fn(&T) -> Result<R, CliError> + Sync + Send,
) -> Result<Vec<R>, CliError> {
    use rayon::prelude::*;
    let out: Vec<Result<R, CliError>> = items
        .par_iter()
        .map(|x| {
            let r = f(x);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    out.into_iter().collect()
}

pub mod channel_study;
pub mod multiloop;
pub mod plot;
pub mod reproduce;
pub mod scale_study;
pub mod shard;
pub mod spec;

/// A results folder built under a temporary name beside its destination
/// and renamed into place only when complete (with a `COMPLETE` marker
/// written last), so a killed run leaves the previous results or none.
/// Dropped unfinished, it removes its temporary folder.
pub struct OutputDir {
    tmp: PathBuf,
    out: PathBuf,
    done: bool,
}

impl OutputDir {
    /// Checks `out` and creates the temporary folder.
    pub fn begin(out: &Path, flag: &str) -> Result<OutputDir, CliError> {
        if out.is_file() {
            return Err(CliError::input(format!(
                "{flag} {}: exists and is a file; give a folder",
                out.display()
            )));
        }
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent)
            .map_err(|e| CliError::input(format!("{flag} {}: {e}", out.display())))?;
        let name = out
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        recover_stale(&parent, &name, out);
        let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp)
            .map_err(|e| CliError::input(format!("{flag} {}: not writable: {e}", out.display())))?;
        Ok(OutputDir {
            tmp,
            out: out.to_path_buf(),
            done: false,
        })
    }
    /// The folder to write into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }
    /// Writes the completion marker and puts the folder in place of `out`.
    pub fn finish(mut self) -> Result<(), CliError> {
        write_atomic(&self.tmp.join("COMPLETE"), b"")?;
        publish(&self.tmp, &self.out)?;
        self.done = true;
        Ok(())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// True when no process `pid` runs (Linux: no /proc entry); elsewhere
/// nothing is known, so every pid counts as alive.
fn pid_is_dead(pid: u32) -> bool {
    cfg!(target_os = "linux") && !Path::new(&format!("/proc/{pid}")).exists()
}

/// Cleans up after runs that were killed (SIGKILL gives no chance to
/// clean): their temporary folders are removed, and previous results that
/// a run had moved aside just before putting its own in place are put back
/// when `out` is missing.
fn recover_stale(parent: &Path, name: &str, out: &Path) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        for (kind, restore) in [("tmp", false), ("old", true)] {
            let prefix = format!(".{name}.{kind}-");
            let Some(pid) = file
                .strip_prefix(&prefix)
                .and_then(|p| p.parse::<u32>().ok())
            else {
                continue;
            };
            if !pid_is_dead(pid) {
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

/// A progress bar on stderr, hidden with `quiet` or when stderr is not a
/// terminal.
pub fn progress_bar(len: u64, quiet: bool, what: &str) -> indicatif::ProgressBar {
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::hidden());
    }
    let b = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix:>10} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
    ) {
        b.set_style(style.progress_chars("=> "));
    }
    b.set_prefix(what.to_string());
    b
}
