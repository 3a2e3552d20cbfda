"""The procedural field: presets, overrides, geometry and seeding."""

import numpy as np
import pytest

from lerobot_rowturn.sim.field import PRESETS, FieldConfig, generate_field, make_field_config


def fields(preset: str, n: int, **overrides):
    cfg = make_field_config(preset, **overrides)
    return [generate_field(cfg, np.random.default_rng(seed)) for seed in range(n)]


def test_default_field_geometry():
    for f in fields("default", 20):
        cfg = f.config
        np.testing.assert_allclose(np.diff(f.row_y), 0.76)
        assert len(f.row_y) == 7 and f.num_lanes == 6
        assert np.all(f.row_end_x <= cfg.row_length + 1e-9)
        assert np.all(f.row_end_x >= cfg.row_length - cfg.row_end_stagger - 0.3)
        assert np.ptp(f.row_end_x) > 0, "row ends must be staggered"
        travel = f.plants.row < cfg.num_rows
        for r in range(cfg.num_rows):
            x = np.sort(f.plants.xy[f.plants.row == r, 0])
            gaps = np.diff(x)
            assert 0.1 < np.median(gaps) < 0.22, "real stands: about 0.15-0.19 m"
            dy = f.plants.xy[f.plants.row == r, 1] - f.row_y[r]
            assert np.all(np.abs(dy) <= cfg.position_jitter + 1e-9)
        assert np.all(f.plants.height[travel] > 0.3)
        if len(f.cross_row_x):
            depth = f.cross_row_x[0] - f.headland_x
            assert cfg.headland_depth[0] <= depth <= cfg.headland_depth[1]
            assert f.far_x == f.cross_row_x[0]


def test_paper_preset_matches_the_papers_generator():
    fs = fields("paper", 60)
    cross = [len(f.cross_row_x) > 0 for f in fs]
    assert 0.75 < np.mean(cross) < 1.0  # 90% of the time
    for f in fs:
        assert np.all((f.row_end_x > 4.5 - 0.31) & (f.row_end_x <= 5.0))
        x = np.sort(f.plants.xy[f.plants.row == 0, 0])
        assert np.min(np.diff(x)) > 0.3048 - 2 * 0.02 - 1e-9  # 12-inch spacing, 2 cm jitter
        if len(f.cross_row_x):
            free = f.cross_row_x[0] - f.row_end_x
            assert np.all((free >= 0.76 - 1e-9) & (free <= 1.26 + 0.31))
    emerged = [len(f.plants) for f in fs]
    assert np.ptp(emerged) > 0, "emergence U(0.75, 1) drops a varying number of plants"


def test_overrides_and_bad_parameters():
    cfg = make_field_config("paper", num_rows=9, plant_spacing=[0.2, 0.2])
    assert cfg.num_rows == 9 and cfg.plant_spacing == (0.2, 0.2) and cfg.row_length == 5.0
    assert PRESETS["paper"].num_rows == 7
    with pytest.raises(ValueError, match="unknown field parameter"):
        make_field_config("default", rows=3)
    with pytest.raises(ValueError, match="plant_height must be an increasing"):
        FieldConfig(plant_height=(2.0, 1.0))
    with pytest.raises(ValueError, match="varieties"):
        FieldConfig(varieties=("sweet",))


def test_same_seed_same_field_and_seeds_differ():
    cfg = FieldConfig()
    a, b = (generate_field(cfg, np.random.default_rng(5)) for _ in range(2))
    np.testing.assert_array_equal(a.plants.xy, b.plants.xy)
    c = generate_field(cfg, np.random.default_rng(6))
    assert a.plants.xy.shape != c.plants.xy.shape or not np.allclose(a.plants.xy, c.plants.xy)


def test_growth_stages_span_v6_to_mature():
    heights = [f.plants.height.mean() for f in fields("default", 40)]
    assert min(heights) < 0.9 and max(heights) > 2.2
