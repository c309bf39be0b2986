"""The pure cores in a plain Python loop (no ROS): the paper's closed-loop scenarios.

Motor (dc_motor_sim), estimator (algebraic_estimator) and controller (adaptive_pd) exchange
samples exactly as the lock-step graph does (``closed_loop`` of scripts/motor_sweep.py, the
loop its random-motor benchmark runs too): the controller's voltage is held over the next
sample period, and the estimator is told the voltage that was applied over the interval that
ends at each sample.
"""

import importlib
import math
from pathlib import Path
import sys
from typing import List, Optional, Tuple

from adaptive_pd import AdaptivePD, BezierReference
from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import DCMotor, EncoderParameters, MotorParameters, PlantOptions
import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
sweep = importlib.import_module('motor_sweep')
closed_loop = sweep.closed_loop
relative = sweep.relative

H = sweep.H
TRUE = MotorParameters()


def test_noise_free_switches_in_tens_of_ms_and_tracks_to_zero_error() -> None:
    run = closed_loop(2.5)
    t_switch, estimate = run['at_switch']
    assert t_switch <= 0.04
    assert relative(estimate.A, TRUE.A) < 1e-4 and relative(estimate.B, TRUE.B) < 1e-4
    assert relative(estimate.mu, TRUE.mu) < 1e-3
    log = run['log']
    after = log['t'] >= t_switch
    # The voltage saturates before the switch (A0 = 1 makes kp0 = 100 V/rad) and never after.
    assert np.any(np.abs(log['voltage'][~after]) >= 10.0)
    assert np.all(np.abs(log['voltage'][after]) < 10.0)
    assert run['controller'].state.switch_count == 1
    # Exact encoder: the steady-state error is the compensation band over kp (6e-6 rad).
    assert abs(log['error'][-1]) < 2e-5


#: A relative change of the noise that only moves the last bits of the trajectory: a
#: closed-loop outcome must not depend on it (nor on the BLAS kernel, OPENBLAS_CORETYPE).
LAST_BITS = 1e-12


@pytest.mark.parametrize(('seed', 'perturbation'),
                         [(0, 0.0), (1, 0.0), (2, 0.0), (3, 0.0), (0, LAST_BITS), (3, LAST_BITS)],
                         ids=['0', '1', '2', '3', '0-perturbed', '3-perturbed'])
def test_paper_noise_identifies_in_closed_loop_and_switches(seed: int,
                                                            perturbation: float) -> None:
    run = closed_loop(1.2, noise=1e-3 * (1.0 + perturbation), seed=seed)
    assert run['at_switch'] is not None, 'no switch within 1.2 s'
    t_switch, estimate = run['at_switch']
    assert relative(estimate.A, TRUE.A) < 0.01 and relative(estimate.B, TRUE.B) < 0.01
    assert relative(estimate.mu, TRUE.mu) < 0.05
    log = run['log']
    assert np.all(np.abs(log['voltage'][log['t'] > t_switch]) < 10.0)


@pytest.mark.parametrize('seed', [1, 3])
def test_paper_noise_velocity_after_the_switch_is_the_filters(seed: int) -> None:
    """Once identified, the velocity is the window filters' (or the model's near rest).

    The filters over ``state_window`` (50 samples) have a deviation of 0.036 rad/s at 1e-3
    rad of noise; the RMS error after the switch stays within that (bias near rest
    included, below 1.4 times it). Cut to the D = 10 samples since the direction
    classifier last saw the motion, their deviation is 0.39 rad/s: a slow approach to the
    target, whose slope the classifier leaves undecided, then puts errors of up to 0.9
    rad/s into the velocity (RMS 0.087 rad/s on seed 1, 0.052 on seed 3).
    """
    run = closed_loop(2.5, noise=1e-3, seed=seed)
    t_switch, _ = run['at_switch']
    log = run['log']
    after = log['t'] >= t_switch
    assert math.sqrt(np.mean(np.square(log['velocity_error'][after]))) < 0.05


