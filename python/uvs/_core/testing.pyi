"""Type stubs of `uvs._core.testing`: kernels exported only for the test suite
(crates/uvs-py/src/testing.rs); not part of the public API."""

import numpy as np
import numpy.typing as npt

from uvs._core import Scenario

ArrayLike = npt.ArrayLike
F64Array = npt.NDArray[np.float64]

def sim_plant_rollout(
    scenario: Scenario | str, urdf: str, tau: ArrayLike
) -> tuple[F64Array, F64Array]: ...
def echo_vector(q: ArrayLike) -> F64Array: ...
def echo_vector_unnamed(q: ArrayLike) -> F64Array: ...
