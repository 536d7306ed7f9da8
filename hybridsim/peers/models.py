"""The peer models' parameters: names, units, kernel slots, and which a fit frees."""

from __future__ import annotations

from dataclasses import dataclass

from hybridsim.kernels import peers as kernel


@dataclass(frozen=True)
class PeerParameter:
    """One parameter of a peer model.

    Attributes
    ----------
    name : str
        With its unit in the name; ``per_unit`` is per unit of the control (A, V or kV/mm).
    slot : int
        Its place in the kernel's parameter vector (``hybridsim.kernels.peers.P_*``).
    description : str
    positive : bool
        Fitted in log space; else linearly within ``BETA_RATIO_BOUNDS`` (the one such parameter is
        ``beta_over_gamma``: the kernel's beta is that times gamma).
    """

    name: str
    slot: int
    description: str
    positive: bool = True


@dataclass(frozen=True)
class PeerModel:
    """A peer model: the kernel code, the parameters a fit frees and the fixed ones.

    Attributes
    ----------
    name : str
    code : int
        ``PEER_BOUC_WEN`` or ``PEER_SPENCER``.
    free : tuple of PeerParameter
        Fitted; the positive ones in log space.
    fixed : dict
        ``{slot: value}``: ``A = 1`` (``alpha``, ``gamma``, ``beta`` and ``A`` are redundant up to
        the scale of ``z``, so one is fixed) and ``n = 2``, as in Spencer et al. 1997.
    """

    name: str
    code: int
    free: tuple
    fixed: dict


_COMMON = (
    PeerParameter("alpha_a_N_m", kernel.P_ALPHA_A, "Bouc-Wen force per unit z, at zero control"),
    PeerParameter("alpha_b_N_m_per_unit", kernel.P_ALPHA_B, "its rise per unit of control"),
    PeerParameter("c0_a_N_s_m", kernel.P_C0_A, "viscous coefficient c0 at zero control"),
    PeerParameter("c0_b_N_s_m_per_unit", kernel.P_C0_B, "its rise per unit of control"),
    PeerParameter("k0_N_m", kernel.P_K0, "stiffness k0"),
    PeerParameter("gamma_per_m2", kernel.P_GAMMA, "hysteresis shape gamma"),
    PeerParameter("beta_over_gamma", kernel.P_BETA, "hysteresis shape beta as a multiple of gamma", positive=False),
)
#: Bounds of beta / gamma.  z stays bounded for beta > -gamma; near -gamma the loading branch stops
#: saturating, and a fit that goes there predicts small strokes badly (hold-out NRMSE 0.54 against 0.15
#: on the measured MR set), so beta >= -gamma / 2.
BETA_RATIO_BOUNDS = (-0.5, 2.0)
#: The command filter's rate, freed when the control switches within a recording.
FILTER = PeerParameter("eta_per_s", kernel.P_ETA, "first-order command filter rate eta (1 / time constant)")
_FIXED = {kernel.P_A: 1.0, kernel.P_N: 2.0, kernel.P_ETA: 0.0}

PEERS = {
    "bouc_wen": PeerModel("bouc_wen", kernel.PEER_BOUC_WEN, _COMMON, dict(_FIXED)),
    "spencer": PeerModel(
        "spencer",
        kernel.PEER_SPENCER,
        _COMMON + (
            PeerParameter("c1_a_N_s_m", kernel.P_C1_A, "low-speed viscous coefficient c1 at zero control"),
            PeerParameter("c1_b_N_s_m_per_unit", kernel.P_C1_B, "its rise per unit of control"),
            PeerParameter("k1_N_m", kernel.P_K1, "accumulator stiffness k1"),
        ),
        dict(_FIXED),
    ),
}
