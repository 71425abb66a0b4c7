# Temporary, untracked: the bench's stop functions with the compiled codec switched off.
from dbc import codec as _codec

_codec.built_factories = lambda database: None
from tools.bench.sim import StopCase, run_direct_stop, run_sim_stop  # noqa: E402,F401
