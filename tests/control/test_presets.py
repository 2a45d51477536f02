"""Gains files (auvtrack.control.presets) and the "learning" preset: the loader against the
paper's tuning and its error paths, the identifiable-error measure against the plant's own
forces, and the preset's convergence on its mission (docs/learning.md); the similarity rule
similar_gains and the "bluerov2-heavy" preset it generates (docs/bluerov2.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import cumulative_simpson

from auvtrack.actuators.allocation import Allocator
from auvtrack.actuators.motor import bandwidth, load_thruster_model
from auvtrack.control.presets import (
    identifiable_errors,
    load_gains,
    load_preset,
    mission_regressors,
    shipped_gains,
    similar_gains,
    similarity_ratios,
)
from auvtrack.control.speed_gradient import SpeedGradient, ideal_matrices, paper_gains
from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.kinematics import jacobian_inv, rotation_nb
from auvtrack.dynamics.spec import VehicleSpec
from auvtrack.dynamics.vehicle import load_vehicle, shipped_vehicles, vehicle_from_spec
from auvtrack.errors import ConfigError
from auvtrack.guidance import load_mission
from auvtrack.io.config import read_toml, validate
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import RK4

PAPER_TEXT = """\
name = "mine"
K_p = [1.0, 1.0, 1.0, 3.0, 3.0, 1.0]
K_v = [5e4, 5e4, 7.5e4, 5e4, 1e5, 2.5e4]
gamma = [4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 200.0, 200.0, 40.0, 0.16]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "gains.toml"
    path.write_text(text)
    return path


# --- the loader -----------------------------------------------------------------------------


def test_paper_file_is_the_papers_section_7_tuning() -> None:
    """paper.toml equals paper_gains() (paper Section 7) entry for entry, and so do the arrays
    the closed loop receives."""
    preset = load_preset("paper")
    assert preset.name == "paper"
    assert "Section 7" in preset.source
    assert preset.gains == paper_gains()
    for a, b in zip(preset.gains.arrays(), paper_gains().arrays(), strict=True):
        assert np.array_equal(a, b)


def test_every_shipped_preset_loads_and_is_named_after_its_file() -> None:
    files = shipped_gains()
    assert {"paper", "learning", "bluerov2-heavy"} <= set(files)
    for stem, path in files.items():
        preset = load_preset(path)
        assert preset.name == stem
        gam = preset.gains.arrays()[2]
        assert gam.shape == (17, 6, 6)
        assert np.all(np.linalg.eigvalsh(gam) > 0.0)


def test_a_file_by_path_with_optional_keys(tmp_path: Path) -> None:
    text = PAPER_TEXT + "adapt = [" + ", ".join(["true"] * 16 + ["false"]) + "]\n"
    text += "leakage = [" + ", ".join(["0.0"] * 16 + ["0.5"]) + "]\n"
    g = load_gains(write(tmp_path, text))
    _, _, _, adapt, sigma = g.arrays()
    assert adapt.tolist() == [1.0] * 16 + [0.0]
    assert sigma[16] == 0.5
    assert g.model_copy(update={"adapt": [True] * 17, "leakage": [0.0] * 17}) == paper_gains()


def test_unknown_key_names_the_file_and_the_key(tmp_path: Path) -> None:
    path = write(tmp_path, PAPER_TEXT + "K_d = 3.0\n")
    with pytest.raises(ConfigError, match=r"key 'K_d'.*unknown key") as info:
        load_gains(path)
    assert info.value.file == str(path)
    assert info.value.key == "K_d"


def test_misspelt_key_suggests_the_right_one(tmp_path: Path) -> None:
    path = write(tmp_path, PAPER_TEXT.replace("gamma =", "gama ="))
    with pytest.raises(ConfigError, match="did you mean 'gamma'") as info:
        load_gains(path)
    assert info.value.key == "gama"


