"""The core network (paper, section III-B): two stacked LSTM layers.

The core integrates one glimpse vector per step into its internal state; the
top layer's hidden state h_t feeds the locator, the baseliner and, after the
last glimpse, the regressor. Two ``nn.LSTMCell`` are stepped explicitly, once
per glimpse.
"""

from __future__ import annotations

import torch
import torch.nn as nn

State = tuple[tuple[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
"""((h1, c1), (h2, c2)), each ``[B, H]``: bottom and top LSTM layer."""


class Core(nn.Module):
    """g_t ``[B, input_size]`` and the previous state -> h_t ``[B, H]`` and the new state.

    Weights ``weight_ih`` and ``weight_hh`` are orthogonal, biases zero except
    the forget gate (total bias 1), so early steps keep their memory.
    """

    def __init__(self, input_size: int = 512, hidden: int = 1024) -> None:
        super().__init__()
        self.hidden = hidden
        self.lstm1 = nn.LSTMCell(input_size, hidden)
        self.lstm2 = nn.LSTMCell(hidden, hidden)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        H = self.hidden
        for cell in (self.lstm1, self.lstm2):
            nn.init.orthogonal_(cell.weight_ih)
            nn.init.orthogonal_(cell.weight_hh)
            nn.init.zeros_(cell.bias_ih)
            nn.init.zeros_(cell.bias_hh)
            with torch.no_grad():
                cell.bias_ih[H:2 * H].fill_(1.0)  # gate order: input, forget, cell, output

    def initial_state(self, like: torch.Tensor) -> State:
        """All-zero state for a batch of ``like.shape[0]`` on ``like``'s device and dtype."""
        zeros = like.new_zeros(like.shape[0], self.hidden)
        return (zeros, zeros), (zeros, zeros)

    def forward(self, g: torch.Tensor, state: State) -> tuple[torch.Tensor, State]:
        """``g [B, 512]`` -> ``h_t [B, H]`` (top layer) and the state after this step."""
        h1, c1 = self.lstm1(g, state[0])
        h2, c2 = self.lstm2(h1, state[1])
        return h2, ((h1, c1), (h2, c2))
