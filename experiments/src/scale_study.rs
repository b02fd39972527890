//! The scale study (`[scale_study]` specs): throughput and memory of the
//! many-loops simulator as the number of loops grows, up to N = 10^6
//! (issue 7, part 3; docs/multiloop.md).
//!
//! ```toml
//! [scale_study]
//! name = "scale"
//! loops = [1000, 10000, 100000, 1000000]
//! steps = 300
//! dim = 2
//! types = 8
//! seed = 1
//! capacity_fraction = 0.1
//! schedulers = ["voip", "aoi", "round_robin", "price"]
//! ```
//!
//! Each cell (one N) times `steps` steps of every scheduler on a random
//! family (top-c selection included; the price scheme's θ is calibrated
//! first, untimed) and records the state bytes per loop and the process's
//! peak resident memory. Timings are measurements: they vary from run to
//! run, unlike every other number the toolkit writes.

use crate::shard::Cells;
use crate::CliError;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;
use voi::multiloop::{
    bytes_per_loop_for, calibrate_price, FamilySpec, PriceOptions, Scheduler, Simulation,
};

/// The `[scale_study]` table.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScaleSpec {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Numbers of loops, one cell each.
    pub loops: Vec<usize>,
    pub steps: usize,
    #[serde(default = "default_dim")]
    pub dim: usize,
    #[serde(default = "default_types")]
    pub types: usize,
    pub seed: u64,
    /// c = round(fraction · N).
    #[serde(default = "default_fraction")]
    pub capacity_fraction: f64,
    /// Any of voip, aoi, round_robin, random, price.
    pub schedulers: Vec<String>,
}

fn default_dim() -> usize {
    2
}
fn default_types() -> usize {
    8
}
fn default_fraction() -> f64 {
    0.1
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    scale_study: ScaleSpec,
}

fn bad(field: &str, why: impl std::fmt::Display) -> CliError {
    CliError::input(format!("spec: scale_study.{field}: {why}"))
}

const SCHEDULERS: [&str; 5] = ["voip", "aoi", "round_robin", "random", "price"];

/// Parses and checks a `[scale_study]` spec.
pub fn parse(text: &str) -> Result<ScaleSpec, CliError> {
    let f: File = crate::parse_toml(text)?;
    let s = f.scale_study;
    if s.name.trim().is_empty() {
        return Err(bad("name", "must not be empty"));
    }
    if s.loops.is_empty() || s.loops.contains(&0) {
        return Err(bad("loops", "give at least one number of loops, each ≥ 1"));
    }
    if s.steps == 0 {
        return Err(bad("steps", "must be at least 1"));
    }
    if !(1..=3).contains(&s.dim) {
        return Err(bad(
            "dim",
            format!("{}: the simulator takes 1, 2 or 3", s.dim),
        ));
    }
    if s.types == 0 {
        return Err(bad("types", "must be at least 1"));
    }
    if !(s.capacity_fraction > 0.0 && s.capacity_fraction <= 1.0) {
        return Err(bad(
            "capacity_fraction",
            format!("{}: must lie in (0, 1]", s.capacity_fraction),
        ));
    }
    if s.schedulers.is_empty() {
        return Err(bad("schedulers", "give at least one"));
    }
    if let Some(x) = s
        .schedulers
        .iter()
        .find(|x| !SCHEDULERS.contains(&x.as_str()))
    {
        return Err(bad(
            "schedulers",
            format!("unknown `{x}`; allowed: {}", SCHEDULERS.join(", ")),
        ));
    }
    Ok(s)
}

/// One (N, scheduler) measurement.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    pub loops: usize,
    pub scheduler: String,
    pub capacity: usize,
    pub steps: usize,
    /// Wall time of the timed steps.
    pub seconds: f64,
    pub loop_steps_per_second: f64,
    /// The simulator's state arrays per loop.
    pub state_bytes_per_loop: usize,
    /// The process's peak resident memory after the run (monotone over
    /// the cells of one process; None where the system does not say).
    pub peak_rss_mib: Option<f64>,
    /// Worker threads of the process that timed it.
    pub threads: usize,
    /// Mean cost per loop (a sanity figure).
    pub mean_cost: f64,
}

