"""The phenomenological models MR-damper engineers fit today, fitted beside the mechanistic one.

``bouc_wen`` (the simple Bouc-Wen model) and ``spencer`` (Spencer et al. 1997's modified
Bouc-Wen with its first-order command filter), with the parameters that carry the field
linear in the control, fitted to the same recordings with the same hold-out split as the
seed model, so a report can show them side by side (docs/design.md section 6, "Peers").

>>> from hybridsim import peers
>>> sorted(peers.PEERS)
['bouc_wen', 'spencer']
"""

from hybridsim.peers.fit import PeerFit, fit_peer, peer_forces
from hybridsim.peers.models import PEERS, PeerModel, PeerParameter

__all__ = ["PEERS", "PeerFit", "PeerModel", "PeerParameter", "fit_peer", "peer_forces"]
