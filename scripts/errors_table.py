#!/usr/bin/env python3
"""Regenerates docs/errors.md: runs every documented bad input through the
release binaries and records the exit status and the exact message.

    cargo build --release && python3 scripts/errors_table.py

The test experiments/tests/errors_doc.rs runs the same commands from the
table and fails when a message or status no longer matches, so the table
cannot go stale silently.
"""
import pathlib
import shlex
import subprocess
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
BAD = "experiments/tests/bad_inputs"

# (input class, command, tests that cover the rule besides errors_doc)
ROWS = [
    ("wrong shapes", f"dp_solve --config {BAD}/shape.toml --out OUT", "tests/validation.rs: wrong_shape, ragged_and_empty"),
    ("NaN in a matrix", f"dp_solve --config {BAD}/nan.toml --out OUT", "tests/validation.rs: non_finite_entries"),
    ("±inf in a matrix", f"simulate --config {BAD}/inf.toml --policy always", "tests/validation.rs: non_finite_entries"),
    ("NaN θ", "dp_solve --theta nan --out OUT", "cli.rs: dp_solve_bad_inputs_leave_no_output"),
    ("infinite θ", "simulate --policy voip --theta inf", "cli.rs: dp_solve_bad_inputs_leave_no_output (dp_solve --theta inf)"),
    ("--max-hours not positive", "simulate --policy always --max-hours 0", "cli.rs: an_absurd_run_is_refused_with_its_estimate"),
    ("θ beyond the problem's scale", "dp_solve --theta 1e308 --out OUT", "python/tests/test_errors.py"),
    ("negative θ", "dp_solve --theta -0.1 --out OUT", "python/tests/test_errors.py (solve, compare, best_period, simulate)"),
    ("negative θ (simulate)", "simulate --policy voip --theta -0.1", "python/tests/test_errors.py"),
    ("θ = 0 in certify (nothing to bracket)", "certify --theta 0 --out OUT", "—"),
    ("a θ given twice", "dp_solve --theta 0.1 --theta 0.3 --theta 0.1 --out OUT", "python/tests/test_errors.py (compare)"),
    ("--out a folder of the user's (nothing touched)", f"dp_solve --theta 0.1 --out {BAD}", "out_folder.rs: a_folder_of_the_users_is_refused_and_left_as_it_was"),
    ("--out the current folder", "dp_solve --theta 0.1 --out .", "out_folder.rs: a_symbolic_link_is_resolved_before_the_lock_and_the_current_folder_is_refused"),
    ("a valued send rate below zero (warning, runs)", "dp_solve --preset double_integrator --theta 30 --tables none --quiet --out OUT", "runaway.rs: no_valued_send_rate_is_negative_and_the_warning_says_why"),
    ("NaN grid margin (box span)", "dp_solve --margin nan --out OUT", "—"),
    ("negative grid margin", "dp_solve --margin -1 --out OUT", "—"),
    ("grid grading above 8", "dp_solve --grade 9 --out OUT", "—"),
    ("NaN grid grading (simulate's optimal rule)", "simulate --policy optimal --theta 0.3 --grade nan", "—"),
    ("zero grid margin (simulate's optimal rule)", "simulate --policy optimal --theta 0.3 --margin 0", "cli.rs: simulate_bad_inputs"),
    ("non-symmetric W", f"dp_solve --config {BAD}/nonsym_w.toml --out OUT", "tests/validation.rs: non_symmetric_covariances_and_weights"),
    ("indefinite Q", f"dp_solve --config {BAD}/indef_q.toml --out OUT", "tests/validation.rs: indefinite_covariances_and_weights"),
    ("indefinite Qf", f"dp_solve --config {BAD}/indef_qf.toml --out OUT", "tests/validation.rs: indefinite_covariances_and_weights"),
    ("indefinite R0", f"dp_solve --config {BAD}/indef_r0.toml --out OUT", "tests/validation.rs: indefinite_covariances_and_weights"),
    ("R not positive definite", f"dp_solve --config {BAD}/r_singular.toml --out OUT", "tests/validation.rs: r_must_be_positive_definite"),
    ("negative delay", f"dp_solve --config {BAD}/neg_delay.toml --out OUT", "tests/validation.rs: delay_and_horizon_rules"),
    ("horizon 0", f"dp_solve --config {BAD}/zero_horizon.toml --out OUT", "tests/validation.rs: delay_and_horizon_rules"),
    ("delay larger than the horizon (solver: refused)", f"dp_solve --config {BAD}/delay_gt_horizon.toml --out OUT", "—"),
    ("singular stage weights, box worse than --box-tolerance", "dp_solve --preset cart_pole --grid 9 --grade 0 --theta 0.01 --quiet --box-tolerance 0.01 --out OUT", "experiments/tests/errors_doc.rs"),
    ("graded grid too coarse for a singular weight's boxes (negative optimal cost)", "dp_solve --preset cart_pole --grid 9 --theta 0.01 --quiet --out OUT", "experiments/tests/errors_doc.rs; solvers dp::tests::a_negative_value_is_refused"),
    ("--box-tolerance not positive", "dp_solve --preset double_integrator --box-tolerance -1 --out OUT", "experiments/tests/errors_doc.rs"),
    ("singular stage weights, box not converged (warning, runs)", "dp_solve --preset dc_motor --grid 9 --grade 0 --theta 0.1 --quiet --out OUT", "tests/singular.rs (the box report); experiments/tests/errors_doc.rs"),
    ("a policy valued below the optimum beyond the resolution (warning, runs)", "dp_solve --preset dc_motor --grid 17 --grade 0 --theta 0.03 --quiet --out OUT", "python/tests/test_native.py: test_a_policy_valued_below_the_optimum_warns_with_the_fix"),
    ("delay larger than the horizon (simulator: warning, runs)", f"simulate --config {BAD}/delay_gt_horizon.toml --policy always --trials 10", "tests/validation.rs: delay_and_horizon_rules (the flag)"),
    ("(A, B) not stabilisable where a DARE is needed", f"dp_solve --stationary --config {BAD}/unstabilisable.toml --out OUT", "tests/lqg.rs: unstabilisable_pair_is_refused"),
    ("every stage weight zero (nothing to decide)", f"dp_solve --config {BAD}/zero_weights.toml --out OUT", "tests/oracles.rs: bad_inputs_are_refused; tests/singular.rs: all_zero_weights_are_refused_with_the_reason"),
    ("Riccati iterates overflow", f"dp_solve --config {BAD}/overflow.toml --out OUT", "tests/lqg.rs: riccati_overflow_is_reported"),
    ("A^τ overflows", f"simulate --config {BAD}/a_tau_overflow.toml --policy always", "—"),
    ("zero trials", "simulate --policy always --trials 0", "tests/monte_carlo.rs: zero_trials_is_an_error; cli.rs: simulate_bad_inputs"),
    ("negative count", "simulate --policy always --trials -5", "—"),
    ("empty θ list", f"reproduce --spec {BAD}/empty_thetas_spec.toml --out OUT", "reproduce.rs: bad_specs_are_refused_without_output"),
    ("grid below the minimum", "dp_solve --grid 7 --out OUT", "cli.rs: dp_solve_bad_inputs_leave_no_output"),
    ("even grid", "dp_solve --grid 64 --out OUT", "tests/oracles.rs: bad_inputs_are_refused"),
    ("grid too large for the memory limit", "dp_solve --grid 100001 --out OUT", "cli.rs: dp_solve_bad_inputs_leave_no_output"),
    ("memory limit below the tables", "dp_solve --max-memory 1000 --out OUT", "tests/oracles.rs: bad_inputs_are_refused"),
    ("unknown --tables value", "dp_solve --tables some --out OUT", "cli.rs: dp_solve_bad_table_options_leave_no_output"),
    ("--float32 with no float table written", "dp_solve --float32 --tables decisions --out OUT", "cli.rs: dp_solve_bad_table_options_leave_no_output"),
    ("value-table options with the stationary solver", "dp_solve --stationary --tables all --out OUT", "cli.rs: dp_solve_bad_table_options_leave_no_output"),
    ("state dimension above 4", f"dp_solve --config {BAD}/five_dim.toml --out OUT", "tests/oracles.rs: bad_inputs_are_refused"),
    ("output path is a file", f"dp_solve --out {BAD}/shape.toml", "—"),
    ("output path not writable", "dp_solve --out /proc/voi/results", "—"),
    ("unknown key in TOML", f"dp_solve --config {BAD}/unknown_key.toml --out OUT", "tests/validation.rs: unknown_keys_list_the_allowed_ones"),
    ("wrong type in TOML", f"dp_solve --config {BAD}/wrong_type.toml --out OUT", "tests/validation.rs: wrong_types_are_toml_errors"),
    ("TOML syntax error", f"dp_solve --config {BAD}/syntax.toml --out OUT", "tests/validation.rs: syntax_errors_give_line_and_column"),
    ("config file missing", "simulate --config no/such/file.toml --policy always", "cli.rs: simulate_bad_inputs"),
    ("unknown preset", "simulate --preset nope --policy always", "tests/validation.rs: unknown_preset; cli.rs: simulate_bad_inputs"),
    ("missing required argument", "simulate", "—"),
    ("policy needs θ", "simulate --policy voip", "cli.rs: simulate_bad_inputs"),
    ("delay pmf not summing to 1", "simulate --policy always --delay-pmf 2=0.7,3=0.2", "tests/channel.rs: bad_channels_are_refused"),
    ("malformed delay pmf", "simulate --policy always --delay-pmf 2:0.7", "—"),
    ("loss probability outside [0, 1]", "simulate --policy always --loss 1.5", "tests/channel.rs: bad_channels_are_refused"),
    ("period 0", "dp_solve --period 0 --out OUT", "cli.rs: dp_solve_reports_the_best_period_and_the_named_ones"),
    ("best-period search over no period", "dp_solve --max-period 0 --out OUT", "—"),
    ("malformed shard", "dp_solve --shard 3/2 --out OUT", "—"),
    ("merge of a folder that is not a complete dp_solve output", f"dp_solve --merge {BAD} --out OUT", "cli.rs: dp_solve_shards_merge_into_the_single_run_byte_for_byte"),
    ("unknown key in an experiment spec", f"reproduce --spec {BAD}/unknown_key_spec.toml --out OUT", "reproduce.rs: bad_specs_are_refused_without_output"),
    ("DP loss probability of 1", "dp_solve --loss 1 --out OUT", "tests/loss_dp.rs (the rule: voi::problem::check_loss)"),
    ("DP loss with the stationary solver", "dp_solve --loss 0.2 --stationary --out OUT", "—"),
    ("--shard on the paper-figure spec", "reproduce --shard 1/2 --out OUT", "channel_study.rs: channel_study_shards_merge_into_the_single_run_byte_for_byte"),
    ("reproduce --merge of a folder that is not a shard", f"reproduce --merge {BAD} --out OUT", "channel_study.rs: channel_study_shards_merge_into_the_single_run_byte_for_byte"),
    ("channel study with a delay beyond the horizon", f"reproduce --spec {BAD}/channel_bad_pmf.toml --out OUT", "—"),
]


