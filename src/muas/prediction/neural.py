"""CNN and LSTM predictors (PyTorch) with one-step rollout or direct output.

``one-step`` (the paper): the network predicts the next step only, trained
with one-step supervision, and the forecast is rolled out autoregressively:
each prediction is appended to the window and the oldest sample dropped.
``direct``: the network outputs all H steps at once, trained on all of them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import numpy as np
import torch
from torch import nn

from muas.data.windows import DEFAULT_WINDOW
from muas.prediction.base import Forecast, check_history
from muas.prediction.representation import Representation
from muas.types import FloatArray

Architecture = Literal["lstm", "cnn"]
OutputMode = Literal["one-step", "direct"]


@dataclass(frozen=True)
class NetworkSettings:
    """Shape of a network."""

    architecture: Architecture = "lstm"
    hidden: int = 64
    """LSTM hidden units per layer, or CNN channels."""
    layers: int = 2
    output: OutputMode = "direct"
    history: int = DEFAULT_WINDOW.history
    horizon: int = DEFAULT_WINDOW.horizon

    @property
    def out_steps(self) -> int:
        return 1 if self.output == "one-step" else self.horizon

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class SequenceNet(nn.Module):
    """LSTM or 1-D CNN over an input sequence (n, L_in, C) -> (n, out_steps, 3)."""

    def __init__(
        self, settings: NetworkSettings, input_length: int, input_channels: int = 3
    ) -> None:
        super().__init__()
        self.settings = settings
        out = settings.out_steps * 3
        self.head: nn.Module
        if settings.architecture == "lstm":
            self.lstm = nn.LSTM(input_channels, settings.hidden, settings.layers, batch_first=True)
            self.head = nn.Linear(settings.hidden, out)
        else:
            convolutions: list[nn.Module] = []
            channels = input_channels
            for _ in range(settings.layers):
                convolutions += [nn.Conv1d(channels, settings.hidden, 3, padding=1), nn.ReLU()]
                channels = settings.hidden
            self.conv = nn.Sequential(*convolutions)
            self.head = nn.Sequential(
                nn.Flatten(),
                nn.Linear(channels * input_length, 128),
                nn.ReLU(),
                nn.Linear(128, out),
            )

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        if self.settings.architecture == "lstm":
            sequence, _ = self.lstm(inputs)
            flat = self.head(sequence[:, -1])
        else:
            flat = self.head(self.conv(inputs.transpose(1, 2)))
        result: torch.Tensor = flat.view(inputs.shape[0], self.settings.out_steps, 3)
        return result


@dataclass(frozen=True)
class NeuralPredictor:
    """A trained network with its representation; implements :class:`Predictor`.

    ``step_rmse`` is the per-axis RMSE(t) measured on the validation split
    when the network was trained; it is the forecast's uncertainty.
    """

    net: SequenceNet
    representation: Representation
    step_s: float
    step_rmse: FloatArray
    name: str = "lstm"
    batch_size: int = field(default=4096, repr=False)

    @property
    def history(self) -> int:
        return self.net.settings.history

    @property
    def horizon(self) -> int:
        return self.net.settings.horizon

    @property
    def settings(self) -> NetworkSettings:
        return self.net.settings

    def _run(self, inputs: FloatArray) -> FloatArray:
        with torch.no_grad():
            outputs = [
                self.net(torch.from_numpy(inputs[i : i + self.batch_size]).float()).double().numpy()
                for i in range(0, len(inputs), self.batch_size)
            ]
        return np.concatenate(outputs) if outputs else np.empty((0, self.net.settings.out_steps, 3))

    def predict_positions(self, windows: FloatArray) -> FloatArray:
        """Forecast positions (n, H, 3) for validated windows (n, L, 3)."""
        self.net.eval()
        if self.net.settings.output == "direct":
            outputs = self._run(self.representation.inputs(windows))
            return self.representation.positions(windows, outputs)
        current = windows.copy()
        steps = []
        for _ in range(self.horizon):
            nxt = self.representation.positions(
                current, self._run(self.representation.inputs(current))
            )[:, 0]
            steps.append(nxt)
            current = np.concatenate([current[:, 1:], nxt[:, None]], axis=1)
        return np.stack(steps, axis=1)

    def forecast(self, history: FloatArray) -> Forecast:
        windows = check_history(history, self.history, self.name)
        mean = self.predict_positions(windows)
        rmse = np.broadcast_to(self.step_rmse, (len(windows), self.horizon)).copy()
        return Forecast(mean=mean, rmse=rmse)

    def with_rmse(self, step_rmse: FloatArray) -> NeuralPredictor:
        return replace(self, step_rmse=np.asarray(step_rmse, dtype=float))
