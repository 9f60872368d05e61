"""P-loop stability and LQG design on the sampled models (gustctrl.linear.analysis)."""

import json
import math

import numpy as np
import pytest

from gustctrl.cli import main
from gustctrl.gusts import Gust, GustSequence
from gustctrl.linear import analysis
from gustctrl.plant.linear import LinearPlant
from gustctrl.reward import episode_rewards


@pytest.fixture(scope="module")
def ranges():
    return {piv: analysis.stable_gain_range(piv) for piv in ("mid", "quarter")}


def test_zero_gain_is_marginal_and_sign_convention():
    s = analysis.pitch_model("mid")
    assert analysis.spectral_radius(0.0, s) == pytest.approx(1.0, abs=1e-7)  # free plate
    assert analysis.spectral_radius(1.0, s) < 1.0        # positive Kp regulates ...
    assert analysis.spectral_radius(10.0, s) < 1.0
    assert analysis.spectral_radius(-1.0, s) > 1.0       # ... negative Kp diverges


def test_stable_ranges(ranges):
    for piv, r in ranges.items():
        print(f"{piv}: stable Kp intervals {r.intervals}")
        assert len(r.intervals) == 1
        lo, hi = r.intervals[0]
        assert 0.0 <= lo < 0.1
        s = analysis.pitch_model(piv)
        # bisection edges: inside stable, just outside unstable
        assert analysis.spectral_radius(hi * (1 - 1e-6), s) < 1.0
        assert analysis.spectral_radius(hi * (1 + 1e-6), s) > 1.0
    # quarter chord: the -pi/8 feedthrough acting one step late makes a z ~ -pi Kp / 8 pole;
    # the paper's IBPM run blows up between Kp = 2 and 3
    hi_q = ranges["quarter"].intervals[0][1]
    assert 2.0 < hi_q < 3.0 and hi_q < 8 / math.pi
    assert ranges["mid"].intervals[0][1] > 5 * hi_q


def test_prediction_matches_plant_behaviour(ranges):
    # a smooth gust has almost nothing at the Nyquist rate where the instability lives, so
    # kick the loop with a one-step command pulse first
    hi_q = ranges["quarter"].intervals[0][1]
    gust = GustSequence((Gust(Dx=0.12, Dy=0.05, y0=0.1, sigma_x=0.08, sigma_y=0.08),))
    result = {}
    for kp in (0.9 * hi_q, 1.1 * hi_q):
        p = LinearPlant("quarter")
        p.reset(gust)
        m, _ = p.step(0.1)
        cls, acts = [], []
        for _ in range(99):
            m, cut = p.step(kp * m.cl)
            cls.append(abs(m.cl))
            acts.append(m.action)
            assert not cut
        result[kp] = (np.array(cls), np.array(acts))
    cl_s, _ = result[0.9 * hi_q]
    cl_u, a_u = result[1.1 * hi_q]
    assert cl_s[-10:].max() < 0.5 * cl_s.max()            # decays after the gust
    # grows into a saturated period-2 oscillation, as the pole z < -1 predicts
    assert np.all(np.abs(a_u[-10:]) == 10.0)
    assert np.all(np.sign(a_u[-10:-1]) == -np.sign(a_u[-9:]))
    assert cl_u[-10:].min() > 10 * cl_s[-10:].max()


def test_closed_loop_poles_match_spectral_radius():
    s = analysis.pitch_model("quarter")
    z = analysis.closed_loop_poles(3.0, s)
    assert abs(z[0]) == pytest.approx(analysis.spectral_radius(3.0, s))
    assert z[0].real < -1  # the instability is a period-2 (sign-flipping) oscillation


def _run_controller(plant, ctrl, gusts, n=100, return_cl=False):
    """Episode reward with a discrete controller (inputs [cl, alpha, action]); None: a = 0."""
    m = plant.reset(gusts)
    if ctrl is not None:
        A, B, C, D = (np.asarray(M) for M in (ctrl.A, ctrl.B, ctrl.C, ctrl.D))
        xc = np.zeros(A.shape[0])
    cl, act, cut = [], [], False
    for _ in range(n):
        a = 0.0
        if ctrl is not None:
            u = np.array([m.cl, m.alpha, m.action])
            a = float(C[0] @ xc + D[0] @ u)
            xc = A @ xc + B @ u
        m, cut = plant.step(a)
        cl.append(m.cl)
        act.append(m.action)
        if cut:
            break
    if return_cl:
        return np.array(cl)
    return episode_rewards(np.array(cl), np.array(act), cut).sum()


