"""The array-like type the core's public signatures accept: a scalar, a sequence or an array."""

from __future__ import annotations

from typing import Sequence, Union

import numpy as np

ArrayLike = Union[float, Sequence[float], np.ndarray]
