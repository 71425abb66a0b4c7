"""``brake-jitter``: the jitter and fault-injection suite (its cases: :mod:`tools.campaign`)."""
