"""The node command lines: ``brake-ecu``, ``brake-plant`` and ``brake-keygen``."""
