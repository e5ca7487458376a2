"""Named protocols: the table matches the code, a changed protocol is refused, short runs are marked."""

import dataclasses
import json

import pytest

from benchmarks.analysis.leaderboard import leaderboard
from benchmarks.cli import main
from benchmarks.run.protocols import PROTOCOLS, check_protocol, current_fingerprints, protocol, run_protocol
from graspfom.errors import ConfigError


@pytest.mark.parametrize("name", sorted(PROTOCOLS))
def test_every_protocol_still_describes_the_code(name):
    # Failing here means the physics or the objects changed: define a new protocol version, do not edit this one.
    p = protocol(name)
    assert current_fingerprints(p) == (p.physics, p.objects)
    assert p.name.rsplit("-v", 1)[1].isdigit() and p.episodes >= 200 and p.env_kwargs["robot"] == "panda"


def test_a_protocol_whose_physics_changed_is_refused():
    p = dataclasses.replace(protocol("pile-seen-v2"), physics="0" * 64)
    with pytest.raises(ConfigError, match="new version"):
        check_protocol(p)
    with pytest.raises(ConfigError, match="defined"):
        protocol("pile-seen-v0")
    with pytest.raises(ConfigError, match="retired.*pile-seen-v2"):
        protocol("pile-seen-v1")


def test_a_shortened_run_is_marked_unofficial_on_the_leaderboard(tmp_path, capsys):
    out = tmp_path / "topdown"
    summary = run_protocol("pile-novel-v2", "topdown", out, episodes=1, workers=1, progress=False)
    stamp = json.loads((out / "protocol.json").read_text())
    assert stamp["protocol"] == "pile-novel-v2" and stamp["official"] is False and summary["episodes"] == 1
    table = leaderboard([out])
    assert "pile-novel-v2 (1 of 200 episodes, unofficial)" in table and "| topdown |" in table
    assert main(["protocol", "list"]) == 0 and "single-v2" in capsys.readouterr().out
    assert main(["leaderboard", str(out)]) == 0
