"""A multilayer perceptron on one flat float32 parameter vector, with a hand-written backward pass.

The lean DDPG (:mod:`drl.ddpg`) needs the gradients of exactly two losses per update, so it does
without autograd: :meth:`FlatMlp.forward` keeps the hidden activations, and :meth:`FlatMlp.backward`
applies the chain rule layer by layer, writing the weight gradients straight into one flat gradient
vector. One flat vector per network makes the Adam step and the polyak update one call each.
No tensor here requires grad, so autograd records nothing.

Layer l computes ``z_l = h_{l-1} W_l^T + b_l`` (``W_l`` of shape ``(out, in)``, as ``torch.nn.Linear``
stores it); hidden layers apply ReLU, the output layer tanh (the actor: actions in [-1, 1]) or
nothing (the critic: a Q-value). Weights and biases are initialised as ``torch.nn.Linear`` does
(uniform in ``+-1/sqrt(fan_in)``), which is also how Stable-Baselines3 builds its DDPG networks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

_tanh_backward = torch.ops.aten.tanh_backward.grad_input
"""``tanh_backward(grad, y, grad_input=out)``: ``grad (1 - y^2)`` written into ``out``."""
_relu_backward = torch.ops.aten.threshold_backward.grad_input
"""``threshold_backward(grad, h, 0, grad_input=out)``: ``grad`` where ``h > 0``, else 0, written into ``out``
(the derivative autograd uses for ReLU)."""


class FlatMlp:
    """``sizes[0] -> sizes[1] -> ... -> sizes[-1]`` with ReLU between layers.

    Parameters
    ----------
    sizes : sequence of int   input width, hidden widths, output width
    tanh_output : bool        squash the output with tanh (actor) or leave it linear (critic)
    generator : torch.Generator  draws the initial weights (as ``torch.nn.Linear`` would)

    Attributes
    ----------
    theta, grad : (P,) float32 tensors   all weights and biases, and their gradient, layer by layer
    W, b, gW, gb : lists of views        ``W[l] (out, in)``, ``b[l] (out,)`` into ``theta``; ``gW``, ``gb`` into ``grad``
    """

    def __init__(self, sizes: Sequence[int], tanh_output: bool, generator: torch.Generator) -> None:
        self.sizes, self.tanh_output = tuple(sizes), tanh_output
        shapes = list(zip(self.sizes[1:], self.sizes[:-1]))
        self.theta = torch.empty(sum(o * i + o for o, i in shapes))
        self.grad = torch.zeros_like(self.theta)
        self.W, self.b, self.gW, self.gb = [], [], [], []
        self._work: dict[int, tuple[list[torch.Tensor], list[torch.Tensor]]] = {}
        self._more: dict[tuple[str, int, int], torch.Tensor] = {}
        start = 0
        for out, inp in shapes:
            for params, grads, shape in ((self.W, self.gW, (out, inp)), (self.b, self.gb, (out,))):
                size = math.prod(shape)
                params.append(self.theta[start : start + size].view(shape))
                grads.append(self.grad[start : start + size].view(shape))
                start += size
        self.W_t = [W.t() for W in self.W]  # (in, out) views, made once
        bound = [1.0 / math.sqrt(inp) for _, inp in shapes]
        for W, b, k in zip(self.W, self.b, bound):
            W.uniform_(-k, k, generator=generator)
            b.uniform_(-k, k, generator=generator)

    def _buffers(self, batch: int) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """The activation and gradient buffers of a batch of ``batch`` rows, allocated on first use.

        Preallocated so that a gradient step allocates (and page-faults) no new memory.
        """
        if batch not in self._work:
            self._work[batch] = (
                [torch.empty(batch, w) for w in self.sizes[1:]],
                [torch.empty(batch, w) for w in self.sizes[:-1]],
            )
        return self._work[batch]

    def _extra(self, key: tuple[str, int, int], width: int) -> torch.Tensor:
        """A ``(key[1], width)`` buffer kept under ``key`` (the tanh layer's ``dLoss/dz``, a part of ``dLoss/dx``)."""
        if key not in self._more:
            self._more[key] = torch.empty(key[1], width)
        return self._more[key]

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Activations ``[x, h_1, ..., h_{L-1}, y]`` for a batch ``x (B, sizes[0])``; ``y`` is the output.

        The returned tensors are buffers of this network: valid until its next forward of a batch of ``B`` rows.
        """
        out = [x]
        last = len(self.W) - 1
        for l, (W_t, b, z) in enumerate(zip(self.W_t, self.b, self._buffers(len(x))[0])):
            torch.addmm(b, out[-1], W_t, out=z)
            out.append(z.relu_() if l < last else (z.tanh_() if self.tanh_output else z))
        return out

    def backward(
        self,
        acts: list[torch.Tensor],
        dy: torch.Tensor,
        weight_grads: bool = True,
        input_grad: bool = False,
        input_from: int = 0,
    ) -> torch.Tensor | None:
        """Back-propagate ``dy = dLoss/dy (B, sizes[-1])`` through the activations ``acts`` of :meth:`forward`.

        With ``weight_grads``, ``grad`` is overwritten with ``dLoss/dtheta``; without, ``grad`` is left
        alone (the actor's loss is differentiated through the critic, whose weights stay). With
        ``input_grad``, returns ``dLoss/dx[:, input_from:]`` (a buffer, like the activations; the actor
        loss needs only the action columns of the critic's input), else None.
        """
        dh = self._buffers(len(dy))[1]
        if self.tanh_output:  # d tanh = 1 - y^2, into the output's gradient buffer
            dz = _tanh_backward(dy, acts[-1], grad_input=self._extra(("dz", len(dy), 0), self.sizes[-1]))
        else:
            dz = dy
        for l in range(len(self.W) - 1, -1, -1):
            if weight_grads:
                torch.mm(dz.t(), acts[l], out=self.gW[l])
                torch.sum(dz, 0, out=self.gb[l])
            if l > 0:
                torch.mm(dz, self.W[l], out=dh[l])
                dz = _relu_backward(dh[l], acts[l], 0, grad_input=dh[l])
        if not input_grad:
            return None
        if input_from == 0:
            return torch.mm(dz, self.W[0], out=dh[0])
        out = self._extra(("dx", len(dy), input_from), self.sizes[0] - input_from)
        return torch.mm(dz, self.W[0][:, input_from:], out=out)

    def state(self) -> dict[str, object]:
        """What :meth:`from_state` needs to rebuild this network."""
        return {"sizes": list(self.sizes), "tanh_output": self.tanh_output, "theta": self.theta.clone()}

    @classmethod
    def from_state(cls, state: dict) -> FlatMlp:
        """The network :meth:`state` describes."""
        net = cls(state["sizes"], state["tanh_output"], torch.Generator())
        net.theta.copy_(state["theta"])
        return net
