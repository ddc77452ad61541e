"""Pinned CPU code paths: the environment under which training repeats to the byte on x86-64.

numpy, OpenBLAS, torch and MKL choose their kernels by the CPU they run on (AVX2, AVX-512, an
AMD or an Intel core), and the kernels round differently: a training run that repeats itself
to the byte on one machine parts from the same run on another within a few dozen episodes.
Each variable below makes its library take one code path wherever it runs (on x86-64 with
AVX2 and FMA, which Intel's cores since 2013 and AMD's since 2015 have). ``make policies`` and
``make evaluate`` run under them, and the training code keeps the network's convolutions off
oneDNN (whose kernels are chosen per CPU too; see :mod:`hexplan.rl.networks`).

Run any command under them::

    python -m hexplan.pinned hexplan train --terrain slope --out policies

They must be set before the process starts: numpy and OpenBLAS read theirs when numpy is
imported, torch its capability at its first operation (MKL reads ``MKL_CBWR`` at its first
call).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence

__all__ = ["PINNED_ENVIRONMENT", "main", "note_if_unpinned", "pinned_environment", "unpinned"]

#: The variables and their values (each library's documented switch).
PINNED_ENVIRONMENT: dict[str, str] = {
    # MKL's conditional numerical reproducibility: the same results on every x86 CPU (torch's
    # matrix products; the default path differs between AMD and Intel cores)
    "MKL_CBWR": "COMPATIBLE",
    # torch's own kernels: the AVX2 set, also on machines that have AVX-512
    "ATEN_CPU_CAPABILITY": "avx2",
    # numpy's ufuncs: no AVX-512 loops (their sin, exp, ... round unlike the AVX2 ones)
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    # numba's kernels (hexplan._jit): no Intel SVML vector maths, whose atan2, hypot, ...
    # round unlike the C library's (numba takes SVML wherever its runtime is installed)
    "NUMBA_DISABLE_INTEL_SVML": "1",
    # numpy's OpenBLAS (matrix products of 2+ rows, linalg.solve): the Haswell kernels, which
    # it takes on AVX2 cores; an AVX-512 core would take SkylakeX's, a core without FMA
    # Sandybridge's, and each rounds the small products differently
    "OPENBLAS_CORETYPE": "Haswell",
}


def unpinned(environ: Mapping[str, str] | None = None) -> list[str]:
    """The names of :data:`PINNED_ENVIRONMENT` that ``environ`` (default ``os.environ``) does
    not set to their pinned value."""
    env = os.environ if environ is None else environ
    return [k for k, v in PINNED_ENVIRONMENT.items() if env.get(k) != v]


def note_if_unpinned(program: str, what: str) -> bool:
    """Print a note to stderr when this process is not pinned; returns whether it was.

    ``program`` names the command (``"hexplan train"``), ``what`` what may differ elsewhere.
    """
    loose = unpinned()
    if loose:
        print(
            f"[{program.split()[-1]}] note: {', '.join(loose)} not pinned: {what} may differ on "
            f"another CPU; `python -m hexplan.pinned {program} ...` pins them",
            file=sys.stderr,
            flush=True,
        )
    return not loose


def pinned_environment(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """A copy of ``environ`` (default ``os.environ``) with the pinned variables set, for a
    child process."""
    env = dict(os.environ if environ is None else environ)
    env.update(PINNED_ENVIRONMENT)
    return env


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hexplan.pinned COMMAND [ARGS...]``: run COMMAND under the pinned variables
    (it replaces this process)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(f"usage: python -m hexplan.pinned COMMAND [ARGS...]\n\n{__doc__}", file=sys.stderr)
        return 0 if args else 2
    try:
        os.execvpe(args[0], args, pinned_environment())
    except OSError as e:
        print(f"hexplan.pinned: cannot run {args[0]!r}: {e}", file=sys.stderr)
        return 127
    return 0  # pragma: no cover (execvpe does not return)


if __name__ == "__main__":
    sys.exit(main())
