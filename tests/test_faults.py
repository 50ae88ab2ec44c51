"""Faults: hostile output paths, interrupted and killed writers, concurrent and resumed sweeps,
edited inputs, oversized studies, plain messages (issue #13; the promises are in the docstring
of flexsim.results.outputs)."""

from __future__ import annotations

import fcntl
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from flexsim.cli import _check_writable, app
from flexsim.errors import ScenarioError
from flexsim.results.log import Log, atomic_target, write_log
from flexsim.results.outputs import TMP_TAG, check_output, scenario_inputs
from flexsim.scenario import load_scenario
from flexsim.sweep import load_sweep, read_summary, run_sweep

SEED = Path(__file__).resolve().parents[1] / "scenarios" / "seed_open_loop.yaml"
QUICK = ["--set", "simulation.duration=0.05", "--no-plots"]
VARY2 = ["input.maneuver_time=0.5,1.0"]
SHORT = ["simulation.duration=0.05"]


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def one_error_line(r, *words):
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.exit_code == 2, r.output
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    assert "Traceback" not in r.output
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def _table_scenario(folder: Path) -> Path:
    folder.mkdir(exist_ok=True)
    (folder / "tau.csv").write_text("time,torque\n0,10\n0.5,-10\n1,0\n")
    data = yaml.safe_load(SEED.read_text())
    data["input"] = {"profile": "table", "file": "tau.csv"}
    data["simulation"]["duration"] = 0.05
    p = folder / "tab.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


# ----------------------------------------------------------------------- output policy ---

def test_run_refuses_targets_it_would_destroy(tmp_path):
    scen = _table_scenario(tmp_path)
    before = {p: p.read_bytes() for p in (scen, tmp_path / "tau.csv")}
    ro = tmp_path / "ro.h5"
    ro.write_bytes(b"keep")
    ro.chmod(0o444)
    real = tmp_path / "real.h5"
    real.write_bytes(b"real")
    (tmp_path / "link.h5").symlink_to(real)
    os.mkfifo(tmp_path / "fifo.h5")
    (tmp_path / "folder.h5").mkdir()
    cases = [(scen, ".h5"), (tmp_path / "tau.csv", ".h5"), (ro, "read-only"),
             (tmp_path / "link.h5", "symbolic link"), (tmp_path / "fifo.h5", "not a regular"),
             (tmp_path / "folder.h5", "folder"), (tmp_path / "x.txt", ".h5"),
             ("/proc/x.h5", "/proc"), ("/dev/null", "/dev")]
    for target, word in cases:
        r = invoke("run", scen, "--out", target, *QUICK)
        one_error_line(r, "--out", word)
    for p, data in before.items():
        assert p.read_bytes() == data
    assert ro.read_bytes() == b"keep" and (tmp_path / "link.h5").is_symlink()
    assert stat.S_ISFIFO(os.lstat(tmp_path / "fifo.h5").st_mode)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert not Path("/proc/x.h5").exists()


def test_inputs_of_a_run_are_listed_and_refused(tmp_path):
    scen = _table_scenario(tmp_path)
    ins = scenario_inputs(load_scenario(scen), scen)
    assert {p.name for p in ins} == {"tab.yaml", "tau.csv"}
    (tmp_path / "tau.h5").write_text("time,torque\n0,1\n1,0\n")   # a table named like a log
    with pytest.raises(ScenarioError) as e:
        check_output(tmp_path / "tau.h5", [tmp_path / "tau.h5"])
    assert e.value.key == "--out" and "input" in e.value.message
    with pytest.raises(ScenarioError):           # the same file by another spelling
        _check_writable(tmp_path / "sub" / ".." / "tau.h5", [tmp_path / "tau.h5"])
    assert check_output(tmp_path / "new.h5", ins) == tmp_path / "new.h5"
    with pytest.raises(ScenarioError) as e:
        check_output(tmp_path / "tau.h5", (), overwrite_ok=False)
    assert "exists" in e.value.message