@pytest.mark.parametrize('seed', range(2))
def test_paper_noise_tracking_error_settles_within_the_noise(seed: int) -> None:
    """After the move the true error settles inside the noise, not at the dead zone's edge.

    At rest the estimator averages the position over the 50 samples since the stop, so the
    command band is 3 kp noise / sqrt(50): the motor breaks away until the averaged error is
    inside 3 noise / sqrt(50) = 0.42 mrad, and that mean is within noise / sqrt(50) = 0.14 mrad
    of the truth. With the measured position (the paper's) the bands are those of the raw
    sample, 3 kp noise for the compensation's sign and 2 kp noise for the breakaway
    compensation, and the error stops above the noise.
    """
    noise = 1e-3
    run = closed_loop(2.5, noise=noise, seed=seed)
    log = run['log']
    last = log['t'] > 2.0
    rms = math.sqrt(np.mean(np.square(log['error'][last])))
    assert rms < noise
    assert np.all(np.abs(log['voltage'][log['t'] > 1.2]) < 10.0)
    if seed == 0:
        paper = closed_loop(2.5, noise=noise, seed=seed, position_source='measured')['log']
        assert math.sqrt(np.mean(np.square(paper['error'][last]))) > noise


def test_a_weaker_motor_settles_within_the_noise_too() -> None:
    """A = 12, B = 3, mu = 4: the PD command at rest is 14 % of mu/A per mrad of error.

    Its start from rest under the compensated command crawls (0.6 rad/s^2 net at 5 mrad of
    error), well below the window filters' noise; with their velocity the compensation took a
    random sign every other sample and the motor stayed 4-7 mrad short (six seeds; 2.5 mrad
    on this one with the window origins of _moving_before). The
    estimator's motion from rest keeps the sign, and the error settles inside the noise.
    """
    noise = 1e-3
    log = closed_loop(3.0, noise=noise, seed=1,
                      params=MotorParameters(A=12.0, B=3.0, mu=4.0))['log']
    last = log['t'] > 2.5
    assert math.sqrt(np.mean(np.square(log['error'][last]))) < noise


def test_a_stronger_motor_stops_the_rail_to_rail_chatter_and_switches_early() -> None:
    """A = 250, B = 40, mu = 80, a = 25 (a > B/2): A kv0 h = 12 at 1 kHz with A0 = 1.

    The initial command jumps from rail to rail every sample; cutting the initial gains when
    it does ends that, and the identification no longer waits for the move to calm it.
    """
    fast = MotorParameters(A=250.0, B=40.0, mu=80.0)
    run = closed_loop(1.0, params=fast, a=25.0)
    t_switch, estimate = run['at_switch']
    assert t_switch < 0.15  # 0.062 s; 0.485 s without the cut
    assert relative(estimate.A, fast.A) < 1e-3 and relative(estimate.B, fast.B) < 1e-3
    # Without the cut the rails' chatter leaves the windows to events the slope misses
    # (five violations in a row within one motion): late, or, once the estimator takes them
    # for model error, not within the second at all. The output-error stage follows the
    # record through the chatter's reversals and is ready at once with A and B exact.
    windows = {'output_error': False}
    paper = closed_loop(1.0, params=fast, a=25.0, chatter_samples=0,
                        estimator_settings=windows)['at_switch']
    assert paper is None or paper[0] > 0.3
    t_stage, at_stage = closed_loop(1.0, params=fast, a=25.0, chatter_samples=0,
                                    estimator_settings={'output_error': True})['at_switch']
    assert t_stage < 0.15  # 0.024 s
    assert relative(at_stage.A, fast.A) < 1e-3 and relative(at_stage.B, fast.B) < 1e-3
    log = run['log']
    assert np.all(np.abs(log['voltage'][log['t'] > t_switch + 0.05]) < 10.0)


def test_noise_free_velocity_stays_exact_at_standstill_under_compensation() -> None:
    """At rest on the target, the compensation holds |A V| near mu: no spurious motion."""
    motor = DCMotor(TRUE)
    estimator = AlgebraicEstimator(sample_time=H)
    controller = AdaptivePD(a=10.0, A0=1.0, B0=1.0)
    applied = 0.0
    errors = []
    for k in range(int(round(2.5 / H)) + 1):
        t = k * H
        estimate = estimator.update(t, motor.position, applied)
        voltage = controller.update(t, motor.position, estimate)
        if controller.state.switched:
            errors.append(estimate.velocity - motor.velocity)
        applied = motor.step(voltage, H)
    # Without the position-based standstill the compensation and the window filters fed each
    # other bursts of +-0.3 rad/s at rest (RMS 6e-2). What is left: the one sample at which the
    # motor sticks (about 1e-2 rad/s, before the slope shows the stop) and creeping below the
    # 1e-4 rad/s speed threshold, reported as rest.
    assert math.sqrt(np.mean(np.square(errors))) < 1e-3
    assert max(abs(e) for e in errors[-500:]) < 1e-4


