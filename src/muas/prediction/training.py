"""Training the networks (paper §2.1.3): MSE or displacement loss, Adam, best checkpoint."""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import numpy as np
import torch

from muas.data.windows import Windows
from muas.errors import MuasInputError
from muas.prediction.base import rmse_per_step
from muas.prediction.neural import NetworkSettings, NeuralPredictor, SequenceNet
from muas.prediction.representation import RepresentationName, fit_representation

EpochCallback = Callable[[int, float, float], None]
"""Called after each epoch with (epoch, train loss, validation loss)."""

LossName = Literal["mse", "displacement"]
LOSSES: tuple[LossName, ...] = ("mse", "displacement")


@dataclass(frozen=True)
class TrainSettings:
    """How a network is trained (defaults: the paper's Adam lr 1e-4, batch 32, ≤ 100 epochs)."""

    network: NetworkSettings = field(default_factory=NetworkSettings)
    representation: RepresentationName = "track"
    learning_rate: float = 1e-4
    batch_size: int = 32
    max_epochs: int = 100
    patience: int = 15
    """Stop after this many epochs without a better validation loss (0: never)."""
    history_noise_m: float = 0.0
    """If > 0, also train on a copy of every window whose history carries N(0, σ²)
    position noise, σ drawn uniformly in [0, this] per window (targets stay true):
    networks then hold up on measured, not only on clean, histories."""
    mirror: bool = True
    """With a track-aligned input, also train on every window mirrored about its track
    (a left turn becomes a right turn): a physically valid maneuver for free."""
    loss: LossName = "mse"
    """``mse`` (the paper): mean squared output error, which weighs the worst windows
    most. ``displacement``: the mean Euclidean position error in metres over every
    window and step, i.e. the ADE itself (outputs mapped to metres by the
    representation's :meth:`metres`); validation and early stopping use the same."""
    seed: int = 0

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise MuasInputError(f"unknown loss {self.loss!r} (choose from {', '.join(LOSSES)})")
        if self.max_epochs < 1:
            raise MuasInputError(f"--epochs must be >= 1, got {self.max_epochs}")
        if self.batch_size < 1 or self.learning_rate <= 0:
            raise MuasInputError("batch size and learning rate must be positive")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class TrainLog:
    """Loss history of one training run."""

    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    best_epoch: int = 0
    wall_s: float = 0.0
    epoch_s: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _tensors(*arrays: np.ndarray) -> tuple[torch.Tensor, ...]:
    return tuple(torch.from_numpy(np.ascontiguousarray(a)).float() for a in arrays)


def _loss_function(
    name: LossName, metres_scale: float
) -> Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]:
    """Loss of outputs vs targets (n, H, 3) with metres per unit (n, 1, 3)."""
    if name == "mse":
        mse = torch.nn.MSELoss()
        return lambda out, target, metres: mse(out, target)

    def displacement(out: torch.Tensor, target: torch.Tensor, metres: torch.Tensor) -> torch.Tensor:
        # Divided by a fixed typical scale so that the loss is O(1) like the MSE's;
        # the small floor keeps the gradient finite at a perfect forecast.
        squared = (((out - target) * metres) ** 2).sum(dim=-1)
        return torch.sqrt(squared + 1e-6).mean() / metres_scale

    return displacement


