"""collision=fast settings, apart from the checker so that the config schema imports no torch."""
from __future__ import annotations

from dataclasses import asdict, dataclass

from components.params import params_from_dict


@dataclass(frozen=True)
class FastParams:
    protrusion: float = 0.02  # metres a link's spheres may reach outside its hull (at most)
    protrusion_fraction: float = 0.3  # ... and at most this fraction of the link's smallest extent
    sphere_spacing: float = 0.004  # verification grid of the sphere fit (finer on thin links)
    sdf_spacing: float = 0.015  # distance grid spacing (speed only: the exact checker decides every label)
    sdf_pad: float = 0.1
    sdf_band: float = 0.05
    sample_edge: float = 0.005
    margin: float = 1e-4
    chunk: int = 32768  # configurations per broad-phase batch (bounds memory)
    pair_table_step: float = 0.05  # radians between the nodes of the joint-space self-pair tables (0: none)
    prune_broad_phase: int = 0  # 1: spheres in front of FCL for the gripper at grasp poses too; 0 (default):
    # exact there (the open gripper straddles the object: ~70% of poses go to FCL anyway, the spheres cost more)

    @classmethod
    def fit_to(cls, protrusion: float) -> "FastParams":
        """The sphere fit at `protrusion` metres, on a verification grid fine enough for it (at most 0.4 of it)."""
        return cls(protrusion=float(protrusion), sphere_spacing=min(0.004, float(protrusion) / 2.5))

    @classmethod
    def from_dict(cls, values: dict | None) -> "FastParams":
        params = params_from_dict(cls, values, "collision")
        if (min(params.protrusion, params.sphere_spacing, params.sdf_spacing, params.sample_edge) <= 0 or params.margin < 0
                or params.chunk < 1 or params.pair_table_step < 0):
            raise ValueError(f"collision=fast params must be positive: {params}")
        return params

    def to_dict(self) -> dict:
        return asdict(self)
