"""``peclet.ensemble``: one function of parameters, run over a table of them, on Dask.

Most DEM studies are many runs: a sweep over fill level or impeller speed, a design of
experiments, a calibration. :func:`sweep` runs ``fn(params) -> dict`` once per parameter
set and gathers the rows into a pandas DataFrame: the parameters, the results, the seed,
the run time and a status. The decisions, and why:

Where runs go. A Dask cluster by default (``dask.distributed``): a ``LocalCluster`` of
*processes* started for the sweep and closed after it, or any ``Client`` the caller
passes (``Client(address)``, dask-jobqueue's ``SLURMCluster`` / ``PBSCluster``; see
docs/ensemble.md). Processes, not threads: the solver releases the GIL inside a step,
but a run's Python loops (sampling, moving walls, refilling a silo) do not, so threads of
one process would queue behind each other. A plain ``concurrent.futures.Executor``
(process or thread pool, or anything with that ``submit``) works too.

Threads per run. The local cluster has ``cores // threads_per_run`` single-threaded
workers, cores counted by ``os.sched_getaffinity`` (what this process may use, not what
the machine has). Every run gets its thread count through the environment: the worker
sets ``OMP_NUM_THREADS`` to ``threads_per_run`` before calling ``fn`` (and puts it back
after), and a ``peclet.dem.Simulation`` created during the run takes that as its default
thread count. That is the contract for ``fn``: build the simulations inside ``fn``, or
read :func:`run_threads` and call ``set_num_threads`` yourself. Results do not depend on
the thread count (peclet is bit-identical at every count), only the speed does.

Seeds. Each run gets ``params[seed_key]``, an integer derived from a SHA-256 of its
parameters (canonical JSON, so the same parameters give the same seed in any process, on
any machine, in any order; Python's ``hash()`` is salted per process and would not). A
parameter set that already holds ``seed_key`` keeps its own seed. Replicates at the same
parameters need a column of their own (``replicate=0, 1, 2``), which changes the seed.

Failures. A run that raises does not stop the sweep: the worker catches the exception
and returns a row with ``status="error"`` and ``"Type: message"`` (the traceback goes to
the cache file and to the ``peclet.ensemble`` logger). Only plain data crosses back from
a worker, so an exception that would not pickle cannot take the sweep down; a worker
that dies, or a result that is not a mapping of JSON data, also becomes an error row.

The cache. ``cache=path`` keeps one small JSON file per run, named by a hash of the
function's code version and the run's parameters, written atomically (a temporary file
renamed into place) by the caller's process as each result arrives. A sweep that is
interrupted resumes where it stopped, and a run whose function and parameters have not
changed is never repeated. The code version is the function's source (its bytecode where
there is no source), ``peclet.__version__`` and an optional ``version=`` string; it does
*not* follow the code ``fn`` calls, so change ``version`` when a helper changes. Errors
raised by ``fn`` are cached too (the same code and seed raise again) unless
``retry_errors=True``; a lost worker is not cached.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import inspect
import itertools
import json
import logging
import marshal
import math
import os
import tempfile
import threading
import time
import traceback
import uuid
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from peclet._validate import whole_number

__all__ = ["sweep", "grid", "derive_seed", "run_key", "code_version", "run_threads", "local_client",
           "available_cores", "RESERVED_COLUMNS"]

log = logging.getLogger("peclet.ensemble")

#: columns a sweep adds to each row (beside the seed column)
RESERVED_COLUMNS = ("status", "error", "seconds", "cached")
_THREADS_ENV = "OMP_NUM_THREADS"
_CACHE_FORMAT = 1


def _require(module: str, feature: str = "peclet.ensemble"):
    """Import an optional dependency of ``feature``, or say which extra brings it."""
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"{feature} needs {module.split('.')[0]} ({e}); install the extra: "
                          "pip install 'peclet[ensemble]'") from e


# -- parameters, canonical form, hashes ------------------------------------------------------

def _plain(value: Any, where: str) -> Any:
    """``value`` as plain JSON data (numpy scalars and arrays become numbers and lists)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    tolist = getattr(value, "tolist", None)          # numpy scalars and arrays
    if callable(tolist) and type(value).__module__ == "numpy":
        return _plain(tolist(), where)
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: keys must be strings, got {k!r}")
            out[k] = _plain(v, f"{where}[{k!r}]")
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise TypeError(f"{where} must be JSON data (numbers, strings, booleans, None, lists, dicts), "
                    f"got {type(value).__name__}")


