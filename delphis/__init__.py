"""DELPHIS: a distributed mission executive for fleets of AUVs on lossy acoustic links.

The mission plan (BIIMAPS) lives in :mod:`delphis.plan`, its replicated runtime
state in :mod:`delphis.board`, the executive in :mod:`delphis.agent`, status
messages and channel models in :mod:`delphis.comms`, the discrete-event
simulator in :mod:`delphis.sim`, experiments in :mod:`delphis.experiments`,
real-time processes over LCM in :mod:`delphis.deploy` and the web viewer in
:mod:`delphis.viewer`.
"""

__version__ = "0.1.0"

from delphis._compiled import prefer_sources as _prefer_sources
from delphis._compiled import pure_python_requested as _pure_python_requested

if _pure_python_requested():
    _prefer_sources()  # run the sources of the compiled speed-up modules (see delphis.build_info)