def test_missing_gain_is_an_error(tmp_path: Path) -> None:
    path = write(
        tmp_path, "\n".join(line for line in PAPER_TEXT.splitlines() if not line.startswith("K_v"))
    )
    with pytest.raises(ConfigError, match="required key is missing") as info:
        load_gains(path)
    assert info.value.key == "K_v"
    assert info.value.file == str(path)


def test_non_symmetric_matrix_is_rejected(tmp_path: Path) -> None:
    kv = np.diag([5e4, 5e4, 7.5e4, 5e4, 1e5, 2.5e4])
    kv[0, 1] = 10.0
    rows = ", ".join("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in kv)
    text = PAPER_TEXT.replace("K_v = [5e4, 5e4, 7.5e4, 5e4, 1e5, 2.5e4]", f"K_v = [{rows}]")
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match="symmetric") as info:
        load_gains(path)
    assert info.value.key == "K_v"
    assert info.value.file == str(path)


def test_gamma_that_is_not_positive_definite_is_rejected(tmp_path: Path) -> None:
    path = write(tmp_path, PAPER_TEXT.replace("40.0, 0.16]", "[40, 40, 40, -1, 40, 40], 0.16]"))
    with pytest.raises(ConfigError, match=r"Gamma_16.*positive definite") as info:
        load_gains(path)
    assert info.value.key == "gamma"


def test_gamma_of_the_wrong_shape_or_count_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="6 numbers"):
        load_gains(write(tmp_path, PAPER_TEXT.replace("40.0, 0.16]", "[40, 40, 40], 0.16]")))
    with pytest.raises(ConfigError, match="17") as info:
        load_gains(write(tmp_path, PAPER_TEXT.replace(", 0.16]", "]")))
    assert info.value.key == "gamma"


def test_unknown_preset_name_lists_the_shipped_ones() -> None:
    with pytest.raises(
        ConfigError,
        match="unknown gains preset; shipped gains presets are bluerov2-heavy, learning, paper",
    ):
        load_gains("fast")


# --- the similarity rule and the bluerov2-heavy preset ---------------------------------------