def _canonical(value: Any) -> str:
    """The JSON text hashes are taken of: sorted keys, floats by their shortest repr (exact),
    NaN and infinities spelled as JSON extensions, no whitespace."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _sha256(*parts: str) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


def derive_seed(params: Mapping[str, Any], seed_key: str | None = "seed") -> int:
    """The run's seed: 32 bits of a SHA-256 of its parameters (``seed_key`` left out), the
    same in every process and on every machine."""
    p = {k: v for k, v in _plain(dict(params), "params").items() if k != seed_key}
    return int(_sha256("peclet.ensemble.seed", _canonical(p))[:8], 16)


def code_version(fn: Callable, version: str | None = None) -> str:
    """A hash of what ``fn`` computes: its source (or bytecode), ``peclet.__version__`` and
    ``version``. A ``functools.partial`` adds its bound arguments; a callable object, its
    class's source."""
    import functools

    import peclet

    parts = [f"peclet {peclet.__version__}", f"version {version!r}"]
    target = fn
    while isinstance(target, functools.partial):
        parts.append(_canonical(_plain([list(target.args), dict(target.keywords)], "partial arguments")))
        target = target.func
    target = inspect.unwrap(target)
    if not (inspect.isfunction(target) or inspect.ismethod(target) or inspect.isclass(target)):
        target = type(target)                     # a callable object: its class's __call__
    # the source alone, not the module's name: the same function run as a script
    # (__main__) and imported from it must share its cache
    try:
        parts.append(inspect.getsource(target))
    except (OSError, TypeError):
        code = getattr(target, "__code__", None)
        if code is None:
            raise TypeError(f"cannot read the code of {fn!r} to key the cache: pass version=") from None
        parts.append(marshal.dumps(code).hex())
    return _sha256(*parts)


def run_key(code: str, params: Mapping[str, Any]) -> str:
    """The cache key of one run: its function's code version and its parameters (seed included)."""
    return _sha256("peclet.ensemble.run", code, _canonical(_plain(dict(params), "params")))


def grid(**axes: Iterable) -> list[dict]:
    """Every combination of the given values, the first axis varying slowest:
    ``grid(mu=[0.3, 0.5], fill=[10, 20])`` is four parameter sets."""
    names = list(axes)
    values = [list(v) for v in axes.values()]
    return [dict(zip(names, combo)) for combo in itertools.product(*values)]


def _as_records(params) -> list[dict]:
    """A DataFrame, a list of dicts, or a dict of lists (a grid) as a list of dicts."""
    if hasattr(params, "to_dict") and hasattr(params, "columns"):          # a DataFrame
        records = params.to_dict(orient="records")
    elif isinstance(params, Mapping):
        for k, v in params.items():
            if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
                raise TypeError(f"params as a dict is a grid: each value must be a list of values, "
                                f"got {k}={v!r}")
        records = grid(**params)
    elif isinstance(params, Iterable) and not isinstance(params, (str, bytes)):
        records = list(params)
    else:
        raise TypeError(f"params must be a DataFrame, a list of dicts or a dict of lists, got {type(params).__name__}")
    for i, r in enumerate(records):
        if not isinstance(r, Mapping):
            raise TypeError(f"parameter set {i} must be a dict, got {type(r).__name__}")
        for k in r:
            if not isinstance(k, str):
                raise TypeError(f"parameter set {i}: names must be strings, got {k!r}")
    return [_plain(dict(r), f"parameter set {i}") for i, r in enumerate(records)]


# -- cores and threads -------------------------------------------------------------------------

def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS reports it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def run_threads() -> int:
    """The thread count a run was given (``OMP_NUM_THREADS`` as the worker set it; else all
    available cores). ``Simulation`` reads the same variable, so most functions need not call this."""
    try:
        n = int(os.environ.get(_THREADS_ENV, ""))
    except ValueError:
        n = 0
    return n if n > 0 else available_cores()


