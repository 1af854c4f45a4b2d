"""A corpus of careless input through every subcommand: files and arguments.

Each case must end with exit code 2, exactly one line on stderr naming the problem, no
traceback, and nothing written (the working folder is compared before and after).  Most cases
run in this process through :func:`hydro_iso.cli.main` (a subprocess costs ~0.5 s); a few run
as real ``hydro-iso`` processes.  No case starts a ROS node: every check happens before.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hydro_iso.cli import main

DATA = Path(__file__).resolve().parents[1] / "data"
RECORDED = DATA / "recorded" / "case2_lockstep"
TALKER_DB3 = DATA / "interop" / "sqlite3" / "talker"

# name -> file content (bytes); written into the working folder by the fixture
FILES: dict[str, bytes] = {
    "binary.yaml": bytes(range(256)) * 8,
    "random.bin": bytes((i * 7919 + 13) % 256 for i in range(3000)),
    "empty.yaml": b"",
    "list.yaml": b"- 1\n- 2\n",
    "text.yaml": b"just some words\n",
    "broken.yaml": b"a: [1, 2\nb: }\n",
    "case_string_number.yaml": b'duration_s: "three"\ncomponents: []\n',
    "case_typo.yaml": b"duraton_s: 2.0\ncomponents: []\n",
    "case_nan_freq.yaml":
        b"components:\n  - {type: sine, amplitude_m: 1.0e-6, frequency_hz: .nan}\n",
    "case_700hz.yaml": b"components:\n  - {type: sine, amplitude_m: 1.0e-6, frequency_hz: 700}\n",
    "case_steady_after_end.yaml": b"duration_s: 2.0\nsteady_start_s: 5.0\ncomponents: []\n",
    "case_component_typo.yaml":
        b"components:\n  - {type: sine, amplitude_m: 1.0e-6, freq_hz: 10}\n",
    "case_type_typo.yaml":
        b"components:\n  - {type: sin, amplitude_m: 1.0e-6, frequency_hz: 10}\n",
    "case_band.yaml":
        b"components:\n  - {type: random, max_amplitude_m: 1.0e-6, band_hz: [10, 5]}\n",
    "case_huge_amplitude.yaml":
        b"components:\n  - {type: sine, amplitude_m: 10.0, frequency_hz: 5}\n",
    "case_missing_key.yaml": b"components:\n  - {type: chirp, amplitude_m: 1.0e-6}\n",
    "case_bool.yaml": b"duration_s: true\ncomponents: []\n",
    "ctrl_typo.yaml": b"controller:\n  ros__parameters:\n    kpp: 0.3\n",
    "ctrl_section_typo.yaml": b"controler:\n  ros__parameters:\n    kp: 0.3\n",
    "ctrl_string.yaml": b'controller:\n  ros__parameters:\n    kp: "abc"\n',
    "ctrl_nan.yaml": b"controller:\n  ros__parameters:\n    kp: .nan\n",
    "ctrl_no_params.yaml": b"controller:\n  ros_parameters:\n    kp: 0.3\n",
    "config_typo.yaml": b"plant:\n  ros__parameters:\n    mass: 3.0\n",
    "fake.mcap": bytes(range(256)) * 4,
    "fake.db3": bytes(range(256)) * 16,
}
BAD_CASES = ["binary.yaml", "random.bin", "empty.yaml", "list.yaml", "text.yaml",
             "broken.yaml", *(f for f in FILES if f.startswith("case_"))]
BAD_CONTROLLERS = ["binary.yaml", "empty.yaml", "text.yaml", "broken.yaml",
                   *(f for f in FILES if f.startswith("ctrl_"))]
BAD_CONFIGS = ["binary.yaml", "random.bin", "list.yaml", "config_typo.yaml",
               "case_typo.yaml", "ctrl_section_typo.yaml"]

# (argv, words the one-line message must contain); {w} is the working folder
CORPUS: list[tuple[list[str], str]] = [
    *[(["simulate", f], f) for f in BAD_CASES],
    *[(["run", f], f) for f in BAD_CASES],
    *[(["simulate", "case1", "--controller", f], f) for f in BAD_CONTROLLERS],
    *[(["transmissibility", "--controller", f], f) for f in BAD_CONTROLLERS],
    *[(["simulate", "case1", "--config", f], f) for f in BAD_CONFIGS],
    *[(["transmissibility", "--config", f], f) for f in BAD_CONFIGS],
    (["simulate", "case_typo.yaml"], "did you mean 'duration_s'"),
    (["simulate", "case_700hz.yaml"], "not below the Nyquist frequency 500 Hz"),
    (["simulate", "case_nan_freq.yaml"], "frequency_hz = nan is not finite"),
    (["simulate", "case_steady_after_end.yaml"], "steady_start_s = 5 s is not before the end"),
    (["simulate", "case1", "--controller", "ctrl_typo.yaml"], "did you mean 'kp'"),
    (["simulate", "case1", "--controller", "ctrl_section_typo.yaml"],
     "did you mean 'controller'"),
    (["simulate", "binary.yaml"], "not a YAML text file"),
    *[(["simulate", "case1", "--duration", d], "--duration") for d in
      ("-1", "0", "1e-4", "nan", "inf", "1e9", "1e5", "abc")],
    *[(["simulate", "case1", "--rate", r], "--rate") for r in ("0", "-5", "nan", "inf", "1e9")],
    (["simulate", "case1", "--plot", "/proc/nope/x.png"], "--plot"),
    (["simulate", "case1", "--plot", "{w}"], "is a folder"),
    (["simulate", "case1", "--plant", "wooden"], "invalid choice"),
    (["transmissibility", "--rate", "0"], "--rate"),
    (["transmissibility", "--plot", "/proc/x.png"], "not writable"),
    *[(["run", "case2", "--duration", d], "--duration") for d in
      ("nan", "inf", "1e9", "1e5", "-1", "1e-4")],
    *[(["run", "case2", "--rate", r], "--rate") for r in ("0", "nan", "-1")],
    *[(["run", "case2", "--rt-priority", p], "--rt-priority") for p in ("1000", "-5", "x")],
    (["run", "case2", "--record", "full_dir"], "already exists and is not empty"),
    (["run", "case2", "--record", "a_file"], "exists and is not a folder"),
    (["run", "case2", "--record", "/proc/foo", "--json"], "not writable"),
    (["run", "case2", "--ground-bag", "no_such_bag"], "--ground-bag"),
    (["run", "case2", "--mode", "fast"], "invalid choice"),
    (["analyze", "no_such_bag"], "no such file"),
    (["analyze", "fake.mcap"], "fake.mcap"),
    (["analyze", "random.bin"], "not a bag"),
    (["analyze", "empty_dir"], "not a bag"),
    (["analyze", str(TALKER_DB3)], "required topic /sim/ground"),
    (["analyze", str(RECORDED), "--nperseg", "0"], "--nperseg"),
    *[(["analyze", str(RECORDED), "--freqs", f], "Nyquist frequency 500 Hz")
      for f in ("600", "1e6")],
    (["analyze", str(RECORDED), "--freqs", "nan"], "--freqs = nan"),
    (["analyze", str(RECORDED), "--freqs", "-5"], "--freqs"),
    (["analyze", str(RECORDED), "--t-start", "-1"], "--t-start"),
    (["analyze", str(RECORDED), "--t-start", "1e9"], "fewer than 16 samples"),
    (["analyze", str(RECORDED), "--stroke-limit", "0"], "--stroke-limit"),
    (["analyze", str(RECORDED), "--json", "--nperseg", "1"], "--nperseg"),
    (["plot", str(RECORDED), "--out", "/proc/x"], "not writable"),
    (["plot", str(RECORDED), "--out", "a_file"], "exists and is not a folder"),
    (["plot", "no_such_bag", "--out", "plots"], "no such file"),
    (["plot", str(RECORDED), "--out", "plots", "--t-start", "nan"], "--t-start"),
    (["bag", "info", "no_such_bag"], "no such file"),
    (["bag", "info", "fake.mcap"], "fake.mcap"),
    (["bag", "info", "empty_dir"], "not a bag"),
    (["bag", "info", "bad_meta"], "metadata.yaml"),
    (["bag", "info", "fake.db3"], "not a readable SQLite3 database"),
    (["bag", "info", "other.db3"], "not a rosbag2 SQLite3 file"),
    (["analyze", "fake.db3"], "fake.db3"),
    (["play", "other.db3"], "not a rosbag2 SQLite3 file"),
    (["bag", "info", "--json", "no_such_bag"], "no such file"),
    (["bag", "recover", "no_such_bag"], "no_such_bag"),
    (["bag", "frobnicate", "x"], "invalid choice"),
    (["play", "no_such_bag"], "no such file"),
    (["play", str(RECORDED), "--remap", "/sim/ground:=/a//b"], "not a valid ROS 2 topic"),
    (["play", str(RECORDED), "--remap", "/sim/ground:=/ground imu"], "not a valid ROS 2"),
    (["play", str(RECORDED), "--remap", "nodelimiter"], "FROM:=TO"),
    *[(["play", str(RECORDED), "--rate", r], "--rate") for r in ("0", "nan", "-1")],
    (["play", str(RECORDED), "--start-offset", "-1"], "--start-offset"),
    (["play", str(RECORDED), "--topics", "/not_in_bag"], "/not_in_bag"),
    (["record", "new_bag", "--regex", "("], "not a regular expression"),
    (["record", "new_bag", "--exclude", "[a-"], "not a regular expression"),
    (["record", "new_bag", "--topics", "/a b"], "not a valid ROS 2 topic name"),
    (["record", "new_bag", "--flush-interval", "0"], "--flush-interval"),
    (["record", "new_bag", "--flush-interval", "nan"], "--flush-interval"),
    (["record", "new_bag", "--depth", "0"], "--depth"),
    (["record", "new_bag", "--max-bag-size", "-1"], "--max-bag-size"),
    (["record", "full_dir"], "already exists and is not empty"),
    (["record", "/proc/new_bag"], "not writable"),
    (["paper", "--out", "/proc/paper"], "not writable"),
    (["paper", "--out", "a_file"], "exists and is not a folder"),
    (["faults", "--only", "no_such_scenario"], "unknown scenario"),
    (["bench", "--seconds", "0"], "--seconds"),
    (["no_such_command"], "invalid choice"),
]


@pytest.fixture
def work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working folder with the corpus files, as the current directory."""
    for name, content in FILES.items():
        (tmp_path / name).write_bytes(content)
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "full_dir").mkdir()
    (tmp_path / "full_dir" / "keep.txt").write_text("mine\n")
    (tmp_path / "a_file").write_text("mine\n")
    bad = tmp_path / "bad_meta"
    bad.mkdir()
    shutil.copy(next(RECORDED.glob("*.mcap")), bad)
    (bad / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [\n")
    import sqlite3

    con = sqlite3.connect(tmp_path / "other.db3")  # a database, not a bag
    con.execute("CREATE TABLE things (a INTEGER)")
    con.commit()
    con.close()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ROS_DOMAIN_ID", "59")  # never used: no case gets as far as ROS
    return tmp_path


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in root.rglob("*")}


def run_main(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse
        return int(exc.code or 0)


def check_one_line(err: str, words: str, argv: list[str]) -> None:
    assert err.endswith("\n") and err.count("\n") == 1, f"{argv}: not one line:\n{err}"
    assert "Traceback" not in err, argv
    assert words in err, f"{argv}: {words!r} not in {err!r}"


@pytest.mark.parametrize(("argv", "words"), CORPUS,
                         ids=[" ".join(a)[:60] for a, _ in CORPUS])
def test_bad_input_one_line_rc2_nothing_written(
        work: Path, capsys: pytest.CaptureFixture[str], argv: list[str], words: str) -> None:
    argv = [a.replace("{w}", str(work)) for a in argv]
    before = snapshot(work)
    rc = run_main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, f"{argv}: rc {rc}\n{out}\n{err}"
    check_one_line(err, words, argv)
    if out:  # analyze/plot --json say {"error": ...}; nothing else may reach stdout
        assert "--json" in argv, f"{argv}: stdout {out!r}"
        json.loads(out)
    assert snapshot(work) == before, f"{argv} wrote into the working folder"
    assert not Path("/proc/foo").exists()


@pytest.mark.parametrize("argv", [
    ["simulate", "binary.yaml"],
    ["run", "case2", "--duration", "1e5"],
    ["record", "new_bag", "--regex", "("],
    ["play", str(RECORDED), "--remap", "/sim/ground:=/a//b"],
    ["simulate", "case1", "--duration", "abc"],
], ids=["binary-case", "run-1e5", "record-regex", "play-remap", "argparse"])
def test_real_processes_one_line_rc2(work: Path, argv: list[str]) -> None:
    exe = Path(sys.executable).with_name("hydro-iso")
    before = snapshot(work)
    proc = subprocess.run([str(exe), *argv], capture_output=True, text=True, timeout=60,
                          cwd=work, env={**os.environ, "ROS_DOMAIN_ID": "59"})
    assert proc.returncode == 2, proc
    check_one_line(proc.stderr, argv[0] if argv[0] != "simulate" else "hydro-iso", argv)
    assert proc.stdout == ""
    assert snapshot(work) == before


def test_yaml_exponent_without_sign_is_a_number(work: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # PyYAML reads 1.0e1 as the string "1.0e1" (YAML 1.1); yaml-cpp and rcl as 10.0
    (work / "exp.yaml").write_text(
        "duration_s: 2.0e0\ncomponents:\n  - {type: sine, amplitude_m: 1.0e-6, "
        "frequency_hz: 1e1}\n")
    assert main(["simulate", "exp.yaml", "--json", "--plant", "linear"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["duration_s"] == 2.0 and res["case"] == "exp"


def test_bug_stays_a_traceback(work: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A programming error is not swallowed as a user error: it propagates (traceback)."""
    import hydro_iso.core.loop as loop

    def broken(*_a: object, **_k: object) -> None:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(loop, "simulate", broken)
    with pytest.raises(ZeroDivisionError):
        main(["simulate", "case1", "--duration", "0.1"])
