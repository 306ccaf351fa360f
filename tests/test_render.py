"""Offscreen videos: the decoded MP4, the picture (links where the analytic pose puts them, trail, overlay), the
atomic write, the GL backend choice and its errors. Runs for real wherever EGL or OSMesa is installed (CI)."""

import base64
import functools
import math
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import mediapy
import numpy as np
import pytest

from acrobot_mj import PAPER, ParameterError, RenderError
from acrobot_mj.viz import gl, video
from acrobot_mj.viz.frames import (FrameRenderer, _nearest, bar_lengths, common_torque_scale, frames, nice_ceiling,
                                   phase_label)
from acrobot_mj.viz.options import HEIGHT, PANEL_HEIGHT, PANEL_WIDTH, WIDTH, frame_times, key_times
from acrobot_mj.viz.scene import scene_model
from acrobot_mj.cli import main
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.arm.model import load
from acrobot_mj.sim.runner import simulate
from acrobot_mj.controllers.trajectory import PAPER_26

pytestmark = [pytest.mark.render, pytest.mark.usefixtures("gl_backend")]

W, H = WIDTH, HEIGHT
LINK1_RGB, LINK2_RGB = (0.12, 0.35, 0.80), (0.90, 0.40, 0.08)  # the model's materials


@pytest.fixture(scope="module")
def log5():
    """5 s of the paper's (26) swing-up: tracking until about 4.1 s, then balancing."""
    return simulate(HybridController(PAPER_26), duration=5.0).log


@pytest.fixture(scope="module")
def log1():
    return simulate(HybridController(PAPER_26), duration=1.0).log


def _env_without_gl():
    return {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY",
                                                               "WAYLAND_DISPLAY")}


@functools.lru_cache(maxsize=1)
def _side_camera():
    m = load()
    return m.cam_pos[m.camera("side").id].copy(), float(m.cam_fovy[m.camera("side").id])


def _project(p, w=W, h=H):
    """Pixel (column, row) of world point p [m] in the "side" camera (pinhole at its position, looking +y)."""
    cam, fovy = _side_camera()
    f = (h / 2) / math.tan(math.radians(fovy) / 2)
    depth = p[1] - cam[1]
    return w / 2 + f * (p[0] - cam[0]) / depth, h / 2 - f * (p[2] - cam[2]) / depth


def _link_points(z, frac):
    """World points at fraction ``frac`` along link 1 and link 2 for state z, from (q1, q2) alone (q = 0 up)."""
    q1, q2 = z[0], z[1]
    elbow = np.array([PAPER.L1 * math.sin(q1), 0.0, PAPER.L1 * math.cos(q1)])
    along2 = np.array([math.sin(q1 + q2), 0.0, math.cos(q1 + q2)])
    return elbow * frac, elbow + np.array([0, -0.1, 0]) + PAPER.L2 * frac * along2


def _is_colour(pixels, rgb, tol=0.18):
    """Mask of pixels whose chromaticity (colour with brightness divided out) is that of ``rgb``."""
    px = pixels.astype(float) / 255
    chroma = px / np.maximum(px.sum(-1, keepdims=True), 1e-6)
    want = np.array(rgb) / sum(rgb)
    return (np.abs(chroma - want).max(-1) < tol / 3) & (px.max(-1) > 0.25) & (px.min(-1) < 0.85)


def _near(mask, uv, r=4):
    u, v = int(round(uv[0])), int(round(uv[1]))
    return mask[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1].any()


# --- the file --------------------------------------------------------------------------------------------


# imageio-ffmpeg's read_frames leaves two pipe objects to the garbage collector (its bug, not ours)
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_clip_is_h264_yuv420p_with_duration_times_fps_frames_of_the_rendered_pictures(log1, tmp_path):
    path = tmp_path / "clip.mp4"
    info = video.render_video(log1, path, width=160, height=120, fps=20)
    assert info.path == path and info.frames == 20 and info.duration == pytest.approx(1.0)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    decoded = [np.frombuffer(b, np.uint8).reshape(120, 160, 3) for b in reader]
    assert meta["codec"].split()[0] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert tuple(meta["size"]) == (160, 120) and meta["fps"] == pytest.approx(20)
    assert len(decoded) == 20 == imageio_ffmpeg.count_frames_and_secs(str(path))[0]
    assert video.probe_video(path) == {"codec": "h264", "pix_fmt": "yuv420p", "size": (160, 120), "frames": 20}
    # frame k of the file is the picture at t = k / fps: closer to it than to any other frame of the clip
    rendered = list(frames(log1, fps=20, width=160, height=120))
    err = np.array([[np.abs(d.astype(int) - r).mean() for r in rendered] for d in decoded])
    assert np.all(np.argmin(err, axis=1) == np.arange(20)) and np.all(np.diag(err) < 4)
    assert not list(tmp_path.glob(".*part"))


# imageio-ffmpeg's read_frames leaves two pipe objects to the garbage collector (its bug, not ours)
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_read_frames_decodes_what_imageio_ffmpeg_decodes(log1, tmp_path):
    path = video.render_video(log1, tmp_path / "clip.mp4", width=96, height=64, fps=10).path
    reader = imageio_ffmpeg.read_frames(str(path))
    next(reader)
    reference = [np.frombuffer(b, np.uint8).reshape(64, 96, 3) for b in reader]
    ours = list(video.read_frames(path))
    assert len(ours) == len(reference) == 10
    assert all(a.shape == (64, 96, 3) and a.dtype == np.uint8 and np.array_equal(a, b) for a, b in zip(ours, reference))


