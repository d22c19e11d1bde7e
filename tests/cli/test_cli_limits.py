"""Issue 30, item 5: the errors of the environment and the sizes a typo makes huge are one
line ``spacebot <cmd>: error: ...`` with exit code 2, found before any work where they can be,
nothing half-written: OS errors (mapped once, in ``warp_spacebot.cli.main``; the texts are
``warp_spacebot.arguments``'), output folders
that are empty, loops, broken links or too-long names, unbounded sizes and seeds, a ``--vary``
that does not fit ``--task``, a malformed telescope stage, a bad USD prim name, a corrupt
``experiment.json``."""

import errno
import os
from pathlib import Path

import pytest

from warp_spacebot.arguments import MAX_SEED
from warp_spacebot.cli import main


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A folder with a symlink loop, a broken symlink, two bad telescope stages and a corrupt
    experiment folder."""
    monkeypatch.chdir(tmp_path)
    os.symlink("loop", tmp_path / "loop")
    os.symlink("nowhere", tmp_path / "dangling")
    (tmp_path / "garbage.usda").write_text("this is { not a stage\n")
    (tmp_path / "noprim.usda").write_text('#usda 1.0\n\ndef Xform "X"\n{\n}\n')
    (tmp_path / "exp").mkdir()
    (tmp_path / "exp" / "experiment.json").write_text("{truncated")
    return tmp_path


def _files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*"))


def _one_line_error(capsys, prog: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"{prog}: error: "), err
    assert "Traceback" not in err[0]
    return err[0]


LONG = "n" * 300  # one name past every file system's 255 bytes

#: (argv, text the one line must contain). Every case: exit 2, nothing written, no work done.
BAD = [
    # --out: empty, loops, broken links, too-long names (one name, or one deep inside)
    (["demo", "--out", ""], "--out '' is empty"),
    (["train", "--task", "CartPole-v1", "--out", ""], "--out '' is empty"),
    (["harl", "--out", " "], "--out ' ' is empty"),
    (["usd", "build-assets", "--out", ""], "--out '' is empty"),
    (["demo", "--out", "loop"], "(ELOOP)"),
    (["orchid", "--out", "loop/run"], "(ELOOP)"),
    (["train", "--task", "CartPole-v1", "--out", "dangling"], "is a broken symbolic link"),
    (["baselines", "--out", "dangling/x"], "is a broken symbolic link"),
    (["demo", "--out", LONG], "(ENAMETOOLONG)"),
    (["mission", "--out", f"a/{LONG}/b"], "allowed: at most 255"),
    (["mission", "--out", "/".join(["d" * 200] * 25)], "File name too long (ENAMETOOLONG)"),
    # seeds outside [0, MAX_SEED]
    (["train", "--seed", "-1"], f"argument --seed: -1; allowed: an int in [0, {MAX_SEED}]"),
    (["train", "--seed", str(2**64)], "argument --seed: 18446744073709551616; allowed"),
    (["oracle", "--seed", str(MAX_SEED + 1)], f"argument --seed: {MAX_SEED + 1}; allowed"),
    (["mission", "--seed", "1e3"], "argument --seed: '1e3' is not an int"),
    (["orchid", "--seed", str(2**40)], "argument --seed"),
    (["baselines", "--seed", "-5"], "argument --seed: -5"),
    (["harl", "--seed", str(2**63)], "argument --seed"),
    # sizes: trajectory samples, grids, trials, seeds, episodes
    (["usd", "rollout", "--duration", "1e6", "-o", "r.usda"], "at most 100000 steps"),
    (["usd", "rollout", "--dt", "1e-7", "-o", "r.usda"], "at most 100000 steps"),
    (["demo", "--duration", "2e4", "--dt", "0.01"], "at most 100000 steps"),
    (["baselines", "--method", "grid", "--points", "1000"], "allowed: at most 10000 trials"),
    (["baselines", "--method", "random", "--trials", "20000"], "at most 10000 trials"),
    (["experiment", "harl", "--seeds", "1001"], "argument --seeds: 1001; allowed"),
    (["experiment", "orchid", "--seeds", str(10**12), "--dry-run"], "<= 1000"),
    (["mission", "--episodes", "10001"], "argument --episodes: 10001; allowed"),
    (["oracle", "--episodes", str(10**9)], "<= 10000"),
    (["usd", "render", "noprim.usda", "-o", "x.png", "--frames", "5000"], "<= 100"),
    (["tadah", "--grid-step", "1e-6"], "allowed: at most 20000 arms"),
    (["tadah", "--dt", "1e-9"], "at most 100000 steps per trajectory"),
    (["tadah", "--random-trajectories", "1000000"], "random_trajectories=1000000"),
    # inputs checked before the work that reads them
    (["harl", "--vary", "cart-pole", "--task", "MountainCar-v0"], "has 1 design column(s)"),
    (["harl", "--vary", "pole", "--task", "MountainCar-v0"], "varies design columns [1]"),
    (["usd", "rollout", "--telescope", "garbage.usda", "-o", "r.usda"], "cannot be opened"),
    (["usd", "rollout", "--telescope", "noprim.usda", "-o", "r.usda"], "has no default prim"),
    (["usd", "robot", "--form-factor", "24U", "--name", "a b", "-o", "r.usda"], "--name 'a b'"),
    (["usd", "robot", "--thesis", "tadah_pm", "--name", "9lives", "-o", "r.usda"], "identifier"),
    (["experiment", "orchid", "--out", "exp"], "experiment.json' cannot be read"),
]


@pytest.mark.parametrize(("argv", "text"), BAD, ids=[" ".join(a)[:60] for a, _ in BAD])
def test_bad_input_gives_one_line_and_writes_nothing(workdir, capsys, argv, text):
    before = _files(workdir)
    assert main(argv) == 2
    if argv[0] in ("usd", "experiment"):
        prog = f"spacebot {argv[0]} {argv[1]}"
    else:
        prog = f"spacebot {argv[0]}"
    line = _one_line_error(capsys, prog)
    assert text in line, line
    assert _files(workdir) == before


@pytest.mark.parametrize(
    ("code", "name"),
    [
        (errno.ENOSPC, "ENOSPC"),
        (errno.EROFS, "EROFS"),
        (errno.EDQUOT, "EDQUOT"),
        (errno.EACCES, "EACCES"),
        (errno.ENAMETOOLONG, "ENAMETOOLONG"),
    ],
)
def test_an_os_error_while_writing_is_one_line_naming_the_path(
    workdir, capsys, monkeypatch, code, name
):
    """The file system fails as the stage is moved into place: one line naming the file,
    the system's words and the errno, and no temporary file left behind."""
    real = os.replace

    def failing(src, dst, *a, **k):
        if str(dst).endswith("robot.usda"):
            raise OSError(code, os.strerror(code), str(dst))
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", failing)
    before = _files(workdir)
    assert main(["usd", "robot", "--form-factor", "24U", "-o", "robot.usda"]) == 2
    line = _one_line_error(capsys, "spacebot usd robot")
    assert "robot.usda" in line and os.strerror(code) in line and f"({name})" in line
    assert _files(workdir) == before  # no stage, no temporary file


