"""The foot-conditioned foothold network (paper Sec. IV-A, Fig. 5), ported from the authors'
released TensorFlow model to PyTorch.

An ERFNet encoder reduces the 40 x 40 elevation patch to a 128-channel 5 x 5 latent; each foot
coefficient (C_p, then C_r, through one shared module) becomes a 5 x 5 map by a transposed
convolution and joins the latent (130 channels); an ERFNet decoder returns to 40 x 40 with one
score per cost class; a one-step mean-field (MRF) head smooths the class scores with a learned
3 x 3 co-occurrence kernel. With 17 classes it has 2,067,934 trainable parameters, the paper's
count (a test).

Conventions of the port: every convolution has a bias (as Keras layers do), BatchNorm momentum
0.7 in the Keras sense (PyTorch ``momentum = 0.3``) and ``eps = 1e-3``, element-wise dropout (as
Keras' ``Dropout``) in the encoder's non-bottleneck blocks only, the MRF co-occurrence kernel
initialised to zeros (as theirs). Heights are normalised inside the model,
``(h - height_offset) / height_scale``, so a checkpoint's config carries its own normalisation.

The encoder does not see the foot: :meth:`FootholdNet.forward_grouped` runs it once per patch
and shares its latent among that patch's feet (the same function as :meth:`FootholdNet.forward`
on the repeated rows, a test), which is how training spends most of its multiply-adds once.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

__all__ = [
    "BN_EPS",
    "BN_MOMENTUM",
    "DownSample",
    "FootholdNet",
    "MeanFieldHead",
    "ModelConfig",
    "NonBottleneck1D",
    "ShapeEncoder",
    "UpSample",
    "count_parameters",
    "optimise_for_inference",
]

BN_MOMENTUM = 0.3  # PyTorch sense: Keras momentum 0.7
BN_EPS = 1e-3  # Keras default


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild a :class:`FootholdNet` (saved in every checkpoint)."""

    num_classes: int = 17  # cost classes, the infeasible one included (Table I)
    dropout: float = 0.3  # encoder dropout (Table II)
    height_offset: float = -0.5  # [m] subtracted from the heights (about minus the hip height)
    height_scale: float = 0.1  # [m] heights are divided by this after the offset
    patch_cells: int = 40  # [cells] input side; must be a multiple of 8


def _bn(channels: int) -> nn.BatchNorm2d:
    return nn.BatchNorm2d(channels, eps=BN_EPS, momentum=BN_MOMENTUM)


class DownSample(nn.Module):
    """concat(3x3 stride-2 conv to ``out - in`` channels, 2x2 max-pool), BN, ELU (ERFNet)."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(cin, cout - cin, 3, stride=2, padding=1)
        self.pool = nn.MaxPool2d(2, stride=2)
        self.bn = _bn(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, cin, H, W) -> (B, cout, H/2, W/2)
        return F.elu(self.bn(torch.cat([self.conv(x), self.pool(x)], dim=1)))


class NonBottleneck1D(nn.Module):
    """ERFNet's factorised residual block: 3x1, ELU, 1x3, BN, ELU, 3x1 and 1x3 dilated, BN,
    dropout, residual add, ELU."""

    def __init__(self, channels: int, dilation: int = 1, dropout: float = 0.0) -> None:
        super().__init__()
        d = dilation
        self.conv1 = nn.Conv2d(channels, channels, (3, 1), padding=(1, 0))
        self.conv2 = nn.Conv2d(channels, channels, (1, 3), padding=(0, 1))
        self.bn1 = _bn(channels)
        self.conv3 = nn.Conv2d(channels, channels, (3, 1), padding=(d, 0), dilation=(d, 1))
        self.conv4 = nn.Conv2d(channels, channels, (1, 3), padding=(0, d), dilation=(1, d))
        self.bn2 = _bn(channels)
        self.dropout = nn.Dropout(dropout) if dropout > 0 else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # shape preserved
        y = F.elu(self.conv1(x))
        y = F.elu(self.bn1(self.conv2(y)))
        y = F.elu(self.conv3(y))
        y = self.dropout(self.bn2(self.conv4(y)))
        return F.elu(y + x)


class UpSample(nn.Module):
    """3x3 stride-2 transposed convolution, BN, ELU."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv = nn.ConvTranspose2d(cin, cout, 3, stride=2, padding=1, output_padding=1)
        self.bn = _bn(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, cin, H, W) -> (B, cout, 2H, 2W)
        return F.elu(self.bn(self.conv(x)))


class ShapeEncoder(nn.Module):
    """A foot coefficient -> a 5 x 5 map: transposed conv (1 -> 1, kernel 5, stride 5), BN, ELU."""

    def __init__(self, size: int = 5) -> None:
        super().__init__()
        self.conv = nn.ConvTranspose2d(1, 1, size, stride=size)
        self.bn = _bn(1)

    def forward(self, value: torch.Tensor) -> torch.Tensor:  # (B,) -> (B, 1, 5, 5)
        return F.elu(self.bn(self.conv(value.view(-1, 1, 1, 1))))


class MeanFieldHead(nn.Module):
    """One mean-field step: ``q = softmax(x)``, ``u = -log q``, a learned 3 x 3 C x C
    co-occurrence kernel with zero diagonal convolves ``q``, ``logits = 1x1 conv(-(u + penalty))``.
    """

    def __init__(self, num_classes: int) -> None:
        super().__init__()
        self.compatibility = nn.Parameter(torch.zeros(num_classes, num_classes, 3, 3))
        self.register_buffer("off_diagonal", 1.0 - torch.eye(num_classes)[:, :, None, None])
        self.out = nn.Conv2d(num_classes, num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, C, H, W) -> (B, C, H, W)
        log_q = F.log_softmax(x, dim=1)
        penalty = F.conv2d(log_q.exp(), self.compatibility * self.off_diagonal, padding=1)
        return self.out(-(-log_q + penalty))