def test_a_video_that_reads_back_wrong_is_refused_and_not_written(log1, tmp_path, monkeypatch):
    real = video._read_back

    def negated(path):  # the picture read back negated
        meta, count, first = real(path)
        return meta, count, 255 - first

    monkeypatch.setattr(video, "_read_back", negated)
    with pytest.raises(RenderError, match="the first frame read back from .* differs from the one rendered"):
        video.render_video(log1, tmp_path / "v.mp4", width=64, height=48, fps=10)

    def short(path):  # one frame fewer read back
        meta, count, first = real(path)
        return meta, count - 1, first

    monkeypatch.setattr(video, "_read_back", short)
    with pytest.raises(RenderError, match=r"ffmpeg wrote .* = \('h264', 'yuv420p', \(64, 48\), 9\), expected"):
        video.render_video(log1, tmp_path / "v.mp4", width=64, height=48, fps=10)
    assert not list(tmp_path.iterdir())


def test_the_frames_read_back_are_counted_as_a_full_decode_counts_them(log1, tmp_path):
    """The read-back's frame count (packets, not decoded) and first frame are those of a full decode (imageio)."""
    path = tmp_path / "v.mp4"
    video.render_video(log1, path, width=96, height=64, fps=10)
    meta, count, first = video._read_back(path)
    decoded = list(video.read_frames(path))
    assert meta == ("h264", "yuv420p", (96, 64)) and count == len(decoded) == 10
    assert np.array_equal(first, decoded[0])


def test_an_ffmpeg_that_fails_is_one_line_exit_2_and_no_file(tmp_path):
    """ffmpeg exiting at once (here /bin/false as mediapy's ffmpeg): a RenderError naming the file, not a broken
    pipe taken for a closed stdout (exit 0)."""
    out = tmp_path / "v.mp4"
    run = _run("import sys, mediapy; mediapy.set_ffmpeg('/bin/false')\n"
               "from acrobot_mj.cli import main\n"
               f"sys.exit(main(['render', '--out', {str(out)!r}, '--duration', '0.5', '--width', '320',"
               " '--height', '240', '--fps', '10']))", env=dict(os.environ))
    assert run.returncode == 2 and run.stdout == "", run.stderr
    last = run.stderr.splitlines()[-1]
    assert last.startswith(f"acrobot-mj render: error: ffmpeg could not write the video {str(out)!r}")
    assert "Traceback" not in run.stderr and not list(tmp_path.iterdir())


def test_unreadable_video_is_one_line_naming_the_file(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    for read in (video.probe_video, lambda p: list(video.read_frames(p))):
        with pytest.raises(RenderError, match="ffmpeg cannot read '.*bad.mp4' as a video") as err:
            read(bad)
        assert "\n" not in str(err.value)


def test_show_video_embeds_a_browser_playable_h264_mp4_of_the_frames(log1, tmp_path):
    html = video.show_video(log1, width=96, height=64, fps=10, title="(26)", return_html=True)
    assert mediapy.video_is_available()  # pointed at imageio-ffmpeg's binary when no ffmpeg is on the PATH
    assert "<video" in html and "(26)" in html
    data = html.split("data:video/mp4;base64,", 1)[1].split('"', 1)[0]
    path = tmp_path / "shown.mp4"
    path.write_bytes(base64.b64decode(data))
    assert video.probe_video(path) == {"codec": "h264", "pix_fmt": "yuv420p", "size": (96, 64), "frames": 10}
    rendered = list(frames(log1, fps=10, width=96, height=64))
    shown = list(video.read_frames(path))
    assert max(np.abs(a.astype(int) - b).mean() for a, b in zip(shown, rendered)) < 4


def test_frame_times_sample_the_log_at_the_video_rate(log1, log5):
    np.testing.assert_allclose(frame_times(log1, 20), np.arange(20) / 20)
    assert len(frame_times(log5, 30)) == 150 and len(frame_times(log5, 7.5)) == 37
    kt = key_times(log5)
    assert kt["start"] == 0 and kt["end"] == pytest.approx(5.0) and 4.0 < kt["switch"] < 4.2
    assert log5.phase[np.searchsorted(log5.t, kt["switch"]) - 1] == 0 == log5.phase[0]


def test_interrupted_render_leaves_no_file_and_keeps_an_old_one(log1, tmp_path, monkeypatch):
    real, calls = FrameRenderer.render, []

    def failing(self, t):
        calls.append(t)
        if len(calls) == 5:
            raise KeyboardInterrupt  # what Ctrl-C raises between frames
        return real(self, t)

    monkeypatch.setattr(FrameRenderer, "render", failing)
    new = tmp_path / "new.mp4"
    with pytest.raises(KeyboardInterrupt):
        video.render_video(log1, new, width=64, height=48, fps=20)
    assert not new.exists() and len(calls) == 5
    old = tmp_path / "old.mp4"
    old.write_bytes(b"a good old video")
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        video.render_video(log1, old, width=64, height=48, fps=20)
    assert old.read_bytes() == b"a good old video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.mp4"]  # no temporary file left behind


