"""Configuration: plain dataclasses, three presets, saved whole inside every checkpoint.

Every number of the paper (``../shared/docs/REWEAVER.md``) is a field here; the ``paper`` preset
holds the paper's values, ``cpu-small`` what learns on two CPU cores in an hour, ``tiny`` what the
tests train in seconds. ``Config.from_dict`` refuses unknown keys (naming them), so a checkpoint
or a ``--set`` override never silently drops a setting.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


@dataclass
class EncoderConfig:
    """DINOv2 ViT/14 with register tokens (ViT-S/14 reg4 in the paper)."""
    image_size: int = 518            # input views are image_size² pixels
    patch_size: int = 14
    dim: int = 384
    depth: int = 12
    heads: int = 6
    mlp_ratio: float = 4.0
    registers: int = 4
    layerscale: float = 1e-5         # DINOv2's LayerScale init
    pos_grid: int = 37               # the learned position table's grid (official checkpoint: 37²)


@dataclass
class AggregatorConfig:
    """VGGT-style alternating attention: ``depth`` frame blocks and ``depth`` global blocks."""
    depth: int = 12
    heads: int = 16
    mlp_ratio: float = 4.0
    layerscale: float = 0.01
    qk_norm: bool = True
    rope_frequency: float = 100.0
    registers: int = 4               # per-view register tokens (plus one camera token)


@dataclass
class DecoderConfig:
    """Bi-path (curve / patch) transformer decoder and its heads."""
    width: int = 768
    heads: int = 8
    ffn: int = 2048
    layers: int = 12
    curve_queries: int = 200
    patch_queries: int = 70
    curve_points: int = 50           # points per curve in training (the head is continuous)
    patch_grid: int = 20             # patch sampled on a grid² (u, v) lattice in training
    hyper_hidden: int = 64           # hidden width of the generated point MLPs
    hyper_code: int = 0              # the hyper-network's hidden width (0: the decoder width)
    head_layers: int = 3             # validity MLP depth
    # Decoder state at layer 0: "zero" (the paper, DETR) or "learned" (a learned content
    # embedding per query, as in Deformable DETR). From zero every query starts with the same
    # state, so heads see near-identical tokens (measured: curves of different queries differ
    # by ~1e-4 at init) and only attention to the images separates them: slow to learn, fine
    # for 120 GPU-hours, not for an hour on a CPU.
    start: str = "zero"
    # Regress the unit-ball frame itself (centre in metres, log scale) from the image memory, so
    # a prediction can be placed in the world (export, draping). Not in the paper, whose outputs
    # stay normalised; a 2-layer MLP (0.1% of the parameters).
    frame_head: bool = True


@dataclass
class FlattenConfig:
    """2D module: per panel, its edge tokens attend to each other and to the patch token."""
    width: int = 768
    heads: int = 8
    ffn: int = 3072
    layers: int = 12
    edge_points: int = 50
    hyper_hidden: int = 64
    hyper_code: int = 0              # (0: the module width)
    max_edges: int = 40              # edges one panel may have (GCD-TS: 13; 20+ in GCD specs)
    max_occurrence: int = 2          # a curve may bound one panel twice (darts: self-stitches)


@dataclass
class LossConfig:
    """DETR-style set losses and the matching costs (REWEAVER.md §Losses)."""
    curve_geometry: float = 300.0
    patch_geometry: float = 300.0
    patch_pred_to_gt: float = 0.2     # patch loss (GT→pred + w·pred→GT) / (1 + w)
    curve_validity: float = 1.0
    patch_validity: float = 1.0
    adjacency: float = 1.0
    adjacency_pos_weight: float = 1.0  # the paper's "weighted BCE": weight of the positive pairs
    edge: float = 300.0
    scale: float = 1e-2
    scale_in_cm: bool = True          # panel-scale L2 on centimetre values (GarmentCode's unit)
    frame: float = 1.0                # L1 of the predicted frame (centre m, log scale)
    match_geometry: float = 300.0
    match_validity: float = 1.0
    match_patch_points: int = 100     # points per patch in the matching cost (subsampled)
    # Average GT counts for the empty-class weight avg/(Q − avg); 0 → measured on the training
    # split when training starts (then stored here, so the checkpoint keeps the value used).
    avg_curves: float = 0.0
    avg_patches: float = 0.0


@dataclass
class OptimConfig:
    lr_encoder: float = 5e-5
    lr_3d: float = 1e-5
    lr_2d: float = 5e-5
    weight_decay: float = 1e-4
    warmup_epochs: float = 1.0
    min_lr: float = 5e-6
    clip_grad: float = 1.0            # max gradient norm (0: off)
    batch_size: int = 16              # per process
    epochs: int = 50


@dataclass
class DataConfig:
    augment_views: bool = False       # rotate the view ring by k·90° (targets rotated with it)
    photometric: float = 0.0          # strength of brightness/contrast/saturation jitter (0: off)
    workers: int = 2                  # DataLoader worker processes


@dataclass
class RefineConfig:
    """Inference refinement (REWEAVER.md §Inference refinement)."""
    patch_threshold: float = 0.7
    curve_threshold: float = 0.5
    adjacency_threshold: float = 0.5
    duplicate_cd: float = 0.03
    subcurve_cd: float = 0.04
    loop_tolerance: float = 1e-9
    bad_edge_ratio: float = 3.0
    scale_clamp: tuple = (0.5, 2.0)
    duplicate_merge: bool = True
    subcurve_removal: bool = True
    loop_pruning: bool = True
    # A panel with more candidate edges than this is not pruned, only ordered (one exact solve):
    # pruning solves up to E instances per removal round, and on an undertrained model's noisy
    # 30–40-edge panels that took minutes per garment (branch-and-cut MILPs).
    prune_max_edges: int = 16
    geometry: bool = True


@dataclass
class ModelConfig:
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    aggregator: AggregatorConfig = field(default_factory=AggregatorConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    flatten: FlattenConfig = field(default_factory=FlattenConfig)
    views: int = 4


@dataclass
class Config:
    preset: str = "paper"
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    data: DataConfig = field(default_factory=DataConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Config":
        return _build(cls, d, "config")

    def with_overrides(self, items: list[str]) -> "Config":
        """``["optim.batch_size=8", "model.decoder.layers=4"]`` → a new Config (typed)."""
        d = self.to_dict()
        for item in items:
            key, sep, value = item.partition("=")
            if not sep:
                raise ValueError(f"--set {item!r}: expected KEY=VALUE")
            node = d
            parts = key.strip().split(".")
            for p in parts[:-1]:
                if not isinstance(node.get(p), dict):
                    raise ValueError(f"--set {key}: no such setting")
                node = node[p]
            if parts[-1] not in node or isinstance(node[parts[-1]], dict):
                raise ValueError(f"--set {key}: no such setting")
            node[parts[-1]] = _parse_like(node[parts[-1]], value.strip(), key)
        return Config.from_dict(d)


def _parse_like(old, text: str, key: str):
    try:
        if isinstance(old, bool):
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError(text)
        if isinstance(old, int):
            return int(text)
        if isinstance(old, float):
            return float(text)
        if isinstance(old, (tuple, list)):
            return tuple(float(x) for x in text.split(","))
        return text
    except ValueError:
        raise ValueError(f"--set {key}={text}: expected a {type(old).__name__}") from None


def _build(cls, d: dict, where: str):
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a table, got {type(d).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown setting(s) {', '.join(unknown)}")
    kwargs = {}
    for name, value in d.items():
        f = fields[name]
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        if dataclasses.is_dataclass(default):
            kwargs[name] = _build(type(default), value, f"{where}.{name}")
        elif isinstance(default, tuple):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)


def paper() -> Config:
    """The paper's model and schedule (≈447M parameters; 8×H200, batch 128, 50 epochs)."""
    cfg = Config(preset="paper")
    cfg.optim.batch_size = 16            # per GPU: 8 GPUs × 16 = the paper's 128
    return cfg


