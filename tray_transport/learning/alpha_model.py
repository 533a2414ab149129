"""Learning the friction scale alpha(|v|) from heard slip onsets (the paper's Sec. IV-C).

Samples: (tray speed at t_sliding, alpha = |a_sliding| / (mu_s g)). The paper's augmentation
adds alpha = 1 at v = 0 with a linear interpolation up to the slowest observed sample. The
model is an MLP alpha = g(|v|): three fully connected layers with LeakyReLU and dropout,
trained with torch, deterministic for a seed, validated on a held-out split. The planner
evaluates it through `ExportedAlpha`: a NumPy forward pass with its analytic derivative,
held constant beyond the trained speed range.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tray_transport.physics.friction import SampledFrictionScale

MODEL_FORMAT = "tray_transport.alpha_mlp/1"


class DegenerateData(ValueError):
    """The samples cannot support a model; the message says why."""


class UnfitModel(ValueError):
    """A trained model that must not be used (its validation failed); the message says why."""


MAX_VALIDATION_RMSE = 0.2  # alpha units: a model validating worse than this is refused


def check_samples(speeds, alphas, min_samples: int = 5, min_speed_span: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    speeds, alphas = np.asarray(speeds, dtype=float), np.asarray(alphas, dtype=float)
    if speeds.shape != alphas.shape or speeds.ndim != 1:
        raise DegenerateData("speeds and alphas must be two lists of the same length")
    if len(speeds) < min_samples:
        raise DegenerateData(f"{len(speeds)} slip samples; at least {min_samples} are needed")
    if not (np.all(np.isfinite(speeds)) and np.all(np.isfinite(alphas))):
        raise DegenerateData("the slip samples contain NaN or infinite values")
    if np.any(speeds < 0.0) or np.any(alphas <= 0.0):
        raise DegenerateData("speeds must be >= 0 m/s and alphas > 0")
    if np.ptp(speeds) < min_speed_span:
        raise DegenerateData(
            f"all slip samples lie within {np.ptp(speeds):.3f} m/s of each other; a model of alpha(v) "
            f"needs speeds spread over at least {min_speed_span} m/s"
        )
    return speeds, alphas


def augment(speeds: np.ndarray, alphas: np.ndarray, points: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """The paper's augmentation: alpha = 1 at v = 0, linear up to the slowest observed sample."""
    slowest = int(np.argmin(speeds))
    v_min, alpha_min = speeds[slowest], alphas[slowest]
    fill = np.linspace(0.0, v_min, points, endpoint=False)
    return np.concatenate([fill, speeds]), np.concatenate([1.0 + (alpha_min - 1.0) * fill / max(v_min, 1e-9), alphas])


@dataclasses.dataclass
class ModelInfo:
    name: str
    material: str
    mu_s: float
    version: int
    provenance: str  # where the samples came from (event log, selection)
    num_samples: int
    speed_range: tuple[float, float]  # m/s covered by the (un-augmented) samples
    validation_rmse: float
    train_rmse: float
    seed: int
    hidden: int
    dropout: float
    created: str
    # The slip log's event count when the model was trained: the online refresh's new events are the later
    # ones (learning.online_refresh). None: unknown (a model saved before the refresh existed).
    events_in_log: int | None = None


ALPHA_BOUNDS = (0.1, 1.0)  # alpha is kept within these: the cone stays open, never wider than Coulomb's