@pytest.mark.parametrize("options, message", [
    ({"width": 641}, "width must be an even integer from 16 to 1920"),
    ({"width": 2000}, "width must be an even integer from 16 to 1920"),
    ({"height": 1082}, "height must be an even integer from 16 to 1080"),
    ({"height": 8}, "height must be an even integer from 16 to 1080"),
    ({"fps": 0}, r"fps must be a number in \(0, 240\]"),
    ({"fps": float("nan")}, r"fps must be a number in \(0, 240\]"),
    ({"camera": "top"}, "camera must be one of side, side_close; got 'top'"),
    ({"trail": -1.0}, "trail must be a finite number >= 0 s"),
])
def test_bad_options_are_refused_with_what_is_allowed(log1, tmp_path, options, message):
    with pytest.raises(ParameterError, match=message):
        video.render_video(log1, tmp_path / "x.mp4", **options)
    assert not list(tmp_path.iterdir())


def test_only_mp4_and_png_names(log1, tmp_path):
    with pytest.raises(ParameterError, match="must end in .mp4, got"):
        video.render_video(log1, tmp_path / "x.avi")
    with pytest.raises(ParameterError, match="still files must end in .png"):
        video.render_video(log1, tmp_path / "x.mp4", stills={tmp_path / "a.jpg": 0.0})
    assert not list(tmp_path.iterdir())


# --- the picture -----------------------------------------------------------------------------------------


def test_links_are_drawn_where_the_pose_puts_them_and_the_arm_stays_in_frame(log5):
    times = np.arange(0.0, 5.0, 0.25)
    idx = np.searchsorted(log5.t, times)
    masks = []
    for t, i, px in zip(times, idx, frames(log5, times=times, overlay=False, trail=0)):
        blue, orange = _is_colour(px, LINK1_RGB), _is_colour(px, LINK2_RGB)
        assert blue.sum() > 100 and orange.sum() > 200, f"links missing at t = {t}"
        for frac in (0.3, 0.6, 0.9):
            p1, p2 = _link_points(log5.z[i], frac)
            assert _near(blue, _project(p1)), f"link 1 not at its pose at t = {t}"
            assert _near(orange, _project(p2)), f"link 2 not at its pose at t = {t}"
        # the whole arm is inside the picture: no link pixel on the border, the tip projects inside
        for mask in (blue, orange):
            assert not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
        u, v = _project(_link_points(log5.z[i], 1.0)[1])
        assert 0 < u < W and 0 < v < H
        masks.append((blue, orange))
    # during the swing (first 2 s) both links move between frames 0.25 s apart
    for (b0, o0), (b1, o1) in zip(masks[:8], masks[1:9]):
        assert (b0 ^ b1).sum() > 50 and (o0 ^ o1).sum() > 50


def test_trail_follows_the_tip_and_fades(log5):
    t = 1.4
    with FrameRenderer(log5, overlay=False) as on, FrameRenderer(log5, overlay=False, trail=0) as off:
        with_trail, without = on.render(t).astype(int), off.render(t).astype(int)
        assert np.array_equal(on.render(0.0), off.render(0.0))  # no trail before the first step
    added = np.abs(with_trail - without).sum(-1) > 30
    assert added.sum() > 300
    g_minus_r = with_trail[..., 1] - with_trail[..., 0]  # red trail: green well below red
    darkness = []
    for age in (0.1, 0.5, 0.9, 1.3):
        i = int(np.searchsorted(log5.t, t - age))
        u, v = (int(round(c)) for c in _project(_link_points(log5.z[i], 1.0)[1]))
        assert added[v - 3:v + 4, u - 3:u + 4].any(), f"no trail where the tip was {age} s ago"
        darkness.append(g_minus_r[v - 3:v + 4, u - 3:u + 4].min())
    assert darkness == sorted(darkness)  # older points are paler: they fade into the white background
    i = int(np.searchsorted(log5.t, t - 1.6))
    u, v = (int(round(c)) for c in _project(_link_points(log5.z[i], 1.0)[1]))
    assert not added[v - 1:v + 2, u - 1:u + 2].any()  # nothing older than the trail's 1.5 s


def test_overlay_shows_time_phase_and_torque_in_its_corner(log5):
    with FrameRenderer(log5) as on, FrameRenderer(log5, overlay=False) as off:
        frames = {t: (on.render(t).astype(int), off.render(t).astype(int)) for t in (1.0, 3.9, 4.5)}
    for t, (a, b) in frames.items():
        diff = np.abs(a - b).sum(-1) > 0
        rows, cols = np.nonzero(diff)
        assert diff.sum() > 500 and rows.max() < 0.3 * H and cols.max() < 0.5 * W, t
    # the overlay itself changes from frame to frame (time, torque, phase)
    corner = (slice(0, int(0.3 * H)), slice(0, int(0.5 * W)))
    assert np.abs(frames[1.0][0][corner] - frames[3.9][0][corner]).sum() > 0
    # phase label in blue while tracking, in green once balancing
    blue = lambda px: ((px[..., 2] > px[..., 0] + 80) & (px[..., 2] > px[..., 1] + 40)).sum()  # noqa: E731
    green = lambda px: ((px[..., 1] > px[..., 0] + 50) & (px[..., 1] > px[..., 2] + 40)).sum()  # noqa: E731
    tracking, balancing = frames[3.9][0][corner], frames[4.5][0][corner]
    assert blue(tracking) > 50 and green(tracking) == 0
    assert green(balancing) > 50 and blue(balancing) == 0


