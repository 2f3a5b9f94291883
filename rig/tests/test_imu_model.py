"""The IMU model through the bindings: spec resolution and errors, unit draws, vectorised round trip."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tiptrack import _core
from tiptrack.errors import InputError
from tiptrack.imu_specs import SPEC_DIRECTORY, available_specs, load_spec, resolve_spec_path

DEG = math.pi / 180.0


def test_shipped_specs_resolve_and_load() -> None:
    assert {"3dm-gx1", "ideal"} <= set(available_specs())
    spec = load_spec("3dm-gx1")
    assert spec.name == "3dm-gx1"
    assert spec.gyro.white_noise_density == pytest.approx(3.5 * DEG / 60.0, rel=1e-12)
    assert spec.accel.white_noise_density == pytest.approx(0.4e-3 * 9.80665, rel=1e-12)
    assert spec.to_dict()["gyro"]["resolution_bits"] == 16
    assert resolve_spec_path(SPEC_DIRECTORY / "ideal.yaml") == SPEC_DIRECTORY / "ideal.yaml"


def test_unknown_spec_lists_the_available_ones() -> None:
    with pytest.raises(InputError, match="3dm-gx1.*ideal|ideal.*3dm-gx1"):
        load_spec("3dm-gx9")


def test_bad_yaml_names_file_field_and_value(tmp_path: Path) -> None:
    text = (SPEC_DIRECTORY / "3dm-gx1.yaml").read_text().replace("range_dps: 300", "range_dps: -300", 1)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(InputError) as info:
        load_spec(bad)
    message = str(info.value)
    assert str(bad) in message and "gyro.range_dps" in message and "-300" in message
    assert "\n" not in message
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    with pytest.raises(InputError, match="malformed YAML"):
        load_spec(broken)
    with pytest.raises(InputError, match="not found"):
        load_spec(tmp_path / "missing.yaml")


def test_draws_are_seeded_and_differ() -> None:
    spec = load_spec("3dm-gx1")
    a = _core.ImuParameters.draw(spec, 1).to_dict()
    b = _core.ImuParameters.draw(spec, 1).to_dict()
    c = _core.ImuParameters.draw(spec, 2).to_dict()
    np.testing.assert_array_equal(a["gyro"]["turn_on_bias"], b["gyro"]["turn_on_bias"])
    assert not np.array_equal(a["gyro"]["turn_on_bias"], c["gyro"]["turn_on_bias"])
    assert np.all(_core.ImuParameters.ideal().to_dict()["accel"]["scale_factor"] == 0.0)


def test_vectorised_round_trip_is_exact_with_noise_off() -> None:
    spec = load_spec("3dm-gx1")
    switches = _core.ErrorSwitches(white_noise=False, bias_drift=False, quantization=False, saturation=False,
                                   bandwidth=False)
    model = _core.ImuErrorModel(spec, _core.ImuParameters.draw(spec, 4), switches, 4)
    rng = np.random.default_rng(4)
    n = 5000
    dt = np.full(n, 0.01)
    dtheta = rng.uniform(-0.9, 0.9, (n, 3)) * spec.gyro.range * dt[:, None]
    dvel = rng.uniform(-0.9, 0.9, (n, 3)) * spec.accel.range * dt[:, None]
    case = 25.0 + np.cumsum(rng.normal(0.0, 0.05, n))  # a wandering case temperature: lag and dT/dt active
    out = model.measure(dtheta, dvel, dt, case)
    assert np.max(np.abs(out["dtheta"] - dtheta)) > 1e-6  # errors were applied
    back = model.correct(out["dtheta"], out["dvel"], dt, out["temperature_c"], out["temperature_rate_c_per_s"])
    rel_theta = np.linalg.norm(back["dtheta"] - dtheta, axis=1) / np.linalg.norm(dtheta, axis=1)
    rel_vel = np.linalg.norm(back["dvel"] - dvel, axis=1) / np.linalg.norm(dvel, axis=1)
    assert max(rel_theta.max(), rel_vel.max()) < 1e-9


def test_measure_rejects_mismatched_shapes() -> None:
    spec = load_spec("ideal")
    model = _core.ImuErrorModel(spec, _core.ImuParameters.ideal(), _core.ErrorSwitches.all_off(), 0)
    with pytest.raises(ValueError, match="dvel"):
        model.measure(np.zeros((4, 3)), np.zeros((3, 3)), np.full(4, 0.01), np.full(4, 25.0))


def test_noise_densities_and_jitter_are_exposed() -> None:
    spec = load_spec("3dm-gx1")
    model = _core.ImuErrorModel(spec, _core.ImuParameters.draw(spec, 1), _core.ErrorSwitches(), 1)
    noise = model.noise_densities()
    assert noise["gyro"]["white_noise_density"] == pytest.approx(spec.gyro.white_noise_density)
    assert noise["accel"]["bias_correlation_time_s"] == pytest.approx(100.0)
    assert model.sample_jitter_sigma == pytest.approx(50e-6)


def test_parameters_round_trip_through_a_plain_dict() -> None:
    """What a calibration file stores (lists, not arrays) loads back into the very same unit."""
    drawn = _core.draw_imu_parameters(load_spec("3dm-gx1"), 7)
    plain = {
        "gyro": {k: np.asarray(v).tolist() for k, v in drawn.to_dict()["gyro"].items()},
        "accel": {k: np.asarray(v).tolist() for k, v in drawn.to_dict()["accel"].items()},
        "g_sensitivity": np.asarray(drawn.to_dict()["g_sensitivity"]).tolist(),
    }
    loaded = _core.ImuParameters.from_dict(plain).to_dict()
    for triad in ("gyro", "accel"):
        for key, value in drawn.to_dict()[triad].items():
            np.testing.assert_array_equal(loaded[triad][key], value, err_msg=f"{triad}.{key}")
    np.testing.assert_array_equal(loaded["g_sensitivity"], drawn.to_dict()["g_sensitivity"])


def test_parameters_from_dict_names_the_bad_field() -> None:
    plain = _core.ImuParameters.ideal().to_dict()
    del plain["accel"]["mounting"]
    with pytest.raises(KeyError, match=r"accel\.mounting"):
        _core.ImuParameters.from_dict(plain)
    plain = _core.ImuParameters.ideal().to_dict()
    plain["gyro"]["scale_factor"] = [1.0, 2.0]
    with pytest.raises(ValueError, match=r"gyro\.scale_factor must be a 3x1"):
        _core.ImuParameters.from_dict(plain)
