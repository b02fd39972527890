//! `dp_solve`: the exact optimal triggering policy by backward induction,
//! the exact values of the proxy, AoI-based and age-optimal policies, and
//! the value tables as `.npy`.

use clap::{Parser, ValueEnum};
use ndarray::{Array2, IxDyn};
use ndarray_npy::WritableElement;
use serde_json::json;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};
use voi::config::Config;
use voi::NcsProblem;
use voi_experiments::shard::parse_shard;
use voi_experiments::{
    load_config, par_map_ordered, parse_args, run_main, write_atomic, write_json, CliError,
    OutputDir,
};
use voi_solvers::dp::{
    self, SolveOptions, SolveParams, DEFAULT_GRADE_4D, DEFAULT_GRID, DEFAULT_GRID_4D,
    DEFAULT_MAX_MEMORY, MIN_GRID,
};
use voi_solvers::report::Mode;
use voi_solvers::{Model, Plan, PolicyId, ReportOptions};

/// Exact Value-of-Information triggering by backward induction (MODEL.md §5).
///
/// With no arguments: the paper preset, θ ∈ {0, 0.03, …, 0.30}. Prints, per
/// θ, the optimal total cost Ψ, the VoI proxy's (and its gap), the
/// AoI-based, age-optimal and best periodic costs (the best period up to
/// --max-period, with that period) and the rates, and writes the value
/// tables to `--out`: summary.json (also the periods named by --period)
/// and, per θ, theta_<θ>/{V,rho,decision}.npy (--tables chooses which),
/// axes.npz and meta.json.
#[derive(Parser, Debug)]
#[command(name = "dp_solve", version)]
struct Args {
    #[arg(
        long,
        value_name = "NAME",
        help = format!("Built-in system (default: paper): {} (docs/presets.md)", voi::model::PRESETS.join(", "))
    )]
    preset: Option<String>,
    /// TOML config with a `[system]`, `[continuous]` or `[trigger]` table.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Transmission cost θ (repeatable; default 0, 0.03, …, 0.30).
    #[arg(long, allow_hyphen_values = true)]
    theta: Vec<f64>,
    /// Periodic policies to value besides the best one (repeatable): send
    /// iff k ≡ 0 (mod P).
    #[arg(long, value_name = "P", allow_hyphen_values = true)]
    period: Vec<usize>,
    /// The best periodic policy is searched over periods 1..=N.
    #[arg(
        long,
        value_name = "N",
        default_value_t = voi_solvers::DEFAULT_MAX_PERIOD,
        allow_hyphen_values = true
    )]
    max_period: usize,
    #[arg(
        long,
        allow_hyphen_values = true,
        help = format!("Grid nodes per axis (odd, at least {MIN_GRID}). Default: {DEFAULT_GRID} when the grids have at most three dimensions, {DEFAULT_GRID_4D} when they have four (the state dimension less the directions no stage weight sees, MODEL.md §5b)")
    )]
    grid: Option<usize>,
    /// Box margin beyond the no-send ellipsoid, in noise standard deviations.
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    margin: f64,
    #[arg(
        long,
        allow_hyphen_values = true,
        help = format!("Graded grids (0 = uniform): along the axes the stage weight sees, the nodes are x_j = L sinh(α u_j)/sinh(α) with u_j uniform, α this value (0 to 8), so the spacing at the centre is α/sinh(α) of the uniform one (3: 0.30) and the switching surface is resolved on far fewer nodes. With a singular weight, the boxes, the strip's axes and their grading come from a pilot Monte Carlo of VoIP (docs/graded.md). About 2-3 times slower per node. Default: 0 when the grids have at most three dimensions, {DEFAULT_GRADE_4D} when they have four (there the uniform default grid puts the optimum's rate several per cent off)")
    )]
    grade: Option<f64>,
    /// Average-cost optimum of the time-invariant problem (relative value
    /// iteration; a `[system]` uses the DARE's Γ).
    #[arg(long)]
    stationary: bool,
    /// Probability that a sent packet is lost (i.i.d.), with
    /// acknowledgements: the sensor learns of the loss at once, so its
    /// error restarts only on delivery (docs/channel.md). All policies are
    /// then valued on that channel; not with --stationary.
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "P",
        allow_hyphen_values = true
    )]
    loss: f64,
    /// Output folder.
    #[arg(long, default_value = "results/dp_solve")]
    out: PathBuf,
    /// Which value tables to write per θ (default all): all = V.npy,
    /// rho.npy and decision.npy; decisions = decision.npy only; none = no
    /// .npy table. axes.npz and meta.json are always written.
    #[arg(long, value_enum, value_name = "WHICH")]
    tables: Option<TableSet>,
    /// Write V.npy and rho.npy as float32 (each value rounded to the
    /// nearest f32) instead of float64.
    #[arg(long)]
    float32: bool,
    /// Refuse value tables larger than this many bytes.
    #[arg(long, default_value_t = DEFAULT_MAX_MEMORY, allow_hyphen_values = true)]
    max_memory: u64,
    /// Singular stage weights (docs/singular.md): fail (exit 2, nothing
    /// written) instead of warning when the box moves the optimal cost by
    /// more than this fraction of it (the change with 1.5 times wider
    /// boxes, or the bound from the mass near the box edge).
    #[arg(long, value_name = "REL", allow_hyphen_values = true)]
    box_tolerance: Option<f64>,
    /// Also value the tuned proxy (MODEL.md §10): send iff η'M_kη > θ′,
    /// charged θ, θ′ ≤ θ minimising its own exact cost (a search of about
    /// 13 valuations on the optimum's grids, so a θ takes 3-4 times as
    /// long); summary.json gains voip_tuned_cost, _rate, _mse,
    /// _threshold, gap_voip_tuned and voip_tuned_search.
    #[arg(long)]
    tuned: bool,
    /// Also value the fitted VoI trigger (MODEL.md §10, docs/certify.md):
    /// the greedy rule of a value function fitted by fitted value
    /// iteration, valued exactly on the optimum's grids; summary.json
    /// gains voi_fitted_cost, _rate, _mse and gap_voi_fitted. Lossless
    /// channel only.
    #[arg(long)]
    fitted: bool,
    /// No table, no progress bar.
    #[arg(long)]
    quiet: bool,
    /// Run only the I-th of N disjoint parts of the θ sweep (1 ≤ I ≤ N;
    /// θ number j goes to part j mod N + 1), e.g. one task of a cluster
    /// job array; `--merge` combines the parts.
    #[arg(long, value_name = "I/N", conflicts_with = "merge")]
    shard: Option<String>,
    /// Combine the output folders of all N shards of one sweep into --out:
    /// the same summary.json, byte for byte, and tables as a single run.
    #[arg(long, value_name = "DIR", num_args = 1..)]
    merge: Vec<PathBuf>,
}