def _diag_rates(kv: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Eigenvalues of diag(M)^(-1/2) K_v diag(M)^(-1/2): the velocity-loop rates per DOF."""
    r = 1.0 / np.sqrt(np.diag(m))
    return np.linalg.eigvalsh(r[:, None] * kv * r[None, :])


def _scaled_rexrov(c: float):
    """The RexROV with mass, inertia and added mass times c (the same hull, heavier)."""
    data = read_toml(shipped_vehicles()["rexrov"])
    data["rigid_body"]["mass"] *= c
    data["rigid_body"]["inertia"] = (c * np.asarray(data["rigid_body"]["inertia"])).tolist()
    data["added_mass"]["matrix"] = (c * np.asarray(data["added_mass"]["matrix"])).tolist()
    return vehicle_from_spec(validate(VehicleSpec, data))


@pytest.mark.parametrize("base_name", ["paper", "learning"])
def test_the_rule_on_its_own_base_vehicle_returns_the_base_gains_exactly(base_name) -> None:
    """s_i = M_ii / M_ii = 1 exactly, so every entry comes back bit for bit (scalar Gamma_k
    come back as their diagonal)."""
    base = load_gains(base_name)
    g = similar_gains("rexrov", base)
    np.testing.assert_array_equal(similarity_ratios("rexrov"), np.ones(6))
    for a, b in zip(g.arrays(), base.arrays(), strict=True):
        np.testing.assert_array_equal(a, b)
    assert g.K_p == base.K_p


def test_the_rule_keeps_the_velocity_loop_rates_and_the_adaptation_to_inertia_ratios() -> None:
    """BlueROV2 Heavy: the eigenvalues of diag(M)^(-1/2) K_v diag(M)^(-1/2) equal the paper's
    on the RexROV (the paper's K_v is diagonal: K_v,i / M_ii); its M is diagonal, so they are
    also the generalized eigenvalues of (K_v, M). Gamma_k / K_v is the paper's entry by entry
    (the relative adaptation rates), K_p is the paper's."""
    blue, rex = load_vehicle("bluerov2-heavy"), load_vehicle("rexrov")
    m, m0 = blue.structure(0.0).M, rex.structure(0.0).M
    kp, kv, gam, _, _ = similar_gains(blue).arrays()
    kp0, kv0, gam0, _, _ = paper_gains().arrays()
    np.testing.assert_array_equal(kp, kp0)
    np.testing.assert_allclose(_diag_rates(kv, m), _diag_rates(kv0, m0), rtol=1e-12)
    np.testing.assert_allclose(
        np.sort(scipy.linalg.eigh(kv, m, eigvals_only=True)),
        np.sort(np.diag(kv0) / np.diag(m0)),
        rtol=1e-12,
    )
    for k in range(17):
        np.testing.assert_allclose(
            np.diag(gam[k]) / np.diag(kv), np.diag(gam0[k]) / np.diag(kv0), rtol=1e-12
        )
        assert np.count_nonzero(gam[k] - np.diag(np.diag(gam[k]))) == 0


def test_on_the_same_hull_scaled_the_rule_keeps_the_generalized_eigenvalues() -> None:
    """For M = c M_rexrov (mass, inertia and added mass times c) the rule gives c K_v and
    c Gamma_k: the generalized eigenvalues of (K_v, M), the closed-loop velocity modes
    (13-63 1/s), are the paper's on the RexROV, couplings of M included."""
    c = 0.02
    veh = _scaled_rexrov(c)
    np.testing.assert_allclose(similarity_ratios(veh), c, rtol=1e-12)
    g = similar_gains(veh)
    kv, kv0 = g.arrays()[1], paper_gains().arrays()[1]
    lam = scipy.linalg.eigh(kv, veh.structure(0.0).M, eigvals_only=True)
    lam0 = scipy.linalg.eigh(kv0, load_vehicle("rexrov").structure(0.0).M, eigvals_only=True)
    np.testing.assert_allclose(lam, lam0, rtol=1e-10)
    assert 13.0 < lam0.min() and lam0.max() < 64.0
    np.testing.assert_allclose(g.arrays()[2], c * paper_gains().arrays()[2], rtol=1e-12)


def test_the_bluerov2_preset_file_is_the_rule_to_four_digits() -> None:
    """data/controllers/bluerov2-heavy.toml holds similar_gains("bluerov2-heavy") rounded to
    4 significant digits (relative error <= 5e-4 in every entry), and its header names the
    command that regenerates it."""
    preset = load_preset("bluerov2-heavy")
    rule = similar_gains("bluerov2-heavy")
    for a, b in zip(preset.gains.arrays(), rule.arrays(), strict=True):
        np.testing.assert_allclose(a, b, rtol=5e-4, atol=0.0)
    text = Path(preset.file).read_text()
    assert "python docs/scripts/bluerov2_gains.py > src/auvtrack/data/controllers/" in text


def test_the_bluerov2_gains_fit_the_t200_chain() -> None:
    """The fastest velocity-loop rate sits well below the T200 speed loop's -3 dB bandwidth at
    its 35 N rating (more than 5 times), and a velocity error of 0.1 m/s or 0.1 rad/s in any
    one DOF asks no thruster (allocation B^+, eq. (3)) for more than half its 35 N."""
    veh = load_vehicle("bluerov2-heavy")
    kv = similar_gains(veh).arrays()[1]
    spec = load_thruster_model("t200")
    rate = np.diag(kv) / np.diag(veh.structure(0.0).M)
    assert bandwidth(spec, n0=spec.n_max) > 5.0 * rate.max()
    alloc = Allocator.build(veh)
    assert np.all(alloc.f_max == spec.max_thrust)
    ask = np.abs(alloc.b_pinv @ (0.1 * kv)).max(axis=0)
    assert ask.max() < 0.5 * spec.max_thrust


def test_the_rule_names_an_unknown_vehicle() -> None:
    with pytest.raises(ConfigError, match="unknown vehicle"):
        similar_gains("no-such-rov")


# --- the identifiable-error measure ----------------------------------------------------------


class _Run:
    """The two things identifiable_errors reads from a result: ``U`` and its instants."""

    def __init__(self, u: np.ndarray) -> None:
        self._u = u

    def time_of(self, name: str) -> np.ndarray:
        assert name == "U"
        return np.zeros(self._u.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        assert name == "U"
        return self._u


@pytest.fixture(scope="module")
def learning():
    return load_vehicle("rexrov"), load_mission("learning")


def test_identifiable_error_at_zero_is_the_plants_force_along_the_path(learning) -> None:
    """With U = 0 each group's e_G is the RMS along the path of the plant force it models,
    computed here from the plant model itself: restoring -g(eta) (mdl.restoring), inertia
    M d with d a finite difference of v = J^-1 eta_r', linear damping D_l v, and for all
    groups together the wrench the plant needs, M (d - v'(tau = 0)) (mdl.acceleration)."""
    veh, mission = learning
    interval = 0.5
    e = identifiable_errors(_Run(np.zeros((1, 17, 6, 6))), veh, mission, interval=interval)
    ref = mission.reference
    p = veh.parameters(0.0)
    s = veh.structure(0.0)
    t = ref.t_start + interval * np.arange(int(ref.duration / interval) + 1)
    jinv, r_nb = np.empty((6, 6)), np.empty((3, 3))

    def body_velocity(tt: float) -> np.ndarray:
        eta, deta, _ = ref.evaluate(tt)
        jacobian_inv(eta, jinv)
        return jinv @ deta

    h = 1e-4
    f = {"restoring": [], "M": [], "Dl": [], "all": []}
    for tt in t:
        eta = ref.evaluate(tt)[0]
        v = body_velocity(tt)
        a, b = max(tt - h, ref.t_start), min(tt + h, ref.t_end)
        d = (body_velocity(b) - body_velocity(a)) / (b - a)
        rotation_nb(eta[3], eta[4], eta[5], r_nb)
        k = np.ascontiguousarray(r_nb[2, :])
        g = np.empty(6)
        mdl.restoring(p, k, g)
        acc0 = np.empty(6)
        assert mdl.acceleration(p, k, v, np.zeros(6), acc0)
        f["restoring"].append(-g)
        f["M"].append(s.M @ d)
        f["Dl"].append(s.D_l @ v)
        f["all"].append(s.M @ (d - acc0))
    for name, forces in f.items():
        rms = np.sqrt(np.mean(np.sum(np.square(forces), axis=1)))
        assert e[name][0] == pytest.approx(rms, rel=1e-6), name
    assert e["restoring"][0] > 1000.0 and e["M"][0] > 300.0  # the mission excites them


def test_identifiable_error_ignores_what_the_mission_cannot_identify(learning) -> None:
    """e_G is zero at U = U*, and unchanged by changes of U that no regressor sees: entries
    of U_14, U_15 that multiply the zeros of phi_14 = [k; 0], phi_15 = [0; k], moving a
    block between U_14[:, :3] and U_15[:, 3:] (both multiply k), and between U_i[:, j] and
    U_j[:, i] (both multiply v_i v_j). ||U - U*||_F changes under each of them."""
    veh, mission = learning
    u_star = ideal_matrices(veh.structure(0.0))
    rng = np.random.default_rng(3)
    u = u_star + rng.normal(scale=50.0, size=(17, 6, 6))
    moved = u.copy()
    moved[13][:, 3:] += 1e4  # times phi_14[3:] = 0
    moved[14][:, :3] -= 1e4  # times phi_15[:3] = 0
    block = rng.normal(size=(6, 3))
    moved[13][:, :3] += block
    moved[14][:, 3:] -= block
    col = rng.normal(size=6)
    moved[0][:, 4] += col  # U_1[:, 4] and U_5[:, 0] both multiply v_1 v_5
    moved[4][:, 0] -= col
    e = identifiable_errors(_Run(np.stack([u_star, u, moved])), veh, mission, interval=0.5)
    for name, values in e.items():
        assert values[0] == pytest.approx(0.0, abs=1e-9), name
        assert values[1] > 0.0
        assert values[2] == pytest.approx(values[1], rel=1e-9, abs=1e-9), name
    assert np.linalg.norm(moved - u) > 1e4


def test_mission_regressors_are_those_of_exact_tracking(learning) -> None:
    """phi_7 = v = J^-1 eta_r', phi_14 = [k; 0] with |k| = 1, phi_17 = -v~ = 0."""
    _, mission = learning
    t, phi = mission_regressors(mission, interval=7.0)
    jinv = np.empty((6, 6))
    for tt, ph in zip(t, phi, strict=True):
        eta, deta, _ = mission.reference.evaluate(tt)
        jacobian_inv(eta, jinv)
        np.testing.assert_allclose(ph[6], jinv @ deta, rtol=1e-12, atol=1e-15)
        assert np.linalg.norm(ph[13, :3]) == pytest.approx(1.0, rel=1e-12)
        assert np.all(ph[13, 3:] == 0.0)
        # v~ = v - J^-1 eta_r' = 0 on the path, to the rounding of the two products
        assert np.abs(ph[16]).max() <= 1e-15 * max(1.0, np.abs(ph[6]).max())


# --- the learning preset on its mission -------------------------------------------------------

#: Convergence factors e_G(0) / e_G(end) asserted for the learning preset on its mission
#: (measured with RK4 at dt = 0.01 and 0.0025 alike: restoring 44.6, M 11.2, all 17.7).
LEARNED = {"restoring": 20.0, "M": 8.0, "all": 10.0}


def test_learning_preset_identifies_restoring_and_inertia(learning) -> None:
    """The whole 5-minute mission, U(0) = 0: the identifiable errors of the restoring and
    inertia groups fall by the factors of LEARNED; V never increases (constant parameters:
    V' = -eta~^T K_p eta~ - v~^T K_v v~ <= 0); tracking stays within 5 mm and every thruster
    within its 2 kN rating under the paper's allocation (eq. (3)). RK4 at dt = 0.01: against
    dt = 0.0025 the pose differs by 6e-9 m and the factors by < 1e-7 (docs/learning.md)."""
    veh, mission = learning
    gains = load_gains("learning")
    r = simulate(veh, mission, SpeedGradient(gains), integrator=RK4(dt=0.01), log_interval=0.5)
    assert r.ok
    e = identifiable_errors(r, veh, mission)
    for name, factor in LEARNED.items():
        assert e[name][0] / e[name][-1] > factor, name
    v = r["V"]
    assert np.all(np.diff(v) <= 1e-9 * v[0])
    assert v[-1] < 0.6 * v[0]
    assert np.abs(r["eta_err"][:, :3]).max() < 5e-3
    alloc = Allocator.build(veh)
    assert np.abs(r["tau_t_b"] @ alloc.b_pinv.T).max() < alloc.f_max.min()


def test_learning_preset_lyapunov_identity(learning) -> None:
    """First 20 s of the mission with the learning gains, U(0) = 0, constant parameters:
    V(t) - V(0) equals the Simpson integral of -eta~^T K_p eta~ - v~^T K_v v~ (the V'
    identity of the derivation note), with Gamma 10^2-10^6 times the paper's."""
    veh, mission = learning
    gains = load_gains("learning")
    r = simulate(
        veh,
        mission,
        SpeedGradient(gains),
        duration=20.0,
        integrator=RK4(dt=0.005),
        log_interval=0.005,
    )
    assert r.ok
    kp, kv = gains.arrays()[:2]
    e, ve = r["eta_err"], r["nu_err"]
    w = -np.einsum("ti,ij,tj->t", e, kp, e) - np.einsum("ti,ij,tj->t", ve, kv, ve)
    v = r["V"]
    drop = v[0] - v[-1]
    assert drop > 1.0  # the law works hard in these 20 s
    np.testing.assert_allclose(
        v - v[0], cumulative_simpson(w, x=r.time, initial=0.0), atol=1e-6 * drop
    )
