"""The model's hyper-parameters (one dataclass, every field commented)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

MODEL_KINDS = ("multipark", "onlyreg", "parkinge2e", "parkingmlp", "transfuser", "transparking")
METHODS = ("multipark", "goalstatus") + MODEL_KINDS[1:]  # ModelConfig.method: what a checkpoint holds
INPUT_MODES = ("raster", "camera")
CAMERA_BACKBONES = ("mbconv", "resnet", "efficientnet_b0")  # multipark/model/camera_backbone.py
CAMERA_FIELDS = ("input_mode", "camera_rig", "camera_backbone", "camera_channels", "camera_features", "camera_merge",
                 "camera_heights", "camera_head_skip", "camera_head_decoder", "camera_depth_bins", "camera_depth_range",
                 "camera_lift_features", "camera_pixel_ipm")
DEPTH_FIELDS = ("camera_depth_bins", "camera_depth_range", "camera_lift_features")  # read with camera_depth_bins > 0


@dataclass
class ModelConfig:
    """MultiPark network: BEV encoder, semi-anchor queries, segment decoder, chunk parameterisation.

    The BEV fields must match the rasters the data engine writes (:class:`multipark.bev.BEVConfig`):
    row ``i`` is at ``x = bev_x_max - (i + 0.5) * bev_resolution``, column ``j`` at
    ``y = bev_y_max - (j + 0.5) * bev_resolution`` (ego frame of the planning start pose).
    """

    # --- BEV input
    bev_height: int = 200  # H: raster rows (x from bev_x_max downward)
    bev_width: int = 160  # W: raster columns (y from bev_y_max downward)
    bev_resolution: float = 0.2  # metres per pixel
    bev_x_max: float = 20.0  # ego-frame x of the raster's top edge [m]
    bev_y_max: float = 16.0  # ego-frame y of the raster's left edge [m]
    in_channels: int = 3  # input channels [occ, psd, target]
    use_occ: bool = True  # False zeroes the OCC input channel (ablation "w/o OCC")
    use_psd: bool = True  # False zeroes the PSD input channel (ablation "w/o PSD")
    encoder_bf16: bool = False  # run the convolutional BEV encoder under bfloat16 autocast (oneDNN/AMX on CPU)
    occ_fill: str = "centre"  # OCC raster cells: "centre" (centre inside an obstacle) or "cover" (any part touched)
    # --- BEV encoder
    encoder_channels: tuple[int, ...] = (16, 32, 64)  # one stride-2 residual stage each: 3 stages -> features at 1/8
    token_pool: int = 1  # scene tokens from token_pool x token_pool cells of those features (a strided projection)
    # --- transformer decoder
    d_model: int = 64  # D: hidden size of tokens and queries
    n_heads: int = 4  # attention heads per layer
    n_dec_layers: int = 4  # N_dec: decoder layers
    ffn_dim: int = 256  # hidden size of each layer's feed-forward block
    dropout: float = 0.1  # dropout on the residual branches and inside the feed-forward blocks
    attn_dropout: float = 0.0  # dropout on attention weights (costly on CPU: one mask per query-key pair)
    pe_min_period: float = 1.0  # shortest wavelength of the sinusoidal position encodings [m]
    pe_max_period: float = 200.0  # longest wavelength [m]
    # --- semi-anchor queries (paper Eq. 4): N_q = n_lon * n_lat + 1 per gear
    n_lon: int = 3  # longitudinal behaviours: short, middle, long
    n_lat: int = 5  # lateral behaviours: sharp left, slight left, straight, slight right, sharp right
    # --- path parameterisation (curvature chunks, paper Eq. 3)
    n_segments: int = 8  # N_s: most gear segments per path
    n_pieces: int = 16  # N_p: pieces per curvature chunk
    ds_min: float = 0.02  # smallest piece length Δs [m] (segment of N_p * ds_min = 0.32 m)
    ds_max: float = 1.25  # largest piece length Δs [m] (segment of N_p * ds_max = 20 m)
    kappa_max: float = 0.25  # |κ| bound [1/m], the vehicle's 1 / R_min
    # --- anchors for matching (uniform in gear x length x lateral behaviour)
    anchor_length_min: float = 1.0  # segment length of the "short" anchors [m]
    anchor_length_max: float = 9.0  # segment length of the "long" anchors [m]
    anchor_turn_max: float = math.pi / 2  # steering-signed heading change of "sharp left/right" [rad]
    # --- which network (paper Table I): all share the scene encoder above
    kind: str = "multipark"  # one of MODEL_KINDS (see multipark/model/baselines/)
    path_points: int = 30  # waypoint baselines: points per path after the start (GT subsampled to this many)
    coord_bins: int = 200  # parkinge2e, transparking: uniform bins over the BEV extent for each of x and y
    n_paths: int = 6  # parkingmlp: K anchor-free paths per scene
    # --- input mode (DESIGN.md §1): "raster" reads the BEV rasters [occ, psd, target] as a perception stack
    # delivers them; "camera" reads surround-view images (multipark/model/camera_encoder.py) and, of the
    # rasters, only the target channel (the user's pick), for every kind (all read the scene through
    # multipark/model/scene_encoder.py). The camera fields below apply to "camera" only.
    input_mode: str = "raster"  # one of INPUT_MODES
    camera_rig: str = "default"  # rig file or packaged rig name (multipark/configs/rig_NAME.yaml)
    camera_backbone: str = "mbconv"  # "mbconv" (EfficientNet blocks), "resnet", "efficientnet_b0" (torchvision)
    camera_channels: tuple[int, ...] = (16, 24, 40)  # backbone widths at 1/2, 1/4, 1/8 of the image
    camera_features: int = 32  # C_bev: feature channels per BEV cell after IPM
    camera_merge: str = "mean"  # cameras per BEV cell: "mean" over those that see it, or "best" (nearest its axis)
    camera_heights: tuple[float, ...] = (0.0,)  # heights above the floor [m] the IPM samples the features at: (0.0,) is
    #   the flat-floor IPM; several give one feature set per height, merged by a 1x1 convolution (multipark/model/camera_encoder.py)
    camera_head_skip: bool = False  # the OCC / PSD heads also read the full-resolution camera features (bev_encoder.py)
    camera_head_decoder: bool = False  # a U-Net decoder refines the OCC / PSD heads to full resolution (bev_encoder.py)
    camera_depth_bins: int = 0  # > 0: a depth lift beside the IPM, this many distance bins along each feature ray
    #   (multipark/model/camera_lift.py), its depth head supervised where loss.w_depth > 0; 0 = the IPM alone
    camera_depth_range: tuple[float, ...] = (0.5, 16.5)  # [m] near and far edge of the depth bins along a ray
    camera_lift_features: int = 16  # L: context channels the depth lift places on the BEV grid
    camera_pixel_ipm: bool = False  # also sample the images' own pixels onto the BEV planes (full resolution, not
    #   the backbone's 1/4) and add a small convolution of them to the features (multipark/model/camera_encoder.py)

    def __post_init__(self) -> None:
        self.encoder_channels = tuple(int(c) for c in self.encoder_channels)
        self.camera_channels = tuple(int(c) for c in self.camera_channels)
        self.camera_heights = tuple(float(z) for z in self.camera_heights)
        self.camera_depth_range = tuple(float(d) for d in self.camera_depth_range)
        self._check_camera()
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model={self.d_model} is not a multiple of n_heads={self.n_heads}")
        if self.d_model % 4:
            raise ValueError(f"d_model={self.d_model} must be a multiple of 4 (sinusoidal encodings)")
        if not 0.0 < self.ds_min < self.ds_max:
            raise ValueError(f"need 0 < ds_min < ds_max, got {self.ds_min}, {self.ds_max}")
        if self.kappa_max <= 0.0:
            raise ValueError(f"kappa_max must be positive, got {self.kappa_max}")
        if self.token_pool < 1:
            raise ValueError(f"token_pool must be >= 1, got {self.token_pool}")
        if not self.encoder_channels:
            raise ValueError("encoder_channels must name at least one stage")
        if self.occ_fill not in ("centre", "cover"):
            raise ValueError(f"occ_fill must be 'centre' or 'cover', got {self.occ_fill!r}")
        if self.kind not in MODEL_KINDS:
            raise ValueError(f"model kind must be one of {MODEL_KINDS}, got {self.kind!r}")
        if self.kind == "onlyreg" and self.n_lon * self.n_lat != 1:
            raise ValueError("kind 'onlyreg' regresses one path: it needs n_lon = n_lat = 1")
        if self.path_points < 1 or self.coord_bins < 2 or self.n_paths < 1:
            raise ValueError("need path_points >= 1, coord_bins >= 2 and n_paths >= 1")

    def _check_camera(self) -> None:
        if self.input_mode not in INPUT_MODES:
            raise ValueError(f"input_mode must be one of {INPUT_MODES}, got {self.input_mode!r}")
        if self.input_mode != "camera":
            return
        if self.camera_backbone not in CAMERA_BACKBONES:
            raise ValueError(f"camera_backbone must be one of {CAMERA_BACKBONES}, got {self.camera_backbone!r}")
        if self.camera_merge not in ("mean", "best"):
            raise ValueError(f"camera_merge must be 'mean' or 'best', got {self.camera_merge!r}")
        if len(self.camera_channels) != 3 or min(self.camera_channels) < 1 or self.camera_features < 1:
            raise ValueError("camera_channels must be three positive widths and camera_features positive, got "
                             f"{list(self.camera_channels)} and {self.camera_features}")
        if self.camera_backbone == "resnet" and any(c > 8 and c % 8 for c in self.camera_channels):
            raise ValueError(f"camera_backbone 'resnet' needs widths up to 8 or multiples of 8 (GroupNorm), got "
                             f"{list(self.camera_channels)}")
        z = self.camera_heights
        if not z or min(z) < 0.0 or max(z) > 3.0 or len(set(z)) != len(z):
            raise ValueError(f"camera_heights must be distinct heights within [0, 3] m, at least one, got {list(z)}")
        if self.camera_depth_bins < 0 or self.camera_lift_features < 1:
            raise ValueError(f"camera_depth_bins must be >= 0 and camera_lift_features positive, got "
                             f"{self.camera_depth_bins} and {self.camera_lift_features}")
        if self.camera_depth_bins:
            self.depth_bins()  # a range it refuses is named here
        if not (self.use_occ and self.use_psd):
            raise ValueError("input_mode 'camera' reads no OCC or PSD rasters: use_occ and use_psd must stay true")

    def depth_bins(self):
        """The depth lift's :class:`~multipark.camera.depth.DepthBins` (``camera_depth_range``, ``camera_depth_bins``).

        Raises:
            ValueError: a range that is not two distances ``0 <= near < far``.
        """
        from multipark.camera.depth import DepthBins

        if len(self.camera_depth_range) != 2:
            raise ValueError(f"camera_depth_range must be [near, far], got {list(self.camera_depth_range)}")
        near, far = self.camera_depth_range
        return DepthBins(near=near, far=far, count=self.camera_depth_bins)

    @property
    def depth_lift(self) -> bool:
        """Whether the camera front end has a depth lift (camera mode, ``camera_depth_bins > 0``)."""
        return self.camera_mode and self.camera_depth_bins > 0

    @property
    def camera_mode(self) -> bool:
        """Whether the network reads camera images (``input_mode == "camera"``)."""
        return self.input_mode == "camera"

    @property
    def method(self) -> str:
        """The paper's name of this network: its ``kind``, or ``goalstatus`` for MultiPark without OCC input."""
        return "goalstatus" if self.kind == "multipark" and not self.use_occ else self.kind

    @property
    def n_queries(self) -> int:
        """``N_q``: queries per gear, the padding query last."""
        return self.n_lon * self.n_lat + 1

    @property
    def pad_index(self) -> int:
        """Index of the padding query within a gear's ``N_q`` queries."""
        return self.n_lon * self.n_lat

    @property
    def stride(self) -> int:
        """Downsampling of the scene tokens relative to the BEV raster."""
        return 2 ** len(self.encoder_channels)

    @property
    def token_stride(self) -> int:
        """Downsampling of the scene tokens relative to the BEV raster: ``stride * token_pool``."""
        return self.stride * self.token_pool

    def token_grid(self) -> tuple[int, int]:
        """``(h, w)``: rows and columns of the scene-token grid (the feature grid padded to whole pools)."""
        h, w = -(-self.bev_height // self.stride), -(-self.bev_width // self.stride)
        return -(-h // self.token_pool), -(-w // self.token_pool)

    def to_dict(self) -> dict:
        """The fields; in raster mode without the input-mode and camera fields (a raster config reads as before)."""
        d = asdict(self)
        d["encoder_channels"] = list(self.encoder_channels)
        d["camera_channels"] = list(self.camera_channels)
        d["camera_heights"] = list(self.camera_heights)
        d["camera_depth_range"] = list(self.camera_depth_range)
        if not self.camera_mode:
            for name in CAMERA_FIELDS:
                d.pop(name)
        else:
            for name in ("camera_head_decoder", "camera_pixel_ipm"):
                if not d[name]:
                    d.pop(name)  # a camera config without it reads (and is fingerprinted) as before
            if not self.camera_depth_bins:
                for name in DEPTH_FIELDS:
                    d.pop(name)  # as without the depth lift
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        from multipark.io.config_check import build_known

        return build_known(cls, d, "model")


# sizes a ``model`` mapping must give as positive numbers (checked before ModelConfig divides by them)
_POSITIVE = ("bev_height", "bev_width", "in_channels", "d_model", "n_heads", "n_dec_layers", "ffn_dim", "n_lon",
             "n_lat", "n_segments", "n_pieces", "bev_resolution", "pe_min_period", "pe_max_period", "camera_features")


def check_model_values(m: dict) -> None:
    """Refuse sizes of a ``model`` mapping that no network can have.

    Raises:
        ValueError: the message names the field.
    """
    for name in _POSITIVE:
        if name in m and not m[name] > 0:
            raise ValueError(f"model.{name} must be positive, got {m[name]}")
    if "encoder_channels" in m and not all(c > 0 for c in m["encoder_channels"]):
        raise ValueError(f"model.encoder_channels must all be positive, got {list(m['encoder_channels'])}")
    for name in ("dropout", "attn_dropout"):
        if name in m and not 0 <= m[name] < 1:
            raise ValueError(f"model.{name} must be within [0, 1), got {m[name]}")
