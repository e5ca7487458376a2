"""Every object of the default ``ycb`` set loads from the shipped hulls (no CoACD) and rests stably on a
the benchmark's own table (the scene :class:`sim.Simulator` builds): dropped from 5 cm it settles within 2 s,
then for 0.5 s neither sinks > 2 mm into the table nor moves its centre of mass faster than 1 mm/s."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from assets.sets import load_object_set
from sim import SimConfig, Simulator

DROP_M = 0.05
SETTLE_S = 2.0
WATCH_S = 0.5
MAX_SINK_M = 0.002
MAX_SPEED_M_S = 0.001


def _cases():
    from assets.catalog import default_ycb_rows

    return [row.ycb_name for row in default_ycb_rows()]


@pytest.fixture(scope="module")
def ycb(tmp_path_factory):
    import os

    old = os.environ.get("GRASPFOM_CACHE")
    os.environ["GRASPFOM_CACHE"] = str(tmp_path_factory.mktemp("empty_cache"))  # shipped data only
    try:
        s = load_object_set("ycb")
        assert s.missing_hulls() == ()
        yield s
    finally:
        if old is None:
            os.environ.pop("GRASPFOM_CACHE")
        else:
            os.environ["GRASPFOM_CACHE"] = old


def _drop(asset, R: np.ndarray) -> Simulator:
    """The benchmark's own scene (table, contact settings, options; the floating hand parked out of the way)
    with ``asset`` rotated by ``R`` and its lowest hull point ``DROP_M`` above the table at the origin.

    Sleeping is off: a sleeping object has zero velocity by definition, and the test is about the contacts."""
    lowest = min(float((p.vertices @ R.T)[:, 2].min()) for p in asset.collision)
    T_world_obj = np.eye(4)
    T_world_obj[:3, :3] = R
    T_world_obj[2, 3] = DROP_M - lowest
    return Simulator([asset], [T_world_obj], SimConfig(robot="floating", sleep=False))


def _watch(sim: Simulator, settle_s: float) -> tuple[float, float, float]:
    """Steps ``settle_s``, then ``WATCH_S`` more; returns (max com speed [m/s], lowest, highest low point [m])."""
    model, data = sim.model, sim.data
    body = int(sim.index.obj_body[0])
    sim.step(int(settle_s / model.opt.timestep))
    speeds, lows = [], []
    vel = np.zeros(6)
    for _ in range(int(WATCH_S / model.opt.timestep)):
        sim.step(1)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)
        r_com = data.xipos[body] - data.xpos[body]  # velocity of the centre of mass, world frame
        speeds.append(np.linalg.norm(vel[3:] + np.cross(vel[:3], r_com)))
        lows.append(sim.lowest_point(0))
    assert np.all(np.isfinite(data.qpos))
    return max(speeds), min(lows), max(lows)


#: The thin-walled containers whose first decomposition filled their cavity, decomposed again without the
#: 16-part cap (assets.hulls.CoacdParams.refine_volume_ratio).
REFINED = {"024_bowl", "025_mug", "065-b_cups", "065-d_cups"}


def test_every_ycb_object_loads_with_properties(ycb):
    assert len(ycb) == 23
    for name in ycb.names:
        a = ycb.get(name)
        assert a.metadata["hull_origin"] == "shipped"
        assert 1 <= len(a.collision) <= (300 if name in REFINED else 16), (name, len(a.collision))
        assert all(len(p.vertices) <= 64 + 8 for p in a.collision)
        assert 0.005 < a.mass < 1.0 and np.all(np.linalg.eigvalsh(a.inertia) > 0)
        assert a.friction == 0.8 and a.graspnet_id is not None


@pytest.mark.parametrize("name", _cases())
def test_ycb_object_rests_stably(ycb, name):
    speed, low, high = _watch(_drop(ycb.get(name), np.eye(3)), SETTLE_S)
    assert high < 0.5e-3, f"{name} has not landed: lowest hull point {1000 * high:.2f} mm above the table"
    assert -low < MAX_SINK_M, f"{name} sinks {-1000 * low:.2f} mm into the table"
    assert speed < MAX_SPEED_M_S, f"{name} still moves at {1000 * speed:.2f} mm/s after {SETTLE_S} s"


@pytest.mark.parametrize("name", ["005_tomato_soup_can", "010_potted_meat_can", "024_bowl", "025_mug",
                                  "032_knife", "065-d_cups"])
def test_flat_and_thin_objects_rest_in_any_yaw(ycb, name):
    """Objects whose resting contact set can flicker (flat bottoms, a blade edge, a handle) stay below the
    jitter limit for several yaws, not only for the file orientation."""
    asset = ycb.get(name)
    for yaw in (0.7, 2.1, 4.0):
        c, s = np.cos(yaw), np.sin(yaw)
        speed, low, _ = _watch(_drop(asset, np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])), SETTLE_S)
        assert -low < MAX_SINK_M and speed < MAX_SPEED_M_S, (name, yaw, speed, low)
