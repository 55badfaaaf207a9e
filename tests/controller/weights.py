"""The stage weights a controller config gives (as the pilot builds them), for test problems."""

from __future__ import annotations

import numpy as np

from landerd.config import ControllerConfig
from landerd.types import StageWeights


def stage_weights(controller: ControllerConfig) -> StageWeights:
    """Q, the model's R (``input_weights``), the terminal Q and the J_pos weights."""
    return StageWeights(
        q=np.array(controller.q, float),
        r=np.array(controller.input_weights, float),
        q_terminal=np.array(controller.q_terminal, float),
        lambdas=np.array(controller.lambdas, float),
    )
