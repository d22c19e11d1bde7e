"""The spacebot command line under bad arguments: one-line errors, exit code 2, nothing written;
plus the global options, the help text and the quiet start."""

import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from warp_spacebot.cli import main

ROOT = Path(__file__).resolve().parents[2]
STAGE = ROOT / "usd_assets" / "modules" / "issi.usda"


class _Payload:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A clean working folder with a file, a crafted checkpoint and a broken ORCHID run."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    with open(tmp_path / "evil.pt", "wb") as f:
        pickle.dump({"actor_state_dict": _Payload(tmp_path / "PWNED")}, f)
    (tmp_path / "broken_run").mkdir()
    (tmp_path / "broken_run" / "config.json").write_bytes(b"\x89PNG not json")
    return tmp_path


#: (argv, text the one-line message must contain). Every case: exit code 2, nothing written.
BAD = [
    (["demo", "--out", "afile"], "--out 'afile' is an existing file"),
    (["demo", "--duration", "-1"], "argument --duration: -1.0; allowed: a finite number > 0"),
    (["demo", "--duration", "0.2", "--dt", "0.5"], "--dt 0.5 is longer than --duration"),
    (["bench", "nosuch"], "argument which: invalid choice: 'nosuch'"),
    (["bench", "--out", "afile/x"], "lies under the file"),
    (["usd", "render", "missing.usda", "-o", "x.png"], "STAGE 'missing.usda' is missing"),
    (["usd", "render", str(STAGE), "-o", "x.txt"], "--output 'x.txt' has the suffix '.txt'"),
    (["usd", "render", "afile", "-o", "x.png"], "STAGE 'afile' cannot be opened by USD"),
    (["usd", "validate", "missing.usda"], "STAGE 'missing.usda' is missing"),
    (["usd", "robot", "--thesis", "nope", "-o", "r.usda"], "--thesis 'nope' is not allowed"),
    (["usd", "rollout", "--robot", "nope", "-o", "r.usda"], "--robot 'nope' is not allowed"),
    (["usd", "build-assets", "--out", "afile"], "--out 'afile' is an existing file"),
    (["tadah", "--out", "afile"], "--out 'afile' is an existing file"),
    (
        ["tadah", "--weights", "1", "1"],
        "give exactly 5 numbers (w1..w5 for F1..F5, eq. 4.13), got 2",
    ),
    (["orchid", "--iterations", "-5"], "argument --iterations: -5; allowed: an int >= 1"),
    (
        ["orchid", "--task", "space-robot/mars"],
        "'mars' is not a thesis mission; allowed: space-robot/inner-bp",
    ),
    (["orchid", "--task", "Nope-v0"], "--task 'Nope-v0' is not a registered task"),
    (["orchid", "--horizon", "0"], "argument --horizon: '0'; allowed: an int >= 1 or 'episode'"),
    (["orchid", "--out", "afile"], "--out 'afile' is an existing file"),
    (["orchid", "--compare"], "--compare needs --task space-robot/<mission>"),
    (["baselines", "--trials", "0"], "argument --trials: 0; allowed: an int >= 1"),
    (["baselines", "--task", "Nope-v0"], "--task 'Nope-v0' is not a registered task"),
    (["baselines", "--workers", "x"], "argument --workers: 'x' is not an int"),
    (["baselines", "--out", "afile"], "--out 'afile' is an existing file"),
    (["harl", "--expert-checkpoint", "missing.pt"], "--expert-checkpoint 'missing.pt' is missing"),
    (
        ["harl", "--expert-checkpoint", "evil.pt"],
        "checkpoint 'evil.pt' cannot be loaded: it holds pickled objects",
    ),
    (
        ["harl", "--vary", "design-2pct", "--orchid-run", "broken_run"],
        "config.json' cannot be read (UnicodeDecodeError",
    ),
    (
        ["harl", "--orchid-run", "nowhere", "--vary", "design-2pct"],
        "--orchid-run 'nowhere' is not a folder",
    ),
    (["harl", "--task", "Nope-v0"], "--task 'Nope-v0' is not a registered task"),
    (["harl", "--out", "afile"], "--out 'afile' is an existing file"),
    (["experiment", "orchid", "--only", "nosuch"], "--only 'nosuch' selects nothing"),
    (["experiment", "harl", "--only", "pendulum.pid"], "--only 'pendulum.pid' selects nothing"),
    (["experiment", "harl", "--seeds", "0"], "argument --seeds: 0; allowed: an int >= 1"),
    (["experiment", "orchid", "--out", "afile"], "--out 'afile' is an existing file"),
    (["train", "--task", "Nope-v0"], "--task 'Nope-v0' is not a registered task"),
    (["train", "--iterations", "0"], "argument --iterations: 0; allowed: an int >= 1"),
    (["train", "--out", "afile"], "--out 'afile' is an existing file"),
    (["oracle", "--task", "CartPole-v1"], "--task 'CartPole-v1' is not a space-robot task"),
    (["oracle", "--episodes", "0"], "argument --episodes: 0; allowed: an int >= 1"),
    (["oracle", "--json", "x.txt"], "--json 'x.txt' has the suffix '.txt'"),
    (["mission", "--mission", "mars"], "argument --mission: invalid choice: 'mars'"),
    (
        ["mission", "--policies", "oracle", "nowhere", "oracle", "oracle"],
        "--policies 'nowhere' is neither 'oracle' nor a spacebot train run folder",
    ),
    (["mission", "--out", "afile"], "--out 'afile' is an existing file"),
    (["tasks", "--bogus"], "unrecognized arguments: --bogus"),
    (["nosuch"], "argument <command>: invalid choice: 'nosuch'"),
]


