"""The arm in Meshcat: ``chop-drake animate``'s page, the live view, and
the page in a real browser.

- The replay writes a self-contained page for a 2-, the 3- (Scorbot) and a
  6-joint arm, and for every URDF shipped in models/; its recording plays
  by itself at the recording's frame rate (real time) and loops.
- ``chop-drake animate`` exits 2 on a missing or bad run folder and other
  bad input, and works under ``DRAKE_ALLOW_NETWORK=meshcat``.
- ``build_diagram(config, meshcat)`` shows the run live without changing
  it; ``simulate --meshcat`` runs.
- In headless Chromium (software WebGL) the page draws the arm and moves
  at one simulated second per second, loops and asks for nothing but
  ``file:`` and ``data:`` URLs; the same checks fail on a blank and on a
  frozen page. Chromium is not optional: ``.ci/run`` installs it, and
  without it the browser tests fail, saying so.
"""

import base64
import io
import json
import os
import re
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from chop_drake.analysis import animation
from chop_drake.cli import main
from chop_drake.systems import arm_description as arms
from chop_drake.systems.meshcat_drawing import make_meshcat

REPO = Path(__file__).resolve().parents[1]
FPS = 30.0
RUN_S = 4.0


def chain_urdf(name, axes):
    """A serial arm of boxes, one revolute joint per axis ("x", "y", "z"),
    each link its own saturated colour, frame ``tool`` at the tip."""
    colors = ["1 0 0 1", "0 0.8 0 1", "0 0.3 1 1", "1 0.6 0 1",
              "0.8 0 0.8 1", "0 0.8 0.8 1"]
    vector = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
    parts = [f'<robot name="{name}"><link name="base"/>'
             '<joint name="weld" type="fixed"><parent link="world"/>'
             '<child link="base"/></joint>']
    parent, offset = "base", "0 0 0.1"
    for i, axis in enumerate(axes):
        parts.append(
            f'<link name="link{i}"><inertial><mass value="1"/><inertia '
            'ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'
            '</inertial><visual><origin xyz="0.1 0 0"/><geometry><box '
            f'size="0.2 0.04 0.04"/></geometry><material name="c{i}"><color '
            f'rgba="{colors[i % 6]}"/></material></visual></link>'
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i}"/><origin xyz="{offset}"/><axis '
            f'xyz="{vector[axis]}"/><limit lower="-3" upper="3" effort="1" '
            'velocity="1"/></joint>'
        )
        parent, offset = f"link{i}", "0.2 0 0"
    parts.append(f'<frame name="tool" link="{parent}" xyz="0.2 0 0"/>'
                 "</robot>")
    return "".join(parts)


def synthetic_log(n, seconds=RUN_S, dt=0.01):
    t = np.arange(0.0, seconds + dt / 2, dt)
    delta = 0.6 * np.sin(np.outer(t, 1.0 + np.arange(n)) + np.arange(n))
    return {"t": t, "delta": delta, "delta_ref": delta + 0.05}


def messages(html):
    """The Meshcat commands (msgpack bytes) a StaticHtml page carries."""
    return [base64.b64decode(m) for m in re.findall(
        r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"',
        html)]


def frame_key(k):
    """The msgpack bytes of a keyframe's ``time: k`` (a frame number)."""
    if k < 128:
        number = bytes([k])
    elif k < 256:
        number = b"\xcc" + bytes([k])
    else:
        number = b"\xcd" + struct.pack(">H", k)
    return b"\xa4time" + number + b"\xa5value"


def last_frame(animation_bytes):
    """The last keyframe number of a set_animation command."""
    k = 0
    while frame_key(k + 1) in animation_bytes:
        k += 1
    return k


