"""The compiled plant loop: the loop and its numpy fallback (:mod:`.loop`), the numba entry points
(:mod:`.compiled`), the right-hand side (:mod:`.rhs`) and the steering path (:mod:`.steer`)."""
