"""Frames: the view-frustum test, when culling is allowed, and bit-identical culled images."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

mujoco = pytest.importorskip("mujoco")

from spr_reference.sim.frames import CULL_MARGIN, cullable, outside_view, render_raw  # noqa: E402


def _model(body: str = "", fovy: float = 90.0, camera: str = "", light: str = "", asset: str = "") -> object:
    xml = f"""
    <mujoco>
      <asset>{asset}</asset>
      <worldbody>
        <camera name="cam" pos="0 0 0" {camera or f'fovy="{fovy}"'}/>
        {light}
        {body}
      </worldbody>
    </mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def _outside(
    positions: list[tuple[float, float, float]], *, radius: float = 0.1, aspect: float = 1.0
) -> list[bool]:
    body = "".join(f'<geom type="sphere" size="{radius}" pos="{x} {y} {z}"/>' for x, y, z in positions)
    model = _model(body)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return outside_view(model, data, 0, aspect).tolist()


# The camera sits at the origin looking down -z (y up), fovy 90 degrees: the side planes are
# |x| = -z and |y| = -z; a sphere is outside a plane when its centre is farther than
# radius + CULL_MARGIN (0.12 m here) beyond it, i.e. |x| - 1 > 0.12 * sqrt(2) at z = -1.
EDGE = 1 + (0.1 + CULL_MARGIN) * math.sqrt(2)


@pytest.mark.parametrize(
    ("position", "aspect", "outside"),
    [
        ((0.0, 0.0, -1.0), 1.0, False),  # straight ahead
        ((0.0, 0.0, 1.0), 1.0, True),  # behind the camera
        ((0.0, 0.0, 0.1), 1.0, False),  # around the camera, partly ahead
        ((0.0, 0.0, 0.121), 1.0, True),  # just behind, margin included
        ((EDGE + 0.01, 0.0, -1.0), 1.0, True),  # beyond the right plane
        ((EDGE - 0.01, 0.0, -1.0), 1.0, False),  # straddling it
        ((-(EDGE + 0.01), 0.0, -1.0), 1.0, True),  # beyond the left plane
        ((0.0, EDGE + 0.01, -1.0), 1.0, True),  # above the top plane
        ((0.0, -(EDGE - 0.01), -1.0), 1.0, False),  # straddling the bottom plane
        ((1.5, 0.0, -1.0), 2.0, False),  # a wide image sees farther sideways
        ((1.5, 0.0, -1.0), 1.0, True),
        ((0.0, 1.5, -1.0), 2.0, True),  # ... but no higher
    ],
)
def test_a_sphere_is_outside_only_when_wholly_beyond_a_plane_of_the_frustum(
    position: tuple[float, float, float], aspect: float, outside: bool
) -> None:
    assert _outside([position], aspect=aspect) == [outside]


def test_a_plane_is_never_outside() -> None:
    model = _model('<geom type="plane" size="1 1 0.1" pos="0 0 50"/>')
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert model.geom_rbound[0] == 0
    assert outside_view(model, data, 0, 1.0).tolist() == [False]