@pytest.mark.parametrize("pivot", ["mid", "quarter"])
def test_lqg_design(pivot):
    ctrl = analysis.design_lqg(pivot)
    assert ctrl.isdtime(strict=True) and ctrl.dt == 0.03
    assert list(ctrl.input_labels) == ["cl", "alpha", "action"]
    plant = LinearPlant(pivot)
    M = analysis.closed_loop_matrix(plant.sampled, ctrl)
    assert np.abs(np.linalg.eigvals(M)).max() < 1.0
    gust = GustSequence((Gust(Dx=1.2, Dy=0.5, y0=0.1, sigma_x=0.08, sigma_y=0.08),))
    r_lqg = _run_controller(plant, ctrl, gust)
    r_none = _run_controller(plant, None, gust)
    print(f"{pivot}: LQG reward {r_lqg:.2f}, no control {r_none:.2f} on the linear plant")
    assert r_lqg > r_none + 10
    with_sensors = analysis.design_lqg(pivot, measure_sensors=True)
    assert with_sensors.ninputs == 13


def test_spec_roundtrip_and_linear_controller():
    ctrl = analysis.design_lqg("quarter", measure_sensors=True)
    spec = json.loads(json.dumps(analysis.controller_spec(ctrl)))
    assert spec["inputs"][:3] == ["cl", "alpha", "cdp[0]"] and spec["inputs"][-1] == "action"
    back = analysis.statespace_from_spec(spec)
    for a, b in zip((ctrl.A, ctrl.B, ctrl.C, ctrl.D), (back.A, back.B, back.C, back.D),
                    strict=True):
        np.testing.assert_array_equal(a, b)
    # the spec is what gustctrl.controllers builds a LinearController from
    from gustctrl.controllers.spec import controller_from_spec

    plain = analysis.design_lqg("quarter")
    wrapped = controller_from_spec(analysis.controller_spec(plain))
    plant = LinearPlant("quarter")
    gust = GustSequence((Gust(Dx=1.2, Dy=0.5, y0=0.1, sigma_x=0.08, sigma_y=0.08),))
    m = plant.reset(gust)
    wrapped.reset()
    cl_wrapped = []
    for _ in range(50):
        m, _ = plant.step(wrapped(m))
        cl_wrapped.append(m.cl)
    r_own = _run_controller(plant, plain, gust, n=50, return_cl=True)
    np.testing.assert_allclose(cl_wrapped, r_own, rtol=1e-12, atol=1e-12)


def test_mixsyn_optional():
    pytest.importorskip("slycot", reason="H-infinity design needs the optional slycot extra")
    ctrl = analysis.design_mixsyn("mid")
    M = analysis.closed_loop_matrix(LinearPlant("mid").sampled, ctrl)
    print("mixsyn closed-loop spectral radius", np.abs(np.linalg.eigvals(M)).max())
    assert ctrl.isdtime(strict=True)
    assert np.abs(np.linalg.eigvals(M)).max() < 1.0
    gust = GustSequence((Gust(Dx=0.12, Dy=0.05, y0=0.1, sigma_x=0.08, sigma_y=0.08),))
    r, r0 = (_run_controller(LinearPlant("mid"), c, gust) for c in (ctrl, None))
    print(f"mixsyn reward {r:.2f}, no control {r0:.2f} (weak gust, linear plant)")
    assert r > r0


