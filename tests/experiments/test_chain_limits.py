"""A command above the thruster chain's own limit is refused (hardening issue, item 9): with
``static`` or ``full`` thrusters, ``actuators.allocation.saturation = "none"`` or
allocation limits above the chain's (the thruster model's max_thrust; the static
characteristic's K1 n_max^2) would command thrusts that the chain clips thruster by
thruster. The limits compared are read here from the files themselves, not from the
check."""

from __future__ import annotations

import numpy as np
import pytest

from auvtrack.actuators.allocation import AllocationSpec, Allocator
from auvtrack.actuators.motor import load_thruster_model
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import build, load_scenario

#: the paper's case study in each mode with a chain, and the chain's limit there [N]
MODES = ["full", "static"]


def chain_limit(mode: str) -> float:
    """The RexROV chain's limit, from the files: the thruster model's max_thrust (full);
    K1 n_max^2 with n_max = sqrt(max_thrust / K1), i.e. the vehicle's max_thrust (static)."""
    if mode == "full":
        return float(load_thruster_model("rexrov-2kn").max_thrust)
    thr = load_vehicle("rexrov").spec.thrusters
    assert thr is not None and thr.max_thrust is not None and thr.rotor_constant is not None
    k1 = float(thr.rotor_constant)
    return float(k1 * (np.sqrt(float(thr.max_thrust) / k1)) ** 2)


def test_an_unsaturated_allocation_commands_more_than_the_chain_gives() -> None:
    """The premise: with saturation 'none' a large wrench is allocated to thrusts above the
    chain's limit (with 'scale' it is not)."""
    v = load_vehicle("rexrov")
    tau = np.array([1e5, 0.0, 0.0, 0.0, 0.0, 0.0])
    f, _ = Allocator.build(v, AllocationSpec(saturation="none"))(tau)
    assert np.abs(f).max() > chain_limit("full")
    f, _ = Allocator.build(v, AllocationSpec(saturation="scale"))(tau)
    assert np.abs(f).max() <= chain_limit("full") * (1 + 1e-12)


@pytest.mark.parametrize("mode", MODES)
def test_saturation_none_with_a_chain_is_refused_naming_the_key(mode: str) -> None:
    spec, _ = load_scenario(
        "paper-case-study",
        [f'actuators.mode="{mode}"', 'actuators.allocation.saturation="none"'],
    )
    with pytest.raises(ConfigError, match=r"saturation 'none'") as exc:
        build(spec)
    assert exc.value.key == "actuators.allocation.saturation"
    assert exc.value.value == "none"
    assert f"{chain_limit(mode):g} N" in exc.value.problem


@pytest.mark.parametrize("saturation", ["scale", "clip"])
@pytest.mark.parametrize("mode", MODES)
def test_a_limited_command_with_a_chain_passes(mode: str, saturation: str) -> None:
    spec, _ = load_scenario(
        "paper-case-study",
        [f'actuators.mode="{mode}"', f'actuators.allocation.saturation="{saturation}"'],
    )
    assert build(spec)["kwargs"]["actuators"].f_max.max() == pytest.approx(chain_limit(mode))


def test_saturation_none_without_a_chain_is_a_study_and_passes() -> None:
    spec, _ = load_scenario(
        "paper-case-study",
        ['actuators.mode="allocated"', 'actuators.allocation.saturation="none"'],
    )
    assert build(spec)["kwargs"]["actuators"].saturation_code == 0


@pytest.mark.parametrize("mode", MODES)
def test_allocation_limits_above_the_chains_are_refused_just_above_it(mode: str) -> None:
    """Refused at 1 + 1e-6 of the chain's limit, accepted at 1 - 1e-6 (the check is at the
    limit, where it can fail)."""
    top = chain_limit(mode)
    base = [f'actuators.mode="{mode}"']
    below, _ = load_scenario(
        "paper-case-study", [*base, f"actuators.allocation.max_thrust={top * (1 - 1e-6)!r}"]
    )
    build(below)
    above, _ = load_scenario(
        "paper-case-study", [*base, f"actuators.allocation.max_thrust={top * (1 + 1e-6)!r}"]
    )
    with pytest.raises(ConfigError, match=r"above the thruster chain's limit") as exc:
        build(above)
    assert exc.value.key == "actuators.allocation.max_thrust"
    assert exc.value.value == pytest.approx(top * (1 + 1e-6))


def test_per_thruster_limits_name_the_thruster_above_the_chain() -> None:
    top = chain_limit("full")
    n = load_vehicle("rexrov").n_thrusters
    limits = [top] * n
    limits[3] = 2.0 * top
    spec, _ = load_scenario("paper-case-study", [f"actuators.allocation.max_thrust={limits!r}"])
    with pytest.raises(ConfigError, match=r"\(thruster 3\)") as exc:
        build(spec)
    assert exc.value.key == "actuators.allocation.max_thrust"


def test_the_constrained_method_keeps_within_its_limits_and_passes() -> None:
    spec, _ = load_scenario("paper-case-study", ['actuators.allocation={ method = "constrained" }'])
    assert build(spec)["kwargs"]["actuators"].constrained
