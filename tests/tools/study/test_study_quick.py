"""A --quick study into tmp_path: files and the results.json schema."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import pytest

from tests.helpers.cli import assert_input_in_out_refused, usage_error_lines
from tests.helpers.results_docs import check_output
from tools.common.records import RecordError, load
from tools.study import cli as study
from tools.study.records import StudyResults

RUN_KEYS = {
    "controller", "variant", "road", "mu0", "lambda0", "kappa", "tau_s", "timing",
    "stopping_distance_m", "stopping_time_s", "ise", "integral_torque_sq", "mean_torque_nm",
    "peak_torque_nm", "chattering", "lock_fraction", "limit_distance_m", "frames",
}  # fmt: skip
TIMING_KEYS = {"name", "period_s", "latency_s", "jitter_s", "drop_rate", "quantized"}


def test_quick_study(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "small.json"
    config.write_text(json.dumps({"roads": ["dry"], "core_timings": ["continuous", "can-10ms"],
                                  "ablation_timings": ["zoh-10ms", "zohq-10ms"]}))  # fmt: skip
    out = tmp_path / "out"
    argv = ["--quick", "--config", str(config), "--out", str(out), "--workers", "1"]
    assert study.main([*argv, "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err  # stderr is no terminal here: plain progress lines only
    assert "brake-study: 8/8 runs" in err
    doc = json.loads((out / "results.json").read_text())
    assert {"python", "numpy", "cantools", "python-can"} <= set(doc["versions"])
    assert isinstance(doc["seed"], int)
    assert len(doc["runs"]) == 8
    assert {r["tau_s"] for r in doc["runs"]} == {0.3}  # the paper's actuator
    assert doc["mechanism"]["wheel_speed_resolution_rad_s"] > 0
    for run in doc["runs"]:
        assert set(run) >= RUN_KEYS
        assert set(run["timing"]) >= TIMING_KEYS
        assert {"torque", "command"} == set(run["chattering"])
        assert {"torque", "command"} == set(run["chattering_steady"])
        assert run["stopping_distance_m"] >= run["limit_distance_m"]
        assert abs(run["impulse_residual"]) < 1e-3
    ablation = [r for r in doc["runs"] if r["group"] == "ablation"]
    assert len(ablation) == 4 and not any(r["frames"] for r in ablation)
    assert [r["timing"]["quantized"] for r in ablation].count(True) == 2
    can_runs = [r for r in doc["runs"] if r["timing"]["name"] == "can-10ms"]
    assert all(r["frames"]["sent"] > 0 and r["timing"]["quantized"] for r in can_runs)
    logs = sorted((out / "logs").glob("*.log"))
    assert logs and logs[0].read_text().startswith("(")
    text = (out / "report.md").read_text()
    assert "Table 3" in text and "chatter" in text and "sampling, quantisation, bus" in text
    # The file matches its schema and reads back as the records that wrote it, byte for byte.
    results = check_output("study", out / "results.json")
    assert isinstance(results, StudyResults) and len(results.runs) == 8
    # docs/RESULTS.md's "Reading a file" runs as shown, on this file.
    page = (Path(__file__).resolve().parents[3] / "docs" / "RESULTS.md").read_text()
    example = page.split("## Reading a file", 1)[1].split("```python\n", 1)[1].split("```")[0]
    scope: dict[str, object] = {}
    exec(example.replace('"out/study/results.json"', repr(str(out / "results.json"))), scope)
    assert scope["fastest"] in results.runs
    # A file edited by hand (or written by another version) is refused with where it is wrong.
    doc["runs"][1]["chattering_steady"]["torque"]["rms_hf_hann_nm"] = "0.1"
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(RecordError) as info:
        load(StudyResults, edited)
    assert "edited.json: StudyResults.runs[1].chattering_steady.torque.rms_hf_hann_nm: " in str(
        info.value
    ) and "expected a number, got '0.1'" in str(info.value)
    del doc["runs"][1]["chattering_steady"]
    edited.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(RecordError, match=r"runs\[1\]\.chattering_steady: missing"):
        load(StudyResults, edited)


def test_user_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"roads": ["mars"]}))
    assert study.main(["--config", str(bad), "--out", str(tmp_path / "o")]) == 1
    assert capsys.readouterr().err.startswith("brake-study: error: roads: unknown 'mars'")
    out = tmp_path / "rt"
    argv = ["--realtime", "-i", "virtual", "-c", "x", "--out", str(out)]
    assert "does not cross processes" in usage_error_lines(capsys, study.main, argv)[-1]
    assert not out.exists()


#: A config file's hostile values and the one line each is refused with, before any run.
#: Each is one line naming its key, before any run and before the output directory is made:
#: a seed that is no integer (a list, NaN, text, a float, a boolean: never truncated in
#: silence), a tau_s or lambda0 that is not finite and positive, a tau_s below the plant's
#: step, a lambda0 outside (0, 1) (a tyre with its optimum outside the slip range).
BAD_CONFIG_VALUES = [
    ({"seed": [1]}, "seed: expected an integer, got [1]"),
    ({"seed": math.nan}, "seed: expected an integer, got nan"),
    ({"seed": "abc"}, "seed: expected an integer, got 'abc'"),
    ({"seed": 1e300}, "seed: expected an integer, got 1e+300"),
    ({"seed": True}, "seed: expected an integer, got True"),
    ({"tau_s": [math.inf]}, "tau_s: expected a list of finite positive numbers"),
    ({"lambda0": [math.inf]}, "lambda0: expected a list of finite positive numbers"),
    ({"tau_s": [1e-320]}, "tau_s must be a finite number >= the plant's step 0.001 s, got 1e-320"),
    (
        {"sensitivity_tau_s": [1e-320]},  # the key that gave the field its value is named
        "sensitivity_tau_s: tau_s must be a finite number >= the plant's step 0.001 s, got 1e-320",
    ),
    ({"lambda0": [5]}, "lambda0 must be in (0, 1), got 5.0"),  # no --quick run uses it
]


@pytest.mark.parametrize(("config", "message"), BAD_CONFIG_VALUES)
def test_a_bad_config_value_is_one_line_naming_it_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], config: dict[str, object], message: str
) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(config), encoding="utf-8")  # NaN, Infinity: Python's JSON
    out = tmp_path / "o"
    assert study.main(["--quick", "--config", str(path), "--out", str(out)]) == 1
    assert capsys.readouterr().err == f"brake-study: error: {message}\n"
    assert not out.exists()


def test_a_config_file_where_the_results_go_is_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Refused before any run: results.json must never replace the config file it is run from.
    assert_input_in_out_refused(
        capsys,
        study.main,
        ["--quick"],
        prog="brake-study",
        flag="--config",
        out=tmp_path / "o",
        content='{"roads": ["dry"]}\n',
    )


def test_an_output_directory_that_cannot_be_made_is_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert study.main(["--quick", "--out", str(blocker / "study")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"brake-study: error: --out {blocker / 'study'}: {blocker} is not a directory"]


def test_an_output_directory_that_fails_only_when_made_is_one_line_with_the_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--out /proc/x`` as root passes the permission check and fails in mkdir (ENOENT)."""
    target = tmp_path / "x"
    real_mkdir = Path.mkdir

    def mkdir(self: Path, mode: int = 0o777, parents: bool = False, exist_ok: bool = False) -> None:
        if self == target:
            raise FileNotFoundError(2, "No such file or directory", str(self))
        real_mkdir(self, mode, parents, exist_ok)

    monkeypatch.setattr(Path, "mkdir", mkdir)
    assert study.main(["--quick", "--out", str(target), "--workers", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    why = "cannot create it (No such file or directory)"
    assert err == [f"brake-study: error: --out {target}: {why}"]


@pytest.mark.parametrize("name", ["results.json", "report.md"])
def test_a_fifo_at_an_output_file_is_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    # Both are replaced whole: a FIFO there would be removed, not written into.
    os.mkfifo(tmp_path / name)
    assert study.main(["--quick", "--out", str(tmp_path), "--workers", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"brake-study: error: --out {tmp_path / name}: not a regular file")
    assert stat.S_ISFIFO(os.lstat(tmp_path / name).st_mode)


def test_an_output_file_in_the_way_is_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "results.json").mkdir()
    assert study.main(["--quick", "--out", str(tmp_path), "--workers", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"brake-study: error: --out {tmp_path / 'results.json'}: is a directory"]
