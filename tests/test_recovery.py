"""The crutch load during a recovery (exocrutch.study.recovery, ``exocrutch recovery``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from exocrutch.study.recovery import UNKICKED, Timing, kick_world, load_json, recovery

RUN = Path(__file__).parents[1] / "results" / "gait_frontal" / "runs" / "w40000-s0"
#: short windows: 150 control steps per episode
SHORT = Timing(at=1.0, before=0.5, after=0.3, record=0.5)


def _copy_run(dest: Path) -> Path:
    dest.mkdir(parents=True)
    for name in ("config.yaml", "policy.pt"):
        shutil.copy(RUN / name, dest / name)
    return dest


@pytest.fixture(scope="module")
def zero_kick(tmp_path_factory):
    run = _copy_run(tmp_path_factory.mktemp("recovery") / "w40000-s0")
    return run, recovery([run], speed=0.0, directions=["left"], episodes=1, timing=SHORT, jobs=1, progress=False)


def test_a_zero_speed_kick_leaves_the_loads_of_the_unkicked_episode(zero_kick):
    run, res = zero_kick
    saved = load_json(run / "recovery.json")
    load = saved["series"]["load"]
    assert load["left"].shape == (1, 100) and np.isfinite(load[UNKICKED]).all()  # 0.5 s before, 0.5 s after
    np.testing.assert_array_equal(load["left"], load[UNKICKED])
    s = saved["summary"]
    assert s["left"]["extra_after_mean"] == 0.0 and s["left"]["extra_after_peak"] == 0.0
    assert s["left"]["after_peak"] >= s["left"]["after_mean"] > 0


def test_the_run_json_and_the_group_table_and_picture_are_written(zero_kick):
    run, res = zero_kick
    assert sorted(p.name for p in run.iterdir() if p.name.startswith("recovery")) == \
        ["recovery.json", "recovery.md", "recovery.png"]
    md = (run / "recovery.md").read_text()
    assert "0 m/s kick at 1 s" in md and "| w = 40000, 1 seed | left | 1/1 (1/1) |" in md
    assert (run / "recovery.png").read_bytes()[:4] == b"\x89PNG"


def test_the_kick_is_the_stress_suites_at_the_given_step():
    world = kick_world("left", 0.3, 300, 0.01)
    (kick,) = world.kicks
    assert kick.step == 300 and abs(kick.vx) < 1e-12 and kick.vy == pytest.approx(0.3)
    assert kick_world("back", 0.2, 5, 0.01).kicks[0].vx == pytest.approx(-0.2)


def _cli(args, capsys):
    from exocrutch.cli import main

    with pytest.raises(SystemExit) as e:
        main(["recovery", *args])
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


@pytest.mark.parametrize("args, word", [
    (["--speed", "-0.3"], "-0.3"),
    (["--speed", "nan"], "nan"),
    (["--directions", "left,up"], "up"),
    (["--episodes", "0"], "episodes"),
    (["--at", "0.2"], "--at"),
    (["MISSING"], "MISSING"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(args, word, capsys, tmp_path):
    run = _copy_run(tmp_path / "run")
    args = [str(tmp_path / a) if a == "MISSING" else a for a in args]
    code, out, err = _cli([str(run), *args, "--out", str(tmp_path / "out")], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and word in lines[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"] and len(list(run.iterdir())) == 2


def test_several_targets_need_an_out_folder(capsys, tmp_path):
    a, b = _copy_run(tmp_path / "a"), _copy_run(tmp_path / "b")
    code, out, err = _cli([str(a), str(b)], capsys)
    assert code == 2 and "--out" in err and len(err.strip().splitlines()) == 1
