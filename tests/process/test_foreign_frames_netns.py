"""brake-plant over udp_multicast in a private namespace: its own frames come back as echoes
(dropped by the echo filter, never counted as another sender's), a spoofer's frames on its ids
are counted and named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers.netns import private_netns
from tests.process.procs import PY, popen_in

pytestmark = [pytest.mark.netns, pytest.mark.slow]

GROUP = "239.74.163.2"
PLANT = [PY, "-m", "plant", "-i", "udp_multicast", "-c", GROUP, "--speed-kmh", "200",
         "--wait-ecu-s", "0.3", "--timeout-s", "1.5"]  # fmt: skip


def test_own_echoes_are_not_foreign_and_a_spoofer_is(tmp_path: Path) -> None:
    with private_netns() as ns:
        alone = tmp_path / "alone.json"
        plant = popen_in(ns, [*PLANT, "--results", str(alone)])
        _, alone_err = plant.communicate(timeout=60)
        spoofed = tmp_path / "spoofed.json"
        plant = popen_in(ns, [*PLANT, "--results", str(spoofed)])
        spoofer = popen_in(ns, [PY, "-m", "tests.process.spoof_sender", GROUP, "--count", "200"])
        spoofer_out, spoofer_err = spoofer.communicate(timeout=60)
        _, spoofed_err = plant.communicate(timeout=60)
    assert spoofer.returncode == 0, spoofer_err
    assert json.loads(spoofer_out) == {"sent": 200}

    doc = json.loads(alone.read_text(encoding="utf-8"))
    # Parked and braking, every frame it sent came back to it: dropped, none counted.
    assert doc["wall"]["own_echoes_dropped"] > 50
    assert doc["foreign_on_own_ids"] == 0 and doc["stops"][0]["foreign_on_own_ids"] == 0
    assert "another sender" not in alone_err

    doc = json.loads(spoofed.read_text(encoding="utf-8"))
    count = doc["foreign_on_own_ids"]
    print(f"foreign frames on the plant's ids: {count} of 200 sent; {doc['wall']}")
    assert 0 < count <= 200
    assert doc["wall"]["own_echoes_dropped"] > 50
    assert f"brake-plant: warning: {count} frames on the ids the plant sends" in spoofed_err
