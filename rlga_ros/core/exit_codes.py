"""Process exit codes, one table for ``rlga`` (learn, demo, launch, ...) and the nodes alike.

Shells and CI tell the outcomes apart by these numbers; README.md ("Exit codes") documents them.
"""

from __future__ import annotations

OK = 0
"""Done: converged / finished; a node without a goal of its own (sim, encoder, executor, recorder)
stopped by SIGINT/SIGTERM; ``rlga launch execute*`` stopped by Ctrl-C with every node stopping cleanly."""
FAILURE = 1
"""Something failed: a node died or did not stop cleanly, a final save failed, a policy failed."""
USAGE = 2
"""Usage or bad input: unknown option, invalid parameter, file, map or value (argparse also uses 2)."""
NOT_CONVERGED = 3
"""Learning ran to its budget without converging (the artefacts are saved)."""
INTERRUPTED = 130
"""A run with a goal (learning) was stopped by SIGINT/SIGTERM before reaching it (128 + SIGINT);
what was learnt is saved."""

NAMES = {
    OK: "ok",
    FAILURE: "failure",
    USAGE: "usage or bad input",
    NOT_CONVERGED: "not converged",
    INTERRUPTED: "interrupted",
}


def describe(code: int) -> str:
    """``'3 (not converged)'``; a negative ``Popen.returncode`` -N is 'killed by signal N'."""
    if code < 0:
        import signal

        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"{code} ({NAMES[code]})" if code in NAMES else str(code)


def learning(converged: bool) -> int:
    """The code of a learning run that reached its end: OK or NOT_CONVERGED."""
    return OK if converged else NOT_CONVERGED
