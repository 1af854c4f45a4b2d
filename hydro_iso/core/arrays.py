"""The array types of the project, defined once: ``FloatArray`` (real samples, any float width;
SI units, the unit in the name of the variable holding it) and ``ComplexArray`` (frequency
responses, spectra)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.floating[Any]]
ComplexArray = npt.NDArray[np.complexfloating[Any, Any]]
