"""Monte Carlo campaigns: encoder noise and command delay in both loops, sampling, metrics, Dask (local only)."""

import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of import plants
from adaptive_of.cli import main
from adaptive_of.codegen.step import build_step
from adaptive_of.experiments import montecarlo
from adaptive_of.sim import twin as loop
from adaptive_of.sim.runs import c_program, run_c
from adaptive_of.sim.summary import settling_time

# a dashboard port taken by another cluster on this machine is only a warning (the HTTP server moves)
pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore:Port .* is already in use")]
NOISY = ["--noise-counts", "2.5", "--delay-samples", "3", "--seed", "12345678901234567890"]


@pytest.fixture(scope="module")
def rotor():
    return aof.derive("cmg_rotor")


@pytest.fixture(scope="module")
def client():
    """One local worker process on 127.0.0.1, shared by the campaigns of this module."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=40)  # fmt: skip
    c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def test_splitmix64_is_the_reference_generator():
    """The first outputs of splitmix64 from state 0, as published with the algorithm."""
    n = loop.Noise(1.0, 0)
    assert [n._next(), n._next()] == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4]


def test_noise_and_delay_c_loop_equals_the_python_loop_bit_for_bit(rotor):
    spec, step = rotor.spec, build_step(rotor.design)
    exe = c_program(rotor.design)
    c, stats = run_c(exe, 2.0, 1, *NOISY)
    model = plants.get(spec.plant_class).model(spec)
    py, pstats = loop.run(loop.DesignController(step), model, spec, 2.0, every=1, noise_counts=2.5,
                          delay_samples=3, seed=12345678901234567890)  # fmt: skip
    assert list(c) == list(py) and len(c["t"]) == 2001
    for name in c:
        assert np.array_equal(c[name], py[name]), name
    assert stats.peak_abs_u == pstats.peak_abs_u and stats.saturated == pstats.saturated
    # the noise: whole counts around the floor encoder, standard deviation 2.5 (2001 draws: within 10 %)
    noise = c["counts"] - np.floor(c["x1"])
    assert np.all(noise == np.round(noise)) and abs(np.std(noise) - 2.5) < 0.25 and abs(np.mean(noise)) < 0.2
    # the delay: the plant gets the DAC code of the command three samples before, zero at first
    codes = np.clip(np.floor(c["u_cmd"] + 0.5), -32767, 32767)
    assert np.all(c["u"][:3] == 0.0) and np.array_equal(c["u"][3:], codes[:-3])
    again, _ = run_c(exe, 2.0, 1, *NOISY[:-1], "7")
    assert not np.array_equal(again["counts"], c["counts"])  # another seed, other noise


def test_the_twin_draws_the_same_noise_in_radians():
    """The pendulum (4096 counts per 2 pi, DAC of 12 bits): noise and delay in C and Python agree too."""
    d = aof.derive("pendulum")
    c, _ = run_c(c_program(d.design), 1.0, 1, "--noise-counts", "0.8", "--delay-samples", "1", "--seed", "99")
    model = plants.get(d.spec.plant_class).model(d.spec)
    py, _ = loop.run(loop.DesignController(build_step(d.design)), model, d.spec, 1.0, every=1, noise_counts=0.8,
                     delay_samples=1, seed=99)  # fmt: skip
    assert all(np.array_equal(c[k], py[k]) for k in c)
    assert np.any(c["counts"] != np.floor(c["x1"] * 4096 / (2 * np.pi)))


def test_sampling_is_uniform_within_the_band_and_reproducible():
    names, values = ("a", "b", "c", "f"), (0.003, 0.8065, 0.0096, 1799.3)
    vary = (("b", 30.0), ("f", 10.0))
    p, seeds = montecarlo.sample(names, values, vary, 2000, 11)
    q, seeds2 = montecarlo.sample(names, values, vary, 2000, 11)
    assert np.array_equal(p, q) and np.array_equal(seeds, seeds2)
    assert np.all(p[:, 0] == 0.003) and np.all(p[:, 2] == 0.0096)
    rel_b, rel_f = p[:, 1] / 0.8065 - 1, p[:, 3] / 1799.3 - 1
    assert np.all(np.abs(rel_b) <= 0.3) and np.all(np.abs(rel_f) <= 0.1)
    # uniform: about a quarter of the draws in each quarter of the band, a mean near 0
    counts = np.histogram(rel_b, bins=4, range=(-0.3, 0.3))[0]
    assert np.all(np.abs(counts - 500) < 90) and abs(np.mean(rel_f)) < 0.01
    other, _ = montecarlo.sample(names, values, vary, 2000, 12)
    assert not np.array_equal(other, p)


def test_rank_correlation_against_a_closed_form():
    """Spearman's rho of untied ranks is 1 - 6 sum d^2 / (n (n^2 - 1))."""
    x = np.array([3.0, 1.0, 4.0, 1.5, 5.0, 9.0, 2.0, 6.0])
    y = np.array([2.0, 7.0, 1.0, 8.0, 2.5, 0.5, 9.0, 3.0])
    rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
    n = len(x)
    rho = 1 - 6 * np.sum((rx - ry) ** 2) / (n * (n**2 - 1))
    assert montecarlo.rank_correlation(x, y) == pytest.approx(rho, abs=1e-12)
    assert montecarlo.rank_correlation(x, np.ones(n)) == 0.0
    assert montecarlo.rank_correlation(np.array([1.0, 2.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0, 4.0])) == (
        pytest.approx(np.corrcoef([1, 2.5, 2.5, 4], [1, 2, 3, 4])[0, 1])
    )


