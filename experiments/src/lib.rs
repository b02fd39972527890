//! # voi-experiments — the binaries and the studies
//!
//! The binaries (`dp_solve`, `simulate`, `reproduce`, `multiloop_scale`)
//! are thin shells over the libraries: parse the arguments, validate,
//! run, write. This crate holds what they share.
//!
//! ## A guided tour
//!
//! - this module: resolving the system (`--preset`/`--config`), errors as
//!   one line with the right exit status ([`CliError`]), Ctrl-C
//!   ([`interrupt_flag`]), files written atomically ([`write_atomic`]) and
//!   results folders that appear only when complete and are held by one run
//!   at a time ([`OutputDir`], [`OutLock`]);
//! - [`spec`]: the paper-figure experiment spec; [`reproduce`]: that
//!   experiment (DP sweep, Monte Carlo, figures, checks, REPORT.md);
//! - [`channel_study`], [`multiloop`], [`scale_study`]: the cell-sweep
//!   studies, and [`shard`]: splitting them over machines;
//! - [`plot`]: the figures (PNG and SVG); [`table`]: the CSV tables.
//!
//! ## Example
//!
//! ```
//! use voi_experiments::table::Csv;
//!
//! let mut t = Csv::new(&["policy", "total_cost"]);
//! t.push(vec!["voip".into(), 0.16.to_string()]);
//! assert_eq!(t.text(), "policy,total_cost\nvoip,0.16\n");
//! ```

use std::fmt::Display;
use std::io::Write;
use std::path::Path;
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

/// Set once a run has begun to write its output ([`OutputDir::begin`]):
/// before that a SIGINT exits at once (there is nothing to clean up, and a
/// long reduction or check need not unwind its tables first).
pub(crate) static OUTPUT_STARTED: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// The flag set by SIGINT (Ctrl-C), installed on first use; a second
/// SIGINT exits at once, and so does the first before any output has
/// begun (with the same message and status). Long runs poll it and stop
/// cleanly, removing their temporary output.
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
            if !OUTPUT_STARTED.load(Ordering::SeqCst) {
                eprintln!("error: {}", interrupted().message);
                std::process::exit(i32::from(INTERRUPTED));
            }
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

/// Writes `bytes` to `path` atomically: a temporary file in the same folder
/// (removed again if anything fails), flushed and synced, then renamed into
/// place. The file gets the permissions a plain create would give (0666
/// less the umask), not the 0600 of a private temporary.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let io = |e: std::io::Error| CliError::internal(format!("{}: {e}", path.display()));
    let prefix = format!(".{name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut f = builder.tempfile_in(dir).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    f.as_file().sync_all().map_err(io)?;
    f.persist(path).map_err(|e| io(e.error))?;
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

pub mod benchmarks;
pub mod channel_study;
pub mod multiloop;
pub mod outdir;
pub mod outputs;
pub mod plot;
pub mod reproduce;
pub mod scale_study;
pub mod shard;
pub mod spec;
pub mod study;
pub mod table;

pub use outdir::{OutLock, OutputDir};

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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("voi-lib-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_failed_atomic_write_leaves_no_temporary_behind() {
        let d = scratch("atomic");
        // The rename onto a folder fails after the data were written.
        std::fs::create_dir(d.join("x")).unwrap();
        assert!(write_atomic(&d.join("x"), b"data").is_err());
        assert_eq!(names(&d), vec!["x".to_string()]);
        // A good write replaces the file and leaves nothing else.
        write_atomic(&d.join("y"), b"one").unwrap();
        write_atomic(&d.join("y"), b"two").unwrap();
        assert_eq!(std::fs::read(d.join("y")).unwrap(), b"two");
        assert_eq!(names(&d), vec!["x".to_string(), "y".to_string()]);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            // The permissions of a plain create (whatever the umask), not
            // those of a private 0600 temporary.
            std::fs::File::create(d.join("z")).unwrap();
            let mode = |f: &str| std::fs::metadata(d.join(f)).unwrap().permissions().mode();
            assert_eq!(mode("y"), mode("z"));
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn the_lock_is_exclusive_and_released_with_its_holder() {
        let d = scratch("lock");
        let out = d.join("res");
        let a = OutLock::take(&d, "res", &out, "--out").unwrap();
        assert!(a.held());
        let e = OutLock::take(&d, "res", &out, "--out").err().unwrap();
        assert_eq!(e.status, 2);
        assert!(
            e.message.contains("another run is writing"),
            "{}",
            e.message
        );
        drop(a);
        assert!(names(&d).is_empty(), "{:?}", names(&d));
        let b = OutLock::take(&d, "res", &out, "--out").unwrap();
        assert!(b.held());
        drop(b);
        let _ = std::fs::remove_dir_all(&d);
    }
}
