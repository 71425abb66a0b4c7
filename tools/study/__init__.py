"""``brake-study``: the chattering study, its report and figures, and the real-bus study."""
