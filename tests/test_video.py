"""Video of a run (CPU, one small world, a few control steps): frame counts and sizes read back, geometry against
closed forms, bad paths refused before any simulation."""

import dataclasses
import math
import re
import subprocess

import matplotlib
import numpy as np
import pytest
import torch
from matplotlib.animation import FFMpegWriter
from PIL import Image
from small import SMALL

from warpbiped.cli import main
from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.frontends.evaluate import reference_env_config
from warpbiped.frontends.video import VideoRecorder, box_corners, check_video_path, side_sections

STEPS = 6
"""Control steps recorded after the reset (7 calls of record_frame, then one with world 0 inactive)."""


@dataclasses.dataclass
class Run:
    env: BipedEnv
    side: str
    """GIF at 25 fps (every 2nd call), 320 x 240 px."""
    both: str
    """GIF of the side and 3/4 views at 50 fps (every call), 400 x 200 px."""
    mp4: str | None
    """MP4 at 25 fps, 320 x 240 px, if ffmpeg is installed."""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("video")
    env = BipedEnv(1, "cpu", reference_env_config(EnvConfig(soil="soft", terrain=SMALL)))
    env.reset()
    zeros = torch.zeros(env.num_worlds, env.action_dim)
    side, both, mp4 = str(folder / "side.gif"), str(folder / "sub" / "both.gif"), str(folder / "walk.mp4")
    recorders = [
        VideoRecorder(side, env, fps=25, size=(320, 240), title="reference"),
        VideoRecorder(both, env, fps=50, view="side+3d", size=(400, 200)),
    ]
    if FFMpegWriter.isAvailable():
        recorders.append(VideoRecorder(mp4, env, fps=25, size=(320, 240)))
    for call in range(STEPS + 1):
        if call:
            env.step(zeros)
        for recorder in recorders:
            recorder.record_frame(np.array([True]))
    env.step(zeros)
    for recorder in recorders:
        recorder.record_frame(np.array([False]))  # world 0's episode ended: nothing more is recorded
        recorder.record_frame()
        recorder.close()
    return Run(env, side, both, mp4 if FFMpegWriter.isAvailable() else None)


def frames_of(path):
    with Image.open(path) as image:
        return image.n_frames, image.size, image.info["duration"]


def test_gif_frame_count_size_and_rate(run):
    assert frames_of(run.side) == (math.ceil((STEPS + 1) / 2), (320, 240), 40)
    assert frames_of(run.both) == (STEPS + 1, (400, 200), 20)


def test_gif_frames_show_the_robot_moving(run):
    """Consecutive frames differ (the time stamp, the robot), and the feet's colours are drawn."""
    with Image.open(run.side) as image:
        pictures = []
        for k in range(image.n_frames):
            image.seek(k)
            pictures.append(np.asarray(image.convert("RGB"), dtype=np.int16))
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(pictures, pictures[1:]))
    blue = np.array(matplotlib.colors.to_rgb("tab:blue")) * 255
    assert (np.abs(pictures[-1] - blue).sum(axis=-1) < 30).sum() > 20


@pytest.mark.skipif(not FFMpegWriter.isAvailable(), reason="no ffmpeg binary")
def test_mp4_frame_count_and_size(run):
    """ffmpeg decodes the file: its frame count and the stream's size."""
    log = subprocess.run(
        [FFMpegWriter.bin_path(), "-i", run.mp4, "-f", "null", "-"], capture_output=True, text=True
    ).stderr
    assert int(re.findall(r"frame=\s*(\d+)", log)[-1]) == math.ceil((STEPS + 1) / 2)
    assert re.search(r"Video: h264.* 320x240", log)