/// The value tables `--tables` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum TableSet {
    /// No .npy table.
    None,
    /// decision.npy only.
    Decisions,
    /// V.npy, rho.npy and decision.npy.
    All,
}

/// What of the tables is written: which, and V and ρ in float32.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct TableChoice {
    set: TableSet,
    float32: bool,
}

impl TableChoice {
    fn is_default(&self) -> bool {
        self.set == TableSet::All && !self.float32
    }
    /// The arrays written, in the order of meta.json.
    fn written(&self) -> &'static [&'static str] {
        match self.set {
            TableSet::None => &[],
            TableSet::Decisions => &["decision"],
            TableSet::All => &["V", "rho", "decision"],
        }
    }
    fn dtype(&self, name: &str) -> &'static str {
        match name {
            "decision" => "uint8",
            _ if self.float32 => "float32",
            _ => "float64",
        }
    }
    /// Bytes a grid node costs while the tables are written: one stage's
    /// V, ρ (f64) and decision (u8) from `Solution::stage_tables`, and a
    /// stage of V or ρ converted to f32; nothing without tables.
    fn bytes_per_node(&self) -> u64 {
        match self.set {
            TableSet::None => 0,
            _ => 17 + if self.float32 { 4 } else { 0 },
        }
    }
    /// meta.json's and summary.json's record of a choice other than the
    /// default (the default's files stay as they were).
    fn json(&self) -> serde_json::Value {
        let dtypes: serde_json::Map<String, serde_json::Value> = self
            .written()
            .iter()
            .map(|&n| (n.to_string(), json!(self.dtype(n))))
            .collect();
        json!({ "written": self.written(), "dtype": dtypes })
    }
}

/// Per-stage progress is shown for solves whose grid has at least this
/// many nodes.
const STAGE_PROGRESS_NODES: u64 = 100_000;

/// Writes summary.json (the one writer, so a single run and a merge of
/// shards format it alike) and completes the folder.
fn write_summary(dir: OutputDir, summary: &serde_json::Value) -> Result<(), CliError> {
    write_json(&dir.path().join("summary.json"), summary)?;
    dir.finish()
}

