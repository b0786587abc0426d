"""Actor and critic networks of the paper (Table II): 2 hidden layers × 100 ReLU.

Both work in *network units*: scaled observations (see :mod:`tv_rl_tuner.env.spaces`) and
normalised actions in [-1, 1]. The critic's action input is that normalised action, not W_df.

Besides the ``nn.Module`` forward (autograd), :func:`mlp_forward`, :func:`mlp_param_grads` and
:func:`mlp_input_grad` are a hand-written forward/backward of :func:`mlp` on its live parameters
(see :func:`linear_layers`). The DDPG update uses them: with ~30 tiny ops per pass, autograd's
per-op bookkeeping cost more than the arithmetic. The forward is the same ATen ops as
``nn.Linear``/``nn.ReLU`` (``F.linear`` is ``addmm(b, x, W.t())`` for a 2-D input, in C++:
one Python call fewer per layer), so it gives bit-identical outputs; the backward
computes the same products autograd would, possibly in a different floating-point order.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn


class LinearParams(NamedTuple):
    """The live parameters of one ``nn.Linear``."""

    weight: torch.Tensor  # (out, in), the module's Parameter
    bias: torch.Tensor  # (out,)


Layers = list[LinearParams]


def mlp(n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    """``n_in → hidden → ReLU → hidden → ReLU → n_out`` (linear output)."""
    return nn.Sequential(
        nn.Linear(n_in, hidden),
        nn.ReLU(),
        nn.Linear(hidden, hidden),
        nn.ReLU(),
        nn.Linear(hidden, n_out),
    )


class Actor(nn.Module):
    """Deterministic policy μ(s): scaled obs (B, obs_dim) → normalised action (B, action_dim)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: int = 100) -> None:
        super().__init__()
        self.net = mlp(obs_dim, hidden, action_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Action value Q(s, a): concat(scaled obs, normalised action) → (B, 1), linear output."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: int = 100) -> None:
        super().__init__()
        self.net = mlp(obs_dim + action_dim, hidden, 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat((obs, action), dim=-1))


def linear_layers(net: nn.Sequential) -> Layers:
    """:class:`LinearParams` of each ``nn.Linear`` of ``net``, input to output.

    The tensors are the module's own Parameters (no views: ``copy.deepcopy`` clones each
    Parameter, so cached views would keep pointing at the original), so in-place updates
    (optimiser steps, ``load_state_dict``) are seen by both; replacing a Parameter object
    (``assign=True``) is not, as for a torch optimiser. Flattened, the list is in
    ``net.parameters()`` order.
    """
    return [LinearParams(m.weight, m.bias) for m in net if isinstance(m, nn.Linear)]


def mlp_forward(layers: Layers, x: torch.Tensor) -> list[torch.Tensor]:
    """Activations ``[x, h_1, …, h_{n-1}, out]`` of an :func:`mlp` (ReLU between layers, linear
    output); the hidden ones are what :func:`mlp_param_grads`/:func:`mlp_input_grad` need.

    Call it under ``torch.no_grad()``: nothing here is meant to be recorded by autograd.
    """
    activations = [x]
    last = len(layers) - 1
    for i, layer in enumerate(layers):
        z = F.linear(activations[-1], layer.weight, layer.bias)  # = nn.Linear
        activations.append(z if i == last else z.relu_())
    return activations


def _hidden_grad(
    weight: torch.Tensor, grad_out: torch.Tensor, relu_out: torch.Tensor
) -> torch.Tensor:
    """Gradient w.r.t. a ReLU layer's output ``relu_out`` from the next layer's ``grad_out``."""
    # ReLU backward exactly as autograd does it: zero where the ReLU output is not positive.
    return torch.ops.aten.threshold_backward(grad_out.mm(weight), relu_out, 0)


def mlp_param_grads(
    layers: Layers, activations: list[torch.Tensor], grad_out: torch.Tensor
) -> list[torch.Tensor]:
    """``dL/dθ`` in ``parameters()`` order ``[W_1, b_1, W_2, b_2, …]`` given ``dL/d out``.

    ``activations`` is the :func:`mlp_forward` result for the same parameters; the input's
    gradient is not computed.
    """
    grads: list[torch.Tensor] = []
    grad = grad_out
    for i in range(len(layers) - 1, -1, -1):
        grads[:0] = [grad.t().mm(activations[i]), grad.sum(0)]  # prepend dW_i, db_i
        if i > 0:
            grad = _hidden_grad(layers[i].weight, grad, activations[i])
    return grads


def mlp_input_grad(
    layers: Layers, activations: list[torch.Tensor], grad_out: torch.Tensor
) -> torch.Tensor:
    """``dL/dx`` of the input given ``dL/d out`` (no parameter gradients are computed)."""
    grad = grad_out
    for i in range(len(layers) - 1, 0, -1):
        grad = _hidden_grad(layers[i].weight, grad, activations[i])
    return grad.mm(layers[0].weight)
