"""The packed parameter layout of the numba kernels: which slot of ``fp`` (floats) and ``ip`` (ints)
holds what. One module of its own so that :mod:`.compiled` (which packs them, without numba) and
:mod:`.kernels` (which reads them, with numba) share it without importing each other.
"""

# indices into the packed float parameter vector ``fp``
(
    F_MAXR,
    F_MINR,
    F_SIG_M,
    F_SIG_REL,
    F_PSPEC,
    F_SOFT,
    F_INC_LO,
    F_INC_W,
    F_COS_CRIT,
    F_RADIUS,
    F_WALL_R,
    F_SLOP,
    F_BIASC,
    F_DT,
    F_VMAX,
    F_WMAX,
    F_DMIN,
    F_DMAX,
    F_NEG,
    F_LO,
    F_HI,
    F_INV,
    F_LIN,
) = range(23)
N_FP = 23
# indices into the packed int parameter vector ``ip``
I_N, I_K, I_SUB, I_ITER, I_P, I_LIMIT, I_NFRONT = range(7)
N_IP = 7