def test_box_corners_and_side_section_closed_form():
    """A box of half extents (a, b, c) on a body at p pitched by theta about y, shape offset d along the body's x."""
    a, b, c, theta, d = 0.1, 0.05, 0.2, 0.3, 0.02
    p = np.array([1.0, 0.5, 0.4])
    body_q = np.array([[*p, 0.0, math.sin(theta / 2), 0.0, math.cos(theta / 2)]])
    shape_transform = np.array([[d, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])
    corners = box_corners(body_q, np.array([0]), shape_transform, np.array([[a, b, c]]), np.array([0]))
    rotation = np.array([[math.cos(theta), 0, math.sin(theta)], [0, 1, 0], [-math.sin(theta), 0, math.cos(theta)]])
    for k, (sx, sy, sz) in enumerate([(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]):
        expected = p + rotation @ np.array([d + sx * a, sy * b, sz * c])
        assert corners[0, k] == pytest.approx(expected, abs=1e-12)
    section = side_sections(corners)[0]  # (4, 2): x-z corners of the central section, in order around it
    local = np.array([[-a, -c], [a, -c], [a, c], [-a, c]]) + [d, 0.0]
    expected = p[[0, 2]] + local @ rotation[np.ix_([0, 2], [0, 2])].T
    assert section == pytest.approx(expected, abs=1e-12)


def test_bad_paths_views_sizes_and_rates_raise(run, tmp_path, monkeypatch):
    env = run.env
    with pytest.raises(ValueError, match="walk.avi"):
        VideoRecorder(tmp_path / "walk.avi", env)
    with pytest.raises(ValueError, match="view"):
        VideoRecorder(tmp_path / "walk.gif", env, view="top")
    with pytest.raises(ValueError, match="size"):
        VideoRecorder(tmp_path / "walk.gif", env, size=(100, 240))
    with pytest.raises(ValueError, match="fps"):
        VideoRecorder(tmp_path / "walk.gif", env, fps=30)
    monkeypatch.setitem(matplotlib.rcParams, "animation.ffmpeg_path", str(tmp_path / "no-ffmpeg"))
    with pytest.raises(ValueError, match=r"walk\.mp4.*ffmpeg.*\.gif"):
        check_video_path(tmp_path / "walk.mp4")
    assert not any(tmp_path.iterdir())
    (tmp_path / "walk.gif").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        VideoRecorder(tmp_path / "walk.gif", env)


def test_eval_writes_the_video_and_the_usd_file(tmp_path, capsys):
    """`warpbiped eval --video --usd`: both recorders see every control step (0.2 s: 11 calls; the last one ends the
    episode at its time limit, so world 0 already shows its next episode: the video stops before it)."""
    video, usd = tmp_path / "walk.gif", tmp_path / "walk.usdc"
    args = ["eval", "--episodes", "1", "--seconds", "0.2", "--device", "cpu", "--out", str(tmp_path / "eval")]
    assert main([*args, "--video", str(video), "--video-fps", "25", "--usd", str(usd)]) == 0
    out = capsys.readouterr().out
    assert f"wrote {usd} (11 frames)" in out and f"wrote {video} (5 frames)" in out
    assert frames_of(video) == (5, (640, 480), 40)


@pytest.mark.parametrize(
    "flags", [["--video", "walk.avi"], ["--video", "walk.mp4"], ["--video", "walk.gif", "--video-view", "top"]]
)
def test_eval_refuses_a_bad_video_before_building_the_env(tmp_path, monkeypatch, capsys, flags):
    """A bad extension, an .mp4 without ffmpeg or a bad view: exit status 2, no env built, nothing written."""
    monkeypatch.setitem(matplotlib.rcParams, "animation.ffmpeg_path", str(tmp_path / "no-ffmpeg"))
    monkeypatch.setattr("warpbiped.env.BipedEnv", lambda *a, **k: pytest.fail("the env was built"))
    flags = [str(tmp_path / f) if f.startswith("walk") else f for f in flags]
    assert main(["eval", "--episodes", "1", "--device", "cpu", "--out", str(tmp_path / "eval"), *flags]) == 2
    assert flags[-1] in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