@pytest.mark.parametrize(
    "args, words",
    [
        (["--vary", "zz=10%"], ["--vary zz", "allowed: a, b, c, f"]),
        (["--vary", "b=150%"], ["--vary 'b=150%'", "0 <= P < 100"]),
        (["--vary", "b=3%", "--vary", "b=5%"], ["twice: b"]),
        (["--controller", "pid"], ["--controller pid", "backward_difference"]),
        (["--runs", "0"], ["--runs must be"]),
        (["--t-end", "0"], ["--t-end"]),
        (["--noise-counts", "-1"], ["--noise-counts"]),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, args, words):
    out = tmp_path / "mc"
    argv = ["montecarlo", "cmg_rotor", "--out", str(out), *([] if "--runs" in args else ["--runs", "2"]), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not out.exists()


def test_the_nominal_run_is_the_c_simulation(rotor, client):
    """Without --vary every run is the spec's plant: the campaign's run equals `simulate --mode c`."""
    camp = montecarlo.run_campaign(montecarlo.CampaignSpec("cmg_rotor", 2, t_end=3.0), client=client,
                                   progress=False, derivation=rotor)  # fmt: skip
    ref = aof.simulate(rotor, "c", 3.0)
    s = ref.summary().as_dict()
    traj = camp.trajectory(0)
    assert list(traj.columns) == list(ref.columns)
    for name in ref.columns:
        a, b = traj[name], ref[name]
        assert np.all(np.abs(a - b) <= 1e-9 * np.maximum(np.abs(b), 1.0)), name
    e2 = ref["x2"] - ref["r2"]
    settle = settling_time(ref["t"], e2)
    for row in camp.runs:
        assert row.peak_abs_u == s["peak_abs_u"] and row.saturated_samples == s["saturated_samples"]
        assert row.settling_time_s == settle == s["settling_time_s"]["e2"]
        assert row.max_abs_e_after_settling == np.max(np.abs(e2[ref["t"] >= settle]))
        assert row.final_error == np.max(np.abs(e2[ref["t"] >= 2.0]))
        for k, v in s["final_estimates"].items():
            assert row.estimates[k].estimate == v["estimate"]
            assert row.estimates[k].true == pytest.approx(v["true"], rel=1e-14)
        assert row.passed == all(c["holds"] for c in s["claims"]) and not row.diverged


def test_a_campaign_is_reproducible_and_writes_its_files(rotor, client, tmp_path):
    cs = montecarlo.CampaignSpec("cmg_rotor", 5, (("b", 30.0), ("c", 50.0), ("f", 30.0)), noise_counts=1.0,
                                 delay_samples=2, seed=3, t_end=2.0)  # fmt: skip
    one = montecarlo.run_campaign(cs, client=client, progress=False, derivation=rotor)
    two = montecarlo.run_campaign(cs, client=client, progress=False, derivation=rotor)
    assert one.files["runs.csv"] == two.files["runs.csv"]
    lines = one.files["runs.csv"].splitlines()
    assert len(lines) == 6 and lines[0].startswith("run,noise_seed,p_a,p_b,p_c,p_f,peak_abs_u")
    s = json.loads(one.files["summary.json"])
    assert s["runs"] == 5 and s["pass_fraction"] == np.mean([r.passed for r in one.runs]) and s["seed"] == 3
    assert set(s["percentiles"]["peak_abs_u"]) >= {"p5", "p50", "p95"} and set(s["rank_correlation_with_final_error"])
    assert all(one.files[f][:8] == b"\x89PNG\r\n\x1a\n" for f in ("histograms.png", "pass_fail.png"))
    claims = [c["column"] for c in s["claims"]]
    assert len(claims) == 3 and all(r.passed == all(r.claims) and len(r.claims) == 3 for r in one.runs)
    assert [r.as_dict() for r in one.runs] == one.rows() and list(one.rows()[0]) == lines[0].split(",")
    assert montecarlo.runs_csv(one.rows()) == one.files["runs.csv"]  # the typed runs write the streamed file
    assert one.as_dict() == s  # the typed summary is summary.json
    # run 2 again by hand: the C loop with its sampled plant, its noise seed and the delay
    row = one.runs[2]
    p = ",".join(repr(row.parameters[n]) for n in "abcf")
    _, stats = run_c(c_program(rotor.design), 2.0, 1, "--p", p, "--noise-counts", "1.0", "--seed",
                     str(row.noise_seed), "--delay-samples", "2")  # fmt: skip
    assert row.peak_abs_u == stats.peak_abs_u
    # the estimates are measured against the sampled plant: theta* = (c/b, f/b, 1/b)
    assert row.estimates["est_3"].true == pytest.approx(1 / row.parameters["b"], rel=1e-12)
    assert row.estimates["est_2"].true == pytest.approx(row.parameters["f"] / row.parameters["b"], rel=1e-12)
    other = montecarlo.run_campaign(cs.__class__(**{**cs.__dict__, "seed": 4}), client=client, progress=False,
                                    derivation=rotor)  # fmt: skip
    assert other.files["runs.csv"] != one.files["runs.csv"]


def test_the_campaign_figures_carry_units_titles_and_pass_thresholds(rotor, client):
    # each histogram in its metric's unit with what a run is judged by drawn (on main before this test:
    # raw column names as titles, no unit on any x axis, no threshold)
    from ..figure_checks import problems, threshold_kinds

    cs = montecarlo.CampaignSpec("cmg_rotor", 6, (("b", 30.0), ("f", 30.0)), seed=5, t_end=2.0)
    camp = montecarlo.run_campaign(cs, client=client, progress=False, derivation=rotor)
    info = montecarlo.metric_axes(rotor.spec, [c.claim for c in camp.summary.claims], ["c/b", "f/b", "1/b"])
    stream = montecarlo.RunStream.of(camp.runs, [c.claim for c in camp.summary.claims])
    hist, scatter = montecarlo.campaign_figures(stream, camp.summary, "cmg_rotor", info)
    assert problems(hist) == [] and problems(scatter) == []
    labels = {ax.get_xlabel() for ax in hist.axes if ax.get_visible()}
    assert {"peak |u| [counts]", "final error: max |x2 - r2| over the last second [counts/s]",
            "relative error of the estimate of f/b [1]"} <= labels, labels  # fmt: skip
    assert not any("_" in ax.get_title() for ax in hist.axes if ax.get_visible())  # no raw column names
    for ax in hist.axes:
        if ax.get_visible() and ax.get_xlabel().startswith(("peak", "final", "relative")):
            assert {str(ln.get_gid()) for ln in ax.get_lines()} & {"threshold:pass", "threshold:saturation"}, ax
    assert {"saturation", "pass"} <= threshold_kinds(hist)


def test_a_baseline_campaign_runs_the_python_loop_with_the_sampled_plant(rotor, client):
    from adaptive_of.plants.rotor_friction.baselines import CE, InLoop

    cs = montecarlo.CampaignSpec("cmg_rotor", 2, (("b", 20.0),), controller="backward_difference", seed=2,
                                 t_end=2.0, noise_counts=0.5)  # fmt: skip
    camp = montecarlo.run_campaign(cs, client=client, progress=False, derivation=rotor)
    assert "slower" in camp.summary.timing.note and "backward difference" in camp.summary.loop
    spec = rotor.spec
    model = plants.get(spec.plant_class).model(spec)
    for row in camp.runs:
        p = [row.parameters[n] for n in "abcf"]
        cols, _ = loop.run(InLoop(CE(spec, "backward"), spec), model, spec, 2.0, every=1, p=p, noise_counts=0.5,
                           seed=row.noise_seed)  # fmt: skip
        assert row.peak_abs_u == np.max(np.abs(cols["u_unsat"]))
        assert row.estimates["est_1"].estimate == cols["est_1"][-1] and row.samples == 2001
    assert camp.runs[0].parameters["b"] != camp.runs[1].parameters["b"]


def _wait_for(path: Path, seconds: float) -> None:
    end = time.monotonic() + seconds
    while not path.is_file() or not path.read_text().strip():
        if time.monotonic() > end:
            raise TimeoutError(path)
        time.sleep(0.2)


def test_the_cli_runs_a_campaign_on_an_existing_scheduler(rotor, client, tmp_path, capsys):
    """A scheduler and one worker as local processes on 127.0.0.1, reached through --scheduler."""
    dask = str(Path(sys.executable).parent / "dask")
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                       "--scheduler-file", str(sched_file)], stderr=subprocess.DEVNULL))  # fmt: skip
        _wait_for(sched_file, 60)
        procs.append(subprocess.Popen([dask, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                                       "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard"],
                                      stderr=subprocess.DEVNULL))  # fmt: skip
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        out = tmp_path / "mc"
        argv = ["montecarlo", "cmg_rotor", "--runs", "4", "--t-end", "2", "--vary", "b=30%", "--vary", "f=30%",
                "--seed", "5", "--scheduler", address, "--out", str(out), "--json"]  # fmt: skip
        assert main(argv) == 0
        s = json.loads(capsys.readouterr().out)
        assert s["runs"] == 4 and s["workers"] == 1 and s["options"]["scheduler"] == address
        text = (out / "runs.csv").read_text()
        assert len(text.splitlines()) == 5
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    # the same campaign on the module's local cluster: the same rows
    cs = montecarlo.CampaignSpec("cmg_rotor", 4, (("b", 30.0), ("f", 30.0)), seed=5, t_end=2.0)
    assert montecarlo.run_campaign(cs, client=client, progress=False, derivation=rotor).files["runs.csv"] == text