class BackAndForth:
    """The paper's move to 1.2 rad, then ``reversals`` moves of ``step`` rad back and forth.

    Each short move lasts ``move_time`` s, and they start evenly from 1 s to 2.8 s: the
    loop reverses at each, and a reversal under friction passes through rest.
    """

    def __init__(self, reversals: int = 12, step: float = 0.01, move_time: float = 0.08
                 ) -> None:
        self._moves = [BezierReference()]
        end = self._moves[0].end
        for k in range(reversals):
            start, end = end, end - step if k % 2 == 0 else end + step
            self._moves.append(BezierReference(
                start=start, end=end, start_time=1.0 + 1.8 * k / reversals,
                duration=move_time))

    def __call__(self, t: float) -> Tuple[float, float]:
        """Return the reference position and velocity at t, rad and rad/s."""
        move = next(move for move in reversed(self._moves) if t >= move.start_time) \
            if t >= self._moves[0].start_time else self._moves[0]
        return move(t)


def exact_loop(params: MotorParameters, duration: float) -> np.ndarray:
    """Return rows (t, held voltage, true and estimated velocity, ready) of the exact loop."""
    motor = DCMotor(params)
    estimator = AlgebraicEstimator(sample_time=H)
    controller = AdaptivePD(a=10.0, A0=1.0, B0=1.0, reference=BackAndForth())
    applied = 0.0
    rows: List[Tuple[float, float, float, float, float]] = []
    for k in range(int(round(duration / H)) + 1):
        t = k * H
        estimate = estimator.update(t, motor.position, applied)
        voltage = controller.update(t, motor.position, estimate)
        rows.append((t, applied, motor.velocity, estimate.velocity, float(estimate.ready)))
        applied = motor.step(voltage, H)
    return np.array(rows)


@pytest.mark.parametrize('params', [
    TRUE, MotorParameters(A=21.9, B=5.72, mu=71.31), MotorParameters(A=101.4, B=1.03, mu=286.76),
    MotorParameters(A=12.0, B=3.0, mu=4.0)],
    ids=['paper', 'high-friction', 'higher-friction', 'weak'])
def test_exact_data_through_the_loops_rests(params: MotorParameters) -> None:
    """Every velocity after identification is the truth to 1e-6 rad/s, through every rest.

    The reference reverses twelve times after the paper's move (:class:`BackAndForth`). The
    loop comes to rest at least once after the switch; at a reversal it rests, often with
    the voltage changing sign at rest, where the zero crossing of the velocity falls in a
    sample whose held drive is within the friction (2-13 rests and 0-5 such turns on these
    motors), but which reversals do depends on the last bits of the trajectory, so only the
    one rest is asserted (the voltage changing sign at rest is asserted in open loop,
    ``test_estimator.py``). The hybrid model carries the velocity wherever the window
    filters' window would hold a change of the friction; the identification is exact to
    about 1e-9 relative, and the model's drift over a filter window, (mu + A |V|) 1e-9 x 50
    ms, is far below the tolerance.
    """
    t, volt, velocity, estimated, ready = exact_loop(params, 3.0).T
    first = int(np.flatnonzero(ready)[0])
    assert np.all(ready[first:] == 1.0)
    resting = velocity == 0.0
    stops = np.flatnonzero(resting[1:] & ~resting[:-1]) + 1
    assert np.count_nonzero(stops > first) >= 1
    np.testing.assert_allclose(estimated[first:], velocity[first:], rtol=0.0, atol=1e-6)


