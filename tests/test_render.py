"""Headless video rendering (fjr_mujoco.render): EGL off-screen frames, PyAV encoding, ghost, overlay, errors.

Frames are kept small (160 x 120 px, 10 fps) so the whole file runs in a few seconds on Mesa's software EGL.
Geometry of the single-link scene seen by its 'front' camera (y = -2.6 m, fovy 45 deg): the visible height at
the arm is 2 * 2.6 * tan(22.5 deg) = 2.15 m, so at 120 px rows (160 px wide) one pixel is about 1.8 cm; the
link (a 0.5 m capsule of radius 3 cm with a 6 cm sphere at its tip) covers roughly 28 x 3.4 px plus a disc
of radius 3.4 px, i.e. about 130 px.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

av = pytest.importorskip("av")

from fjr_mujoco.controllers import DSCController  # noqa: E402
from fjr_mujoco.errors import ConfigError, FjrError, RenderError  # noqa: E402
from fjr_mujoco.paper import paper_bounds, paper_case  # noqa: E402
from fjr_mujoco.reference import Sinusoid  # noqa: E402
from fjr_mujoco.render import ReplayRenderer, make_renderer, render, render_side_by_side  # noqa: E402
from fjr_mujoco.result import Result  # noqa: E402
from fjr_mujoco.robot import MODELS_DIR, load_robot  # noqa: E402
from fjr_mujoco.simulate import simulate  # noqa: E402

W, H, FPS = 160, 120, 10
REPO = Path(__file__).resolve().parents[1]


def _decode(path: Path) -> tuple[list[np.ndarray], str]:
    with av.open(str(path)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        return frames, c.streams.video[0].codec_context.name


def _changed(a: np.ndarray, b: np.ndarray, level: int) -> int:
    """Number of pixels whose largest channel difference exceeds ``level`` (of 255)."""
    return int(np.sum(np.abs(a.astype(int) - b.astype(int)).max(axis=2) > level))


@pytest.fixture(scope="module")
def case_a():
    pc = paper_case("a")
    result = simulate(pc.robot, DSCController(1, paper_bounds("a")), Sinusoid(1), duration=1.0)
    assert not result.diverged
    return pc.robot, result


def _reference_result(offset: float, duration: float = 1.0) -> Result:
    """A made-up run on the reference (q1 = q2 = qd + offset), for ghost tests independent of control."""
    t = np.arange(0.0, duration, 1e-3)
    ref = Sinusoid(1)
    qd = np.array([ref(x).qd for x in t])
    return Result(t, {"q1": qd + offset, "q2": qd + offset, "qd": qd, "u": np.zeros_like(qd)}, {"dt": 1e-3})


def test_video_of_a_short_run(case_a, tmp_path):
    robot, result = case_a
    q1_before = result["q1"].copy()
    offwidth = robot.model.vis.global_.offwidth
    path = render(result, robot, tmp_path / "a.mp4", fps=FPS, width=W, height=H)
    frames, codec = _decode(path)
    assert codec == "h264"  # PyAV's wheels ship libx264
    # 1 s at 10 fps: exactly round(duration * fps) = 10 frames (duration = 1000 steps of 1 ms)
    assert len(frames) == round(1.0 * FPS)
    assert all(f.shape == (H, W, 3) for f in frames)
    # not blank: the sky gradient, checker floor and arm give a pixel std of ~30 levels; a blank (single
    # colour) frame has std ~0 (plus a level or two of H.264 noise). 10 levels separates the two.
    assert min(float(f.std()) for f in frames) > 10.0
    # the arm moves: qd goes from 0 to 0.5 sin(0.5) = 0.24 rad, the tip moves 0.12 m ~ 6-7 px, so first and
    # last frames differ strongly (> 40 levels) on tens of pixels below the overlay (top 30% masked, the
    # overlay's time text changes too). H.264 at crf 20 changes static pixels by a few levels only.
    rows = slice(int(0.3 * H), H)
    assert _changed(frames[0][rows], frames[-1][rows], 40) > 15
    # rendering is a pure function of the result: nothing written back into it or into the robot's model
    np.testing.assert_array_equal(result["q1"], q1_before)
    assert robot.model.vis.global_.offwidth == offwidth


def test_ghost_visible_only_off_the_reference():
    robot = paper_case("a").robot

    def frame(offset, ghost):
        with ReplayRenderer(_reference_result(offset), robot, width=W, height=H, ghost=ghost,
                            overlay=False) as rr:
            return rr.frame(0.5)

    # 1 rad off: the ghost link (~130 px, see the module docstring) stands apart from the arm; alpha 0.3 of
    # a light green over the dark background changes those pixels by ~50-150 levels. Measured: ~110 px > 10.
    assert _changed(frame(1.0, True), frame(1.0, False), 10) > 50
    # on the reference the shrunken ghost lies inside the opaque arm and is hidden by it; measured 0 px.
    # A ghost drawn over the arm would change its ~130 px; 5 px leaves room for edge anti-aliasing.
    assert _changed(frame(0.0, True), frame(0.0, False), 10) <= 5


def test_overlay_is_burned_in():
    robot = paper_case("a").robot
    with ReplayRenderer(_reference_result(0.0), robot, width=W, height=H, ghost=False, overlay=True) as a, \
         ReplayRenderer(_reference_result(0.0), robot, width=W, height=H, ghost=False, overlay=False) as b:
        fa, fb = a.frame(0.5), b.frame(0.5)
    corner = (slice(0, H // 5), slice(0, W // 3))
    # three lines of white text on a dark box in the top-left corner: many pixels there change by far more
    # than any rendering noise (the two renders are otherwise identical: 0 px differ outside the overlay)
    assert _changed(fa[corner], fb[corner], 60) > 50
    assert _changed(fa[H // 2:], fb[H // 2:], 0) == 0


def test_side_by_side_spans_the_longest_run(case_a, tmp_path):
    robot, result = case_a
    keep = 500  # a run cut at 0.5 s, as a diverged run would be
    short = Result(result.time[:keep], {k: v[:keep] for k, v in result.signals.items()},
                   dict(result.meta, divergence={"time": 0.5, "signal": "u", "reason": "test"}))
    path = render_side_by_side([("a", result, robot), ("cut", short, robot)], tmp_path / "ab.mp4",
                               fps=FPS, width=W, height=H)
    frames, _ = _decode(path)
    assert len(frames) == round(1.0 * FPS)  # the longer run's 1 s
    assert frames[0].shape == (H, 2 * W, 3)
    # the cut panel holds its last state: its last two frames (0.8, 0.9 s) match up to codec noise
    # (< 1% of the panel's pixels change by more than 40 levels; measured 0), the arm moving 1 px would
    # already change more pixels than the ghost-free codec noise does
    right = (slice(int(0.3 * H), H), slice(W, 2 * W))
    assert _changed(frames[-2][right], frames[-1][right], 40) < 0.01 * W * H


def test_free_camera_when_the_model_has_no_front_camera():
    robot = load_robot(MODELS_DIR / "single_link" / "single_link.xml")  # the robot file alone: no camera
    assert mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_CAMERA, "front") == -1
    with ReplayRenderer(_reference_result(0.0), robot, width=W, height=H, overlay=False) as rr:
        img = rr.frame(0.0)
    # the free camera frames model.stat: the arm is in view; the scene has no floor or skybox here, so the
    # arm's ~130+ px of colour on the black background are what make the image non-blank
    coloured = int(np.sum(img.max(axis=2) > 40))
    assert coloured > 50


def test_unknown_camera_lists_the_cameras(case_a, tmp_path):
    robot, result = case_a
    with pytest.raises(ConfigError, match=r"camera 'nope' is not in the model; cameras: front"):
        render(result, robot, tmp_path / "x.mp4", fps=FPS, width=W, height=H, camera="nope")
    with pytest.raises(ConfigError, match="even whole number"):
        render(result, robot, tmp_path / "x.mp4", fps=FPS, width=W + 1, height=H)
    assert not (tmp_path / "x.mp4").exists()


def test_no_opengl_backend_gives_a_helpful_error(monkeypatch):
    def no_gl(*args, **kwargs):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded into this process")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    with pytest.raises(RenderError) as info:
        make_renderer(paper_case("a").robot.model, W, H)
    msg = str(info.value)
    assert isinstance(info.value, FjrError) and isinstance(info.value, RuntimeError)
    for needle in ("MUJOCO_GL=egl", "MUJOCO_GL=osmesa", "MUJOCO_GL=glfw", "PYOPENGL_PLATFORM", "OpenGL platform"):
        assert needle in msg


def test_mpeg4_fallback_without_libx264(case_a, tmp_path, monkeypatch):
    robot, result = case_a
    monkeypatch.setattr(av, "codecs_available", set(av.codecs_available) - {"libx264"})
    short = Result(result.time[:300], {k: v[:300] for k, v in result.signals.items()}, result.meta)
    with pytest.warns(RuntimeWarning, match="mpeg4"):
        path = render(short, robot, tmp_path / "m.mp4", fps=FPS, width=W, height=H)
    frames, codec = _decode(path)
    assert codec == "mpeg4" and len(frames) == 3  # 0.3 s at 10 fps


def test_egl_chosen_even_if_mujoco_was_imported_first():
    """mujoco binds its GL backend at import; without a display render must still use EGL."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY",
                                                            "PYOPENGL_PLATFORM")}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    code = (
        "import mujoco\n"
        "bound = mujoco.GLContext.__module__\n"
        "from fjr_mujoco.render import make_renderer\n"
        "from fjr_mujoco.robot import load_robot\n"
        "r = make_renderer(load_robot('single_link').model, 32, 32)\n"
        "r.update_scene(mujoco.MjData(r.model), 'front')\n"
        "print(bound, type(r._gl_context).__mro__[1].__module__, r.render().std() > 1)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["mujoco.glfw", "mujoco.egl", "True"]
