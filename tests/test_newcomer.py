"""What a newcomer meets outside the command line: Gymnasium's env checker on a headless machine, and the
report's pictures and page (the gait strip shows the body, Fig. 4 starts with the baseline, the header names the
grid, the video is linked)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np


def test_gymnasium_env_checker_passes_headless():
    """check_env(env.unwrapped) renders every declared mode; without a display "human" (a window) is not one."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    code = ("import gymnasium as gym, exocrutch; from gymnasium.utils.env_checker import check_env; "
            "e = gym.make('ExoCrutch-v0'); check_env(e.unwrapped); print(e.unwrapped.metadata['render_modes'])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "['rgb_array', 'depth_array']"


def test_gait_strip_frames_are_cropped_to_the_body():
    from exocrutch.study.gait import BODY_MARGIN, body_crop

    sky = np.full((100, 200, 3), (100, 120, 150), np.uint8)
    a, b = sky.copy(), sky.copy()
    a[40:80, 90:100] = (220, 180, 150)  # the skin-coloured body, moving right between the frames
    b[40:80, 100:110] = (220, 180, 150)
    rows, cols = body_crop([a, b])
    pad = int(BODY_MARGIN * 39)
    assert (rows.start, rows.stop) == (40 - pad, 100)  # down to the floor
    assert (cols.start, cols.stop) == (90 - pad, 110 + pad)
    assert body_crop([sky]) == (slice(None), slice(None))


def test_fig4_panels_start_with_the_baseline(monkeypatch):
    from exocrutch.study import plots

    runs = [{"weight": w, "seed": 0, "dir": w} for w in (4e4, 0.0, 1e4)]
    monkeypatch.setattr(plots, "sweep_runs", lambda sweep_dir, weights=None: runs)
    monkeypatch.setattr(plots, "read_progress", lambda d: {"iteration": np.arange(3)})
    assert list(plots._grouped("sweep")) == [0.0, 1e4, 4e4]


def test_report_header_names_the_grid_and_links_the_video(tmp_path):
    from exocrutch.study.report import CSS, grid_text, video_links

    collected = {"runs": [{"weight": 4e4, "seed": 1}, {"weight": 0.0, "seed": 0}, {"weight": 0.0, "seed": 1}]}
    assert grid_text(collected) == "0, 40000 × 0, 1"  # a collected folder's manifest names no grid
    assert grid_text({"weights": [0.0], "seeds": [3], "runs": []}) == "0 × 3"
    assert video_links(tmp_path, tmp_path / "report.html") == []
    (tmp_path / "episode.mp4").write_bytes(b"")
    assert video_links(tmp_path, tmp_path / "html" / "report.html") == [
        "<p>Video of the policy walking: <a href='../episode.mp4'>episode.mp4</a>.</p>"]
    assert "table{display:block;max-width:100%;overflow-x:auto}" in CSS  # a wide table scrolls in its box


def test_building_the_model_gives_no_mujoco_deprecation_warning():
    """MuJoCo 4.2 warns when a model sets the deprecated compiler attribute settotalmass; the build does not."""
    code = "from exocrutch.model import build_model, total_mass; print(round(total_mass(build_model()), 3))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "deprecated" not in (r.stdout + r.stderr).lower() and float(r.stdout) > 50
