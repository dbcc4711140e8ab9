"""Types of the compiled kernel ``fluxcal.pipeline._ckernel`` (``_ckernel.c``, built by ``setup.py``)."""

from typing import Any

#: The argument layout of :func:`correct` (``fluxcal.pipeline.chain._KERNEL_ABI`` must equal it).
KERNEL_ABI: int
#: The quality rows left NaN (``fluxcal.pipeline.quality.NAN_MASK``).
NAN_MASK: int
#: The quality bits by name (``fluxcal.pipeline.quality.BITS``).
BITS: dict[str, int]
#: SHA-256 of the ``_ckernel.c`` it was built from ("" when built without ``setup.py``).
SOURCE_SHA256: str

def correct(*args: Any) -> None:
    """The fused kernel on one chunk, in place: the 52 positional arguments of
    ``fluxcal.pipeline._kernels._correct`` in its order (built by ``fluxcal.pipeline.chain._run_kernel``);
    raises TypeError or ValueError, having written nothing, on an argument of the wrong type or shape or
    an index outside the tables; drops the GIL while it runs."""
