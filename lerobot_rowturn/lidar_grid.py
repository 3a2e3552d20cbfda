"""Layer 0: the bird's-eye grid of a 2-D lidar scan (the state feature ``lidar_grid``), numpy only, so
that the simulated lidar (`sim.lidar`) and a real robot's ``LaserScan`` (`data.bags`) reduce alike."""

import numpy as np

from lerobot_rowturn.constants import LIDAR_GRID_SHAPE, LIDAR_GRID_X, LIDAR_GRID_Y


def _cell(edges: tuple[float, ...], values: np.ndarray) -> np.ndarray:
    """Each value's cell between ``edges`` (equally spaced), -1 outside them."""
    k = np.floor((values - edges[0]) / (edges[1] - edges[0])).astype(np.int64)
    return np.where((k >= 0) & (k < len(edges) - 1), k, -1)


def occupancy_grid(angles: np.ndarray, ranges: np.ndarray, valid: np.ndarray, step_deg: float) -> np.ndarray:
    """The bird's-eye grid of scans of beams at ``angles`` (rad, 0 ahead, positive to the left) ``step_deg``
    degrees apart, with ``ranges`` (m) of shape (..., beams): (..., cells), x-major, each x row right to
    left, each cell log(1 + the degrees of scan whose valid returns fall in it), so that a scan's angular
    resolution does not change the values (the simulated lidar's beams are 1 degree apart: a return
    counts 1). Returns outside the grid are not counted."""
    ranges = np.asarray(ranges, np.float64)
    angles = np.broadcast_to(np.asarray(angles, np.float64), ranges.shape)
    ix = _cell(LIDAR_GRID_X, ranges * np.cos(angles))
    iy = _cell(LIDAR_GRID_Y, ranges * np.sin(angles))
    use = np.asarray(valid, bool) & (ix >= 0) & (iy >= 0)
    scans = ranges.reshape(-1, ranges.shape[-1]).shape[0]
    row = np.broadcast_to(np.arange(scans)[:, None], (scans, ranges.shape[-1])).reshape(ranges.shape)
    degrees = np.zeros((scans, LIDAR_GRID_SHAPE[0] * LIDAR_GRID_SHAPE[1]))
    np.add.at(degrees, (row[use], (ix * LIDAR_GRID_SHAPE[1] + iy)[use]), step_deg)
    return np.log1p(degrees).reshape(*ranges.shape[:-1], -1)