def run(cmd: str, out: str) -> tuple[int, str]:
    args = shlex.split(cmd.replace("OUT", out))
    exe = ROOT / "target" / "release" / args[0]
    p = subprocess.run([str(exe), *args[1:]], cwd=ROOT, capture_output=True, text=True)
    return p.returncode, p.stderr.strip()


def main() -> None:
    spec = (ROOT / "experiments/specs/quick.toml").read_text()
    (ROOT / BAD / "unknown_key_spec.toml").write_text(spec.replace("seed = 7", "seed = 7\ncolour = \"red\""))
    lines = [
        "# Rejected inputs",
        "",
        "Every class of bad input the toolkit refuses, the command that shows it,",
        "the exit status (2: bad input or usage; 0: a warning only) and the exact",
        "message on stderr. `OUT` stands for any output folder; with a bad input",
        "none is created. Generated by `scripts/errors_table.py`; the test",
        "`experiments/tests/errors_doc.rs` reruns every row and fails when a",
        "message changes. Files named `…/bad_inputs/*.toml` are in",
        "`experiments/tests/bad_inputs/`.",
        "",
        "Internal failures (a DARE that does not converge or fails its residual",
        "check, an eigen-decomposition failure, an I/O error while writing) exit",
        "with status 1; SIGINT stops a run with status 130 and the message",
        "`error: interrupted: nothing written, any previous results are untouched`",
        "(tested in `experiments/tests/cli.rs`). A run given an `--out` folder that",
        "another live run is writing exits with status 2 and",
        "`error: --out OUT: another run is writing this folder (it holds the lock",
        ".OUT.lock); wait for it to finish or give another --out` (tested there too).",
        "",
        "`--out` writes only into a folder that is absent, empty, or a previous",
        "result of the toolkit: its `COMPLETE` marker lists every file the run",
        "wrote, and the folder holds nothing else. Anything else (a folder of",
        "yours, a result you added a file to, a result of a version before the",
        "list, whose marker is empty) is refused with status 2 and nothing is",
        "touched; the check runs again just before the new result is put in",
        "place. Symbolic links are resolved before the lock is taken; the",
        "current folder, or one holding it, is refused",
        "(`experiments/tests/out_folder.rs`).",
        "",
        "Inputs that size a run are sized before it starts, against what the",
        "process can allocate: the least of the machine's available memory, its",
        "address-space limit (`ulimit -v`) and its memory cgroup's limit. Their",
        "messages carry this machine's figures, so they are not in the table;",
        "for example `dp_solve --config experiments/tests/bad_inputs/huge_horizon.toml`",
        "exits with status 2 and `error: horizon = 100000000: the LQG recursion and",
        "the reduction (P_k, L_k, Γ_k, Σ_k and M_k of every step) need about 98.35",
        "GiB, but this process can allocate only 23.05 GiB (the machine's available",
        "memory); shorten the horizon (…)`, as do `simulate` and `certify`;",
        "`certify` on `huge_stages.toml` (10⁹ stages) is refused the same way by",
        "its fit's and bound's sizes, and `dp_solve` by its tables'. A best-period",
        "search never values a period beyond the number of stages K (every longer",
        "one is the schedule of p = K), so `--max-period 1000000000` is the search",
        "to K. Tested in `experiments/tests/runaway.rs`.",
        "",
        "| input class | command | exit | message | library-level test |",
        "|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for cls, cmd, tests in ROWS:
            code, err = run(cmd, str(pathlib.Path(tmp) / "out"))
            if "\n" in err and code != 0:
                raise SystemExit(f"{cmd}: more than one line on stderr:\n{err}")
            # A run that only warns may warn of several things: the row
            # documents its first warning (errors_doc.rs compares the first
            # line of such a run).
            err = err.splitlines()[0] if err else err
            msg = err.replace("|", "\\|")
            lines.append(f"| {cls} | `{cmd}` | {code} | `` {msg} `` | {tests} |")
    (ROOT / "docs/errors.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