def assert_plays_and_loops(html, fps=FPS):
    """The recording autoplays at ``fps`` frames per second and loops."""
    anim = [m for m in messages(html) if b"set_animation" in m[:40]]
    assert len(anim) == 1
    a = anim[0]
    assert b"\xa3fps\xcb" + struct.pack(">d", fps) in a
    assert b"\xa4play\xc3" in a  # play: true
    assert b"\xa8loopMode\xcd\x08\x99" in a  # THREE.LoopRepeat = 2201
    assert b"\xabrepetitions\xce\x7f\xff\xff\xff" in a  # 2^31 - 1
    return a


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A 2 s Scorbot run written by ``chop-drake simulate``."""
    folder = tmp_path_factory.mktemp("run")
    config = folder / "c.yaml"
    config.write_text(f"duration: {RUN_S}\n")
    out = folder / "run"
    assert main(["simulate", str(config), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def page(run_dir, tmp_path_factory):
    """``chop-drake animate`` of the run."""
    out = tmp_path_factory.mktemp("page") / "animation.html"
    assert main(["animate", str(run_dir), "--out", str(out), "--quiet"]) == 0
    return out


def _arm(joints, tmp_path):
    if joints == 3:
        return arms.arm_for_config({})
    axes = {2: "yy", 6: "zyyxyx"}[joints]
    urdf = tmp_path / f"arm{joints}.urdf"
    urdf.write_text(chain_urdf(f"arm{joints}", axes))
    return arms.arm_from_urdf(urdf)


@pytest.mark.parametrize("joints", [2, 3, 6])
def test_replay_writes_a_page_that_plays_and_loops(joints, tmp_path,
                                                   run_dir):
    arm = _arm(joints, tmp_path)
    assert arm.num_joints == joints
    if joints == 3:
        log, _ = animation.load_run(run_dir)
    else:
        log = synthetic_log(joints)
    out = tmp_path / "a.html"
    info = animation.write_animation(out, log, arm, fps=FPS)
    assert info["frames"] == int(RUN_S * FPS) + 1 and info["ghost"]
    html = out.read_text()
    a = assert_plays_and_loops(html)
    # A keyframe for every frame, the last at t = RUN_S.
    assert last_frame(a) == int(RUN_S * FPS)
    assert b"/drake/visualizer/ghost/" in a
    assert b"/drake/chop_drake/target" in a
    kinds = b"".join(messages(html))
    for path in (b"chop_drake/tool_trace", b"chop_drake/desired_path"):
        assert path in kinds


def test_replay_of_drakes_acrobot(tmp_path):
    """A URDF from elsewhere: Drake's Acrobot, end effector ``hand``."""
    from pydrake.common import FindResourceOrThrow

    arm = arms.arm_from_urdf(
        FindResourceOrThrow("drake/examples/acrobot/Acrobot.urdf"),
        end_effector="hand",
    )
    assert arm.joints == ("shoulder", "elbow")
    html, info = animation.animation_html(synthetic_log(2), arm)
    assert info["frames"] == int(RUN_S * FPS) + 1
    assert b"/Acrobot/lower_link" in assert_plays_and_loops(html)


def test_arm_for_config(tmp_path):
    """The Scorbot without a ``robot`` key (relative elbow); every shipped
    arm by name; any URDF with robot.urdf."""
    scorbot = arms.arm_for_config({})
    assert scorbot.joints == ("yaw", "shoulder", "elbow")
    assert arms.arm_for_config({"robot": {"name": "scorbot"}}).joints == (
        scorbot.joints)
    np.testing.assert_allclose(scorbot.positions([0.1, 0.2, 0.5]),
                               [0.1, 0.2, 0.3])  # The relative elbow.
    puma = arms.arm_for_config({"robot": {"name": "puma560"}})
    assert len(puma.joints) == 6 and puma.to_positions is None
    assert arms.arm_for_config({"robot": {"name": "planar2"}}).joints == (
        "shoulder", "elbow")
    urdf = tmp_path / "arm6.urdf"
    urdf.write_text(chain_urdf("arm6", "zyyxyx"))
    arm = arms.arm_for_config({"robot": {"urdf": str(urdf),
                                         "end_effector": "tool"}})
    assert arm.joints == tuple(f"j{i}" for i in range(6))