class ExportedAlpha:
    """alpha(v) and d alpha / dv from the MLP's weights, in NumPy (eval mode: no dropout).

    Beyond the trained speeds the MLP is evaluated as it is, as the paper's planner uses g(|v|):
    with LeakyReLU layers it continues linearly, with the slope of its last piece. Transport
    moves faster than the collection lines, so holding alpha at its last trained value would
    throw that trend away. The result is bounded to ALPHA_BOUNDS (derivative 0 where bounded).
    """

    def __init__(
        self, layers: Sequence[tuple[np.ndarray, np.ndarray]], speed_scale: float, speed_range, slope: float = 0.01
    ):
        self.layers = [(np.asarray(w, dtype=float), np.asarray(b, dtype=float)) for w, b in layers]
        self.speed_scale = float(speed_scale)
        self.low, self.high = (float(x) for x in speed_range)
        self.slope = slope  # of LeakyReLU

    def __call__(self, speed) -> tuple[np.ndarray, np.ndarray]:
        speed = np.asarray(speed, dtype=float)
        x = (np.maximum(speed, 0.0) / self.speed_scale).reshape(-1, 1)
        dx = np.full_like(x, 1.0 / self.speed_scale)
        for index, (weight, bias) in enumerate(self.layers):
            x, dx = x @ weight.T + bias, dx @ weight.T
            if index < len(self.layers) - 1:
                gain = np.where(x > 0.0, 1.0, self.slope)
                x, dx = x * gain, dx * gain
        raw = x[:, 0].reshape(speed.shape)
        alpha = np.clip(raw, *ALPHA_BOUNDS)
        inside = (speed >= 0.0) & (raw >= ALPHA_BOUNDS[0]) & (raw <= ALPHA_BOUNDS[1])
        return alpha, np.where(inside, dx[:, 0].reshape(speed.shape), 0.0)

    def curve(self, points: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """alpha sampled over [0, the top trained speed] (for the FrictionModel message)."""
        speeds = np.linspace(0.0, self.high, points)
        return speeds, self(speeds)[0]


class SafeCurve(SampledFrictionScale):
    """The safe alpha(v) published with a model (learning.safe_alpha): non-increasing samples from 0 m/s,
    PCHIP between them, held at the last beyond (the floor: the cone nearly closed)."""

    @property
    def high(self) -> float:
        """The fastest sampled speed (m/s)."""
        return float(self.speeds[-1])

    def curve(self, points: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The samples themselves (for the FrictionModel message)."""
        return self.speeds, self.alphas


@dataclasses.dataclass
class TrainedAlpha:
    """A trained model: the paper's MLP and, when the trainer made it safe (with_safe_alpha), the safe
    curve the planner gets instead of the MLP's own extrapolation."""

    info: ModelInfo
    state: dict  # torch state_dict
    speed_scale: float
    safe_curve: tuple[list[float], list[float]] | None = None  # (speeds m/s, alphas) of learning.safe_alpha

    def exported(self) -> ExportedAlpha | SafeCurve:
        """What the planner plans with: the safe curve when there is one, else the MLP."""
        if self.safe_curve is not None:
            return SafeCurve(*self.safe_curve)
        return self.network()

    def network(self) -> ExportedAlpha:
        """The MLP itself (NumPy), whatever the planner gets."""
        keys = sorted({k.rsplit(".", 1)[0] for k in self.state}, key=lambda k: int(k.split(".")[-1]))
        layers = [(self.state[f"{k}.weight"].numpy(), self.state[f"{k}.bias"].numpy()) for k in keys]
        return ExportedAlpha(layers, self.speed_scale, self.info.speed_range)

    def save(self, path) -> Path:
        """Write the model to `path` atomically: to a temporary file beside it, fsynced, renamed.

        OSError (a full or read-only disk) if it cannot be written; the temporary file is
        removed then, and whatever was at `path` stays as it was.
        """
        import torch

        path = Path(path)
        payload = {
            "format": MODEL_FORMAT,
            "info": dataclasses.asdict(self.info),
            "state": self.state,
            "speed_scale": self.speed_scale,
        }
        if self.safe_curve is not None:
            payload["safe_curve"] = [[float(x) for x in self.safe_curve[0]], [float(x) for x in self.safe_curve[1]]]
        buffer = io.BytesIO()  # serialised in memory: torch reports a failed file write as RuntimeError
        torch.save(payload, buffer)
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(path.suffix + ".tmp")
        try:
            with open(temporary, "wb") as stream:
                stream.write(buffer.getbuffer())
                stream.flush()
                os.fsync(stream.fileno())
            temporary.replace(path)  # a crash mid-write never leaves a torn model file
        except BaseException:
            with contextlib.suppress(OSError):
                temporary.unlink(missing_ok=True)
            raise
        return path


def check_fit(trained: TrainedAlpha, max_validation_rmse: float = MAX_VALIDATION_RMSE) -> None:
    """UnfitModel unless the model may be used: its weights finite, its validation and training
    RMSE of alpha finite and the validation RMSE <= `max_validation_rmse` (alpha units), and
    its alpha curve (as published, ExportedAlpha.curve) finite and in (0, 1].

    Training on samples the network cannot fit (alphas of 1e300 from a mu_s of 1e-300, say)
    ends with weights or errors that are not finite or far off; such a model is not published.
    """
    if not all(bool(value.isfinite().all()) for value in trained.state.values()):
        raise UnfitModel("the trained weights are not all finite")
    rmse, train_rmse = trained.info.validation_rmse, trained.info.train_rmse
    if not (math.isfinite(rmse) and math.isfinite(train_rmse)):
        raise UnfitModel(f"validation RMSE {rmse}, training RMSE {train_rmse} of alpha: not finite")
    if rmse > max_validation_rmse:
        raise UnfitModel(f"validation RMSE {rmse:.4g} of alpha is above the bound {max_validation_rmse}")
    _, alphas = trained.exported().curve()
    if not (np.all(np.isfinite(alphas)) and np.all(alphas > 0.0) and np.all(alphas <= 1.0)):
        raise UnfitModel(f"alpha(v) of the model is not finite and in (0, 1]: {alphas.min()} to {alphas.max()}")


def _network(hidden: int, dropout: float):
    import torch

    return torch.nn.Sequential(
        torch.nn.Linear(1, hidden),
        torch.nn.LeakyReLU(0.01),
        torch.nn.Dropout(dropout),
        torch.nn.Linear(hidden, hidden),
        torch.nn.LeakyReLU(0.01),
        torch.nn.Dropout(dropout),
        torch.nn.Linear(hidden, 1),
    )


def train_alpha(
    speeds,
    alphas,
    name: str,
    material: str,
    mu_s: float,
    version: int = 1,
    provenance: str = "",
    seed: int = 0,
    hidden: int = 32,
    dropout: float = 0.05,
    epochs: int = 1500,
    learning_rate: float = 1e-2,
    validation_fraction: float = 0.2,
    min_samples: int = 5,
    initial: TrainedAlpha | None = None,
    events_in_log: int | None = None,
) -> TrainedAlpha:
    """Fit alpha(v) to slip samples (m/s, dimensionless); DegenerateData if they cannot support it.

    The samples are split (seeded) into a held-out `validation_fraction` and the rest, trained on.
    initial: a model to warm-start from: its weights, its architecture (hidden, dropout: the arguments are
    ignored) and its speed scale (the network's input is v / speed_scale, so its weights mean the same
    curve), trained on for `epochs` more.
    """
    import torch

    speeds, alphas = check_samples(speeds, alphas, min_samples)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(speeds))
    n_validation = max(1, int(round(validation_fraction * len(speeds))))
    validation, training = order[:n_validation], order[n_validation:]
    train_v, train_a = augment(speeds[training], alphas[training])
    speed_scale = float(max(speeds.max(), 1e-3)) if initial is None else initial.speed_scale
    if initial is not None:
        hidden, dropout = initial.info.hidden, initial.info.dropout

    torch.manual_seed(seed)
    network = _network(hidden, dropout).double()
    if initial is not None:
        network.load_state_dict(initial.state)
    optimiser = torch.optim.Adam(network.parameters(), lr=learning_rate)
    x = torch.tensor(train_v / speed_scale).reshape(-1, 1)
    y = torch.tensor(train_a).reshape(-1, 1)
    network.train()
    for _ in range(epochs):  # full batch; the seeded generator also draws the dropout masks
        optimiser.zero_grad()
        loss = torch.mean((network(x) - y) ** 2)
        loss.backward()
        optimiser.step()
    network.eval()
    state = {k: v.detach().clone() for k, v in network.state_dict().items()}
    trained = TrainedAlpha(
        ModelInfo(
            name=name,
            material=material,
            mu_s=float(mu_s),
            version=int(version),
            provenance=provenance,
            num_samples=len(speeds),
            speed_range=(float(speeds.min()), float(speeds.max())),
            validation_rmse=math.nan,
            train_rmse=math.nan,
            seed=seed,
            hidden=hidden,
            dropout=dropout,
            created=time.strftime("%Y-%m-%dT%H:%M:%S"),
            events_in_log=events_in_log,
        ),
        state,
        speed_scale,
    )
    model = trained.network()
    rmse = lambda index: float(np.sqrt(np.mean((model(speeds[index])[0] - alphas[index]) ** 2)))  # noqa: E731
    with np.errstate(over="ignore"):  # samples the network cannot fit give inf, which check_fit refuses
        trained.info.validation_rmse, trained.info.train_rmse = rmse(validation), rmse(training)
    return trained


def load_alpha(path) -> TrainedAlpha:
    """A saved model; ValueError if the file is corrupt or of another format."""
    import torch

    try:
        payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many kinds for a damaged file
        raise ValueError(f"cannot read friction model {path}: {error}") from None
    if not isinstance(payload, dict) or payload.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path} is not a {MODEL_FORMAT} friction model")
    try:
        info = payload["info"]
        info["speed_range"] = tuple(info["speed_range"])
        safe = payload.get("safe_curve")
        safe_curve = None if safe is None else (list(map(float, safe[0])), list(map(float, safe[1])))
        trained = TrainedAlpha(ModelInfo(**info), payload["state"], float(payload["speed_scale"]), safe_curve)
        trained.network()(np.array([0.0]))
        trained.exported()(np.array([0.0]))
    except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as error:
        raise ValueError(f"friction model {path} is incomplete: {error}") from None
    return trained


def plot_alpha(speeds, alphas, model: ExportedAlpha, path, title: str = "", reference=None) -> None:
    """A figure like the paper's Fig. 5: alpha samples and the learned alpha(v); optional reference curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6, 4), dpi=100)
    axis.scatter(speeds, alphas, s=14, color="tab:orange", label="heard slip onsets")
    grid = np.linspace(0.0, max(model.high, np.max(speeds)) * 1.05, 200)
    axis.plot(grid, model(grid)[0], color="tab:blue", label="learned alpha(v)")
    if reference is not None:
        axis.plot(grid, reference(grid), color="gray", linestyle="--", label="simulator's alpha_true(v)")
    axis.set_xlabel("tray speed |v| (m/s)")
    axis.set_ylabel("alpha = mu / mu_s")
    axis.set_ylim(0.0, 1.2)
    axis.legend()
    axis.set_title(title or "learned friction scale")
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
