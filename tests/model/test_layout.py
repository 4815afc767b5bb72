"""The modules split out of compiler, topology and analysis keep the old import paths working."""

from __future__ import annotations

import drivelines.model as model
from drivelines.model import (
    analysis,
    analysis_exact,
    compiler,
    kinematics,
    topology,
    topology_mapping,
    verdict,
)


def test_moved_names_are_the_same_objects_under_old_and_new_paths():
    assert topology.topology_from_mapping is topology_mapping.topology_from_mapping
    assert topology.REDUCTION_KEYS is topology_mapping.REDUCTION_KEYS
    assert topology.TOML_TOP_LEVEL_KEYS is topology_mapping.TOML_TOP_LEVEL_KEYS
    assert compiler.Kinematics is kinematics.Kinematics
    assert analysis.Verdict is verdict.Verdict
    for name in analysis_exact.__all__:
        assert getattr(analysis, name) is getattr(analysis_exact, name), name
    for name in ("topology_from_mapping", "Kinematics", "analyse_exact", "Verdict"):
        assert name in model.__dir__()
        assert getattr(model, name) is not None


def test_unknown_attribute_of_topology_still_raises():
    import pytest

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        topology.nope  # noqa: B018