def test_the_scorbot_drawn_is_the_controllers_scorbot(run_dir):
    """URDF positions q = T^-1 delta put the URDF's tool where eq 52's
    forward kinematics (log p) has it."""
    from pydrake.systems.framework import DiagramBuilder

    from chop_drake.systems.visualization import add_arm_scene

    log, config = animation.load_run(run_dir)
    scene = add_arm_scene(DiagramBuilder(), arms.arm_for_config(config))
    p = [scene.positions.tool_position(scene.positions.q_of(d))
         for d in log["delta"]]
    np.testing.assert_allclose(p, log["p"], atol=1e-12)


def test_joints_follow_the_controllers_order(tmp_path):
    """delta_i drives joint ``joints[i]``, whatever the URDF's order."""
    from pydrake.systems.framework import DiagramBuilder

    from chop_drake.systems.visualization import add_arm_scene

    urdf = tmp_path / "arm.urdf"
    urdf.write_text(chain_urdf("arm", "zyy"))
    arm = arms.arm_from_urdf(urdf, joints=("j2", "j0", "j1"))
    scene = add_arm_scene(DiagramBuilder(), arm, ghost=True)
    q = scene.positions.q_of([0.3, 0.1, 0.2], [1.0, 2.0, 3.0])
    plant = scene.plant
    for name, instance, value in [("j2", 0, 0.3), ("j0", 0, 0.1),
                                  ("j0", 1, 2.0), ("j1", 1, 3.0)]:
        model = plant.GetModelInstanceByName(
            ["arm", "ghost::arm"][instance])
        joint = plant.GetJointByName(name, model)
        assert q[joint.position_start()] == value


def _shipped_urdfs():
    return sorted((REPO / "models").glob("*.urdf"))


@pytest.mark.parametrize("urdf", _shipped_urdfs(), ids=lambda p: p.name)
def test_every_shipped_arm_replays_in_distinct_saturated_colours(urdf,
                                                                  tmp_path):
    from pydrake.geometry import Role
    from pydrake.systems.framework import DiagramBuilder

    from chop_drake.systems.visualization import add_arm_scene

    arm = arms.arm_from_urdf(urdf)
    scene = add_arm_scene(DiagramBuilder(), arm)
    inspector = scene.scene_graph.model_inspector()
    colors = {}
    for geometry in inspector.GetAllGeometryIds(Role.kIllustration):
        frame = inspector.GetName(inspector.GetFrameId(geometry))
        rgba = inspector.GetIllustrationProperties(geometry).GetProperty(
            "phong", "diffuse")
        colors.setdefault(frame, set()).add(tuple(rgba.rgba[:3]))
    assert len(colors) >= 2, colors
    for frame, rgbs in colors.items():
        for rgb in rgbs:
            saturation = (max(rgb) - min(rgb)) / max(max(rgb), 1e-9)
            assert saturation >= 0.6, (frame, rgb)
    firsts = [sorted(c)[0] for c in colors.values()]
    for i, a in enumerate(firsts):
        for b in firsts[:i]:
            assert np.abs(np.subtract(a, b)).max() >= 0.2, colors
    log = synthetic_log(arm.num_joints, seconds=0.5)
    info = animation.write_animation(tmp_path / "a.html", log, arm)
    assert info["frames"] == 16


