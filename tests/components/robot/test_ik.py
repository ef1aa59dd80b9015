import numpy as np
import pytest
import torch

from components.robot.ik import IKParams, solve_ik
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


def test_params_from_dict():
    assert IKParams.from_dict({"max_iterations": "50", "seed": 3}).max_iterations == 50
    with pytest.raises(ValueError, match="unknown keys"):
        IKParams.from_dict({"iterations": 5})
    with pytest.raises(ValueError, match="position_tolerance"):
        IKParams.from_dict({"position_tolerance": "abc"})
    with pytest.raises(ValueError):
        IKParams.from_dict({"max_iterations": 0})


def test_reaches_fk_goals_and_fails_unreachable(model):
    q_goal = model.random_configurations(400, seed=11)
    targets = model.tcp_pose(q_goal)
    far = targets[:20].clone()
    far[:, :3, 3] += torch.tensor([2.0, 0.0, 0.0])  # 2 m beyond the arm's reach
    params = IKParams()
    result = solve_ik(model, torch.cat([targets, far]), params)
    ok = result.ok[:400]
    assert ok.mean() > 0.9
    assert not result.ok[400:].any() and np.isnan(result.q[400:]).all()
    assert np.isnan(result.q[:400][~ok]).all()
    q = torch.as_tensor(result.q[:400][ok])
    assert model.within_limits(q).all()
    reached = model.tcp_pose(q)
    goal = targets[torch.as_tensor(ok)]
    assert (reached[:, :3, 3] - goal[:, :3, 3]).norm(dim=1).max() <= params.position_tolerance
    cos = ((reached[:, :3, :3].transpose(1, 2) @ goal[:, :3, :3]).diagonal(dim1=1, dim2=2).sum(1) - 1) / 2
    assert torch.arccos(cos.clamp(-1, 1)).max() <= params.rotation_tolerance + 1e-3
    assert result.q.dtype == np.float32 and result.ok.dtype == bool


def test_deterministic_and_independent_of_batch_mates(model):
    targets = model.tcp_pose(model.random_configurations(120, seed=12)).numpy()
    params = IKParams(chunk_size=50)
    a, b = solve_ik(model, targets, params), solve_ik(model, targets, params)
    assert a.q.tobytes() == b.q.tobytes() and (a.ok == b.ok).all()
    alone = solve_ik(model, targets[7:8], params)
    assert alone.ok[0] == a.ok[7]