@pytest.mark.parametrize(
    ("design", "vary", "truths"),
    [
        # m x'' = -k x - c x' + u: b = 1/m, so the estimates are c/b = c, kappa/b = -k and 1/b = m
        ("mass_spring_damper", (("m", 30.0), ("c", 20.0), ("k", 20.0)),
         {"est_1": lambda p: p["c"], "est_2": lambda p: -p["k"], "est_3": lambda p: p["m"]}),
        # the pendulum written as equations, g p sin(x1) - d x2: theta_1 = p of the regressor g sin(x1), theta_2 = -d
        ("pendulum_eq", (("p", 30.0), ("d", 30.0)), {"est_1": lambda p: p["p"], "est_2": lambda p: -p["d"]}),
    ],
)  # fmt: skip
def test_an_equations_campaign_reports_the_sampled_truth_of_every_estimate(design, vary, truths):
    cs = aof.CampaignSpec(design, runs=4, vary=vary, t_end=1.0, workers=1, seed=5)
    result = aof.run_campaign(cs, progress=False)
    for row in result.runs:
        p = {name: row.parameters[name] for name, _ in vary}
        for est, truth in truths.items():
            assert row.estimates[est].true == pytest.approx(truth(p), rel=1e-12), (est, p)
    assert len({row.parameters[vary[0][0]] for row in result.runs}) == 4  # the parameters were sampled