/// A line of scale.csv.
#[derive(Serialize, Default)]
struct CsvRow<'a> {
    loops: usize,
    scheduler: &'a str,
    capacity: usize,
    steps: usize,
    threads: usize,
    seconds: f64,
    loop_steps_per_second: f64,
    state_bytes_per_loop: usize,
    peak_rss_mib: Option<f64>,
    mean_cost: f64,
}

impl<'a> CsvRow<'a> {
    fn of(r: &'a Row) -> CsvRow<'a> {
        CsvRow {
            loops: r.loops,
            scheduler: &r.scheduler,
            capacity: r.capacity,
            steps: r.steps,
            threads: r.threads,
            seconds: r.seconds,
            loop_steps_per_second: r.loop_steps_per_second,
            state_bytes_per_loop: r.state_bytes_per_loop,
            peak_rss_mib: r.peak_rss_mib,
            mean_cost: r.mean_cost,
        }
    }
}

/// Peak resident set size in MiB (Linux; None elsewhere).
fn peak_rss_mib() -> Option<f64> {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))?
                .split_whitespace()
                .nth(1)?
                .parse::<f64>()
                .ok()
        })
        .map(|kb| kb / 1024.0)
}

impl Cells for ScaleSpec {
    type Row = Row;
    fn count(&self) -> usize {
        self.loops.len()
    }
    fn run(&self, j: usize) -> Result<Vec<Row>, CliError> {
        let n = self.loops[j];
        let family = FamilySpec::new(self.types, self.seed, self.dim);
        let types = family.loop_types()?;
        let assignment = family.assignment(n);
        let c = ((self.capacity_fraction * n as f64).round() as usize).max(1);
        let mut rows = Vec::new();
        for name in &self.schedulers {
            let sched = match name.as_str() {
                "voip" => Scheduler::TopVoip,
                "aoi" => Scheduler::TopAoi,
                "round_robin" => Scheduler::RoundRobin,
                "random" => Scheduler::Random,
                _ => {
                    let cal = calibrate_price(
                        &types,
                        &assignment,
                        c,
                        self.steps.min(300),
                        self.seed + 1,
                        &PriceOptions {
                            sample: Some(20_000.min(n)),
                            tolerance: 2e-3,
                            max_iterations: 40,
                            burn_in: 0,
                        },
                    )?;
                    Scheduler::Price { theta: cal.theta }
                }
            };
            let mut sim = Simulation::new(&types, &assignment, c, sched.clone(), self.seed)?;
            let t = Instant::now();
            sim.run(self.steps);
            let seconds = t.elapsed().as_secs_f64();
            let r = sim.result();
            rows.push(Row {
                loops: n,
                scheduler: name.clone(),
                capacity: c,
                steps: self.steps,
                seconds,
                loop_steps_per_second: n as f64 * self.steps as f64 / seconds,
                state_bytes_per_loop: bytes_per_loop_for(self.dim, &sched),
                peak_rss_mib: peak_rss_mib(),
                threads: rayon::current_num_threads(),
                mean_cost: r.summary.mean_cost,
            });
        }
        Ok(rows)
    }
}

/// What `reproduce` writes as summary.json for a scale study.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub experiment: String,
    pub kind: &'static str,
    pub version: String,
    /// Worker threads of the timing processes ("2", or "1/2" when shards
    /// differed).
    pub threads: String,
    pub rows: Vec<Row>,
    pub files: Vec<String>,
}

impl crate::study::Study for ScaleSpec {
    const KIND: &'static str = "scale_study";
    type Summary = Summary;
    fn from_spec(text: &str) -> Result<ScaleSpec, CliError> {
        parse(text)
    }
    fn render(&self, text: &str, rows: Vec<Row>, dir: &Path) -> Result<Summary, CliError> {
        render(self, text, rows, dir)
    }
}