def cpu_small() -> Config:
    """What learns on two CPU cores in about an hour.

    Why these sizes (FLOPs from ``torch.utils.flop_counter`` on a batch of 8 real samples;
    step times in docs/benchmarks.md): at 112² a view is 8×8 patches of 14 px (64 tokens, 69
    with the camera and register tokens), so a sample's memory is 276 tokens. ViT width 192
    with 3 blocks and 2+2 aggregator blocks, a 3-layer decoder of width 192 and a 2-layer 2D
    module of width 128 make a forward pass of a batch of 8 about 25 GFLOP (the paper
    preset: ~4 TFLOP per sample), a step of a second or two on two cores, i.e. a few thousand
    samples an hour: tens of epochs of a few-hundred-garment study set. The hyper-networks'
    hidden code is 64 wide (their last layer, code × ~5000 weights, was a quarter of the
    forward cost at width 256). Query counts sit above the maxima of the data it trains on
    (built-in garments: ≤ 30 panels, ≤ 100 curves; GCD samples in ../shared: ≤ 27 panels, ≤
    87 curves). From random init the paper's learning rates (tuned to fine-tune a pretrained
    DINOv2 for 120 GPU-hours) barely move the weights in an hour: 10–30× larger here; and the
    decoder starts from learned per-query states (``DecoderConfig.start``).
    """
    cfg = Config(preset="cpu-small")
    m = cfg.model
    m.encoder = EncoderConfig(image_size=112, dim=192, depth=3, heads=3, pos_grid=8)
    m.aggregator = AggregatorConfig(depth=2, heads=4)
    m.decoder = DecoderConfig(width=192, heads=4, ffn=512, layers=3, curve_queries=120,
                              patch_queries=40, patch_grid=12, hyper_hidden=64, hyper_code=64,
                              start="learned")
    m.flatten = FlattenConfig(width=128, heads=4, ffn=256, layers=2, hyper_hidden=64,
                              hyper_code=64)
    cfg.loss.match_patch_points = 64
    cfg.optim = OptimConfig(lr_encoder=4e-4, lr_3d=3e-4, lr_2d=4e-4, weight_decay=1e-4,
                            warmup_epochs=2.0, min_lr=1e-5, clip_grad=1.0, batch_size=8,
                            epochs=60)
    cfg.data.workers = 1
    return cfg