@settings(max_examples=60, deadline=None)
@given(
    centre=st.tuples(*[st.floats(-3, 3).map(lambda v: round(v, 4))] * 3),  # as the XML writes them
    radius=st.floats(0.01, 0.5).map(lambda v: round(v, 4)),
    aspect=st.floats(0.5, 2.0),
)
def test_no_point_of_a_sphere_outside_the_view_is_in_it(
    centre: tuple[float, float, float], radius: float, aspect: float
) -> None:
    if not _outside([centre], radius=radius, aspect=aspect)[0]:
        return
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(200, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = np.asarray(centre) + radius * np.vstack([directions, np.eye(3), -np.eye(3)])
    ahead = -points[:, 2]
    tan_y = 1.0  # fovy 90
    inside = (
        (ahead > 0)
        & (np.abs(points[:, 0]) <= ahead * tan_y * aspect)
        & (np.abs(points[:, 1]) <= ahead * tan_y)
    )
    assert not inside.any()


def _cullable(model: object, **flags: int) -> int | None:
    scene = mujoco.MjvScene(model, maxgeom=100)
    for name, value in flags.items():
        scene.flags[getattr(mujoco.mjtRndFlag, name)] = value
    return cullable(model, scene, mujoco.MjvOption(), 0)


REFLECTIVE = '<material name="mirror" reflectance="0.5"/>'


@pytest.mark.parametrize(
    ("kwargs", "flags", "group"),
    [
        ({"body": '<geom type="sphere" size="0.1"/>'}, {}, 5),  # the last hidden group of MjvOption
        ({"light": '<light castshadow="true" pos="0 0 1"/>'}, {}, None),  # shadows from out of view
        ({"light": '<light castshadow="true" pos="0 0 1"/>'}, {"mjRND_SHADOW": 0}, 5),
        ({"light": '<light castshadow="false" pos="0 0 1"/>'}, {}, 5),
        ({"body": '<geom type="plane" size="1 1 .1" material="mirror"/>', "asset": REFLECTIVE}, {}, None),
        ({"body": '<geom type="box" size="1 1 .1" material="mirror"/>', "asset": REFLECTIVE}, {}, None),
        (
            {"body": '<geom type="plane" size="1 1 .1" material="mirror"/>', "asset": REFLECTIVE},
            {"mjRND_REFLECTION": 0},
            5,
        ),
        (  # a reflective plane in a hidden group reflects nothing
            {"body": '<geom type="plane" size="1 1 .1" material="mirror" group="4"/>', "asset": REFLECTIVE},
            {},
            5,
        ),
        ({"body": '<geom type="sphere" size=".1" material="mirror"/>', "asset": REFLECTIVE}, {}, 5),
        ({"camera": 'sensorsize="0.01 0.01" resolution="64 64" focal="0.01 0.01"'}, {}, None),
    ],
)
def test_culling_is_refused_where_a_geom_out_of_view_could_still_show(
    kwargs: dict[str, str], flags: dict[str, int], group: int | None
) -> None:
    assert _cullable(_model(**kwargs), **flags) == group


def test_culling_needs_a_hidden_geom_group() -> None:
    model = _model('<geom type="sphere" size="0.1"/>')
    options = mujoco.MjvOption()
    options.geomgroup[:] = 1
    assert cullable(model, mujoco.MjvScene(model, maxgeom=10), options, 0) is None


@pytest.mark.sim
def test_culled_frames_are_bit_identical_to_robosuite_renders() -> None:
    pytest.importorskip("robosuite")
    from spr_reference.sim.env import EnvConfig, make_env

    env = make_env("libero_object/0", EnvConfig(image_size=64, wrist=True))
    try:
        env.reset(0, render=False)
        sim = env.sim
        rng = np.random.default_rng(0)
        hidden = {"agentview": 0, "robot0_eye_in_hand": 0}
        for _ in range(6):
            for _ in range(3):
                env.step(rng.uniform(-1, 1, 7))
            for camera in hidden:
                camera_id = sim.model.camera_name2id(camera)
                hidden[camera] += int(outside_view(sim.model._model, sim.data._data, camera_id, 1.0).sum())
                sim._render_context_offscreen.gl_ctx.make_current()
                reference = sim.render(camera_name=camera, width=64, height=64, depth=True)
                culled = render_raw(sim, camera, 64, 64, depth=True)
                unculled = render_raw(sim, camera, 64, 64, depth=True, cull=False)
                for got in (culled, unculled):
                    np.testing.assert_array_equal(got[0], reference[0])
                    np.testing.assert_array_equal(got[1], reference[1])
        assert hidden["robot0_eye_in_hand"] > 0  # the wrist camera did leave geoms out
    finally:
        env.close()