/// Writes scale.csv, scale.{png,svg}, REPORT.md and summary.json.
pub fn render(
    spec: &ScaleSpec,
    text: &str,
    rows: Vec<Row>,
    dir: &Path,
) -> Result<Summary, CliError> {
    use crate::plot::{Legend, Mark, Panel, Series};
    let mut out = crate::outputs::Outputs::new(dir);
    out.file("spec.toml", text.as_bytes())?;
    let csv: Vec<CsvRow> = rows.iter().map(CsvRow::of).collect();
    out.csv("scale.csv", &crate::table::Csv::of(&csv))?;
    let x = |r: &Row| (r.loops as f64).log10();
    let mut speed = Vec::new();
    let mut memory = Vec::new();
    for (i, name) in spec.schedulers.iter().enumerate() {
        let mine: Vec<&Row> = rows.iter().filter(|r| &r.scheduler == name).collect();
        let pts: Vec<(f64, f64)> = mine
            .iter()
            .map(|r| (x(r), r.loop_steps_per_second / 1e6))
            .collect();
        speed.push(Series::new(name.as_str(), Mark::Line, i, pts.clone()));
        speed.push(Series::new("", Mark::Points, i, pts));
        let state: Vec<(f64, f64)> = mine
            .iter()
            .map(|r| (x(r), r.state_bytes_per_loop as f64))
            .collect();
        memory.push(Series::new(format!("{name}: state"), Mark::Line, i, state));
    }
    let lo = rows.iter().map(x).fold(f64::INFINITY, f64::min);
    let hi = rows.iter().map(x).fold(f64::NEG_INFINITY, f64::max);
    speed.push(Series::new(
        "target 10 M loop-steps/s",
        Mark::Dashed,
        7,
        vec![(lo, 10.0), (hi, 10.0)],
    ));
    // Peak memory per loop of the largest N's cells (the process peak over
    // the loops of that cell).
    let rss: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| {
            r.peak_rss_mib
                .map(|m| (x(r), m * 1048576.0 / r.loops as f64))
        })
        .collect();
    if rss.iter().any(|p| p.0 == hi) {
        memory.push(Series::new(
            "process peak RSS / N",
            Mark::Points,
            6,
            rss.into_iter().filter(|p| p.0 == hi).collect(),
        ));
    }
    // The threads of the processes that timed the rows (a merge may join
    // shards timed on different machines).
    let mut counts: Vec<usize> = rows.iter().map(|r| r.threads).collect();
    counts.sort_unstable();
    counts.dedup();
    let threads = counts
        .iter()
        .map(|t| t.to_string())
        .collect::<Vec<_>>()
        .join("/");
    let mut p1 = Panel::new(
        format!(
            "{}: {} steps of N loops (dimension {}), c = {} N, {threads} threads",
            spec.name, spec.steps, spec.dim, spec.capacity_fraction
        ),
        "log10 N (loops)",
        "million loop-steps per second",
        speed,
    );
    p1.y_from_zero = true;
    p1.headroom = 0.35;
    p1.legend = Legend::UpperLeft;
    let mut p2 = Panel::new(
        "Memory per loop",
        "log10 N (loops)",
        "bytes per loop",
        memory,
    );
    p2.y_from_zero = true;
    p2.headroom = 0.4;
    p2.legend = Legend::UpperRight;
    out.figure("scale", &[p1, p2], 900, 420)?;
    let mut report = format!(
        "# {}\n\n{}\n\n{} steps, dimension {}, {} types, c = {}·N, seed {}, {threads} threads. Generated by `reproduce`, version {}. Timings are measurements on the machine that ran this.\n\n| N | scheduler | seconds | loop-steps/s | state bytes/loop | peak RSS (MiB) |\n|---|---|---|---|---|---|\n",
        spec.name,
        spec.description,
        spec.steps,
        spec.dim,
        spec.types,
        spec.capacity_fraction,
        spec.seed,
        voi::VERSION
    );
    for r in &rows {
        report.push_str(&format!(
            "| {} | {} | {:.3} | {:.3e} | {} | {:.1} |\n",
            r.loops,
            r.scheduler,
            r.seconds,
            r.loop_steps_per_second,
            r.state_bytes_per_loop,
            r.peak_rss_mib.map_or("—".into(), |m| format!("{m:.1}"))
        ));
    }
    out.file("REPORT.md", report.as_bytes())?;
    let summary = Summary {
        experiment: spec.name.clone(),
        kind: "scale_study",
        version: voi::VERSION.to_string(),
        threads,
        rows,
        files: out.into_files(),
    };
    crate::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}