def test_a_full_disk_mid_training_is_one_line(workdir, capsys, monkeypatch):
    """``torch.save`` of the first checkpoint finds the disk full (after a chunk of work): the
    command ends with one line naming its run folder (the failed write names no file), not a
    traceback, and no partial checkpoint or report is left."""
    import torch

    def full(obj, f, *a, **k):  # as a write() on an open file: no file name in the error
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(torch, "save", full)
    argv = ["train", "--task", "CartPole-v1", "--preset", "tiny", "--no-progress"]
    assert main([*argv, "--out", "run"]) == 2
    line = _one_line_error(capsys, "spacebot train")
    assert "'run': No space left on device (ENOSPC)" in line  # the command's --out
    assert "free some space" in line
    assert not list((workdir / "run").glob("model_*.pt"))
    assert not (workdir / "run" / "report.json").exists()


def test_a_read_only_folder_mid_run_is_one_line(workdir, capsys, monkeypatch):
    """A variant through another command and another write: the demo's report on a file
    system that became read-only."""
    import warp_spacebot.demo as demo

    def read_only(cfg, *a, **k):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(Path(cfg.out) / "report.json"))

    monkeypatch.setattr(demo, "run_demo", read_only)
    assert main(["demo", "--out", "d", "--no-usd", "--no-plot"]) == 2
    line = _one_line_error(capsys, "spacebot demo")
    assert "report.json" in line and "(EROFS)" in line and "read-only" in line


def test_an_os_error_of_a_bug_and_debug_keep_the_traceback(workdir, monkeypatch):
    import warp_spacebot.demo as demo

    def bad_fd(cfg, *a, **k):
        raise OSError(errno.EBADF, os.strerror(errno.EBADF))  # a bug, not the environment

    monkeypatch.setattr(demo, "run_demo", bad_fd)
    with pytest.raises(OSError, match="Bad file descriptor"):
        main(["demo", "--no-usd", "--no-plot"])

    def full(cfg, *a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "x")

    monkeypatch.setattr(demo, "run_demo", full)
    with pytest.raises(OSError, match="No space left"):
        main(["--debug", "demo", "--no-usd", "--no-plot"])


def test_the_limits_accept_their_edges(workdir, capsys):
    """The bounds are inclusive and generous: the largest seed and seed count parse."""
    from warp_spacebot.cli import build_parser

    args = build_parser("train").parse_args(["train", "--seed", str(MAX_SEED)])
    assert args.seed == MAX_SEED
    args = build_parser("experiment").parse_args(["experiment", "harl", "--seeds", "1000"])
    assert args.seeds == 1000
    from warp_spacebot.missions.trajectories import MAX_TRAJECTORY_STEPS, trajectory_steps

    assert trajectory_steps(1000.0, 0.01) == MAX_TRAJECTORY_STEPS
    with pytest.raises(ValueError, match="at most 100000 steps"):
        trajectory_steps(1000.02, 0.01)