/// `--merge`: checks that the folders are the N complete shards of one
/// sweep and writes the single-run output.
fn merge(args: &Args) -> Result<(), CliError> {
    let read = |d: &PathBuf| -> Result<serde_json::Value, CliError> {
        if !d.join("COMPLETE").is_file() {
            return Err(CliError::input(format!(
                "--merge {}: not a complete dp_solve output (no COMPLETE marker)",
                d.display()
            )));
        }
        let text = std::fs::read_to_string(d.join("summary.json"))
            .map_err(|e| CliError::input(format!("--merge {}: {e}", d.display())))?;
        serde_json::from_str(&text)
            .map_err(|e| CliError::input(format!("--merge {}: summary.json: {e}", d.display())))
    };
    let parts: Vec<serde_json::Value> = args.merge.iter().map(read).collect::<Result<_, _>>()?;
    let shard_of =
        |v: &serde_json::Value, d: &PathBuf| -> Result<(usize, usize, Vec<f64>), CliError> {
            let s = &v["shard"];
            let get = |k: &str| s[k].as_u64().map(|x| x as usize);
            match (get("index"), get("count"), s["thetas"].as_array()) {
                (Some(i), Some(n), Some(t)) => {
                    Ok((i, n, t.iter().filter_map(|x| x.as_f64()).collect()))
                }
                _ => Err(CliError::input(format!(
                    "--merge {}: not a shard (run with --shard I/N)",
                    d.display()
                ))),
            }
        };
    let (_, count, thetas) = shard_of(&parts[0], &args.merge[0])?;
    let mut seen = vec![false; count];
    let strip = |v: &serde_json::Value| {
        let mut h = v.clone();
        if let Some(o) = h.as_object_mut() {
            o.remove("shard");
            o.remove("results");
        }
        h
    };
    let header = strip(&parts[0]);
    for (v, d) in parts.iter().zip(&args.merge) {
        let (i, n, t) = shard_of(v, d)?;
        if n != count || t != thetas || strip(v) != header {
            return Err(CliError::input(format!("--merge {}: a shard of a different sweep (config, grid, θ list or shard count differ)", d.display())));
        }
        if std::mem::replace(&mut seen[i - 1], true) {
            return Err(CliError::input(format!(
                "--merge {}: shard {i}/{n} given twice",
                d.display()
            )));
        }
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(CliError::input(format!(
            "--merge: shard {}/{count} is missing",
            missing + 1
        )));
    }
    // Results in the sweep's θ order, as a single run writes them.
    let mut by_theta: Vec<Option<(serde_json::Value, &PathBuf)>> = vec![None; thetas.len()];
    for (v, d) in parts.iter().zip(&args.merge) {
        for r in v["results"].as_array().into_iter().flatten() {
            let t = r["theta"].as_f64().unwrap_or(f64::NAN);
            match thetas.iter().position(|&x| x == t) {
                Some(j) if by_theta[j].is_none() => by_theta[j] = Some((r.clone(), d)),
                _ => {
                    return Err(CliError::input(format!(
                        "--merge {}: unexpected or repeated θ = {t}",
                        d.display()
                    )))
                }
            }
        }
    }
    let dir = OutputDir::begin(&args.out, "--out")?;
    let mut results = Vec::new();
    for (j, entry) in by_theta.into_iter().enumerate() {
        let (r, d) = entry
            .ok_or_else(|| CliError::input(format!("--merge: no shard holds θ = {}", thetas[j])))?;
        let name = theta_dir_name(thetas[j]);
        let (from, to) = (d.join(&name), dir.path().join(&name));
        if from.is_dir() {
            std::fs::create_dir_all(&to)
                .map_err(|e| CliError::internal(format!("{}: {e}", to.display())))?;
            for f in std::fs::read_dir(&from)
                .map_err(|e| CliError::input(format!("{}: {e}", from.display())))?
            {
                let f = f.map_err(|e| CliError::internal(e.to_string()))?;
                let bytes = std::fs::read(f.path())
                    .map_err(|e| CliError::input(format!("{}: {e}", f.path().display())))?;
                write_atomic(&to.join(f.file_name()), &bytes)?;
            }
        }
        results.push(r);
    }
    let mut summary = header;
    summary["results"] = serde_json::json!(results);
    write_summary(dir, &summary)?;
    if !args.quiet {
        eprintln!("merged {} shards into {}", count, args.out.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Args = match parse_args() {
        Ok(a) => a,
        Err(c) => return c,
    };
    run_main(move || dp_solve(args))
}

/// The default θ grid, computed as 3i/100.
fn default_thetas() -> Vec<f64> {
    (0..=10).map(|i| (3 * i) as f64 / 100.0).collect()
}

/// The config record of summary.json and meta.json: the plant's or the
/// abstract problem's spec, and the channel when it loses packets.
fn config_json(model: &Model) -> serde_json::Value {
    let mut c = match model {
        Model::Plant(n) => json!({ "system": n.system.spec() }),
        Model::Abstract(t) => json!({ "trigger": t.spec() }),
    };
    let loss = model.trigger().loss();
    if loss > 0.0 {
        c["channel"] = json!({ "loss": loss, "acknowledgements": true });
    }
    c
}

/// One θ's results.
struct Row {
    summary: serde_json::Value,
    line: Line,
}

/// One θ's line of the printed table.
struct Line {
    theta: f64,
    optimal: voi::Metrics,
    voip: voi::Metrics,
    /// VoIP's gap, a fraction.
    gap: f64,
    aoi_cost: f64,
    age_optimal_cost: f64,
    /// The best period and its cost.
    periodic: (usize, f64),
    /// The tuned proxy's cost, gap and θ′ (with --tuned).
    tuned: Option<(f64, f64, f64)>,
    /// The fitted trigger's cost and gap (with --fitted).
    fitted: Option<(f64, f64)>,
}

/// `theta_<θ>`: θ as Rust prints it (shortest round trip), or in
/// scientific notation when that is long (θ = 1e290 would be 291 digits,
/// beyond a file name's length).
fn theta_dir_name(theta: f64) -> String {
    let plain = format!("{theta}");
    if plain.len() <= 24 {
        format!("theta_{plain}")
    } else {
        format!("theta_{theta:e}")
    }
}

fn npy_err(path: &Path, e: impl std::fmt::Display) -> CliError {
    CliError::internal(format!("{}: {e}", path.display()))
}

/// A .npy file of the full shape whose data is appended stage by stage:
/// the header of `write_zeroed_npy` (ndarray-npy's own, as `write_npy`
/// writes it), then each stage's block in order, so the bytes are those of
/// `write_npy` on the stacked array.
struct NpyStream {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
}

impl NpyStream {
    fn create<A: WritableElement>(path: PathBuf, shape: &[usize]) -> Result<NpyStream, CliError> {
        let file = std::fs::File::create(&path).map_err(|e| npy_err(&path, e))?;
        ndarray_npy::write_zeroed_npy::<A, _>(&file, IxDyn(shape))
            .map_err(|e| npy_err(&path, e))?;
        // The file's offset is the end of the header.
        Ok(NpyStream {
            path,
            out: std::io::BufWriter::with_capacity(1 << 20, file),
        })
    }
    fn append<A: WritableElement>(&mut self, block: &[A]) -> Result<(), CliError> {
        A::write_slice(block, &mut self.out).map_err(|e| npy_err(&self.path, e))
    }
    fn finish(mut self) -> Result<(), CliError> {
        self.out.flush().map_err(|e| npy_err(&self.path, e))
    }
}

/// V and ρ as `--float32` asks: float64 as computed, or each value
/// rounded to the nearest f32.
fn append_float(s: &mut NpyStream, block: &[f64], float32: bool) -> Result<(), CliError> {
    if float32 {
        let b: Vec<f32> = block.iter().map(|&x| x as f32).collect();
        s.append(&b)
    } else {
        s.append(block)
    }
}

/// The tables of `choice` (V.npy, rho.npy, decision.npy of shape
/// K × nodes^d), written stage by stage from [`dp::Solution::stage_tables`]
/// so that only one stage's tables are in memory, then axes.npz.
fn write_tables(dir: &Path, sol: &dp::Solution, choice: TableChoice) -> Result<(), CliError> {
    let k_stages = sol.stages();
    let p = &sol.prep;
    let (d, nodes) = (p.dim(), p.nodes);
    let mut shape = vec![k_stages];
    shape.extend(std::iter::repeat_n(nodes, d));
    let written = choice.written();
    let float = |name: &str| -> Result<Option<NpyStream>, CliError> {
        if !written.contains(&name) {
            return Ok(None);
        }
        let path = dir.join(format!("{name}.npy"));
        if choice.float32 {
            NpyStream::create::<f32>(path, &shape).map(Some)
        } else {
            NpyStream::create::<f64>(path, &shape).map(Some)
        }
    };
    let mut v = float("V")?;
    let mut rho = float("rho")?;
    let mut dec = if written.contains(&"decision") {
        Some(NpyStream::create::<u8>(dir.join("decision.npy"), &shape)?)
    } else {
        None
    };
    if !written.is_empty() {
        for k in 0..k_stages {
            let t = sol.stage_tables(k);
            if let Some(s) = v.as_mut() {
                append_float(s, &t.v, choice.float32)?;
            }
            if let Some(s) = rho.as_mut() {
                append_float(s, &t.rho, choice.float32)?;
            }
            if let Some(s) = dec.as_mut() {
                s.append(&t.decision)?;
            }
        }
    }
    for s in [v, rho, dec].into_iter().flatten() {
        s.finish()?;
    }
    // Axes per stage (whitened coordinates) and the whitening matrix S,
    // η = S ξ.
    let path = dir.join("axes.npz");
    let file = std::fs::File::create(&path).map_err(|e| npy_err(&path, e))?;
    let mut npz = ndarray_npy::NpzWriter::new(file);
    for axis in 0..d {
        let mut a = Vec::with_capacity(k_stages * nodes);
        for k in 0..k_stages {
            a.extend(p.grid(k).grid.axis(axis));
        }
        let a = Array2::from_shape_vec((k_stages, nodes), a).map_err(CliError::internal)?;
        npz.add_array(format!("axis_{axis}"), &a)
            .map_err(|e| npy_err(&path, e))?;
    }
    let s = &p.whitening.s;
    let w = Array2::from_shape_vec((s.nrows(), s.ncols()), voi::linalg::to_row_major(s))
        .map_err(CliError::internal)?;
    npz.add_array("whitening", &w)
        .map_err(|e| npy_err(&path, e))?;
    npz.finish().map_err(|e| npy_err(&path, e))?;
    Ok(())
}

/// The settings of one θ's solves besides the options.
struct Sweep {
    report: ReportOptions,
    tables: TableChoice,
}

/// An observer that shows "θ: stage k of K, the share of nodes that
/// send, elapsed, remaining" as the message of `bar` (hidden with --quiet
/// or without a terminal). The estimate of what is left is the pass's own
/// (a singular problem's box search solves more than once).
fn stage_progress(bar: &indicatif::ProgressBar, theta: f64) -> dp::Observer {
    let bar = bar.clone();
    let start = Instant::now();
    dp::Observer::new(move |e: &dp::StageEvent| {
        let per = e.elapsed / e.done.max(1) as f64;
        let left = Duration::from_secs_f64(per * e.total.saturating_sub(e.done) as f64);
        bar.set_message(format!(
            "θ={theta} stage {} of {} (sending at {:.0} % of its nodes), {} elapsed, ~{} left",
            e.done,
            e.total,
            100.0 * e.send_share,
            short_duration(start.elapsed()),
            short_duration(left)
        ));
    })
}

/// "42s", "3m05s", "2h07m".
fn short_duration(d: Duration) -> String {
    let s = d.as_secs();
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, s % 3600 / 60),
    }
}

