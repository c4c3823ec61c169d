"""peclet.ensemble.sweep: where runs go, seeds, threads, failures, the cache.

Every row is checked against a value the sweep did not compute: the height of a freely
falling grain against the closed form of the integrator (ensemble_runs.free_fall_exact),
the seed against SHA-256 of the parameters computed here from the documented recipe,
the number of executions against a log the runs append to, the thread count against
the environment contract (docs/ensemble.md).
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pd = pytest.importorskip("pandas")
pytest.importorskip("distributed")

import ensemble_runs as er  # noqa: E402  (tests/ensemble is on sys.path: conftest)

from peclet import ensemble  # noqa: E402

HERE = Path(__file__).resolve().parent
BASE = {"g": 9.81, "dt": 1e-3, "steps": 200}


def _heights(n):
    return [{**BASE, "height": 10.0 + i} for i in range(n)]


def _expected_seed(params: dict) -> int:
    """The documented recipe, written out independently: SHA-256 of the canonical JSON of
    the parameters (sorted keys, no spaces) after a domain tag and a NUL; the first 32 bits."""
    text = json.dumps(params, sort_keys=True, separators=(",", ":"))
    return int(hashlib.sha256(b"peclet.ensemble.seed\0" + text.encode() + b"\0").hexdigest()[:8], 16)


def _executions(log: Path) -> int:
    return len(log.read_text().splitlines()) if log.exists() else 0


# -- on a LocalCluster of 2 workers ---------------------------------------------------------------

@pytest.mark.slow
def test_default_local_cluster_of_two_workers_runs_every_row(tmp_path):
    params = [{**p, "pause": 0.3} for p in _heights(8)]
    df = ensemble.sweep(er.free_fall, params, n_workers=2, progress=False)
    assert list(df.status) == ["ok"] * 8
    assert df.error.isna().all() and not df.cached.any()
    for row, p in zip(df.to_dict("records"), params):
        assert row["height"] == p["height"]                        # rows in the order given
        assert row["y"] == pytest.approx(er.free_fall_exact(p), rel=2e-6)   # float32 positions
        assert row["seed"] == _expected_seed(p) == row["seed_seen"]
        assert row["seconds"] >= 0.3
    assert df.pid.nunique() == 2                  # two worker processes shared the runs
    assert os.getpid() not in set(df.pid)
    # one thread per run by default: the environment, and what a new Simulation takes from it
    assert set(df.omp_num_threads) == {"1"} and set(df.sim_threads) == {1}


def test_sweep_on_a_given_client_with_a_grid(dask_client):
    grid = {"height": [5.0, 20.0], "steps": [50, 300], "g": [9.81], "dt": [1e-3]}
    df = ensemble.sweep(er.free_fall, grid, client=dask_client, progress=False)
    assert len(df) == 4
    assert list(zip(df.height, df.steps)) == [(5.0, 50), (5.0, 300), (20.0, 50), (20.0, 300)]
    for row in df.to_dict("records"):
        assert row["y"] == pytest.approx(er.free_fall_exact(row), rel=2e-6)


def test_a_failing_run_gives_an_error_row_and_the_others_succeed(dask_client):
    params = [{"mode": "ok", "speed": 1.0}, {"mode": "step", "speed": 1.0e3},
              {"mode": "unpicklable", "speed": 0.0}, {"mode": "ok", "speed": -2.0}]
    df = ensemble.sweep(er.sometimes_fails, params, client=dask_client, progress=False)
    assert list(df.status) == ["ok", "error", "error", "ok"]
    assert df.error[1].startswith("StepError: ") and "outside the domain" in df.error[1]
    assert df.error[2] == "Unpicklable: cannot be pickled"
    # the successful rows are the integrator's x = v * t (no gravity, nothing to hit)
    assert df.x[0] == pytest.approx(10 * 0.01 * 1.0, rel=1e-6)
    assert df.x[3] == pytest.approx(10 * 0.01 * -2.0, rel=1e-6)
    assert pd.isna(df.x[1]) and pd.isna(df.x[2])


def test_threads_per_run_reaches_the_runs_environment(dask_client):
    import peclet

    df = ensemble.sweep(er.free_fall, _heights(2), client=dask_client, threads_per_run=2, progress=False)
    assert set(df.omp_num_threads) == {"2"}
    assert set(df.sim_threads) == {min(2, peclet.max_threads())}   # peclet caps it at the cores


# -- a plain executor -----------------------------------------------------------------------------

class CountingExecutor:
    """Not a concurrent.futures.Executor subclass: anything with submit() returning a future."""

    def __init__(self):
        self.submitted = 0

    def submit(self, fn, *args):
        self.submitted += 1
        f = cf.Future()
        try:
            f.set_result(fn(*args))
        except BaseException as e:  # noqa: BLE001 - a future carries whatever the call raised
            f.set_exception(e)
        return f


def test_a_process_pool_executor_runs_the_sweep():
    with cf.ProcessPoolExecutor(2) as pool:
        df = ensemble.sweep(er.free_fall, _heights(4), executor=pool, progress=False)
    assert list(df.status) == ["ok"] * 4
    for row in df.to_dict("records"):
        assert row["y"] == pytest.approx(er.free_fall_exact(row), rel=2e-6)
    assert os.getpid() not in set(df.pid)


def test_a_custom_executor_gets_every_run_once():
    ex = CountingExecutor()
    params = _heights(3) + _heights(1)             # the first set twice: run once, both rows filled
    df = ensemble.sweep(er.free_fall, params, executor=ex, progress=False)
    assert ex.submitted == 3
    assert df.y[3] == df.y[0] == pytest.approx(er.free_fall_exact(params[0]), rel=2e-6)
    assert set(df.pid) == {os.getpid()}            # it ran here, in this process


# -- the cache --------------------------------------------------------------------------------------

def test_resume_from_the_cache_runs_nothing_twice(tmp_path, dask_client):
    log = tmp_path / "runs.log"
    params = [{**p, "log": str(log)} for p in _heights(6)]
    first = ensemble.sweep(er.free_fall, params, client=dask_client, cache=tmp_path / "cache", progress=False)
    assert _executions(log) == 6 and not first.cached.any()
    assert len(list((tmp_path / "cache").glob("*.json"))) == 6     # one small file per run
    second = ensemble.sweep(er.free_fall, params, client=dask_client, cache=tmp_path / "cache", progress=False)
    assert _executions(log) == 6                   # 0 runs executed the second time
    assert second.cached.all()
    cols = ["height", "seed", "y", "status", "seconds"]
    pd.testing.assert_frame_equal(first[cols], second[cols])
    # a new code version runs everything again
    ensemble.sweep(er.free_fall, params, client=dask_client, cache=tmp_path / "cache", progress=False, version="2")
    assert _executions(log) == 12


def test_an_interrupted_sweep_resumes_where_it_stopped(tmp_path):
    log, flag, cache = tmp_path / "runs.log", tmp_path / "interrupt", tmp_path / "c"
    flag.touch()
    params = [{**p, "log": str(log), "stop": 13.0, "flag": str(flag), "pause": 0.1} for p in _heights(6)]
    with cf.ThreadPoolExecutor(1) as pool, pytest.raises(KeyboardInterrupt):   # runs in order, one at a time
        ensemble.sweep(er.interrupted_at, params, executor=pool, cache=cache, progress=False)
    # heights 10, 11, 12 finished before the interrupt and were cached as they came (the
    # last of them only if it was taken before the interrupt); the pool may have started
    # a run after it, whose result nobody took, so it is not cached
    done = len(list(cache.glob("*.json")))
    assert 2 <= done <= 3
    before = _executions(log)
    flag.unlink()
    df = ensemble.sweep(er.interrupted_at, params, executor=CountingExecutor(), cache=cache, progress=False)
    assert _executions(log) - before == 6 - done   # only the runs not cached ran now
    assert list(df.cached) == [True] * done + [False] * (6 - done)
    for row in df.to_dict("records"):
        assert row["y"] == pytest.approx(er.free_fall_exact(row), rel=2e-6)


def test_error_rows_are_cached_unless_retried_and_a_torn_file_is_run_again(tmp_path):
    ex = CountingExecutor()
    params = [{"mode": "step", "speed": 1.0e3}, {"mode": "ok", "speed": 1.0}]
    ensemble.sweep(er.sometimes_fails, params, executor=ex, cache=tmp_path, progress=False)
    ensemble.sweep(er.sometimes_fails, params, executor=ex, cache=tmp_path, progress=False)
    assert ex.submitted == 2
    ensemble.sweep(er.sometimes_fails, params, executor=ex, cache=tmp_path, progress=False, retry_errors=True)
    assert ex.submitted == 3
    for f in tmp_path.glob("*.json"):              # as if a writer had died half-way (no rename does that)
        f.write_text(f.read_text()[:20])
    df = ensemble.sweep(er.sometimes_fails, params, executor=ex, cache=tmp_path, progress=False)
    assert ex.submitted == 5 and list(df.status) == ["error", "ok"]


# -- seeds, parameters, contract ----------------------------------------------------------------

def test_seed_is_stable_across_processes_and_hash_salts():
    p = {"mu": 0.45, "mu_r": 0.08, "name": "glass", "n": 3}
    code = "from peclet import ensemble; print(ensemble.derive_seed(%r))" % (p,)
    seen = {subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONHASHSEED": s},
                           capture_output=True, text=True, check=True).stdout.strip() for s in ("1", "2", "3")}
    assert seen == {str(_expected_seed(p))}
    assert ensemble.derive_seed({**p, "seed": 99}) == _expected_seed(p)   # the seed is not its own input
    assert ensemble.derive_seed({"b": 1, "a": 2}) == ensemble.derive_seed({"a": 2, "b": 1})


def test_a_given_seed_is_kept_and_a_dataframe_is_a_table_of_runs():
    table = pd.DataFrame([{**BASE, "height": 3.0, "seed": 7}, {**BASE, "height": 4.0, "seed": 7}])
    df = ensemble.sweep(er.free_fall, table, executor=CountingExecutor(), progress=False)
    assert list(df.seed) == [7, 7] and list(df.seed_seen) == [7, 7]


@pytest.mark.parametrize("params, message", [
    ({"height": 3.0}, "list of values"),
    ([{"status": 1}], "column names"),
    ([{"x": object()}], "JSON data"),
    ("mu=0.3", "DataFrame"),
])
def test_bad_parameters_are_refused_with_a_reason(params, message):
    with pytest.raises((TypeError, ValueError), match=message):
        ensemble.sweep(er.free_fall, params, executor=CountingExecutor(), progress=False)


def test_a_result_that_is_not_a_dict_of_data_is_an_error_row():
    df = ensemble.sweep(lambda p: [1, 2], [{"a": 1}], executor=CountingExecutor(), progress=False)
    assert df.status[0] == "error" and "dict of results" in df.error[0]
    df = ensemble.sweep(lambda p: {"a": 2}, [{"a": 1}], executor=CountingExecutor(), progress=False)
    assert df.status[0] == "error" and "clash" in df.error[0]


def test_peclet_imports_without_the_ensemble_extra():
    # a fresh interpreter in which pandas, dask, distributed and sklearn cannot be imported
    code = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('pandas', 'dask', 'distributed', 'sklearn'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import peclet, peclet.dem, peclet.builders, peclet.validation, peclet.ensemble, peclet.calibrate
from peclet.validation import bulk
try:
    peclet.ensemble.sweep(lambda p: {}, [{'a': 1}])
except ImportError as e:
    print('refused:', e)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "refused:" in out and "peclet[ensemble]" in out


def test_the_progress_bar_counts_runs_including_cached_ones(tmp_path, capsys):
    pytest.importorskip("tqdm")
    ensemble.sweep(er.free_fall, _heights(2), executor=CountingExecutor(), cache=tmp_path)
    ensemble.sweep(er.free_fall, _heights(3), executor=CountingExecutor(), cache=tmp_path)
    err = capsys.readouterr().err
    assert "sweep" in err and "2/2" in err and "3/3" in err
