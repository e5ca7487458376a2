"""One message style for bad config numbers: "<Owner>.<field> must be ..., got ..." in every layer."""

import numpy as np
import pytest

from benchmarks.datagen.config import DatagenConfig
from envs.config import EnvConfig
from graspfom.errors import ConfigError
from graspfom.validation import check_choice, check_int, check_number
from sim import SimConfig


def test_bounds_and_types():
    assert check_number("A", "x", 0.5, 0.0, 1.0) == 0.5 and check_int("A", "n", np.int64(3), 1) == 3
    with pytest.raises(ConfigError, match=r"^A\.x must be a finite number in \(0\.0, 1\.0\], got 2\.0$"):
        check_number("A", "x", 2.0, 0.0, 1.0, high_inclusive=True)
    with pytest.raises(ConfigError, match=r"^A\.x must be a finite number >= 0\.0, got nan$"):
        check_number("A", "x", float("nan"), low=0.0, low_inclusive=True)
    with pytest.raises(ConfigError, match=r"^A\.n must be an integer >= 1, got True$"):
        check_int("A", "n", True, minimum=1)
    with pytest.raises(ConfigError, match=r"^A\.mode must be one of \['a', 'b'\], got 'c'$"):
        check_choice("A", "mode", "c", ("a", "b"))


@pytest.mark.parametrize("build, prefix", [
    (lambda: SimConfig(timestep=0.5), "SimConfig.timestep must be"),
    (lambda: EnvConfig(num_objects=0), "EnvConfig.num_objects must be"),
    (lambda: EnvConfig(robot="ur5"), "EnvConfig.robot must be one of"),
    (lambda: DatagenConfig(views=0), "DatagenConfig.views must be"),
])
def test_every_layer_names_owner_and_field(build, prefix):
    with pytest.raises(ConfigError, match="^" + prefix):
        build()