def _python_metrics(ctx, p, seed):
    """The metrics of a run from its full trajectory (`loop --binary`, one process for the run) in Python."""
    traj, _ = montecarlo._one(ctx, p, seed)
    summary = traj.summary()
    out = montecarlo.metrics(traj, summary)
    return out, [c.claim for c in summary.claims], int(traj.stats.samples)


@pytest.mark.parametrize("options", [{"noise_counts": 1.5, "delay_samples": 3}, {}])
def test_the_c_batch_metrics_are_the_python_metrics_of_the_full_trajectory(rotor, options):
    """harness/batch.c measures each run in C; the same numbers from the run's trajectory in Python."""
    cs = montecarlo.CampaignSpec("cmg_rotor", 4, (("b", 40.0), ("c", 60.0), ("f", 40.0)), seed=11, t_end=3.0,
                                 **options)  # fmt: skip
    ctx = montecarlo._context(cs, rotor)
    assert ctx.fast  # the rotor's claims come from the batch's numbers: no rows are read
    p, seeds = montecarlo.sample(ctx.p_names, ctx.p_values, cs.vary, cs.runs, cs.seed)
    items = [(i, [float(v) for v in p[i]], int(seeds[i])) for i in range(cs.runs)]
    rows = montecarlo._chunk(ctx, items)
    for (_, pi, seed), row in zip(items, rows, strict=True):
        want, claims, samples = _python_metrics(ctx, pi, seed)
        assert row["_claims"] == claims and row["samples"] == samples == 3001
        for k, v in want.items():
            assert row[k] == v, (k, row[k], v)
    # the rows of the batch are the loop's: the trajectory path of the batch gives the same numbers
    slow = montecarlo._chunk(dataclasses.replace(ctx, fast=False), items)
    assert [{k: v for k, v in r.items() if k not in ("_loop_s", "_cpu_s")} for r in slow] == [
        {k: v for k, v in r.items() if k not in ("_loop_s", "_cpu_s")} for r in rows
    ]
    picked = montecarlo.run_batch(ctx, items, want={2})  # the rows of run 2 only
    assert [rows is not None for _, rows in picked] == [False, False, True, False]
    same = zip(picked, montecarlo.run_batch(ctx, items), strict=True)
    assert all(np.array_equal(a[0], b[0], equal_nan=True) for a, b in same)  # NaN: a run that never settles
    raw = montecarlo.run_batch(ctx, items[:1], want=True)[0][1]
    ref, _ = montecarlo._run_c_binary(
        ctx.exe,
        3.0,
        1,
        ["--p", ",".join(repr(v) for v in items[0][1])]
        + (["--noise-counts", "1.5", "--seed", str(items[0][2]), "--delay-samples", "3"] if options else []),
    )
    assert raw.keys() == ref.keys() and all(np.array_equal(raw[k], ref[k]) for k in ref)