def tiny() -> Config:
    """For tests: a training step in well under a second on one core."""
    cfg = Config(preset="tiny")
    m = cfg.model
    m.encoder = EncoderConfig(image_size=56, dim=48, depth=1, heads=2, pos_grid=4)
    m.aggregator = AggregatorConfig(depth=1, heads=2)
    m.decoder = DecoderConfig(width=64, heads=2, ffn=128, layers=2, curve_queries=100,
                              patch_queries=32, patch_grid=8, hyper_hidden=32, hyper_code=32,
                              start="learned")
    m.flatten = FlattenConfig(width=64, heads=2, ffn=128, layers=1, hyper_hidden=32)
    cfg.loss.match_patch_points = 32
    cfg.optim = OptimConfig(lr_encoder=1e-3, lr_3d=1e-3, lr_2d=1e-3, weight_decay=0.0,
                            warmup_epochs=0.0, min_lr=1e-3, clip_grad=1.0, batch_size=4, epochs=1)
    cfg.data.workers = 0
    return cfg


PRESETS = {"paper": paper, "cpu-small": cpu_small, "tiny": tiny}


def preset(name: str) -> Config:
    try:
        return PRESETS[name]()
    except KeyError:
        raise ValueError(f"unknown preset {name!r} (choose from {', '.join(PRESETS)})") from None
