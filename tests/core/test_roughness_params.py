"""The one parameter type: its checks, its messages, its fingerprint, and the
core following it (issue 22 item 1, issue 21 item 6, issue 20)."""

import dataclasses

import numpy as np
import pytest

from blender_addon.core import (
    ALGORITHM_VERSION,
    ComputationCancelled,
    ParameterError,
    RoughnessError,
    RoughnessParams,
    cancels,
    compute_roughness,
    shapes,
)
from blender_addon.core import params as P


def test_defaults_are_the_papers():
    p = RoughnessParams()
    assert (p.epsilon, p.curvature_radius, p.iterations, p.dihedral, p.fold_guard) == (0.01, 0.005, 5, "mepp2", True)
    assert p.epsilon_percent == 1.0 and p.curvature_radius_percent == 0.5


def test_from_percent_divides_like_the_panel():
    # The panel always computed percent / 100.0: the same float, so the same map.
    for percent in (2.5, 0.3, 1.7, 33.3):
        assert RoughnessParams.from_percent(epsilon_percent=percent).epsilon == percent / 100.0
    p = RoughnessParams.from_percent(epsilon_percent=2.0, curvature_radius_percent=0.25, iterations=np.int64(3))
    assert (p.epsilon, p.curvature_radius, p.iterations) == (0.02, 0.0025, 3)
    assert type(p.iterations) is int


def test_as_kwargs_are_compute_roughnesss_arguments():
    v, f = shapes.icosphere(2)
    p = RoughnessParams(epsilon=0.05, curvature_radius=0.03, iterations=3, dihedral="angle", fold_guard=False)
    a = compute_roughness(v, f, **p.as_kwargs(), backend="numpy")
    b = compute_roughness(
        v, f, epsilon=0.05, curvature_radius=0.03, iterations=3, dihedral="angle", fold_guard=False, backend="numpy"
    )
    assert np.array_equal(a.roughness, b.roughness)
    assert a.iterations == 3


