"""A random drive back to the start (thesis 4.6, Fig 4.20) drawn in the Context.

`RandomDriveSource` outputs the reference state of a smooth random drive
whose terms (amplitudes, frequencies, phases) it reads from an input of
uniform numbers, fed by a Drake ``RandomSource`` with a sampling interval
longer than any run (`cmd_drake.config.random_drive.RandomDriveReference.add_source`
wires both into the closed loop): ``Diagram.SetRandomContext(context, RandomGenerator(seed))`` draws
the drive, so each seed is its own reproducible drive and Monte Carlo over a
built diagram varies it.  The source latches the draws at initialization (the
``RandomSource`` draws once more at t = 0) and, before that, reads them from
its input, so its output is the run's drive at any time.

The drive itself (`drive_terms`, `drive_pose_and_rate`, `drive_states`) is
the pure math of `cmd_drake.config.random_drive.RandomDriveReference`.
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem


def drive_terms(config, u):
    """``(A, omega, psi)``, each (3, harmonics) for ``x``, ``y``, ``phi``,
    from ``3 * 3 * harmonics`` uniform numbers ``u`` in [0, 1): ``A``
    uniform in ``[0.5, 1]`` times the amplitude, the frequency uniform in
    ``[min_frequency_hz, max_frequency_hz]``, the phase uniform in
    ``[0, 2 pi)``."""
    k = int(config.harmonics)
    u = np.asarray(u, dtype=float).reshape(3, 3, k)
    amp = np.array([config.amplitude_m, config.amplitude_m, config.yaw_amplitude_rad])[:, None]
    A = amp * (0.5 + 0.5 * u[0])
    f = config.min_frequency_hz + (config.max_frequency_hz - config.min_frequency_hz) * u[1]
    psi = 2.0 * math.pi * u[2]
    return A, 2.0 * math.pi * f, psi


def drive_pose_and_rate(config, u, t):
    """``(pose (N, 3), d pose / dt (N, 3))`` of the drive ``u`` at the times
    ``t`` (the envelope ``sin^2(pi t / duration_s)``, zero outside
    ``[0, duration_s]``)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    A, w, psi = drive_terms(config, u)
    T = float(config.duration_s)
    tc = np.clip(t, 0.0, T)[:, None, None]
    arg = w[None] * tc + psi[None]
    g = np.sum(A[None] * np.sin(arg), axis=2)          # (N, 3)
    dg = np.sum(A[None] * w[None] * np.cos(arg), axis=2)
    tt = tc[:, :, 0]
    env = np.sin(math.pi * tt / T) ** 2
    denv = (math.pi / T) * np.sin(2.0 * math.pi * tt / T)
    pose = env * g
    rate = denv * g + env * dg
    off = (t < 0) | (t > T)
    pose[off] = 0.0
    rate[off] = 0.0
    return pose, rate


def drive_states(pose, rate):
    """Reference states (N, 8) ``[x, y, phi, 0, v_b, dphi, 0]`` with the
    body-frame velocity ``v_b = R(phi)^T (dx, dy)``."""
    phi = pose[:, 2]
    c, s = np.cos(phi), np.sin(phi)
    x = np.zeros((len(phi), 8))
    x[:, :3] = pose
    x[:, 4] = c * rate[:, 0] + s * rate[:, 1]
    x[:, 5] = -s * rate[:, 0] + c * rate[:, 1]
    x[:, 6] = rate[:, 2]
    return x


class RandomDriveSource(LeafSystem):
    """The reference state (8) of a random drive drawn in the Context
    (module docstring).

    Input port ``draws`` (``9 harmonics`` uniform numbers, constant over a
    run); output port ``reference`` (8), a function of the time and the
    run's draws.

    Parameters
    ----------
    config : RandomDriveReference
    """

    def __init__(self, config):
        LeafSystem.__init__(self)
        config.validate()
        self.config = config
        self.n_draws = 9 * int(config.harmonics)
        self._draws_port = self.DeclareVectorInputPort("draws", self.n_draws)
        # the latched terms (A, omega, psi of `drive_terms`, flat), then 1
        # once latched
        self._index = self.DeclareDiscreteState(self.n_draws + 1)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self._out = self.DeclareVectorOutputPort(
            "reference", 8, self._calc_reference,
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket(),
                                   self.input_port_ticket(self._draws_port.get_index())})

    def terms_in(self, context) -> list:
        """The run's terms ``A, omega, psi`` (`drive_terms`, flattened):
        latched at initialization, before it from the input."""
        v = context.get_discrete_state(self._index).value()
        if v[-1] > 0:
            return v[:-1].tolist()
        return np.concatenate([np.ravel(a) for a in drive_terms(
            self.config, self._draws_port.Eval(context))]).tolist()

    def draws_pose_and_rate(self, context):
        """``(pose (1, 3), rate (1, 3))`` now (`drive_pose_and_rate`, in
        scalars: the output's hot path)."""
        c = self.config
        k = int(c.harmonics)
        terms = self.terms_in(context)
        T = float(c.duration_s)
        t = context.get_time()
        pose, rate = [0.0] * 3, [0.0] * 3
        if 0.0 <= t <= T:
            env = math.sin(math.pi * t / T) ** 2
            denv = (math.pi / T) * math.sin(2.0 * math.pi * t / T)
            for d in range(3):
                g = dg = 0.0
                for j in range(d * k, d * k + k):
                    A, w, psi = terms[j], terms[3 * k + j], terms[6 * k + j]
                    arg = w * t + psi
                    g += A * math.sin(arg)
                    dg += A * w * math.cos(arg)
                pose[d] = env * g
                rate[d] = denv * g + env * dg
        return np.array([pose]), np.array([rate])

    def _on_initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._index).SetFromVector(
            np.append(self.terms_in(context), 1.0))

    def _calc_reference(self, context, output):
        output.SetFromVector(drive_states(*self.draws_pose_and_rate(context))[0])

    def get_draws_input_port(self):
        return self._draws_port

    def get_reference_output_port(self):
        return self._out