def test_long_names_and_folders(tmp_path):
    name = "a" * 245 + ".h5"                        # 248 characters: legal
    r = invoke("run", SEED, "--out", tmp_path / name, *QUICK, "--json")
    assert r.exit_code == 0, r.output
    assert (tmp_path / name).is_file() and not list(tmp_path.glob(".*"))
    r = invoke("run", SEED, "--out", tmp_path / "new" / ("b" * 300 + ".h5"), *QUICK)
    one_error_line(r, "--out", "too long")
    assert not (tmp_path / "new").exists()           # no folder left behind
    r = invoke("run", SEED, "--out", f"{tmp_path}/newdir/", *QUICK)
    one_error_line(r, "--out")
    assert not (tmp_path / "newdir").exists()
    (tmp_path / "d").mkdir()
    one_error_line(invoke("run", SEED, "--out", tmp_path / "d", *QUICK), "--out", "folder")
    # the temporary name of a long target stays within the 255-byte limit
    tmp = atomic_target(tmp_path / name, ".tmp")
    assert len(tmp.name.encode()) <= 255 and TMP_TAG in tmp.name
    tmp.unlink()


# ----------------------------------------------------------------------- atomic writes ---

class _Interrupter:
    """Sends SIGINT to this process from inside a finaliser: a KeyboardInterrupt raised there
    would be printed as 'Exception ignored' and lost (the write would then 'succeed')."""

    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):
            pass


class _Data(dict):
    def items(self):
        for i, kv in enumerate(super().items()):
            if i == 1:
                _Interrupter()
            yield kv