@pytest.mark.parametrize(("argv", "text"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_arguments_give_one_line_exit_code_2_and_write_nothing(workdir, capsys, argv, text):
    before = sorted(p.relative_to(workdir) for p in workdir.rglob("*"))
    assert main(argv) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    if argv[0] in ("usd", "experiment") and not argv[1].startswith("-"):
        prog = f"spacebot {argv[0]} {argv[1]}"
    else:
        prog = f"spacebot {argv[0]}" if argv[0] != "nosuch" else "spacebot"
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: "), err
    assert text in lines[0], err
    assert "Traceback" not in err and "Warp" not in out + err
    assert sorted(p.relative_to(workdir) for p in workdir.rglob("*")) == before
    assert not (workdir / "PWNED").exists()  # the crafted checkpoint ran nothing


def test_debug_shows_the_traceback(workdir):
    with pytest.raises(Exception, match="'nosuch' selects nothing"):
        main(["--debug", "experiment", "orchid", "--only", "nosuch"])


def _run(*argv, env=None):
    return subprocess.run(
        [sys.executable, "-m", "warp_spacebot.cli", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )


def test_help_is_fast_plain_and_shows_defaults():
    """--help imports neither torch nor Warp (they cost seconds); option defaults are shown,
    reST markup is not."""
    code = (
        "import sys; from warp_spacebot.cli import main; "
        "[main([*a.split(), '--help']) for a in sys.argv[1:]]; "
        "print(sorted(m for m in ('torch', 'warp', 'pxr') if m in sys.modules))"
    )
    cmds = [
        "",
        "orchid",
        "baselines",
        "harl",
        "experiment",
        "experiment harl",
        "usd",
        "usd render",
        "bench",
        "demo",
    ]
    r = subprocess.run(
        [sys.executable, "-c", code, *cmds], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"
    text = r.stdout
    assert "``" not in text and ":func:" not in text
    for needle in (
        "--duration DURATION",
        "motion duration [s] (default: 2.0)",
        "--seed SEED           seed of torch and the envs (default: 0)",
        "run folder (a rerun with the same folder resumes",
    ):
        assert needle in text, needle
    assert "orchid-k1" not in text.split("usage: spacebot experiment harl")[1]  # HARL ids


def test_version_and_tasks(capsys, monkeypatch):
    import warp_spacebot
    import warp_spacebot.envs as envs

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"spacebot {warp_spacebot.__version__}"
    monkeypatch.setattr(envs, "names", lambda: ("CartPole-v1", "Pendulum-v1"))
    assert main(["tasks"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split()[:4] == ["CartPole-v1", "obs", "4", "act"] and "Discrete(2)" in lines[0]
    assert "Box(1)" in lines[1] and "gymnasium Pendulum-v1" in lines[1]


def test_warp_is_quiet_unless_verbose():
    """No banner, CUDA-driver warning or module-cache lines, unless --verbose."""
    quiet = _run("usd", "validate", str(STAGE))  # every command starts Warp (quietly)
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stdout.strip() == f"{STAGE}: ok" and quiet.stderr == ""
    code = (
        "from warp_spacebot.cli import _quiet_warp\n"
        "with _quiet_warp(verbose=True):\n    import warp; warp.init()"
    )
    loud = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )  # what --verbose does: Warp's own start
    assert loud.returncode == 0 and "Warp 1." in loud.stdout + loud.stderr


def test_experiment_pins_mkl_reproducible_mode_before_torch(tmp_path):
    """``spacebot experiment`` sets ``MKL_CBWR=COMPATIBLE`` and ATen's AVX2 kernels before
    torch is imported (an experiment is reproducible on any host of our kind), keeps a user's
    own values, and other commands leave the environment alone; the reports record the mode."""
    code = (
        "import os, sys\n"
        "from warp_spacebot.cli import main\n"
        "import warp_spacebot.cli as cli\n"
        "seen = []\n"
        "real = cli.build_parser\n"
        "def spy(command):\n"
        "    seen.append((os.environ.get('MKL_CBWR'), 'torch' in sys.modules))\n"
        "    seen.append(os.environ.get('ATEN_CPU_CAPABILITY'))\n"
        "    return real(command)\n"
        "cli.build_parser = spy\n"
        "main(sys.argv[1:])\n"
        "print(seen[0])\n"
        "print(seen[1])\n"
    )
    pinned = ("MKL_CBWR", "ATEN_CPU_CAPABILITY")
    env = {k: v for k, v in os.environ.items() if k not in pinned}

    def seen(argv, **extra):
        res = subprocess.run(
            [sys.executable, "-c", code, *argv],
            env={**env, **extra},
            capture_output=True,
            text=True,
            cwd=tmp_path,
        )
        return res.stdout.strip().splitlines()[-2:]

    from warp_spacebot.reproducibility import cpu_flags

    aten = "avx2" if "avx2" in cpu_flags() else "None"
    assert seen(["experiment", "orchid", "--help"]) == ["('COMPATIBLE', False)", aten]
    mine = seen(["experiment", "orchid", "--help"], MKL_CBWR="AVX2", ATEN_CPU_CAPABILITY="default")
    assert mine == ["('AVX2', False)", "default"]
    assert seen(["tasks", "--help"]) == ["(None, False)", "None"]
    from warp_spacebot.training.experiments.common import provenance

    math = provenance(["spacebot", "experiment"])["math"]
    assert math["MKL_CBWR"] == os.environ.get("MKL_CBWR") and math["isa"]