def test_tasks_are_half_a_second_of_batch_work_and_no_fewer_than_workers():
    size = montecarlo.task_size(10_000, 2, 20_000.0, batch=True)
    tasks = -(-10_000 // size)
    assert size * 20_000 / montecarlo.BATCH_STEPS_PER_S >= 0.9 * montecarlo.TASK_S and tasks % 2 == 0
    assert montecarlo.task_size(1200, 2, 10_001.0, batch=True) == 200  # 250 would be 5 tasks: 6 of 200
    assert montecarlo.task_size(80, 2, 20_000.0, batch=True) == 40  # two workers, two tasks
    assert montecarlo.task_size(80, 2, 20_000.0, batch=False) == 10  # the Python loop: 4 tasks a worker


def test_a_class_without_campaign_claims_reads_the_batch_rows_and_gets_the_python_metrics():
    """mass_spring_damper (class equations): every run's rows come back from the batch, the metrics and
    claims computed from them equal those of the run's own `loop --binary` trajectory."""
    d = aof.derive("mass_spring_damper")
    cs = montecarlo.CampaignSpec("mass_spring_damper", 2, (("m", 30.0), ("k", 20.0)), seed=4, t_end=2.0,
                                 noise_counts=0.8, delay_samples=1)  # fmt: skip
    ctx = montecarlo._context(cs, d)
    assert not ctx.fast
    p, seeds = montecarlo.sample(ctx.p_names, ctx.p_values, cs.vary, cs.runs, cs.seed)
    items = [(i, [float(v) for v in p[i]], int(seeds[i])) for i in range(cs.runs)]
    for (_, pi, seed), row in zip(items, montecarlo._chunk(ctx, items), strict=True):
        want, claims, samples = _python_metrics(ctx, pi, seed)
        assert row["_claims"] == claims and row["samples"] == samples
        assert {k: row[k] for k in want} == want


def test_the_batch_runs_a_plant_with_other_numbers_of_commands_and_velocities_than_positions():
    """attitude_ratefree (4 quaternion counters, 3 rates, 3 torques): the batch's rows are the loop's
    `--binary` rows bit for bit, with noise and delay, and the metrics from them the run's own."""
    d = aof.derive("attitude_ratefree")
    cs = montecarlo.CampaignSpec("attitude_ratefree", 2, (("J_11", 20.0), ("J_23", 30.0)), seed=3, t_end=20.0,
                                 noise_counts=0.7, delay_samples=2)  # fmt: skip
    ctx = montecarlo._context(cs, d)
    p, seeds = montecarlo.sample(ctx.p_names, ctx.p_values, cs.vary, cs.runs, cs.seed)
    items = [(i, [float(v) for v in p[i]], int(seeds[i])) for i in range(cs.runs)]
    for (_, pi, seed), row in zip(items, montecarlo._chunk(ctx, items), strict=True):
        want, claims, samples = _python_metrics(ctx, pi, seed)
        assert row["_claims"] == claims and row["samples"] == samples == 201
        assert {k: row[k] for k in want} == want
    raw = montecarlo.run_batch(ctx, items[:1], want=True)[0][1]
    args = ["--p", ",".join(repr(v) for v in items[0][1]), "--noise-counts", "0.7", "--seed", str(items[0][2]),
            "--delay-samples", "2"]  # fmt: skip
    ref, _ = montecarlo._run_c_binary(ctx.exe, 20.0, 1, args)
    assert {"counts_4", "x2_3", "u_3", "u_unsat_3"} <= set(ref) and "x2_4" not in ref and "u_4" not in ref
    assert list(raw) == list(ref) and all(np.array_equal(raw[k], ref[k]) for k in ref)


def test_a_plain_script_without_the_main_guard_runs_its_campaign_once(tmp_path):
    # multiprocessing's spawn runs the parent's script again in every worker unless it is guarded by
    # if __name__ == "__main__": (on main before this test: "Nanny failed to start", the script's lines run 3 times)
    script = tmp_path / "campaign.py"
    script.write_text(
        'print("top of the script", flush=True)\n'
        "import adaptive_of as aof\n"
        'c = aof.run_campaign(aof.CampaignSpec("pendulum", runs=2, t_end=0.5, workers=2), progress=False)\n'
        'print("runs", c.summary.runs, flush=True)\n'
    )
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.count("top of the script") == 1, res.stdout
    assert "runs 2" in res.stdout


def test_a_campaign_started_while_a_worker_reruns_the_script_says_what_to_add(monkeypatch):
    # a worker restarted later (a killed one) still runs an unguarded script again: one line says what to add
    monkeypatch.setattr(sys.modules["__main__"], "__name__", "__mp_main__")
    with pytest.raises(aof.AdaptiveOfError, match='put the call under if __name__ == "__main__":'):
        aof.run_campaign(montecarlo.CampaignSpec("pendulum", 1), progress=False)