fn solve_theta(
    model: &Model,
    theta: f64,
    sweep: &Sweep,
    opts: &SolveOptions,
    progress: Option<dp::Observer>,
    dir: &Path,
) -> Result<Row, CliError> {
    let r = voi_solvers::report(model, theta, &sweep.report, opts, progress)?;
    let sol = r.solution();
    let (opt, voip_m, aoi_m, age_m) = (
        r.metrics(PolicyId::Optimal)?,
        r.metrics(PolicyId::Voip)?,
        r.metrics(PolicyId::Aoi)?,
        r.metrics(PolicyId::AgeOptimal)?,
    );
    let (best_p, best_m) = r.best_period;
    let (d, disc) = (r.discretisation, r.discretisation.error);
    let gap_of = |m: &voi::Metrics| r.gap(m);
    let gap = gap_of(&voip_m);
    let tdir = dir.join(theta_dir_name(theta));
    std::fs::create_dir_all(&tdir).map_err(|e| npy_err(&tdir, e))?;
    write_tables(&tdir, sol, sweep.tables)?;
    let mut meta = json!({
        "theta": theta,
        "config": config_json(model),
        "grid": opts.grid(),
        "margin": opts.margin(),
        "stages": sol.stages(),
        "version": voi::VERSION,
        "discretisation_error": disc,
        "coarse_grid": d.coarse_grid,
        "coordinates": "whitened: eta = S xi with S = axes.npz['whitening']; axis_i[k] holds stage k's nodes",
        "arrays": {
            "V": "V_k at the nodes, shape K x grid^n",
            "rho": "rho_k = G_{k+1}(A eta) - G_{k+1}(0)",
            "decision": "1 = send (VoI_k > 0), uint8",
        },
    });
    if opts.grade() > 0.0 {
        meta["grade"] = json!(opts.grade());
    }
    if !sweep.tables.is_default() {
        let describe = |name: &str| match name {
            "V" => format!(
                "V_k at the nodes, shape K x grid^n, {}",
                sweep.tables.dtype(name)
            ),
            "rho" => format!(
                "rho_k = G_{{k+1}}(A eta) - G_{{k+1}}(0), {}",
                sweep.tables.dtype(name)
            ),
            _ => "1 = send (VoI_k > 0), uint8".to_string(),
        };
        let arrays: serde_json::Map<String, serde_json::Value> = sweep
            .tables
            .written()
            .iter()
            .map(|&n| (n.to_string(), json!(describe(n))))
            .collect();
        meta["arrays"] = json!(arrays);
        meta["tables"] = sweep.tables.json();
    }
    write_json(&tdir.join("meta.json"), &meta)?;
    // Every policy's figures under keys derived from its name
    // (`ThetaReport::summary`).
    let summary = r.summary(opts.grid());
    let fitted = r
        .metrics(PolicyId::VoiFitted)
        .ok()
        .map(|m| (m.total_cost, gap_of(&m)));
    let tuned = r.comparison.get(PolicyId::VoipTuned).and_then(|c| {
        c.tuned
            .map(|s| (c.metrics.total_cost, gap_of(&c.metrics), s.threshold))
    });
    Ok(Row {
        summary,
        line: Line {
            theta,
            optimal: opt,
            voip: voip_m,
            gap,
            aoi_cost: aoi_m.total_cost,
            age_optimal_cost: age_m.total_cost,
            periodic: (best_p, best_m.total_cost),
            tuned,
            fitted,
        },
    })
}

