"""The mount's declaration: the cart flight a cart's clear height picks (no physics)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pedictl.execution.catalog import CART_FLIGHT_BY_CLEAR, cart_flight_for_clear, get_case

CART = Path(__file__).parent.parent / "objects" / "data" / "low_cart.toml"


def _cart_file(tmp_path: Path, top_m: float, lip_m: float) -> str:
    text = CART.read_text().replace("top_m = 0.08 ", f"top_m = {top_m} ").replace(
        "lip_height_m = 0.055", f"lip_height_m = {lip_m}")
    path = tmp_path / "cart.toml"
    path.write_text(text)
    return str(path)


def test_a_cart_that_is_not_the_cases_own_picks_its_flight_by_clear_height(tmp_path: Path) -> None:
    low_limit, low_name, _ = CART_FLIGHT_BY_CLEAR[0]
    tall_name, tall = CART_FLIGHT_BY_CLEAR[-1][1:]
    assert cart_flight_for_clear(low_limit)[0] == low_name and cart_flight_for_clear(0.20) == (tall_name, tall)
    case = get_case("mount-cart")
    own = case.make()
    # On its own cart the case keeps its own targets, whatever the table says.
    assert own.params()["setting"] == "case" and own.p.zd_target_mps == case.params["zd_target_mps"]
    b = case.make({"object": _cart_file(tmp_path, 0.12, 0.065)})
    assert b.params()["setting"] == tall_name
    assert all(getattr(b.p, k) == v for k, v in tall.items())
    assert b.p.xd_target_mps == case.params["xd_target_mps"]  # what the setting leaves is the case's
    # The run's own overrides win over the table.
    given = case.make({"object": _cart_file(tmp_path, 0.12, 0.065), "zd_target_mps": 1.62})
    assert given.p.zd_target_mps == 1.62 and given.params()["setting"] == tall_name
    # Switched off, the case's flight on every cart.
    off = case.make({"object": _cart_file(tmp_path, 0.12, 0.065), "flight_by_clear_height": False})
    assert off.params()["setting"] == "case" and off.p.zd_target_mps == case.params["zd_target_mps"]
    # A cart dismount's mount picks the same, from the mount.* overrides.
    task = get_case("dismount-low-cart").make({"object": _cart_file(tmp_path, 0.12, 0.065),
                                               "mount.land_kz": 150.0})
    mount = task.behaviors[0]
    assert mount.params()["setting"] == tall_name and mount.p.land_kz == 150.0
    assert mount.p.approach_gap_m == get_case("dismount-low-cart").params["mount.approach_gap_m"]
    # The stool has no table.
    assert get_case("mount-stool-level").make().params()["setting"] == "case"


def test_a_drawn_cart_picks_its_flight_and_the_draws_stay_the_streams() -> None:
    case = get_case("mount-cart")
    seen = set()
    for seed in range(16):
        b = case.make({"randomize": "objects"})
        scene, draws = b.scene(np.random.default_rng(seed))
        clear = draws["object.lower.top_m"] + draws["object.lower.lip_height_m"]
        name, sets = cart_flight_for_clear(clear)
        seen.add(name)
        assert b.params()["setting"] == name and b.spec.clear_height_m == pytest.approx(clear)
        assert all(getattr(b.p, k) == v for k, v in sets.items())
        again = case.make({"randomize": "objects"})
        again.setting_for = None
        assert again.scene(np.random.default_rng(seed))[1] == draws
    assert len(seen) == len(CART_FLIGHT_BY_CLEAR)
