"""Which of DSOM-Q's traced keys its configuration never reads (the inert-key rule)."""

from __future__ import annotations

from typing import Any

import numpy as np

NEVER_GROWS = 1e29  # an n_b this large is never reached (the counters stop at 2**24 updates)


def unread_fields(dim_growth: Any, hyper: Any | None) -> dict[str, str]:
    """DSOM-Q hyper fields never read -> why: ``n_p`` without perceptual growth
    (``dim_growth``); with ``hyper``, ``eps_l`` when ``n_b <= 0`` grows at init and
    ``eps_l_after`` when ``n_b`` is never reached."""
    out = {}
    if not dim_growth:
        out["n_p"] = (
            "learner.n_p is read only with perceptual growth (dim_growth); "
            "use perception='grow' to sweep it"
        )
    n_b = float(np.asarray(hyper.n_b)) if hyper is not None else 1.0  # None: static only
    if n_b <= 0:
        out["eps_l"] = (
            "learner.eps_l is the rate before motor growth and n_b <= 0 "
            "grows at init; sweep eps_l_after (or set n_b > 0)"
        )
    elif n_b >= NEVER_GROWS:
        out["eps_l_after"] = (
            "learner.eps_l_after is the rate after motor growth and "
            f"n_b = {n_b:g} is never reached; sweep eps_l (or lower n_b)"
        )
    return out
