"""Finding the target markers in a frame (``dualarm_env.robots.spec.TARGET_COLOURS``: arm 1 magenta, arm 2
green), by channel ratios, which hold under the frames' shading and which no shipped robot's link colour meets."""

import numpy as np


def target_masks(frame) -> tuple[np.ndarray, np.ndarray]:
    """Arm 1's and arm 2's marker pixels in an RGB frame, as boolean masks."""
    r, g, b = (np.asarray(frame)[..., i].astype(int) for i in range(3))
    magenta = (r > 100) & (b > 100) & (g < 0.35 * np.minimum(r, b))
    green = (g > 100) & (r < 0.35 * g) & (b < 0.45 * g)
    return magenta, green


def target_pixels(frame) -> tuple[int, int]:
    """The numbers of arm 1's and arm 2's marker pixels in an RGB frame."""
    return tuple(int(mask.sum()) for mask in target_masks(frame))