def test_a_high_friction_motor_settles_on_exact_data() -> None:
    """A = 21.9, B = 5.72, mu = 71.31 (mu/A = 3.3 V, six times the paper's), exact encoder.

    The motor overshoots the target by 4 mrad, stops, and must creep back under a
    compensation that holds |A V| just above mu. The estimator's model from rest restarted
    from 0 at every sample the slope still read as rest, fell three samples behind the creep,
    and handed the states to the window filters straddling the start (0.9 rad/s off): the
    loop stick-slipped 5 mrad beyond the target for the rest of the run (4.2e-3 rad RMS over
    the last 0.5 s). With the model carrying the rest that goes on, the error decays as the
    pole placement says. At each stop the window filters straddle the jump of the friction
    from mu to the static value, and were off by up to 0.9 rad/s for the ten samples until
    the slope showed the rest (velocity RMS after the switch 0.033 rad/s): the model's stop
    now ends the motion at once (1.8e-5).
    """
    motor = MotorParameters(A=21.9, B=5.72, mu=71.31)
    run = closed_loop(3.0, params=motor)
    t_switch, estimate = run['at_switch']
    assert t_switch < 0.04
    log = run['log']
    last = log['t'] > 2.5
    assert math.sqrt(np.mean(np.square(log['error'][last]))) < 2e-5  # 3e-6 rad
    assert np.all(np.abs(log['voltage'][log['t'] > t_switch]) < 10.0)
    after = log['t'] > t_switch
    assert math.sqrt(np.mean(np.square(log['velocity_error'][after]))) < 1e-3


@pytest.mark.parametrize('perturbation', [0.0, 1e-12, -1e-12],
                         ids=['as-is', 'A-plus-1e-12', 'A-minus-1e-12'])
def test_a_high_friction_motor_settles_behind_an_encoder(perturbation: float) -> None:
    """A = 101.4, B = 1.03, mu = 286.76 (mu/A = 2.8 V), 2000 counts per revolution.

    The loop overshoots the target and creeps back; each stop comes under a voltage that the
    controller turns at once, and the counts cannot show the stop for many samples. The
    hybrid model recognizes the stop from the last estimate the window filters made wholly
    in the motion, so the velocity error after the switch stays near the counts' own
    velocity resolution, q / sqrt(12) over the filter window (about 6e-4 rad/s), far from
    the mu h = 0.29 rad/s one sample of misread friction costs: 0.01 rad/s is asserted. The
    trajectory is chaotic in the last bits (stick-slip against a lattice): a change of A by
    1e-12 relative, or another BLAS kernel, gives another trajectory, and the assertions
    hold for each.
    """
    motor = MotorParameters(A=101.4 * (1.0 + perturbation), B=1.03, mu=286.76)
    run = closed_loop(3.0, params=motor, counts_per_revolution=2000)
    assert run['at_switch'] is not None
    log = run['log']
    last = log['t'] > 2.5
    count = 2.0 * math.pi / (2000 * EncoderParameters().gear_ratio)
    assert math.sqrt(np.mean(np.square(log['error'][last]))) < count
    after = log['t'] > run['at_switch'][0]
    assert math.sqrt(np.mean(np.square(log['velocity_error'][after]))) < 0.01


@pytest.mark.parametrize(('index', 'perturbation'), [(5, 0.0), (17, 0.0), (5, LAST_BITS)],
                         ids=['motor-5', 'motor-17', 'motor-5-perturbed'])
def test_the_chatter_of_a_high_friction_motor_is_no_model_mismatch(
        index: int, perturbation: float) -> None:
    """Motors 5 and 17 of the sweep's first 20 (seed 1): mu/A = 2.9 and 3.5 V, 2000 counts.

    Before the switch the command chatters between the rails, and against this much friction
    the motor stops or reverses every few samples, within the centered slope's resolution:
    windows that violate the model, two in a row within what the slope takes for one motion.
    The voltage took both signs over each of them, so the drive opposed the motion there:
    events, not the model's error. The identification stays out of the model-mismatch state
    and switches with A and B right, as with misfit_policy 'reject'.
    """
    params, seeds = sweep.motors(20, 1)[index]
    params = MotorParameters(A=params.A * (1.0 + perturbation), B=params.B, mu=params.mu)
    run = closed_loop(1.0, seed=seeds[2], params=params, counts_per_revolution=2000)
    assert run['at_switch'] is not None, 'no switch within 1 s'
    _, estimate = run['at_switch']
    assert relative(estimate.A, params.A) < 0.01 and relative(estimate.B, params.B) < 0.01
    assert not any('model mismatch' in status for status in run['log']['status'])