def test_stills_are_pngs_of_the_frames_at_start_switch_and_end(log5, tmp_path):
    kt = key_times(log5)
    stills = {tmp_path / "stills" / f"s_{k}.png": t for k, t in kt.items()}
    info = video.render_video(log5, tmp_path / "v.mp4", width=320, height=240, fps=10, stills=stills)
    assert info.stills == stills
    with FrameRenderer(log5, width=320, height=240) as fr:
        for path, t in stills.items():
            png = iio.imread(path)
            assert png.shape == (240, 320, 3) and np.array_equal(png, fr.render(t))
    start, end = (iio.imread(tmp_path / "stills" / f"s_{k}.png") for k in ("start", "end"))
    assert not np.array_equal(start, end)


# --- command line ----------------------------------------------------------------------------------------


def test_cli_render_writes_video_and_stills(tmp_path, capsys):
    out = tmp_path / "swing.mp4"
    rc = main(["render", "--out", str(out), "--duration", "0.5", "--width", "96", "--height", "64", "--fps",
               "10", "--stills", str(tmp_path / "st")])
    assert rc == 0 and imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 5
    assert sorted(p.name for p in (tmp_path / "st").iterdir()) == ["swing_end.png", "swing_start.png"]
    assert f"wrote {out} (5 frames, 96x64, 10 frames/s" in capsys.readouterr().out


