"""``training.parallel``: the same results on every backend, failures by key, resume, errors.

The jobs are standard-library functions that return dicts (``json:loads`` parses its ``s``,
``builtins:dict`` returns its keyword arguments), so a spawned worker has nothing of ours to
import but the module itself; the baselines' own parallel test trains PPO.
"""

import json

import pytest

from warp_spacebot.training import parallel
from warp_spacebot.training.parallel import Job, JobError, resolve_backend, run_jobs, session


def _jobs():
    return [Job(f"j{i}", "json:loads", {"s": json.dumps({"i": i, "sq": i * i})}) for i in range(3)]


def test_process_backend_returns_what_serial_returns(tmp_path):
    serial = run_jobs(_jobs(), backend="serial", progress=False)
    with session("process", 2):  # one pool for both calls
        ((_, pool),) = parallel._POOLS
        procs = run_jobs(_jobs(), out_dir=tmp_path, workers=2, backend="process", progress=False)
        workers = set(pool._processes)
        again = run_jobs(_jobs(), workers=2, backend="process", progress=False)
        assert workers and set(pool._processes) == workers  # no new processes
    assert parallel._POOLS == []
    assert serial == procs == again == {f"j{i}": {"i": i, "sq": i * i} for i in range(3)}
    assert list(procs) == ["j0", "j1", "j2"]  # job order, not finishing order
    assert json.loads((tmp_path / "j2.json").read_text()) == {"i": 2, "sq": 4}


def test_failures_are_reported_by_key_and_the_others_kept(tmp_path):
    jobs = [
        Job("ok1", "json:loads", {"s": '{"a": 1}'}),
        Job("bad", "json:loads", {"s": "not json"}),
        Job("list", "json:loads", {"s": "[1, 2]"}),  # not a dict
        Job("obj", "builtins:dict", {"x": object()}),  # not JSON
        Job("ok2", "builtins:dict", {"t": (1, 2)}),
    ]
    with pytest.raises(JobError) as err:
        run_jobs(jobs, out_dir=tmp_path, progress=False)
    failures = err.value.failures
    assert sorted(failures) == ["bad", "list", "obj"]
    assert "JSONDecodeError" in failures["bad"] and "returned list" in failures["list"]
    assert "bad: json.decoder.JSONDecodeError" in str(err.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok1.json", "ok2.json"]
    # the JSON round trip on every backend: the tuple comes back as a list
    assert json.loads((tmp_path / "ok2.json").read_text()) == {"t": [1, 2]}
    fixed = [Job("bad", "json:loads", {"s": '{"b": 2}'}), *jobs[:1], jobs[-1]]
    assert run_jobs(fixed, out_dir=tmp_path, progress=False) == {
        "bad": {"b": 2},
        "ok1": {"a": 1},
        "ok2": {"t": [1, 2]},
    }


def test_resume_skips_finished_keys(tmp_path):
    (tmp_path / "j1.json").write_text('{"stored": true}')
    out = run_jobs(_jobs(), out_dir=tmp_path, progress=False)
    assert out["j1"] == {"stored": True}  # read back, not run again
    assert out["j0"] == {"i": 0, "sq": 0} and (tmp_path / "j2.json").is_file()
    # everything done: no job runs (a failing function would raise otherwise)
    again = [Job(j.key, "json:loads", {"s": "not json"}) for j in _jobs()]
    assert run_jobs(again, out_dir=tmp_path, workers=2, backend="process", progress=False) == out


def test_bad_keys_functions_backends_and_workers_raise():
    with pytest.raises(ValueError, match="Job.key='a b'"):
        Job("a b", "json:loads")
    with pytest.raises(ValueError, match="Job.key='_x'"):
        Job("_x", "json:loads")
    with pytest.raises(ValueError, match="Job.fn='json.loads'"):
        Job("x", "json.loads")
    with pytest.raises(ValueError, match="duplicate job keys \\['x'\\]"):
        run_jobs([Job("x", "json:loads"), Job("x", "json:loads")], progress=False)
    with pytest.raises(ValueError, match="backend='gpu'"):
        run_jobs(_jobs(), backend="gpu", progress=False)
    with pytest.raises(ValueError, match="workers=0"):
        resolve_backend("auto", 0)
    assert resolve_backend("auto", 1) == "serial"
    assert resolve_backend("auto", 2) in ("ray", "process")
    with session("serial", 1):  # a no-op outside Ray
        assert run_jobs(_jobs()[:1], progress=False) == {"j0": {"i": 0, "sq": 0}}