def test_the_creep_at_rest_on_exact_data_is_no_model_mismatch() -> None:
    """Motor 2 of the off-model benchmark (A = 35.5, B = 15.0, mu = 58.2), exact, a = 20.

    At rest under compensation the drive A V stays within the friction, and the motor creeps
    and sticks below anything the slope resolves on exact data: windows that violate the
    model by events, two in a row within what the slope takes for one motion. Taken for model
    error, they put the estimator in the model-mismatch state after the switch, and the first
    window pooled there (a creep under a constant voltage, where A is not identifiable)
    replaced the published A by 0.03. The identified drive within the friction marks such a
    window, and the estimate stays exact.
    """
    params = sweep.motors(2, 1)[1][0]
    run = closed_loop(2.0, params=params, a=20.0)
    assert run['at_switch'] is not None
    log = run['log']
    ready = log['ready'].astype(bool)
    assert np.all(np.abs(log['A'][ready] / params.A - 1.0) < 1e-3)
    assert np.all(np.abs(log['B'][ready] / params.B - 1.0) < 1e-3)
    assert not any('model mismatch' in status for status in log['status'])


@pytest.mark.parametrize('motor, options', [
    (None, PlantOptions(command_delay=1)),
    (1, PlantOptions(electrical_lag=2e-4)),
])
def test_a_creep_window_near_rest_does_not_drag_the_model_error_pool(
        motor: Optional[int], options: PlantOptions) -> None:
    """Off the model behind an exact encoder at a = 20: A and B within 5 % once ready.

    The paper's motor with the command applied one sample late, and motor 2 of the off-model
    benchmark (A = 35.5, B = 15.0, mu = 58.2) behind a 0.2 ms electrical lag: both put the
    estimator in the model-mismatch state, where the closed windows are pooled as random
    effects. Near rest after the move the drive is within the friction and the motor sticks
    over part of a window, whose rows then read A near 0 (or of the other sign) with a
    deviation of a fraction of 1 rad/(s^2 V); pooled, that one window set the between-window
    scatter and pulled the reported A halfway to 0. 5 % is issue 13's target; the estimate
    stays within 3.5 %.
    """
    params = TRUE if motor is None else sweep.motors(2, 1)[motor][0]
    run = closed_loop(2.0, params=params, a=20.0, options=options)
    log = run['log']
    ready = log['ready'].astype(bool)
    assert ready.any()
    assert np.all(np.abs(log['A'][ready] / params.A - 1.0) < 0.05)
    assert np.all(np.abs(log['B'][ready] / params.B - 1.0) < 0.05)


def test_a_motor_with_little_viscous_friction_switches_before_it_stalls() -> None:
    """A = 21.9, B = 5.72, mu = 71.31, 1e-3 rad noise: B is judged against the pole a = 10.

    Before the switch there is no Coulomb compensation, and this motor (mu/A = 3.3 V) stops
    about 0.08 rad short of the reference once the move ends; nothing new is learnt after
    that. By then B's deviation is 0.024 1/s, 0.4 % of B: relative to B itself
    (viscous_scale 0.1) it never gets to 0.35 %, and the loop stays where it stopped;
    relative to a it is 0.24 %, and the loop switches and settles. (The stalled
    identification's readiness, ``stall_time``, would switch it too, later: it is off for the
    contrast.) That is the windows' readiness (``output_error`` off); the output-error
    stage, whose readiness takes B relative to max(|B|, 1/t), does not depend on
    ``viscous_scale`` and switches at 0.58 s with A and B within 0.5 %.
    """
    motor = MotorParameters(A=21.9, B=5.72, mu=71.31)
    noise = 1e-3
    run = closed_loop(3.0, noise=noise, seed=0, params=motor)
    assert run['at_switch'] is not None
    t_switch, estimate = run['at_switch']
    assert t_switch < 1.0  # 0.74 s
    assert relative(estimate.A, motor.A) < 0.01 and relative(estimate.B, motor.B) < 0.02
    log = run['log']
    last = log['t'] > 2.5
    assert math.sqrt(np.mean(np.square(log['error'][last]))) < noise
    contrast = {'viscous_scale': 0.1, 'stall_time': 0.0}
    stalled = closed_loop(3.0, noise=noise, seed=0, params=motor,
                          estimator_settings={**contrast, 'output_error': False})
    assert stalled['at_switch'] is None
    assert abs(stalled['log']['error'][-1]) > 0.05
    staged = closed_loop(3.0, noise=noise, seed=0, params=motor,
                         estimator_settings={**contrast, 'output_error': True})
    assert staged['at_switch'] is not None
    t_stage, at_stage = staged['at_switch']
    assert t_stage < 1.0  # 0.58 s
    assert relative(at_stage.A, motor.A) < 0.01 and relative(at_stage.B, motor.B) < 0.01