# -- the command line --------------------------------------------------------
def _animate(args, capsys):
    rc = main(["animate", *map(str, args)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if rc != 0:
        assert err.startswith("chop-drake: error: "), err
    return rc, err


def _copy_run(run_dir, folder, log=None, metrics=True):
    folder.mkdir()
    if metrics:
        (folder / "metrics.json").write_bytes(
            (run_dir / "metrics.json").read_bytes())
    if log is not None:
        np.savez(folder / "log.npz", **log)
    return folder


def test_cli_bad_input_exits_2(run_dir, tmp_path, capsys):
    out = tmp_path / "a.html"
    log, _ = animation.load_run(run_dir)
    assert _animate([tmp_path / "missing", "--out", out], capsys)[0] == 2
    no_metrics = _copy_run(run_dir, tmp_path / "m", log, metrics=False)
    rc, err = _animate([no_metrics, "--out", out], capsys)
    assert rc == 2 and "metrics.json" in err
    garbage = _copy_run(run_dir, tmp_path / "g")
    (garbage / "log.npz").write_bytes(b"\x00\xff not a zip")
    rc, err = _animate([garbage, "--out", out], capsys)
    assert rc == 2 and "log.npz" in err
    no_delta = _copy_run(run_dir, tmp_path / "d", {"t": log["t"]})
    rc, err = _animate([no_delta, "--out", out], capsys)
    assert rc == 2 and "'delta'" in err
    two = _copy_run(run_dir, tmp_path / "w",
                    {"t": log["t"], "delta": log["delta"][:, :2]})
    rc, err = _animate([two, "--out", out], capsys)
    assert rc == 2 and "(N, 3)" in err
    backwards = _copy_run(run_dir, tmp_path / "b",
                          {"t": log["t"][::-1], "delta": log["delta"]})
    assert _animate([backwards, "--out", out], capsys)[0] == 2
    for fps in ("0", "-1", "nan", "1e9"):
        rc, err = _animate([run_dir, "--out", out, "--fps", fps], capsys)
        assert rc == 2 and "--fps" in err
    assert not out.exists()


def test_cli_writes_and_refuses_to_overwrite(run_dir, tmp_path, capsys):
    out = tmp_path / "a.html"
    assert _animate([run_dir, "--out", out], capsys)[0] == 0
    first = out.stat().st_mtime_ns
    rc, err = _animate([run_dir, "--out", out], capsys)
    assert rc == 2 and "--force" in err and out.stat().st_mtime_ns == first
    assert _animate([run_dir, "--out", out, "--force", "--no-ghost"],
                    capsys)[0] == 0
    assert b"/ghost/" not in b"".join(messages(out.read_text()))


def test_cli_diverged_run_is_cut_at_its_first_nonfinite_sample(
        run_dir, tmp_path, capsys):
    log, _ = animation.load_run(run_dir)
    log = dict(log)
    log["delta"] = log["delta"].copy()
    log["delta"][100:] = np.nan
    folder = _copy_run(run_dir, tmp_path / "r", log)
    out = tmp_path / "a.html"
    assert _animate([folder, "--out", out, "--quiet"], capsys)[0] == 0
    frames = animation.frame_times(0.0, log["t"][99], FPS).size
    assert frames == 30
    assert last_frame(assert_plays_and_loops(out.read_text())) == frames - 1


@pytest.mark.parametrize("allow, rc", [("meshcat", 0), ("none", 2)])
def test_cli_under_drake_allow_network(run_dir, tmp_path, allow, rc):
    proc = subprocess.run(
        [sys.executable, "-m", "chop_drake.cli", "animate", str(run_dir),
         "--out", str(tmp_path / "a.html")],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
        env=dict(os.environ, DRAKE_ALLOW_NETWORK=allow),
    )
    assert proc.returncode == rc, proc.stderr
    assert "Traceback" not in proc.stderr
    if rc:
        assert "DRAKE_ALLOW_NETWORK=meshcat" in proc.stderr


# -- the live view -----------------------------------------------------------
def test_live_view_shows_the_run_without_changing_it():
    from chop_drake.configuration import load_config
    from chop_drake.diagram import build_diagram
    from chop_drake.simulation import simulate

    config = load_config(data="duration: 0.5")
    meshcat = make_meshcat(quiet=True)
    handles = build_diagram(config, meshcat=meshcat)
    live = simulate(config, handles=handles)
    plain = simulate(config)
    assert live.status == plain.status == "ok"
    np.testing.assert_allclose(live.log["delta"], plain.log["delta"],
                               atol=1e-9)
    for path in ("visualizer/scorbot_er/forearm",
                 "visualizer/ghost/scorbot_er/forearm",
                 "chop_drake/tool_trace", "chop_drake/desired_path"):
        assert meshcat.HasPath(f"/drake/{path}"), path


def test_simulate_meshcat_flag(tmp_path, capsys):
    config = tmp_path / "c.yaml"
    config.write_text("duration: 0.2\n")
    rc = main(["simulate", str(config), "--out", str(tmp_path / "o"),
               "--quiet", "--meshcat"])
    assert rc == 0
    assert "meshcat: open http://localhost:" in capsys.readouterr().err
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["status"] == "ok"


# -- in a real browser -------------------------------------------------------
def _chromium():
    from chop_drake.analysis.browser import find_chromium

    exe = find_chromium()
    if exe is None:
        pytest.fail(
            "no chromium found (on PATH, or $CHROMIUM): the browser tests "
            "need Debian's chromium "
            "(.ci/run installs it: apt-get install -y chromium)",
            pytrace=False,
        )
    return exe


@pytest.fixture(scope="module")
def browser():
    from chop_drake.analysis.browser import HeadlessChromium

    with HeadlessChromium(executable=_chromium()) as b:
        yield b


def pixels(png):
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")) / 255.0


def saturated(img):
    """Pixels of a saturated colour: the arm's links (Meshcat's background
    and grid are grey)."""
    top, bottom = img.max(axis=2), img.min(axis=2)
    return (top > 0.15) & ((top - bottom) / np.maximum(top, 1e-9) > 0.45)


def assert_drawn(png):
    """The arm is drawn: >= 3000 saturated pixels in >= 3 hues."""
    img = pixels(png)
    mask = saturated(img)
    r, g, b = (img[..., i][mask] for i in range(3))
    hue = np.degrees(np.arctan2(np.sqrt(3.0) * (g - b), 2 * r - g - b))
    counts = np.histogram(hue % 360.0, bins=12, range=(0.0, 360.0))[0]
    assert mask.sum() >= 3000, f"{mask.sum()} saturated pixels"
    assert (counts >= 150).sum() >= 3, f"hue histogram {counts}"


def assert_changes(a, b):
    """>= 500 pixels differ (by > 0.15 in a channel) between two shots."""
    changed = (np.abs(pixels(a) - pixels(b)).max(axis=2) > 0.15).sum()
    assert changed >= 500, f"only {changed} pixels changed"


def assert_drawn_and_moving(browser):
    """Two screenshots 0.8 s apart: the arm drawn in both, and moved."""
    png1 = browser.screenshot()
    time.sleep(0.8)
    png2 = browser.screenshot()
    assert_drawn(png1)
    assert_drawn(png2)
    assert_changes(png1, png2)


def _now(browser):
    """(page clock, animation time, playing), read at once; the animation
    is brought up to date first (as the page's next frame would), so that
    a slow software renderer does not make the time stale."""
    from chop_drake.analysis.browser import ANIMATION_TIME

    return browser.evaluate(
        f"(viewer.animator.update(), [performance.now() / 1000, "
        f"{ANIMATION_TIME}, viewer.animator.playing])"
    )


def test_page_plays_in_a_real_browser(page, browser):
    from chop_drake.analysis.browser import ANIMATION_TIME

    start = time.monotonic()
    browser.requests.clear()
    browser.open(page, wait_for=f"{ANIMATION_TIME} !== null")
    clock0, anim0, playing = _now(browser)
    # From t = 0: never ahead of the page's own age (performance.now()
    # counts from the page's start).
    assert playing and 0.0 <= anim0 <= clock0 + 0.01, (anim0, clock0)
    duration = browser.evaluate("viewer.animator.duration")
    assert abs(duration - RUN_S) < 1e-9, duration
    time.sleep(0.5)
    clock1, anim1, _ = _now(browser)
    rate = (anim1 - anim0) / (clock1 - clock0)
    assert 0.9 < rate < 1.1, f"{rate:.3f} simulated s per s"
    assert_drawn_and_moving(browser)
    # After the run's duration it starts again (and keeps playing).
    while _now(browser)[0] < clock0 + RUN_S + 0.8:
        time.sleep(0.05)
    clock, anim, playing = _now(browser)
    expected = (anim0 + clock - clock0) % RUN_S
    assert playing and abs(anim - expected) < 0.3, (anim, expected)
    time.sleep(0.3)
    clock_later, anim_later, _ = _now(browser)
    rate = (anim_later - anim) / (clock_later - clock)
    assert 0.9 < rate < 1.1, f"after the first loop: {rate:.3f} s per s"
    local = [u for u in browser.requests
             if not u.startswith(("file:", "data:"))]
    assert not local, local
    print(f"browser test: {time.monotonic() - start:.1f} s")


def test_checks_fail_on_a_blank_page(browser):
    browser.open("about:blank")
    time.sleep(0.3)
    png = browser.screenshot()
    with pytest.raises(AssertionError, match="saturated"):
        assert_drawn(png)
    with pytest.raises(AssertionError, match="changed"):
        assert_changes(png, browser.screenshot())


def test_checks_fail_on_a_frozen_page(browser, tmp_path):
    """The arm drawn, not animated: drawn, but no change."""
    from pydrake.geometry import MeshcatVisualizer
    from pydrake.systems.framework import DiagramBuilder

    from chop_drake.systems.meshcat_drawing import set_camera
    from chop_drake.systems.visualization import add_arm_scene

    meshcat = make_meshcat(quiet=True)
    builder = DiagramBuilder()
    arm = arms.arm_for_config({})
    scene = add_arm_scene(builder, arm, state_size=3)
    builder.ExportInput(scene.positions.GetInputPort("state"))
    MeshcatVisualizer.AddToBuilder(builder, scene.scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    delta = np.array([0.2, 0.8, -0.5])
    diagram.get_input_port().FixValue(context, delta)
    diagram.ForcedPublish(context)
    set_camera(meshcat, scene.positions.body_origins(
        scene.positions.q_of(delta)))
    frozen = tmp_path / "frozen.html"
    frozen.write_text(meshcat.StaticHtml())
    browser.open(frozen, wait_for="typeof viewer !== 'undefined'")
    time.sleep(0.5)
    first = browser.screenshot()
    time.sleep(1.0)
    second = browser.screenshot()
    assert_drawn(first)
    with pytest.raises(AssertionError, match="changed"):
        assert_changes(first, second)


@pytest.mark.parametrize("arm", ["planar2", "puma560"])
def test_other_shipped_arms_are_drawn_in_a_real_browser(arm, browser,
                                                        tmp_path):
    """Each shipped arm's default scenario (2 s), replayed: the page shows
    the arm (saturated pixels in three hues) and it moves (the Scorbot's
    page is checked in full above)."""
    from chop_drake.analysis.browser import ANIMATION_TIME

    config = tmp_path / "c.yaml"
    config.write_text(f"robot: {{name: {arm}}}\nduration: 2.0\n")
    run = tmp_path / "run"
    assert main(["simulate", str(config), "--out", str(run), "--quiet"]) == 0
    out = tmp_path / "animation.html"
    assert main(["animate", str(run), "--out", str(out), "--quiet"]) == 0
    browser.open(out, wait_for=f"{ANIMATION_TIME} !== null")
    assert_drawn_and_moving(browser)
