"""Everything that decides what a rendered sample looks like, as one plain dataclass.

Saved whole into ``dataset.json`` (``config.render``) and handed to every worker. Runtime knobs
that do not change any pixel (workers, threads, limits) are not part of it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

# Cycles settings per quality preset. "fast" is the tuned default (tools/bench_render.py);
# "blenderproc" reproduces BlenderProc's defaults (1024 spp, adaptive 0.01, OIDN default
# quality, 3 bounces) for comparison; "reference" is the no-denoise ground truth of the bench.
QUALITY = {
    "fast": {"samples": 12, "adaptive_threshold": 0.05, "adaptive_min_samples": 0,
             "denoiser": "OPENIMAGEDENOISE", "denoising_quality": "FAST",
             "denoising_prefilter": "FAST", "denoising_input_passes": "RGB_ALBEDO_NORMAL",
             "bounces": {"max": 4, "diffuse": 2, "glossy": 1, "transmission": 0, "volume": 0,
                         "transparent": 0},
             "caustics": False, "clamp_indirect": 10.0},
    "balanced": {"samples": 32, "adaptive_threshold": 0.03, "adaptive_min_samples": 0,
                 "denoiser": "OPENIMAGEDENOISE", "denoising_quality": "BALANCED",
                 "denoising_prefilter": "ACCURATE", "denoising_input_passes": "RGB_ALBEDO_NORMAL",
                 "bounces": {"max": 6, "diffuse": 3, "glossy": 2, "transmission": 0, "volume": 0,
                             "transparent": 0},
                 "caustics": False, "clamp_indirect": 10.0},
    "blenderproc": {"samples": 1024, "adaptive_threshold": 0.01, "adaptive_min_samples": 0,
                    "denoiser": "OPENIMAGEDENOISE", "denoising_quality": "HIGH",
                    "denoising_prefilter": "ACCURATE", "denoising_input_passes": "RGB_ALBEDO_NORMAL",
                    "bounces": {"max": 3, "diffuse": 3, "glossy": 3, "transmission": 3, "volume": 0,
                                "transparent": 3},
                    "caustics": False, "clamp_indirect": 0.0},
    # Ground truth: 1024 spp, no adaptive stop, no denoiser, Blender's default light paths
    # (so a preset's PSNR against it includes the bias of cutting bounces).
    "reference": {"samples": 1024, "adaptive_threshold": 0.0, "adaptive_min_samples": 0,
                  "denoiser": "NONE", "denoising_quality": "HIGH", "denoising_prefilter": "ACCURATE",
                  "denoising_input_passes": "RGB_ALBEDO_NORMAL",
                  "bounces": {"max": 12, "diffuse": 4, "glossy": 4, "transmission": 12, "volume": 0,
                              "transparent": 8},
                  "caustics": True, "clamp_indirect": 0.0},
}

# Garment albedo: "tileable" = a tileable fabric through physical-unit UVs (no seam cue);
# "gcd" = GCD's own per-panel texture (``<name>_texture.png``, or one drawn in its style) through
# the mesh's UVs (flat colour per panel, dark outlines on every panel edge).
GARMENT_TEXTURES = ("tileable", "gcd")


@dataclass
class RenderConfig:
    """What ``gcdts render`` renders (see ``docs/render.md``)."""

    resolution: int = 518
    seed: int = 0
    quality: str = "fast"
    cycles: dict = field(default_factory=lambda: dict(QUALITY["fast"]))
    filter_width: float = 1.5
    view_transform: str = "Standard"
    background: list[float] | None = None                  # overrides the templates' background
    lighting: list[str] = field(default_factory=list)     # template file paths
    camera_rig: str = ""                                   # template file path
    fabric_variants: int = 12                              # built-in variants per kind
    fabric_size: int = 512
    builtin_fabrics: bool = True
    user_textures: list[dict] = field(default_factory=list)  # TextureSet dicts (scanned once)
    user_texture_dirs: list[str] = field(default_factory=list)
    user_fabric_prob: float = 0.5                          # when both are available
    body_textures: dict = field(default_factory=dict)      # {layout: [*_ALB paths]}
    body_texture_dirs: list[str] = field(default_factory=list)
    user_body_prob: float = 1.0                            # when a map fits the layout
    body_map_size: int = 1024
    body_dirs: list[str] = field(default_factory=list)
    usd: bool = False
    texture_cache: str = ""
    garment_texture: str = "tileable"                      # GARMENT_TEXTURES

    def __post_init__(self):
        if self.garment_texture not in GARMENT_TEXTURES:
            from gcdts.errors import ConfigError
            raise ConfigError(f"unknown garment texture mode {self.garment_texture!r} (known: "
                              f"{', '.join(GARMENT_TEXTURES)})")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "RenderConfig":
        return cls(**d)

    def render_settings(self, seed: int) -> dict:
        """The ``render`` block of ``scene.json``."""
        out = {"engine": "CYCLES", "device": "CPU", "resolution": [self.resolution, self.resolution],
               "quality": self.quality, **self.cycles, "filter_width": self.filter_width,
               "view_transform": self.view_transform, "seed": int(seed) % (2 ** 31),
               "garment_texture": self.garment_texture}
        out["bounces"] = dict(self.cycles["bounces"])
        return out