fn stationary_theta(
    model: &Model,
    theta: f64,
    opts: &SolveOptions,
) -> Result<serde_json::Value, CliError> {
    let r = model.solve_stationary(theta, opts)?;
    Ok(json!({
        "theta": theta,
        "average_cost": r.average_cost,
        "relative_value_iteration": {
            "iterations": r.iterations,
            "lower": r.lower,
            "upper": r.upper,
            "tolerance": r.tolerance,
        },
        "threshold": r.threshold,
        "grid": opts.grid(),
    }))
}

fn dp_solve(args: Args) -> Result<(), CliError> {
    if !args.merge.is_empty() {
        return merge(&args);
    }
    let model = match load_config(args.preset.as_deref(), args.config.as_deref())? {
        Config::System(s) => Model::Plant(NcsProblem::new_cancellable(
            &s,
            Some(&voi_experiments::interrupt_flag()),
        )?),
        Config::Trigger(t) => Model::Abstract(t),
    };
    model.check_solvable()?;
    voi::problem::check_loss(args.loss)?;
    if args.stationary && args.loss > 0.0 {
        return Err(CliError::input(
            "--loss with --stationary: the average-cost solver is for the lossless channel; solve a long horizon instead",
        ));
    }
    let model = model.with_loss(args.loss)?.into_owned();
    let thetas = if args.theta.is_empty() {
        default_thetas()
    } else {
        args.theta.clone()
    };
    voi::policy::check_thetas(&thetas)?;
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let all_thetas = thetas.clone();
    let thetas: Vec<f64> = match shard {
        Some((i, n)) => thetas
            .iter()
            .enumerate()
            .filter(|(j, _)| j % n == i - 1)
            .map(|(_, &t)| t)
            .collect(),
        None => thetas,
    };
    if thetas.is_empty() {
        return Err(CliError::input(format!(
            "--shard {}: this part of a sweep of {} θ values is empty; use at most {} shards",
            args.shard.as_deref().unwrap_or(""),
            all_thetas.len(),
            all_thetas.len()
        )));
    }
    let report = ReportOptions {
        periods: args.period.clone(),
        max_period: args.max_period,
        box_tolerance: args.box_tolerance,
        tuned: args.tuned,
        fitted: args.fitted,
        extra: Vec::new(),
    };
    if let Some(rel) = args.box_tolerance {
        // The rule of the options, for the stationary solver as well.
        ReportOptions {
            box_tolerance: Some(rel),
            ..ReportOptions::default()
        }
        .check()?;
    }
    if !args.stationary {
        report.check()?;
    }
    let tables = TableChoice {
        set: args.tables.unwrap_or(TableSet::All),
        float32: args.float32,
    };
    if args.fitted && (args.stationary || args.loss > 0.0) {
        return Err(CliError::input(
            "--fitted with --stationary or --loss: the fitted trigger is fitted for the finite-horizon lossless problem",
        ));
    }
    if args.stationary && args.tuned {
        return Err(CliError::input(
            "--tuned with --stationary: the average-cost solver values no policy but the optimum",
        ));
    }
    if args.stationary && (args.tables.is_some() || args.float32) {
        return Err(CliError::input(format!(
            "{} with --stationary: the average-cost solver writes no value tables",
            if args.tables.is_some() {
                "--tables"
            } else {
                "--float32"
            }
        )));
    }
    if args.float32 && tables.set != TableSet::All {
        return Err(CliError::input(format!(
            "--float32 with --tables {}: only V.npy and rho.npy have a float type, and neither is written; give --tables all or leave out --float32",
            match tables.set {
                TableSet::None => "none",
                _ => "decisions",
            }
        )));
    }
    let params = SolveParams {
        grid: args.grid.unwrap_or(DEFAULT_GRID),
        margin: args.margin,
        grade: args.grade.unwrap_or(0.0),
        max_memory: args.max_memory,
        cancel: Some(voi_experiments::interrupt_flag()),
        ..SolveParams::default()
    };
    // Every rule of the sweep's solves, and their memory, before anything
    // is written; the default grid and grade follow the grids' dimension.
    let mode = if args.stationary {
        Mode::Stationary
    } else {
        Mode::FiniteHorizon { box_check: true }
    };
    let plan = voi_solvers::plan(&model, &thetas, params, args.grid, args.grade, mode)?;
    // The tables are written stage by stage: one stage's worth.
    let table_bytes = if args.stationary {
        0
    } else {
        plan.nodes() * tables.bytes_per_node()
    };
    plan.check_memory(table_bytes)?;
    let dir = OutputDir::begin(&args.out, "--out")?;
    let result = run_sweep(&args, &model, &thetas, &plan, report, tables, dir.path());
    let mut summary = result?;
    if let Some((i, n)) = shard {
        summary["shard"] = json!({ "index": i, "count": n, "thetas": all_thetas });
    }
    write_summary(dir, &summary)?;
    if !args.quiet {
        eprintln!("wrote {}", args.out.display());
    }
    Ok(())
}