def train_network(
    train: Windows,
    val: Windows,
    settings: TrainSettings,
    name: str,
    on_epoch: EpochCallback | None = None,
) -> tuple[NeuralPredictor, TrainLog]:
    """Train one network on ``train`` windows, select it on ``val``.

    The representation (scaler or track scales) is fitted on ``train`` only.
    Returns the predictor at its best validation loss, with its validation
    RMSE(t) as uncertainty, and the loss log.
    """
    if len(train) == 0 or len(val) == 0:
        raise MuasInputError("training needs windows in both the training and validation splits")
    torch.manual_seed(settings.seed)
    generator = torch.Generator().manual_seed(settings.seed)
    representation = fit_representation(settings.representation, train.history, train.future)
    out_steps = settings.network.out_steps

    def prepare(windows: Windows) -> tuple[torch.Tensor, ...]:
        inputs = representation.inputs(windows.history)
        targets = representation.targets(windows.history, windows.future)[:, :out_steps]
        return _tensors(inputs, targets, representation.metres(windows.history))

    x_train, y_train, m_train = prepare(train)
    if settings.history_noise_m > 0:
        rng = np.random.default_rng(settings.seed)
        sigma = rng.uniform(0, settings.history_noise_m, (len(train), 1, 1))
        noisy = replace(
            train, history=train.history + sigma * rng.standard_normal(train.history.shape)
        )
        x_noisy, y_noisy, m_noisy = prepare(noisy)
        x_train, y_train = torch.cat([x_train, x_noisy]), torch.cat([y_train, y_noisy])
        m_train = torch.cat([m_train, m_noisy])
    if settings.mirror and representation.name != "absolute":
        flip = torch.tensor([1.0, -1.0, 1.0])
        # Only the cross-track channel changes sign (a speed channel does not).
        flip_in = torch.ones(x_train.shape[2])
        flip_in[1] = -1.0
        x_train = torch.cat([x_train, x_train * flip_in])
        y_train = torch.cat([y_train, y_train * flip])
        m_train = torch.cat([m_train, m_train])
    x_val, y_val, m_val = prepare(val)
    net = SequenceNet(
        settings.network, input_length=x_train.shape[1], input_channels=x_train.shape[2]
    )
    optimiser = torch.optim.Adam(net.parameters(), lr=settings.learning_rate)
    # Halve the step when validation stalls: fast early progress, fine convergence late.
    schedule = torch.optim.lr_scheduler.ReduceLROnPlateau(optimiser, factor=0.5, patience=3)
    loss_fn = _loss_function(settings.loss, float(m_train.mean()))
    log = TrainLog()
    best_loss, best_state, stale = float("inf"), copy.deepcopy(net.state_dict()), 0
    start = time.perf_counter()
    for epoch in range(1, settings.max_epochs + 1):
        epoch_start = time.perf_counter()
        net.train()
        order = torch.randperm(len(x_train), generator=generator)
        total = 0.0
        for first in range(0, len(order), settings.batch_size):
            batch = order[first : first + settings.batch_size]
            optimiser.zero_grad()
            loss = loss_fn(net(x_train[batch]), y_train[batch], m_train[batch])
            loss.backward()  # type: ignore[no-untyped-call]
            optimiser.step()
            total += float(loss.detach()) * len(batch)
        net.eval()
        with torch.no_grad():
            val_loss = float(
                sum(
                    loss_fn(net(x_val[i : i + 4096]), y_val[i : i + 4096], m_val[i : i + 4096])
                    * len(x_val[i : i + 4096])
                    for i in range(0, len(x_val), 4096)
                )
                / len(x_val)
            )
        log.train_loss.append(total / len(order))
        log.val_loss.append(val_loss)
        log.epoch_s.append(time.perf_counter() - epoch_start)
        schedule.step(val_loss)
        if val_loss < best_loss:
            best_loss, best_state, stale, log.best_epoch = (
                val_loss,
                copy.deepcopy(net.state_dict()),
                0,
                epoch,
            )
        else:
            stale += 1
        if on_epoch is not None:
            on_epoch(epoch, log.train_loss[-1], val_loss)
        if settings.patience and stale >= settings.patience:
            break
    net.load_state_dict(best_state)
    net.eval()
    log.wall_s = time.perf_counter() - start
    predictor = NeuralPredictor(
        net=net,
        representation=representation,
        step_s=train.step_s,
        step_rmse=np.zeros(settings.network.horizon),
        name=name,
    )
    validation_forecast = predictor.predict_positions(val.history)
    return predictor.with_rmse(rmse_per_step(validation_forecast, val.future)), log