@pytest.mark.parametrize('perturbation', [0.0, LAST_BITS], ids=['as-is', 'perturbed'])
def test_a_stalled_identification_is_ready_within_stall_rel_std(perturbation: float) -> None:
    """A = 56.27, B = 17.5, mu = 174.37 (mu/A = 3.1 V), 1e-3 rad noise, seed 157.

    Without compensation before the switch the initial loop stops 0.08 rad short once the
    move ends, with A and B known to 0.23 % and 0.42 %: nothing more comes, and with
    readiness at ``ready_rel_std`` only it never switched. After ``stall_time`` without
    improvement the estimator is ready within ``stall_rel_std``, the loop switches, and the
    compensation brings the motor to the target. That is the windows' readiness
    (``output_error`` off): the output-error stage keeps the information of the reversals
    and stops before the move ends and is ready at 0.57 s with A and B within 0.7 %.
    """
    motor = MotorParameters(A=56.27, B=17.5, mu=174.37)
    noise = 1e-3 * (1.0 + perturbation)
    staged = closed_loop(3.0, noise=noise, seed=157, params=motor,
                         estimator_settings={'output_error': True})
    assert staged['at_switch'] is not None
    t_stage, at_stage = staged['at_switch']
    assert t_stage < 1.0 and at_stage.status == 'ready'  # 0.573 s
    assert relative(at_stage.A, motor.A) < 0.01 and relative(at_stage.B, motor.B) < 0.01
    log = staged['log']
    assert math.sqrt(np.mean(np.square(log['error'][log['t'] > 2.5]))) < noise
    windows = {'output_error': False}
    run = closed_loop(3.0, noise=noise, seed=157, params=motor, estimator_settings=windows)
    assert run['at_switch'] is not None
    t_switch, estimate = run['at_switch']
    assert estimate.status == 'ready (information stalled)'
    assert 1.0 < t_switch < 1.5  # 1.06 s: the move ends at 1 s
    assert relative(estimate.A, motor.A) < 0.01 and relative(estimate.B, motor.B) < 0.01
    log = run['log']
    assert math.sqrt(np.mean(np.square(log['error'][log['t'] > 2.5]))) < noise
    assert np.all(np.abs(log['voltage'][log['t'] > t_switch]) < 10.0)
    never = closed_loop(3.0, noise=noise, seed=157, params=motor,
                        estimator_settings={**windows, 'stall_time': 0.0})
    assert never['at_switch'] is None
    assert abs(never['log']['error'][-1]) > 0.05


def test_the_motor_sweep_prints_its_table(tmp_path: Path) -> None:
    """scripts/motor_sweep.py on two motors, 1 s each: a row per encoder, and its files."""
    assert sweep.main(['--motors', '2', '--duration', '1.0', '--jobs', '1',
                       '--out', str(tmp_path)]) == 0
    lines = (tmp_path / 'summary.md').read_text().splitlines()
    for name, *_ in sweep.ENCODERS:
        assert any(line.startswith(f'| {name} | ') and ' of 2 |' in line for line in lines)
    rows = __import__('json').loads((tmp_path / 'rows.json').read_text())
    assert len(rows) == 2 * len(sweep.ENCODERS)
    assert all(row['tracking_rms'] >= 0.0 for row in rows)
