"""IK settings (the `ik` config group), apart from the solver so that the config schema imports no torch."""
from __future__ import annotations

from dataclasses import asdict, dataclass

from components.params import params_from_dict


@dataclass(frozen=True)
class IKParams:
    max_iterations: int = 60  # LM iterations per start
    position_tolerance: float = 0.005  # metres, at the TCP
    rotation_tolerance: float = 0.05  # radians, angle of target^-1 * reached
    damping: float = 0.05  # initial LM lambda (adapted per goal: x0.5 on success, x4 on a rejected step)
    damping_min: float = 1e-6
    damping_max: float = 1e3
    restarts: int = 8  # extra starts for goals that failed from q_start
    restart_std: float = 1.5  # radians: even restarts perturb q_start by N(0, std); odd ones are uniform in the limits
    seed: int = 0
    chunk_size: int = 4096  # goals solved at once (bounds memory)
    stall_window: int = 3  # a start is abandoned when its error norm fell by less than stall_improvement
    stall_improvement: float = 0.1  # (relative) over the last stall_window iterations; 0 disables

    @classmethod
    def from_dict(cls, values: dict | None) -> "IKParams":
        params = params_from_dict(cls, values, "ik", ignore=())
        params.validate()
        return params

    def validate(self) -> None:
        positive = ["max_iterations", "position_tolerance", "rotation_tolerance", "damping", "chunk_size"]
        bad = [n for n in positive if getattr(self, n) <= 0]
        if bad or self.restarts < 0 or self.restart_std < 0:
            raise ValueError(f"ik params: {bad or ['restarts/restart_std']} must be positive (restarts, restart_std >= 0)")
        if self.stall_window < 1 or not 0 <= self.stall_improvement < 1:
            raise ValueError("ik params: stall_window must be >= 1 and stall_improvement in [0, 1)")

    def to_dict(self) -> dict:
        return asdict(self)