fn run_sweep(
    args: &Args,
    model: &Model,
    thetas: &[f64],
    plan: &Plan,
    report: ReportOptions,
    tables: TableChoice,
    tmp: &Path,
) -> Result<serde_json::Value, CliError> {
    let opts = &plan.opts;
    let bar = voi_experiments::progress_bar(
        thetas.len() as u64,
        args.quiet,
        if args.stationary { "stationary" } else { "DP" },
    );
    let mut header = json!({
        "version": voi::VERSION,
        "config": config_json(model),
        "grid": opts.grid(),
        "margin": opts.margin(),
        "cost_units": match model {
            Model::Plant(_) => "Psi: total cost per step (MODEL.md section 2)",
            Model::Abstract(_) => "V_0(0)/K: cost per stage",
        },
    });
    if opts.grade() > 0.0 {
        header["grade"] = json!(opts.grade());
    }
    if args.stationary {
        let results = par_map_ordered(thetas, &bar, |&t| stationary_theta(model, t, opts))?;
        if !args.quiet {
            println!(
                "{:>8} {:>14} {:>10} {:>12}",
                "theta", "average_cost", "iters", "threshold"
            );
            for r in &results {
                println!(
                    "{:>8.3} {:>14.6} {:>10} {:>12}",
                    r["theta"].as_f64().unwrap_or(f64::NAN),
                    r["average_cost"].as_f64().unwrap_or(f64::NAN),
                    r["relative_value_iteration"]["iterations"],
                    r["threshold"]
                        .as_f64()
                        .map_or("-".into(), |x| format!("{x:.6}"))
                );
            }
        }
        let mut s = header;
        s["mode"] = json!("stationary");
        s["results"] = json!(results);
        return Ok(s);
    }
    let sweep = Sweep { report, tables };
    // Per-stage progress on large grids, in the θ bar's message.
    let stage_bars =
        !args.quiet && std::io::stderr().is_terminal() && plan.nodes() >= STAGE_PROGRESS_NODES;
    let rows = par_map_ordered(thetas, &bar, |&t| {
        let progress = stage_bars.then(|| stage_progress(&bar, t));
        let row = solve_theta(model, t, &sweep, opts, progress, tmp);
        if stage_bars {
            bar.set_message("");
        }
        row
    })?;
    if !args.quiet {
        println!(
            "{:>7} {:>12} {:>12} {:>8} {:>12} {:>12} {:>12} {:>4} {:>9} {:>9}",
            "theta",
            "optimal",
            "voip",
            "gap %",
            "aoi",
            "age-opt",
            "periodic",
            "p",
            "opt rate",
            "voip rate"
        );
        for r in &rows {
            let l = &r.line;
            println!(
                "{:>7.3} {:>12.6} {:>12.6} {:>8.2} {:>12.6} {:>12.6} {:>12.6} {:>4} {:>9.4} {:>9.4}",
                l.theta,
                l.optimal.total_cost,
                l.voip.total_cost,
                100.0 * l.gap,
                l.aoi_cost,
                l.age_optimal_cost,
                l.periodic.1,
                l.periodic.0,
                l.optimal.rate,
                l.voip.rate
            );
        }
        println!(
            "(costs: {}; voip = the paper's proxy, send iff η'M_kη > θ, on every channel{}; periodic = the best period p ≤ {})",
            match model {
                Model::Plant(_) => "total cost Ψ per step",
                Model::Abstract(_) => "V_0(0)/K per stage",
            },
            if model.trigger().loss() > 0.0 {
                "; the loss-aware variant (1 − p)·η'M_kη > θ is in summary.json as voip_loss_aware"
            } else {
                ""
            },
            args.max_period
        );
        if args.tuned {
            println!(
                "{:>7} {:>12} {:>8} {:>10}",
                "theta", "voip_tuned", "gap %", "theta'"
            );
            for l in rows.iter().map(|r| &r.line) {
                if let Some((cost, gap, threshold)) = l.tuned {
                    println!(
                        "{:>7.3} {:>12.6} {:>8.2} {:>10.4}",
                        l.theta,
                        cost,
                        100.0 * gap,
                        threshold
                    );
                }
            }
            println!("(voip_tuned = the proxy with its own threshold: send iff η'M_kη > θ', charged θ, θ' ≤ θ minimising its exact cost; MODEL.md §10)");
        }
        if args.fitted {
            println!("{:>7} {:>12} {:>8}", "theta", "voi_fitted", "gap %");
            for l in rows.iter().map(|r| &r.line) {
                if let Some((cost, gap)) = l.fitted {
                    println!("{:>7.3} {:>12.6} {:>8.3}", l.theta, cost, 100.0 * gap);
                }
            }
            println!("(voi_fitted = the greedy rule of a fitted value function b_k − β_k exp(−y'Λ_k y/2), valued exactly on the grid; MODEL.md §10, docs/certify.md)");
        }
    }
    // Warnings go to stderr even with --quiet: a box that is not good
    // enough must not pass unseen.
    for r in &rows {
        if let Some(w) = r.summary.get("warnings").and_then(|w| w.as_array()) {
            for m in w.iter().filter_map(|m| m.as_str()) {
                eprintln!("warning: {m}");
            }
        }
    }
    let mut s = header;
    if !tables.is_default() {
        s["tables"] = tables.json();
    }
    s["mode"] = json!("finite-horizon");
    s["max_period"] = json!(args.max_period);
    if let Some(r) = plan.reduced_to {
        let n = model.trigger().n();
        s["reduction"] = json!({
            "state_dim": n,
            "grid_dim": r,
            "what": "MODEL.md section 5b: the error has directions that no stage weight sees ((A, M_k) unobservable); the value is constant along them, so the grid holds only the seen coordinates (cost and rate exact on the smaller grid; the mse of the unseen ones by a forward pass; whitening in axes.npz is then n x grid_dim)",
        });
        if !args.quiet {
            println!("(reduced: {} of the error's {n} dimensions are seen by some stage weight; the grids have {r}, MODEL.md §5b)", r);
        }
    }
    s["results"] = json!(rows.into_iter().map(|r| r.summary).collect::<Vec<_>>());
    Ok(s)
}