def test_cli(tmp_path, capsys):
    assert main(["linear", "stability", "--pivot", "quarter", "--json", "--gains", "1,3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [g["stable"] for g in out["gains"]] == [True, False]
    png = tmp_path / "sweep.png"
    assert main(["linear", "stability", "--pivot", "mid", "--plot", str(png)]) == 0
    assert png.stat().st_size > 1000
    spec = tmp_path / "lqg.json"
    assert main(["linear", "design", "lqg", "--pivot", "mid", "--out", str(spec)]) == 0
    data = json.loads(spec.read_text())
    assert data["inputs"] == ["cl", "alpha", "action"] and data["dt"] == 0.03


def test_pid_statespace_is_the_pid_controller_off_saturation():
    from gustctrl.controllers import PID
    from gustctrl.plant.base import Measurement

    kp, ki, kd, tf, dt = 5.85, 304.0, 0.035, 0.02, 0.03
    pid = PID(kp, ki, kd, tf=tf, bumpless=False)
    ss = analysis.pid_statespace(kp, ki, kd, tf=tf, dt=dt)
    y = np.random.default_rng(0).normal(scale=0.1, size=40)
    out = [pid(Measurement(t=k * dt, cdp=np.zeros(0), cl=y[k], cd=0.0, alpha=0.0,
                       alpha_dot=0.0))
           for k in range(len(y))]
    # from the PID's state after its first call (which has no derivative yet) on,
    # the state space reproduces every output
    pid2 = PID(kp, ki, kd, tf=tf, bumpless=False)
    pid2(Measurement(t=0.0, cdp=np.zeros(0), cl=y[0], cd=0.0, alpha=0.0, alpha_dot=0.0))
    st = pid2.state
    x = np.array([st["integral"], st["derivative"], st["y_prev"]])
    A, B, C, D = (np.asarray(m) for m in (ss.A, ss.B, ss.C, ss.D))
    for k in range(1, len(y)):
        u = np.array([y[k], 0.0])
        assert (C @ x + D @ u)[0] == pytest.approx(out[k], rel=1e-12, abs=1e-12)
        x = A @ x + B @ u
    # unused terms carry no states, so a P law is the P loop of spectral_radius
    assert analysis.pid_statespace(2.0).nstates == 0
    s = analysis.pitch_model("quarter")
    for k in (1.0, 3.0):
        assert analysis.loop_spectral_radius(analysis.pid_statespace(k), "quarter") == \
            pytest.approx(analysis.spectral_radius(k, s), rel=1e-12)


def test_the_first_tuned_quarter_chord_pid_is_an_unstable_loop():
    # Tuned on 100-step episodes, where it scored 98.5, this PID diverges in longer runs:
    # the loop is unstable on every plate model, and the linear plant shows the growth.
    ss = analysis.pid_statespace(5.85, 304.0, 0.035, tf=0.03)
    for model in ("classical", "br", "fitted"):
        assert analysis.loop_spectral_radius(ss, "quarter", model) > 1.03
    stable = analysis.pid_statespace(4.717, 251.19, 0.035, tf=0.03)
    assert analysis.loop_spectral_radius(stable, "quarter", "classical") < 1.0
    from gustctrl.controllers import PID
    from gustctrl.evaluation import case_set
    from gustctrl.sim import simulate

    gusts = case_set("single-15")[0].gusts
    growth = [simulate(LinearPlant("quarter"), PID(*g, tf=0.03), gusts, n_steps=400).cl
              for g in ((5.85, 304.0, 0.035), (4.717, 251.19, 0.035))]
    assert np.abs(growth[0][-50:]).max() > 10 * np.abs(growth[0][100:150]).max()
    assert np.abs(growth[1][-50:]).max() < np.abs(growth[1][100:150]).max()


def test_control_rate_pole_marks_the_high_gain_limit():
    # High-gain P on the added-mass lift loses stability through a real pole crossing
    # z = -1 (a mode that flips sign every step); the control-rate pole tracks it.
    s = analysis.pitch_model("mid")
    rng = analysis.stable_gain_range("mid")
    hi = rng.intervals[-1][1]
    below = analysis.control_rate_pole(analysis.closed_loop_poles(0.97 * hi, s))
    above = analysis.control_rate_pole(analysis.closed_loop_poles(1.03 * hi, s))
    assert below is not None and above is not None
    assert abs(below.imag) < 1e-9 and abs(above.imag) < 1e-9
    assert -1.0 < below.real < -0.8 and above.real < -1.0
    assert analysis.control_rate_pole(np.array([0.9, 0.5 + 0.1j])) is None


def test_cli_controller_loop_poles(capsys):
    # A P spec through --controller gives the poles of --gains for the same gain (two
    # state-space forms of one loop), and a PID spec adds its own.
    assert main(["linear", "stability", "--pivot", "mid", "--json", "--gains", "40",
                 "--controller", "p:kp=40", "--controller", "pid:kp=30,ki=100,kd=0.5"]) == 0
    out = json.loads(capsys.readouterr().out)
    p, pid = out["controllers"]
    assert pid["controller"]["type"] == "pid"
    np.testing.assert_allclose(p["control_rate_pole"], out["gains"][0]["control_rate_pole"],
                               atol=1e-9)
    assert p["spectral_radius"] == pytest.approx(out["gains"][0]["spectral_radius"], abs=1e-9)
    assert pid["poles"] != p["poles"]


def test_cli_linear_controller_loop_poles(tmp_path, capsys):
    # An LQG spec through --controller: the loop of its [cl, alpha] inputs with the model,
    # the same poles as closed_loop_matrix; an LQG that reads the taps is refused.
    spec = tmp_path / "lqg.json"
    assert main(["linear", "design", "lqg", "--pivot", "quarter", "--model", "fitted",
                 "--out", str(spec)]) == 0
    capsys.readouterr()
    assert main(["linear", "stability", "--pivot", "quarter", "--model", "fitted", "--json",
                 "--controller", f"@{spec}"]) == 0
    (loop,) = json.loads(capsys.readouterr().out)["controllers"]
    ctrl = analysis.design_lqg("quarter", "fitted")
    z = np.linalg.eigvals(analysis.closed_loop_matrix(
        analysis.pitch_model("quarter", "fitted"), ctrl, measured=(0, 1)))
    assert loop["stable"] and loop["spectral_radius"] == pytest.approx(np.abs(z).max(),
                                                                       abs=1e-12)
    assert analysis.loop_spectral_radius(ctrl, "quarter", "fitted") == pytest.approx(
        loop["spectral_radius"], abs=1e-12)
    # measuring alpha matters: the same controller read as [cl, action] is another loop
    as_cl_only = np.linalg.eigvals(analysis.closed_loop_matrix(
        analysis.pitch_model("quarter", "fitted"), ctrl[:, [0, 2]], measured=(0,)))
    poles = np.array([complex(*v) for v in loop["poles"]])
    assert not np.allclose(np.sort(np.abs(as_cl_only)), np.sort(np.abs(poles)), atol=1e-3)
    taps = tmp_path / "lqg_taps.json"
    assert main(["linear", "design", "lqg", "--pivot", "quarter", "--sensors",
                 "--out", str(taps)]) == 0
    capsys.readouterr()
    assert main(["linear", "stability", "--pivot", "quarter", "--controller", f"@{taps}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "followed by action" in err[0]
    with pytest.raises(ValueError, match="followed by 'action'"):
        analysis.loop_poles(analysis.design_lqg("quarter", measure_sensors=True), "quarter")


def test_cli_design_opt(tmp_path, capsys):
    # --opt passes a design weight through: the written spec is design_lqg's with it, and
    # differs from the default design; a key the design does not take is one line, exit 2.
    out = tmp_path / "lqg.json"
    assert main(["linear", "design", "lqg", "--pivot", "mid", "--model", "fitted",
                 "--opt", "rate_scale=1", "--opt", "alpha_weight=0.1", "--out", str(out)]) == 0
    spec = json.loads(out.read_text())
    want = analysis.controller_spec(analysis.design_lqg("mid", "fitted", rate_scale=1.0,
                                                       alpha_weight=0.1))
    np.testing.assert_allclose(spec["D"], want["D"], rtol=1e-12)
    default = analysis.controller_spec(analysis.design_lqg("mid", "fitted"))
    assert not np.allclose(spec["D"], default["D"])
    capsys.readouterr()
    for bad, message in (("bandwidth=1", "lqg takes KEY=VALUE"), ("rate_scale=x", "not a number"),
                         ("rate_scale=-1", "rate_scale must be")):
        assert main(["linear", "design", "lqg", "--opt", bad, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize("spec, message", [
    ("none", "only p, pid and linear specs"),
    ("pid:kp=1,dt_control=0.02", "differs from --dt"),
    ("pid:kp=x", "--controller"),
])
def test_cli_controller_bad_spec(capsys, spec, message):
    assert main(["linear", "stability", "--controller", spec]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
