"""Layer 1: a parameter is declared once — its bounds and unit travel from ``param()`` to the
range check of ``--set`` — and optional parameters take None ("derived"/"the case's")."""

from __future__ import annotations

import dataclasses

import pytest

from controllers.behaviors.base import declared_bounds, param
from controllers.behaviors.dismount import DismountParams
from controllers.behaviors.takeoff import TakeoffParams
from pedictl.execution.catalog import BadOverride, get_case
from pedictl.execution.validate import BadParameterValue, check_params
from robots.minitaur import constants as C


def test_bounds_are_read_from_the_declaration_with_the_units_suffix() -> None:
    assert declared_bounds(TakeoffParams)["crouch_extension_m"] == (C.R_MIN_M, C.R_USABLE_MAX_M, False)
    assert declared_bounds(TakeoffParams)["mu"] == (0.0, 3.0, True)
    case = get_case("dismount-stool")
    assert case.bounds["mount.zd_target_mps"].text() == "[0, 3] m/s"  # the task's mount, prefixed
    assert case.bounds["mu"].text() == "(0, 3]"
    check_params(case.resolve({"mount.zd_target_mps": "2.5"}), ["mount.zd_target_mps"], case.bounds)
    with pytest.raises(BadParameterValue, match=r"mount.zd_target_mps = 9.0 is out of range: allowed \[0, 3\] m/s"):
        check_params(case.resolve({"mount.zd_target_mps": "9"}), ["mount.zd_target_mps"], case.bounds)
    # A parameter that declares none is checked by its unit suffix (here [m]: [-1, 1]).
    assert "hip_limit_margin_m" not in declared_bounds(DismountParams)
    with pytest.raises(BadParameterValue, match=r"\[-1, 1\] m"):
        check_params(case.resolve({"hip_limit_margin_m": "4"}), ["hip_limit_margin_m"], case.bounds)


def test_an_empty_interval_is_refused_where_it_is_declared() -> None:
    with pytest.raises(ValueError, match="empty"):
        @dataclasses.dataclass
        class Bad:
            x_m: float = param(0.1, "settings", bounds=(0.2, 0.1))


def test_optional_parameters_are_none_until_set_and_none_resets_them() -> None:
    case = get_case("leap-low-box")
    assert case.params["dsg_mu_front"] is None and case.params["dss0_mu"] is None
    assert case.resolve({"dss0_mu": "0.35"})["dss0_mu"] == pytest.approx(0.35)
    assert get_case("leap-high-box").resolve({"dss0_mu": "none"})["dss0_mu"] is None
    with pytest.raises(BadOverride, match="not a valid float"):
        case.resolve({"dss0_mu": "low"})
    assert get_case("dismount-stool").make({"front_hip_limit_m": None}).behaviors[1].front_hip_limit_m == \
        pytest.approx(0.47 - 0.10 - 0.02)