@contextlib.contextmanager
def local_client(threads_per_run: int = 1, n_workers: int | None = None):
    """A Dask client on a ``LocalCluster`` of single-threaded worker processes, at most
    ``available_cores() // threads_per_run`` of them, closed on exit. Bound to 127.0.0.1,
    its HTTP server (the dashboard, where bokeh is installed: ``client.dashboard_link``) on
    a free port, so it needs no network and clashes with no other cluster's port."""
    distributed = _require("distributed")
    t = whole_number("threads_per_run", threads_per_run, minimum=1)
    most = max(1, available_cores() // t)
    n = most if n_workers is None else whole_number("n_workers", n_workers, minimum=1)
    cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


# -- one run, on a worker ------------------------------------------------------------------------

# Runs on the threads of one process (a thread pool, a Dask worker with several threads)
# share one environment: the first run in saves OMP_NUM_THREADS, the last one out puts it
# back, so no run sees it restored while another is still building simulations.
_env_lock = threading.Lock()
_env_users = 0
_env_saved: str | None = None


def _enter_threads(threads: int) -> None:
    global _env_users, _env_saved
    with _env_lock:
        if _env_users == 0:
            _env_saved = os.environ.get(_THREADS_ENV)
        _env_users += 1
        os.environ[_THREADS_ENV] = str(threads)


def _leave_threads() -> None:
    global _env_users
    with _env_lock:
        _env_users -= 1
        if _env_users == 0:
            if _env_saved is None:
                os.environ.pop(_THREADS_ENV, None)
            else:
                os.environ[_THREADS_ENV] = _env_saved


def _run_one(fn: Callable, params: dict, threads: int) -> dict:
    """Call ``fn(params)`` with the run's thread count in the environment. Never raises:
    every outcome is a dict of plain data (results or the error), so nothing that fails to
    pickle crosses back to the caller."""
    _enter_threads(threads)
    t0 = time.perf_counter()
    try:
        out = fn(dict(params))
        if not isinstance(out, Mapping):
            raise TypeError(f"the run function must return a dict of results, got {type(out).__name__}")
        results = _plain(dict(out), "result")
        clash = sorted(set(results) & (set(params) | set(RESERVED_COLUMNS)))
        if clash:
            raise ValueError(f"result names {clash} clash with parameter or sweep column names")
        return {"status": "ok", "results": results, "seconds": time.perf_counter() - t0}
    except Exception as e:  # noqa: BLE001 - any failure of a run is a row, not the sweep's end
        return {"status": "error", "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc(),
                "seconds": time.perf_counter() - t0}
    finally:
        _leave_threads()


# -- the cache -----------------------------------------------------------------------------------

class _Cache:
    """One JSON file per run, ``<key>.json``, written by rename so a reader never sees half a file."""

    def __init__(self, path):
        self.dir = Path(path)
        self.dir.mkdir(parents=True, exist_ok=True)

    def get(self, key: str) -> dict | None:
        f = self.dir / f"{key}.json"
        try:
            data = json.loads(f.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as e:       # unreadable: run again (and overwrite it)
            log.warning("ignoring unreadable cache file %s: %s", f, e)
            return None
        if data.get("format") != _CACHE_FORMAT or data.get("key") != key:
            return None
        return data

    def put(self, key: str, entry: dict) -> None:
        text = json.dumps({"format": _CACHE_FORMAT, "key": key, **entry}, allow_nan=True, indent=1)
        fd, tmp = tempfile.mkstemp(dir=self.dir, prefix=f".{key[:16]}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.dir / f"{key}.json")
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise


# -- submitting: Dask client or concurrent.futures executor ----------------------------------------

def _is_dask_client(obj) -> bool:
    return type(obj).__name__ == "Client" and type(obj).__module__.startswith("distributed")


class _Submitter:
    """``submit(fn, *args) -> future`` and ``as_completed(futures)`` for either kind of pool."""

    def __init__(self, client=None, executor=None):
        if client is not None and executor is not None:
            raise ValueError("pass a Dask client or an executor, not both")
        if client is not None and not _is_dask_client(client):
            raise TypeError(f"client must be a dask.distributed.Client, got {type(client).__name__} "
                            "(a concurrent.futures executor goes in executor=)")
        if executor is not None and not callable(getattr(executor, "submit", None)):
            raise TypeError(f"executor must have a submit() method, got {type(executor).__name__}")
        self.client, self.executor = client, executor

    def submit(self, fn, *args, key: str):
        if self.client is not None:
            return self.client.submit(fn, *args, key=key, pure=False)
        return self.executor.submit(fn, *args)

    def as_completed(self, futures):
        if self.client is not None:
            return _require("distributed").as_completed(futures)
        return cf.as_completed(futures)

    def cancel(self, futures) -> None:
        if self.client is not None:
            self.client.cancel(list(futures))
        else:
            for f in futures:
                f.cancel()


def _progress(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is optional: no bar without it
        return None
    return tqdm(total=total, initial=initial, unit="run", desc="sweep", dynamic_ncols=True, leave=True)


# -- the sweep -------------------------------------------------------------------------------------

def sweep(fn: Callable[[dict], Mapping], params, *, client=None, executor=None, cache=None,
          threads_per_run: int | None = None, n_workers: int | None = None, progress: bool = True,
          seed_key: str | None = "seed", version: str | None = None, retry_errors: bool = False):
    """Run ``fn(params) -> dict`` for every parameter set and return a pandas DataFrame.

    Parameters
    ----------
    fn:
        The run: takes a dict of parameters (with ``seed_key`` added) and returns a dict of
        results (numbers, strings, lists: JSON data). It must be importable or picklable by
        the pool (cloudpickle for Dask, pickle for a ProcessPoolExecutor).
    params:
        A DataFrame (one row per run), a list of dicts, or a dict of lists (every
        combination, as :func:`grid`).
    client, executor:
        Where runs go: a ``dask.distributed.Client``, or a ``concurrent.futures``
        executor. Neither: a local cluster for this sweep (see :func:`local_client`).
    cache:
        A directory for the per-run cache (see the module notes); None: no cache.
    threads_per_run:
        Threads each run may use (``OMP_NUM_THREADS`` in the run), default 1: a sweep's
        parallelism is across runs. With workers that run one task at a time on several
        cores each (a cluster of big nodes), give those cores here.
    n_workers:
        Workers of the local cluster (default ``available_cores() // threads_per_run``).
    seed_key:
        The parameter the seed goes into (None: no seed).
    version:
        An explicit code version, added to the function's own in the cache key.
    retry_errors:
        Run again the parameter sets whose cached run raised.

    Returns one row per parameter set, in the order given: the parameters, ``seed_key``,
    the results, ``status`` ("ok" or "error"), ``error`` (the message, or None),
    ``seconds`` (the run's own time) and ``cached`` (True if it came from the cache).
    """
    pd = _require("pandas")
    records = _as_records(params)
    if seed_key is not None and not isinstance(seed_key, str):
        raise TypeError(f"seed_key must be a string or None, got {seed_key!r}")
    for i, r in enumerate(records):
        bad = sorted(set(r) & set(RESERVED_COLUMNS))
        if bad:
            raise ValueError(f"parameter set {i} uses the sweep's column names {bad}")
    threads = 1 if threads_per_run is None else whole_number("threads_per_run", threads_per_run, minimum=1)
    if not callable(fn):
        raise TypeError(f"fn must be callable, got {type(fn).__name__}")

    # each run's full parameters (seed added) and its key; equal sets run once
    runs = []
    for r in records:
        p = dict(r)
        if seed_key is not None and seed_key not in p:
            p[seed_key] = derive_seed(p, seed_key)
        runs.append(p)
    code = code_version(fn, version) if cache is not None else None
    keys = [run_key(code or "", p) for p in runs]
    store = _Cache(cache) if cache is not None else None
    outcome: dict[str, dict] = {}
    if store is not None:
        for k in dict.fromkeys(keys):
            hit = store.get(k)
            if hit is not None and not (retry_errors and hit.get("status") == "error"):
                outcome[k] = {**hit, "cached": True}
    todo = {k: p for k, p in zip(keys, runs) if k not in outcome}

    with contextlib.ExitStack() as stack:
        if todo and client is None and executor is None:
            client = stack.enter_context(local_client(threads, n_workers))
        bar = _progress(len(set(keys)), len(set(keys)) - len(todo), progress)
        if bar is not None:
            stack.callback(bar.close)
        if todo:
            _gather(_Submitter(client, executor), fn, todo, threads, store, outcome, bar)

    rows = []
    for p, k in zip(runs, keys):
        o = outcome[k]
        row = dict(p)
        row.update(o.get("results") or {})
        row.update(status=o["status"], error=o.get("error"), seconds=o.get("seconds", math.nan),
                   cached=bool(o.get("cached", False)))
        rows.append(row)
    order = list(dict.fromkeys(itertools.chain(*(r.keys() for r in records))))
    if seed_key is not None and seed_key not in order:
        order.append(seed_key)
    result_cols = [c for c in dict.fromkeys(itertools.chain(*(r.keys() for r in rows)))
                   if c not in order and c not in RESERVED_COLUMNS]
    return pd.DataFrame(rows, columns=order + result_cols + list(RESERVED_COLUMNS))


def _gather(sub: _Submitter, fn, todo: dict, threads, store, outcome: dict, bar) -> None:
    """Submit every run, take results as they finish, cache them; cancel the rest on interrupt."""
    futures = {}
    for k, p in todo.items():
        # a key of its own per submission: a client reused across sweeps may still hold an
        # older future of the same run
        futures[sub.submit(_run_one, fn, p, threads, key=f"peclet-run-{k[:16]}-{uuid.uuid4().hex[:12]}")] = k
    pending = set(futures)
    try:
        for fut in sub.as_completed(list(futures)):
            k = futures[fut]
            pending.discard(fut)
            try:
                res = fut.result()
                cacheable = True
            except Exception as e:  # noqa: BLE001 - a lost worker or a cancelled task: this run failed
                res = {"status": "error", "error": f"{type(e).__name__}: {e}", "seconds": math.nan}
                cacheable = False
            if res["status"] == "error":
                log.info("run %s failed: %s\n%s", todo[k], res["error"], res.get("traceback", ""))
            if store is not None and cacheable:
                store.put(k, {"params": todo[k], **res})
            outcome[k] = {**res, "cached": False}
            if bar is not None:
                bar.update(1)
    except BaseException:
        sub.cancel(pending)
        raise
