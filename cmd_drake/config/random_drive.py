"""``reference: {type: random_drive}``: a random drive that returns to its
start (thesis 4.6, Fig 4.20), for measuring dead-reckoning drift; drawn in
the Drake Context (`cmd_drake.systems.random_drive`)."""

from dataclasses import dataclass, field

from cmd_drake.config.registry import ReferenceConfigBase, register_reference
from cmd_drake.errors import ScenarioError
from cmd_drake.validation import count, finite_number


@register_reference("random_drive")
@dataclass
class RandomDriveReference(ReferenceConfigBase):
    """``reference: {type: random_drive, ...}``: a smooth random drive that
    returns to its start, for measuring dead-reckoning drift (the thesis'
    Fig 4.20 experiment: random movements in all states, ending where they
    began).

    Each of ``x``, ``y`` (m) and ``phi`` (rad) is
    ``w(t) sum_k A_k sin(2 pi f_k t + psi_k)`` over ``harmonics`` terms with
    ``A_k`` uniform in ``[0.5, 1] amplitude``, ``f_k`` uniform in
    ``[min_frequency_hz, max_frequency_hz]`` and ``psi_k`` uniform, under the
    envelope ``w(t) = sin^2(pi t / duration_s)``: pose and velocity are zero
    at ``t = 0`` and ``t = duration_s`` (and held at zero after).  The
    reference state is ``[x, y, phi, 0, v_b, dphi, 0]`` with the body-frame
    velocity ``v_b = R(phi)^T (dx, dy)``.

    The terms are drawn per run in the Context (`n_draws` uniform numbers
    from a ``RandomSource``, `make_source`): the run's seed
    (``Diagram.SetRandomContext``; the scenario's ``random_seed``) picks the
    drive.  The pure methods take the draws ``u`` explicitly.
    """

    type: str = "random_drive"
    duration_s: float = 60.0
    amplitude_m: float = 0.3
    yaw_amplitude_rad: float = 0.8
    harmonics: int = field(default=3, metadata={"unit": "1 (count)"})
    min_frequency_hz: float = 0.02
    max_frequency_hz: float = 0.1

    def validate(self, where: str = "reference") -> None:
        count(f"{where}.harmonics", self.harmonics, 1)
        finite_number(f"{where}.duration_s", self.duration_s, positive=True)
        finite_number(f"{where}.amplitude_m", self.amplitude_m, nonnegative=True)
        finite_number(f"{where}.yaw_amplitude_rad", self.yaw_amplitude_rad, nonnegative=True)
        lo = finite_number(f"{where}.min_frequency_hz", self.min_frequency_hz, positive=True)
        hi = finite_number(f"{where}.max_frequency_hz", self.max_frequency_hz, positive=True)
        if hi < lo:
            raise ScenarioError(f"{where}.max_frequency_hz: must be >= min_frequency_hz, "
                                f"got {hi} < {lo}")

    @property
    def n_draws(self) -> int:
        """Uniform numbers per drive: amplitude, frequency and phase of each
        harmonic of ``x``, ``y`` and ``phi``."""
        return 9 * int(self.harmonics)

    def pose_and_rate(self, t, u):
        """``(pose (N, 3), d pose / dt (N, 3))`` of the drive with the draws
        ``u`` (`n_draws` numbers in [0, 1)) at the times ``t``."""
        from cmd_drake.systems.random_drive import drive_pose_and_rate
        return drive_pose_and_rate(self, u, t)

    def state(self, t: float, u):
        """Reference state (8) at time ``t`` of the drive ``u``."""
        from cmd_drake.systems.random_drive import drive_states
        return drive_states(*self.pose_and_rate([t], u))[0]

    def position(self, t, u):
        """Reference ``(x, y)`` at the times ``t`` (array) of the drive ``u``,
        shape (len(t), 2)."""
        return self.pose_and_rate(t, u)[0][:, :2]

    def make_source(self, params=None):
        """The `RandomDriveSource` (`cmd_drake.systems.random_drive`); its
        ``draws`` input must be fed (`add_source` does)."""
        from cmd_drake.systems.random_drive import RandomDriveSource
        return RandomDriveSource(self)

    def add_source(self, builder, params=None):
        """The source and its draws: a ``RandomSource`` ("drive_draws",
        uniform, sampling interval `RUN_CONSTANT_INTERVAL_S`, longer than any
        run) into the `RandomDriveSource`, which is returned."""
        from pydrake.common import RandomDistribution
        from pydrake.systems.primitives import RandomSource

        from cmd_drake.systems.sensor_suite import RUN_CONSTANT_INTERVAL_S
        drive = builder.AddSystem(self.make_source(params))
        draws = builder.AddNamedSystem("drive_draws", RandomSource(
            RandomDistribution.kUniform, drive.n_draws, RUN_CONSTANT_INTERVAL_S))
        builder.Connect(draws.get_output_port(), drive.get_draws_input_port())
        return drive
