"""What a campaign saved while it ran: every ``results.json`` of the bus or simulated target's
:meth:`tools.jitter.output.ResultsFile.save_running`, read back as written."""

from __future__ import annotations

import json
from typing import Any

import pytest

from tools.campaign import save_throttle
from tools.jitter import output


def saved_documents(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """The list every save of the campaign then appends its document to (each finished case
    saved: the throttle's gap is 0)."""
    saved: list[dict[str, Any]] = []
    real = output.ResultsFile.save_running

    def save_running(self: output.ResultsFile, rows: Any) -> None:
        real(self, rows)
        saved.append(json.loads(self.path.read_text(encoding="utf-8")))

    monkeypatch.setattr(output.ResultsFile, "save_running", save_running)
    monkeypatch.setattr(save_throttle, "SAVE_GAP_FACTOR", 0.0)
    return saved