@pytest.mark.parametrize(
    "kwargs, message",
    [
        # Issue 20: not "epsilon = 0.5 ... must be at most 0.5".
        ({"epsilon": 0.5000001}, r"^epsilon = 0\.5000001 \(50\.00001% of the bounding-box side\) .* most 0\.5 \(50%"),
        ({"epsilon": 0.5 + 2**-53}, r"^epsilon = 0\.5000000000000001 "),
        ({"epsilon": 5.0}, r"^epsilon = 5 \(500% of the bounding-box side\) is out of range: it must be at most 0\.5"),
        ({"epsilon": 5e-5}, r"^epsilon = 5e-05 \(0\.005% of the bounding-box side\) .* at least 0\.0001 \(0\.01%"),
        ({"epsilon": 0.0}, r"^epsilon must be positive, got 0$"),
        ({"epsilon": float("nan")}, r"^epsilon must be positive"),
        ({"epsilon": "1"}, r"^epsilon must be a number, got '1'$"),
        ({"epsilon": True}, r"^epsilon must be a number, got True$"),
        ({"curvature_radius": 0.7}, r"^curvature_radius = 0\.7 \(70% "),
        ({"iterations": 101}, r"^iterations must be between 0 and 100, got 101$"),
        ({"iterations": -1}, r"^iterations must be between 0 and 100, got -1$"),
        ({"iterations": 2.5}, r"^iterations must be a whole number, got 2\.5$"),
        ({"iterations": np.True_}, r"^iterations must be a whole number"),
        ({"dihedral": "sine"}, r"^dihedral convention must be one of \('angle', 'mepp2'\), got 'sine'$"),
        ({"fold_guard": 1}, r"^fold_guard must be True or False, got 1$"),
    ],
)
def test_bad_parameters_say_what_and_the_limit(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        RoughnessParams(**kwargs)


def test_the_limits_are_inclusive():
    lo = RoughnessParams(epsilon=P.EPSILON.minimum, curvature_radius=P.CURVATURE_RADIUS.minimum, iterations=0)
    hi = RoughnessParams(epsilon=P.EPSILON.maximum, curvature_radius=P.CURVATURE_RADIUS.maximum, iterations=100)
    assert (lo.epsilon, hi.epsilon, lo.iterations, hi.iterations) == (1e-4, 0.5, 0, 100)


def test_the_core_refuses_what_the_params_refuse_with_the_same_message():
    v, f = shapes.icosphere(1)
    for kwargs in ({"epsilon": 0.5000001}, {"epsilon": 5e-5}, {"curvature_radius": 0.51}, {"iterations": 101}):
        with pytest.raises(ParameterError) as expected:
            RoughnessParams(**kwargs)
        with pytest.raises(RoughnessError) as got:
            compute_roughness(v, f, **kwargs)
        assert str(got.value) == str(expected.value)


def test_fingerprint_carries_the_version_and_every_parameter():
    base = RoughnessParams()
    fp = base.fingerprint()
    assert fp.startswith("roughness-v%d " % ALGORITHM_VERSION)
    others = [
        RoughnessParams(epsilon=0.010000000000000002),
        RoughnessParams(curvature_radius=0.006),
        RoughnessParams(iterations=4),
        RoughnessParams(dihedral="angle"),
        RoughnessParams(fold_guard=False),
    ]
    prints = {fp} | {o.fingerprint() for o in others}
    assert len(prints) == 1 + len(others)
    assert RoughnessParams.from_percent(epsilon_percent=1.0).fingerprint() == fp


def test_an_older_versions_fingerprint_differs(monkeypatch):
    fp = RoughnessParams().fingerprint()
    monkeypatch.setattr(P, "ALGORITHM_VERSION", ALGORITHM_VERSION - 1)
    assert RoughnessParams().fingerprint() != fp


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        RoughnessParams().epsilon = 0.02


@pytest.mark.parametrize("answer", [False, 0, 0.0, np.False_, np.int64(0), ""])
def test_any_falsy_answer_but_none_cancels(answer):
    assert cancels(answer)
    v, f = shapes.icosphere(2)
    with pytest.raises(ComputationCancelled):
        compute_roughness(v, f, epsilon=0.05, curvature_radius=0.03, progress=lambda *_: answer)


@pytest.mark.parametrize("answer", [None, True, 1, np.True_, "go"])
def test_none_and_truthy_answers_go_on(answer):
    assert not cancels(answer)
    v, f = shapes.icosphere(2)
    calls = []

    def progress(fraction, stage):
        calls.append((fraction, stage))
        return answer

    r = compute_roughness(v, f, epsilon=0.05, curvature_radius=0.03, progress=progress)
    assert calls[-1] == (1.0, "done") and len(r.roughness) == len(v)


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--epsilon", "50"], (0.5, 0.005, 5)),
        (["--epsilon", "0.01", "--curvature-radius", "50", "--iterations", "0"], (0.0001, 0.5, 0)),
        ([], (0.01, 0.005, 5)),
    ],
)
def test_the_command_line_accepts_the_cores_range(args, expected):
    from blender_addon import cli

    opts = cli.options_from_args(cli.build_roughness_parser("mesh-roughness").parse_args(["x.off", *args]))
    assert (opts.epsilon, opts.curvature_radius, opts.iterations) == expected
    assert opts.params == RoughnessParams(*expected)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--epsilon", "50.00001"], "50.00001 is out of range: it must be between 0.01 and 50"),
        (["--epsilon", "0.009"], "0.009 is out of range"),
        (["--curvature-radius", "nan"], "nan is out of range"),
        (["--iterations", "101"], "101 is out of range 0..100"),
    ],
)
def test_the_command_line_refuses_what_the_core_refuses(args, message):
    from blender_addon import cli

    with pytest.raises(cli.UsageError, match=message):
        cli.build_roughness_parser("mesh-roughness").parse_args(["x.off", *args])


def test_batch_options_of_the_api_are_checked_by_the_params():
    from blender_addon.batch.options import BatchUsageError, Options, check_values

    with pytest.raises(BatchUsageError, match=r"^epsilon = 0\.6 \(60% of the bounding-box side\) is out of range"):
        check_values(Options(epsilon=0.6))
    assert Options().params == RoughnessParams()