@pytest.fixture
def python_sigint_handler():
    """Python's SIGINT handler for one test: a process started in the background by a shell
    ignores SIGINT (and Python then installs no handler), as an interactive start would not."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_sigint_during_write_is_raised_and_cleans_up(tmp_path, python_sigint_handler):
    data = _Data(time=np.arange(3.0), a=np.ones(3), b=np.zeros(3))
    log = Log(data, {k: "s" for k in data})
    with pytest.raises(KeyboardInterrupt):
        write_log(log, tmp_path / "x.h5")
    assert list(tmp_path.iterdir()) == []
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    write_log(Log(dict(data), log.units), tmp_path / "x.h5")      # and writing still works
    assert (tmp_path / "x.h5").is_file()


def test_temp_file_of_a_killed_writer_is_removed_by_the_next_write(tmp_path):
    code = ("import os, signal, sys; from pathlib import Path; from flexsim.results.log import "
            "atomic_target; p = atomic_target(Path(sys.argv[1]) / 'x.h5', '.tmp'); "
            "print(p.name, flush=True); os.kill(os.getpid(), signal.SIGKILL)")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                       text=True)
    assert r.returncode == -signal.SIGKILL
    stale = tmp_path / r.stdout.strip()
    assert stale.exists() and TMP_TAG in stale.name
    live = atomic_target(tmp_path / "live.h5", ".tmp")             # this process: alive
    write_log(Log({"time": np.arange(2.0)}, {"time": "s"}), tmp_path / "y.h5")
    assert not stale.exists() and live.exists()
    live.unlink()


# ------------------------------------------------------------------------------ sweeps ---

def test_new_sweep_refuses_an_existing_summary(tmp_path):
    sw = load_sweep(SEED, VARY2, SHORT)
    run_sweep(sw, tmp_path, workers=1, plots=False)
    before = (tmp_path / "summary.h5").read_bytes()
    with pytest.raises(ScenarioError) as e:
        run_sweep(sw, tmp_path, workers=1, plots=False)
    assert e.value.key == "--out"
    assert "finished sweep" in e.value.message and "--resume" in e.value.message \
        and "--overwrite" in e.value.message
    assert (tmp_path / "summary.h5").read_bytes() == before
    r = invoke("sweep", SEED, "--out", tmp_path, "--vary", "input.maneuver_time=0.5,0.7,0.9",
               "--set", SHORT[0], "--workers", 1, "--no-plots")
    one_error_line(r, "--out", "--resume", "--overwrite")
    r = invoke("sweep", SEED, "--out", tmp_path, "--vary", "input.maneuver_time=0.5,0.7,0.9",
               "--set", SHORT[0], "--workers", 1, "--no-plots", "--overwrite", "--json")
    assert r.exit_code == 0, r.output
    assert len(read_summary(tmp_path / "summary.h5")["case"]) == 3
    assert not (tmp_path / ".lock").exists()
    with pytest.raises(ScenarioError) as e:
        run_sweep(sw, tmp_path, workers=1, plots=False, resume=True, overwrite=True)
    assert e.value.key == "--overwrite"
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ScenarioError) as e:
        run_sweep(sw, tmp_path / "afile", workers=1, plots=False)
    assert e.value.key == "--out" and "not a folder" in e.value.message


def test_locked_sweep_folder_is_refused(tmp_path):
    sw = load_sweep(SEED, VARY2, SHORT)
    tmp_path.joinpath(".lock").touch()
    fd = os.open(tmp_path / ".lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)       # another sweep holds the folder
    try:
        with pytest.raises(ScenarioError) as e:
            run_sweep(sw, tmp_path, workers=1, plots=False)
        assert e.value.key == "--out" and "another sweep" in e.value.message
        assert not (tmp_path / "summary.h5").exists()
    finally:
        os.close(fd)
    run_sweep(sw, tmp_path, workers=1, plots=False)
    assert (tmp_path / "summary.h5").exists()


def test_resume_refuses_after_a_table_was_edited(tmp_path):
    scen = _table_scenario(tmp_path)
    sw = load_sweep(scen, ["simulation.duration=0.04,0.05"])
    out = tmp_path / "o"
    calls = []

    def stop(n_new, steps):
        calls.append(n_new)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, out, workers=1, batch_size=1, plots=False, progress=stop)
    assert len(read_summary(out / "summary.h5")["case"]) == 1
    (tmp_path / "tau.csv").write_text("time,torque\n0,20\n0.5,-20\n1,0\n")
    edited = load_sweep(scen, ["simulation.duration=0.04,0.05"])
    assert edited.sweep_id != sw.sweep_id
    with pytest.raises(ScenarioError) as e:
        run_sweep(edited, out, workers=1, resume=True, plots=False)
    assert e.value.key == "--resume" and "tau.csv" in e.value.message \
        and "changed" in e.value.message
    rep = run_sweep(sw, out, workers=1, resume=True, plots=False)   # the original inputs
    assert rep.n_run == 1


def test_resume_on_a_malformed_summary_exits_2(tmp_path):
    sw = load_sweep(SEED, VARY2, SHORT)
    with h5py.File(tmp_path / "summary.h5", "w") as fh:
        fh.attrs["sweep_id"] = sw.sweep_id              # right identity, no cases group
    with pytest.raises(ScenarioError) as e:
        run_sweep(sw, tmp_path, workers=1, resume=True, plots=False)
    assert e.value.key == "--resume" and "cases" in e.value.message
    (tmp_path / "summary.h5").write_bytes(b"not hdf5")
    r = invoke("sweep", SEED, "--out", tmp_path, "--vary", VARY2[0], "--set", SHORT[0],
               "--workers", 1, "--resume")
    one_error_line(r, "--resume")
    with pytest.raises(ScenarioError):
        read_summary(tmp_path / "summary.h5")


def test_interrupted_sweep_reports_what_was_kept(tmp_path, monkeypatch):
    import importlib

    S = importlib.import_module("flexsim.sweep.execute")   # (run_sweep calls it there)

    done = tmp_path / "done"
    run_sweep(load_sweep(SEED, VARY2, SHORT), done, workers=1, plots=False)
    before = (done / "summary.h5").read_bytes()

    def interrupted(batch):
        raise KeyboardInterrupt

    monkeypatch.setattr(S, "run_batch_task", interrupted)
    args = ["--vary", "input.maneuver_time=0.5:1:3", "--set", SHORT[0], "--workers", 1,
            "--no-plots"]
    r = invoke("sweep", SEED, "--out", tmp_path / "new", *args)
    assert r.exit_code == 130 and "no case finished" in r.stderr, r.output
    assert "summary.h5" not in r.stderr and not (tmp_path / "new").exists()
    r = invoke("sweep", SEED, "--out", done, *args, "--overwrite")   # the old sweep stays
    assert r.exit_code == 130 and "no case finished" in r.stderr, r.output
    assert (done / "summary.h5").read_bytes() == before
    real = importlib.import_module("flexsim.sweep.kernel").run_single_task
    calls = []

    def second_interrupted(batch):
        calls.append(1)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real(batch)

    monkeypatch.setattr(S, "run_batch_task", second_interrupted)
    r = invoke("sweep", SEED, "--out", tmp_path / "part", *args, "--batch-size", 1)
    assert r.exit_code == 130 and "1 of 3 cases" in r.stderr and "summary.h5" in r.stderr
    assert len(read_summary(tmp_path / "part" / "summary.h5")["case"]) == 1


def test_bad_dask_address_leaves_no_folder(tmp_path):
    pytest.importorskip("dask.distributed")
    r = invoke("sweep", SEED, "--out", tmp_path / "new", "--vary", VARY2[0], "--set",
               SHORT[0], "--dask", "nonsense")
    one_error_line(r, "--dask")
    assert not (tmp_path / "new").exists()


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                text = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            ppid = int(text.rsplit(")", 1)[1].split()[1])
            kids.setdefault(ppid, []).append(int(d))
    return kids


def _descendants(pid: int) -> set[int]:
    kids, out, todo = _children(), set(), [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkill_of_a_parallel_sweep_leaves_no_process(tmp_path):
    out = tmp_path / "o"
    code = "import sys; from flexsim.cli import main; sys.argv[0] = 'flexsim'; main()"
    args = ["sweep", str(SEED), "--out", str(out), "--vary", "input.maneuver_time=0.5:2:200",
            "--set", "simulation.duration=2", "--workers", "2", "--batch-size", "1",
            "--no-plots", "--json"]
    proc = subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    kids: set[int] = set()
    try:
        for _ in range(1200):                      # until the first batch has been written
            if (out / "summary.h5").exists() or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        kids = _descendants(proc.pid)
        assert len(kids) >= 2
        # a second sweep into the folder meanwhile is refused (the folder is locked)
        r = invoke("sweep", SEED, "--out", out, "--vary", VARY2[0], "--set", SHORT[0],
                   "--workers", 1, "--no-plots")
        one_error_line(r, "--out", "another sweep")
        kids |= _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        for _ in range(400):
            if not any(_alive(k) for k in kids):
                break
            time.sleep(0.05)
        assert not [k for k in kids if _alive(k)], "workers outlived the killed sweep"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for k in kids:
            if _alive(k):
                os.kill(k, signal.SIGKILL)


# ------------------------------------------------------------------------------- caps ---

@pytest.mark.parametrize("args, key", [
    (["--vary", "input.maneuver_time=0.5:2:100000000"], "input.maneuver_time"),
    (["--vary", "input.maneuver_time=0.5:2:20000", "--vary", "links.0.EI=500:900:20000"],
     "--vary"),
    (["--vary", "input.maneuver_time=0.5:2:2", "--random", "100000000"], "--random"),
])
def test_case_count_is_capped_before_any_work(tmp_path, args, key):
    r = invoke("sweep", SEED, "--out", tmp_path / "o", *args)
    one_error_line(r, key, "too many cases")
    assert not (tmp_path / "o").exists()


def test_alias_bomb_in_a_sweep_value_is_refused(tmp_path):
    # 10^5 numbers once expanded, written in 60 lines: the label and identity code must not
    # expand it (the scenario reader refuses bigger bombs itself)
    lines = ["  - &l0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, 5):
        lines.append(f"  - &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]")
    text = SEED.read_text() + "bomb:\n" + "\n".join(lines) + (
        "\nsweep:\n  vary:\n    initial.theta:\n      - [0.0]\n      - *l4\n")
    data_file = tmp_path / "bomb.yaml"
    data_file.write_text(text)
    r = invoke("sweep", data_file, "--out", tmp_path / "o", "--workers", 1)
    one_error_line(r, "initial.theta", "too large")
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------- messages ---

def test_messages_are_plain_and_unwrapped(tmp_path):
    r = invoke("run", tmp_path / "run:x:1.yaml")
    assert r.exit_code == 2 and "run:x:1.yaml" in r.stderr and "❌" not in r.stderr
    deep = tmp_path / ("long-folder-name-" * 6) / "out.h5"
    r = invoke("run", SEED, "--out", deep, *QUICK)
    assert r.exit_code == 0, r.output
    assert any(str(deep) in ln for ln in r.stdout.splitlines()), r.stdout