def test_cli_refuses_bad_options_before_simulating(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path / "a.gif")]) == 2
    assert main(["render", "--out", str(tmp_path / "a.mp4"), "--camera", "top"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["acrobot-mj render: error: the video file must end in .mp4, got '" + str(tmp_path / "a.gif") + "'",
                   "acrobot-mj render: error: camera must be one of side, side_close; got 'top'"]
    assert not list(tmp_path.iterdir())


# --- the GL backend --------------------------------------------------------------------------------------


def _run(code: str, env=None, cwd=None):
    return subprocess.run([sys.executable, "-c", code], env=_env_without_gl() if env is None else env,
                          capture_output=True, text=True, timeout=120, cwd=cwd)


def test_without_a_working_backend_one_clear_line_names_what_was_tried_and_what_to_install(tmp_path):
    code = ("import sys; import acrobot_mj.viz.gl as gl\n"
            "gl.probe = lambda backend, **kw: f'{backend} does not render here (test)'\n"
            "from acrobot_mj.cli import main\n"
            f"sys.exit(main(['render', '--out', {str(tmp_path / 'x.mp4')!r}]))\n")
    run = _run(code)
    assert run.returncode == 2 and run.stdout == ""
    lines = run.stderr.splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("acrobot-mj render: error: no offscreen OpenGL backend works (tried egl: egl does"
                               " not render here (test); osmesa: osmesa does not render here (test))")
    assert "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri" in lines[0] and "libosmesa6" in lines[0]
    assert not list(tmp_path.iterdir())


def test_a_set_MUJOCO_GL_is_respected_and_an_unknown_one_refused(tmp_path):
    env = dict(_env_without_gl(), MUJOCO_GL="bogus")
    run = _run(f"import sys; from acrobot_mj.cli import main; sys.exit(main(['render', '--out', "
               f"{str(tmp_path / 'x.mp4')!r}]))", env=env)
    assert run.returncode == 2 and run.stderr == ("acrobot-mj render: error: MUJOCO_GL='bogus' is not a value"
                                                  " MuJoCo accepts; set it to one of egl, osmesa, glfw, glx (egl and"
                                                  " osmesa render offscreen) or disable, or unset it to pick one"
                                                  " automatically\n")
    run = _run("from acrobot_mj.viz import gl; print(gl.ensure_backend())", env=dict(_env_without_gl(), MUJOCO_GL="osmesa"))
    assert run.stdout == "osmesa\n"


def test_mujoco_imported_too_early_is_named(tmp_path):
    run = _run("import mujoco\nfrom acrobot_mj.viz import gl\ngl.ensure_backend()")
    assert run.returncode != 0
    assert "RenderError: mujoco was imported before an offscreen OpenGL backend was chosen" in run.stderr


def test_the_video_benchmark_chooses_the_backend_itself_in_a_fresh_process():
    """benchmark_fps in a process where nothing chose the OpenGL backend (MUJOCO_GL unset): it chooses it before the
    simulator loads mujoco, and the figures are consistent."""
    run = _run("from acrobot_mj.viz.video_speed import benchmark_fps\n"
               "r = benchmark_fps(0.5, width=64, height=36)\n"
               "assert r.frames == 15 and r.total_fps == r.frames / (r.simulate_seconds + r.video_seconds)\n"
               "print(r.backend)")
    assert run.returncode == 0 and run.stdout.strip() in gl.BACKENDS, run.stderr


def test_probe_reports_why_a_backend_fails():
    assert "invalid value for environment variable MUJOCO_GL: bogus" in gl.probe("bogus")
    assert gl.probe(os.environ["MUJOCO_GL"]) is None


def test_osmesa_is_the_fallback_and_draws_the_arm(tmp_path):
    """With EGL unavailable, OSMesa is chosen and draws the arm (CI installs libosmesa6)."""
    code = ("import numpy as np; import acrobot_mj.viz.gl as gl\n"
            "real = gl.probe\n"
            "gl.probe = lambda b, **kw: 'no EGL (test)' if b == 'egl' else real(b, **kw)\n"
            "print(gl.ensure_backend())\n"
            "from acrobot_mj.viz.frames import FrameRenderer\n"
            "from acrobot_mj.sim.runner import SimLog\n"
            "z = np.array([[np.pi, 0, 0, 0], [np.pi, 0, 0, 0]])\n"
            "log = SimLog(np.array([0, 1e-3]), z, np.zeros((2, 1)), np.zeros(2, int), np.zeros((2, 1, 3)), ('tracking',),"
            " ('t', 'q1', 'q2', 'q1dot', 'q2dot', 'tau2', 'phase', 'q2bar', 'q2bar_dot', 'q2bar_ddot'))\n"
            f"np.save({str(tmp_path / 'f.npy')!r}, FrameRenderer(log, overlay=False).render(0.0))\n")
    run = _run(code)
    assert run.returncode == 0 and run.stdout == "osmesa\n", run.stderr
    osmesa = np.load(tmp_path / "f.npy")
    assert _is_colour(osmesa, LINK1_RGB).sum() > 100 and _is_colour(osmesa, LINK2_RGB).sum() > 200


def test_a_set_backend_that_cannot_render_is_one_clear_line(tmp_path):
    """MUJOCO_GL=glfw needs a display: without one the error names the backend and what to install."""
    env = dict(_env_without_gl(), MUJOCO_GL="glfw")
    run = _run(f"import sys; from acrobot_mj.cli import main; sys.exit(main(['render', '--out', "
               f"{str(tmp_path / 'x.mp4')!r}, '--duration', '0.1']))", env=env)
    last = run.stderr.splitlines()[-1]  # glfw's own warnings come before
    assert run.returncode == 2
    assert last.startswith("acrobot-mj render: error: MuJoCo cannot open an offscreen renderer with MUJOCO_GL='glfw'")
    assert "apt-get install libegl1" in last
    assert last.endswith("unset MUJOCO_GL to pick a working backend automatically")
    assert not list(tmp_path.iterdir())


def test_cli_render_takes_the_arm_parameters(tmp_path, capsys):
    """--param changes the simulated arm and the picture: a longer link 2 reaches farther from the shoulder."""
    out = {}
    for name, extra in (("paper", []), ("long", ["--param", "L2=2.4"])):
        path = tmp_path / f"{name}.mp4"
        assert main(["render", "--out", str(path), "--duration", "0.1", "--fps", "10", "--stills",
                     str(tmp_path), *extra]) == 0
        out[name] = iio.imread(tmp_path / f"{name}_start.png")
    lowest = {k: np.nonzero(_is_colour(px, LINK2_RGB).any(axis=1))[0].max() for k, px in out.items()}
    _, v_paper = _project([0, -0.1, -PAPER.L1 - PAPER.L2])
    _, v_long = _project([0, -0.1, -PAPER.L1 - 2.4])
    assert abs(lowest["paper"] - v_paper) < 4 and abs(lowest["long"] - v_long) < 4


def test_cli_render_chooses_a_backend_itself_on_a_headless_machine(tmp_path):
    """MUJOCO_GL unset, no display: the CLI probes and renders (other command modules may import mujoco)."""
    out = tmp_path / "x.mp4"
    run = subprocess.run([sys.executable, "-m", "acrobot_mj.cli", "render", "--out", str(out), "--duration", "0.2",
                          "--width", "64", "--height", "48", "--fps", "10"], env=_env_without_gl(),
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert video.probe_video(out) == {"codec": "h264", "pix_fmt": "yuv420p", "size": (64, 48), "frames": 2}


def _children(pid):
    """PIDs of the running children of process ``pid`` (from /proc)."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_a_signal_during_render_stops_ffmpeg_and_leaves_no_file(tmp_path, signame):
    import signal
    import time

    sig = getattr(signal, signame)
    p = subprocess.Popen([sys.executable, "-m", "acrobot_mj.cli", "render", "--out", "v.mp4", "--duration", "60",
                          "--width", "160", "--height", "120"], cwd=tmp_path, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not (list(tmp_path.glob(".v.*.mp4.part")) and _children(p.pid)):
            assert p.poll() is None, f"exited before writing: {p.communicate()}"
            assert time.monotonic() < deadline, "no .part file appeared"
            time.sleep(0.01)
        time.sleep(0.2)  # some frames are in the pipe
        ffmpeg = _children(p.pid)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 128 + sig, err
    assert err.replace("\r", "\n").strip().splitlines()[-1] == f"acrobot-mj render: terminated by {signame}", err
    assert ffmpeg and not any(_alive(c) for c in ffmpeg)
    assert list(tmp_path.iterdir()) == []


def test_a_signal_while_ffmpeg_starts_waits_for_it_and_leaves_no_file(tmp_path, log1, monkeypatch):
    """SIGTERM arriving the moment ffmpeg has started (before mediapy has its process): render_video stops with
    the signal's Terminated only once that ffmpeg has exited, and no file is left (an ffmpeg left running would
    create the temporary file after its removal)."""
    import signal

    from acrobot_mj.cli._common import Terminated, signals_interrupt

    started = []
    real = mediapy._run_ffmpeg

    def run_ffmpeg(*args, **kwargs):
        proc = real(*args, **kwargs)
        started.append(proc.pid)
        os.kill(os.getpid(), signal.SIGTERM)  # handled in this thread at once: before mediapy keeps `proc`
        return proc

    monkeypatch.setattr(mediapy, "_run_ffmpeg", run_ffmpeg)
    with signals_interrupt(), pytest.raises(Terminated):
        video.render_video(log1, tmp_path / "v.mp4", width=64, height=48, fps=10)
    assert started and not _alive(started[0])
    assert list(tmp_path.iterdir()) == []


def test_an_error_while_cleaning_up_after_a_signal_still_exits_as_the_signal(tmp_path, monkeypatch):
    """A command stopped by SIGTERM whose cleanup then raises (here the renderer's close): exit 128 + 15 and the
    one line of the signal, not the cleanup's traceback."""
    import signal

    from acrobot_mj.cli._common import Terminated

    def stop(self, *args, **kwargs):
        raise Terminated(signal.SIGTERM)

    def broken_close(self):
        raise RuntimeError("the context was lost")

    monkeypatch.setattr(FrameRenderer, "render", stop)
    monkeypatch.setattr(FrameRenderer, "close", broken_close)
    monkeypatch.chdir(tmp_path)
    assert main(["render", "--out", "v.mp4", "--duration", "0.2", "--width", "64", "--height", "48"]) == 128 + 15
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_a_signal_whose_exception_ctypes_replaced_still_exits_as_the_signal(tmp_path, monkeypatch, capfd, signame):
    """The signal lands while ctypes converts a call's arguments (PyOpenGL's EGL calls run Python there, in every
    frame): ctypes replaces the handler's Terminated by an ArgumentError that keeps only its text. The render
    still ends as the signal: exit 128 + N, its one line, no file."""
    import ctypes
    import os
    import signal

    from acrobot_mj.cli._common import signals_interrupt

    sig = getattr(signal, signame)

    class Argument:
        @classmethod
        def from_param(cls, value):
            os.kill(os.getpid(), sig)  # the handler runs before the next line, inside ctypes' conversion
            return ctypes.c_long(value)

    labs = ctypes.CDLL(None).labs
    labs.argtypes, labs.restype = [Argument], ctypes.c_long

    def render(self, *args, **kwargs):
        labs(-1)
        raise AssertionError("the signal did not come")

    monkeypatch.setattr(FrameRenderer, "render", render)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ctypes.ArgumentError, match=f"Terminated: {signame}"):  # what ctypes makes of it
        with signals_interrupt():
            labs(-1)
    capfd.readouterr()
    assert main(["render", "--out", "v.mp4", "--duration", "0.2", "--width", "64", "--height", "48"]) == 128 + sig
    assert capfd.readouterr().err == f"acrobot-mj render: terminated by {signame}\n"
    assert list(tmp_path.iterdir()) == []


# --- the look: 16:9, one torque scale, the controller's phases, the physics untouched ----------------------


def test_frames_are_16_9_by_default(log1):
    assert WIDTH * 9 == HEIGHT * 16
    assert 2 * PANEL_WIDTH * 9 == PANEL_HEIGHT * 16  # two side-by-side panels make a 16:9 frame
    px = next(frames(log1, times=[0.5]))
    assert px.shape == (HEIGHT, WIDTH, 3)


def test_nice_ceiling_rounds_up_to_1_2_2_5_5_times_a_power_of_ten():
    for x, want in [(20.0, 20.0), (20.5, 25.0), (282.2, 500.0), (3.1, 5.0), (0.07, 0.1), (1000.0, 1000.0)]:
        assert nice_ceiling(x) == pytest.approx(want)
    x = np.random.default_rng(3).uniform(0.01, 1e4, 200)
    c = np.array([nice_ceiling(v) for v in x])
    assert np.all(c >= x) and np.all(c < 2.5 * x)


def test_side_by_side_torque_bars_are_proportional_to_torque_on_one_scale(log1, monkeypatch):
    """Two panels, the second with a tenth of the first's torque: with the common scale the first bar is ten times
    the second (measured in the frames render_side_by_side encodes); scaled per panel they would look alike."""
    import dataclasses

    weak = dataclasses.replace(log1, tau=log1.tau * 0.1)
    scale = common_torque_scale([log1, weak])
    assert scale == nice_ceiling(float(np.max(np.abs(log1.tau))))
    t = 0.1
    i = int(_nearest(log1.t, t))
    tau = float(log1.tau[i, 0])
    assert abs(tau) > 0.2 * scale  # a frame where the bar is long enough to measure
    half = 100
    strong_len, weak_len = (int(bar_lengths(v, scale, half)[0]) for v in (tau, 0.1 * tau))
    assert strong_len == round(half * tau / scale) and abs(strong_len - 10 * weak_len) <= 10

    captured = []
    monkeypatch.setattr(video, "_encode", lambda path, frames_iter, n, **kw: captured.extend(frames_iter))
    colours = [(0.8, 0.1, 0.6), (0.1, 0.7, 0.2)]
    w, h = 320, 360
    video.render_side_by_side([log1, weak], ["strong", "weak"], "sbs.mp4", width=w, height=h, fps=1 / t,
                               colors=colours)
    frame = captured[1]  # the frame at t = 0.1 s (fps = 1 / 0.1)
    with FrameRenderer(log1, width=w, height=h, torque_scale=scale) as layout:
        x0, y0 = layout._box[:2]
        row, left, half = y0 + layout._bars_y + layout._bar_h // 2, x0 + layout._pad, layout._half
    got = []
    for k, colour in enumerate(colours):
        panel = frame[:, k * w:(k + 1) * w].astype(int)
        bar = np.all(np.abs(panel[row, left:left + 2 * half + 1] - 255 * np.array(colour)) < 3, axis=-1)
        got.append(int(bar.sum()))  # the filled rectangle spans |length| + 1 pixels, one under the zero tick
    want = [abs(int(bar_lengths(v, scale, half)[0])) for v in (tau, 0.1 * tau)]
    assert got == want and got[0] > 5 * got[1] > 0


def test_phase_labels_are_the_controllers_own_phase_names(log5):
    """The energy baseline's phases are ("swing-up", "balancing"): its log keeps them and the overlay shows them,
    not the paper's equation names."""
    import dataclasses

    from acrobot_mj.controllers.protocol import phases_of
    from acrobot_mj.studies.spec import build

    spong = build("spong")
    run = simulate(spong, duration=0.02)
    assert run.log.phases == phases_of(spong) == ("swing-up", "balancing")
    assert phase_label(run.log, 0) == "swing-up"
    i_track, i_bal = int(np.searchsorted(log5.t, 1.0)), int(np.searchsorted(log5.t, 4.6))
    assert log5.phase[i_track] == 0 and log5.phase[i_bal] == 1
    renamed = dataclasses.replace(log5, phases=("alpha", "beta"))
    assert [phase_label(renamed, i) for i in (i_track, i_bal)] == ["alpha", "beta"]
    # the drawn phase row changes with the names alone
    with FrameRenderer(log5, width=320, height=180) as a, FrameRenderer(renamed, width=320,
                                                                                      height=180) as b:
        box = a._box
        rows = slice(box[1] + a._pad + a._line, box[1] + a._pad + 2 * a._line)
        pa, pb = a.render(float(log5.t[i_bal])), b.render(float(log5.t[i_bal]))
        assert np.abs(pa[rows].astype(int) - pb[rows]).sum() > 0
        others = np.ones(pa.shape[0], bool)
        others[rows] = False
        assert np.array_equal(pa[others], pb[others])  # nothing else differs


@pytest.mark.parametrize("arm_name", ["paper", "three-link-passive-first"])
def test_the_scene_model_has_the_physics_models_dynamics_bit_for_bit(arm_name):
    """The scenery of the videos (floor, wall, stand, ghost) is static and collision-free: at random states and
    torques the render model's mass matrix, bias forces and accelerations equal the physics model's exactly."""
    import mujoco

    from acrobot_mj.arm.builtin import ARMS

    arm = ARMS[arm_name]
    phys, scene = load(arm), scene_model(arm)
    assert (phys.nq, phys.nv, phys.nu, phys.nbody) == (scene.nq, scene.nv, scene.nu, scene.nbody)
    for name in ("body_mass", "body_inertia", "body_ipos", "dof_damping", "jnt_range", "actuator_gear"):
        assert np.array_equal(getattr(phys, name), getattr(scene, name)), name
    added = [i for i in range(scene.ngeom) if scene.geom_bodyid[i] == 0]
    assert len(added) >= 4 and all(scene.geom_contype[i] == scene.geom_conaffinity[i] == 0 for i in added)
    rng = np.random.default_rng(7)
    dp, ds = mujoco.MjData(phys), mujoco.MjData(scene)
    for _ in range(50):
        q, v, u = rng.uniform(-np.pi, np.pi, phys.nq), rng.uniform(-5, 5, phys.nv), rng.uniform(-50, 50, phys.nu)
        for m, d in ((phys, dp), (scene, ds)):
            d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
            mujoco.mj_forward(m, d)
        full = [np.zeros((m.nv, m.nv)) for m in (phys, scene)]
        mujoco.mj_fullM(phys, dp, full[0])
        mujoco.mj_fullM(scene, ds, full[1])
        assert np.array_equal(full[0], full[1]) and np.array_equal(dp.qfrc_bias, ds.qfrc_bias)
        assert np.array_equal(dp.qacc, ds.qacc)


@pytest.mark.parametrize("size", [(768, 432), (384, 432), (320, 240)])
@pytest.mark.parametrize("motors", [1, 2, 10])
def test_the_overlay_leaves_most_of_the_frame_to_the_arm(size, motors):
    """The top-left overlay (time, phase, torques and one bar per motor) stays within 60 % of the frame's width
    and 40 % of its height, and its torque line fits its box, for one motor and for the 10 of a 20-link arm."""
    from types import SimpleNamespace

    width, height = size
    r = SimpleNamespace(width=width, height=height)
    FrameRenderer._layout(r, motors)
    x0, y0, x1, y1 = r._box
    assert x1 - x0 <= 0.6 * width and y1 - y0 <= 0.4 * height, (r._box, size, motors)
    widest = FrameRenderer._torque_text(r, [-888.8] * motors)
    assert r._torque_font.getlength(widest) <= x1 - x0 - 2 * r._pad


def test_frames_redrawn_in_the_box_of_what_moves_are_the_whole_frames(log5, monkeypatch):
    """Frames drawn anew only in the box of the moving arm and trail (and the previous frame's box) are the frames
    drawn whole, up to rounding on a few pixels; most boxes are a small part of the frame."""
    from acrobot_mj.viz import offscreen

    times = np.arange(0.0, 5.0, 1 / 12)
    areas, draw = [], offscreen.Offscreen._draw

    def spy(self, x0, y0, x1, y1):
        areas.append((x1 - x0) * (y1 - y0) / (self.width * self.height))
        return draw(self, x0, y0, x1, y1)

    monkeypatch.setattr(offscreen.Offscreen, "_draw", spy)
    boxed = list(frames(log5, times=times))
    monkeypatch.setattr(FrameRenderer, "_moving_box", lambda self: None)  # nothing known: every frame drawn whole
    whole = list(frames(log5, times=times))
    assert len(areas) == 2 * len(times) and np.median(areas[:len(times)]) < 0.5 and set(areas[len(times):]) == {1.0}
    for a, b in zip(boxed, whole):
        d = np.abs(a.astype(int) - b).max(axis=-1)
        assert (d > 1).sum() <= 8 and d.mean() < 0.01


def test_round_geoms_get_the_facets_the_frame_needs_and_look_as_with_mujocos_finest(log5, monkeypatch):
    """Spheres, capsules and cylinders are drawn with the fewest facets that keep their outline within FACET_GAP
    pixels of the circle (a polygon of n sides is r (1 - cos(pi / n)) inside it; r of the thickest measured through
    the side camera's pinhole), more for a larger frame; the frames look as with MuJoCo's default 28 facets."""
    from acrobot_mj.viz import frames as frames_module, scene

    def thickest(fr, w, h):  # [pixels]: radius of the widest round geom or site, by the test's own projection
        m, d = fr.model, fr.data
        rounds = [(d.geom_xpos[i], m.geom_size[i, 0]) for i in range(m.ngeom) if m.geom_type[i] in (2, 3, 5)]
        rounds += [(d.site_xpos[i], m.site_size[i, 0]) for i in range(m.nsite) if m.site_type[i] == 2]
        return max(_project(p + [r, 0, 0], w, h)[0] - _project(p, w, h)[0] for p, r in rounds)

    def gap(r, n):
        return r * (1 - math.cos(math.pi / n))

    slices = {}
    for w, h in ((320, 180), (W, H), (1280, 720)):
        with FrameRenderer(log5, width=w, height=h) as fr:
            q = fr.model.vis.quality
            n, r = int(q.numslices), thickest(fr, w, h)
            assert gap(r, n) <= 1.02 * scene.FACET_GAP and (n == scene.MIN_SLICES or gap(r, n - 1) > 0.98 * scene.FACET_GAP)
            assert q.numstacks >= n / 2 and q.numstacks % 2 == 0
            slices[h] = n
    assert slices[180] < slices[H] < slices[720] <= 28
    times = np.linspace(0.0, 5.0, 11)
    fitted = list(frames(log5, times=times, incremental=False))
    monkeypatch.setattr(frames_module, "fit_tessellation", lambda *a: None)  # MuJoCo's defaults: 28 slices, 16 stacks
    finest = list(frames(log5, times=times, incremental=False))
    d = np.abs(np.stack(fitted).astype(int) - np.stack(finest))
    assert d.mean() < 0.05 and (d.max(axis=-1) > 8).mean() < 2e-3, (d.mean(), (d.max(axis=-1) > 8).mean())


def test_a_renderer_reuses_the_context_another_closed_and_draws_the_same_pixels(log1, monkeypatch):
    """A renderer made after another of the same size has closed takes over its OpenGL context (no new context:
    ~0.2 s in llvmpipe) and draws, after a three-link arm's renderer had the context, exactly the pixels a new
    context draws."""
    from acrobot_mj.arm.builtin import ARMS
    from acrobot_mj.viz import offscreen

    monkeypatch.setattr(offscreen._spare, "contexts", [], raising=False)  # none left by earlier tests: the first context is new
    times = (0.0, 0.5, 0.9)
    with FrameRenderer(log1, width=96, height=64) as fr:
        first = fr._renderer._gl
        fresh = [fr.render(t) for t in times]
    three = ARMS["three-link-passive-first"]
    three_log = simulate(lambda t, z: np.zeros(len(three.active)), three, duration=0.2).log
    with FrameRenderer(three_log, width=96, height=64, arm=three) as fr:
        assert fr._renderer._gl is first
        fr.render(0.1)
    with FrameRenderer(log1, width=96, height=64) as fr:
        assert fr._renderer._gl is first
        again = [fr.render(t) for t in times]
    for a, b in zip(fresh, again):
        np.testing.assert_array_equal(a, b)
    with FrameRenderer(log1, width=96, height=48) as fr:  # another size: a context of its own
        assert fr._renderer._gl is not first


def test_the_pipe_to_ffmpeg_holds_a_whole_frame(log1, monkeypatch, tmp_path):
    """Each frame is handed to ffmpeg in one write: the pipe is widened to a frame's bytes (Linux)."""
    fcntl = pytest.importorskip("fcntl")
    if not hasattr(fcntl, "F_GETPIPE_SZ"):
        pytest.skip("no pipe sizes on this system")
    sizes = []
    real = mediapy.VideoWriter.add_image

    def add_image(self, image):
        sizes.append(fcntl.fcntl(self._proc.stdin.fileno(), fcntl.F_GETPIPE_SZ))
        return real(self, image)

    monkeypatch.setattr(mediapy.VideoWriter, "add_image", add_image)
    video.render_video(log1, tmp_path / "v.mp4", width=320, height=240, fps=10)
    assert sizes and min(sizes) >= 320 * 240 * 3