class FootholdNet(nn.Module):
    """The foot-conditioned cost-class network of Fig. 5.

    ``forward(elevation (B, 1, 40, 40) [m, relative to the hip], foot (B, 2) = (C_p, C_r))``
    returns class logits ``(B, num_classes, 40, 40)``.
    """

    def __init__(self, num_classes: int = 17, dropout: float = 0.3, **config: float) -> None:
        super().__init__()
        self.config = ModelConfig(num_classes=num_classes, dropout=dropout, **config)
        if self.config.patch_cells % 8:
            raise ValueError(f"patch_cells must be a multiple of 8, got {self.config.patch_cells}")
        self.encoder = nn.Sequential(
            DownSample(1, 16),
            DownSample(16, 64),
            *(NonBottleneck1D(64, 1, dropout) for _ in range(5)),
            DownSample(64, 128),
            *(NonBottleneck1D(128, d, dropout) for d in (2, 4, 8, 16, 2, 4, 8, 16)),
        )
        self.shape = ShapeEncoder(self.config.patch_cells // 8)
        self.decoder = nn.Sequential(
            UpSample(130, 64),
            NonBottleneck1D(64),
            NonBottleneck1D(64),
            UpSample(64, 16),
            NonBottleneck1D(16),
            NonBottleneck1D(16),
            nn.ConvTranspose2d(16, num_classes, 2, stride=2),
        )
        self.head = MeanFieldHead(num_classes)

    def forward(self, elevation: torch.Tensor, foot: torch.Tensor) -> torch.Tensor:
        if not torch.jit.is_tracing():
            self._check_inputs(elevation, foot)
        return self.decode(self.encode(elevation), foot)

    def encode(self, elevation: torch.Tensor) -> torch.Tensor:
        """The foot-independent latent ``(B, 128, 5, 5)`` of patches ``(B, 1, 40, 40)``."""
        return self.encoder((elevation - self.config.height_offset) / self.config.height_scale)

    def decode(self, latent: torch.Tensor, foot: torch.Tensor) -> torch.Tensor:
        """Class logits ``(B, C, 40, 40)`` of latents ``(B, 128, 5, 5)`` and feet ``(B, 2)``."""
        feet = [self.shape(foot[:, k]) for k in range(2)]  # 2 x (B, 1, 5, 5), shared weights
        scores = self.decoder(torch.cat([latent, *feet], dim=1))  # (B, C, 40, 40)
        return self.head(scores)

    def forward_grouped(self, elevation: torch.Tensor, feet: torch.Tensor) -> torch.Tensor:
        """Logits ``(P * F, C, 40, 40)`` of ``P`` patches ``(P, 1, 40, 40)``, each with ``F`` feet
        ``(P, F, 2)``: the encoder runs once per patch, rows ordered patch by patch."""
        if feet.ndim != 3 or feet.shape[0] != elevation.shape[0] or feet.shape[2] != 2:
            raise ValueError(
                f"feet must be (P, F, 2) for {elevation.shape[0]} patches, got {tuple(feet.shape)}"
            )
        self._check_inputs(elevation, feet[:, 0])
        latent = self.encode(elevation).repeat_interleave(feet.shape[1], dim=0)
        return self.decode(latent, feet.reshape(-1, 2))

    def _check_inputs(self, elevation: torch.Tensor, foot: torch.Tensor) -> None:
        n = self.config.patch_cells
        if elevation.ndim != 4 or tuple(elevation.shape[1:]) != (1, n, n):
            raise ValueError(f"elevation must be (B, 1, {n}, {n}), got {tuple(elevation.shape)}")
        if foot.ndim != 2 or tuple(foot.shape) != (elevation.shape[0], 2):
            raise ValueError(f"foot must be (B, 2) = (C_p, C_r), got {tuple(foot.shape)}")

    def config_dict(self) -> dict[str, float]:
        return asdict(self.config)


def count_parameters(model: nn.Module) -> int:
    """Trainable parameters (the paper's count)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def optimise_for_inference(model: FootholdNet, batch_size: int = 1) -> torch.jit.ScriptModule:
    """A frozen TorchScript copy of ``model`` for fast inference.

    Tracing at ``batch_size`` then ``torch.jit.freeze`` folds every BatchNorm into its
    convolution and inlines the weights; the result equals the eager model in eval mode within
    1e-4 (a test) and runs at any batch size. Call it under ``torch.inference_mode()``.
    """
    n = model.config.patch_cells
    model = model.eval()
    example = (torch.zeros(batch_size, 1, n, n), torch.zeros(batch_size, 2))
    with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
        # torch 2.13 deprecates TorchScript (trace, trace_method, freeze) in favour of
        # torch.export; it stays here, pinned, as the planner's reference path.
        warnings.filterwarnings("ignore", r"`torch\.jit\.", DeprecationWarning)
        traced = torch.jit.trace(model, example, check_trace=False)
        # freeze folds BatchNorm into the convolutions; optimize_for_inference's MKL-DNN layouts
        # were slower at batch 1 here (10.1 vs 6.8 ms), so they are left out.
        frozen = torch.jit.freeze(traced)
    with torch.inference_mode():
        for _ in range(3):  # TorchScript profiles, then optimises, on its first calls (seconds)
            frozen(*example)
    return frozen
